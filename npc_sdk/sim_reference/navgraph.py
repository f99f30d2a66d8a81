"""The layered walkable graph of a world, with jump links: reachability for tasks, shortest paths for SPL.

A node is a walkable surface in a heightfield cell: the ground (level 0) or the top of span k
(level k + 1), when there is headroom for the body above it. Edges join 4-neighbour cells (and
diagonal neighbours for walking, when neither cell beside the diagonal is in the way):

- **walk**: the height changes by at most ``step_height``, and a step up is not a side step onto a
  slope whose surface beside the landing cell, across the move, rises past the step (the body's
  width would meet that higher face);
- **drop**: the neighbour is lower by more than that (the agent falls);
- **jump up**: the neighbour is higher by at most ``jump_reach`` (a jump, paper Fig. 11 "jumping
  stairs");
- **jump across**: a straight forward jump over 1-2 lower cells to a surface at most ``jump_reach``
  higher, when nothing on the way is higher than the jump clears.

Costs are metres walked; a jump link costs its horizontal length plus ``jump_penalty`` metres.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from npc_sdk.runtime.controller import ControllerParams
from npc_sdk.sim_reference.world import Obstacle, World

if TYPE_CHECKING:
    from npc_sdk.sim_reference.scene import Scene

__all__ = ["AVOID_COST", "SearchResult", "WalkGraph", "action_edges", "check_scene_runs"]

UNREACHABLE = np.float32(np.inf)
MIN_JUMP_TREAD = 0.98
"""Metres of tread that stairs whose risers need a jump must have for the graph to climb them: the
controller's forward jump needs the run-up. Measured with the A* follower over 6 approaches each
(risers 0.3-0.5 m): treads of 1 m climbed 6 of 6, 0.9 m 0-3 of 6, 0.8 m none (docs/benchmarks.md)."""
JUMP_EDGE = 0.5
"""Metres from the sides of jump stairs within which their treads are not jumped onto: a forward jump
drifts, and from an edge row it falls off the side (A* on 2 m wide 0.3 m jump stairs: 4 misses in 60
hard tasks with the edge rows, none without)."""
JUMP_FREE, JUMP_ALONG_X, JUMP_ALONG_Y, NO_JUMP = 0.0, 1.0, 2.0, 3.0
"""The jump rule of a node (``WalkGraph.foot[2]``): jumped onto from any side; only along x or y (the
treads of jump stairs, up their rise, not from their sides); never (jump stairs whose treads are
shorter than ``MIN_JUMP_TREAD``)."""
SLOPE_SIDE = 0.05
"""Metres under the step that a slope beside the landing of a side step onto it must stay: a ramp's
side face is as tall as its highest point along each 0.25 m piece, and the body touches it over its
width (A* stepped onto 1.5 m ramps from their side at 0.27 m beside the landing and stuck)."""
MAX_DROP = 6.0
"""Metres a drop link falls at most: an upper floor, a terrace, a walkway; not a tower's roof."""
BOX_SLACK = 0.05
"""A box blocks a node when it comes within ``body_radius - BOX_SLACK`` of the cell's centre: the
follower steering through cell centres grazes a box it passes that close."""
AVOID_COST = 25.0
"""Metres added for entering a node inside an ``avoid`` disc (:meth:`WalkGraph.astar`)."""
AVOID_HEIGHT = 1.5
"""An ``avoid`` disc holds the nodes within this many metres of its height (its floor, not the next)."""
ROUTE_COST_CAP = 3.0
"""Metres from the route past which a node's route cost (``search_to(route=...)``) grows no more."""


@njit(cache=True)
def _surfaces(count, bottom, top, code, clearance):
    layers, ny, nx = bottom.shape
    h = np.full((layers + 1, ny, nx), np.nan, np.float32)
    c = np.zeros((layers + 1, ny, nx), np.uint8)
    for iy in range(ny):
        for ix in range(nx):
            n = count[iy, ix]
            # Ground: walkable if the first span starts at least `clearance` above it.
            if n == 0 or bottom[0, iy, ix] >= clearance:
                h[0, iy, ix] = 0.0
                c[0, iy, ix] = 1
            for k in range(n):
                above = bottom[k + 1, iy, ix] if k + 1 < n else np.inf
                if above - top[k, iy, ix] >= clearance:
                    h[k + 1, iy, ix] = top[k, iy, ix]
                    c[k + 1, iy, ix] = code[k, iy, ix]
    return h, c


@njit(cache=True)
def _pass_over(count, bottom, body_height):
    """For each node (ground, then each span's top): the highest the feet may be for the body to move
    through its cell, under the solid above it: the next span's bottom less ``body_height`` (inf when
    nothing is above). A drop into the cell starts from no higher than that."""
    layers, ny, nx = bottom.shape
    out = np.full((layers + 1, ny, nx), np.inf, np.float32)
    for iy in range(ny):
        for ix in range(nx):
            n = count[iy, ix]
            for k in range(min(n, layers)):
                out[k, iy, ix] = bottom[k, iy, ix] - body_height  # above the ground or span k - 1
    return out


@njit(cache=True)
def _steep_beside(h, jx, jy, px, py, hv, limit, step):
    """Whether a cell beside (jx, jy), across the move, rises above ``hv`` (a slope) and past ``limit``."""
    levels, ny, nx = h.shape
    for sgn in (-1, 1):
        bx = jx + sgn * px
        by = jy + sgn * py
        if bx < 0 or bx >= nx or by < 0 or by >= ny:
            continue
        for lv in range(levels):
            hb = h[lv, by, bx]
            if hb == hb and abs(hb - hv) <= step and hb > limit and hb > hv + 1e-3:
                return True
    return False


