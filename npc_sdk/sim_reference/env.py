"""``npc_sdk/Nav-v0``: point-to-point navigation of an animated character (paper sections III, IV)."""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from npc_sdk.anim_graph import AnimGraph
from npc_sdk.errors import InputError
from npc_sdk.runtime.contract import (
    DEFAULT_ALPHA,
    DEFAULT_MAX_RANGE,
    FRAME_STACK_FF,
    GOAL_HEIGHT,
    GOAL_RADIUS,
    IMAGE_SIZE,
    NUM_COMMANDS,
    OBJECT_CODE_BY_NAME,
    OBJECT_CODES,
    linear_size,
)
from npc_sdk.runtime.controller import ControllerParams
from npc_sdk.runtime.observation import FrameStack, npc_frame, visual_frame
from npc_sdk.runtime.reward import ProgressReward, touches_goal
from npc_sdk.runtime.route import Route, RouteFeatures, RouteParams, RouteTracker
from npc_sdk.sim_reference.body import AgentBody
from npc_sdk.sim_reference.navgraph import SearchResult, WalkGraph
from npc_sdk.sim_reference.raycast import RaySensor
from npc_sdk.sim_reference.routes import plan_route
from npc_sdk.sim_reference.scene import Scene, load_scene
from npc_sdk.sim_reference.tasks import DIFFICULTIES, Task, TaskSampler
from npc_sdk.sim_reference.world import World
from npc_sdk.task_params import (
    DEFAULT_MAX_DECISIONS,
    DEFAULT_TICKS_PER_DECISION,
    DEFAULT_TIME_LIMIT_FACTOR,
    ROUTE_SOURCES,
    TASK_DEFAULTS,
)

__all__ = ["DEFAULT_TICKS_PER_DECISION", "HOST_CODINGS", "NavEnv", "host_coding"]


HOST_CODINGS = (
    {"platform": "building"},
    {"building": "platform"},
    {"stairs": "platform", "ramp": "platform"},
    {"wall": "building"},
    {"obstacle": "wall"},
    {"stairs": "building", "ramp": "building"},
)
"""How other hosts code what the sim codes otherwise (``code_variation``): one that has no code for
slabs, or none for roofs, none for stairs and ramps, walls as buildings, crates as walls."""


def host_coding(rng: np.random.Generator) -> np.ndarray:
    """A host's coding drawn from ``HOST_CODINGS`` (each taken with probability 0.4, at least one):
    a table from the sim's object codes to the codes its rays report."""
    table = np.arange(len(OBJECT_CODES), dtype=np.uint8)
    take = rng.random(len(HOST_CODINGS)) < 0.4
    if not take.any():
        take[int(rng.integers(len(HOST_CODINGS)))] = True
    for k in np.flatnonzero(take):
        for a, b in HOST_CODINGS[k].items():
            table[table == OBJECT_CODE_BY_NAME[a]] = OBJECT_CODE_BY_NAME[b]
    return table


_CACHE_SIZE = 32
"""Worlds (and NavMeshes) a process keeps, the least recently used dropped first: more than a training
config's scenes list usually holds (a dropped one is rebuilt from the on-disk heightfield cache)."""
_WORLDS: OrderedDict[tuple, tuple[World, WalkGraph]] = OrderedDict()
_NAVMESHES: OrderedDict[tuple, object] = OrderedDict()


def _scene_key(scene: Scene) -> str:
    """A scene's identity: the digest of its JSON, not the JSON itself (a city's is megabytes)."""
    return hashlib.sha256(scene.to_json().encode("utf-8")).hexdigest()


def _cached(table: OrderedDict, key: tuple, build):
    if key in table:
        table.move_to_end(key)
    else:
        table[key] = build()
        while len(table) > _CACHE_SIZE:
            table.popitem(last=False)
    return table[key]


def _navmesh(scene: Scene, graph: WalkGraph):
    """One Recast NavMesh per scene and body in a process (read-only, shared by envs)."""
    from npc_sdk.sim_reference.recast import RecastNavMesh

    key = (_scene_key(scene), graph.body_radius, graph.body_height, graph.step_height)
    return _cached(_NAVMESHES, key, lambda: RecastNavMesh(scene, graph))


