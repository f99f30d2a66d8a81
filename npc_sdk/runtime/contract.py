"""The npc-sdk contract: every constant a host relies on, held once.

``spec/`` documents these values and ``tests/test_spec_agreement.py`` keeps the two equal; the ONNX
exporter copies them into model metadata. Change a value here, in the spec, and in the version:
a change a host would notice bumps the major version of :data:`CONTRACT_VERSION`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CONTRACT_VERSION = "1.3.0"
"""Semantic version of the contract. A host refuses a model whose major version differs.

1.1 adds the route-guided observation (the route fields after L_t, ``spec/route.md``) and the optional
``route`` metadata key: a model that carries it needs a host that tracks routes. 1.2 adds the route's
``goal_horizon`` (:data:`ROUTE_GOAL_HORIZON`): a route-guided model's goal fields look at most that far
along its route. A 1.1 host refuses a model that carries it (an unknown route key); a 1.2 host reads a
1.1 model's route without it as a horizon of 0, the goal itself. 1.3 adds the ``blocked`` route status
(:data:`BLOCKED_PROGRESS`, :data:`BLOCKED_SECONDS`): a host-side output, nothing a model carries, so
1.2 models load unchanged."""


# ---------------------------------------------------------------------------------------------------
# Commands (paper section III-C): level 1 emits a code, level 2 maps it to an action vector.
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Command:
    """One row of the command table."""

    code: int
    name: str
    paper_name: str
    action_vector: tuple[float, float, float, float]
    """``(fb, lr, ju, jf)``: forward/backward magnitude, left(+)/right(-) turn, jump up, jump forward."""


# The paper's fixed positive magnitudes f, b, l, r (section III-C). They are fractions of the
# controller's walk speed and turn rate: walking backwards is half as fast as walking forwards.
F_FORWARD = 1.0
B_BACKWARD = 0.5
L_LEFT = 1.0
R_RIGHT = 1.0

COMMANDS: tuple[Command, ...] = (
    Command(0, "forward", "Forward", (F_FORWARD, 0.0, 0.0, 0.0)),
    Command(1, "backward", "Backward", (-B_BACKWARD, 0.0, 0.0, 0.0)),
    Command(2, "turn_left", "Turn Left", (0.0, L_LEFT, 0.0, 0.0)),
    Command(3, "turn_right", "Turn Right", (0.0, -R_RIGHT, 0.0, 0.0)),
    Command(4, "jump", "Jump", (0.0, 0.0, 1.0, 0.0)),
    Command(5, "jump_forward", "Jump Forward", (0.0, 0.0, 0.0, 1.0)),
)
NUM_COMMANDS = len(COMMANDS)

NO_COMMAND = -1
"""Host-only code: no command, the character idles. The policy never emits it."""
NO_COMMAND_NAME = "none"

COMMAND_CODES: dict[str, int] = {c.name: c.code for c in COMMANDS} | {NO_COMMAND_NAME: NO_COMMAND}
ACTION_VECTORS: tuple[tuple[float, float, float, float], ...] = tuple(c.action_vector for c in COMMANDS)


# ---------------------------------------------------------------------------------------------------
# Visual sensor (paper section III-C, Fig. 6).
# ---------------------------------------------------------------------------------------------------

IMAGE_SIZE = 30
"""The visual sensor is an IMAGE_SIZE x IMAGE_SIZE image of object codes."""
FIELD_OF_VIEW = math.pi / 2
"""Horizontal and vertical field of view (rad) of the symmetric perspective frustum."""
DEFAULT_MAX_RANGE = 40.0
"""Rays that hit nothing within this range (m) see code ``none``. Configurable per sensor."""


@dataclass(frozen=True, slots=True)
class ObjectCode:
    """One row of the object-code table: what a ray hit, and the float the image stores for it."""

    code: int
    name: str
    description: str

    @property
    def value(self) -> float:
        """The normalised value in the image: ``code / (number of codes - 1)``, in [0, 1]."""
        return self.code / (len(OBJECT_CODES) - 1)


OBJECT_CODES: tuple[ObjectCode, ...] = (
    ObjectCode(0, "none", "nothing within range (sky)"),
    ObjectCode(1, "ground", "the ground floor"),
    ObjectCode(2, "wall", "walls and boxes"),
    ObjectCode(3, "building", "buildings and towers"),
    ObjectCode(4, "ramp", "ramps"),
    ObjectCode(5, "stairs", "stairs"),
    ObjectCode(6, "platform", "slabs, platforms and walkways"),
    ObjectCode(7, "obstacle", "obstacles placed at random (test phase)"),
    ObjectCode(8, "goal", "the goal"),
)
OBJECT_CODE_BY_NAME: dict[str, int] = {o.name: o.code for o in OBJECT_CODES}


# ---------------------------------------------------------------------------------------------------
# Linear sensor L_t (paper section III-C) and frame stacking.
# ---------------------------------------------------------------------------------------------------

DISTANCE_SCALE = 30.0
"""Goal distance is reported as ``min(D / DISTANCE_SCALE, 1)`` (m)."""
HEIGHT_SCALE = 35.0
"""Height h_t is reported as ``clip(z / HEIGHT_SCALE, 0, 1)``: 35 m is the paper map's height."""
REWARD_CLIP = 1.0
"""The reward r_t in the observation is clipped to ``[-REWARD_CLIP, REWARD_CLIP]``."""


