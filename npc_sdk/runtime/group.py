"""NpcGroup: the two-level loop for many NPCs, one batched policy call per decision interval.

Each frame the host calls :meth:`NpcGroup.update` with ``dt`` and the NPCs' raw sensors: where its
physics put each character, the support height under it, whether it touches a wall and, on decision
frames, its 30 x 30 ray-cast image. Once per decision interval of accumulated time the group builds
every NPC's observation (frame stack, previous command, reward ``r_t`` of Eq. 2 from positions) and
decides all of them in one ``session.run``; in between it keeps each NPC's command. Every frame each
NPC's controller and animation player turn the command into velocity, yaw rate and animation.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from npc_sdk.anim_graph import AnimGraph
from npc_sdk.errors import ContractError, InputError
from npc_sdk.runtime.contract import (
    GOAL_HEIGHT,
    GOAL_RADIUS,
    IMAGE_SIZE,
    OBJECT_CODE_BY_NAME,
    OBJECT_CODES,
    PHASE_STEP,
    linear_size,
)
from npc_sdk.runtime.controller import CharacterController, ControllerOutput, ControllerParams
from npc_sdk.runtime.observation import BatchFrameStack, linear_frames, npc_frame, visual_frames
from npc_sdk.runtime.policy import OnnxPolicy
from npc_sdk.runtime.reward import ProgressReward, touches_goal
from npc_sdk.runtime.route import Route, RouteFeatures, RouteTracker, route_frame
from npc_sdk.runtime.sampling import CommandSampler

__all__ = ["NpcGroup", "NpcOutput", "NpcSensors"]

MAX_COORDINATE = 1e6
"""Positions, goals and support heights beyond this many metres are refused (float32 observations and
the controller's arithmetic lose their metre long before)."""
NUM_OBJECT_CODES = len(OBJECT_CODES)

SCALAR_FRAMES_UP_TO = 8
"""Decision frames of up to this many NPCs build their linear frames one by one (same numbers)."""


def default_phase(npc_id: int, interval: float) -> float:
    """The decision phase an NPC gets by default: where in the decision interval it decides."""
    return interval * math.fmod(npc_id * PHASE_STEP, 1.0)


@dataclass
class _Npc:
    id: int
    goal: tuple[float, float, float]
    controller: CharacterController
    reward: ProgressReward
    row: int = 0
    """This NPC's row in the group's frame stack."""
    command: int = -1
    previous: int | None = None
    last_reward: float = 0.0
    touch_wall: bool = False
    started: bool = False
    state: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    tracker: RouteTracker | None = field(default=None, repr=False)
    """Progress along the NPC's route (route-guided policies)."""
    route_features: RouteFeatures | None = field(default=None, repr=False)
    phase: float = 0.0
    """Where in the decision interval this NPC decides (s): after its first decision, its clock
    starts at ``phase``, so it decides ``interval - phase`` later and then every interval."""
    clock: float = 0.0
    """Its decision clock: it decides when this reaches the interval."""
    since: float = 0.0
    """Seconds since its last decision (its blocked timer runs on these)."""


OBSTACLE = float(OBJECT_CODE_BY_NAME["obstacle"])
"""The code another NPC's body shows in an image the group casts (:meth:`NpcGroup.sense_in`)."""


@dataclass(frozen=True)
class NpcSensors:
    """What the host measured for one NPC this frame: the primary form of :meth:`NpcGroup.update`'s
    sensors, read field by field (a mapping with the same keys is taken too, by the same rules)."""

    position: tuple[float, float, float]
    """The feet, after the host's physics (m)."""
    support_height: float | None = None
    """The highest walkable top at or below feet + step_height (m); None only when the group senses
    in a level (:meth:`NpcGroup.sense_in`), which measures it."""
    touch_wall: bool = False
    """The body touched a wall since the last frame."""
    velocity: tuple[float, float] | None = None
    """The planar velocity the host's collisions left, when they changed it (m/s)."""
    visual: np.ndarray | None = field(default=None, repr=False)
    """When this NPC decides this frame (:meth:`NpcGroup.deciding`): 30 x 30 integer object codes."""

    def as_dict(self) -> dict[str, object]:
        d: dict[str, object] = {"position": self.position, "touch_wall": self.touch_wall}
        if self.support_height is not None:
            d["support_height"] = self.support_height
        if self.velocity is not None:
            d["velocity"] = self.velocity
        if self.visual is not None:
            d["visual"] = self.visual
        return d


@dataclass(frozen=True)
class NpcOutput:
    """What one NPC does this frame."""

    id: int
    command: int
    """The policy's current command (kept between decisions)."""
    decided: bool
    """True on the frame the policy chose ``command``."""
    controller: ControllerOutput
    """Velocity, yaw, yaw rate, height, animation state, clip and normalised time, events."""
    reached_goal: bool
    off_route: bool = False
    """Route-guided policies: at the last decision the NPC was off its route (``spec/route.md``);
    plan a new route from where it stands and give it with :meth:`NpcGroup.set_route`."""
    route_progress: float = 0.0
    """Route-guided policies: metres along the route at the last decision."""
    blocked: bool = False
    """Route-guided policies (contract 1.3): at the last decision the NPC was on its route but had
    gained less than ``BLOCKED_PROGRESS`` metres of it in ``BLOCKED_SECONDS`` (``spec/route.md``): plan
    a route that avoids ``blocked_at`` (e.g. an area cost within ``BLOCKED_RADIUS`` of it) and give it
    with :meth:`NpcGroup.set_route`."""
    blocked_at: tuple[float, float, float] | None = None
    """While ``blocked``: the place on the route it could not reach (x, y, z)."""


def _deprecated(name: str, fields: str) -> None:
    warnings.warn(
        f"{name} is deprecated and goes in 2.0: read {fields} of the NpcOutput that update() returns",
        DeprecationWarning,
        stacklevel=3,
    )


class NpcGroup:
    """Many NPCs sharing one policy.

    Args:
        policy: the exported policy.
        params: controller parameters (default: those in the policy's metadata).
        graph: the animation graph (default: the shipped humanoid graph).
        greedy: take the most likely command; otherwise sample from ``probs`` with ``seed``.
        seed: seed of the sampling generator (:class:`~npc_sdk.runtime.sampling.CommandSampler`, the
            same commands as the C runtime's from the same seed), an integer in [0, 2**64).
        stagger: spread the NPCs' decisions over the interval (:func:`default_phase`), so that each
            frame casts the images of a share of them; False: every NPC decides on the same frame.
    """

    def __init__(
        self,
        policy: OnnxPolicy,
        params: ControllerParams | None = None,
        graph: AnimGraph | None = None,
        *,
        greedy: bool = True,
        seed: int = 0,
        stagger: bool = True,
    ) -> None:
        if not isinstance(policy, OnnxPolicy) and not hasattr(policy, "contract"):
            raise InputError(
                f"policy is {policy!r}, expected an OnnxPolicy (e.g. NpcGroup(OnnxPolicy('policy.onnx')))"
            )
        self.policy = policy
        self.stagger = bool(stagger)
        c = policy.contract
        self.params = params or ControllerParams.from_dict(c.json("controller_params"), file=str(policy.path))
        self.graph = graph
        self.greedy = greedy
        self.sampler = CommandSampler(seed)
        self.interval = c.decision_interval
        self.alpha = float(c.json("observation")["alpha"])
        self._npcs: dict[int, _Npc] = {}
        self._rows: list[int] = []
        self._level: Any = None  # a NativeLevel the group senses in (sense_in), or None
        self._boxes = np.zeros((0, 7))
        """NPC ids in row order: row i of the stack belongs to ``self._rows[i]``."""
        c = policy.contract
        self.route_params = c.route
        """The route parameters of a route-guided policy (None: the policy takes no route)."""
        self._paper_size = linear_size(c.animation_status)
        self._stack = BatchFrameStack(
            c.frame_stack, c.animation_status, capacity=8, route=c.route is not None
        )
        self._next_id = 0

    @classmethod
    def from_default_policy(
        cls, *, int8: bool = False, threads: int = 1, greedy: bool = False, seed: int = 0, **kwargs
    ) -> NpcGroup:
        """A group driven by the route-guided policy that ships with npc-sdk (``npc_sdk/policies``):
        NPCs that follow the routes you give them, with no training. It samples its commands (seeded
        by ``seed``) by default: taken greedily, an imitation of A* gets stuck where a sample gets
        it out (``npc_sdk/policies/README.md`` has both figures). ``kwargs`` go to the group
        (``params``, ``graph``)."""
        from npc_sdk.policies import policy_path

        return cls(OnnxPolicy(policy_path(int8=int8), threads=threads), greedy=greedy, seed=seed, **kwargs)

    # -- membership --------------------------------------------------------------------------------

    @property
    def ids(self) -> list[int]:
        return list(self._npcs)

    @property
    def anim_graph(self) -> AnimGraph:
        """The animation graph the NPCs play: ``anim_state`` indexes its states, and an event's id
        is its index in ``anim_graph.event_names``."""
        if self.graph is None:
            from npc_sdk.anim_graph import default_graph

            self.graph = default_graph()
        return self.graph

    @property
    def route_guided(self) -> bool:
        """Whether the policy follows routes (give each NPC one with ``add``/``set_route``)."""
        return self.route_params is not None

    def add(
        self,
        position: Sequence[float],
        yaw: float,
        goal: Sequence[float],
        route: Route | None = None,
        phase: float | None = None,
    ) -> int:
        """A new NPC at ``position`` (feet) facing ``yaw``, heading for ``goal``; returns its id.

        ``route`` (route-guided policies): the way to the goal, e.g. from the host's NavMesh path
        query; without one, the straight line from ``position`` to ``goal``. ``phase``: where in the
        decision interval it decides, seconds in [0, interval) (default :func:`default_phase` of its
        id, or 0 without ``stagger``); it decides at its first update whatever the phase. A refused
        NPC (a bad pose, goal, route or phase) leaves the group as it was."""
        episode = _episode("new NPC", position, yaw, goal, route)
        self._check_route(route, "new NPC")
        npc_id = self._next_id
        if phase is None:
            phase = default_phase(npc_id, self.interval) if self.stagger else 0.0
        phase = self._check_phase(phase, "new NPC")
        self._next_id += 1
        ctl = CharacterController(self.params, self.graph)
        npc = _Npc(npc_id, (0.0, 0.0, 0.0), ctl, ProgressReward(self.alpha), row=len(self._rows))
        npc.phase = phase
        if npc.row >= self._stack.capacity:
            self._stack.grow(2 * self._stack.capacity)
        self._npcs[npc_id] = npc
        self._rows.append(npc_id)
        self._start(npc, *episode)
        return npc_id

    def _check_route(self, route: Route | None, who: str) -> None:
        if route is not None and self.route_params is None:
            raise ContractError(
                f"{who}: the policy {self.policy.path} is not route-guided; it takes no route"
            )

    def _check_phase(self, phase: object, who: str) -> float:
        x = _finite(phase, f"{who} phase")
        if not 0 <= x < self.interval:
            raise InputError(f"{who} phase is {x}, expected seconds in [0, {self.interval:g})")
        return x

    def phase(self, npc_id: int) -> float:
        """Where in the decision interval ``npc_id`` decides (s)."""
        return self._get(npc_id).phase

    def set_phase(self, npc_id: int, phase: float) -> None:
        """Move ``npc_id``'s decisions to ``phase`` seconds into the interval, from its next one on:
        its clock moves by the change, so it decides as if it had had ``phase`` from the start."""
        npc = self._get(npc_id)
        phase = self._check_phase(phase, f"NPC {npc_id}")
        if npc.started:
            npc.clock += phase - npc.phase
        npc.phase = phase

    def remove(self, npc_id: int) -> None:
        npc = self._get(npc_id)
        last_id = self._rows[-1]
        if last_id != npc_id:  # keep the rows packed: the last NPC takes the freed row
            last = self._npcs[last_id]
            self._stack.move(last.row, npc.row)
            last.row = npc.row
            self._rows[npc.row] = last_id
        self._rows.pop()
        del self._npcs[npc_id]

    def reset(
        self,
        npc_id: int,
        position: Sequence[float],
        yaw: float,
        goal: Sequence[float],
        route: Route | None = None,
    ) -> None:
        """Start a new episode for ``npc_id``: new pose and goal (and route), fresh stack, state and
        reward."""
        npc = self._get(npc_id)
        episode = _episode(f"NPC {npc_id}", position, yaw, goal, route)
        self._check_route(route, f"NPC {npc_id}")
        self._start(npc, *episode)

    def _start(self, npc: _Npc, p, yaw: float, g, route: Route | None) -> None:
        """Begin ``npc``'s episode from checked values (:func:`_episode`)."""
        if self.route_params is not None:
            npc.tracker = RouteTracker(route if route is not None else Route([p, g]), self.route_params)
            npc.route_features = None
        npc.controller.reset(p[0], p[1], p[2], float(yaw))
        npc.goal = g
        npc.reward.reset(math.dist(p, g))
        npc.command, npc.previous, npc.last_reward = -1, None, 0.0
        npc.touch_wall, npc.started, npc.clock, npc.since = False, False, 0.0, 0.0
        npc.state = self.policy.initial_state(1)

    def set_route(
        self, npc_id: int, waypoints: Route | Sequence[Sequence[float]], kinds: Sequence | None = None
    ) -> None:
        """Give ``npc_id`` a new route (a :class:`Route`, or waypoints and link kinds): after the host
        planned again, e.g. on ``off_route`` or ``blocked``. Its progress is searched afresh at the next
        decision, and its ``off_route`` and ``blocked`` clear until then; the episode (stack, reward)
        goes on. A refused route leaves the old one in place."""
        npc = self._get(npc_id)
        if self.route_params is None:
            raise ContractError(
                f"NPC {npc_id}: the policy {self.policy.path} is not route-guided; it takes no route"
            )
        if isinstance(waypoints, Route) and kinds is not None:
            raise InputError(
                f"NPC {npc_id}: set_route takes a Route, or waypoints and kinds, not a Route and kinds"
            )
        route = waypoints if isinstance(waypoints, Route) else Route(waypoints, kinds)
        npc.tracker = RouteTracker(route, self.route_params)
        if npc.route_features is not None:  # answered: the flags hold no more until the next decision
            npc.route_features = dataclasses.replace(
                npc.route_features, off_route=False, blocked=False, blocked_at=None
            )

    def route_status(self, npc_id: int) -> tuple[bool, float]:
        """Deprecated (removed in 2.0): read ``off_route`` and ``route_progress`` of the
        :class:`NpcOutput` that :meth:`update` returns, the one place a host reads route status."""
        _deprecated("NpcGroup.route_status()", "off_route and route_progress")
        rf = self._route_last(npc_id)
        return (False, 0.0) if rf is None else (bool(rf.off_route), float(rf.progress))

    def route_blocked(self, npc_id: int) -> tuple[bool, tuple[float, float, float] | None]:
        """Deprecated (removed in 2.0): read ``blocked`` and ``blocked_at`` of the :class:`NpcOutput`
        that :meth:`update` returns, the one place a host reads route status."""
        _deprecated("NpcGroup.route_blocked()", "blocked and blocked_at")
        rf = self._route_last(npc_id)
        return (False, None) if rf is None else (bool(rf.blocked), rf.blocked_at)

    def _route_last(self, npc_id: int) -> RouteFeatures | None:
        """The route features of ``npc_id``'s last decision as they stand now (a new route clears
        its flags): what the C ABI's ``npc_route_status`` and ``npc_route_blocked`` answer."""
        return self._get(npc_id).route_features

    def route(self, npc_id: int) -> Route | None:
        """The route ``npc_id`` follows (None when the policy is not route-guided)."""
        npc = self._get(npc_id)
        return None if npc.tracker is None else npc.tracker.route

    def _get(self, npc_id: int) -> _Npc:
        try:
            return self._npcs[npc_id]
        except KeyError:
            raise InputError(f"no NPC with id {npc_id} (ids: {self.ids})") from None

    # -- the frame ---------------------------------------------------------------------------------

    def decision_due(self) -> bool:
        """Whether the next :meth:`update` decides any NPC (:meth:`deciding` says which)."""
        return any(self._due(n) for n in self._npcs.values())

    def deciding(self) -> list[int]:
        """The NPCs the next :meth:`update` decides, in row order: the ones whose sensors need a
        ``visual`` image this frame (cast rays for these only)."""
        return [i for i in self._rows if self._due(self._npcs[i])]

    def _due(self, npc: _Npc) -> bool:
        return not npc.started or npc.clock >= self.interval - 1e-9

    def sense_in(self, level: Any, boxes: np.ndarray | None = None) -> None:
        """Sense in ``level`` (a :class:`~npc_sdk.runtime.native_level.NativeLevel`; None: the host
        senses): :meth:`update` then measures what the sensors leave out, the support height at each
        NPC's position and each deciding NPC's image (its goal, ``boxes`` and the other NPCs' bodies),
        as the native core's ``npc_update_sensed`` does. ``boxes``: see :meth:`set_boxes`."""
        self._level = level
        self.set_boxes(boxes)

    def set_boxes(self, boxes: np.ndarray | None) -> None:
        """This frame's dynamic boxes, (k, 7) rows ``x0, y0, z0, x1, y1, z1, object code``: what the
        rays see and the feet stand on besides the level, until the next call."""
        rows = np.zeros((0, 7)) if boxes is None else np.array(boxes, np.float64)
        if rows.ndim != 2 or rows.shape[1] != 7 or not np.isfinite(rows).all():
            raise InputError(
                f"boxes have shape {rows.shape} or a value that is not finite, expected (k, 7) rows"
            )
        if len(rows) and ((rows[:, 3:6] < rows[:, 0:3]).any() or (rows[:, 6] < 0).any()):
            raise InputError("a box's max corner lies below its min corner, or its code is negative")
        self._boxes = rows

    def _sensed(self, sensors: Mapping[int, object], due: set[int]) -> dict[int, object]:
        """The sensors with what the level measures filled in (the support height; the image of each
        deciding NPC that has none)."""
        level, p = self._level, self.params
        out: dict[int, object] = {}
        bodies = []
        for npc_id, npc in self._npcs.items():
            s = sensors[npc_id]
            s = s.as_dict() if isinstance(s, NpcSensors) else dict(s)  # type: ignore[call-overload]
            out[npc_id] = s
            x, y, _ = _vec3(s.get("position"), f"NPC {npc_id} position")
            bodies.append((npc_id, x, y, npc.controller.z))
        r, h = p.body_radius, p.body_height
        for npc_id, x, y, z in bodies:
            s = out[npc_id]
            assert isinstance(s, dict)
            if s.get("support_height") is None:
                s["support_height"] = level.support_height(x, y, z, p.step_height, self._boxes)
            if npc_id in due and s.get("visual") is None:
                others = [
                    (ox - r, oy - r, oz, ox + r, oy + r, oz + h, OBSTACLE)
                    for j, ox, oy, oz in bodies
                    if j != npc_id
                ]
                boxes = np.concatenate([self._boxes, np.array(others, np.float64).reshape(-1, 7)])
                goal = (*self._npcs[npc_id].goal, GOAL_RADIUS, GOAL_HEIGHT)
                yaw = self._npcs[npc_id].controller.yaw
                s["visual"] = level.image((x, y, z + p.eye_height), yaw, goal, boxes).copy()
        return out

    def update(self, dt: float, sensors: Mapping[int, Mapping[str, object]]) -> dict[int, NpcOutput]:
        """Advance every NPC by ``dt`` seconds.

        ``sensors[id]`` is an :class:`NpcSensors`, or a mapping with the same fields: ``position`` (feet,
        after the host's physics), ``support_height``,
        ``touch_wall`` (bool, optional: a wall touched since the last frame), ``velocity`` (optional:
        the planar velocity the host's collisions left, when they changed it), and on decision frames
        (:meth:`deciding`: the NPCs this update decides) ``visual`` (30 x 30 integer object codes).
        """
        if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, (int, float, np.integer, np.floating)):
            raise InputError(f"dt is {dt!r}, expected seconds in (0, 1]")
        dt = float(dt)
        if not (math.isfinite(dt) and 0 < dt <= 1):
            raise InputError(f"dt is {dt}, expected seconds in (0, 1]")
        if not isinstance(sensors, Mapping):
            raise InputError(f"sensors is {type(sensors).__name__}, expected a mapping of NPC id to sensors")
        for npc_id in self._npcs:
            if npc_id not in sensors:
                raise InputError(f"sensors lack NPC {npc_id}")
        for npc_id in sensors:
            self._get(npc_id)
        deciding = self.deciding()
        due = set(deciding)
        if self._level is not None:
            sensors = self._sensed(sensors, due)  # type: ignore[assignment]
        # Every input is checked before any state moves: a refused call changes nothing.
        checked = {npc_id: _check_sensors(npc_id, sensors[npc_id], npc_id in due) for npc_id in self._npcs}
        images = None
        if deciding:
            # One range check over every image (a per-NPC check cost 5 µs each on a decision frame).
            images = np.array([checked[i][4] for i in deciding])
            if int(images.min()) < 0 or int(images.max()) > NUM_OBJECT_CODES - 1:
                bad = np.flatnonzero(((images < 0) | (images > NUM_OBJECT_CODES - 1)).any(axis=(1, 2)))
                i = deciding[int(bad[0])]
                img = images[int(bad[0])]
                raise InputError(
                    f"NPC {i} visual holds codes {int(img.min())}..{int(img.max())}, "
                    f"expected 0..{NUM_OBJECT_CODES - 1}"
                )
        # The decision is built on copies and committed only once the model has answered: a model
        # that fails (NaN, a command out of range) leaves the group as it was.
        decided = set()
        if images is not None:
            decided = self._decide(deciding, images, checked)
        # Where the host's physics put each character, and what it touched.
        for npc_id, npc in self._npcs.items():
            p, v, _, touched, _ = checked[npc_id]
            if v is None:
                npc.controller.sync_planar(p[0], p[1])
            else:
                npc.controller.sync_planar(p[0], p[1], v[0], v[1])
            if touched and npc_id not in decided:  # held until its decision, which takes it
                npc.touch_wall = True
        out = {}
        for npc_id, npc in self._npcs.items():
            support = checked[npc_id][2]
            o = npc.controller.step(npc.command, support, dt)
            reached = touches_goal(
                (o.x, o.y, o.z), npc.goal, self.params.body_radius, self.params.body_height
            )
            rf = npc.route_features
            if rf is None:
                out[npc_id] = NpcOutput(npc_id, npc.command, npc_id in decided, o, reached)
            else:
                out[npc_id] = NpcOutput(
                    npc_id,
                    npc.command,
                    npc_id in decided,
                    o,
                    reached,
                    bool(rf.off_route),
                    rf.progress,
                    rf.blocked,
                    rf.blocked_at,
                )
        for npc in self._npcs.values():
            npc.clock += dt
            npc.since += dt
        return out

    def _decide(self, ids: list[int], images: np.ndarray, checked: dict) -> set[int]:
        """Decide the NPCs ``ids`` (in row order): ``images`` holds their object codes and ``checked``
        every NPC's checked sensors. The new frames, rewards and route progress are built on copies
        (:meth:`_gather`, :meth:`_frames`); they replace the old ones only once the model has answered
        (:meth:`_commit`). Each blocked timer runs on the seconds since the NPC's own last decision."""
        npcs = [self._npcs[i] for i in ids]
        n = len(npcs)
        every = n == len(self._rows)  # every row (no stagger, or a first frame): the stack's fast path
        rows: slice | np.ndarray = slice(0, n) if every else np.array([m.row for m in npcs], np.intp)
        new_visual, new_linear = self._stack.staged(rows)  # kept by commit once the model answered
        visual = new_visual[:, -1]
        visual_frames(images, out=visual)
        g = self._gather(npcs, checked)
        self._frames(new_linear[:, -1], g, n)
        for i in g.fresh:  # a new episode: its stack is padded with the first frame
            new_visual[i] = visual[i]
            new_linear[i] = new_linear[i, -1]
        state = None
        if self.policy.recurrent:
            # A recurrent policy's NPCs each carry their state (set on add and on every decision).
            states = cast("list[tuple[np.ndarray, np.ndarray]]", [m.state for m in npcs])
            state = (
                np.concatenate([s[0] for s in states], axis=1),
                np.concatenate([s[1] for s in states], axis=1),
            )
        # Inputs built here from validated sensors (codes in range, finite positions; the recurrent
        # state is the model's own finite output): no second scan of every value. The model's
        # outputs are checked (NaN, commands out of range: ContractError) before anything is kept.
        result = self.policy.run(new_visual, new_linear.reshape(n, -1), state, check_values=False)
        if self.greedy:
            commands = np.asarray(result["command"]).tolist()
        else:
            probs = result["probs"].tolist()
            commands = [self.sampler.sample(p) for p in probs]
        self._stack.commit(rows, new_visual, new_linear)
        self._commit(npcs, commands, g, result)
        return {m.id for m in npcs}

    def _gather(self, npcs: list[_Npc], checked: dict) -> _Gathered:
        """Per deciding NPC, on copies: its reward's step, its route's progress, and the fields of its
        linear frame, as plain Python lists (a numpy element write costs as much as the arithmetic)."""
        body_radius, body_height = self.params.body_radius, self.params.body_height
        g = _Gathered()
        for i, npc in enumerate(npcs):
            ctl = npc.controller
            p = checked[npc.id][0]
            pos = (p[0], p[1], ctl.z)  # the host's planar position, the controller's height
            hit = touches_goal(pos, npc.goal, body_radius, body_height)
            rw = copy.copy(npc.reward)
            if npc.started:
                g.last.append(rw.step(math.dist(pos, npc.goal), hit))
            else:
                g.fresh.append(i)
                g.last.append(npc.last_reward)
            g.rewards.append(rw)
            g.positions.extend(pos)  # flat: numpy reads a flat list of floats 3x faster than tuples
            if npc.tracker is not None:  # route-guided: past the goal horizon, the route goal
                tr = copy.copy(npc.tracker)
                rf = tr.update(pos, npc.since)
                g.trackers.append(tr)
                g.features.append(rf)
                g.goals.extend(rf.goal or npc.goal)
            else:
                g.trackers.append(None)
                g.features.append(None)
                g.goals.extend(npc.goal)
            g.yaw.append(ctl.yaw)
            g.grounded.append(ctl.grounded)
            g.touch_wall.append(npc.touch_wall or checked[npc.id][3])
            g.touched.append(hit)
            g.previous.append(-1 if npc.previous is None else npc.previous)
        return g

    def _frames(self, newest: np.ndarray, g: _Gathered, n: int) -> None:
        """The newest linear frame of each deciding NPC, and its route part (route-guided)."""
        c = self.policy.contract
        linear = newest[:, : self._paper_size]
        positions, reward = g.positions, g.last
        if n <= SCALAR_FRAMES_UP_TO:  # numpy's per-call cost outweighs a few scalar frames: one at a time
            for i in range(n):
                npc_frame(
                    newest[i],
                    positions[3 * i : 3 * i + 3],
                    g.goals[3 * i : 3 * i + 3],
                    g.yaw[i],
                    g.grounded[i],
                    g.touch_wall[i],
                    g.touched[i],
                    None if g.previous[i] < 0 else g.previous[i],
                    reward[i],
                    animation_status=c.animation_status,
                    paper_size=self._paper_size,
                    route=g.features[i],
                    route_params=self.route_params,
                )
            return
        linear_frames(
            np.fromiter(positions, np.float64, 3 * n).reshape(n, 3),
            np.fromiter(g.goals, np.float64, 3 * n).reshape(n, 3),
            g.yaw,
            g.grounded,
            g.touch_wall,
            g.touched,
            g.previous,
            reward,
            animation_status=c.animation_status,
            out=linear,
        )
        if self.route_params is not None:
            route_part = newest[:, self._paper_size :]
            for i in range(n):
                feat = g.features[i]
                assert feat is not None  # a route-guided group tracks every NPC's route
                x, y, z = positions[3 * i : 3 * i + 3]
                route_frame(feat, (x, y, z), g.yaw[i], self.route_params, out=route_part[i])

    def _commit(self, npcs: list[_Npc], commands: list, g: _Gathered, result: dict) -> None:
        """The decision kept: each NPC's reward, route progress, command and clocks."""
        fresh_set = set(g.fresh)
        for i, (npc, command) in enumerate(zip(npcs, commands, strict=True)):
            npc.reward, npc.last_reward = g.rewards[i], g.last[i]
            if g.trackers[i] is not None:
                npc.tracker, npc.route_features = g.trackers[i], g.features[i]
            npc.touch_wall = False
            npc.started = True
            npc.command = npc.previous = int(command)
            npc.clock = npc.phase if i in fresh_set else 0.0  # a first decision starts the phase
            npc.since = 0.0
            if self.policy.recurrent:
                npc.state = (result["h_out"][:, i : i + 1].copy(), result["c_out"][:, i : i + 1].copy())


