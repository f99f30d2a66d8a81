"""Sensing through the native core from Python: a level file (``spec/level.md``) memory-mapped by
libnpc_runtime, which casts the 30 x 30 images and reads the support heights the reference sim does,
bit for bit. ``NpcGroup.sense_in(level)`` lets a Python host pass positions only, as
``npc_update_sensed`` does for a C host.

The library is found at ``library``, else ``$NPC_SDK_NATIVE_LIB``, else built once from the sources
that ship with npc-sdk (a C99 compiler and make) into ``$NPC_SDK_CACHE`` (``~/.cache/npc-sdk``). It
needs numpy and the standard library's ctypes only.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from npc_sdk.errors import InputError, NpcSdkError
from npc_sdk.runtime.contract import IMAGE_SIZE

__all__ = ["NativeLevel", "native_library"]

_LIB: dict[str, ctypes.CDLL] = {}


def native_library(library: str | Path | None = None) -> ctypes.CDLL:
    """libnpc_runtime, loaded once per path (see the module's docstring for where it is found)."""
    from npc_sdk.native import LIBRARY, build, source_dir

    path = library or os.environ.get("NPC_SDK_NATIVE_LIB")
    if path is None:
        digest = hashlib.sha256()
        for f in sorted(source_dir().rglob("*")):
            if f.suffix in (".c", ".h") or f.name == "Makefile":
                digest.update(f.read_bytes())
        cache = Path(os.environ.get("NPC_SDK_CACHE", Path.home() / ".cache" / "npc-sdk"))
        out = cache / f"native-{digest.hexdigest()[:16]}"
        path = out / LIBRARY
        if not path.exists():
            build(out)
    key = str(path)
    if key not in _LIB:
        lib = ctypes.CDLL(key)
        d, i32, p = ctypes.c_double, ctypes.c_int32, ctypes.c_void_p
        lib.npc_level_load.argtypes = [ctypes.c_char_p, ctypes.POINTER(p)]
        lib.npc_level_destroy.argtypes = [p]
        lib.npc_level_image.argtypes = [p, ctypes.POINTER(d), d, ctypes.POINTER(d), i32, ctypes.POINTER(d), p]
        lib.npc_level_support_height.argtypes = [p, d, d, d, d, i32, ctypes.POINTER(d), ctypes.POINTER(d)]
        lib.npc_level_size.argtypes = [p, ctypes.POINTER(i32), ctypes.POINTER(i32), ctypes.POINTER(d)]
        lib.npc_last_error.restype = ctypes.c_char_p
        _LIB[key] = lib
    return _LIB[key]


def _boxes(boxes) -> tuple[int, ctypes._Pointer | None, np.ndarray | None]:
    if boxes is None or len(boxes) == 0:
        return 0, None, None
    rows = np.ascontiguousarray(boxes, np.float64)
    if rows.ndim != 2 or rows.shape[1] != 7:
        raise InputError(f"boxes have shape {rows.shape}, expected (k, 7): x0, y0, z0, x1, y1, z1, code")
    return len(rows), rows.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), rows


class NativeLevel:
    """A level file, memory-mapped by the native core. Use as a context manager, or :meth:`close`."""

    def __init__(self, path: str | Path, library: str | Path | None = None) -> None:
        self.path = Path(path)
        self._lib = native_library(library)
        handle = ctypes.c_void_p()
        if self._lib.npc_level_load(str(self.path).encode(), ctypes.byref(handle)) != 0:
            raise NpcSdkError(self._lib.npc_last_error().decode())
        self._handle: ctypes.c_void_p | None = handle
        nx, ny, cell = ctypes.c_int32(), ctypes.c_int32(), ctypes.c_double()
        self._lib.npc_level_size(handle, ctypes.byref(nx), ctypes.byref(ny), ctypes.byref(cell))
        self.shape, self.cell = (ny.value, nx.value), cell.value
        self._image = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.uint8)

    @property
    def handle(self) -> ctypes.c_void_p:
        """The ``npc_level *`` (for ``npc_group_set_level`` through a C host's binding)."""
        if self._handle is None:
            raise InputError(f"{self.path}: the level is closed")
        return self._handle

    def _check(self, status: int) -> None:
        if status != 0:
            raise InputError(self._lib.npc_last_error().decode())

    def image(
        self,
        eye: Sequence[float],
        yaw: float,
        goal: Sequence[float] | None = None,
        boxes: np.ndarray | None = None,
    ) -> np.ndarray:
        """The 30 x 30 object codes seen from ``eye`` along ``yaw`` (a view reused by the next call):
        ``goal`` (x, y, z, radius, height) or None, ``boxes`` (k, 7) rows ``x0, y0, z0, x1, y1, z1, code``."""
        e = (ctypes.c_double * 3)(*map(float, eye))
        g = None if goal is None else (ctypes.c_double * 5)(*map(float, goal))
        n, b, _keep = _boxes(boxes)
        out = self._image.ctypes.data_as(ctypes.c_void_p)
        self._check(self._lib.npc_level_image(self.handle, e, float(yaw), g, n, b, out))
        return self._image

    def support_height(
        self, x: float, y: float, z: float, step: float, boxes: np.ndarray | None = None
    ) -> float:
        """The highest walkable top at or below ``z + step`` at (x, y) (boxes stand too), or 0."""
        out = ctypes.c_double()
        n, b, _keep = _boxes(boxes)
        self._check(
            self._lib.npc_level_support_height(
                self.handle, float(x), float(y), float(z), float(step), n, b, out
            )
        )
        return out.value

    def close(self) -> None:
        if self._handle is not None:
            self._lib.npc_level_destroy(self._handle)
            self._handle = None

    def __enter__(self) -> NativeLevel:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        if getattr(self, "_handle", None) is not None:
            self.close()