@dataclass(frozen=True, slots=True)
class LinearField:
    """One field of the linear sensor, in order."""

    name: str
    symbol: str
    size: int
    animation_status: bool = False
    """True for the fields of S_t, which the VAR1 configuration drops."""


LINEAR_FIELDS: tuple[LinearField, ...] = (
    LinearField("goal_direction", "d_t", 3),
    LinearField("goal_distance", "D_t", 1),
    LinearField("forward", "f_t", 3),
    LinearField("goal_alignment", "δ_t", 1),
    LinearField("grounded", "g_t", 1, animation_status=True),
    LinearField("height", "h_t", 1, animation_status=True),
    LinearField("touch_wall", "T_w", 1),
    LinearField("touch_goal", "T_g", 1),
    LinearField("previous_command", "a_{t-1}", NUM_COMMANDS),
    LinearField("reward", "r_t", 1),
)


# ---------------------------------------------------------------------------------------------------
# Level 0: the route (spec/route.md). A route-guided policy's linear frame is L_t followed by these.
# ---------------------------------------------------------------------------------------------------

LINK_KINDS: tuple[str, ...] = ("walk", "step_up", "jump_up", "drop", "gap_jump")
"""Kinds of the link that leads to a route waypoint, by code: what a NavMesh path with off-mesh links
says of each corner. ``walk`` is level or gently sloped ground (a descent of at most a step too)."""
LINK_CODES: dict[str, int] = {name: code for code, name in enumerate(LINK_KINDS)}
NUM_LINK_KINDS = len(LINK_KINDS)

ROUTE_LOOKAHEAD = 1.0
"""Metres along the route from the NPC's progress point to its lookahead target: the A* follower's own
pure-pursuit distance. A longer one cuts the corners where a route turns onto a ramp or stairs (a
follower steering by the route fields alone reached 38 of 60 hard goals at 2 m, 53 at 1 m)."""
ROUTE_LINK_HORIZON = 10.0
"""The next link (not ``walk``) is looked for this far (m) along the route; its distance is scaled by it."""
ROUTE_DISTANCE_SCALE = 5.0
"""The lookahead target's distance is reported as ``min(d / ROUTE_DISTANCE_SCALE, 1)`` (m)."""
ROUTE_HEIGHT_SCALE = 2.0
"""The target's height above the feet is reported as ``clip(dz / ROUTE_HEIGHT_SCALE, -1, 1)`` (m)."""
ROUTE_REMAINING_SCALE = 100.0
"""The route's remaining length is reported as ``min(s / ROUTE_REMAINING_SCALE, 1)`` (m)."""
ROUTE_GOAL_HORIZON = 40.0
"""Metres of route the goal fields look ahead at most (contract 1.2): while more route than this
remains, d_t, D_t and δ_t point at the route goal, the point this far on along the route, and s_t
counts the route to it. A trip of any length then looks like the hard tasks a policy trains on
(goals within 30 m, paths within 45 m): trips across the 400 m city stalled on goal fields and a
remaining length that training never showed."""
OFF_ROUTE_DISTANCE = 3.0
"""An NPC farther than this (m, horizontally) from every segment at its level is off its route."""
OFF_ROUTE_HEIGHT = 1.5
"""...or whose feet are farther than this (m) above or below the nearest point of the route."""
BLOCKED_PROGRESS = 0.5
"""An NPC on its route that gains less than this (m of route progress) ...(contract 1.3)"""
BLOCKED_SECONDS = 4.0
"""...in this many seconds is ``blocked``: pressed against a prop or a character the route does not
know, it stays within :data:`OFF_ROUTE_DISTANCE`, so ``off_route`` never fires. The host answers with a
route that avoids the blocked place."""
BLOCKED_AHEAD = 1.0
"""The blocked place is the route's point this far (m) on from the NPC's progress: where it could not
go (the thing in its way stands between the NPC and it)."""
BLOCKED_RADIUS = 1.5
"""A host plans the new route around a disc of this radius (m) about the blocked place: an area cost or
excluded cells, as Detour's query filters do (the reference sim charges every cell in it)."""