@njit(cache=True)
def _stair_rise(climb, foot, hu, u, v, axis):
    """How high a walk from node ``u`` (at ``hu``) to node ``v`` may rise over stairs whose risers
    are each walkable: both on such stairs, or ``u`` at the foot of the stairs ``v`` stands on and
    the move runs up them (``axis``: 1 along x, 2 along y, 0 diagonal), not onto them from a side."""
    cu = climb.flat[u]
    cv = climb.flat[v]
    if cu > 0.0 and cv > 0.0:
        return max(cu, cv)
    if cv > 0.0 and abs(hu - foot.flat[v]) < 0.01 and axis == foot.flat[v + climb.size]:
        return cv
    return 0.0


@njit(cache=True)
def _stair_axis(foot, size, n):
    """The axis node ``n``'s stairs rise along (1 x, 2 y), 3 for jump stairs too short to climb, 0
    when it is not on stairs: stairs are entered up or down their rise, not over their sides."""
    a = foot.flat[n + size]
    if a > 0.0:
        return a
    return foot.flat[n + 2 * size]


@njit(cache=True)
def _floor_between(h, x, y, low, high):
    """Whether cell (x, y) has a surface above ``low`` and at most ``high``."""
    for lv in range(h.shape[0]):
        hz = h[lv, y, x]
        if hz == hz and low + 1e-4 < hz <= high:
            return True
    return False


@njit(cache=True)
def _open_at(h, blocked, x, y, z, step):
    """Whether cell (x, y) has a surface within ``step`` of height ``z`` that no box blocks."""
    levels, ny, nx = h.shape
    if x < 0 or x >= nx or y < 0 or y >= ny:
        return False
    for lv in range(levels):
        hz = h[lv, y, x]
        if hz == hz and abs(hz - z) <= step and not blocked[lv, y, x]:
            return True
    return False


@njit(cache=True)
def _wide_enough(h, blocked, ix, iy, hu, jx, jy, hv, px, py, step):
    """Whether the move from cell (ix, iy) at ``hu`` to its 4-neighbour (jx, jy) at ``hv`` has room for
    the body: the cells beside both, on one side or the other (across the move: ``px, py``), are open
    at their heights, so the passage between them is at least two cells (1 m) wide where the move
    crosses. A one-cell gap (a door opening onto a wall, a jamb corner against a room's wall) is 0.5 m
    where the body is 0.6 m."""
    for sgn in (-1, 1):
        if _open_at(h, blocked, ix + sgn * px, iy + sgn * py, hu, step) and _open_at(
            h, blocked, jx + sgn * px, jy + sgn * py, hv, step
        ):
            return True
    return False


@njit(cache=True)
def _expand(h, climb, foot, blocked, u, cell, step, reach, penalty, out_v, out_c):
    """The edges out of node ``u``: writes their target nodes and costs into ``out_v``/``out_c``.

    Returns how many. The arrays need room for ``16 * levels`` edges. ``climb`` and ``foot`` (same
    shape as ``h``) describe stairs with walkable risers (:meth:`WalkGraph.from_world`). The straight
    moves and jumps (:func:`_straight`), then the diagonal walks (:func:`_diagonal`), inlined.
    """
    _, ny, nx = h.shape
    plane = ny * nx
    lu = u // plane
    rem = u - lu * plane
    iy = rem // nx
    ix = rem - iy * nx
    hu = h[lu, iy, ix]
    count = _straight(h, climb, foot, blocked, u, ix, iy, hu, cell, step, reach, penalty, out_v, out_c)
    return _diagonal(h, climb, foot, blocked, u, ix, iy, hu, cell, step, out_v, out_c, count)


@njit(cache=True, inline="always")
def _straight(h, climb, foot, blocked, u, ix, iy, hu, cell, step, reach, penalty, out_v, out_c):
    """The walks and steps to the 4 neighbours, and the forward jumps across gaps of 1 or 2 cells.
    Returns the edges written."""
    levels, ny, nx = h.shape
    count = 0
    dxs = (1, -1, 0, 0)
    dys = (0, 0, 1, -1)
    for k in range(4):
        for span in range(1, 4):  # 1: neighbour; 2, 3: forward jump across a gap
            jx = ix + dxs[k] * span
            jy = iy + dys[k] * span
            if jx < 0 or jx >= nx or jy < 0 or jy >= ny:
                break
            for lv in range(levels):
                hv = h[lv, jy, jx]
                if hv != hv or blocked[lv, jy, jx]:  # NaN: not walkable; or a box in the body's way
                    continue
                dh = hv - hu
                cost = cell * span
                if dh < -step and (
                    _floor_between(h, jx, jy, hv, hu + step)
                    or hu > foot.flat[(lv * ny + jy) * nx + jx + 3 * climb.size]
                ):
                    continue  # a fall lands on the first floor under the feet, and starts where the body fits
                if dh < -MAX_DROP:
                    continue  # a fall from a tower's roof: no level designer asks for it
                v = (lv * ny + jy) * nx + jx
                axis = 1 if k < 2 else 2
                onto = _stair_axis(foot, climb.size, v)
                off = _stair_axis(foot, climb.size, u)
                if onto != 0.0 and onto != axis and off == 0.0:
                    continue  # onto stairs over their side: the body meets the next riser's face
                if off != 0.0 and off != axis and onto == 0.0 and abs(dh) > 0.05:
                    continue  # off stairs over their side, but onto a floor level with the tread
                if span == 1:
                    if dh > reach:
                        continue
                    rise = max(step, _stair_rise(climb, foot, hu, u, v, axis))  # a walk may rise this
                    if dh > rise + 1e-4:
                        rule = foot.flat[v + 2 * climb.size]
                        if rule != 0.0 and rule != axis:  # jump stairs: only up their rise
                            continue
                        cost += penalty
                    elif dh > 0.01 and _steep_beside(
                        h, jx, jy, dys[k], dxs[k], hv, hu + rise - (SLOPE_SIDE if rise <= step else 0.0), rise
                    ):
                        continue  # a side step onto a slope: the body's width meets a higher face
                    if not _wide_enough(h, blocked, ix, iy, hu, jx, jy, hv, dys[k], dxs[k], max(step, rise)):
                        continue  # a gap narrower than the body
                else:
                    if dh > reach or dh < -1.0:
                        continue
                    # Every cell on the way must be a gap: all its surfaces lower than a step
                    # below the take-off (anything higher is walked to, or is in the way).
                    ok = True
                    for m in range(1, span):
                        mx = ix + dxs[k] * m
                        my = iy + dys[k] * m
                        for lm in range(levels):
                            hm = h[lm, my, mx]
                            if blocked[lm, my, mx] or (hm == hm and hm >= hu - step):
                                ok = False
                    rule = foot.flat[(lv * ny + jy) * nx + jx + 2 * climb.size]
                    if not ok or (rule != 0.0 and rule != (1.0 if k < 2 else 2.0)):
                        continue
                    cost += penalty
                out_v[count] = (lv * ny + jy) * nx + jx
                out_c[count] = cost
                count += 1
    return count


