"""Drive a controller through a command schedule and record what happens, frame by frame.

Used by ``npc-sdk anim simulate`` to preview an animation graph and controller parameters, and by
tests as a scripted host. Flat ground unless a ``support`` function is given.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from npc_sdk.anim_graph import AnimGraph
from npc_sdk.errors import InputError
from npc_sdk.runtime.controller import CharacterController, ControllerParams

__all__ = ["Segment", "Timeline", "TimelineRow", "format_timeline", "simulate_schedule"]


@dataclass(frozen=True, slots=True)
class TimelineRow:
    """The controller's output after one host frame."""

    time: float
    command: int
    accepted_command: int
    state: str
    clip: str
    anim_time: float
    grounded: bool
    x: float
    y: float
    z: float
    yaw: float
    vx: float
    vy: float
    vz: float
    events: tuple[str, ...]

    @property
    def planar_speed(self) -> float:
        return math.hypot(self.vx, self.vy)


@dataclass(frozen=True, slots=True)
class Segment:
    """A stretch of time spent in one animation state."""

    state: str
    start: float
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


@dataclass(frozen=True)
class Timeline:
    rows: tuple[TimelineRow, ...]
    dt: float

    def segments(self) -> list[Segment]:
        """Consecutive runs of one animation state. A row's state holds from the previous frame's time."""
        out: list[Segment] = []
        start = 0.0
        for i, r in enumerate(self.rows):
            last = i + 1 == len(self.rows)
            if last or self.rows[i + 1].state != r.state:
                out.append(Segment(r.state, start, r.time))
                start = r.time
        return out

    def event_times(self, name: str) -> list[float]:
        return [r.time for r in self.rows if name in r.events]


MAX_FRAMES = 1_000_000
"""The most frames one timeline steps (about 4.6 hours at 60 Hz; a frame of 1e-7 s held 600 s would
be 6e9 of them)."""


def simulate_schedule(
    commands: Sequence[int],
    *,
    hold: float = 0.5,
    dt: float = 0.02,
    params: ControllerParams | None = None,
    graph: AnimGraph | None = None,
    support: Callable[[float, float], float] | None = None,
    tail: float = 0.0,
) -> Timeline:
    """Hold each command for ``hold`` seconds, stepping the controller every ``dt`` seconds.

    Args:
        commands: command codes (``spec/commands.md``), -1 for none.
        hold: seconds each command is held.
        dt: host frame time (s).
        support: support height at (x, y); flat ground at z = 0 when None.
        tail: extra seconds with no command at the end, so a last jump can finish.
    """
    if not commands:
        raise InputError("the command schedule is empty")
    if not (math.isfinite(hold) and hold > 0):
        raise InputError(f"hold is {hold}, expected seconds > 0")
    if not (math.isfinite(dt) and 0 < dt <= 1):
        raise InputError(f"dt is {dt}, expected seconds in (0, 1]")
    if not (math.isfinite(tail) and tail >= 0):
        raise InputError(f"tail is {tail}, expected seconds >= 0")
    frames = len(commands) * max(1, round(hold / dt)) + round(tail / dt)
    if frames > MAX_FRAMES:
        raise InputError(
            f"{len(commands)} commands held {hold:g} s and a tail of {tail:g} s at frames of {dt:g} s are "
            f"{frames:,} frames, more than {MAX_FRAMES:,}: use a longer --dt or a shorter --hold"
        )
    ctl = CharacterController(params, graph)
    ground = support or (lambda x, y: 0.0)
    frames_per_command = max(1, round(hold / dt))
    schedule = [c for c in commands for _ in range(frames_per_command)]
    schedule += [-1] * round(tail / dt)
    rows = []
    for cmd in schedule:
        o = ctl.step(cmd, ground(ctl.x, ctl.y), dt)
        rows.append(
            TimelineRow(
                time=o.time,
                command=cmd,
                accepted_command=o.accepted_command,
                state=o.anim_state_name,
                clip=o.clip,
                anim_time=o.anim_time,
                grounded=o.grounded,
                x=o.x,
                y=o.y,
                z=o.z,
                yaw=o.yaw,
                vx=o.vx,
                vy=o.vy,
                vz=o.vz,
                events=o.events,
            )
        )
    return Timeline(tuple(rows), dt)


def format_timeline(timeline: Timeline, *, every: int = 1, summary: bool = False) -> str:
    """The timeline as text: a table of frames (unless ``summary``), then state segments and events."""
    lines = []
    if not summary:
        lines.append(
            f"{'t (s)':>7} {'cmd':>3} {'acc':>3} {'state':<22} {'clip':<20} {'tau':>5} {'gnd':>3} "
            f"{'z (m)':>6} {'vz':>6} {'speed':>5} {'yaw':>6}  events"
        )
        for i, r in enumerate(timeline.rows):
            if i % every and not r.events:
                continue
            lines.append(
                f"{r.time:7.3f} {r.command:3d} {r.accepted_command:3d} {r.state:<22} {r.clip:<20} "
                f"{r.anim_time:5.2f} {int(r.grounded):3d} {r.z:6.3f} {r.vz:6.2f} {r.planar_speed:5.2f} "
                f"{r.yaw:6.2f}  {' '.join(r.events)}"
            )
        lines.append("")
    lines.append("animation state segments:")
    for seg in timeline.segments():
        lines.append(f"  {seg.start:6.3f} - {seg.end:6.3f} s  {seg.duration:5.3f} s  {seg.state}")
    impulses = timeline.event_times("jump_impulse")
    if impulses:
        peak = max(r.z for r in timeline.rows)
        lines.append(f"jump impulses at: {', '.join(f'{t:.3f} s' for t in impulses)}; highest z {peak:.3f} m")
    return "\n".join(lines)
