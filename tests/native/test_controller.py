"""libnpc_runtime's controller and animation player against the Python runtime (issue: the native
core). The library is built once and loaded with cffi in ABI mode; a sanitizer build runs a driver."""

from __future__ import annotations

import json
import math
import subprocess
import threading
from importlib import resources

import cffi
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from npc_sdk.anim_graph import parse_graph
from npc_sdk.native import build, cdef
from npc_sdk.runtime import CharacterController
from npc_sdk.runtime.controller import ControllerParams

FIELDS = ("time", "x", "y", "z", "yaw", "vx", "vy", "vz", "yaw_rate", "height", "anim_time", "blend_weight")


def _contract() -> dict:
    ref = resources.files("npc_sdk.policies").joinpath("guided.npc.json")
    return json.loads(ref.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    path = build(tmp_path_factory.mktemp("native"))
    ffi = cffi.FFI()
    ffi.cdef(cdef())
    return ffi, ffi.dlopen(str(path))


def _create(native, document: dict | bytes):
    ffi, lib = native
    text = document if isinstance(document, bytes) else json.dumps(document).encode()
    out = ffi.new("npc_controller **")
    rc = lib.npc_controller_create(text, len(text), out)
    if rc != lib.NPC_OK:
        return rc, ffi.string(lib.npc_last_error()).decode()
    return rc, ffi.gc(out[0], lib.npc_controller_destroy)


class Native:
    """The C controller behind the Python controller's step/reset/sync_planar."""

    def __init__(self, native, document: dict | None = None):
        self.ffi, self.lib = native
        rc, self.c = _create(native, document or _contract())
        assert rc == 0, self.c
        self.s = self.ffi.new("npc_controller_state *")

    def step(self, command, support, dt):
        rc = self.lib.npc_controller_step(self.c, command, support, dt, self.s)
        assert rc == 0, self.ffi.string(self.lib.npc_last_error())
        return self.s

    def events(self) -> tuple[str, ...]:
        return tuple(
            _name(self.ffi, self.lib.npc_controller_event_name, self.c, self.s.events[i])
            for i in range(min(self.s.event_count, self.lib.NPC_RT_MAX_EVENTS))
        )


def _name(ffi, query, handle, index) -> str | None:
    """A name through its out-parameter (None for NPC_ERR_RANGE)."""
    out = ffi.new("const char **")
    return ffi.string(out[0]).decode() if query(handle, index, out) == 0 else None


def _same(py, s, native: Native, where: str) -> None:
    for f in FIELDS:
        assert getattr(s, f) == pytest.approx(getattr(py, f), abs=1e-9), f"{where}: {f}"
    assert (bool(s.grounded), s.accepted_command, s.anim_state, s.ticks, s.event_count) == (
        py.grounded,
        py.accepted_command,
        py.anim_state,
        py.ticks,
        len(py.events),
    ), where
    assert native.events() == py.events[: native.lib.NPC_RT_MAX_EVENTS], where
    prev = -1 if py.previous_clip is None else s.previous_state
    assert s.previous_state == prev, where


frames = st.lists(
    st.tuples(
        st.integers(-1, 5),  # command
        st.one_of(st.sampled_from([0.0, 0.25, 0.5, 3.0]), st.floats(-5.0, 40.0)),  # support height
        st.one_of(st.sampled_from([1 / 60, 1 / 30, 0.1]), st.floats(1e-4, 1.0)),  # frame dt
        st.one_of(st.none(), st.tuples(st.floats(-50, 50), st.floats(-50, 50))),  # a host's planar sync
    ),
    min_size=1,
    max_size=200,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    frames=frames,
    pose=st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(0, 10), st.floats(-10, 10)),
)
def test_trajectories_equal_python(native, frames, pose):
    py, c = CharacterController(x=pose[0], y=pose[1], z=pose[2], yaw=pose[3]), Native(native)
    assert c.lib.npc_controller_reset(c.c, *pose, c.s) == 0
    _same(py.step(-1, pose[2], 1e-4), c.step(-1, pose[2], 1e-4), c, "first")
    for i, (command, support, dt, sync) in enumerate(frames):
        if sync is not None:
            py.sync_planar(*sync)
            assert c.lib.npc_controller_sync_planar(c.c, *sync, c.ffi.NULL) == 0
        _same(py.step(command, support, dt), c.step(command, support, dt), c, f"frame {i}")


