"""Tasks of the curriculum (paper section III-F): a spawn, a goal, and optionally random obstacles.

- **easy**: a goal within ``easy_radius`` (4.5 m) of the spawn. A share ``easy_on_structures``
  (half) of them stand on a structure (roof, ramp, stairs, platform, at least 0.5 m up), as the paper
  places its targets "in one of the buildings", with the spawn on open ground near it (anywhere in
  the scene, not only in its spawn regions, which keep clear of buildings); the others anywhere
  walkable near a spawn-region start. Climbing is then learnt where the way up is in view;
- **hard**: a goal on a building's roof, a platform or high on stairs, up to ``hard_max_distance``
  (30 m) away in a straight line and ``hard_max_path`` (45 m) along the walkable graph, so that the
  goal can be reached well within the episode's time;
- **trip**: an open-world trip, a goal ``TRIP_DISTANCE`` (100-350 m) away in a straight line, on a
  structure (as hard goals) or on the ground, half and half: a test condition for route-guided
  policies, whose time limit grows with the path (the env's ``max_decisions`` must allow it);
- **upper**: a start on an upper floor or a roof (at least ``UPPER_MIN_HEIGHT`` up), a goal
  ``UPPER_PATH`` (15-45 m) of walking away, below it (at least 1 m lower) seven times in ten, else
  anywhere: going down by a drop, stairs or a ramp.

With ``start_anywhere``, that share of easy and hard tasks starts anywhere walkable (an open cell on
any floor, roofs and upper floors included) instead of in the scene's spawn regions.

Every goal is reachable: the sampler searches the layered walkable graph (with jump links) from the
spawn and draws goals only among the nodes it reached. All draws come from the generator passed in.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from npc_sdk.errors import NpcSdkError
from npc_sdk.runtime.contract import LINK_CODES, OBJECT_CODE_BY_NAME
from npc_sdk.runtime.route import Route
from npc_sdk.sim_reference.navgraph import WalkGraph
from npc_sdk.sim_reference.routes import place_props, plan_route, route_nodes
from npc_sdk.sim_reference.world import Obstacle
from npc_sdk.task_params import DIFFICULTIES, PROP_CODES, PROP_LAYOUTS, ROUTE_SOURCES, TASK_DEFAULTS

__all__ = ["DIFFICULTIES", "Task", "TaskSampler"]

JUMP_UP = LINK_CODES["jump_up"]
SDK_TOLERANCES = (0.25, 0.6, 1.2)
"""String-pulling tolerances (m) of the SDK's routes in the ``mixed`` source: dense to sparse corners."""
BLOCK_TRIES = 100
"""Tasks drawn at most for one whose route a cluster can close (the ``block`` layout)."""
UPPER_MIN_HEIGHT = 2.0
"""An ``upper`` task starts at least this many metres above the ground."""
UPPER_PATH = (15.0, 45.0)
"""...and its goal lies this many metres of walking away (m)."""
TRIP_DISTANCE = (100.0, 350.0)
"""Straight-line distance (m) of a ``trip`` goal from its spawn: open-world trips across a city."""
HARD_CODES = (OBJECT_CODE_BY_NAME["building"], OBJECT_CODE_BY_NAME["platform"], OBJECT_CODE_BY_NAME["stairs"])


@dataclass(frozen=True)
class Task:
    """One episode's task."""

    difficulty: str
    spawn: tuple[float, float, float]
    yaw: float
    goal: tuple[float, float, float]
    shortest_path: float
    """Length (m) of the graph's shortest path from spawn to goal (through its cell centres), ℓ of SPL."""
    obstacles: tuple[Obstacle, ...] = ()
    """Every box in the way at run time: the random obstacles, then the props."""
    route: Route | None = None
    """The route planned on the static scene (it knows none of the obstacles), when routes are on."""
    props: int = 0
    """How many of ``obstacles`` (the last ones) are props placed on the route."""
    route_source: str = "sdk"
    """Where ``route`` came from: ``sdk`` (the walk graph) or ``recast`` (a Recast/Detour NavMesh)."""


