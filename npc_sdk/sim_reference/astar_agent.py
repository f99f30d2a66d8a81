"""The classic baseline the paper sets learning against: A* on the walkable graph plus a path follower.

:class:`AStarAgent` plans with :meth:`WalkGraph.astar` over the layered walkable graph (walk, drop,
jump-up and jump-across links, around the episode's obstacles) and follows the path with the same six
commands a policy sends, through the same controller and animation graph, so it moves with the same
animations and timing as a learned policy. It reads the character's pose from the env each decision:

- facing the next waypoint (pure pursuit, ``lookahead`` metres along the path) within
  ``turn_tolerance``: ``forward``; otherwise ``turn left`` / ``turn right``;
- before a jump link (a riser above ``step_height`` or a gap), facing the landing cell: ``jump
  forward`` from 1.05-1.3 m before its centre (``backward`` first when closer, since a take-off
  that touches the riser's face loses its forward speed);
- stuck (no progress along the path for ``replan_after`` decisions): plan again from where it stands.

With ``smooth``, each flat run of walking links of the cell path is string-pulled (Douglas-Peucker,
``SMOOTH_TOLERANCE``) and resampled at half-metre spacing, the way a route is: on a line between
cell directions the pure pursuit then holds one heading instead of following the cells' staircase.

As a teacher (``field=True``, :meth:`label`), it plans once per episode a distance-to-goal field over
the whole neighbourhood (:meth:`WalkGraph.search_to`), and then reads the cheapest path from wherever
the character stands in a tenth of a millisecond: the command A* would send from any state a learner
drives the character into (DAgger, Ross et al. 2011; ``npc_sdk.train.imitation``).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from npc_sdk.runtime.contract import COMMAND_CODES
from npc_sdk.runtime.route import douglas_peucker
from npc_sdk.sim_reference.navgraph import SearchResult, WalkGraph

__all__ = ["SMOOTH_SPACING", "SMOOTH_TOLERANCE", "AStarAgent", "string_pulled"]

SMOOTH_TOLERANCE = 0.2
"""Metres a smoothed path may stray from the cells it was planned through (``smooth``)."""
SMOOTH_SPACING = 0.5
"""Most metres between the waypoints of a smoothed path's straight runs."""

FORWARD = COMMAND_CODES["forward"]
BACKWARD = COMMAND_CODES["backward"]
TURN_LEFT = COMMAND_CODES["turn_left"]
TURN_RIGHT = COMMAND_CODES["turn_right"]
JUMP_FORWARD = COMMAND_CODES["jump_forward"]