def _busy_graph() -> dict:
    """A graph that exercises the player: looping clips with several events per tick, "*" and list
    sources, min_time, finished, vz_sign and the none command."""
    return {
        "format": "npc-sdk/anim-graph",
        "version": 1,
        "name": "busy",
        "initial": "a",
        "states": [
            {
                "name": "a",
                "clip": "A",
                "duration": 0.004,
                "loop": True,
                "events": [
                    {"name": "x", "time": 0.5},
                    {"name": "y", "time": 0.5},
                    {"name": "z", "time": 0.0},
                ],
            },
            {
                "name": "b",
                "clip": "B",
                "duration": 0.05,
                "loop": False,
                "locomotion": 0.5,
                "events": [{"name": "jump_impulse", "time": 0.2}, {"name": "x", "time": 1.0}],
            },
            {
                "name": "c",
                "clip": "C",
                "duration": 0.3,
                "loop": True,
                "interruptible": False,
                "events": [{"name": "y", "time": 0.9}],
            },
        ],
        "transitions": [
            {"from": "a", "to": "b", "conditions": {"command": ["jump", "forward"]}, "blend": 0.1},
            {"from": ["b", "a"], "to": "c", "conditions": {"finished": True, "grounded": True}},
            {"from": "*", "to": "a", "conditions": {"min_time": 0.2, "vz_sign": "zero"}, "blend": 0.05},
            {"from": "b", "to": "a", "conditions": {"command": ["none"]}},
        ],
    }


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frames=frames)
def test_a_busy_graph_fires_the_same_events(native, frames):
    doc = _contract()
    doc["anim_graph"] = _busy_graph()
    py, c = CharacterController(graph=parse_graph(doc["anim_graph"])), Native(native, doc)
    for i, (command, support, dt, _) in enumerate(frames):
        _same(py.step(command, support, dt), c.step(command, support, dt), c, f"frame {i}")


def test_other_controller_params(native):
    doc = _contract()
    doc["controller_params"].update(tick=0.01, walk_speed=2.5, gravity=3.0, jump_height=1.2, step_height=0.5)
    params = ControllerParams.from_dict(doc["controller_params"])
    py, c = CharacterController(params), Native(native, doc)
    for k in range(400):
        command = (0, 5, 0, 4, 2, 0)[k // 70 % 6]
        _same(py.step(command, 0.0, 0.033), c.step(command, 0.0, 0.033), c, f"frame {k}")


def _broken(path_and_value):
    doc = _contract()
    node = doc
    *keys, last = path_and_value[0]
    for k in keys:
        node = node[k]
    if path_and_value[1] is KeyError:
        del node[last]
    else:
        node[last] = path_and_value[1]
    return doc


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            (("controller_params", "tick"), 0.0),
            "$.controller_params.tick: is 0 (expected a number in (0.0001, 0.1])",
        ),
        (
            (("controller_params", "gravity"), 1e308),
            "$.controller_params.gravity: is 1e+308 (expected a number in (0, 100])",
        ),
        ((("controller_params", "gravity"), KeyError), "$.controller_params.gravity: missing"),
        ((("controller_params", "spin"), 1.0), "$.controller_params.spin: unknown key"),
        (
            (("controller_params", "eye_height"), 2.0),
            "$.controller_params.eye_height: is above the body height",
        ),
        ((("commands",), []), "$.commands: is empty"),
        (
            (("commands", 2, "name"), "jump"),
            "$.commands[2].name: is not this code's command (expected turn_left)",
        ),
        ((("anim_graph", "states", 1, "duration"), -1), "$.anim_graph.states[1].duration: is -1"),
        ((("anim_graph", "initial"), "sleep"), "$.anim_graph.initial: names an unknown state"),
        ((("anim_graph", "format"), "other"), "$.anim_graph.format: is another format"),
        (
            (("anim_graph", "transitions", 0, "to"), "*"),
            '$.anim_graph.transitions[0].to: "*" is only allowed',
        ),
        (
            (("anim_graph", "states", 0, "loop"), 1),
            "$.anim_graph.states[0].loop: is a number (expected true or false)",
        ),
        ((("anim_graph",), KeyError), "$.anim_graph: is missing (expected an object)"),
    ],
)
def test_a_broken_contract_names_the_field(native, change, message):
    rc, err = _create(native, _broken(change))
    assert rc == native[1].NPC_ERR_CONTRACT
    assert err.startswith(message), err