def _world(scene: Scene, params: ControllerParams, cache: bool) -> tuple[World, WalkGraph]:
    """One world and walk graph per scene and body size in a process (read-only, shared by envs)."""

    def build() -> tuple[World, WalkGraph]:
        world = World.from_scene(scene, cache=cache)
        return world, WalkGraph.from_world(world, params)

    key = (_scene_key(scene), params.body_height, params.step_height, params.jump_height, cache)
    return _cached(_WORLDS, key, build)


class NavEnv(gym.Env):
    """Navigate an animated character to a goal in a 2.5-D city, through the two-level control.

    ## Description

    The paper's point-to-point navigation task (Gomes et al., sections III–IV). The policy (level 1)
    picks one of six commands every decision; the character controller and animation graph of
    ``npc_sdk.runtime`` (level 2) execute it for ``ticks_per_decision`` physics ticks of 1/60 s. The
    animation decides when effects happen: a jump's impulse fires at the take-off clip's event, and
    commands are ignored while a jump plays. The world is a layered heightfield plus a pymunk space
    (walls block by vertical overlap); the goal is a cylinder of radius 0.5 m and height 1 m.

    ## Action Space

    ``Discrete(6)`` (``spec/commands.md``):

    | code | command | action vector (fb, lr, ju, jf) |
    |---|---|---|
    | 0 | forward | (1, 0, 0, 0) |
    | 1 | backward | (-0.5, 0, 0, 0) |
    | 2 | turn left | (0, 1, 0, 0) |
    | 3 | turn right | (0, -1, 0, 0) |
    | 4 | jump | (0, 0, 1, 0) |
    | 5 | jump forward | (0, 0, 0, 1) |

    ## Observation Space

    ``Dict(visual=Box(0, 1, (T, 30, 30), float32), linear=Box(-1, 1, (T·F,), float32))``: the last
    ``T`` frames (``frame_stack``, 4 or 8), oldest first, padded at reset by repeating the first
    frame. One linear frame (``spec/observation.md``; ``F`` = 19, or 17 without the animation status):

    | offset | field | size | normalisation |
    |---|---|---|---|
    | 0 | goal_direction d_t | 3 | unit vector to the goal |
    | 3 | goal_distance D_t | 1 | min(D / 30 m, 1) |
    | 4 | forward f_t | 3 | unit vector |
    | 7 | goal_alignment δ_t | 1 | f_t · d_t |
    | 8 | grounded g_t | 1 | 0 or 1 (dropped in VAR1) |
    | 9 | height h_t | 1 | clip(z / 35 m, 0, 1) (dropped in VAR1) |
    | 10 | touch_wall T_w | 1 | 0 or 1 |
    | 11 | touch_goal T_g | 1 | 0 or 1 |
    | 12 | previous_command a_{t-1} | 6 | one-hot |
    | 18 | reward r_t | 1 | clip(r, -1, 1) |

    With ``route=True`` (route-guided, contract 1.1) each linear frame is followed by the 16 route
    fields of ``spec/observation.md`` ("Route-guided frames"): the lookahead target, the next link,
    the remaining route and ``off_route``, from the episode's route planned on the static scene
    (``spec/route.md``), so ``F`` = 35. Past the goal horizon (40 m of route, contract 1.2), the goal
    fields point at the route goal, the point 40 m on along the route.

    The visual frame is the 30 × 30 ray-cast image of object codes through a 90° frustum from the
    eyes, each code stored as ``code / 8`` (0 none, 1 ground, 2 wall, 3 building, 4 ramp, 5 stairs,
    6 platform, 7 obstacle, 8 goal).

    ## Rewards

    Eq. 2 as ``spec/reward.md`` states it: progress beyond the best distance so far, minus ``alpha``
    per decision, plus 100 on touching the goal.

    ## Starting State

    The agent stands idle on open ground in one of the scene's spawn regions, facing a random yaw.
    The goal is drawn by difficulty: ``easy`` within 4.5 m (half of them on a structure, the spawn
    on open ground near it), ``hard`` on a roof, platform or high on
    stairs within ``hard_max_distance`` (and ``hard_max_path`` of walking); every goal is reachable
    through the walkable graph with jump links. With ``random_obstacles`` > 0, that many boxes are
    placed at random (test phase); with ``route_props`` > 0, up to that many props stand on the
    route's ground cells (the route does not know them).

    ## Episode End

    Terminated when the agent touches the goal (success). Truncated after ``max_decisions``, or
    sooner: after ``time_limit_factor`` (3) times the decisions the shortest path needs at walking
    speed, plus 5 s (50 decisions); 0 turns this off. An easy goal 3 m away gets 114 decisions.

    ## Arguments

    - ``scene``: a ``Scene``, a path to a scene JSON, or a bundled name (``"city"``, the default 400 ×
      400 × 35 m map; ``"playground"``).
    - ``difficulty``: ``"easy"`` or ``"hard"``; ``reset(options={"difficulty": ...})`` overrides it,
      and ``reset(options={"task": Task(...)})`` plays a given task (scripted tests, evaluation).
    - ``frame_stack``: T (default 4). ``animation_status``: include S_t (False for VAR1).
    - ``random_obstacles``: obstacle boxes per episode (default 0).
    - ``alpha``: the per-decision penalty (default 0.01).
    - ``ticks_per_decision`` (default 6), ``max_decisions`` (default 500), ``max_range`` (default
      40 m), ``easy_radius`` (default 4.5 m), ``hard_max_distance`` (default 30 m),
      ``hard_max_path`` (default 45 m), ``easy_on_structures`` (default 0.5), ``hard_jump_share``
      (default 0: the share of hard tasks drawn among goals whose path takes a jump up, for training),
      ``time_limit_factor`` (default 3), ``path_distance`` (default False: also report the walkable
      graph's distance to the goal, below), ``route`` (default False: route-guided observation),
      ``route_props`` (default 0: props on the route, needs ``route``), ``route_replan`` (default
      False: on ``off_route`` or ``blocked``, plan a new route from where the agent stands, around
      the places it was blocked at, as a host does),
      ``route_params`` (``RouteParams``: a policy's ``route`` metadata; default this contract's),
      ``start_anywhere`` (default 0: the share of easy and hard tasks that start on any open floor,
      roofs and upper floors included), ``prop_layout`` (default ``"route"``: where the props stand,
      ``routes.PROP_LAYOUTS``), ``prop_codes`` (default ``("obstacle",)``: the codes props are seen
      as, one drawn per prop), ``code_variation`` (default 0: the share of episodes whose rays report
      another host's coding, ``HOST_CODINGS``), ``route_source`` (default ``"sdk"``: the walk
      graph's routes; ``"recast"``: a Recast/Detour NavMesh's, the same tasks and props; ``"mixed"``:
      either, per episode, the SDK's pulled at 0.25-1.2 m), ``params``
      (``ControllerParams``), ``graph`` (``AnimGraph``), ``cache`` (use the on-disk heightfield cache).

    ``info`` holds ``success``, ``distance`` (m to the goal), ``path_length`` (m walked),
    ``shortest_path`` (m, for SPL), ``difficulty``, ``decisions``, ``animation_state``,
    ``obstacles`` (boxes in the way: random obstacles and props); with ``route``, also ``props`` (how
    many of them are props), ``off_route``, ``blocked`` (stalled on the route, spec/route.md),
    ``replans`` (new routes planned this episode) and ``blocked_replans`` (those for a block); with
    ``path_distance``, also ``path_distance``: the cost (m, jumps with their penalty) of the cheapest
    walkable path from the agent to the goal, from a distance field searched at reset (its last value
    while the agent is in the air or off the field). The trainer's potential-based shaping uses it;
    the reward and the observation stay Eq. 2.

    ## Version History

    - v0: first version.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 (gymnasium's own)

    def __init__(
        self,
        scene: Scene | str | Path = "city",
        *,
        difficulty: str = "easy",
        frame_stack: int = FRAME_STACK_FF,
        animation_status: bool = True,
        random_obstacles: int = 0,
        alpha: float = DEFAULT_ALPHA,
        ticks_per_decision: int = DEFAULT_TICKS_PER_DECISION,
        max_decisions: int = DEFAULT_MAX_DECISIONS,
        max_range: float = DEFAULT_MAX_RANGE,
        easy_radius: float = TASK_DEFAULTS.easy_radius,
        hard_max_distance: float = TASK_DEFAULTS.hard_max_distance,
        hard_max_path: float = TASK_DEFAULTS.hard_max_path,
        easy_on_structures: float = TASK_DEFAULTS.easy_on_structures,
        hard_jump_share: float = TASK_DEFAULTS.hard_jump_share,
        time_limit_factor: float = DEFAULT_TIME_LIMIT_FACTOR,
        path_distance: bool = False,
        route: bool = False,
        route_props: int = 0,
        route_replan: bool = False,
        route_params: RouteParams | None = None,
        start_anywhere: float = 0.0,
        prop_layout: str = "route",
        prop_codes: tuple[str, ...] = ("obstacle",),
        code_variation: float = 0.0,
        route_source: str = "sdk",
        params: ControllerParams | None = None,
        graph: AnimGraph | None = None,
        render_mode: str | None = None,
        cache: bool = True,
    ) -> None:
        self._check(
            difficulty, ticks_per_decision, max_decisions, route, route_props, route_replan, route_source,
            code_variation, render_mode,
        )  # fmt: skip
        self.scene = scene if isinstance(scene, Scene) else load_scene(scene)
        self.params = params or ControllerParams()
        self.world, self.walk_graph = _world(self.scene, self.params, cache)
        self.body = AgentBody(self.world, self.params, graph)
        self.route_source = route_source
        self.recast = _navmesh(self.scene, self.walk_graph) if route_source != "sdk" else None
        """The scene's Recast/Detour NavMesh (``route_source`` recast or mixed), baked once a process."""
        self.sensor = RaySensor(self.world.heightfield, max_range=max_range)
        self.sampler = TaskSampler(
            self.walk_graph,
            easy_radius=easy_radius,
            hard_max_distance=hard_max_distance,
            hard_max_path=hard_max_path,
            easy_on_structures=easy_on_structures,
            hard_jump_share=hard_jump_share,
            obstacles=random_obstacles,
            routes=route,
            props=route_props,
            start_anywhere=start_anywhere,
            prop_layout=prop_layout,
            prop_codes=tuple(prop_codes),
            route_source=route_source,
            recast=self.recast,
        )
        self.code_variation = code_variation
        self._coding: np.ndarray | None = None
        """This episode's host coding: a table from the sim's object codes to those rays report."""
        self.route_guided = route
        self.route_replan = route_replan
        self.replanned: list[Route] = []
        """The routes planned again this episode, in order (``route_replan``)."""
        self.blocked_places: list[tuple[float, float, float]] = []
        """Where the agent was ``blocked`` this episode: the replanned routes avoid them."""
        self.route_params = route_params or RouteParams()
        """How the route becomes features: a policy's ``route`` metadata (default: this contract's)."""
        self.route: Route | None = None
        self.tracker: RouteTracker | None = None
        self.route_features: RouteFeatures | None = None
        self.difficulty = difficulty
        self.animation_status = animation_status
        self.ticks_per_decision = ticks_per_decision
        self.max_decisions = max_decisions
        self.time_limit_factor = time_limit_factor
        self.path_distance = path_distance
        self._to_goal: SearchResult | None = None
        self._path_distance = math.nan
        self.render_mode = render_mode
        self.reward_fn = ProgressReward(alpha)
        self.stack = FrameStack(frame_stack, animation_status, route)
        f = linear_size(animation_status, route)
        self._paper_size = linear_size(animation_status)
        self.action_space = spaces.Discrete(NUM_COMMANDS)
        self.observation_space = spaces.Dict(
            {
                "visual": spaces.Box(0.0, 1.0, (frame_stack, IMAGE_SIZE, IMAGE_SIZE), np.float32),
                "linear": spaces.Box(-1.0, 1.0, (frame_stack * f,), np.float32),
            }
        )
        self._visual = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.float32)
        self._linear = np.zeros(f, np.float32)
        self.task: Task | None = None
        self.trajectory: list[tuple[float, float, float, int, bool]] = []
        """Per decision: x, y, z, command (-1 at reset), grounded."""

    # -- sensors ---------------------------------------------------------------------------------

    def _check(
        self, difficulty, ticks_per_decision, max_decisions, route, route_props, route_replan, route_source,
        code_variation, render_mode,
    ) -> None:  # fmt: skip
        """The arguments' own checks, before anything is built: a clear error naming the argument."""
        if difficulty not in DIFFICULTIES:
            raise InputError(f"difficulty {difficulty!r}: expected one of {', '.join(DIFFICULTIES)}")
        if ticks_per_decision < 1 or max_decisions < 1:
            raise InputError("ticks_per_decision and max_decisions must be >= 1")
        if route_props and not route:
            raise InputError("route_props needs route=True: props are placed on the episode's route")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode {render_mode!r}: expected one of {self.metadata['render_modes']}")
        if route_source not in ROUTE_SOURCES:
            raise InputError(f"route_source {route_source!r}: expected one of {', '.join(ROUTE_SOURCES)}")
        if route_source != "sdk" and not route:
            raise InputError("route_source needs route=True: it is where the episode's route comes from")
        if not 0.0 <= code_variation <= 1.0:
            raise InputError(f"code_variation {code_variation}: expected a share in [0, 1]")
        if route_replan and not route:
            raise InputError("route_replan needs route=True: it plans the episode's route again")

    def _goal_cylinder(self) -> tuple[float, float, float, float, float]:
        assert self.task is not None
        gx, gy, gz = self.task.goal
        return gx, gy, gz, GOAL_RADIUS, GOAL_HEIGHT

    def _sense(
        self, touch_wall: bool, touch_goal: bool, previous: int | None, reward: float, elapsed: float = 0.0
    ) -> None:
        c = self.body.controller
        eye = (c.x, c.y, c.z + self.params.eye_height)
        boxes = self._boxes
        codes = self.sensor.cast(eye, c.yaw, self._goal_cylinder(), boxes)
        if self._coding is not None:
            codes = self._coding[codes]
        visual_frame(codes, out=self._visual)
        assert self.task is not None
        goal = self.task.goal
        if self.tracker is not None:
            self.route_features = self.tracker.update((c.x, c.y, c.z), elapsed)
            goal = self.route_features.goal or goal  # the route goal, past the goal horizon
        npc_frame(
            self._linear,
            (c.x, c.y, c.z),
            goal,
            c.yaw,
            c.grounded,
            touch_wall,
            touch_goal,
            previous,
            reward,
            animation_status=self.animation_status,
            paper_size=self._paper_size,
            route=self.route_features if self.tracker is not None else None,
            route_params=self.route_params,
        )

    def _touching_goal(self) -> bool:
        assert self.task is not None
        c = self.body.controller
        return touches_goal((c.x, c.y, c.z), self.task.goal, self.params.body_radius, self.params.body_height)

    def _distance(self) -> float:
        assert self.task is not None
        c = self.body.controller
        return math.dist((c.x, c.y, c.z), self.task.goal)

    # -- gymnasium API ---------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        difficulty = options.pop("difficulty", self.difficulty)
        task = options.pop("task", None)
        if options:
            raise InputError(
                f"unknown reset options: {', '.join(sorted(options))}; expected difficulty, task"
            )
        if task is not None and not isinstance(task, Task):
            raise InputError(
                f"reset option task is {type(task).__name__}, expected a sim_reference.tasks.Task"
            )
        self.task = task if task is not None else self.sampler.sample(self.np_random, difficulty)
        self._coding = None
        if self.code_variation > 0 and self.np_random.random() < self.code_variation:
            self._coding = host_coding(self.np_random)
        self.body.set_obstacles(self.task.obstacles)
        self._boxes = np.array([o.row for o in self.task.obstacles], np.float64).reshape(-1, 7)
        x, y, z = self.task.spawn
        self.body.reset(x, y, z, self.task.yaw)
        if self.route_guided:
            self.route = self.task.route or plan_route(self.walk_graph, self.task.spawn, self.task.goal)
            self.tracker = RouteTracker(self.route, self.route_params)
        self.replanned = []
        self.blocked_places = []
        self.reward_fn.reset(self._distance())
        self.decisions = 0
        self.decision_limit = self._decision_limit(self.task)
        self.path_length = 0.0
        self.trajectory = [(x, y, z, -1, True)]
        self._to_goal, self._path_distance = None, math.nan
        if self.path_distance:
            g = self.walk_graph
            goal = g.nearest_node(*self.task.goal)
            spawn = g.nearest_node(x, y, z)
            if goal is not None and spawn is not None:
                self._to_goal = g.search_to(goal, (spawn,), obstacles=self.task.obstacles)
                self._path_distance = self._to_goal.cost(spawn)
        self._sense(False, False, None, 0.0)
        self.stack.reset(self._visual, self._linear)
        return self.stack.observation(), self._info(False)

    def step(self, action):
        if self.task is None:
            raise InputError("step() before reset(): call reset() first")
        if not self.action_space.contains(action):
            raise InputError(
                f"action {action!r} is not in Discrete({NUM_COMMANDS}): expected an integer 0..5"
            )
        command = int(action)
        body = self.body
        body.touched_wall = False
        c = body.controller
        touched = False
        for _ in range(self.ticks_per_decision):
            x0, y0, z0 = c.x, c.y, c.z
            body.advance(command)
            self.path_length += math.dist((x0, y0, z0), (c.x, c.y, c.z))
            if self._touching_goal():
                touched = True
                break
        self.decisions += 1
        self.trajectory.append((c.x, c.y, c.z, command, c.grounded))
        reward = self.reward_fn.step(self._distance(), touched)
        self._sense(body.touched_wall, touched, command, reward, self.ticks_per_decision * self.params.tick)
        self.stack.push(self._visual, self._linear)
        truncated = not touched and self.decisions >= self.decision_limit
        rf = self.route_features
        if self.route_replan and not touched and c.grounded and (rf.off_route or rf.blocked):
            self._plan_again(rf.blocked_at)
        return self.stack.observation(), float(reward), touched, truncated, self._info(touched)

    @property
    def replans(self) -> int:
        """New routes planned this episode (``route_replan``)."""
        return len(self.replanned)

    @property
    def blocked_replans(self) -> int:
        """New routes planned this episode because the agent was ``blocked`` on its route."""
        return len(self.blocked_places)

    def _plan_again(self, blocked_at: tuple[float, float, float] | None = None) -> None:
        """What a host does on ``off_route`` or ``blocked``: a new route from where the feet are, on the
        static scene (it still does not know the props), around every place the agent was blocked at
        this episode (``BLOCKED_RADIUS`` about each, spec/route.md). The next observation follows it."""
        assert self.task is not None and self.tracker is not None
        c = self.body.controller
        if blocked_at is not None:
            self.blocked_places.append(blocked_at)
        avoid = tuple(self.blocked_places)
        feet = (c.x, c.y, c.z)
        baked = None
        if self.task.route_source == "recast":  # the host plans with the NavMesh it routed with
            assert self.recast is not None
            baked = self.recast.route(feet, self.task.goal, avoid)
        self.route = baked or plan_route(self.walk_graph, feet, self.task.goal, avoid=avoid)
        self.tracker.reset(self.route)
        self.replanned.append(self.route)

    def _decision_limit(self, task: Task) -> int:
        """``max_decisions``, or fewer: ``time_limit_factor`` x the time the shortest path takes at walking
        speed, plus 5 s, so an easy task does not run for the hard tasks' 50 s."""
        if self.time_limit_factor <= 0 or not math.isfinite(task.shortest_path):
            return self.max_decisions
        interval = self.ticks_per_decision * self.params.tick
        walk = task.shortest_path / (self.params.walk_speed * interval)
        return min(self.max_decisions, math.ceil(self.time_limit_factor * walk + 5.0 / interval))

    def _graph_distance(self) -> float:
        """The walkable path's cost to the goal from where the agent stands (its last value if unknown)."""
        if self._to_goal is not None:
            c = self.body.controller
            node = self.walk_graph.nearest_node(c.x, c.y, c.z) if c.grounded else None
            cost = np.inf if node is None else self._to_goal.cost(node)
            if math.isfinite(cost):
                self._path_distance = cost
        return self._path_distance

    def _info(self, success: bool) -> dict[str, Any]:
        assert self.task is not None
        extra = {"path_distance": 0.0 if success else self._graph_distance()} if self.path_distance else {}
        return {
            **extra,
            "success": success,
            "distance": self._distance(),
            "path_length": self.path_length,
            "shortest_path": self.task.shortest_path,
            "difficulty": self.task.difficulty,
            "decisions": self.decisions,
            "animation_state": self.body.controller.player.state_name,
            "obstacles": len(self.task.obstacles),
            **(
                {
                    "props": self.task.props,
                    "off_route": bool(self.route_features.off_route),
                    "blocked": bool(self.route_features.blocked),
                    "replans": self.replans,
                    "blocked_replans": self.blocked_replans,
                }
                if self.route_features is not None
                else {}
            ),
        }

    def render(self):
        """The agent's view as an RGB image (``rgb_array``), one colour per object code."""
        if self.render_mode != "rgb_array":
            return None
        from npc_sdk.sim_reference.render import view_rgb

        return view_rgb(self.sensor.codes)
