"""The C ABI (``spec/c_abi/npc_sdk.h``): a shared library built with cffi's embedding mode.

``npc-sdk build-capi -o DIR`` writes ``DIR/libnpc_sdk.so`` and ``DIR/npc_sdk.h``. The library starts
an embedded Python interpreter on its first call and runs :class:`~npc_sdk.runtime.group.NpcGroup`;
the functions below are its implementation. Errors never cross the boundary as exceptions: each call
returns an error code and keeps the message for ``npc_last_error()``.
"""

from __future__ import annotations

import functools
import math
import threading
from pathlib import Path
from typing import Any

import numpy as np

from npc_sdk import __version__
from npc_sdk.errors import ContractError, InputError, NpcSdkError
from npc_sdk.runtime.contract import CONTRACT_VERSION, IMAGE_SIZE

__all__ = ["HEADER", "build_capi"]

HEADER = Path(__file__).resolve().parents[1] / "native" / "include" / "npc_sdk.h"
"""The C ABI's header: it ships in the package (spec/c_abi/npc_sdk.h links to it)."""

NPC_OK, NPC_ERR_ARGUMENT, NPC_ERR_RANGE, NPC_ERR_CONTRACT, NPC_ERR_IO, NPC_ERR_INTERNAL = range(6)
NPC_MAX_EVENTS = 32
"""Animation events listed per frame in ``npc_output`` (``NPC_MAX_EVENTS`` of npc_sdk.h)."""

_groups: dict[int, Any] = {}
_next = [1]
_errors = threading.local()
_keep: dict[object, Any] = {}


def _fail(code: int, message: str) -> int:
    _errors.message = message
    return code


def _guard(fn):
    """Run a C entry point: exceptions become error codes with a message for npc_last_error()."""

    @functools.wraps(fn)
    def wrapper(*args):
        try:
            _errors.message = ""
            return fn(*args)
        except ContractError as e:
            return _fail(NPC_ERR_CONTRACT, str(e))
        except InputError as e:
            return _fail(NPC_ERR_RANGE, str(e))
        except FileNotFoundError as e:
            return _fail(NPC_ERR_IO, str(e))
        except NpcSdkError as e:
            return _fail(NPC_ERR_ARGUMENT, str(e))
        except Exception as e:  # the boundary: nothing may unwind into C
            return _fail(NPC_ERR_INTERNAL, f"{type(e).__name__}: {e}")

    return wrapper


def _group_of(ffi, ptr):
    """The group behind a handle (NpcSdkError for NULL, a destroyed or a foreign one)."""
    key = int(ffi.cast("intptr_t", ptr))
    if ptr == ffi.NULL or key not in _groups:
        raise NpcSdkError("unknown npc_group handle (NULL, destroyed, or not from npc_group_create)")
    return _groups[key]


def _group_with_npc(ffi, call: str, ptr, npc_id, *outs):
    """The group of a per-NPC call, its out-parameters checked for NULL and the NPC id for
    membership (NpcSdkError, so NPC_ERR_ARGUMENT, naming the call)."""
    group = _group_of(ffi, ptr)
    if any(out == ffi.NULL for out in outs):
        raise NpcSdkError(f"{call}: its out-parameters must not be NULL")
    if int(npc_id) not in group.ids:
        raise NpcSdkError(f"{call}: no NPC with id {npc_id} (ids: {group.ids})")
    return group


def _route_of(ffi, call: str, n, waypoints, kinds):
    """The route of a call's ``n`` waypoints (x, y, z doubles) and link kinds (ints, or NULL)."""
    from npc_sdk.runtime.route import Route

    if n < 2 or waypoints == ffi.NULL:
        raise NpcSdkError(f"{call}: n is {n} (expected >= 2) or waypoints is NULL")
    if n > 1_000_000:
        raise InputError(f"{call}: n is {n}, expected at most 1000000 waypoints")
    pts = np.frombuffer(ffi.buffer(waypoints, 8 * 3 * n), np.float64).reshape(n, 3).copy()
    codes = None if kinds == ffi.NULL else np.frombuffer(ffi.buffer(kinds, 4 * n), np.int32).tolist()
    return Route(pts, codes)


