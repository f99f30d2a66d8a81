"""The reference world: a layered heightfield of a scene plus a pymunk space of its walls.

The heightfield is a grid of ``cell`` metres; each cell holds up to ``layers`` solid spans
``(bottom, top, object code)`` sorted bottom-up, above the ground floor at z = 0. It answers the
support-height query the controller needs and is what the ray caster traverses. It is built once per
scene and cached on disk (``$NPC_SDK_CACHE``, default ``~/.cache/npc-sdk``); workers memory-map the
cache read-only, so the operating system shares one copy between them.

The pymunk space holds static segments along every solid's vertical faces, each tagged with its z
range. A contact with the agent is processed only when the faces overlap the agent's body between
``feet + step_height`` and ``feet + body_height``: an agent standing on a box is not blocked by it, an
agent under a walkway walks through, and a ledge higher than a step blocks like a wall.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from npc_sdk.errors import SceneError
from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME
from npc_sdk.sim_reference.scene import DIRECTIONS, Scene, Solid

__all__ = ["Heightfield", "Obstacle", "World", "build_heightfield", "cache_dir"]

BUILDER_VERSION = 2
DEFAULT_CELL = 0.5
DEFAULT_LAYERS = 4
MERGE_EPS = 1e-4


def cache_dir() -> Path:
    """Where built heightfields are cached: ``$NPC_SDK_CACHE`` or ``~/.cache/npc-sdk``."""
    return Path(os.environ.get("NPC_SDK_CACHE", Path.home() / ".cache" / "npc-sdk"))


@dataclass(frozen=True)
class Heightfield:
    """Layered heightfield arrays. ``count[iy, ix]`` spans live in ``bottom/top/code[:count, iy, ix]``."""

    cell: float
    nx: int
    ny: int
    count: np.ndarray  # (ny, nx) uint8
    bottom: np.ndarray  # (L, ny, nx) float32
    top: np.ndarray  # (L, ny, nx) float32
    code: np.ndarray  # (L, ny, nx) uint8

    @property
    def layers(self) -> int:
        return self.bottom.shape[0]

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.count, self.bottom, self.top, self.code))

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        return int(math.floor(x / self.cell)), int(math.floor(y / self.cell))

    def spans(self, ix: int, iy: int) -> list[tuple[float, float, int]]:
        """The spans of cell (ix, iy) as (bottom, top, code), bottom-up."""
        if not (0 <= ix < self.nx and 0 <= iy < self.ny):
            return []
        n = int(self.count[iy, ix])
        return [
            (float(self.bottom[k, iy, ix]), float(self.top[k, iy, ix]), int(self.code[k, iy, ix]))
            for k in range(n)
        ]


@dataclass(frozen=True, slots=True)
class Obstacle:
    """An axis-aligned box placed at run time (test-phase random obstacles, props on routes)."""

    x0: float
    y0: float
    x1: float
    y1: float
    bottom: float
    top: float
    code: int = OBJECT_CODE_BY_NAME["obstacle"]
    """The object code rays see on it: ``obstacle``, or as a host may code a crate, ``wall``."""

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    @property
    def row(self) -> tuple[float, ...]:
        """The ray caster's row: ``x0, y0, bottom, x1, y1, top, code``."""
        return (self.x0, self.y0, self.bottom, self.x1, self.y1, self.top, float(self.code))


# ---------------------------------------------------------------------------------------------------
# Rasterisation
# ---------------------------------------------------------------------------------------------------


