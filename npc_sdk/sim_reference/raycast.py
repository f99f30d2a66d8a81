"""The visual sensor: a 30 x 30 ray-cast image of object codes (paper Fig. 6, ``spec/observation.md``).

Rays leave the eyes through a symmetric 90-degree perspective frustum looking level along the
forward vector. Each is tested analytically against the ground plane, the goal cylinder and the
run-time obstacle boxes, and against the layered heightfield by a 2-D DDA: the rays of one image
column share their horizontal direction, so the column walks the cells once (4 m blocks that no ray's
z range meets are skipped whole) and tests each cell's spans against every ray of the column still
looking, each with its own z interval there. :func:`cast_image_reference` marches rays in fine
steps instead; tests hold the two equal.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from npc_sdk.runtime.contract import DEFAULT_MAX_RANGE, FIELD_OF_VIEW, IMAGE_SIZE, OBJECT_CODE_BY_NAME
from npc_sdk.sim_reference.world import Heightfield

__all__ = ["RaySensor", "camera_directions", "cast_image_reference"]

GROUND = OBJECT_CODE_BY_NAME["ground"]
GOAL = OBJECT_CODE_BY_NAME["goal"]
OBSTACLE = OBJECT_CODE_BY_NAME["obstacle"]
INF = np.inf
BLOCK = 8
"""Cells per side of the coarse blocks the ray caster skips (8 x 0.5 m = 4 m)."""


def block_ranges(hf: Heightfield, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Lowest span bottom and highest span top per block of ``block`` x ``block`` cells (empty: inf, -inf)."""
    layer = np.arange(hf.layers)[:, None, None]
    used = layer < np.asarray(hf.count)[None]
    lo = np.where(used, hf.bottom, np.inf).min(axis=0)
    hi = np.where(used, hf.top, -np.inf).max(axis=0)
    nby, nbx = -(-hf.ny // block), -(-hf.nx // block)
    pad_lo = np.full((nby * block, nbx * block), np.inf)
    pad_hi = np.full((nby * block, nbx * block), -np.inf)
    pad_lo[: hf.ny, : hf.nx] = lo
    pad_hi[: hf.ny, : hf.nx] = hi
    bmin = pad_lo.reshape(nby, block, nbx, block).min(axis=(1, 3))
    bmax = pad_hi.reshape(nby, block, nbx, block).max(axis=(1, 3))
    return bmin, bmax


def camera_directions(size: int = IMAGE_SIZE, fov: float = FIELD_OF_VIEW) -> np.ndarray:
    """Unit ray directions in the camera frame (forward, left, up), shape (size, size, 3), [row, col]."""
    k = math.tan(fov / 2)
    centres = (np.arange(size) + 0.5) * 2 / size
    u = 1 - centres  # col 0 looks left (+left)
    v = 1 - centres  # row 0 looks up
    d = np.empty((size, size, 3))
    d[..., 0] = 1.0
    d[..., 1] = k * u[None, :]
    d[..., 2] = k * v[:, None]
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


@njit(cache=True, inline="always", error_model="numpy")
def _ray_cylinder(ox, oy, oz, dx, dy, dz, cx, cy, cz, radius, height):
    """Entry distance of a ray into a vertical cylinder (base centre cx, cy, cz), or inf."""
    best = INF
    px = ox - cx
    py = oy - cy
    a = dx * dx + dy * dy
    c = px * px + py * py - radius * radius
    if a > 1e-12:
        b = px * dx + py * dy
        disc = b * b - a * c
        if disc >= 0.0:
            t = (-b - math.sqrt(disc)) / a
            if t < 0.0 and c <= 0.0:
                t = 0.0  # the origin is inside the infinite cylinder
            if t >= 0.0:
                z = oz + dz * t
                if cz <= z <= cz + height:
                    best = t
    if abs(dz) > 1e-12:  # the caps: the bottom one from below, the top one from above
        t = ((cz if dz > 0.0 else cz + height) - oz) / dz
        if 0.0 <= t < best:
            qx = px + dx * t
            qy = py + dy * t
            if qx * qx + qy * qy <= radius * radius:
                best = t
    return best


@njit(cache=True, inline="always", error_model="numpy")
def _slab(o, d, lo, hi, tmin, tmax):
    """Clip [tmin, tmax] to the slab lo <= o + d t <= hi along one axis (empty: tmin > tmax)."""
    if abs(d) < 1e-12:
        if o < lo or o > hi:
            return 1.0, 0.0
        return tmin, tmax
    ta = (lo - o) / d
    tb = (hi - o) / d
    if ta > tb:
        ta, tb = tb, ta
    return max(tmin, ta), min(tmax, tb)


@njit(cache=True, inline="always", error_model="numpy")
def _ray_box(ox, oy, oz, dx, dy, dz, x0, y0, z0, x1, y1, z1):
    """Entry distance of a ray into an axis-aligned box (slab method), or inf."""
    tmin, tmax = _slab(ox, dx, x0, x1, 0.0, INF)
    tmin, tmax = _slab(oy, dy, y0, y1, tmin, tmax)
    tmin, tmax = _slab(oz, dz, z0, z1, tmin, tmax)
    return tmin if tmin <= tmax else INF


@njit(cache=True, inline="always", error_model="numpy")
def _setup(o, d, t_start, size):
    """DDA set-up along one axis: (index, step, next boundary t, t per cell) from the point at t_start."""
    i = int(math.floor((o + d * (t_start + 1e-7)) / size))
    if d > 0.0:
        return i, 1, ((i + 1) * size - o) / d, size / d
    if d < 0.0:
        return i, -1, (i * size - o) / d, -size / d
    return i, 0, INF, INF


@njit(cache=True, inline="always", error_model="numpy")
def _analytic(ox, oy, oz, dx, dy, dz, max_range, goal, obstacles):
    """The nearest of the ground plane, the goal cylinder and the boxes along one ray, within
    ``max_range``: (distance, code; 0 for none)."""
    t_best = max_range
    code_best = 0
    if dz < 0.0:
        tg = -oz / dz
        if tg < t_best:
            t_best = tg
            code_best = GROUND
    if goal[5] > 0.0:
        t = _ray_cylinder(ox, oy, oz, dx, dy, dz, goal[0], goal[1], goal[2], goal[3], goal[4])
        if t < t_best:
            t_best = t
            code_best = GOAL
    for k in range(obstacles.shape[0]):
        o = obstacles[k]
        t = _ray_box(ox, oy, oz, dx, dy, dz, o[0], o[1], o[2], o[3], o[4], o[5])
        if t < t_best:
            t_best = t
            code_best = int(o[6])
    return t_best, code_best


@njit(cache=True, inline="always", error_model="numpy")
def _cell(active, n_active, best, hit, slope, oz, c0, c1, n, bottom, top, code, ix, iy):
    """Test the column's rows still looking against the ``n`` spans of cell (ix, iy), crossed between
    horizontal metres c0 and c1; a row that hits (or is past its nearest hit) stops looking. Returns
    the rows still looking."""
    j = 0
    while j < n_active:
        r = active[j]
        if c0 >= best[r]:  # past its nearest hit: this row is final
            n_active -= 1
            active[j] = active[n_active]
            continue
        sl = slope[r]
        ca = oz + sl * c0
        cb = oz + sl * min(c1, best[r])
        lo = min(ca, cb)
        hi = max(ca, cb)
        found = False
        for k in range(n):
            b = bottom[k, iy, ix]
            tp = top[k, iy, ix]
            if hi >= b and lo <= tp:
                if b <= ca <= tp:
                    th = c0
                elif ca > tp:
                    th = c0 + (tp - ca) / sl
                else:
                    th = c0 + (b - ca) / sl
                if th < best[r]:
                    best[r] = th
                    hit[r] = code[k, iy, ix]
                    found = True
        if found:
            n_active -= 1
            active[j] = active[n_active]
        else:
            j += 1
    return n_active


@njit(cache=True, inline="always", error_model="numpy")
def _block_meets(active, n_active, best, slope, oz, s0, s1, lo_b, hi_b):
    """Whether any row still looking passes through the block's height range [lo_b, hi_b] between s0
    and s1, the farthest of their nearest hits, and the rows still looking (those past their nearest
    hit dropped)."""
    meets = False
    reach = 0.0
    j = 0
    while j < n_active:
        r = active[j]
        if s0 >= best[r]:  # past its nearest hit: this row is final
            n_active -= 1
            active[j] = active[n_active]
            continue
        reach = max(reach, best[r])
        if not meets:
            za = oz + slope[r] * s0
            zb = oz + slope[r] * min(s1, best[r])
            meets = min(za, zb) <= hi_b and max(za, zb) >= lo_b
        j += 1
    return meets, reach, n_active


@njit(cache=True, inline="always", error_model="numpy")
def _walk(
    active, n_active, best, hit, slope, ox, oy, oz, ex, ey, reach,
    count, bottom, top, code, cell, nx, ny, bmin, bmax, block, nbx, nby,
):  # fmt: skip
    """Two-level DDA along the column's horizontal direction (ex, ey), in horizontal metres up to the
    farthest analytic hit: blocks of ``block`` cells whose span range no row's z range meets are skipped
    whole, the others walked cell by cell (:func:`_cell`)."""
    size = cell * block
    bx, sbx, tbx, dbx = _setup(ox, ex, 0.0, size)
    by, sby, tby, dby = _setup(oy, ey, 0.0, size)
    s0 = 0.0
    while s0 < reach and n_active > 0:
        s1 = min(tbx, tby, reach)
        if 0 <= bx < nbx and 0 <= by < nby:
            meets, reach, n_active = _block_meets(
                active, n_active, best, slope, oz, s0, s1, bmin[by, bx], bmax[by, bx]
            )
            s1 = min(s1, reach)
            if meets:
                ix, sx, tmx, tdx = _setup(ox, ex, s0, cell)
                iy, sy, tmy, tdy = _setup(oy, ey, s0, cell)
                c0 = s0
                while c0 < s1 and n_active > 0:
                    c1 = min(tmx, tmy, s1)
                    if 0 <= ix < nx and 0 <= iy < ny:
                        n = count[iy, ix]
                        if n > 0:
                            n_active = _cell(
                                active, n_active, best, hit, slope, oz, c0, c1, n, bottom, top, code, ix, iy
                            )
                    if tmx < tmy:
                        ix += sx
                        c0 = tmx
                        tmx += tdx
                    else:
                        iy += sy
                        c0 = tmy
                        tmy += tdy
        elif (
            (bx < 0 and sbx <= 0)
            or (bx >= nbx and sbx >= 0)
            or (by < 0 and sby <= 0)
            or (by >= nby and sby >= 0)
        ):
            break  # left the grid for good
        if tbx < tby:
            bx += sbx
            s0 = tbx
            tbx += dbx
        else:
            by += sby
            s0 = tby
            tby += dby


@njit(cache=True, error_model="numpy")
def _cast(
    out, dist, dirs, ox, oy, oz, yaw, max_range, count, bottom, top, code, cell, nx, ny, goal, obstacles,
    bmin, bmax, block, nbx, nby,
):  # fmt: skip
    """The image: per column, each row's analytic hit (:func:`_analytic`), then one walk of the grid
    (:func:`_walk`) that every row of the column shares (their horizontal direction is one). The
    helpers are inlined: one numba function per image (a call that takes arrays costs reference
    counts)."""
    cy_ = math.cos(yaw)
    sy_ = math.sin(yaw)
    rows, cols = out.shape
    # Per row of one column: horizontal length of the ray's unit direction, rise per metre walked
    # horizontally, the nearest hit so far (horizontal metres) and its code; the rows still looking.
    hn = np.empty(rows)
    slope = np.empty(rows)
    best = np.empty(rows)
    hit = np.empty(rows, np.int64)
    active = np.empty(rows, np.int64)
    for q in range(cols):
        f0 = dirs[0, q, 0]
        l0 = dirs[0, q, 1]
        h0 = math.sqrt(f0 * f0 + l0 * l0)
        ex = (f0 * cy_ - l0 * sy_) / h0
        ey = (f0 * sy_ + l0 * cy_) / h0
        n_active = 0
        reach = 0.0
        for r in range(rows):
            f = dirs[r, q, 0]
            lf = dirs[r, q, 1]
            dz = dirs[r, q, 2]
            h = math.sqrt(f * f + lf * lf)
            hn[r] = h
            slope[r] = dz / h
            t_best, code_best = _analytic(
                ox, oy, oz, f * cy_ - lf * sy_, f * sy_ + lf * cy_, dz, max_range, goal, obstacles
            )
            out[r, q] = code_best
            dist[r, q] = t_best if code_best else max_range
            best[r] = t_best * h
            hit[r] = -1
            active[n_active] = r
            n_active += 1
            reach = max(reach, best[r])
        _walk(
            active, n_active, best, hit, slope, ox, oy, oz, ex, ey, reach,
            count, bottom, top, code, cell, nx, ny, bmin, bmax, block, nbx, nby,
        )  # fmt: skip
        for r in range(rows):
            if hit[r] >= 0:
                out[r, q] = hit[r]
                dist[r, q] = best[r] / hn[r]


def box_rows(obstacles) -> np.ndarray:
    """Boxes as the caster reads them: (k, 7) rows ``x0, y0, z0, x1, y1, z1, code``; (k, 6) rows are
    coded ``obstacle``."""
    obs = np.asarray(obstacles, np.float64)
    if obs.ndim == 2 and obs.shape[1] == 6:
        obs = np.concatenate([obs, np.full((len(obs), 1), float(OBSTACLE))], axis=1)
    if obs.ndim != 2 or obs.shape[1] != 7:
        raise ValueError(f"obstacles have shape {obs.shape}, expected (k, 6) or (k, 7) boxes")
    return np.ascontiguousarray(obs)


class RaySensor:
    """Casts the 30 x 30 object-code image for a heightfield.

    Args:
        heightfield: the world's layered heightfield.
        max_range: rays that hit nothing within this distance (m) see ``none``.
        size, fov: image size and field of view (the contract's 30 and 90 degrees by default).
    """

    def __init__(
        self,
        heightfield: Heightfield,
        max_range: float = DEFAULT_MAX_RANGE,
        size: int = IMAGE_SIZE,
        fov: float = FIELD_OF_VIEW,
    ) -> None:
        if not (math.isfinite(max_range) and max_range > 0):
            raise ValueError(f"max_range is {max_range}, expected metres > 0")
        self.hf = heightfield
        self.max_range = float(max_range)
        self.dirs = camera_directions(size, fov)
        self.codes = np.zeros((size, size), np.uint8)
        self.distances = np.zeros((size, size), np.float64)
        self._no_obstacles = np.zeros((0, 7))
        self._bmin, self._bmax = block_ranges(heightfield, BLOCK)
        hf = heightfield
        self._grid = (hf.count, hf.bottom, hf.top, hf.code, float(hf.cell), int(hf.nx), int(hf.ny))
        self._blocks = (self._bmin, self._bmax, BLOCK, int(self._bmin.shape[1]), int(self._bmin.shape[0]))
        self._goal = np.zeros(6)

    def cast(
        self,
        eye: tuple[float, float, float],
        yaw: float,
        goal: tuple[float, float, float, float, float] | None = None,
        obstacles: np.ndarray | None = None,
    ) -> np.ndarray:
        """Object codes seen from ``eye`` looking along ``yaw``; (size, size) uint8, reused between calls.

        Args:
            goal: (x, y, z, radius, height) of the goal cylinder, or None.
            obstacles: (k, 6) boxes ``x0, y0, z0, x1, y1, z1`` (seen as ``obstacle``), or (k, 7) with
                each box's object code last, or None.
        """
        g = self._goal
        if goal is None:
            g[5] = 0.0
        else:
            g[0], g[1], g[2], g[3], g[4] = goal
            g[5] = 1.0
        obs = self._no_obstacles if obstacles is None or len(obstacles) == 0 else box_rows(obstacles)
        _cast(
            self.codes,
            self.distances,
            self.dirs,
            float(eye[0]),
            float(eye[1]),
            float(eye[2]),
            float(yaw),
            self.max_range,
            *self._grid,
            g,
            obs,
            *self._blocks,
        )
        return self.codes


def cast_image_reference(
    hf: Heightfield,
    eye: tuple[float, float, float],
    yaw: float,
    goal: tuple[float, float, float, float, float] | None = None,
    obstacles: np.ndarray | None = None,
    max_range: float = DEFAULT_MAX_RANGE,
    step: float = 0.005,
) -> np.ndarray:
    """Brute force: march every ray in ``step`` metres and report the first solid point's code."""
    dirs = camera_directions()
    c, s = math.cos(yaw), math.sin(yaw)
    world = np.stack(
        [dirs[..., 0] * c - dirs[..., 1] * s, dirs[..., 0] * s + dirs[..., 1] * c, dirs[..., 2]], -1
    )
    out = np.zeros(dirs.shape[:2], np.uint8)
    found = np.zeros(dirs.shape[:2], bool)
    obs = np.zeros((0, 7)) if obstacles is None or len(obstacles) == 0 else box_rows(obstacles)
    bottom, top, code, count = (np.asarray(a) for a in (hf.bottom, hf.top, hf.code, hf.count))
    for t in np.arange(0.0, max_range + step / 2, step):
        p = np.asarray(eye)[None, None, :] + world * t
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        code_here = np.zeros(out.shape, np.uint8)
        ix = np.floor(x / hf.cell).astype(int)
        iy = np.floor(y / hf.cell).astype(int)
        inside = (ix >= 0) & (ix < hf.nx) & (iy >= 0) & (iy < hf.ny)
        ixc, iyc = np.clip(ix, 0, hf.nx - 1), np.clip(iy, 0, hf.ny - 1)
        n = np.where(inside, count[iyc, ixc], 0)
        for k in range(hf.layers):
            hitk = (n > k) & (z >= bottom[k, iyc, ixc]) & (z <= top[k, iyc, ixc]) & (code_here == 0)
            code_here[hitk] = code[k, iyc, ixc][hitk]
        code_here[(code_here == 0) & (z <= 0.0)] = GROUND
        if goal is not None:
            gx, gy, gz, gr, gh = goal
            ing = ((x - gx) ** 2 + (y - gy) ** 2 <= gr * gr) & (z >= gz) & (z <= gz + gh)
            code_here[ing] = GOAL
        for o in obs:
            ino = (x >= o[0]) & (x <= o[3]) & (y >= o[1]) & (y <= o[4]) & (z >= o[2]) & (z <= o[5])
            code_here[ino] = int(o[6])
        new = (~found) & (code_here > 0)
        out[new] = code_here[new]
        found |= new
        if found.all():
            break
    return out