def _graph_name(ffi, call: str, ptr, index, kind: str, name_out):
    """A state's, clip's or event's name (``kind``) of the group's animation graph into ``name_out``,
    kept alive for the host."""
    group = _group_of(ffi, ptr)
    if name_out == ffi.NULL:
        return _fail(NPC_ERR_ARGUMENT, f"{call}: name_out is NULL")
    graph = group.anim_graph
    names = {
        "states": [st.name for st in graph.states],
        "clips": [st.clip for st in graph.states],
        "events": list(graph.event_names),
    }[kind]
    if not 0 <= int(index) < len(names):
        return _fail(NPC_ERR_RANGE, f"{call}: {index} is out of range, expected 0..{len(names) - 1}")
    key = (id(group), kind, int(index))
    name_out[0] = _keep.setdefault(key, ffi.new("char[]", names[int(index)].encode()))
    return NPC_OK


def bind(ffi, lib) -> None:
    """Define the library's extern functions (called by the embedded init code)."""
    _bind_library(ffi)
    _bind_npcs(ffi)
    _bind_update(ffi)
    _bind_routes(ffi)


def _bind_library(ffi) -> None:
    """The library's own calls: versions, the last error, a group's creation and destruction."""

    @ffi.def_extern()
    def npc_version():
        return _keep.setdefault("version", ffi.new("char[]", __version__.encode()))

    @ffi.def_extern()
    def npc_contract_version():
        return _keep.setdefault("contract", ffi.new("char[]", CONTRACT_VERSION.encode()))

    @ffi.def_extern()
    def npc_last_error():
        text = getattr(_errors, "message", "").encode()
        _keep["error"] = ffi.new("char[]", text)
        return _keep["error"]

    @ffi.def_extern()
    @_guard
    def npc_group_create(path, greedy, seed, out):
        from npc_sdk.runtime.group import NpcGroup
        from npc_sdk.runtime.policy import OnnxPolicy

        if path == ffi.NULL or out == ffi.NULL:
            return _fail(NPC_ERR_ARGUMENT, "npc_group_create: model_path and out must not be NULL")
        model = ffi.string(path).decode()
        if not Path(model).exists():
            return _fail(NPC_ERR_IO, f"{model}: no such model file")
        group = NpcGroup(OnnxPolicy(model), greedy=bool(greedy), seed=int(seed))
        key = _next[0]
        _next[0] += 1
        _groups[key] = group
        out[0] = ffi.cast("npc_group *", key)
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_group_destroy(ptr):
        _group_of(ffi, ptr)
        del _groups[int(ffi.cast("intptr_t", ptr))]
        return NPC_OK