@njit(cache=True, inline="always")
def _diagonal(h, climb, foot, blocked, u, ix, iy, hu, cell, step, out_v, out_c, count):
    """The diagonal walks after ``count`` edges. Returns the edges written in all."""
    levels, ny, nx = h.shape
    # Diagonal walks, when both cells beside the diagonal are walkable at this height (no corner cutting).
    for ddx in (-1, 1):
        for ddy in (-1, 1):
            jx = ix + ddx
            jy = iy + ddy
            if jx < 0 or jx >= nx or jy < 0 or jy >= ny:
                continue
            side_a = False
            side_b = False
            on_stairs = _stair_axis(foot, climb.size, u) != 0.0
            for lm in range(levels):
                ha = h[lm, iy, jx]
                hb = h[lm, jy, ix]
                # A side cell counts when the body can stand there at this height: not a stair tread
                # beside the ground (its next riser's face is in the way of a cut corner).
                a = (lm * ny + iy) * nx + jx
                b = (lm * ny + jy) * nx + ix
                if ha == ha and abs(ha - hu) <= step and not blocked[lm, iy, jx]:
                    side_a = side_a or on_stairs or _stair_axis(foot, climb.size, a) == 0.0
                if hb == hb and abs(hb - hu) <= step and not blocked[lm, jy, ix]:
                    side_b = side_b or on_stairs or _stair_axis(foot, climb.size, b) == 0.0
            if not (side_a and side_b):
                continue
            for lv in range(levels):
                hv = h[lv, jy, jx]
                v = (lv * ny + jy) * nx + jx
                if _stair_axis(foot, climb.size, v) != 0.0 and _stair_axis(foot, climb.size, u) == 0.0:
                    continue  # onto stairs across a corner
                if (
                    hv == hv
                    and hv - hu > 0.01
                    and climb.flat[u] == 0.0
                    and (
                        _steep_beside(h, jx, jy, 1, 0, hv, hu + step - SLOPE_SIDE, step)
                        or _steep_beside(h, jx, jy, 0, 1, hv, hu + step - SLOPE_SIDE, step)
                    )
                ):
                    continue  # a diagonal step onto a slope that rises past the step beside the landing
                if (
                    hv == hv
                    and not blocked[lv, jy, jx]
                    and (
                        abs(hv - hu) <= step
                        or (
                            climb.flat[u] > 0.0
                            and abs(hv - hu) <= _stair_rise(climb, foot, hu, u, v, 0) + 1e-4
                        )
                    )
                ):
                    out_v[count] = v
                    out_c[count] = cell * 1.4142135623730951
                    count += 1
    return count