def _cells_inside(poly: tuple[tuple[float, float], ...], cell: float, nx: int, ny: int):
    """Indices (iy, ix) of cells whose centres lie inside ``poly`` (even-odd rule)."""
    xs = [p[0] for p in poly]
    ys = [p[1] for p in poly]
    ix0 = max(int(math.floor(min(xs) / cell)), 0)
    ix1 = min(int(math.ceil(max(xs) / cell)), nx)
    iy0 = max(int(math.floor(min(ys) / cell)), 0)
    iy1 = min(int(math.ceil(max(ys) / cell)), ny)
    if ix1 <= ix0 or iy1 <= iy0:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    cx = (np.arange(ix0, ix1) + 0.5) * cell
    cy = (np.arange(iy0, iy1) + 0.5) * cell
    gx, gy = np.meshgrid(cx, cy)
    inside = np.zeros(gx.shape, bool)
    n = len(poly)
    for i in range(n):
        (xa, ya), (xb, yb) = poly[i], poly[i - 1]
        crosses = (ya > gy) != (yb > gy)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = xa + (gy - ya) * (xb - xa) / (yb - ya)
        inside ^= crosses & (gx < xint)
    iy, ix = np.nonzero(inside)
    return iy + iy0, ix + ix0


def _solid_tops(s: Solid, iy: np.ndarray, ix: np.ndarray, cell: float) -> np.ndarray:
    if s.kind == "prism":
        return np.full(ix.shape, s.top, np.float64)
    r = s.rect
    assert r is not None
    cx = (ix + 0.5) * cell
    cy = (iy + 0.5) * cell
    ux, uy = DIRECTIONS[s.up]
    if ux:
        frac = (cx - r.x0) / (r.x1 - r.x0) if ux > 0 else (r.x1 - cx) / (r.x1 - r.x0)
    else:
        frac = (cy - r.y0) / (r.y1 - r.y0) if uy > 0 else (r.y1 - cy) / (r.y1 - r.y0)
    frac = np.clip(frac, 0.0, 1.0)
    if s.kind == "ramp":
        return s.low + (s.top - s.low) * frac
    k = np.minimum((frac * s.steps).astype(np.int64), s.steps - 1)
    return s.low + (s.top - s.low) * (k + 1) / s.steps


@njit(cache=True)
def _merge_spans(cells, bottoms, tops, codes, owners, nx, ny, layers, count, out_b, out_t, out_c):
    """Insert spans (sorted by cell, then bottom), merging overlaps.

    Returns the owner (solid index) of the span that overflowed ``layers``, or -1.
    """
    n = cells.shape[0]
    i = 0
    while i < n:
        c = cells[i]
        iy = c // nx
        ix = c - iy * nx
        k = -1
        cur_b = 0.0
        cur_t = 0.0
        cur_c = 0
        while i < n and cells[i] == c:
            b = bottoms[i]
            t = tops[i]
            if k >= 0 and b <= cur_t + 1e-4:
                if t > cur_t:
                    cur_t = t
                    cur_c = codes[i]
            else:
                if k >= 0:
                    out_b[k, iy, ix] = cur_b
                    out_t[k, iy, ix] = cur_t
                    out_c[k, iy, ix] = cur_c
                k += 1
                if k >= layers:
                    return owners[i]
                cur_b = b
                cur_t = t
                cur_c = codes[i]
            i += 1
        out_b[k, iy, ix] = cur_b
        out_t[k, iy, ix] = cur_t
        out_c[k, iy, ix] = cur_c
        count[iy, ix] = k + 1
    return -1