def _bind_npcs(ffi) -> None:
    """The calls on a group's NPCs: adding, resetting and removing them, their names and decision phases."""

    @ffi.def_extern()
    @_guard
    def npc_add(ptr, x, y, z, yaw, gx, gy, gz, id_out):
        group = _group_of(ffi, ptr)
        if id_out == ffi.NULL:
            return _fail(NPC_ERR_ARGUMENT, "npc_add: id_out must not be NULL")
        if not all(math.isfinite(v) for v in (x, y, z, yaw, gx, gy, gz)):
            return _fail(
                NPC_ERR_RANGE,
                f"npc_add: pose ({x}, {y}, {z}, {yaw}) or goal ({gx}, {gy}, {gz}) is not finite",
            )
        id_out[0] = group.add((x, y, z), yaw, (gx, gy, gz))
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_add_with_route(ptr, x, y, z, yaw, gx, gy, gz, n, waypoints, kinds, id_out):
        group = _group_of(ffi, ptr)
        if id_out == ffi.NULL:
            return _fail(NPC_ERR_ARGUMENT, "npc_add_with_route: id_out must not be NULL")
        route = _route_of(ffi, "npc_add_with_route", n, waypoints, kinds)
        if not group.route_guided:
            raise ContractError("new NPC: the policy is not route-guided; it takes no route")
        id_out[0] = group.add((x, y, z), yaw, (gx, gy, gz), route=route)
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_reset(ptr, npc_id, x, y, z, yaw, gx, gy, gz):
        group = _group_with_npc(ffi, "npc_reset", ptr, npc_id)
        group.reset(int(npc_id), (x, y, z), yaw, (gx, gy, gz))
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_state_name(ptr, state, name_out):
        return _graph_name(ffi, "npc_state_name", ptr, state, "states", name_out)

    @ffi.def_extern()
    @_guard
    def npc_clip_name(ptr, state, name_out):
        return _graph_name(ffi, "npc_clip_name", ptr, state, "clips", name_out)

    @ffi.def_extern()
    @_guard
    def npc_event_name(ptr, event, name_out):
        return _graph_name(ffi, "npc_event_name", ptr, event, "events", name_out)

    @ffi.def_extern()
    @_guard
    def npc_remove(ptr, npc_id):
        group = _group_of(ffi, ptr)
        if int(npc_id) not in group.ids:
            return _fail(NPC_ERR_ARGUMENT, f"npc_remove: no NPC with id {npc_id} (ids: {group.ids})")
        group.remove(int(npc_id))
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_decision_due(ptr, due_out):
        if due_out == ffi.NULL:
            return _fail(NPC_ERR_ARGUMENT, "npc_decision_due: due_out must not be NULL")
        due_out[0] = 1 if _group_of(ffi, ptr).decision_due() else 0
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_deciding(ptr, npc_id, due_out):
        group = _group_with_npc(ffi, "npc_deciding", ptr, npc_id, due_out)
        due_out[0] = 1 if int(npc_id) in group.deciding() else 0
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_set_phase(ptr, npc_id, phase):
        group = _group_with_npc(ffi, "npc_set_phase", ptr, npc_id)
        group.set_phase(int(npc_id), float(phase))
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_phase(ptr, npc_id, phase_out):
        group = _group_with_npc(ffi, "npc_phase", ptr, npc_id, phase_out)
        phase_out[0] = group.phase(int(npc_id))
        return NPC_OK