class TaskSampler:
    """Draws reachable tasks in a world.

    Args:
        graph: the world's walkable graph.
        easy_radius: easy goals lie within this straight-line distance (m) of the spawn.
        hard_max_distance: hard goals lie within this straight-line distance (m).
        hard_max_path: hard goals lie within this path cost (m, jumps with their penalty).
        obstacles: number of random obstacle boxes per task (test phase, section V); 0 for none.
        routes: plan each task's route on the static scene (``Task.route``).
        props: boxes placed on that route's ground cells, which the route does not know (implies
            ``routes``); fewer where the route has no room (``Task.props`` says how many).
        hard_jump_share: share of hard tasks drawn among goals whose path takes a jump up (jumping
            stairs, a ledge): a training emphasis, 0 for the test phase (the natural share is ~7 %).
        start_anywhere: share of easy and hard tasks that start on any open walkable cell, upper
            floors and roofs included, rather than in the spawn regions (a training emphasis).
        prop_layout: where the props stand (``routes.PROP_LAYOUTS``; ``route`` by default).
        prop_codes: object codes the props are seen as, one drawn per prop (default ``obstacle``).
        route_source: ``sdk``, ``recast`` (the route from ``recast``, a
            :class:`~npc_sdk.sim_reference.recast.RecastNavMesh` of the scene; the task and its props
            are those of ``sdk``) or ``mixed`` (each task one of them, the SDK's string-pulled at a
            tolerance drawn from ``SDK_TOLERANCES``).
        recast: the NavMesh for ``recast`` and ``mixed``.
    """

    def __init__(
        self,
        graph: WalkGraph,
        easy_radius: float = TASK_DEFAULTS.easy_radius,
        hard_max_distance: float = TASK_DEFAULTS.hard_max_distance,
        obstacles: int = 0,
        hard_max_path: float = TASK_DEFAULTS.hard_max_path,
        easy_on_structures: float = TASK_DEFAULTS.easy_on_structures,
        min_distance: float = 1.5,
        routes: bool = False,
        props: int = 0,
        hard_jump_share: float = TASK_DEFAULTS.hard_jump_share,
        start_anywhere: float = 0.0,
        prop_layout: str = "route",
        prop_codes: tuple[str, ...] = ("obstacle",),
        route_source: str = "sdk",
        recast=None,
    ) -> None:
        if route_source not in ROUTE_SOURCES:
            raise NpcSdkError(f"route_source {route_source!r}: expected one of {', '.join(ROUTE_SOURCES)}")
        if route_source != "sdk" and recast is None:
            raise NpcSdkError(f"route_source {route_source!r} needs the scene's Recast NavMesh (recast=)")
        self.route_source = route_source
        self.recast = recast
        for name, share in (("hard_jump_share", hard_jump_share), ("start_anywhere", start_anywhere)):
            if not 0.0 <= share <= 1.0:
                raise NpcSdkError(f"{name} {share}: expected a share in [0, 1]")
        if prop_layout not in PROP_LAYOUTS:
            raise NpcSdkError(f"prop_layout {prop_layout!r}: expected one of {', '.join(PROP_LAYOUTS)}")
        bad = [c for c in prop_codes if c not in PROP_CODES]
        if bad or not prop_codes:
            raise NpcSdkError(
                f"prop_codes {list(prop_codes)!r}: expected names among {', '.join(PROP_CODES)}"
            )
        self.start_anywhere = start_anywhere
        self.prop_layout = prop_layout
        self.prop_codes = tuple(OBJECT_CODE_BY_NAME[c] for c in prop_codes)
        self.graph = graph
        self.hard_jump_share = hard_jump_share
        self.routes = routes or props > 0
        self.props = props
        self.easy_radius = easy_radius
        self.hard_max_distance = hard_max_distance
        self.hard_max_path = hard_max_path
        self.easy_on_structures = easy_on_structures
        self.obstacles = obstacles
        self.min_distance = min_distance
        scene = graph.world.scene
        self._spawn_weights = np.array([r.area for r in scene.spawns])
        self._spawn_weights /= self._spawn_weights.sum()
        hard = np.isin(graph.codes, HARD_CODES) & ~np.isnan(graph.heights)
        stairs = graph.codes == OBJECT_CODE_BY_NAME["stairs"]
        hard &= ~stairs | (graph.heights >= 1.0)  # high on stairs, not their first step
        hard &= _inner(graph)  # not on a wall's top or at an edge: where a goal can be stood beside
        self._hard = hard.reshape(-1)
        up = np.isin(graph.codes, (*HARD_CODES, OBJECT_CODE_BY_NAME["ramp"])) & (graph.heights >= 0.5)
        self._structure_goals = np.flatnonzero(up.reshape(-1))
        # Open ground: a level-0 cell whose 3 x 3 neighbourhood is walkable ground.
        ground = ~np.isnan(graph.heights[0]) & (graph.heights[0] == 0.0)
        openg = ground.copy()
        openg[1:-1, 1:-1] = np.all(
            [ground[1 + dy : ground.shape[0] - 1 + dy, 1 + dx : ground.shape[1] - 1 + dx]
             for dy in (-1, 0, 1) for dx in (-1, 0, 1)],
            axis=0,
        )  # fmt: skip
        openg[[0, -1], :] = False
        openg[:, [0, -1]] = False
        self._open_ground = openg
        self._open = np.flatnonzero(_open_nodes(graph).reshape(-1))
        """Every node whose 3 x 3 neighbourhood is walkable at its height: starts anywhere."""
        self._upper = self._open[graph.heights.reshape(-1)[self._open] >= UPPER_MIN_HEIGHT]

    def _spawn(self, rng: np.random.Generator) -> int:
        g = self.graph
        hf = g.world.heightfield
        for _ in range(1000):
            r = g.world.scene.spawns[int(rng.choice(len(self._spawn_weights), p=self._spawn_weights))]
            x, y = rng.uniform(r.x0, r.x1), rng.uniform(r.y0, r.y1)
            ix, iy = int(x // hf.cell), int(y // hf.cell)
            if not (1 <= ix < hf.nx - 1 and 1 <= iy < hf.ny - 1):
                continue
            # Open ground: this cell and its 8 neighbours walkable at ground level (not against a wall).
            if np.isnan(g.heights[0, iy - 1 : iy + 2, ix - 1 : ix + 2]).any():
                continue
            return g.node(0, ix, iy)
        raise NpcSdkError(f"scene {g.world.scene.name!r}: no open ground found in its spawn regions")

    def _obstacles(self, rng: np.random.Generator, spawn: tuple, goal: tuple) -> tuple[Obstacle, ...]:
        g = self.graph
        out: list[Obstacle] = []
        sx, sy, _ = spawn
        gx, gy, _ = goal
        cx, cy = (sx + gx) / 2, (sy + gy) / 2
        spread = max(6.0, math.dist((sx, sy), (gx, gy)) / 2 + 4.0)
        for _ in range(self.obstacles * 20):
            if len(out) == self.obstacles:
                break
            x, y = cx + rng.uniform(-spread, spread), cy + rng.uniform(-spread, spread)
            w, d = rng.uniform(0.6, 1.6), rng.uniform(0.6, 1.6)
            if min(math.dist((x, y), (sx, sy)), math.dist((x, y), (gx, gy))) < 2.0 + max(w, d):
                continue
            node = g.node_at(x, y, 0.0)
            if node is None:
                continue
            out.append(
                Obstacle(x - w / 2, y - d / 2, x + w / 2, y + d / 2, 0.0, float(rng.uniform(1.0, 2.0)))
            )
        return tuple(out)

    def sample(self, rng: np.random.Generator, difficulty: str) -> Task:
        """A reachable task of ``difficulty`` (``DIFFICULTIES``). With the ``block`` prop layout, only a
        task whose route a prop cluster closes (another way left) is kept."""
        if difficulty not in DIFFICULTIES:
            raise NpcSdkError(f"difficulty {difficulty!r}: expected one of {', '.join(DIFFICULTIES)}")
        if self.prop_layout != "block" or self.props <= 0:
            return self._sample(rng, difficulty)
        for _ in range(BLOCK_TRIES):
            task = self._sample(rng, difficulty)
            if task.props:
                return task
        raise NpcSdkError(
            f"scene {self.graph.world.scene.name!r}: no {difficulty} task in {BLOCK_TRIES} whose route a "
            "prop cluster can close with another way left (prop layout block)"
        )

    def _sample(self, rng: np.random.Generator, difficulty: str) -> Task:
        g = self.graph
        if difficulty == "trip":
            return self._trip(rng)
        if difficulty == "upper":
            return self._upper_task(rng)
        limit = self.easy_radius if difficulty == "easy" else self.hard_max_distance
        if difficulty == "easy" and self._structure_goals.size and rng.random() < self.easy_on_structures:
            task = self._easy_on_structure(rng)
            if task is not None:
                return task
        # Search only as far as a goal may be: a hard goal's path is at most hard_max_path, and a
        # 45 m window is ~8x fewer nodes than 4 x 30 + 10 m (a hard reset took ~0.4 s with it).
        reach = 4.0 * limit + 10.0 if difficulty == "easy" else min(4.0 * limit + 10.0, self.hard_max_path)
        jumps = difficulty == "hard" and self.hard_jump_share > 0 and rng.random() < self.hard_jump_share
        anywhere = self.start_anywhere > 0 and self._open.size > 0 and rng.random() < self.start_anywhere
        for attempt in range(200):
            start = int(rng.choice(self._open)) if anywhere else self._spawn(rng)
            spawn = g.position(start)
            result = g.search(start, max_cost=reach)
            candidates, costs = result.reached()
            if difficulty == "hard":
                keep = self._hard[candidates] & (costs <= self.hard_max_path)
                candidates, costs = candidates[keep], costs[keep]
            if candidates.size == 0:
                continue
            pos = self._positions(candidates)
            straight = np.linalg.norm(pos - np.asarray(spawn), axis=1)
            ok = candidates[(straight <= limit) & (straight >= self.min_distance)]
            if ok.size == 0:
                continue
            goal_node = int(rng.choice(ok))
            if jumps and attempt < 100:  # after 100 spawns without one, any hard goal
                goal_node = self._jump_goal(rng, result, ok)
                if goal_node < 0:
                    continue
            goal = g.position(goal_node)
            obstacles: tuple[Obstacle, ...] = ()
            path = g.path_length(result.path(goal_node))
            if self.obstacles:
                for _ in range(10):
                    obstacles = self._obstacles(rng, spawn, goal)
                    around = g.search(start, max_cost=reach, obstacles=obstacles)
                    if np.isfinite(around.cost(goal_node)):
                        path = g.path_length(around.path(goal_node))
                        break
                else:
                    obstacles = ()
            yaw = float(rng.uniform(-math.pi, math.pi))
            task = self._routed(rng, Task(difficulty, spawn, yaw, goal, path, obstacles))
            if jumps and attempt < 100 and task.route is not None and JUMP_UP not in task.route.kinds:
                continue  # the route climbs another way (a ramp, walkable stairs)
            return task
        raise NpcSdkError(
            f"scene {g.world.scene.name!r}: no reachable {difficulty} goal found after 200 spawns "
            f"(limit {limit:g} m)"
        )

    def _trip(self, rng: np.random.Generator) -> Task:
        """A goal 100-350 m away, reachable from a spawn-region start (A* over the walkable graph)."""
        g = self.graph
        lo, hi = TRIP_DISTANCE
        walkable = np.flatnonzero(~np.isnan(g.heights.reshape(-1)))
        ground = walkable[walkable < g.shape[1] * g.shape[2]]
        structure = np.flatnonzero(self._hard)
        for _ in range(200):
            start = self._spawn(rng)
            spawn = g.position(start)
            pool = structure if rng.random() < 0.5 and structure.size else ground
            goal_node = int(rng.choice(pool))
            goal = g.position(goal_node)
            if not lo <= math.dist(spawn[:2], goal[:2]) <= hi:
                continue
            cost, nodes = g.astar(start, goal_node)
            if not math.isfinite(cost):
                continue
            obstacles = self._obstacles(rng, spawn, goal) if self.obstacles else ()
            around = g.astar(start, goal_node, obstacles)[1] if obstacles else nodes
            if not around:  # the random boxes cut the goal off: none this time
                obstacles, around = (), nodes
            yaw = float(rng.uniform(-math.pi, math.pi))
            task = Task("trip", spawn, yaw, goal, g.path_length(around), obstacles)
            return self._routed(rng, task)
        raise NpcSdkError(
            f"scene {g.world.scene.name!r}: no reachable trip goal {lo:g}-{hi:g} m away after 200 spawns"
        )

    def _upper_task(self, rng: np.random.Generator) -> Task:
        """A start on an upper floor or a roof; a goal 15-45 m of walking away, mostly below it."""
        g = self.graph
        if self._upper.size == 0:
            raise NpcSdkError(
                f"scene {g.world.scene.name!r}: no open floor {UPPER_MIN_HEIGHT:g} m or more up to start on"
            )
        lo, hi = UPPER_PATH
        for _ in range(200):
            start = int(rng.choice(self._upper))
            spawn = g.position(start)
            below = rng.random() < 0.7
            result = g.search(start, max_cost=hi)
            candidates, costs = result.reached()
            keep = (costs >= lo) & (costs <= hi) & np.isin(candidates, self._open)
            if below:
                keep &= g.heights.reshape(-1)[candidates] <= spawn[2] - 1.0
            candidates = candidates[keep]
            if candidates.size == 0:
                continue
            goal_node = int(rng.choice(candidates))
            goal = g.position(goal_node)
            path = g.path_length(result.path(goal_node))
            obstacles = self._obstacles(rng, spawn, goal) if self.obstacles else ()
            if obstacles and not np.isfinite(
                g.search(start, max_cost=hi, obstacles=obstacles).cost(goal_node)
            ):
                obstacles = ()
            yaw = float(rng.uniform(-math.pi, math.pi))
            return self._routed(rng, Task("upper", spawn, yaw, goal, path, obstacles))
        raise NpcSdkError(
            f"scene {g.world.scene.name!r}: no goal {lo:g}-{hi:g} m of walking from an upper floor "
            "after 200 starts"
        )

    def _easy_on_structure(self, rng: np.random.Generator) -> Task | None:
        """An easy task whose goal stands on a structure, the spawn on open ground within reach."""
        g = self.graph
        hf = g.world.heightfield
        cell, r = hf.cell, self.easy_radius
        k = int(math.ceil(r / cell))
        for _ in range(100):
            goal_node = int(rng.choice(self._structure_goals))
            gx, gy, gz = g.position(goal_node)
            _, ix, iy = g.unravel(goal_node)
            y0, y1 = max(iy - k, 0), min(iy + k + 1, g.shape[1])
            x0, x1 = max(ix - k, 0), min(ix + k + 1, g.shape[2])
            cy, cx = np.nonzero(self._open_ground[y0:y1, x0:x1])
            if cy.size == 0:
                continue
            px, py = (cx + x0 + 0.5) * cell, (cy + y0 + 0.5) * cell
            d = np.sqrt((px - gx) ** 2 + (py - gy) ** 2 + gz**2)
            near = np.flatnonzero((d <= r) & (d >= self.min_distance))
            if near.size == 0:
                continue
            pick = int(rng.choice(near))
            start = g.node(0, int(cx[pick] + x0), int(cy[pick] + y0))
            result = g.search(start, max_cost=3.0 * r)
            if not np.isfinite(result.cost(goal_node)):  # the way up is not within 3x the radius
                continue
            path = g.path_length(result.path(goal_node))
            yaw = float(rng.uniform(-math.pi, math.pi))
            return self._routed(rng, Task("easy", g.position(start), yaw, (gx, gy, gz), path, ()))
        return None

    def _jump_goal(self, rng: np.random.Generator, result, ok: np.ndarray, tries: int = 12) -> int:
        """One of the goals ``ok`` whose path in ``result`` takes a jump up, or -1 (``tries`` drawn)."""
        g = self.graph
        for goal in rng.choice(ok, size=min(tries, ok.size), replace=False):
            path = result.path(int(goal))
            if any(
                g.heights.flat[v] > g.heights.flat[u] and g.is_jump(u, v) for u, v in itertools.pairwise(path)
            ):
                return int(goal)
        return -1

    def _routed(self, rng: np.random.Generator, task: Task) -> Task:
        """``task`` with its static route and, with ``props``, the props on it (the shortest path
        then goes around every box, as A* that knows them walks it)."""
        if not self.routes:
            return task
        g = self.graph
        nodes = route_nodes(g, task.spawn, task.goal)
        route = plan_route(g, task.spawn, task.goal, nodes)
        props = place_props(
            g,
            rng,
            nodes,
            self.props,
            task.spawn,
            task.goal,
            task.obstacles,
            layout=self.prop_layout,
            codes=self.prop_codes if self.prop_codes != (OBJECT_CODE_BY_NAME["obstacle"],) else (),
        )
        source = self.route_source
        if source == "mixed":
            source = "recast" if rng.random() < 0.5 else "sdk"
            if source == "sdk":
                route = plan_route(
                    g, task.spawn, task.goal, nodes, tolerance=float(rng.choice(SDK_TOLERANCES))
                )
        if source == "recast":
            baked = self.recast.route(task.spawn, task.goal)
            if baked is not None:
                route = baked
            else:  # the NavMesh finds no way (rare: a ledge without a link): the walk graph's route
                source = "sdk"
        task = dataclasses.replace(task, route=route, route_source=source)
        if not props:
            return task
        obstacles = (*task.obstacles, *props)
        _, around = g.astar(nodes[0], nodes[-1], obstacles)
        path = g.path_length(around) if around else task.shortest_path
        return dataclasses.replace(task, obstacles=obstacles, props=len(props), shortest_path=path)

    def _positions(self, nodes: np.ndarray) -> np.ndarray:
        g = self.graph
        _, ny, nx = g.shape
        level, rem = np.divmod(nodes, ny * nx)
        iy, ix = np.divmod(rem, nx)
        cell = g.world.heightfield.cell
        return np.stack([(ix + 0.5) * cell, (iy + 0.5) * cell, g.heights[level, iy, ix]], axis=1)


def _inner(graph: WalkGraph) -> np.ndarray:
    """Nodes whose 4 neighbours all have a surface within a jump of theirs (a tread of jump stairs, not
    a wall's top or a roof's edge): (L + 1, ny, nx) bools."""
    return _surrounded(graph, ((0, 1), (0, -1), (1, 0), (-1, 0)), graph.jump_reach)


def _open_nodes(graph: WalkGraph) -> np.ndarray:
    """Nodes whose 8 neighbours all have a surface within a step of theirs (room to stand and turn):
    (L + 1, ny, nx) bools."""
    ring = tuple((dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dx or dy)
    return _surrounded(graph, ring, graph.step_height)


def _surrounded(graph: WalkGraph, offsets: tuple[tuple[int, int], ...], reach: float) -> np.ndarray:
    """Nodes each of whose neighbours at ``offsets`` (dy, dx) has a surface within ``reach`` of theirs."""
    h = graph.heights
    levels, ny, nx = h.shape
    pad = np.full((levels, ny + 2, nx + 2), np.nan, np.float32)
    pad[:, 1:-1, 1:-1] = h
    out = ~np.isnan(h)
    with np.errstate(invalid="ignore"):
        for dy, dx in offsets:
            nb = pad[:, 1 + dy : ny + 1 + dy, 1 + dx : nx + 1 + dx]
            near = np.zeros(h.shape, bool)
            for lv in range(levels):
                near |= np.abs(nb[lv][None] - h) <= reach
            out &= near
    return out
