"""A world as the native core reads it: the level file (``spec/level.md``), written once per scene.

``npc-sdk scene level SCENE -o level.npclevel`` writes the layered heightfield the ray caster walks
(its coarse blocks' height ranges beside it) and what the support-height query reads besides the
spans: the ramps and stairs whose true surface a cell's centre height stands for, and the
flat-topped solids whose outline crosses a cell. ``npc_level_load`` memory-maps it; every array lies
at an 8-byte aligned offset, little-endian, so the file is used as it lies on disk.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from npc_sdk.io import atomic_write
from npc_sdk.sim_reference.raycast import BLOCK, block_ranges
from npc_sdk.sim_reference.scene import DIRECTIONS, Solid
from npc_sdk.sim_reference.world import World

__all__ = ["MAGIC", "VERSION", "level_bytes", "write_level"]

MAGIC = b"NPCLEVEL"
VERSION = 1
ARRAYS = (
    "count",
    "bottom",
    "top",
    "code",
    "block_min",
    "block_max",
    "inclines",
    "incline_index",
    "incline_entries",
    "outlines",
    "outline_points",
    "outline_index",
    "outline_entries",
)
"""The arrays, in file order, each at the offset the header lists (``spec/level.md``)."""
HEADER = struct.Struct("<8sIIIIIIIIIId" + "Q" * len(ARRAYS))
INCLINE = np.dtype(
    [
        *(("x0", "<f8"), ("y0", "<f8"), ("x1", "<f8"), ("y1", "<f8"), ("low", "<f8"), ("top", "<f8")),
        *(("kind", "<i4"), ("up", "<i4"), ("steps", "<i4"), ("pad", "<i4")),
    ]
)
INCLINE_ENTRY = np.dtype([("solid", "<u4"), ("centre", "<f4")])
OUTLINE = np.dtype([("top", "<f8"), ("first", "<u4"), ("count", "<u4")])
UPS = tuple(DIRECTIONS)
"""``up`` as the file codes it: 0 +x, 1 -x, 2 +y, 3 -y."""


def _csr(cells: dict[int, tuple], n: int, entry) -> tuple[np.ndarray, list]:
    index = np.zeros(n + 1, "<u4")
    entries: list = []
    for c in range(n):
        index[c] = len(entries)
        entries.extend(entry(x) for x in cells.get(c, ()))
    index[n] = len(entries)
    return index, entries


def level_bytes(world: World) -> bytes:
    """The level file of ``world``."""
    hf = world.heightfield
    n = hf.nx * hf.ny
    bmin, bmax = block_ranges(hf, BLOCK)
    inclines: list[Solid] = []
    incline_id: dict[int, int] = {}
    for sloped in world.sloped.values():
        for s, _ in sloped:
            if id(s) not in incline_id:
                incline_id[id(s)] = len(inclines)
                inclines.append(s)
    incline_index, incline_entries = _csr(world.sloped, n, lambda e: (incline_id[id(e[0])], e[1]))
    outlines: list[Solid] = []
    outline_id: dict[int, int] = {}
    for crossing in world.edges.values():
        for s in crossing:
            if id(s) not in outline_id:
                outline_id[id(s)] = len(outlines)
                outlines.append(s)
    outline_index, outline_entries = _csr(world.edges, n, lambda s: outline_id[id(s)])
    inc = np.zeros(len(inclines), INCLINE)
    for i, s in enumerate(inclines):
        assert s.rect is not None
        r = s.rect
        inc[i] = (
            r.x0,
            r.y0,
            r.x1,
            r.y1,
            s.low,
            s.top,
            1 if s.kind == "ramp" else 2,
            UPS.index(s.up),
            s.steps,
            0,
        )
    out = np.zeros(len(outlines), OUTLINE)
    points: list[tuple[float, float]] = []
    for i, s in enumerate(outlines):
        out[i] = (s.top, len(points), len(s.polygon))
        points.extend(s.polygon)
    arrays = [
        np.ascontiguousarray(hf.count, "u1"),
        np.ascontiguousarray(hf.bottom, "<f4"),
        np.ascontiguousarray(hf.top, "<f4"),
        np.ascontiguousarray(hf.code, "u1"),
        np.ascontiguousarray(bmin, "<f8"),
        np.ascontiguousarray(bmax, "<f8"),
        inc,
        incline_index,
        np.array(incline_entries, INCLINE_ENTRY),
        out,
        np.array(points, "<f8").reshape(-1, 2),
        outline_index,
        np.array(outline_entries, "<u4"),
    ]
    offsets = []
    pos = HEADER.size + (-HEADER.size % 8)
    for a in arrays:
        offsets.append(pos)
        pos += a.nbytes + (-a.nbytes % 8)
    header = HEADER.pack(
        MAGIC,
        VERSION,
        hf.nx,
        hf.ny,
        hf.layers,
        BLOCK,
        bmin.shape[1],
        bmin.shape[0],
        len(inclines),
        len(outlines),
        len(points),
        float(hf.cell),
        *offsets,
    )
    parts = [header, b"\0" * (-len(header) % 8)]
    for a in arrays:
        raw = a.tobytes()
        parts += [raw, b"\0" * (-len(raw) % 8)]
    return b"".join(parts)


def write_level(world: World, path: str | Path) -> Path:
    """Write ``world``'s level file to ``path`` (a temporary name, then renamed)."""
    data = level_bytes(world)
    return atomic_write(Path(path), lambda tmp: tmp.write_bytes(data))