ROUTE_FIELDS: tuple[LinearField, ...] = (
    LinearField("route_direction", "u_t", 3),
    LinearField("route_distance", "e_t", 1),
    LinearField("route_height", "z_t", 1),
    LinearField("next_link", "k_t", NUM_LINK_KINDS),
    LinearField("next_link_distance", "n_t", 1),
    LinearField("next_link_bearing", "b_t", 2),
    LinearField("next_link_reach", "m_t", 1),
    LinearField("route_remaining", "s_t", 1),
    LinearField("off_route", "o_t", 1),
)
"""The route fields a route-guided frame appends to L_t (spec/observation.md, "Route-guided")."""


def linear_fields(animation_status: bool = True, route: bool = False) -> tuple[LinearField, ...]:
    """The linear sensor's fields in order; without S_t when ``animation_status`` is False (VAR1);
    followed by the route fields when ``route`` (route-guided presets)."""
    paper = tuple(f for f in LINEAR_FIELDS if animation_status or not f.animation_status)
    return paper + ROUTE_FIELDS if route else paper


def linear_size(animation_status: bool = True, route: bool = False) -> int:
    """F, the number of floats in one frame of the linear sensor."""
    return sum(f.size for f in linear_fields(animation_status, route))


def linear_offsets(animation_status: bool = True, route: bool = False) -> dict[str, int]:
    """Where each field of one linear frame starts: its name to its first index in L_t."""
    offsets, at = {}, 0
    for f in linear_fields(animation_status, route):
        offsets[f.name] = at
        at += f.size
    return offsets


FRAME_STACK_FF = 4
"""Frames stacked for the feed-forward presets (O_t holds L_{t-3..t} and I_{t-3..t})."""
FRAME_STACK_LSTM = 8
"""Frames stacked for the LSTM presets (paper section III-B: "a sequence of size eight")."""


# ---------------------------------------------------------------------------------------------------
# Reward (paper Eq. 2).
# ---------------------------------------------------------------------------------------------------

DEFAULT_ALPHA = 0.01
"""Per-decision penalty alpha of Eq. 2."""
GOAL_REWARD = 100.0
"""Reward for touching the goal (the 100 of Eq. 2)."""
GOAL_RADIUS = 0.5
"""Radius (m) of the goal cylinder; the agent touches it when its body overlaps the cylinder."""
GOAL_HEIGHT = 1.0
"""Height (m) of the goal cylinder above its base."""


# ---------------------------------------------------------------------------------------------------
# The exported policy (spec/onnx.md).
# ---------------------------------------------------------------------------------------------------

ONNX_OPSET = 18
"""The ONNX opset every exported policy uses."""


class TensorNames:
    """Names of the ONNX policy's inputs and outputs."""

    VISUAL = "visual"
    """[N, T, 30, 30] float32: stacked visual frames."""
    LINEAR = "linear"
    """[N, T * F] float32: stacked linear frames."""
    H_IN = "h_in"
    """[layers, N, 128] float32: LSTM hidden state in (LSTM policies)."""
    C_IN = "c_in"
    """[layers, N, 128] float32: LSTM cell state in (LSTM policies)."""
    LOGITS = "logits"
    """[N, 6] float32: command logits."""
    PROBS = "probs"
    """[N, 6] float32: command probabilities (softmax of the logits)."""
    VALUE = "value"
    """[N] float32: the state value."""
    COMMAND = "command"
    """[N] int64: the greedy command (argmax of the logits)."""
    ACTION_VECTOR = "action_vector"
    """[N, 4] float32: (fb, lr, ju, jf) of the greedy command, from the command table."""
    H_OUT = "h_out"
    C_OUT = "c_out"

    INPUTS_FF = (VISUAL, LINEAR)
    INPUTS_LSTM = (VISUAL, LINEAR, H_IN, C_IN)
    OUTPUTS_FF = (LOGITS, PROBS, VALUE, COMMAND, ACTION_VECTOR)
    OUTPUTS_LSTM = (LOGITS, PROBS, VALUE, COMMAND, ACTION_VECTOR, H_OUT, C_OUT)


METADATA_KEYS = (
    "contract_version",
    "observation",
    "object_codes",
    "frame_stack",
    "animation_status",
    "commands",
    "decision_interval",
    "controller_params",
    "anim_graph",
    "model",
    "training",
)
"""Keys of the ONNX model's metadata_props; JSON values except the version, frame_stack, animation_status
and decision_interval, which are plain text."""

METADATA_OPTIONAL_KEYS = ("route",)
"""Keys a model may carry: ``route`` (JSON: lookahead, link horizon, scales, off-route thresholds) makes
it route-guided; a host without route tracking refuses it."""
