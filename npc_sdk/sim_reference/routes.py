"""Level 0 in the reference sim: routes planned on the static scene, and props the routes do not know.

:func:`plan_route` is the sim's NavMesh path query: A* over the :class:`WalkGraph` of the scene as
baked (no run-time obstacles), kept off ledges the way a NavMesh is eroded by the agent's radius, its
cells turned into waypoints with link kinds and string-pulled (``Route.simplified``). :func:`place_props`
drops boxes on a route's ground cells, away from its start and its goal, while the goal stays
reachable: the product's test condition, where the route was baked before the props were placed.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from npc_sdk.runtime.contract import BLOCKED_RADIUS, LINK_CODES
from npc_sdk.runtime.route import Route
from npc_sdk.sim_reference.navgraph import WalkGraph
from npc_sdk.sim_reference.world import Obstacle

__all__ = ["ROUTE_EDGE_COST", "ROUTE_TOLERANCE", "link_kinds", "place_props", "plan_route", "route_nodes"]

ROUTE_EDGE_COST = 2.0
"""Metres added for each ledge cell on a route (as the A* follower plans): routes keep off edges."""
ROUTE_TOLERANCE = 0.25
"""Metres a string-pulled route may stray from the cells it was planned through."""
STEP_RISE = 0.1
"""A rise between cells above this (m, up to the step height) is a ``step_up`` link; below, ``walk``."""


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
) -> tuple[Obstacle, ...]:
    """Up to ``count`` boxes on the ground cells of the path ``nodes``, each at least ``clearance``
    metres from the spawn and the goal and ``spacing`` metres along the path from the others, with the
    goal still reachable around them (and ``existing`` obstacles). Fewer where the path has no room.

    A prop is a box of 0.6-1.6 m by 0.6-1.6 m, 1-2 m tall, centred within 0.3 m of a path cell: it
    stands in the way, so walking the route as baked runs into it."""
    if count <= 0 or len(nodes) < 3:
        return ()
    pts = np.array([graph.position(n) for n in nodes], np.float64)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    levels = np.array([graph.unravel(n)[0] for n in nodes])
    kinds = np.array(link_kinds(graph, nodes))
    near_link = np.zeros(len(nodes), bool)  # a prop right at a jump or a drop would block the link
    for i in np.flatnonzero(kinds != LINK_CODES["walk"]):
        near_link[max(i - 3, 0) : i + 3] = True
    ground = (levels == 0) & (np.abs(pts[:, 2]) < 1e-6) & ~near_link
    far = (
        (np.hypot(pts[:, 0] - spawn[0], pts[:, 1] - spawn[1]) >= clearance)
        & (np.hypot(pts[:, 0] - goal[0], pts[:, 1] - goal[1]) >= clearance)
        & (arc >= clearance)
        & (arc[-1] - arc >= clearance)
    )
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