class AStarAgent:
    """Plans with A* and follows the path through the six commands (``act`` once per decision).

    Args:
        env: the :class:`~npc_sdk.sim_reference.env.NavEnv` it plays in; call :meth:`reset` after
            each ``env.reset``.
        lookahead: pure-pursuit distance (m) along the path.
        turn_tolerance: heading error (rad) under which it walks rather than turns.
        replan_after: decisions without progress along the path before it plans again.
        edge_cost: metres added for each ledge cell on the path (see :meth:`WalkGraph.astar`).
        field: plan by a distance-to-goal field computed at :meth:`reset` (``field_margin`` metres
            around the spawn and the goal) instead of an A* search each time: the teacher's mode.
        knows_obstacles: plan around the episode's obstacles and props (the privileged teacher, a
            NavMesh rebaked after they were placed); False plans on the scene as baked, as the route
            does: the "A*, same stale route" baseline, which replans when stuck but never learns of
            the box in its way.
        smooth: follow the path string-pulled on its flat runs (:func:`string_pulled`) rather than
            cell by cell: the pretraining's teacher (``pretrain.teacher_smooth``).
        route_weight: with ``field``, metres of cost per metre of distance from the env's current
            route for each cell the path enters (``WalkGraph.search_to``): the teacher keeps to the
            route the student sees wherever it is free, and goes back to it after a detour around a
            prop (``pretrain.teacher_route_weight``).
    """

    def __init__(
        self,
        env,
        lookahead: float = 1.0,
        turn_tolerance: float = 0.2,
        replan_after: int = 30,
        edge_cost: float = 2.0,
        field: bool = False,
        field_margin: float = 30.0,
        knows_obstacles: bool = True,
        smooth: bool = False,
        route_weight: float = 0.0,
    ) -> None:
        self.smooth = smooth
        self.route_weight = route_weight
        self._field_route = None
        self.edge_cost = edge_cost
        self.knows_obstacles = knows_obstacles
        self.field = field
        self.field_margin = field_margin
        self._to_goal: SearchResult | None = None
        self.env = env
        self.graph: WalkGraph = env.walk_graph
        self.lookahead = lookahead
        self.turn_tolerance = turn_tolerance
        self.replan_after = replan_after
        self.path: np.ndarray = np.zeros((0, 3))
        self.jumps: np.ndarray = np.zeros(0, bool)
        self.index = 0
        self.planned_cost = math.inf

    # -- planning ----------------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> bool:
        """Plan for the env's current task (``seed``, the task's, is not needed: A* draws nothing);
        False when the goal is unreachable from the start."""
        self._to_goal = None
        self.graph = self.env.walk_graph  # a scene family's env changes scene between episodes
        if self.field:
            self._plan_field()
        return self._plan()

    def _plan_field(self) -> None:
        """The distance-to-goal field around where the character stands and the goal (with
        ``route_weight``, kept to the env's current route)."""
        env, g = self.env, self.graph
        c = env.body.controller
        self._to_goal = None
        self._field_route = route = getattr(env, "route", None) if self.route_weight > 0 else None
        start, goal = g.nearest_node(c.x, c.y, c.z), g.node_at(*env.task.goal)
        if start is not None and goal is not None:
            self._to_goal = g.search_to(
                goal,
                (start,),
                self.field_margin,
                self._obstacles(),
                edge_cost=self.edge_cost,
                route=None if route is None else route.waypoints,
                route_weight=self.route_weight,
            )

    def _obstacles(self) -> tuple:
        return self.env.task.obstacles if self.knows_obstacles else ()

    def label(self) -> int | None:
        """The command A* would send from where the character stands now (None in the air, where
        every command is ignored). Plans again from here first, so a learner's detours get the
        teacher's answer for the state they led to, not for the teacher's own path."""
        if not self.env.body.controller.grounded:
            return None
        if self.route_weight > 0 and getattr(self.env, "route", None) is not self._field_route:
            self._plan_field()  # the host planned a new route: keep to that one
        self._plan()
        return self.act()

    def _plan(self) -> bool:
        env, g = self.env, self.graph
        c = env.body.controller
        start = g.nearest_node(c.x, c.y, c.z)
        goal = g.node_at(*env.task.goal)
        self._stall, self._best = 0, -1
        self._jump: int | None = None
        if start is None or goal is None:
            self.path, self.jumps, self.index = np.zeros((0, 3)), np.zeros(0, bool), 0
            return False
        if self.field:
            field = self._to_goal
            cost = math.inf if field is None else field.cost(start)
            nodes = field.path(start)[::-1] if field is not None and math.isfinite(cost) else []
        else:
            cost, nodes = g.astar(start, goal, self._obstacles(), edge_cost=self.edge_cost)
        self.planned_cost = cost
        if not nodes:  # out of the field's window, or cut off from the goal
            self.path, self.jumps, self.index = np.zeros((0, 3)), np.zeros(0, bool), 0
            return False
        pts = np.array([g.position(n) for n in nodes]).reshape(-1, 3)
        pts[-1, :2] = env.task.goal[:2]  # the goal's own point, not its cell centre
        self.path = pts
        # Link k (pts[k] -> pts[k+1]) is a jump when it climbs more than a step (not on walkable
        # stairs) or spans a gap.
        self.jumps = np.array([g.is_jump(a, b) for a, b in itertools.pairwise(nodes)], bool)
        if self.smooth:
            self.path, self.jumps = string_pulled(self.path, self.jumps)
        self.index = 0
        return len(nodes) > 0

    def play(self) -> dict:
        """Plan for the env's current task and play it to its end; the last step's ``info``."""
        self.reset()
        done, info = False, {}
        while not done:
            _, _, terminated, truncated, info = self.env.step(self.act())
            done = terminated or truncated
        return info

    # -- acting ------------------------------------------------------------------------------------

    def act(self, obs: dict | None = None) -> int:
        """The command for this decision (from the env's state, which A* knows: ``obs`` is not read)."""
        c = self.env.body.controller
        if len(self.path) == 0:
            return TURN_LEFT  # nothing to follow: look around (the episode will time out)
        if not c.grounded:
            return FORWARD  # in the air every command is ignored; nothing to decide
        here = np.array([c.x, c.y, c.z])
        self._advance(here)
        if self._stall >= self.replan_after:
            self._plan()
            if len(self.path) == 0:
                return TURN_LEFT
            self._advance(here)
        i = self.index
        if self._jump is not None:  # committed to a jump: keep at it until landed on its far side
            landing = self.path[self._jump + 1]
            if abs(here[2] - landing[2]) < 0.2 or _flat(here, self.path[self._jump]) > 2.5:
                self._jump = None
            else:
                i = self._jump
        if i < len(self.jumps) and self.jumps[i]:
            self._jump = i
            # A jump link: walk at the landing cell, and jump forward once close enough to clear the
            # riser (taking off too near its face hits it before the body rises) or at the gap's edge.
            landing = self.path[i + 1]
            span = _flat(self.path[i], landing)
            err = _heading_error(c.yaw, here, landing)
            if abs(err) > 0.12:
                return TURN_LEFT if err > 0 else TURN_RIGHT
            d = _flat(here, landing)
            # The riser's face lies 0.25-0.5 m before the landing cell's centre: take off at least a
            # radius plus 0.25 m before it, since a take-off touching the face loses its speed.
            if span < 0.75 and d < 1.05 and self._room_behind(c):
                return BACKWARD
            return JUMP_FORWARD if d <= max(1.3, span + 0.1) else FORWARD
        target = self._target(here)
        err = _heading_error(c.yaw, here, target)
        if abs(err) <= self.turn_tolerance:
            return FORWARD
        return TURN_LEFT if err > 0 else TURN_RIGHT

    def _room_behind(self, c) -> bool:
        """Whether a step back keeps the feet on the surface they stand on (not off a tread)."""
        bx, by = c.x - 0.4 * math.cos(c.yaw), c.y - 0.4 * math.sin(c.yaw)
        node = self.graph.node_at(bx, by, c.z, tolerance=0.05)
        return node is not None and abs(self.graph.position(node)[2] - c.z) < 0.05

    def _advance(self, here: np.ndarray) -> None:
        """Set the path index to the waypoint the character is at: the nearest one at its level.

        The index moves back when the character has fallen off the path (a missed jump).
        """
        lo, hi = max(self.index - 8, 0), min(self.index + 12, len(self.path))
        window = self.path[lo:hi]
        d = np.hypot(window[:, 0] - here[0], window[:, 1] - here[1]) + 4.0 * np.abs(window[:, 2] - here[2])
        k = lo + int(np.argmin(d))
        # Past a waypoint once closer to the next one, unless the link to it is a jump or a drop not
        # yet made (the waypoint after a drop may lie back under the edge it falls from).
        while (
            k + 1 < len(self.path)
            and not self.jumps[k]
            and self.path[k + 1][2] >= self.path[k][2] - self.graph.step_height  # nor a drop not yet made
            and _flat(here, self.path[k + 1]) < _flat(self.path[k], self.path[k + 1])
        ):
            k += 1
        if k > self._best:
            self._best, self._stall = k, 0
        else:
            self._stall += 1
        self.index = k

    def _target(self, here: np.ndarray) -> np.ndarray:
        """The pure-pursuit point: ``lookahead`` metres ahead along the flat path, stopping at a jump,
        and short of a point the body cannot walk straight to (a door jamb's corner in the way)."""
        i = self.index
        j = i + 1
        level = self.path[i][2]
        # Cut corners only on the flat: on ramps and stairs a shortcut may meet a face the path avoids.
        while (
            j < len(self.path) - 1
            and not self.jumps[j - 1]
            and _flat(here, self.path[j]) < self.lookahead
            and abs(self.path[j + 1][2] - level) < 0.05
            and self._clear(here, self.path[j + 1], level)
        ):
            j += 1
        return self.path[min(j, len(self.path) - 1)]

    def _clear(self, here: np.ndarray, target: np.ndarray, level: float) -> bool:
        """Whether the body walks straight from ``here`` to ``target`` on the floor at ``level``: the
        line and its two sides a body radius out stay on cells with a surface within a step of it."""
        g = self.graph
        cell = g.world.heightfield.cell
        _, ny, nx = g.shape
        dx, dy = float(target[0] - here[0]), float(target[1] - here[1])
        length = math.hypot(dx, dy)
        if length < 1e-9:
            return True
        px, py = -dy / length * g.body_radius, dx / length * g.body_radius
        for t in np.linspace(0.0, 1.0, max(2, math.ceil(length / 0.15) + 1)):
            for side in (-1.0, 0.0, 1.0):
                x = float(here[0]) + t * dx + side * px
                y = float(here[1]) + t * dy + side * py
                ix, iy = int(x // cell), int(y // cell)
                if not (0 <= ix < nx and 0 <= iy < ny):
                    return False
                col = g.heights[:, iy, ix]
                if not np.any(np.abs(col - level) <= g.step_height + 1e-6):
                    return False
        return True


def string_pulled(
    path: np.ndarray,
    jumps: np.ndarray,
    tolerance: float = SMOOTH_TOLERANCE,
    spacing: float = SMOOTH_SPACING,
) -> tuple[np.ndarray, np.ndarray]:
    """The path ``path`` [N, 3] with each run of flat walking links (not a jump in ``jumps`` [N - 1],
    no change of height) string-pulled within ``tolerance`` metres and resampled at most ``spacing``
    metres apart; ramps, stairs and jumps keep their cells. Returns the new points and jump flags."""
    n = len(path)
    if n < 3:
        return path, jumps
    flat = ~jumps & (np.abs(np.diff(path[:, 2])) < 1e-6)
    # As Route.simplified: both ends of every other link are kept, the flat runs between are pulled.
    keep = np.zeros(n, bool)
    keep[0] = keep[-1] = True
    keep[1:][~flat] = True
    keep[:-1][~flat] = True
    for a, b in itertools.pairwise(np.flatnonzero(keep)):
        if b - a > 1:
            douglas_peucker(path, int(a), int(b), tolerance, keep)
    points, flags = [path[0]], []
    kept = np.flatnonzero(keep)
    for i, j in itertools.pairwise(kept):
        if j - i == 1:
            points.append(path[j])
            flags.append(bool(jumps[i]))
            continue
        step = path[j] - path[i]
        m = max(math.ceil(math.hypot(step[0], step[1]) / spacing), 1)
        points.extend(path[i] + step * (s / m) for s in range(1, m + 1))
        flags.extend([False] * m)
    return np.array(points), np.array(flags, bool)


def _flat(a, b) -> float:
    return math.hypot(float(a[0]) - float(b[0]), float(a[1]) - float(b[1]))


def _heading_error(yaw: float, here, target) -> float:
    """Signed angle (rad) from the facing ``yaw`` to the direction of ``target``; positive: turn left."""
    want = math.atan2(float(target[1]) - float(here[1]), float(target[0]) - float(here[0]))
    return (want - yaw + math.pi) % (2 * math.pi) - math.pi