def _bind_update(ffi) -> None:
    """``npc_update``: one frame of the group, sensors in, outputs out."""

    @ffi.def_extern()
    @_guard
    def npc_update(ptr, dt, n, ids, sensors, outputs):
        group = _group_of(ffi, ptr)
        if not (math.isfinite(dt) and 0.0 < dt <= 1.0):  # first, as the native core checks it
            return _fail(NPC_ERR_RANGE, f"dt is {float(dt)}, expected seconds in (0, 1]")
        if n < 0 or (n > 0 and (ids == ffi.NULL or sensors == ffi.NULL or outputs == ffi.NULL)):
            return _fail(NPC_ERR_ARGUMENT, "npc_update: n must be >= 0 and ids, sensors, outputs not NULL")
        if n != len(group.ids):
            return _fail(NPC_ERR_ARGUMENT, f"npc_update: n is {n}, but the group has {len(group.ids)} NPCs")
        known = set(group.ids)
        asked = [int(ids[i]) for i in range(n)]
        if set(asked) != known or len(set(asked)) != n:
            return _fail(
                NPC_ERR_ARGUMENT, f"npc_update: ids {asked} are not the group's NPCs {sorted(known)}"
            )
        due = set(group.deciding())
        table = {}
        for i in range(n):
            s = sensors[i]
            entry = {
                "position": (s.x, s.y, s.z),
                "support_height": s.support_height,
                "touch_wall": bool(s.touch_wall),
            }
            if s.has_velocity not in (0, 1):
                return _fail(NPC_ERR_RANGE, f"NPC {ids[i]} has_velocity is {s.has_velocity}, expected 0 or 1")
            if s.has_velocity:
                entry["velocity"] = (s.vx, s.vy)
            if s.visual != ffi.NULL:
                buf = ffi.buffer(s.visual, IMAGE_SIZE * IMAGE_SIZE)
                entry["visual"] = np.frombuffer(buf, np.uint8).reshape(IMAGE_SIZE, IMAGE_SIZE).copy()
            elif int(ids[i]) in due:
                return _fail(
                    NPC_ERR_ARGUMENT, f"NPC {ids[i]}: this update decides, so sensors need its visual image"
                )
            table[int(ids[i])] = entry
        result = group.update(float(dt), table)
        for i in range(n):
            r = result[int(ids[i])]
            c = r.controller
            o = outputs[i]
            o.id, o.command, o.decided = r.id, r.command, int(r.decided)
            o.vx, o.vy, o.vz, o.yaw, o.yaw_rate = c.vx, c.vy, c.vz, c.yaw, c.yaw_rate
            o.x, o.y, o.z = c.x, c.y, c.z
            o.grounded, o.anim_state, o.anim_time = int(c.grounded), c.anim_state, c.anim_time
            o.accepted_command, o.reached_goal = c.accepted_command, int(r.reached_goal)
            events = group.anim_graph.event_names
            o.previous_state, o.blend_weight, o.event_count = c.previous_state, c.blend_weight, len(c.events)
            for k in range(NPC_MAX_EVENTS):
                o.events[k] = events.index(c.events[k]) if k < len(c.events) else -1
            o.off_route, o.blocked, o.route_progress = int(r.off_route), int(r.blocked), r.route_progress
            o.blocked_at[0], o.blocked_at[1], o.blocked_at[2] = r.blocked_at or (0.0, 0.0, 0.0)
        return NPC_OK


def _bind_routes(ffi) -> None:
    """The route calls: setting an NPC's route, its status and where it is blocked."""

    @ffi.def_extern()
    @_guard
    def npc_set_route(ptr, npc_id, n, waypoints, kinds):
        from npc_sdk.runtime.route import Route

        group = _group_of(ffi, ptr)
        if int(npc_id) not in group.ids:
            return _fail(NPC_ERR_ARGUMENT, f"npc_set_route: no NPC with id {npc_id} (ids: {group.ids})")
        if n < 2 or waypoints == ffi.NULL:
            return _fail(NPC_ERR_ARGUMENT, f"npc_set_route: n is {n} (expected >= 2) or waypoints is NULL")
        if n > 1_000_000:
            return _fail(NPC_ERR_RANGE, f"npc_set_route: n is {n}, expected at most 1000000 waypoints")
        pts = np.frombuffer(ffi.buffer(waypoints, 8 * 3 * n), np.float64).reshape(n, 3).copy()
        codes = None
        if kinds != ffi.NULL:
            codes = np.frombuffer(ffi.buffer(kinds, 4 * n), np.int32).tolist()
        group.set_route(int(npc_id), Route(pts, codes))
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_route_status(ptr, npc_id, off_out, progress_out):
        group = _group_of(ffi, ptr)
        if off_out == ffi.NULL or progress_out == ffi.NULL:
            return _fail(
                NPC_ERR_ARGUMENT, "npc_route_status: off_route_out and progress_out must not be NULL"
            )
        if int(npc_id) not in group.ids:
            return _fail(NPC_ERR_ARGUMENT, f"npc_route_status: no NPC with id {npc_id} (ids: {group.ids})")
        rf = group._route_last(int(npc_id))  # the deprecated poll; NpcOutput carries the same
        off_out[0], progress_out[0] = (0, 0.0) if rf is None else (int(rf.off_route), float(rf.progress))
        return NPC_OK

    @ffi.def_extern()
    @_guard
    def npc_route_blocked(ptr, npc_id, blocked_out, where_out):
        group = _group_of(ffi, ptr)
        if blocked_out == ffi.NULL or where_out == ffi.NULL:
            return _fail(NPC_ERR_ARGUMENT, "npc_route_blocked: blocked_out and where_out must not be NULL")
        if int(npc_id) not in group.ids:
            return _fail(NPC_ERR_ARGUMENT, f"npc_route_blocked: no NPC with id {npc_id} (ids: {group.ids})")
        rf = group._route_last(int(npc_id))  # the deprecated poll; NpcOutput carries the same
        blocked, where = (False, None) if rf is None else (rf.blocked, rf.blocked_at)
        blocked_out[0] = int(blocked)
        where_out[0], where_out[1], where_out[2] = where if where is not None else (0.0, 0.0, 0.0)
        return NPC_OK


