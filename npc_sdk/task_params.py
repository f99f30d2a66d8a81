"""The task distribution's defaults (paper section III-F), written once.

:class:`~npc_sdk.sim_reference.tasks.TaskSampler`, :class:`~npc_sdk.sim_reference.env.NavEnv` and the
training config (``env`` and ``curriculum`` sections) all take their defaults from :data:`TASK_DEFAULTS`.
Standard library only, so the config and the CLI read it without the simulation's packages.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "DEFAULT_MAX_DECISIONS",
    "DEFAULT_TICKS_PER_DECISION",
    "DEFAULT_TIME_LIMIT_FACTOR",
    "DIFFICULTIES",
    "PROP_CODES",
    "PROP_LAYOUTS",
    "ROUTE_SOURCES",
    "TASK_DEFAULTS",
    "TaskParams",
]

DEFAULT_TICKS_PER_DECISION = 6
"""Physics ticks a command is repeated for (paper Fig. 7's k): 6 x 1/60 s = one decision every 0.1 s."""
DEFAULT_MAX_DECISIONS = 500
"""Decisions before truncation: 50 s of play, over twice the time a 30 m hard task needs at walking speed."""
DEFAULT_TIME_LIMIT_FACTOR = 3.0
"""Truncate sooner: after this many times the decisions the shortest path needs, plus 5 s (0: off)."""

DIFFICULTIES = ("easy", "hard", "trip", "upper")
"""Task difficulties: the curriculum's two, ``trip`` (an open-world trip, a test condition) and
``upper`` (a start on an upper floor or a roof, a goal below or across it)."""


PROP_LAYOUTS = ("route", "choke", "cluster", "wall", "mixed", "choke_cluster", "block", "any")
"""Where props stand (``sim_reference.routes.place_props``): on the route as the shipped policy
trained (``route``), at its choke points, in touching clusters, against walls, a mix of these four,
choke points and clusters (``choke_cluster``, the hand-authored suite's test), or a cluster that
closes a choke point where another way exists (``block``), or a mix of all five kinds (``any``: the
real-level training layout, which puts blocked routes into training)."""
PROP_CODES = ("obstacle", "wall", "building")
"""Object codes a prop may be seen as: hosts code a crate as an obstacle, a wall or a building."""


ROUTE_SOURCES = ("sdk", "recast", "mixed")
"""Where an episode's route comes from: the SDK's walk graph (A* through 0.5 m cells, kept off ledges,
string-pulled at 0.25 m), a NavMesh baked by Recast/Detour (its corners only, 0.3 m from walls), or
each episode one of the two with the SDK's routes pulled at 0.25-1.2 m (the training mix)."""


@dataclass(frozen=True)
class TaskParams:
    """Where the curriculum's goals are drawn."""

    easy_radius: float = 4.5
    """Easy goals lie within this straight-line distance (m) of the spawn (the paper's 4.5 ud)."""
    hard_max_distance: float = 30.0
    """Hard goals lie within this straight-line distance (m) of the spawn..."""
    hard_max_path: float = 45.0
    """...and within this walking distance (m, jumps with their penalty) along the walkable graph."""
    easy_on_structures: float = 0.5
    """Share of easy goals standing on a structure (roof, ramp, stairs, platform), the spawn on open
    ground near it: the paper places its targets "in one of the buildings"."""
    hard_jump_share: float = 0.0
    """Share of hard tasks drawn among goals whose path takes a jump up (a training emphasis; 0 keeps
    the natural share, about 7 % of the city's hard tasks)."""


TASK_DEFAULTS = TaskParams()