@njit(cache=True)
def _dijkstra(
    h, climb, foot, blocked, start, max_cost, cell, step, reach, penalty, dist, parent, goal=-1, extra=None
):
    """Dijkstra from ``start``; with a ``goal`` node, A* towards it (stops when the goal is settled).

    ``extra`` (same shape as ``h``, >= 0) adds a cost for entering each node.

    A*'s heuristic is the straight horizontal distance between cell centres: no move costs less than
    that, so the heuristic is admissible and consistent and the path found is a shortest one.
    """
    levels, ny, nx = h.shape
    plane = ny * nx
    dist[:] = np.inf
    parent[:] = -1
    dist[start] = 0.0
    gx = -1.0
    gy = -1.0
    if goal >= 0:
        grem = goal - (goal // plane) * plane
        gy = float(grem // nx)
        gx = float(grem - (grem // nx) * nx)
    flat_extra = extra.ravel() if extra is not None else None
    out_v = np.empty(16 * levels, np.int64)
    out_c = np.empty(16 * levels, np.float64)
    heap = [(0.0, 0.0, start)]
    while heap:
        _, d, u = heapq.heappop(heap)
        if d > dist[u] or d > max_cost:
            continue
        if u == goal:
            break
        for e in range(_expand(h, climb, foot, blocked, u, cell, step, reach, penalty, out_v, out_c)):
            v = out_v[e]
            nd = d + out_c[e]
            if extra is not None:
                nd += flat_extra[v]
            if nd < dist[v]:
                dist[v] = nd
                parent[v] = u
                f = nd
                if goal >= 0:
                    rem = v - (v // plane) * plane
                    jy = rem // nx
                    f += cell * math.hypot(rem - jy * nx - gx, jy - gy)
                heapq.heappush(heap, (f, nd, v))


@njit(cache=True)
def _dijkstra_to(
    h, climb, foot, blocked, goal, max_cost, cell, step, reach, penalty, dist, parent, extra=None
):
    """Costs of the cheapest paths from every node to ``goal`` (Dijkstra over the reversed edges).

    ``extra`` (same shape as ``h``, >= 0) adds a cost for entering each node, as in :func:`_dijkstra`.

    The edges are not symmetric (a drop has no way back up), so this is not a search from the goal:
    every edge of the window is listed once, then searched backwards. ``parent`` is the next node on
    the way to the goal.
    """
    levels = h.shape[0]
    size = h.size
    out_v = np.empty(16 * levels, np.int64)
    out_c = np.empty(16 * levels, np.float64)
    counts = np.zeros(size + 1, np.int64)
    src = np.empty(size * 4, np.int64)
    dst = np.empty(size * 4, np.int64)
    cost = np.empty(size * 4, np.float64)
    m = 0
    flat = h.ravel()
    flat_extra = extra.ravel() if extra is not None else None
    for u in range(size):
        if flat[u] != flat[u]:
            continue
        k = _expand(h, climb, foot, blocked, u, cell, step, reach, penalty, out_v, out_c)
        if m + k > src.size:  # grow
            grow = max(src.size, k)
            src = np.concatenate((src, np.empty(grow, np.int64)))
            dst = np.concatenate((dst, np.empty(grow, np.int64)))
            cost = np.concatenate((cost, np.empty(grow, np.float64)))
        for e in range(k):
            src[m] = u
            dst[m] = out_v[e]
            cost[m] = out_c[e]
            if extra is not None:
                cost[m] += flat_extra[out_v[e]]
            m += 1
    # Incoming edges of each node, grouped by target (CSR).
    for e in range(m):
        counts[dst[e] + 1] += 1
    for v in range(size):
        counts[v + 1] += counts[v]
    fill = counts[:-1].copy()
    into = np.empty(m, np.int64)
    for e in range(m):
        into[fill[dst[e]]] = e
        fill[dst[e]] += 1
    dist[:] = np.inf
    parent[:] = -1
    dist[goal] = 0.0
    heap = [(0.0, goal)]
    while heap:
        d, v = heapq.heappop(heap)
        if d > dist[v] or d > max_cost:
            continue
        for j in range(counts[v], counts[v + 1]):
            e = into[j]
            u = src[e]
            nd = d + cost[e]
            if nd < dist[u]:
                dist[u] = nd
                parent[u] = v
                heapq.heappush(heap, (nd, u))


@njit(cache=True)
def _action_edges(h, climb, foot, blocked, cell, step, reach, penalty):
    """Every edge of the graph that is a jump up, a drop or a jump across, off stairs: (u, v) arrays."""
    levels = h.shape[0]
    size = h.size
    out_v = np.empty(16 * levels, np.int64)
    out_c = np.empty(16 * levels, np.float64)
    us, vs = [], []
    flat = h.ravel()
    ny, nx = h.shape[1], h.shape[2]
    for u in range(size):
        if flat[u] != flat[u] or _stair_axis(foot, climb.size, u) != 0.0:
            continue
        k = _expand(h, climb, foot, blocked, u, cell, step, reach, penalty, out_v, out_c)
        rem_u = u % (ny * nx)
        for e in range(k):
            v = out_v[e]
            if _stair_axis(foot, climb.size, v) != 0.0:
                continue
            rem_v = v % (ny * nx)
            far = max(abs(rem_v % nx - rem_u % nx), abs(rem_v // nx - rem_u // nx)) > 1
            dh = flat[v] - flat[u]
            if far or dh > step + 1e-4 or dh < -step - 1e-4:
                us.append(u)
                vs.append(v)
    return np.array(us, np.int64), np.array(vs, np.int64)


def action_edges(graph: WalkGraph) -> tuple[np.ndarray, np.ndarray]:
    """The graph's jump-up, drop and jump-across edges that start and end off stairs: node arrays
    (u, v), each u's edge to v (the ledges a level designer puts off-mesh links on)."""
    blocked = np.zeros(graph.shape, np.bool_)
    return _action_edges(
        graph.heights,
        graph.climb,
        graph.foot,
        blocked,
        graph.world.heightfield.cell,
        graph.step_height,
        graph.jump_reach,
        graph.jump_penalty,
    )


def _stairs(world: World, h: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """``climb`` and ``foot`` of :class:`WalkGraph`: every stairs solid whose risers are walkable
    marks the nodes on its treads; every one whose risers need a jump marks them with its jump rule
    (``foot[2]``)."""
    climb = np.zeros(h.shape, np.float32)
    foot = np.zeros((4, *h.shape), np.float32)
    foot[3] = np.inf
    cell = world.heightfield.cell
    for c, solids in world.sloped.items():
        iy, ix = divmod(c, h.shape[2])
        for s, centre in solids:
            if s.kind != "stairs" or s.rect is None or s.steps < 1:
                continue
            riser = (s.top - s.low) / s.steps
            r = s.rect
            along_x = s.up in ("+x", "-x")
            length = (r.x1 - r.x0) if along_x else (r.y1 - r.y0)
            tread = length / s.steps
            if tread <= 0:
                continue
            if riser > step + 1e-6:  # jump stairs: jumped up their rise, on treads that hold a run-up,
                # away from their open sides (a jump that drifts a little falls off an edge row)
                across = (iy + 0.5) * cell if along_x else (ix + 0.5) * cell
                lo, hi = (r.y0, r.y1) if along_x else (r.x0, r.x1)
                inner = lo + JUMP_EDGE <= across <= hi - JUMP_EDGE
                rule = JUMP_ALONG_X if along_x else JUMP_ALONG_Y
                if tread < MIN_JUMP_TREAD or not inner:
                    rule = NO_JUMP
                for lv in range(h.shape[0]):
                    if abs(h[lv, iy, ix] - centre) < 1e-4:
                        foot[2, lv, iy, ix] = rule
                continue
            rise = riser * max(1, math.ceil(cell * math.sqrt(2.0) / tread - 1e-6))
            for lv in range(h.shape[0]):
                if abs(h[lv, iy, ix] - centre) < 1e-4:
                    climb[lv, iy, ix] = max(climb[lv, iy, ix], rise)
                    foot[0, lv, iy, ix] = s.low
                    foot[1, lv, iy, ix] = 1.0 if s.up in ("+x", "-x") else 2.0
    return climb, foot


def _ledges(h: np.ndarray, step: float, climb: np.ndarray) -> np.ndarray:
    """1 where a surface has a 4-neighbour cell with no surface within ``step`` of its height (or,
    on stairs with walkable risers, within the rise a walk may make there: ``climb``), else 0."""
    levels, ny, nx = h.shape
    tol = np.maximum(np.float32(step), climb)
    out = np.zeros(h.shape, np.float32)
    pad = np.full((levels, ny + 2, nx + 2), np.nan, np.float32)
    pad[:, 1:-1, 1:-1] = h
    with np.errstate(invalid="ignore"):
        for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            nb = pad[:, 1 + dy : ny + 1 + dy, 1 + dx : nx + 1 + dx]
            near = np.zeros(h.shape, bool)
            for lv in range(levels):
                near |= np.abs(nb[lv][None] - h) <= tol
            out[~near & ~np.isnan(h)] = 1.0
    return out


@dataclass
class WalkGraph:
    """Walkable surfaces of a world and the search over them."""

    world: World
    heights: np.ndarray  # (L + 1, ny, nx) float32, NaN where not walkable
    codes: np.ndarray  # (L + 1, ny, nx) uint8 surface object code
    step_height: float
    jump_reach: float
    jump_penalty: float = 1.0
    body_radius: float = 0.3
    """The body's radius (m): a box closes what leaves the body less than its width."""
    body_height: float = 1.8
    """The body's height (m): a box overlaps the body when it reaches that high above a node."""
    climb: np.ndarray | None = None
    """(L + 1, ny, nx) float32: on stairs whose risers are each walkable (at most ``step_height``),
    the most a walk between neighbouring cells may rise there (the risers a move of one diagonal
    can cross); 0 elsewhere. Two risers can fall between two cell centres: that is still walking."""
    foot: np.ndarray | None = None
    """(4, L + 1, ny, nx) float32: the height of the foot of those stairs (where their first riser
    starts), and the axis they rise along (1 x, 2 y), for the walk onto them from below; then each
    node's jump rule (``JUMP_FREE``, ``JUMP_ALONG_X``, ``JUMP_ALONG_Y``, ``NO_JUMP``): the treads of
    jump stairs are jumped onto only up their rise, and not at all below ``MIN_JUMP_TREAD``; then the
    highest the feet may be to move through the node's cell above it (a drop into it starts there)."""

    def __post_init__(self) -> None:
        if self.climb is None:
            self.climb = np.zeros(self.heights.shape, np.float32)
        if self.foot is None:
            self.foot = np.zeros((4, *self.heights.shape), np.float32)
            self.foot[3] = np.inf

    @classmethod
    def from_world(
        cls,
        world: World,
        params: ControllerParams | None = None,
        jump_margin: float = 0.05,
        step_margin: float = 0.03,
    ) -> WalkGraph:
        """The graph of ``world`` for a body with ``params``.

        The margins keep links the body can really make: heights are sampled at cell centres, so a
        side step onto a ramp rises a little more between centres than the centres say.
        """
        p = params or ControllerParams()
        hf = world.heightfield
        h, c = _surfaces(hf.count, hf.bottom, hf.top, hf.code, float(p.body_height))
        step = p.step_height - step_margin
        climb, foot = _stairs(world, h, step)
        foot[3] = _pass_over(hf.count, hf.bottom, float(p.body_height))
        return cls(
            world,
            h,
            c,
            step,
            p.jump_height - jump_margin,
            body_radius=p.body_radius,
            body_height=p.body_height,
            climb=climb,
            foot=foot,
        )

    def is_jump(self, u: int, v: int) -> bool:
        """Whether the move from node ``u`` to its neighbour ``v`` takes a jump: a rise above a step
        (that is not a flight of walkable stairs) or a gap wider than a cell."""
        _, ux, uy = self.unravel(u)
        _, vx, vy = self.unravel(v)
        if max(abs(ux - vx), abs(uy - vy)) > 1:
            return True
        hu, hv = float(self.heights.flat[u]), float(self.heights.flat[v])
        if hv - hu <= self.step_height + 1e-6:
            return False
        axis = 0 if ux != vx and uy != vy else (1 if ux != vx else 2)
        return hv - hu > _stair_rise(self.climb, self.foot, hu, u, v, axis) + 1e-4

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.heights.shape

    def node(self, level: int, ix: int, iy: int) -> int:
        _, ny, nx = self.shape
        return (level * ny + iy) * nx + ix

    def unravel(self, node: int) -> tuple[int, int, int]:
        """(level, ix, iy) of a node."""
        _, ny, nx = self.shape
        level, rem = divmod(int(node), ny * nx)
        iy, ix = divmod(rem, nx)
        return level, ix, iy

    def position(self, node: int) -> tuple[float, float, float]:
        """The centre of a node's cell at its surface height."""
        level, ix, iy = self.unravel(node)
        cell = self.world.heightfield.cell
        return (ix + 0.5) * cell, (iy + 0.5) * cell, float(self.heights[level, iy, ix])

    def node_at(self, x: float, y: float, z: float, tolerance: float = 0.35) -> int | None:
        """The node under the feet at (x, y, z): the surface within ``tolerance`` below or at z."""
        cell = self.world.heightfield.cell
        ix, iy = int(x // cell), int(y // cell)
        _, ny, nx = self.shape
        if not (0 <= ix < nx and 0 <= iy < ny):
            return None
        col = self.heights[:, iy, ix]
        best = None
        for level, h in enumerate(col):
            if not math.isnan(h) and h <= z + 1e-3 and z - h <= tolerance and (best is None or h > col[best]):
                best = level
        return None if best is None else self.node(best, ix, iy)

    def nearest_node(self, x: float, y: float, z: float, radius: int = 2) -> int | None:
        """The node under the feet, else the nearest one within ``radius`` cells within 0.6 m of z.

        A body standing at a ledge can have its centre over a cell that is not walkable at its height.
        """
        node = self.node_at(x, y, z)
        if node is not None:
            return node
        cell = self.world.heightfield.cell
        levels, ny, nx = self.shape
        cx, cy = int(x // cell), int(y // cell)
        best, best_d = None, math.inf
        for iy in range(max(cy - radius, 0), min(cy + radius + 1, ny)):
            for ix in range(max(cx - radius, 0), min(cx + radius + 1, nx)):
                for level in range(levels):
                    hz = self.heights[level, iy, ix]
                    if math.isnan(hz) or abs(hz - z) > 0.6:
                        continue
                    d = math.hypot((ix + 0.5) * cell - x, (iy + 0.5) * cell - y) + abs(hz - z)
                    if d < best_d:
                        best, best_d = self.node(level, ix, iy), d
        return best

    def blocked_mask(
        self, obstacles: tuple[Obstacle, ...] = (), window: tuple[int, int, int, int] | None = None
    ) -> np.ndarray:
        """Nodes a run-time obstacle (a box) keeps the body from: (L + 1, height, width) bools over
        ``window`` ``(x0, y0, width, height)`` in cells (default: the whole graph).

        A node is blocked when a box overlaps the body standing on it in height (its surface below the
        box's top, the body's top above its bottom) and the box either comes within
        ``body_radius - BOX_SLACK`` of the cell's centre, or leaves between itself and the static
        geometry on the node's floor (a wall, a drop, the scene's edge) a gap narrower than the body:
        the box's distance plus that geometry's is under ``2 * body_radius``. So a 1.4 m doorway with a
        0.8 m crate in it is closed, as the 0.6 m body finds it."""
        levels, ny, nx = self.shape
        x0, y0, w, hh = window if window is not None else (0, 0, nx, ny)
        mask = np.zeros((levels, hh, w), np.bool_)
        cell = self.world.heightfield.cell
        r = self.body_radius
        pad = 2.0 * r + cell
        for o in obstacles:
            ix0 = max(int(math.floor((o.x0 - pad) / cell)), x0)
            ix1 = min(int(math.ceil((o.x1 + pad) / cell)), x0 + w)
            iy0 = max(int(math.floor((o.y0 - pad) / cell)), y0)
            iy1 = min(int(math.ceil((o.y1 + pad) / cell)), y0 + hh)
            if ix1 <= ix0 or iy1 <= iy0:
                continue
            cx = (np.arange(ix0, ix1) + 0.5) * cell
            cy = (np.arange(iy0, iy1) + 0.5) * cell
            ddx = np.maximum(np.maximum(o.x0 - cx, cx - o.x1), 0.0)
            ddy = np.maximum(np.maximum(o.y0 - cy, cy - o.y1), 0.0)
            d_box = np.hypot(ddx[None, :], ddy[:, None])  # (rows, cols)
            heights = self.heights[:, iy0:iy1, ix0:ix1]
            with np.errstate(invalid="ignore"):
                vertical = (heights < o.top - 1e-6) & (heights + self.body_height > o.bottom + 1e-6)
            inside = d_box < r - BOX_SLACK
            near = (d_box < 2.0 * r) & ~inside
            block = vertical & inside[None]
            if near.any():
                d_static = self._static_clearance(heights, ix0, iy0)
                block |= vertical & near[None] & (d_box[None] + d_static < 2.0 * r - 1e-6)
            mask[:, iy0 - y0 : iy1 - y0, ix0 - x0 : ix1 - x0] |= block
        return mask

    def _static_clearance(self, heights: np.ndarray, ix0: int, iy0: int) -> np.ndarray:
        """For each node of the sub-grid ``heights`` (L + 1, rows, cols) whose first cell is
        (ix0, iy0): metres from its cell's centre to the nearest cell within 2 that has no surface
        within a step of the node's (a wall, a drop, or outside the scene); 1 m when there is none."""
        levels, rows, cols = heights.shape
        _, ny, nx = self.shape
        cell = self.world.heightfield.cell
        out = np.full(heights.shape, 1.0)
        padded = np.full((levels, rows + 4, cols + 4), np.nan, np.float32)
        ya, yb = max(iy0 - 2, 0), min(iy0 + rows + 2, ny)
        xa, xb = max(ix0 - 2, 0), min(ix0 + cols + 2, nx)
        padded[:, ya - (iy0 - 2) : yb - (iy0 - 2), xa - (ix0 - 2) : xb - (ix0 - 2)] = self.heights[
            :, ya:yb, xa:xb
        ]
        with np.errstate(invalid="ignore"):
            for oy in range(-2, 3):
                for ox in range(-2, 3):
                    if ox == 0 and oy == 0:
                        continue
                    d = math.hypot(max(abs(ox) * cell - cell / 2, 0.0), max(abs(oy) * cell - cell / 2, 0.0))
                    nb = padded[:, 2 + oy : 2 + oy + rows, 2 + ox : 2 + ox + cols]
                    open_ = np.zeros(heights.shape, bool)
                    for lv in range(levels):
                        open_ |= np.abs(nb[lv][None] - heights) <= self.step_height + 1e-6
                    np.minimum(out, np.where(open_, 1.0, d), out=out)
        return out

    def search(
        self, start: int, max_cost: float = np.inf, obstacles: tuple[Obstacle, ...] = ()
    ) -> SearchResult:
        """Dijkstra from ``start`` over the window of cells within ``max_cost`` metres of it."""
        _, ny, nx = self.shape
        cell = self.world.heightfield.cell
        _, sx, sy = self.unravel(start)
        r = nx + ny if not math.isfinite(max_cost) else int(math.ceil(max_cost / cell)) + 2
        x0, x1 = max(sx - r, 0), min(sx + r + 1, nx)
        y0, y1 = max(sy - r, 0), min(sy + r + 1, ny)
        h = np.ascontiguousarray(self.heights[:, y0:y1, x0:x1])
        climb, foot = self._stairs_window(x0, x1, y0, y1)
        blocked = self.blocked_mask(obstacles, (x0, y0, x1 - x0, y1 - y0))
        dist = np.empty(h.size, np.float64)
        parent = np.empty(h.size, np.int64)
        result = SearchResult(self, (x0, y0, x1 - x0, y1 - y0), dist, parent, float(max_cost))
        _dijkstra(
            h,
            climb,
            foot,
            np.ascontiguousarray(blocked),
            result._local(start),
            float(max_cost),
            cell,
            self.step_height,
            self.jump_reach,
            self.jump_penalty,
            dist,
            parent,
        )
        return result

    def astar(
        self,
        start: int,
        goal: int,
        obstacles: tuple[Obstacle, ...] = (),
        margin: float = 40.0,
        edge_cost: float = 0.0,
        avoid: tuple[tuple[float, float, float, float], ...] = (),
    ) -> tuple[float, list[int]]:
        """A* from ``start`` to ``goal``: the path's cost (m, jumps with their penalty) and its nodes.

        The search runs in the window around both nodes widened by ``margin`` metres on every side;
        ``(inf, [])`` when the goal is unreachable in it. ``edge_cost`` (m) is added for entering a
        node at a ledge (a neighbour with no surface within a step of its height), the way a NavMesh
        is eroded by the agent's radius: a follower keeps off edges it could fall from. ``avoid``
        holds discs ``(x, y, z, radius)``: entering a node within ``radius`` of one (horizontally, on
        its floor) costs ``AVOID_COST`` metres more, the area cost of a Detour query filter, so the
        path goes around a place where an NPC was blocked when another way exists.
        """
        h, stairs, blocked, result, args = self._window((start, goal), margin, obstacles)
        extra = self._ledge_costs(h, edge_cost, stairs[0])
        if avoid:
            far = self._avoid_costs(h, result.window, avoid)
            extra = far if extra is None else extra + far
        _dijkstra(h, *stairs, blocked, result._local(start), np.inf, *args, result._local(goal), extra)
        return result.cost(goal), result.path(goal)

    def _avoid_costs(
        self, h: np.ndarray, window: tuple[int, int, int, int], avoid: tuple[tuple[float, ...], ...]
    ) -> np.ndarray:
        """``AVOID_COST`` for each node of window ``h`` within one of the ``avoid`` discs, else 0."""
        cell = self.world.heightfield.cell
        x0, y0, w, hh = window
        xs = (np.arange(x0, x0 + w) + 0.5) * cell
        ys = (np.arange(y0, y0 + hh) + 0.5) * cell
        out = np.zeros(h.shape, np.float32)
        for ax, ay, az, radius in avoid:
            near = (xs[None, :] - ax) ** 2 + (ys[:, None] - ay) ** 2 <= radius * radius
            with np.errstate(invalid="ignore"):
                level = np.abs(h - az) <= AVOID_HEIGHT
            out[level & near[None]] = AVOID_COST
        return out

    def search_to(
        self,
        goal: int,
        around: tuple[int, ...] = (),
        margin: float = 20.0,
        obstacles: tuple[Obstacle, ...] = (),
        edge_cost: float = 0.0,
        route: np.ndarray | None = None,
        route_weight: float = 0.0,
    ) -> SearchResult:
        """The cost (m) of the cheapest path from every node to ``goal``, in the window around ``goal``
        and the ``around`` nodes widened by ``margin`` metres: a distance-to-goal field.

        ``cost(node)`` of the result is that node's cost to the goal; its parents lead to the goal, so
        ``path(node)[::-1]`` is the cheapest path from ``node`` to the goal. ``edge_cost`` is added for
        entering a node at a ledge, as in :meth:`astar`. With ``route`` (waypoints [N, 3]) and
        ``route_weight``, entering a node also costs ``route_weight`` times its distance from the
        route (up to ``ROUTE_COST_CAP`` metres): the cheapest path keeps to the route where it is
        free and comes back to it after a detour.
        """
        h, stairs, blocked, result, args = self._window((goal, *around), margin, obstacles)
        extra = self._ledge_costs(h, edge_cost, stairs[0])
        if route is not None and route_weight > 0:
            near = self._route_costs(h, result.window, route, route_weight)
            extra = near if extra is None else extra + near
        _dijkstra_to(h, *stairs, blocked, result._local(goal), np.inf, *args, extra)
        return result

    def _route_costs(
        self, h: np.ndarray, window: tuple[int, int, int, int], route: np.ndarray, weight: float
    ) -> np.ndarray:
        """The entry cost of each node of window ``h``: ``weight`` times its distance (m, in 3-D, at
        most ``ROUTE_COST_CAP``) from the polyline ``route`` [N, 3]."""
        cell = self.world.heightfield.cell
        x0, y0, w, hh = window
        xs = (np.arange(x0, x0 + w) + 0.5) * cell
        ys = (np.arange(y0, y0 + hh) + 0.5) * cell
        px = np.broadcast_to(xs[None, None, :], h.shape)
        py = np.broadcast_to(ys[None, :, None], h.shape)
        pz = np.nan_to_num(h, nan=0.0)
        best = np.full(h.shape, ROUTE_COST_CAP * ROUTE_COST_CAP, np.float64)
        pts = np.asarray(route, np.float64).reshape(-1, 3)
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
        for a, b in itertools.pairwise(pts):
            d = b - a
            dd = float(d[0] * d[0] + d[1] * d[1])
            t = np.clip(((px - a[0]) * d[0] + (py - a[1]) * d[1]) / dd, 0.0, 1.0) if dd > 0 else 0.0
            ex, ey, ez = px - (a[0] + t * d[0]), py - (a[1] + t * d[1]), pz - (a[2] + t * d[2])
            np.minimum(best, ex * ex + ey * ey + ez * ez, out=best)
        return (np.sqrt(best) * weight).astype(np.float32)

    def _ledge_costs(self, h: np.ndarray, edge_cost: float, climb: np.ndarray) -> np.ndarray | None:
        """The entry cost of each node of window ``h``: ``edge_cost`` at ledges, else 0 (None for 0)."""
        return _ledges(h, self.step_height, climb) * np.float32(edge_cost) if edge_cost > 0 else None

    def _stairs_window(self, x0: int, x1: int, y0: int, y1: int) -> tuple[np.ndarray, np.ndarray]:
        assert self.climb is not None and self.foot is not None
        return (
            np.ascontiguousarray(self.climb[:, y0:y1, x0:x1]),
            np.ascontiguousarray(self.foot[:, :, y0:y1, x0:x1]),
        )

    def _window(self, nodes: tuple[int, ...], margin: float, obstacles: tuple[Obstacle, ...]):
        """The search window around ``nodes`` widened by ``margin`` metres: its heights and blocked
        cells, an empty result over it, and the search arguments (cell, step, reach, penalty, buffers)."""
        _, ny, nx = self.shape
        cell = self.world.heightfield.cell
        cells = [self.unravel(n)[1:] for n in nodes]
        m = int(math.ceil(margin / cell))
        x0, x1 = max(min(c[0] for c in cells) - m, 0), min(max(c[0] for c in cells) + m + 1, nx)
        y0, y1 = max(min(c[1] for c in cells) - m, 0), min(max(c[1] for c in cells) + m + 1, ny)
        h = np.ascontiguousarray(self.heights[:, y0:y1, x0:x1])
        stairs = self._stairs_window(x0, x1, y0, y1)
        blocked = self.blocked_mask(obstacles, (x0, y0, x1 - x0, y1 - y0))
        dist = np.empty(h.size, np.float64)
        parent = np.empty(h.size, np.int64)
        result = SearchResult(self, (x0, y0, x1 - x0, y1 - y0), dist, parent)
        args = (cell, self.step_height, self.jump_reach, self.jump_penalty, dist, parent)
        return h, stairs, blocked, result, args

    def path_length(self, path: list[int]) -> float:
        """Length (m) of the polyline through the nodes' surface points: ℓ of SPL."""
        if len(path) < 2:
            return 0.0
        pts = np.array([self.position(n) for n in path])
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


@dataclass
class SearchResult:
    """Costs and parents of a Dijkstra search over a window of the graph (local node indices)."""

    graph: WalkGraph
    window: tuple[int, int, int, int]
    """(x0, y0, width, height) in cells."""
    dist: np.ndarray
    parent: np.ndarray
    max_cost: float = np.inf
    """Costs up to this are exact; the search stopped expanding beyond it."""

    def _local(self, node: int) -> int | None:
        level, ix, iy = self.graph.unravel(node)
        x0, y0, w, h = self.window
        if not (x0 <= ix < x0 + w and y0 <= iy < y0 + h):
            return None
        return (level * h + (iy - y0)) * w + (ix - x0)

    def _global(self, local: np.ndarray) -> np.ndarray:
        x0, y0, w, h = self.window
        _, ny, nx = self.graph.shape
        level, rem = np.divmod(local, w * h)
        iy, ix = np.divmod(rem, w)
        return (level * ny + iy + y0) * nx + ix + x0

    def cost(self, node: int) -> float:
        """Metres from the start to ``node`` (inf when not reached within ``max_cost``)."""
        i = self._local(node)
        if i is None or self.dist[i] > self.max_cost:
            return np.inf
        return float(self.dist[i])

    def reached(self) -> tuple[np.ndarray, np.ndarray]:
        """Global ids of the nodes reached within ``max_cost``, and their costs."""
        local = np.flatnonzero((self.dist <= self.max_cost) & np.isfinite(self.dist))
        return self._global(local), self.dist[local]

    def path(self, node: int) -> list[int]:
        """Nodes (global ids) from the start to ``node``; empty when not reached."""
        i = self._local(node)
        if i is None or not self.dist[i] <= self.max_cost or not math.isfinite(self.dist[i]):
            return []
        out = [i]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return [int(n) for n in self._global(np.array(out[::-1], np.int64))]


def check_scene_runs(scene: Scene) -> tuple[int, int]:
    """Every check the env runs on a scene beyond its document: the layered world builds (at most its
    stacked floors over any cell) and every spawn region holds open ground (a cell at ground level
    whose 3 x 3 neighbourhood is walkable). Raises SceneError naming the region. Returns (cells of
    open ground, walkable nodes)."""
    from npc_sdk.errors import SceneError

    world = World.from_scene(scene, cache=False)
    graph = WalkGraph.from_world(world, ControllerParams())
    h0 = graph.heights[0]
    ground = ~np.isnan(h0) & (h0 == 0.0)
    cell = world.heightfield.cell
    total = 0
    for i, r in enumerate(scene.spawns):
        x0, x1 = max(int(r.x0 // cell), 1), min(int(np.ceil(r.x1 / cell)), ground.shape[1] - 1)
        y0, y1 = max(int(r.y0 // cell), 1), min(int(np.ceil(r.y1 / cell)), ground.shape[0] - 1)
        found = 0
        for iy in range(y0, y1):
            for ix in range(x0, x1):
                if ground[iy - 1 : iy + 2, ix - 1 : ix + 2].all():
                    found += 1
        if not found:
            raise SceneError(
                "holds no open ground (a ground cell whose 3 x 3 neighbourhood is walkable)",
                file=scene.source,
                path=f"$.spawns[{i}]",
                expected="a spawn region with room to stand",
            )
        total += found
    return total, int(np.count_nonzero(~np.isnan(graph.heights)))
