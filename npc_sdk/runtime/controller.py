"""The character controller: level 2 of the paper's two-level control (sections III-C, III-D).

A command becomes an action vector ``(fb, lr, ju, jf)`` (``npc_sdk.runtime.contract``), then planar
velocity along the forward vector (Eq. 1), a yaw rate, and jump impulses. The animation graph decides
*when* effects happen: the jump impulse fires on the take-off clip's ``jump_impulse`` event, states
whose locomotion scale is 0 do not move, and a state that is not interruptible ignores new commands
(Fig. 7). The controller knows nothing of the host: each call brings the support height under the
feet, so the reference sim, a game engine and the FMU all drive this same code.

Integration runs in fixed ticks of ``params.tick`` seconds with an accumulator, so a host calling at
1/30 s or 1/144 s runs exactly the same ticks; its only difference is how often it samples the
command and support height. Vertical motion is integrated exactly under constant gravity within a
tick. See ``spec/commands.md``.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field, fields

from npc_sdk.anim_graph import AnimGraph, AnimPlayer
from npc_sdk.errors import ConfigError, InputError
from npc_sdk.runtime.contract import ACTION_VECTORS, NO_COMMAND, NUM_COMMANDS

__all__ = ["CharacterController", "ControllerOutput", "ControllerParams"]

JUMP_EVENT = "jump_impulse"
"""The animation event at which the controller applies the jump impulse."""


def _p(default: float, unit: str, doc: str, lo: float, hi: float) -> float:
    """A parameter: its default, unit, reason, and the range (lo, hi] it must lie in."""
    return field(default=default, metadata={"unit": unit, "doc": doc, "range": (lo, hi)})


@dataclass(frozen=True)
class ControllerParams:
    """Parameters of the character controller, with defaults for a human-sized character.

    Every field's unit, the reason for its default and its range ``(lo, hi]`` (physical bounds: a
    tick of 1e-9 s would hang, one of 5 s never runs, gravity of 1e308 overflows) are in the field's
    metadata (and in ``spec/commands.md``): ``dataclasses.fields(ControllerParams)[i].metadata``.
    """

    tick: float = _p(
        1 / 60,
        "s",
        "Fixed integration tick. 60 Hz is the usual fixed-update rate of game physics.",
        0.0001,
        0.1,
    )
    walk_speed: float = _p(
        1.4,
        "m/s",
        "mu/Dt of Eq. 1: speed at fb = 1. 1.4 m/s is the average adult walking speed.",
        0.0,
        20.0,
    )
    turn_rate: float = _p(
        2.0,
        "rad/s",
        "Yaw rate at lr = 1 (about 115 deg/s): a 90 deg turn takes 0.8 s, the length of a typical "
        "turn-in-place clip.",
        0.0,
        50.0,
    )
    gravity: float = _p(9.81, "m/s^2", "Standard gravity.", 0.0, 100.0)
    jump_height: float = _p(
        0.6,
        "m",
        "Apex of an upward jump (take-off speed sqrt(2 g h) = 3.43 m/s, 0.70 s of flight): an "
        "athletic standing jump, enough to climb risers that are too high to step.",
        0.0,
        10.0,
    )
    jump_forward_height: float = _p(
        0.45,
        "m",
        "Apex of a forward jump (take-off speed 2.97 m/s up, 0.61 s of flight).",
        0.0,
        10.0,
    )
    jump_forward_speed: float = _p(
        3.0,
        "m/s",
        "Horizontal speed of a forward jump: 3.0 m/s over 0.61 s carries 1.8 m, an adult's "
        "standing long jump.",
        0.0,
        30.0,
    )
    step_height: float = _p(
        0.3,
        "m",
        "Tallest riser climbed without a jump (Unity's CharacterController default step offset); "
        "hosts report the support height up to feet + step_height.",
        0.0,
        2.0,
    )
    ground_snap: float = _p(
        0.3,
        "m",
        "A grounded character follows the floor down by up to this much per tick (stairs, ramps); "
        "a larger drop makes it fall.",
        0.0,
        2.0,
    )
    body_radius: float = _p(0.3, "m", "Body radius: shoulder half-width of an adult.", 0.0, 5.0)
    body_height: float = _p(
        1.8, "m", "Body height: a tall adult, so doorways sized for people fit.", 0.0, 10.0
    )
    eye_height: float = _p(
        1.6, "m", "Height of the eyes above the feet, where rays are cast from.", 0.0, 10.0
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            lo, hi = f.metadata["range"]
            number = isinstance(v, (int, float)) and not isinstance(v, bool)
            if not number or not math.isfinite(v) or not lo < v <= hi:
                raise ConfigError(
                    f"is {v!r}",
                    path=f"$.{f.name}",
                    expected=f"a number in ({lo:g}, {hi:g}] {f.metadata['unit']}",
                )
        if self.eye_height > self.body_height:
            raise ConfigError(
                f"is {self.eye_height} m, above the body height {self.body_height} m",
                path="$.eye_height",
                expected="eye_height <= body_height",
            )

    @classmethod
    def from_dict(cls, values: dict[str, float], *, file: str | None = None) -> ControllerParams:
        """Build from a mapping, strictly: an unknown key is a :class:`ConfigError`."""
        names = {f.name for f in fields(cls)}
        for k in values:
            if k not in names:
                raise ConfigError(
                    "unknown parameter",
                    file=file,
                    path=f"$.{k}",
                    expected="one of " + ", ".join(sorted(names)),
                )
        try:
            return cls(**values)
        except ConfigError as e:
            raise ConfigError(e.reason, file=file, path=e.path, expected=e.expected) from None

    def to_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    @property
    def jump_speed(self) -> float:
        """Vertical take-off speed of an upward jump (m/s): sqrt(2 g jump_height)."""
        return math.sqrt(2.0 * self.gravity * self.jump_height)

    @property
    def jump_forward_up_speed(self) -> float:
        """Vertical take-off speed of a forward jump (m/s)."""
        return math.sqrt(2.0 * self.gravity * self.jump_forward_height)


@dataclass(frozen=True, slots=True)
class ControllerOutput:
    """What the controller tells the host after a call to :meth:`CharacterController.step`."""

    time: float
    x: float
    y: float
    z: float
    yaw: float
    vx: float
    vy: float
    vz: float
    yaw_rate: float
    grounded: bool
    height: float
    """h_t of the animation status: the feet's height above the ground floor (z = 0)."""
    accepted_command: int
    anim_state: int
    anim_state_name: str
    clip: str
    anim_time: float
    """Normalised time in the clip, [0, 1]."""
    blend_weight: float
    previous_clip: str | None
    events: tuple[str, ...]
    """Animation events fired during the call, in order."""
    ticks: int
    """Fixed ticks run by the call (0 when ``dt`` was shorter than what the accumulator lacked)."""
    previous_state: int = -1
    """The state blended from while ``blend_weight`` < 1 (``previous_clip``'s state), else -1."""

    @property
    def animation_status(self) -> tuple[bool, float]:
        """S_t = (g_t, h_t) of the paper."""
        return self.grounded, self.height