def build_heightfield(scene: Scene, cell: float = DEFAULT_CELL, layers: int = DEFAULT_LAYERS) -> Heightfield:
    """Rasterise a scene's solids into a layered heightfield (cells whose centre is inside a footprint)."""
    nx = int(math.ceil(scene.width / cell))
    ny = int(math.ceil(scene.depth / cell))
    parts_cell, parts_b, parts_t, parts_c, parts_o = [], [], [], [], []
    for o, s in enumerate(scene.solids):
        iy, ix = _cells_inside(s.polygon, cell, nx, ny)
        if ix.size == 0:
            continue
        parts_cell.append(iy * nx + ix)
        parts_b.append(np.full(ix.shape, s.bottom))
        parts_t.append(_solid_tops(s, iy, ix, cell))
        parts_c.append(np.full(ix.shape, s.code, np.uint8))
        parts_o.append(np.full(ix.shape, o, np.int64))
    count = np.zeros((ny, nx), np.uint8)
    out_b = np.zeros((layers, ny, nx), np.float32)
    out_t = np.zeros((layers, ny, nx), np.float32)
    out_c = np.zeros((layers, ny, nx), np.uint8)
    if parts_cell:
        cells = np.concatenate(parts_cell)
        b = np.concatenate(parts_b)
        t = np.concatenate(parts_t)
        order = np.lexsort((b, cells))
        owner = _merge_spans(
            cells[order],
            b[order],
            t[order],
            np.concatenate(parts_c)[order],
            np.concatenate(parts_o)[order],
            nx,
            ny,
            layers,
            count,
            out_b,
            out_t,
            out_c,
        )
        if owner >= 0:
            s = scene.solids[owner]
            raise SceneError(
                f"stacks more than {layers} separate solid layers in one {cell:g} m cell",
                file=scene.source,
                path=s.path,
                expected=f"at most {layers} layers of floors over any point",
            )
    return Heightfield(cell, nx, ny, count, out_b, out_t, out_c)


def _cache_key(scene: Scene, cell: float, layers: int) -> str:
    h = hashlib.sha256()
    h.update(f"{BUILDER_VERSION}|{cell!r}|{layers}|".encode())
    h.update(scene.to_json().encode())
    return h.hexdigest()[:24]


def load_or_build_heightfield(
    scene: Scene, cell: float = DEFAULT_CELL, layers: int = DEFAULT_LAYERS, cache: Path | bool | None = True
) -> Heightfield:
    """The scene's heightfield from the cache (memory-mapped, read-only); built and cached if missing."""
    if cache is False or cache is None:
        return build_heightfield(scene, cell, layers)
    root = cache_dir() if cache is True else Path(cache)
    d = root / f"heightfield-{_cache_key(scene, cell, layers)}"
    names = ("count", "bottom", "top", "code")
    if all((d / f"{n}.npy").exists() for n in names):
        arrays = {n: np.load(d / f"{n}.npy", mmap_mode="r") for n in names}
        ny, nx = arrays["count"].shape
        return Heightfield(cell, nx, ny, **arrays)
    hf = build_heightfield(scene, cell, layers)
    tmp = root / f".tmp-{d.name}-{os.getpid()}"
    tmp.mkdir(parents=True, exist_ok=True)
    for n in names:
        np.save(tmp / f"{n}.npy", getattr(hf, n))
    try:
        tmp.rename(d)
    except OSError:  # another worker won the race: its copy is identical
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    return load_or_build_heightfield(scene, cell, layers, root)


# ---------------------------------------------------------------------------------------------------
# Walls for pymunk: vertical faces with a z range
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Face:
    """A vertical face: segment (a, b) from ``bottom`` to ``top``."""

    ax: float
    ay: float
    bx: float
    by: float
    bottom: float
    top: float
    below: float = -math.inf
    """A stair's riser: the height of the tread in front of it. A riser within a step of its tread is
    walked, however high the feet stand below it (two treads ahead, say, when a tread is narrower
    than the body). -inf for every other face."""