def test_graph_rules_as_in_python(native):
    from npc_sdk.errors import AnimGraphError

    locked = _busy_graph()
    locked["transitions"].append({"from": "c", "to": "b", "conditions": {"command": ["jump"]}})
    unreachable = _busy_graph()
    unreachable["states"].append({"name": "d", "clip": "D", "duration": 1.0})
    stuck = _busy_graph()
    stuck["transitions"] = [t for t in stuck["transitions"] if t["from"] != "*"]
    blink = _busy_graph()
    blink["states"][0]["duration"] = 1e-12  # a looping state with events: a tick would fire 1e10 of them
    for graph, path in (
        (locked, "transitions[4].conditions.command"),
        (unreachable, "states[3]"),
        (stuck, "states[2]"),
        (blink, "states[0].duration"),
    ):
        with pytest.raises(AnimGraphError, match=path.replace("[", r"\[").replace("]", r"\]")):
            parse_graph(graph)
        doc = _contract()
        doc["anim_graph"] = graph
        rc, err = _create(native, doc)
        assert rc == native[1].NPC_ERR_CONTRACT and err.startswith(f"$.anim_graph.{path}:"), err


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (b"", "JSON line 1 column 1: unexpected end"),
        (b'{"a": 1,}', "JSON line 1 column 9: expected a key string"),
        (b'{\n  "a": [1, 2', "JSON line 2 column 13: expected ',' or ']'"),
        (b'{"a": 1, "a": 2}', "duplicate key"),
        (b'{"a": 01}', "expected ',' or '}'"),
        (b'{"a": 1e999}', "out of the range of a double"),
        (b'{"a": "\\ud800"}', "lone surrogate"),
        (b'{"a": "x\x01"}', "control character"),
        (b"[" * 100 + b"]" * 100, "nested deeper than 64 levels"),
        (b'{"a": tru}', "unexpected character"),
        (b"{} {}", "text after the document"),
        (b"[]", "$: is not an object"),
    ],
)
def test_bad_json_is_refused_with_its_place(native, text, message):
    rc, err = _create(native, text)
    assert rc == native[1].NPC_ERR_CONTRACT
    assert message in err, err


def test_json_strings_and_numbers(native):
    """Escapes, \\u with surrogate pairs, a byte-order mark and exponents read as Python reads them."""
    doc = _contract()
    doc["anim_graph"]["states"][0]["clip"] = 'Idle \u00e9\u6f22\U0001f600 "q" \\ /\t'
    doc["controller_params"]["walk_speed"] = 1.25e0
    text = b"\xef\xbb\xbf" + json.dumps(doc, ensure_ascii=True).encode()
    rc, c = _create(native, text)
    assert rc == 0
    ffi, lib = native
    assert _name(ffi, lib.npc_controller_clip, c, 0) == doc["anim_graph"]["states"][0]["clip"]
    assert _name(ffi, lib.npc_controller_clip, c, 99) is None
    assert (
        "npc_controller_clip: 99 is out of range, expected 0..11" in ffi.string(lib.npc_last_error()).decode()
    )
    assert _name(ffi, lib.npc_controller_state_name, c, -1) is None
    count = ffi.new("int32_t *")
    assert lib.npc_controller_state_count(c, count) == 0 and count[0] == 12
    assert lib.npc_controller_event_count(c, count) == 0 and count[0] == 4
    assert lib.npc_controller_state_count(c, ffi.NULL) == lib.NPC_ERR_ARGUMENT