class CharacterController:
    """Level-2 controller of one character.

    Args:
        params: controller parameters (defaults: a human-sized character).
        graph: the animation graph (default: the shipped humanoid graph).
        x, y, z, yaw: the initial pose; z should be the support height there.
    """

    def __init__(
        self,
        params: ControllerParams | None = None,
        graph: AnimGraph | None = None,
        *,
        x: float = 0.0,
        y: float = 0.0,
        z: float = 0.0,
        yaw: float = 0.0,
    ) -> None:
        self.params = params if params is not None else ControllerParams()
        self.player = AnimPlayer(graph)
        self.reset(x, y, z, yaw)

    def reset(self, x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw: float = 0.0) -> ControllerOutput:
        """Put the character at rest, grounded, at the given pose, in the graph's initial state."""
        for name, v in (("x", x), ("y", y), ("z", z), ("yaw", yaw)):
            if not math.isfinite(v):
                raise InputError(f"reset: {name} is {v}, expected a finite number")
        self.x, self.y, self.z = float(x), float(y), float(z)
        self.yaw = _wrap(float(yaw))
        self.vx = self.vy = self.vz = 0.0
        self.yaw_rate = 0.0
        self.grounded = True
        self.accepted_command = NO_COMMAND
        self.time = 0.0
        self._accumulator = 0.0
        self.player.reset()
        return self._output((), 0)

    # -- host feedback ---------------------------------------------------------------------------

    def sync_planar(self, x: float, y: float, vx: float | None = None, vy: float | None = None) -> None:
        """Take the host's resolved planar position (and velocity) after its collision step.

        Airborne characters keep their planar velocity, so a host whose physics stopped the body
        against a wall should pass the resolved velocity too.
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(f"sync_planar: position ({x}, {y}) is not finite")
        self.x, self.y = float(x), float(y)
        if vx is not None and vy is not None:
            if not (math.isfinite(vx) and math.isfinite(vy)):
                raise InputError(f"sync_planar: velocity ({vx}, {vy}) is not finite")
            self.vx, self.vy = float(vx), float(vy)

    @property
    def forward(self) -> tuple[float, float, float]:
        """f_t, the unit view direction."""
        return math.cos(self.yaw), math.sin(self.yaw), 0.0

    # -- the step --------------------------------------------------------------------------------

    def step(self, command: int, support_height: float, dt: float) -> ControllerOutput:
        """Advance by ``dt`` seconds under ``command``.

        Args:
            command: 0..5 (``spec/commands.md``), or -1 for no command (idle).
            support_height: the highest walkable top (m) at or below feet + ``step_height`` at the
                character's current planar position, as the host sees it.
            dt: elapsed time (s), in (0, 1]. It is split into fixed ticks of ``params.tick``; the
                remainder carries over to the next call.

        Raises:
            InputError: for a command out of range, a non-finite support height or a bad dt.
        """
        return self._output(*self.advance(command, support_height, dt))

    def advance(self, command: int, support_height: float, dt: float) -> tuple[tuple[str, ...], int]:
        """:meth:`step` without building its :class:`ControllerOutput`: the events fired and the number
        of ticks run. For a host that reads the controller's attributes (``x``, ``yaw``, ``grounded``
        ...) itself, in a loop where the output object would be thrown away."""
        command = _command_code(command)
        if not math.isfinite(support_height):
            raise InputError(f"support_height is {support_height}, expected a finite number (m)")
        if not (math.isfinite(dt) and 0.0 < dt <= 1.0):
            raise InputError(f"dt is {dt}, expected a number of seconds in (0, 1]")
        h = self.params.tick
        self._accumulator += dt
        events: list[str] = []
        ticks = 0
        while self._accumulator >= h - 1e-12:
            self._accumulator -= h
            events.extend(self._tick(command, support_height, h))
            ticks += 1
        if self._accumulator < 0.0:
            self._accumulator = 0.0
        if self.z < support_height:
            # A call too short for a tick still honours the floor; contact is resolved next tick.
            self.z = support_height
        return tuple(events), ticks

    def _tick(self, command: int, support: float, h: float) -> tuple[str, ...]:
        p = self.params
        player = self.player
        if player.interruptible:
            self.accepted_command = command
        events = player.update(command, self.grounded, self.vz, h)

        acc = self.accepted_command
        fb, lr, ju, jf = ACTION_VECTORS[acc] if acc >= 0 else (0.0, 0.0, 0.0, 0.0)
        fx, fy = math.cos(self.yaw), math.sin(self.yaw)
        if JUMP_EVENT in events and self.grounded:
            # The take-off event of the animation (Fig. 7): effects of ju/jf start here.
            self.vz = ju * p.jump_speed + jf * p.jump_forward_up_speed
            self.vx = jf * p.jump_forward_speed * fx
            self.vy = jf * p.jump_forward_speed * fy
            self.grounded = self.vz <= 0.0

        if self.grounded:
            # Eq. 1: v = f_t * fb * (mu / Dt), with mu / Dt = walk_speed, scaled by the animation.
            scale = player.locomotion
            speed = fb * p.walk_speed * scale
            self.vx, self.vy = fx * speed, fy * speed
            self.yaw_rate = lr * p.turn_rate * scale
        else:
            self.yaw_rate = 0.0  # no locomotion in the air: keep the ballistic planar velocity

        self.yaw = _wrap(self.yaw + self.yaw_rate * h)
        self.x += self.vx * h
        self.y += self.vy * h

        if self.grounded:
            if support >= self.z - p.ground_snap:
                self.z, self.vz = support, 0.0
            else:
                self.grounded, self.vz = False, 0.0  # walked off an edge
        if not self.grounded:
            z = self.z + self.vz * h - 0.5 * p.gravity * h * h  # exact under constant gravity
            vz = self.vz - p.gravity * h
            if z <= support and vz <= 0.0:
                self.z, self.vz, self.grounded = support, 0.0, True
                self.vx = self.vy = 0.0
            else:
                self.z, self.vz = max(z, support), vz
        self.time += h
        return events

    def _output(self, events: tuple[str, ...], ticks: int) -> ControllerOutput:
        pl = self.player
        frame = pl.frame()
        return ControllerOutput(
            time=self.time,
            x=self.x,
            y=self.y,
            z=self.z,
            yaw=self.yaw,
            vx=self.vx,
            vy=self.vy,
            vz=self.vz,
            yaw_rate=self.yaw_rate,
            grounded=self.grounded,
            height=self.z,
            accepted_command=self.accepted_command,
            anim_state=frame.state,
            anim_state_name=frame.state_name,
            clip=frame.clip,
            anim_time=frame.normalized_time,
            blend_weight=frame.blend_weight,
            previous_clip=frame.previous_clip,
            events=events,
            ticks=ticks,
            previous_state=frame.previous_state,
        )


def _wrap(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def _command_code(command: object) -> int:
    """``command`` as an int in [-1, 5], or an :class:`InputError`."""
    try:
        code = operator.index(command)  # type: ignore[arg-type]
    except TypeError:
        code = None
    if code is None or isinstance(command, bool) or not NO_COMMAND <= code < NUM_COMMANDS:
        raise InputError(f"command {command!r} out of range: expected an integer in [-1, {NUM_COMMANDS - 1}]")
    return code