def solid_faces(s: Solid, piece: float = 0.25) -> list[Face]:
    """The vertical faces of a solid, split so that each piece's top is the highest surface along it."""
    if s.kind == "prism":
        p = s.polygon
        return [Face(*p[i - 1], *p[i], s.bottom, s.top) for i in range(len(p))]
    r = s.rect
    assert r is not None
    ux, uy = DIRECTIONS[s.up]
    faces: list[Face] = []
    # Work in (u along the rise, v across) coordinates of the rectangle.
    if ux:
        u0, u1, v0, v1 = (r.x0, r.x1, r.y0, r.y1)
    else:
        u0, u1, v0, v1 = (r.y0, r.y1, r.x0, r.x1)
    forward = (ux if ux else uy) > 0

    def point(u: float, v: float) -> tuple[float, float]:
        return (u, v) if ux else (v, u)

    def height_at(u: float) -> float:
        frac = (u - u0) / (u1 - u0) if forward else (u1 - u) / (u1 - u0)
        frac = min(max(frac, 0.0), 1.0)
        if s.kind == "ramp":
            return s.low + (s.top - s.low) * frac
        k = min(int(frac * s.steps + 1e-9), s.steps - 1)
        return s.low + (s.top - s.low) * (k + 1) / s.steps

    if s.kind == "stairs":
        edges = [u0 + (u1 - u0) * k / s.steps for k in range(s.steps + 1)]
    else:
        n = max(1, int(math.ceil((u1 - u0) / piece)))
        edges = [u0 + (u1 - u0) * k / n for k in range(n + 1)]
    for a, b in itertools.pairwise(edges):
        mid = 0.5 * (a + b)
        top = max(height_at(a + 1e-9), height_at(b - 1e-9)) if s.kind == "ramp" else height_at(mid)
        for v in (v0, v1):
            faces.append(Face(*point(a, v), *point(b, v), s.bottom, top))
        if s.kind == "stairs":  # the riser at the low side of this tread
            lo = a if forward else b
            tread = height_at(mid)
            riser = (s.top - s.low) / s.steps
            faces.append(Face(*point(lo, v0), *point(lo, v1), s.bottom, tread, tread - riser))
    low_u, high_u = (u0, u1) if forward else (u1, u0)
    if s.kind == "ramp" and s.low > s.bottom:
        faces.append(Face(*point(low_u, v0), *point(low_u, v1), s.bottom, s.low))
    faces.append(Face(*point(high_u, v0), *point(high_u, v1), s.bottom, s.top))
    return faces


# ---------------------------------------------------------------------------------------------------
# The world
# ---------------------------------------------------------------------------------------------------