def test_refused_calls_change_nothing(native):
    ffi, lib = native
    c = Native(native)
    for command in (0, 0, 5, 5, 5):
        c.step(command, 0.0, 0.1)
    before = [getattr(c.s, f) for f in FIELDS]
    refused = [
        lib.npc_controller_step(c.c, 6, 0.0, 0.1, c.s),
        lib.npc_controller_step(c.c, -2, 0.0, 0.1, c.s),
        lib.npc_controller_step(c.c, 0, math.nan, 0.1, c.s),
        lib.npc_controller_step(c.c, 0, 0.0, 0.0, c.s),
        lib.npc_controller_step(c.c, 0, 0.0, 1.01, c.s),
        lib.npc_controller_step(c.c, 0, 0.0, math.inf, c.s),
        lib.npc_controller_reset(c.c, math.nan, 0.0, 0.0, 0.0, c.s),
        lib.npc_controller_sync_planar(c.c, 0.0, math.inf, ffi.NULL),
        lib.npc_controller_sync_planar(c.c, 0.0, 0.0, ffi.new("double[2]", [math.nan, 0.0])),
    ]
    assert refused == [lib.NPC_ERR_RANGE] * len(refused)
    assert ffi.string(lib.npc_last_error()) == b"npc_controller_sync_planar: the velocity is not finite"
    assert lib.npc_controller_state_get(c.c, c.s) == 0
    assert [getattr(c.s, f) for f in FIELDS] == before
    null = ffi.NULL
    assert lib.npc_controller_step(null, 0, 0.0, 0.1, null) == lib.NPC_ERR_ARGUMENT
    assert lib.npc_controller_state_get(c.c, null) == lib.NPC_ERR_ARGUMENT
    assert lib.npc_controller_create(null, 0, ffi.new("npc_controller **")) == lib.NPC_ERR_ARGUMENT
    assert lib.npc_controller_destroy(null) == lib.NPC_OK
    c.step(0, 0.0, 0.1)
    assert ffi.string(lib.npc_last_error()) == b""  # a call that succeeds clears the message


def test_handles_share_nothing_across_threads(native):
    """One handle per thread: four threads drive their own controllers with their own commands and
    each ends where the Python controller with the same commands ends."""
    results, expected = {}, {}

    def run(k: int) -> None:
        c = Native(native)
        for i in range(600):
            c.step((k + i // 50) % 6, 0.0, 1 / 60)
        results[k] = (c.s.x, c.s.y, c.s.z, c.s.yaw)

    threads = [threading.Thread(target=run, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(4):
        py = CharacterController()
        for i in range(600):
            o = py.step((k + i // 50) % 6, 0.0, 1 / 60)
        expected[k] = (o.x, o.y, o.z, o.yaw)
    assert results == expected


def test_under_sanitizers(tmp_path, conformance_script):
    """The conformance driver, built with ASan and UBSan, steps the same script as Python, and its
    refused calls change nothing."""
    driver = build(tmp_path / "san", sanitize=True)
    contract, script, expected = conformance_script
    run = subprocess.run(
        [str(driver), str(contract), str(script)], capture_output=True, text=True, check=False
    )
    assert run.returncode == 0, run.stderr
    out = run.stdout.splitlines()
    assert out.pop(152) == "unchanged"
    assert len(out) == 301
    for o, line in zip(expected, out[1:], strict=True):
        v = line.split()
        got = [float(x) for x in v[:9]]
        want = [o.time, o.x, o.y, o.z, o.yaw, o.vx, o.vy, o.vz, o.yaw_rate]
        assert got == pytest.approx(want, abs=1e-9)
        assert [int(v[9]), int(v[10]), int(v[11]), int(v[14]), int(v[15])] == [
            o.grounded,
            o.accepted_command,
            o.anim_state,
            o.ticks,
            len(o.events),
        ]
    assert run.stderr == ""


def test_parameter_ranges_equal_python(native):
    """The native core refuses exactly the parameter values ControllerParams refuses: each range's
    upper end is taken, and just above it (or at its lower end) is refused."""
    from dataclasses import fields

    from npc_sdk.errors import ConfigError

    for f in fields(ControllerParams):
        lo, hi = f.metadata["range"]
        top = 1.6 if f.name == "eye_height" else hi  # eye_height is also at most body_height (1.8)
        for value, ok in ((top, True), (hi * 1.001, False), (lo, False)):
            doc = _contract()
            doc["controller_params"][f.name] = value
            rc, _ = _create(native, doc)
            try:
                ControllerParams.from_dict(doc["controller_params"])
                py_ok = True
            except ConfigError:
                py_ok = False
            assert (rc == 0) == py_ok == ok, (f.name, value)
