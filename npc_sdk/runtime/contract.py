"""The npc-sdk contract: every constant a host relies on, held once.

``spec/`` documents these values and ``tests/test_spec_agreement.py`` keeps the two equal; the ONNX
exporter copies them into model metadata. Change a value here, in the spec, and in the version:
a change a host would notice bumps the major version of :data:`CONTRACT_VERSION`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CONTRACT_VERSION = "1.4.0"
"""Semantic version of the contract. A host refuses a model whose major version differs.

1.1 adds the route-guided observation (the route fields after L_t, ``spec/route.md``) and the optional
``route`` metadata key: a model that carries it needs a host that tracks routes. 1.2 adds the route's
``goal_horizon`` (:data:`ROUTE_GOAL_HORIZON`): a route-guided model's goal fields look at most that far
along its route. A 1.1 host refuses a model that carries it (an unknown route key); a 1.2 host reads a
1.1 model's route without it as a horizon of 0, the goal itself. 1.3 adds the ``blocked`` route status
(:data:`BLOCKED_PROGRESS`, :data:`BLOCKED_SECONDS`): a host-side output, nothing a model carries, so
1.2 models load unchanged. 1.4 adds staggered decisions (a per-NPC decision phase, :data:`PHASE_STEP`)
and the optional ``host`` metadata key (:func:`host_layout`): the observation's layout as data, for
hosts that build it without the spec; nothing an older host must read, so 1.3 models load unchanged."""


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
    ObjectCode(1, "ground", "the ground floor (z = 0)"),
    ObjectCode(2, "wall", "walls: fences, parapets, room walls of the level"),
    ObjectCode(3, "building", "buildings and towers: solid blocks, their sides and roofs"),
    ObjectCode(4, "ramp", "ramps, sides included"),
    ObjectCode(5, "stairs", "stairs, risers and sides included"),
    ObjectCode(6, "platform", "slabs, platforms and walkways, sides included"),
    ObjectCode(
        7, "obstacle", "props and characters the level does not bake: crates, barrels, other NPCs, the player"
    ),
    ObjectCode(8, "goal", "the goal proxy of this NPC"),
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
    """One field of the linear sensor, in order: its axes (``world``: x, y, z world axes, z up;
    ``agent``: (forward, left, up) components; ``none``: a scalar or a one-hot) and how the host's
    measurement becomes its floats (``value``, the formula of spec/observation.md's tables)."""

    name: str
    symbol: str
    size: int
    animation_status: bool = False
    """True for the fields of S_t, which the VAR1 configuration drops."""
    frame: str = "none"
    value: str = ""


LINEAR_FIELDS: tuple[LinearField, ...] = (
    LinearField(
        "goal_direction", "d_t", 3, frame="world", value="(G - P) / |G - P|; (0, 0, 0) when |G - P| = 0"
    ),
    LinearField("goal_distance", "D_t", 1, value="min(|G - P| / distance_scale, 1)"),
    LinearField("forward", "f_t", 3, frame="world", value="(cos yaw, sin yaw, 0)"),
    LinearField("goal_alignment", "δ_t", 1, value="dot(f_t, d_t)"),
    LinearField("grounded", "g_t", 1, animation_status=True, value="1 on a floor, 0 in flight"),
    LinearField("height", "h_t", 1, animation_status=True, value="clip(P.z / height_scale, 0, 1)"),
    LinearField("touch_wall", "T_w", 1, value="1 if the body touched a wall since the last decision, else 0"),
    LinearField("touch_goal", "T_g", 1, value="1 if the body touches the goal cylinder, else 0"),
    LinearField(
        "previous_command", "a_{t-1}", NUM_COMMANDS, value="one-hot of the previous command; zeros at start"
    ),
    LinearField(
        "reward", "r_t", 1, value="clip(r, -reward_clip, reward_clip) of the previous decision; 0 at start"
    ),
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
STEP_RISE = 0.1
"""A link walked upwards by more than this (m) in all is ``step_up`` (one riser of at most the step
height, or a flight of them); less is ``walk`` (spec/route.md, "Kinds say what the controller does")."""


ROUTE_FIELDS: tuple[LinearField, ...] = (
    LinearField(
        "route_direction",
        "u_t",
        3,
        frame="agent",
        value="unit vector from P to the lookahead target; (0, 0, 0) on it",
    ),
    LinearField("route_distance", "e_t", 1, value="min(horizontal |target - P| / route.distance_scale, 1)"),
    LinearField("route_height", "z_t", 1, value="clip((target.z - P.z) / route.height_scale, -1, 1)"),
    LinearField("next_link", "k_t", NUM_LINK_KINDS, value="one-hot of the next link's kind (walk when none)"),
    LinearField(
        "next_link_distance", "n_t", 1, value="min(route metres to the link's start / route.link_horizon, 1)"
    ),
    LinearField(
        "next_link_bearing",
        "b_t",
        2,
        frame="agent",
        value="horizontal unit vector (forward, left) from P to the link's end; (0, 0) on it",
    ),
    LinearField(
        "next_link_reach", "m_t", 1, value="min(horizontal |link end - P| / route.distance_scale, 1)"
    ),
    LinearField(
        "route_remaining",
        "s_t",
        1,
        value="min(min(remaining route, route.goal_horizon) / route.remaining_scale, 1)",
    ),
    LinearField("off_route", "o_t", 1, value="1 when off the route, else 0"),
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


def host_layout(
    animation_status: bool, route: bool, frame_stack: int, lstm: tuple[int, int] | None = None
) -> dict:
    """The ``host`` metadata (contract 1.4): what a host in any language needs to build the
    observation from the model file alone: the tensors in order, the stacking, the image's rays and
    values, and each linear field's offset, axes and formula (spec/observation.md, spec/hosting.md).
    ``lstm``: (layers, units) of a recurrent policy's state."""
    size = linear_size(animation_status, route)
    offsets = linear_offsets(animation_status, route)
    inputs = [
        {"name": TensorNames.VISUAL, "dtype": "float32", "shape": ["N", frame_stack, IMAGE_SIZE, IMAGE_SIZE]},
        {"name": TensorNames.LINEAR, "dtype": "float32", "shape": ["N", frame_stack * size]},
    ]
    if lstm is not None:
        inputs += [
            {"name": name, "dtype": "float32", "shape": [lstm[0], "N", lstm[1]]}
            for name in (TensorNames.H_IN, TensorNames.C_IN)
        ]
    outputs = TensorNames.OUTPUTS_FF if lstm is None else TensorNames.OUTPUTS_LSTM
    return {
        "axes": "right-handed, z up, metres; yaw in radians about +z from +x, counter-clockwise",
        "inputs": inputs,
        "outputs": list(outputs),
        "stacking": {
            "frames": frame_stack,
            "order": "oldest first: slot T-1 is the newest frame",
            "padding": "at an episode's start every slot holds its first frame",
            "linear": "the T frames of F floats concatenated, oldest first",
        },
        "image": {
            "codes": "integer object codes 0..8 (uint8 in the C ABI; the tensor holds code / 8)",
            "row0": "top",
            "col0": "left",
            "ray": "f + u*tan(fov/2)*left + v*tan(fov/2)*up, u = 1 - 2(col + 0.5)/size, "
            "v = 1 - 2(row + 0.5)/size, left = (-sin yaw, cos yaw, 0), up = (0, 0, 1)",
            "origin": "the eyes: eye_height above the feet, the NPC's own body excluded",
            "range": "max_range metres along the ray; nothing hit within it is code 0 (none)",
        },
        "agent_frame": "(c x + s y, -s x + c y, z) with c = cos yaw, s = sin yaw",
        "linear_fields": [
            {"name": f.name, "offset": offsets[f.name], "size": f.size, "frame": f.frame, "value": f.value}
            for f in linear_fields(animation_status, route)
        ],
        "decisions": {"phase_step": PHASE_STEP, "phase": "interval * fmod(id * phase_step, 1)"},
    }


PHASE_STEP = 0.6180339887498949
"""Default decision phases (contract 1.4, spec/hosting.md "Staggered decisions"): NPC ``id`` decides
``interval * ((id * PHASE_STEP) mod 1)`` seconds into each decision interval, the golden-ratio
sequence, which spreads any number of NPCs evenly over the interval whatever the frame rate."""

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

METADATA_OPTIONAL_KEYS = ("route", "host", "cost")
"""Keys a model may carry: ``route`` (JSON: lookahead, link horizon, scales, off-route thresholds) makes
it route-guided; a host without route tracking refuses it. ``host`` (contract 1.4, JSON:
:func:`host_layout`) states the observation's layout as data; a host may ignore it. ``cost`` (JSON:
``parameters`` and ``flops``, the floating-point operations of one NPC's decision) says what the
network costs; a host may ignore it."""