def _declarations() -> tuple[str, str]:
    """(types, functions) of the header, in the subset of C that cffi's cdef reads."""
    import re

    text = re.sub(r"/\*.*?\*/", "", HEADER.read_text(), flags=re.S)
    body = text.split('extern "C" {', 1)[1].split("#ifdef __cplusplus", 1)[0]
    keep = []
    for ln in body.splitlines():
        define = re.fullmatch(r"#define\s+(\w+)\s+\(?(-?\d+)\)?", ln.strip())
        if define:
            keep.append(f"#define {define[1]} {define[2]}")  # cffi reads plain integer macros
        elif ln.strip() and not ln.lstrip().startswith("#"):
            # the export and deprecation attributes are the compiler's
            keep.append(ln.replace("NPC_API ", "").replace("NPC_DEPRECATED ", ""))
    code = "\n".join(keep)
    types = code[: code.index("const char *npc_version")]
    funcs = code[code.index("const char *npc_version") :]
    return types, funcs


def _python_path() -> list[str]:
    """Where the embedded interpreter finds npc_sdk, numpy and onnxruntime (editable installs included)."""
    import sys

    root = str(Path(__file__).resolve().parents[2])
    sites = [p for p in sys.path if p.endswith("site-packages")]
    return list(dict.fromkeys([root, *sites]))


def build_capi(out_dir: str | Path) -> Path:
    """Build ``libnpc_sdk.so`` and copy ``npc_sdk.h`` into ``out_dir`` (cffi and the system C compiler)."""
    try:
        import cffi
    except ImportError as e:
        raise NpcSdkError("build-capi needs cffi: pip install 'npc-sdk[capi]'") from e
    import shlex
    import shutil
    import sys
    import sysconfig
    import tempfile

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    types, funcs = _declarations()
    ffi = cffi.FFI()
    ffi.cdef(types)
    ffi.embedding_api(funcs)
    ffi.set_source("_npc_sdk_capi", f'#include "{HEADER.name}"\n', include_dirs=[str(HEADER.parent)])
    ffi.embedding_init_code(
        "from _npc_sdk_capi import ffi, lib\nfrom npc_sdk.runtime.capi import bind\nbind(ffi, lib)\n"
    )
    libdir = sysconfig.get_config_var("LIBDIR")
    with tempfile.TemporaryDirectory() as tmp:
        target = ffi.compile(tmpdir=tmp, target="libnpc_sdk.*", verbose=False)
        built = Path(target)
        dest = out / "libnpc_sdk.so"
        shutil.copy2(built, dest)
    shutil.copy2(HEADER, out / "npc_sdk.h")
    shutil.copy2(HEADER.with_name("npc_contract.h"), out / "npc_contract.h")
    (out / "npc_sdk_env.sh").write_text(
        "# Source this before running a host linked with libnpc_sdk.so: the embedded Python needs its\n"
        "# standard library and the environment where npc-sdk, numpy and onnxruntime are installed.\n"
        f"export PYTHONHOME={shlex.quote(sys.base_prefix)}\n"
        f"export PYTHONPATH={shlex.quote(':'.join(_python_path()))}\n"
        f'export LD_LIBRARY_PATH={shlex.quote(f"{libdir}:{out.resolve()}")}:"${{LD_LIBRARY_PATH:-}}"\n'
    )
    return dest