@dataclass
class _Gathered:
    """What :meth:`NpcGroup._gather` collects of the deciding NPCs, in row order."""

    positions: list[float] = field(default_factory=list)
    goals: list[float] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    grounded: list[bool] = field(default_factory=list)
    touch_wall: list[bool] = field(default_factory=list)
    touched: list[bool] = field(default_factory=list)
    previous: list[int] = field(default_factory=list)
    rewards: list[Any] = field(default_factory=list)
    trackers: list[RouteTracker | None] = field(default_factory=list)
    features: list[RouteFeatures | None] = field(default_factory=list)
    last: list[float] = field(default_factory=list)
    fresh: list[int] = field(default_factory=list)


def _episode(who: str, position: object, yaw: object, goal: object, route: object):
    """A new episode's pose, yaw, goal and route, checked (``who`` names the NPC in errors)."""
    p = _vec3(position, f"{who} position")
    g = _vec3(goal, f"{who} goal")
    y = _finite(yaw, f"{who} yaw")
    if route is not None and not isinstance(route, Route):
        raise InputError(f"{who} route is {type(route).__name__}, expected a runtime.route.Route")
    return p, y, g, route


class _Fields:
    """An NpcSensors read as the mapping form is: ``get(name, default)`` (no dict built)."""

    __slots__ = ("s",)

    def __init__(self, s: NpcSensors) -> None:
        self.s = s

    def get(self, name: str, default: Any = None) -> Any:
        value = getattr(self.s, name, default)
        return default if value is None else value


