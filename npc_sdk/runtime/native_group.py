"""The group of NPCs on the native core, from Python: :class:`NativeNpcGroup` drives libnpc_runtime's
``npc_group`` (``npc_sdk.h``: the policy through onnxruntime's C library, observations, frame stacks,
sampling, routes and every controller in C) through ctypes, so a Python host pays one call a frame
instead of per-NPC Python work. It answers what :class:`~npc_sdk.runtime.NpcGroup` answers (the same
commands and poses for the same sensors: ``tests/native/test_native_group.py``).

:meth:`NativeNpcGroup.update` takes the same sensors as ``NpcGroup.update``;
:meth:`NativeNpcGroup.update_arrays` takes arrays (positions, support heights, touches, images) and
returns the outputs as one numpy structured array: no Python object per NPC. Bound to a
:class:`~npc_sdk.runtime.native_level.NativeLevel` (:meth:`sense_in`), the core senses itself and the
host gives positions only. It needs numpy, ctypes and the onnxruntime wheel (its C library).
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from npc_sdk.errors import ContractError, InputError, NpcSdkError
from npc_sdk.runtime.capi import NPC_MAX_EVENTS
from npc_sdk.runtime.contract import IMAGE_SIZE
from npc_sdk.runtime.native_level import native_library

__all__ = ["OUTPUT", "SENSORS", "NativeNpcGroup"]

PIXELS = IMAGE_SIZE * IMAGE_SIZE


class _Sensors(ctypes.Structure):
    _fields_ = [
        ("x", ctypes.c_double),
        ("y", ctypes.c_double),
        ("z", ctypes.c_double),
        ("support_height", ctypes.c_double),
        ("touch_wall", ctypes.c_int32),
        ("visual", ctypes.c_void_p),
        ("has_velocity", ctypes.c_int32),
        ("vx", ctypes.c_double),
        ("vy", ctypes.c_double),
    ]


class _Body(ctypes.Structure):
    _fields_ = [
        ("x", ctypes.c_double),
        ("y", ctypes.c_double),
        ("touch_wall", ctypes.c_int32),
        ("has_velocity", ctypes.c_int32),
        ("vx", ctypes.c_double),
        ("vy", ctypes.c_double),
    ]


class _Output(ctypes.Structure):
    _fields_ = [
        ("id", ctypes.c_int32),
        ("command", ctypes.c_int32),
        ("decided", ctypes.c_int32),
        ("vx", ctypes.c_double),
        ("vy", ctypes.c_double),
        ("vz", ctypes.c_double),
        ("yaw", ctypes.c_double),
        ("yaw_rate", ctypes.c_double),
        ("x", ctypes.c_double),
        ("y", ctypes.c_double),
        ("z", ctypes.c_double),
        ("grounded", ctypes.c_int32),
        ("anim_state", ctypes.c_int32),
        ("anim_time", ctypes.c_double),
        ("accepted_command", ctypes.c_int32),
        ("reached_goal", ctypes.c_int32),
        ("previous_state", ctypes.c_int32),
        ("blend_weight", ctypes.c_double),
        ("event_count", ctypes.c_int32),
        ("events", ctypes.c_int32 * NPC_MAX_EVENTS),
        ("off_route", ctypes.c_int32),
        ("blocked", ctypes.c_int32),
        ("route_progress", ctypes.c_double),
        ("blocked_at", ctypes.c_double * 3),
    ]


def _dtype(struct: type[ctypes.Structure]) -> np.dtype:
    """The numpy twin of a ctypes structure, field for field at the same offsets."""
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []
    for name, ctype in struct._fields_:  # type: ignore[misc]
        ct: Any = ctype
        names.append(name)
        offsets.append(getattr(struct, name).offset)
        formats.append((np.dtype(ct._type_), ct._length_) if issubclass(ct, ctypes.Array) else np.dtype(ct))
    return np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": ctypes.sizeof(struct)}
    )


SENSORS = _dtype(_Sensors)
"""``npc_sensors`` as a numpy structured dtype."""
OUTPUT = _dtype(_Output)
"""``npc_output`` as a numpy structured dtype: what :meth:`NativeNpcGroup.update_arrays` returns."""
BODY = _dtype(_Body)


_BOUND: set[int] = set()


def _bind(lib: ctypes.CDLL) -> None:
    if id(lib) in _BOUND:
        return
    p, i32, d = ctypes.c_void_p, ctypes.c_int32, ctypes.c_double
    dp, ip = ctypes.POINTER(d), ctypes.POINTER(i32)
    lib.npc_group_create.argtypes = [ctypes.c_char_p, i32, ctypes.c_uint64, ctypes.POINTER(p)]
    lib.npc_group_destroy.argtypes = [p]
    lib.npc_add.argtypes = [p, d, d, d, d, d, d, d, ip]
    lib.npc_add_with_route.argtypes = [p, d, d, d, d, d, d, d, i32, dp, ip, ip]
    lib.npc_remove.argtypes = [p, i32]
    lib.npc_set_route.argtypes = [p, i32, i32, dp, ip]
    lib.npc_deciding.argtypes = [p, i32, ip]
    lib.npc_decision_due.argtypes = [p, ip]
    lib.npc_update.argtypes = [p, d, i32, ip, p, p]
    lib.npc_update_sensed.argtypes = [p, d, i32, ip, p, p]
    lib.npc_group_set_level.argtypes = [p, p]
    lib.npc_set_boxes.argtypes = [p, i32, dp]
    lib.npc_set_phase.argtypes = [p, i32, d]
    _BOUND.add(id(lib))


class NativeNpcGroup:
    """NPCs of one policy on the native core. ``model``: an exported policy (``npc-sdk export``);
    ``library``: libnpc_runtime (see :func:`~npc_sdk.runtime.native_level.native_library`)."""

    def __init__(
        self, model: str | Path, greedy: bool = False, seed: int = 0, library: str | Path | None = None
    ):
        from npc_sdk.native import onnxruntime_library

        self._lib = native_library(library)
        _bind(self._lib)
        if "NPC_ONNXRUNTIME" not in os.environ:
            ort = onnxruntime_library()
            if ort is None:
                raise NpcSdkError("the native group needs onnxruntime's C library: pip install onnxruntime")
            os.environ["NPC_ONNXRUNTIME"] = str(ort)
        handle = ctypes.c_void_p()
        self._check(
            self._lib.npc_group_create(
                str(model).encode(), int(bool(greedy)), int(seed), ctypes.byref(handle)
            )
        )
        self._g: ctypes.c_void_p | None = handle
        self._ids: list[int] = []
        self._level: Any = None
        self._out = np.zeros(0, OUTPUT)
        self._in = np.zeros(0, SENSORS)
        self._bodies = np.zeros(0, BODY)
        self._id_array = np.zeros(0, np.int32)

    def _check(self, status: int) -> None:
        if status != 0:
            message = self._lib.npc_last_error().decode()
            raise (ContractError if status == 3 else InputError)(message)

    @property
    def ids(self) -> list[int]:
        return list(self._ids)

    def add(
        self,
        position: Sequence[float],
        yaw: float,
        goal: Sequence[float],
        route: Any = None,
    ) -> int:
        """A new NPC at ``position`` facing ``yaw`` towards ``goal``; ``route`` a ``runtime.Route``."""
        out = ctypes.c_int32()
        x, y, z = map(float, position)
        gx, gy, gz = map(float, goal)
        if route is None:
            self._check(self._lib.npc_add(self._g, x, y, z, float(yaw), gx, gy, gz, ctypes.byref(out)))
        else:
            w = np.ascontiguousarray(route.waypoints, np.float64)
            k = np.ascontiguousarray(route.kinds, np.int32)
            self._check(
                self._lib.npc_add_with_route(
                    self._g, x, y, z, float(yaw), gx, gy, gz, len(w),
                    w.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                    k.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)), ctypes.byref(out),
                )
            )  # fmt: skip
        self._ids.append(out.value)
        self._id_array = np.array(self._ids, np.int32)
        return out.value

    def remove(self, npc_id: int) -> None:
        self._check(self._lib.npc_remove(self._g, int(npc_id)))
        self._ids.remove(int(npc_id))
        self._id_array = np.array(self._ids, np.int32)

    def set_route(self, npc_id: int, route: Any) -> None:
        w = np.ascontiguousarray(route.waypoints, np.float64)
        k = np.ascontiguousarray(route.kinds, np.int32)
        self._check(
            self._lib.npc_set_route(
                self._g, int(npc_id), len(w), w.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                k.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)),
            )
        )  # fmt: skip

    def set_phase(self, npc_id: int, phase: float) -> None:
        self._check(self._lib.npc_set_phase(self._g, int(npc_id), float(phase)))

    def deciding(self) -> list[int]:
        """The NPCs the next update decides (their images are needed, unless the group senses)."""
        flag = ctypes.c_int32()
        out = []
        for i in self._ids:
            self._check(self._lib.npc_deciding(self._g, i, ctypes.byref(flag)))
            if flag.value:
                out.append(i)
        return out

    def sense_in(self, level: Any, boxes: np.ndarray | None = None) -> None:
        """Sense in ``level`` (a NativeLevel; None: the host senses), with the frame's ``boxes``."""
        self._level = level
        self._check(self._lib.npc_group_set_level(self._g, None if level is None else level.handle))
        self.set_boxes(boxes)

    def set_boxes(self, boxes: np.ndarray | None) -> None:
        rows = np.zeros((0, 7)) if boxes is None else np.ascontiguousarray(boxes, np.float64)
        if rows.ndim != 2 or rows.shape[1] != 7:
            raise InputError(f"boxes have shape {rows.shape}, expected (k, 7)")
        self._check(
            self._lib.npc_set_boxes(self._g, len(rows), rows.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        )

    def _buffers(self, n: int) -> None:
        if len(self._out) != n:
            self._out = np.zeros(n, OUTPUT)
            self._in = np.zeros(n, SENSORS)
            self._bodies = np.zeros(n, BODY)

    def update_arrays(
        self,
        dt: float,
        positions: np.ndarray,
        support: np.ndarray | None = None,
        touch: np.ndarray | None = None,
        images: np.ndarray | None = None,
    ) -> np.ndarray:
        """Advance every NPC (in :attr:`ids` order): ``positions`` (n, 3) feet, ``support`` (n,) heights,
        ``touch`` (n,) wall touches, ``images`` (n, 30, 30) uint8 codes (rows of NPCs not deciding are
        not read). Sensing in a level, give positions (and touches) only. Returns the (n,) outputs
        (:data:`OUTPUT`), a buffer reused by the next call."""
        n = len(self._ids)
        self._buffers(n)
        p = np.asarray(positions, np.float64).reshape(n, 3)
        t = np.zeros(n, np.int32) if touch is None else np.asarray(touch, np.int32).reshape(n)
        ids = self._id_array.ctypes.data_as(ctypes.POINTER(ctypes.c_int32))
        out = self._out.ctypes.data_as(ctypes.c_void_p)
        if self._level is not None:
            b = self._bodies
            b["x"], b["y"], b["touch_wall"] = p[:, 0], p[:, 1], t
            self._check(
                self._lib.npc_update_sensed(
                    self._g, float(dt), n, ids, b.ctypes.data_as(ctypes.c_void_p), out
                )
            )
            return self._out
        if support is None:
            raise InputError("support heights are needed unless the group senses in a level (sense_in)")
        s = self._in
        s["x"], s["y"], s["z"] = p[:, 0], p[:, 1], p[:, 2]
        s["support_height"], s["touch_wall"] = np.asarray(support, np.float64).reshape(n), t
        if images is not None:
            codes = np.ascontiguousarray(images, np.uint8).reshape(n, PIXELS)
            s["visual"] = codes.ctypes.data + np.arange(n, dtype=np.int64) * PIXELS
        else:
            s["visual"] = 0
            codes = None
        self._check(self._lib.npc_update(self._g, float(dt), n, ids, s.ctypes.data_as(ctypes.c_void_p), out))
        del codes  # the images were read during the call
        return self._out

    def update(self, dt: float, sensors: Mapping[int, Mapping[str, object]]) -> dict[int, np.void]:
        """``NpcGroup.update``'s sensors (``position``, ``support_height``, ``touch_wall``, ``visual``);
        returns each NPC's output record (:data:`OUTPUT` fields: ``command``, ``decided``, ``x``, ...)."""
        n = len(self._ids)
        missing = [i for i in self._ids if i not in sensors]
        if missing:
            raise InputError(f"sensors lack NPC {missing[0]}")
        rows = [sensors[i] for i in self._ids]
        positions = np.array([r["position"] for r in rows], np.float64).reshape(n, 3)
        touch = np.array([bool(r.get("touch_wall", False)) for r in rows], np.int32)
        if self._level is not None:
            out = self.update_arrays(dt, positions, touch=touch)
        else:
            support = np.array([r["support_height"] for r in rows], np.float64)
            images = np.zeros((n, IMAGE_SIZE, IMAGE_SIZE), np.uint8)
            due = set(self.deciding())
            for k, (i, r) in enumerate(zip(self._ids, rows, strict=True)):
                visual = r.get("visual")
                if visual is not None:
                    images[k] = np.asarray(visual)
                elif i in due:
                    raise InputError(f"NPC {i}: this update decides, so sensors need its visual image")
            out = self.update_arrays(dt, positions, support, touch, images)
        return {i: out[k] for k, i in enumerate(self._ids)}

    def close(self) -> None:
        if getattr(self, "_g", None) is not None:
            self._lib.npc_group_destroy(self._g)
            self._g = None

    def __del__(self) -> None:
        self.close()
