"""Level 0 in the reference sim: routes planned on the static scene, and props the routes do not know.

:func:`plan_route` is the sim's NavMesh path query: A* over the :class:`WalkGraph` of the scene as
baked (no run-time obstacles), kept off ledges the way a NavMesh is eroded by the agent's radius, its
cells turned into waypoints with link kinds and string-pulled (``Route.simplified``). :func:`place_props`
drops boxes on a route's ground cells, away from its start and its goal, while the goal stays
reachable: the product's test condition, where the route was baked before the props were placed.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from npc_sdk.runtime.contract import BLOCKED_RADIUS, LINK_CODES, STEP_RISE
from npc_sdk.runtime.route import Route
from npc_sdk.sim_reference.navgraph import WalkGraph
from npc_sdk.sim_reference.world import Obstacle
from npc_sdk.task_params import PROP_LAYOUTS

__all__ = [
    "PROP_LAYOUTS",
    "ROUTE_EDGE_COST",
    "ROUTE_TOLERANCE",
    "link_kinds",
    "place_props",
    "plan_route",
    "route_nodes",
]

ROUTE_EDGE_COST = 2.0
"""Metres added for each ledge cell on a route (as the A* follower plans): routes keep off edges."""
ROUTE_TOLERANCE = 0.25
"""Metres a string-pulled route may stray from the cells it was planned through."""


def route_nodes(
    graph: WalkGraph,
    spawn: tuple[float, float, float],
    goal: tuple[float, float, float],
    avoid: tuple[tuple[float, float, float], ...] = (),
) -> list[int]:
    """The nodes of the static scene's cheapest path from ``spawn`` to ``goal`` (empty when none),
    around the places in ``avoid`` where an NPC was blocked (``BLOCKED_RADIUS`` about each) when
    another way exists."""
    start = graph.nearest_node(*spawn)
    end = graph.node_at(*goal)
    if end is None:
        end = graph.nearest_node(*goal)
    if start is None or end is None:
        return []
    discs = tuple((float(x), float(y), float(z), BLOCKED_RADIUS) for x, y, z in avoid)
    cost, nodes = graph.astar(start, end, (), edge_cost=ROUTE_EDGE_COST, avoid=discs)
    return nodes if math.isfinite(cost) else []


def link_kinds(graph: WalkGraph, nodes: list[int]) -> list[int]:
    """The kind of link into each node of the path ``nodes`` (the first is ``walk``)."""
    cell = graph.world.heightfield.cell
    kinds = [LINK_CODES["walk"]]
    for u, v in itertools.pairwise(nodes):
        a, b = graph.position(u), graph.position(v)
        rise = float(b[2] - a[2])
        span = math.hypot(float(b[0] - a[0]), float(b[1] - a[1]))
        if span > 1.5 * cell + 1e-6:
            kinds.append(LINK_CODES["gap_jump"])
        elif graph.is_jump(u, v):
            kinds.append(LINK_CODES["jump_up"])
        elif rise < -graph.step_height - 1e-6 and graph.is_jump(v, u):  # no walking back up: a drop
            kinds.append(LINK_CODES["drop"])
        elif rise > STEP_RISE:  # walked: one riser, or a flight of walkable stairs
            kinds.append(LINK_CODES["step_up"])
        else:
            kinds.append(LINK_CODES["walk"])
    return kinds


def plan_route(
    graph: WalkGraph,
    spawn: tuple[float, float, float],
    goal: tuple[float, float, float],
    nodes: list[int] | None = None,
    tolerance: float = ROUTE_TOLERANCE,
    avoid: tuple[tuple[float, float, float], ...] = (),
) -> Route:
    """The route from ``spawn`` to ``goal`` on the static scene (``nodes``: a path planned already),
    around the ``avoid`` places (where the NPC was blocked, spec/route.md) when another way exists.

    Its first waypoint is the spawn and its last the goal's own point; with no path (the goal cut off
    in the baked scene), the straight line from one to the other, a single ``walk`` link.
    """
    nodes = route_nodes(graph, spawn, goal, avoid) if nodes is None else nodes
    if len(nodes) < 2:
        return Route([spawn, goal])
    pts = np.array([graph.position(n) for n in nodes], np.float64)
    pts[0] = spawn
    pts[-1] = goal
    return Route(pts, link_kinds(graph, nodes)).simplified(tolerance)


DETOUR_FACTOR, DETOUR_SLACK, DETOUR_MAX, DETOUR_CAP = 1.5, 5.0, 12.0, 50.0
"""Props (but for the ``route`` layout) may lengthen the way to the goal to at most
``DETOUR_FACTOR`` times it plus ``DETOUR_SLACK`` metres, by ``DETOUR_MAX`` at the most, and to no
more than ``DETOUR_CAP`` metres in all: a detour a hard task's 50 s (500 decisions) still allow the
A* follower, which walks 1.2 m/s on the flat and slower on stairs."""
CHOKE_WIDTH = 2.5
"""A route cell with less free width than this (m) across the route is a choke point."""


def place_props(
    graph: WalkGraph,
    rng: np.random.Generator,
    nodes: list[int],
    count: int,
    spawn: tuple[float, float, float],
    goal: tuple[float, float, float],
    existing: tuple[Obstacle, ...] = (),
    clearance: float = 3.0,
    spacing: float = 3.0,
    layout: str = "route",
    codes: tuple[int, ...] = (),
) -> tuple[Obstacle, ...]:
    """Up to ``count`` boxes on or beside the path ``nodes`` as ``layout`` places them, each at least
    ``clearance`` metres from the spawn and the goal, with the
    goal still reachable around them (and ``existing`` obstacles) for the body. Fewer where the path
    has no room. ``codes``: object codes the props are seen as, one drawn per prop (default: each
    ``obstacle``, drawing nothing).

    A prop is a box of 0.6-1.6 m by 0.6-1.6 m, 1-2 m tall, standing on the floor of the path cell it
    is placed at: it stands in the way, so walking the route as baked runs into it. The layouts
    (``task_params.PROP_LAYOUTS``):

    - ``route``: on the route's ground cells, 3 m apart along it, never within 3 cells of a link (the
      shipped policy's training rule);
    - ``choke``: at the route's choke points, on any floor: doorways and corridors (under
      ``CHOKE_WIDTH`` of free width across the route) and the feet and tops of stairs and ramps;
    - ``cluster``: two or three boxes touching, a short wall across or along the route that leaves
      a gap or forces a detour;
    - ``wall``: against a wall or an edge beside the route, narrowing the way;
    - ``mixed``: each prop one of the four above, drawn (the training layout);
    - ``choke_cluster``: each prop (or cluster) at a choke point or a cluster, drawn (the
      hand-authored suite's test);
    - ``block``: a cluster that closes a choke point of the route, where the goal stays reachable
      another way (the blocked-routes condition: the NPC is blocked and the host plans around);
    - ``any``: each prop (or cluster) one of the five kinds above, ``block`` included, drawn (the
      real-level training layout: some routes close under the NPC and the host plans around).
    """
    if layout not in PROP_LAYOUTS:
        raise ValueError(f"prop layout {layout!r}: expected one of {', '.join(PROP_LAYOUTS)}")
    if count <= 0 or len(nodes) < 3:
        return ()
    if layout == "route":
        props = _route_props(graph, rng, nodes, count, spawn, goal, existing, clearance, spacing)
    else:
        props = _layout_props(graph, rng, nodes, count, spawn, goal, existing, clearance, layout)
    if len(codes) > 1:
        props = tuple(dataclasses.replace(o, code=int(rng.choice(codes))) for o in props)
    elif len(codes) == 1:
        props = tuple(dataclasses.replace(o, code=int(codes[0])) for o in props)
    return props


def _path_arrays(graph: WalkGraph, nodes: list[int]):
    pts = np.array([graph.position(n) for n in nodes], np.float64)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return pts, arc


def _far_from_ends(pts, arc, spawn, goal, clearance) -> np.ndarray:
    return (
        (np.hypot(pts[:, 0] - spawn[0], pts[:, 1] - spawn[1]) >= clearance)
        & (np.hypot(pts[:, 0] - goal[0], pts[:, 1] - goal[1]) >= clearance)
        & (arc >= clearance)
        & (arc[-1] - arc >= clearance)
    )


def _route_props(graph, rng, nodes, count, spawn, goal, existing, clearance, spacing):
    """The ``route`` layout (the shipped policy's rule, its random draws unchanged)."""
    pts, arc = _path_arrays(graph, nodes)
    levels = np.array([graph.unravel(n)[0] for n in nodes])
    kinds = np.array(link_kinds(graph, nodes))
    near_link = np.zeros(len(nodes), bool)  # a prop right at a jump or a drop would block the link
    for i in np.flatnonzero(kinds != LINK_CODES["walk"]):
        near_link[max(i - 3, 0) : i + 3] = True
    ground = (levels == 0) & (np.abs(pts[:, 2]) < 1e-6) & ~near_link
    far = _far_from_ends(pts, arc, spawn, goal, clearance)
    candidates = np.flatnonzero(ground & far)
    start, end = nodes[0], nodes[-1]
    props: list[Obstacle] = []
    used: list[float] = []
    for _ in range(count * 20):
        if len(props) == count or candidates.size == 0:
            break
        i = int(rng.choice(candidates))
        if any(abs(arc[i] - u) < spacing for u in used):
            continue
        x = float(pts[i, 0] + rng.uniform(-0.3, 0.3))
        y = float(pts[i, 1] + rng.uniform(-0.3, 0.3))
        w, d = float(rng.uniform(0.6, 1.6)), float(rng.uniform(0.6, 1.6))
        box = Obstacle(x - w / 2, y - d / 2, x + w / 2, y + d / 2, 0.0, float(rng.uniform(1.0, 2.0)))
        if min(math.dist((x, y), spawn[:2]), math.dist((x, y), goal[:2])) < clearance:
            continue
        trial = (*existing, *props, box)
        cost, _ = graph.astar(start, end, trial)
        if not math.isfinite(cost):
            continue
        props.append(box)
        used.append(float(arc[i]))
    return tuple(props)


def _widths(graph: WalkGraph, pts: np.ndarray, reach: float = 3.0) -> np.ndarray:
    """Free width (m) across the path at each of its points ``pts`` (cell centres): how far the floor
    at the point's height runs on both sides, perpendicular to the path, up to ``reach`` each way."""
    cell = graph.world.heightfield.cell
    _, ny, nx = graph.shape
    n = len(pts)
    out = np.full(n, 2 * reach)
    for i in range(n):
        a, b = pts[max(i - 2, 0)], pts[min(i + 2, n - 1)]
        dx, dy = b[0] - a[0], b[1] - a[1]
        norm = math.hypot(dx, dy)
        if norm < 1e-9:
            continue
        px, py = -dy / norm, dx / norm
        total = cell
        for sgn in (-1.0, 1.0):
            t = cell / 2
            while t < reach:
                t += cell / 2
                ix = int((pts[i, 0] + sgn * px * t) // cell)
                iy = int((pts[i, 1] + sgn * py * t) // cell)
                if not (0 <= ix < nx and 0 <= iy < ny):
                    break
                col = graph.heights[:, iy, ix]
                if not np.any(np.abs(col - pts[i, 2]) <= graph.step_height + 1e-6):
                    break
            total += t - cell
        out[i] = total
    return out


def _choke_points(graph: WalkGraph, pts: np.ndarray) -> np.ndarray:
    """Indices of the path's choke points: narrow places (``CHOKE_WIDTH``) and the flat cells at the
    feet and tops of stairs and ramps (where the path starts or stops climbing), 1-2 cells off."""
    narrow = _widths(graph, pts) < CHOKE_WIDTH
    sloped = np.abs(np.diff(pts[:, 2])) > 0.01  # link k: pts[k] -> pts[k + 1]
    ends = np.zeros(len(pts), bool)
    for k in np.flatnonzero(sloped[1:] != sloped[:-1]) + 1:  # the path starts or stops climbing at k
        flat_side = range(k - 2, k) if sloped[k] else range(k + 1, k + 3)
        for j in flat_side:
            if 0 <= j < len(pts) and (j == 0 or not sloped[min(j, len(sloped) - 1)]):
                ends[j] = True
    return np.flatnonzero(narrow | ends)


def _box_at(rng, x: float, y: float, z: float, w: float | None = None, d: float | None = None) -> Obstacle:
    w = float(rng.uniform(0.6, 1.6)) if w is None else w
    d = float(rng.uniform(0.6, 1.6)) if d is None else d
    return Obstacle(x - w / 2, y - d / 2, x + w / 2, y + d / 2, z, z + float(rng.uniform(1.0, 2.0)))


def _layout_props(graph, rng, nodes, count, spawn, goal, existing, clearance, layout):
    """The layouts other than ``route``: props drawn one (or one cluster) at a time, each kept only
    when the goal stays reachable around them all."""
    pts, arc = _path_arrays(graph, nodes)
    far = _far_from_ends(pts, arc, spawn, goal, clearance)
    kinds = np.array(link_kinds(graph, nodes))
    on_link = np.zeros(len(nodes), bool)  # not on a jump's take-off or landing: the link stays
    actions = [LINK_CODES["jump_up"], LINK_CODES["drop"], LINK_CODES["gap_jump"]]
    for i in np.flatnonzero(np.isin(kinds, actions)):
        on_link[max(i - 1, 0) : i + 1] = True
    ok = far & ~on_link
    choke = np.intersect1d(_choke_points(graph, pts), np.flatnonzero(ok))
    anywhere = np.flatnonzero(ok)
    start, end = nodes[0], nodes[-1]
    base, _ = graph.astar(start, end, existing)
    longest = min(DETOUR_FACTOR * base + DETOUR_SLACK, base + DETOUR_MAX, max(base, DETOUR_CAP))
    props: list[Obstacle] = []
    for _ in range(count * 12):
        if len(props) >= count or anywhere.size == 0:
            break
        kind = layout
        if layout == "mixed":
            kind = str(rng.choice(("route", "choke", "cluster", "wall")))
        elif layout == "choke_cluster":
            kind = str(rng.choice(("choke", "cluster")))
        elif layout == "any":
            kind = str(rng.choice(("route", "choke", "cluster", "wall", "block")))
        pool = choke if kind in ("choke", "block") and choke.size else anywhere
        i = int(rng.choice(pool))
        x, y, z = (float(v) for v in pts[i])
        if kind in ("route", "choke"):
            new = [_box_at(rng, x + rng.uniform(-0.3, 0.3), y + rng.uniform(-0.3, 0.3), z)]
        elif kind == "wall":
            new = _against_wall(graph, rng, pts, i)
        else:
            new = _cluster(graph, rng, pts, i, min(count - len(props), 3), close=kind == "block")
        if not new or any(
            min(math.dist(((o.x0 + o.x1) / 2, (o.y0 + o.y1) / 2), e[:2]) for e in (spawn, goal)) < clearance
            for o in new
        ):
            continue
        trial = (*existing, *props, *new)
        cost, _ = graph.astar(start, end, trial)
        if not cost <= longest:  # cut off, or a detour longer than the episode's time allows
            continue
        if kind == "block" and _passes(graph, start, end, existing, new):
            continue  # it does not close the route's way: not a block
        props.extend(new[: count - len(props)])
    return tuple(props)


def _passes(graph, start, end, existing, new) -> bool:
    """Whether the cheapest path around ``new`` still runs within 1 m of where ``new`` stands."""
    _, path = graph.astar(start, end, (*existing, *new))
    cx = sum((o.x0 + o.x1) / 2 for o in new) / len(new)
    cy = sum((o.y0 + o.y1) / 2 for o in new) / len(new)
    reach = max(max(o.x1 - o.x0, o.y1 - o.y0) for o in new) + 1.0
    return any(math.dist(graph.position(n)[:2], (cx, cy)) < reach for n in path)


def _direction(pts: np.ndarray, i: int) -> tuple[float, float]:
    a, b = pts[max(i - 2, 0)], pts[min(i + 2, len(pts) - 1)]
    dx, dy = b[0] - a[0], b[1] - a[1]
    norm = math.hypot(dx, dy) or 1.0
    return dx / norm, dy / norm


def _against_wall(graph, rng, pts, i) -> list[Obstacle]:
    """A box beside path point ``i``, pushed against the nearest wall or edge across the path."""
    cell = graph.world.heightfield.cell
    x, y, z = (float(v) for v in pts[i])
    dx, dy = _direction(pts, i)
    px, py = -dy, dx
    for sgn in rng.permutation([-1.0, 1.0]):
        t = 0.0
        while t < 2.5:
            t += cell / 2
            ix, iy = int((x + sgn * px * t) // cell), int((y + sgn * py * t) // cell)
            col = graph.heights[:, min(max(iy, 0), graph.shape[1] - 1), min(max(ix, 0), graph.shape[2] - 1)]
            if not np.any(np.abs(col - z) <= graph.step_height + 1e-6):
                break
        if t >= 2.5:
            continue
        w = float(rng.uniform(0.6, 1.2))
        c = t - cell / 2 - w / 2  # the box's centre, its far side at the wall
        return [_box_at(rng, x + sgn * px * c, y + sgn * py * c, z, w, w)]
    return []


def _cluster(graph, rng, pts, i, n, close: bool) -> list[Obstacle]:
    """``n`` (2-3) boxes touching side by side across the path at point ``i`` (``close``: as wide as
    the free width there, so that the way is shut), or along it."""
    x, y, z = (float(v) for v in pts[i])
    dx, dy = _direction(pts, i)
    across = close or rng.random() < 0.6
    ux, uy = (-dy, dx) if across else (dx, dy)
    if close:
        width = float(_widths(graph, pts[i : i + 1] if i == 0 else pts[i - 1 : i + 2])[0 if i == 0 else 1])
        n = max(2, min(3, math.ceil((width + 0.4) / 1.2)))
        size = (width + 0.4) / n
    else:
        n = max(2, n)
        size = float(rng.uniform(0.7, 1.2))
    first = -(n - 1) / 2 * size + (0.0 if close else float(rng.uniform(-0.4, 0.4)))
    boxes = []
    for k in range(n):
        c = first + k * size
        boxes.append(_box_at(rng, x + ux * c, y + uy * c, z, size + 0.02, size + 0.02))  # touching
    return boxes