def _check_sensors(npc_id: int, s: object, deciding: bool):
    """One NPC's sensors, checked: position, planar velocity or None, support height, touch_wall and,
    on a decision frame, the image of object codes (else None)."""
    if isinstance(s, NpcSensors):
        s = _Fields(s)
    elif not isinstance(s, Mapping):
        raise InputError(f"NPC {npc_id} sensors are {type(s).__name__}, expected an NpcSensors or a mapping")
    p = _vec3(s.get("position"), f"NPC {npc_id} position")
    v = s.get("velocity")
    if v is not None:
        try:
            v = tuple(v)
        except TypeError:
            raise InputError(f"NPC {npc_id} velocity is {v!r}, expected (vx, vy)") from None
        if len(v) != 2:
            raise InputError(f"NPC {npc_id} velocity has {len(v)} values, expected (vx, vy)")
        v = (_finite(v[0], f"NPC {npc_id} velocity"), _finite(v[1], f"NPC {npc_id} velocity"))
    support = _finite(s.get("support_height"), f"NPC {npc_id} support_height")
    if abs(support) > MAX_COORDINATE:
        raise InputError(f"NPC {npc_id} support_height is {support}, expected |z| <= {MAX_COORDINATE:g} m")
    touched = s.get("touch_wall", False)
    if isinstance(touched, np.ndarray) and touched.shape == ():
        touched = touched.item()
    if not isinstance(touched, (bool, np.bool_, int, np.integer)) or touched not in (0, 1):
        raise InputError(f"NPC {npc_id} touch_wall is {touched!r}, expected a bool")
    img = None
    if deciding:
        img = s.get("visual")
        if img is None:
            raise InputError(f"NPC {npc_id}: this update decides, so sensors need its visual image")
        img = np.asarray(img)
        if img.shape != (IMAGE_SIZE, IMAGE_SIZE) or img.dtype.kind not in "iu":
            raise InputError(
                f"NPC {npc_id} visual: {img.dtype} array of shape {img.shape}, expected "
                f"({IMAGE_SIZE}, {IMAGE_SIZE}) integer object codes"
            )
    return p, v, support, bool(touched), img


def _finite(value: object, name: str) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name} is {value!r}, expected a number") from None
    if not math.isfinite(x):
        raise InputError(f"{name} is {x}, expected a finite number")
    return x


def _vec3(value: object, name: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in value)  # type: ignore[attr-defined]  # not iterable: TypeError below
    except (TypeError, ValueError):
        raise InputError(f"{name} is {value!r}, expected (x, y, z)") from None
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise InputError(f"{name} is ({x}, {y}, {z}), expected finite numbers")
    if max(abs(x), abs(y), abs(z)) > MAX_COORDINATE:
        raise InputError(f"{name} is ({x}, {y}, {z}), expected coordinates within {MAX_COORDINATE:g} m")
    return x, y, z