@dataclass
class World:
    """A scene's heightfield, faces and metadata: what one process needs to simulate agents in it.

    Build with :meth:`from_scene`. The pymunk space is created per agent body by
    :class:`~npc_sdk.sim_reference.body.AgentBody`, from :attr:`faces`.
    """

    scene: Scene
    heightfield: Heightfield
    faces: list[Face] = field(repr=False)
    sloped: dict[int, tuple[tuple[Solid, float], ...]] = field(default_factory=dict, repr=False)
    """Cells (``iy * nx + ix``) under a ramp or stairs: each such solid with its height at the cell's
    centre (what the heightfield holds), so :meth:`support_height` can read the true surface."""
    edges: dict[int, tuple[Solid, ...]] = field(default_factory=dict, repr=False)
    """Cells an edge of a flat-topped solid (box, wall, slab, building) crosses: the solids, so that
    :meth:`support_height` stands the feet on a top the cell's centre misses (a box whose side lies
    off the 0.5 m grid holds up feet past its cells)."""

    @classmethod
    def from_scene(
        cls,
        scene: Scene,
        cell: float = DEFAULT_CELL,
        layers: int = DEFAULT_LAYERS,
        cache: Path | bool | None = True,
    ) -> World:
        hf = load_or_build_heightfield(scene, cell, layers, cache)
        faces = [f for s in scene.solids for f in solid_faces(s)]
        faces.extend(_boundary_faces(scene))
        return cls(scene, hf, faces, _sloped_cells(scene, hf), _edge_cells(scene, hf))

    def support_height(
        self, x: float, y: float, z: float, step: float, obstacles: tuple[Obstacle, ...] = ()
    ) -> float:
        """The highest walkable top at or below ``z + step`` at (x, y): a span top, an obstacle top or 0.

        Over ramps and stairs the top is the solid's true surface at (x, y), not its height at the
        cell's centre: a stair's riser is met where it stands, so risers up to ``step`` are walked
        however many of them fall in one cell."""
        hf = self.heightfield
        limit = z + step
        best = 0.0
        ix = int(x // hf.cell)
        iy = int(y // hf.cell)
        if 0 <= ix < hf.nx and 0 <= iy < hf.ny:
            top = hf.top
            sloped = self.sloped.get(iy * hf.nx + ix)
            for k in range(int(hf.count[iy, ix])):
                t = float(top[k, iy, ix])
                if sloped is not None:
                    for solid, centre in sloped:
                        if abs(t - centre) < 1e-4:  # this span's top is that solid's surface
                            t = solid.surface(x, y)  # its true surface (at its edge beside it)
                            break
                if best < t <= limit:
                    best = t
            for solid in self.edges.get(iy * hf.nx + ix, ()):
                t = solid.top
                if best < t <= limit and _inside(solid.polygon, x, y):
                    best = t
        for o in obstacles:
            if o.contains(x, y) and best < o.top <= limit:
                best = o.top
        return best


def _sloped_cells(scene: Scene, hf: Heightfield) -> dict[int, tuple[tuple[Solid, float], ...]]:
    """The cells under each ramp and stairs, with the solid and its surface at the cell's centre."""
    out: dict[int, list[tuple[Solid, float]]] = {}
    for s in scene.solids:
        if s.kind not in ("ramp", "stairs"):
            continue
        iy, ix = _cells_inside(s.polygon, hf.cell, hf.nx, hf.ny)
        tops = _solid_tops(s, iy, ix, hf.cell)
        for c, t in zip((iy * hf.nx + ix).tolist(), tops.tolist(), strict=True):
            out.setdefault(c, []).append((s, float(np.float32(t))))
    return {c: tuple(v) for c, v in out.items()}


def _edge_cells(scene: Scene, hf: Heightfield) -> dict[int, tuple[Solid, ...]]:
    """The cells each flat-topped solid's outline crosses (cells along each edge, sampled finely)."""
    out: dict[int, list[Solid]] = {}
    cell = hf.cell
    for s in scene.solids:
        if s.kind != "prism":
            continue
        poly = s.polygon
        cells: set[int] = set()
        for (ax, ay), (bx, by) in zip(poly, poly[1:] + poly[:1], strict=True):
            n = max(1, math.ceil(math.hypot(bx - ax, by - ay) / (cell / 4)))
            for k in range(n + 1):
                x, y = ax + (bx - ax) * k / n, ay + (by - ay) * k / n
                ix, iy = int(x // cell), int(y // cell)
                for jx in (ix - 1, ix, ix + 1):  # a side on a cell's edge touches both cells
                    for jy in (iy - 1, iy, iy + 1):
                        if (
                            0 <= jx < hf.nx
                            and 0 <= jy < hf.ny
                            and abs((jx + 0.5) * cell - x) <= cell
                            and (abs((jy + 0.5) * cell - y) <= cell)
                        ):
                            cells.add(jy * hf.nx + jx)
        for c in cells:
            out.setdefault(c, []).append(s)
    return {c: tuple(v) for c, v in out.items()}


def _inside(poly: tuple[tuple[float, float], ...], x: float, y: float) -> bool:
    """Whether (x, y) lies inside the polygon (even-odd rule)."""
    inside = False
    n = len(poly)
    for i in range(n):
        (xa, ya), (xb, yb) = poly[i], poly[i - 1]
        if (ya > y) != (yb > y) and x < xa + (y - ya) * (xb - xa) / (yb - ya):
            inside = not inside
    return inside


def _boundary_faces(scene: Scene) -> list[Face]:
    w, d, h = scene.width, scene.depth, scene.height + 10.0
    return [
        Face(0, 0, w, 0, -10.0, h),
        Face(w, 0, w, d, -10.0, h),
        Face(w, d, 0, d, -10.0, h),
        Face(0, d, 0, 0, -10.0, h),
    ]
