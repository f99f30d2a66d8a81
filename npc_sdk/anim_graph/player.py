"""AnimPlayer: plays an :class:`~npc_sdk.anim_graph.document.AnimGraph` tick by tick.

One :meth:`AnimPlayer.update` is one tick: at most one transition fires (the first in document order
whose conditions hold), then the state's clock advances by ``dt`` and the events it passes fire.
The exact rules are in ``spec/anim_graph.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from npc_sdk.anim_graph.document import VZ_EPSILON, AnimGraph, Transition, default_graph

__all__ = ["AnimFrame", "AnimPlayer"]

TIME_EPSILON = 1e-9
"""Slack (s) on event times and ``finished`` so that float drift of summed ticks never delays an event."""


@dataclass(frozen=True, slots=True)
class AnimFrame:
    """What the player shows after a tick."""

    state: int
    state_name: str
    clip: str
    normalized_time: float
    """Position in the clip, in [0, 1]; looping clips wrap, others hold at 1."""
    blend_weight: float
    """Weight of ``clip`` against ``previous_clip``; 1 once the transition's blend time has passed."""
    previous_clip: str | None
    time_in_state: float
    events: tuple[str, ...]
    """Events fired during the tick, in time order."""
    previous_state: int = -1
    """The state blended from while ``blend_weight`` < 1 (the index of ``previous_clip``'s state); -1
    after."""


def _vz_sign(vz: float) -> int:
    if vz > VZ_EPSILON:
        return 1
    if vz < -VZ_EPSILON:
        return -1
    return 0


class AnimPlayer:
    """Plays an animation graph. All state is plain Python floats so a tick costs microseconds.

    Args:
        graph: the graph to play; the default humanoid graph when None.
    """

    def __init__(self, graph: AnimGraph | None = None) -> None:
        self.graph = graph if graph is not None else default_graph()
        self._outgoing: tuple[tuple[Transition, ...], ...] = tuple(
            self.graph.outgoing(i) for i in range(len(self.graph.states))
        )
        self.reset()

    def reset(self, state: int | str | None = None) -> None:
        """Enter ``state`` (the graph's initial state by default) with no blend."""
        if state is None:
            index = self.graph.initial
        elif isinstance(state, str):
            index = self.graph.state_index(state)
        else:
            index = int(state)
            if not 0 <= index < len(self.graph.states):
                raise IndexError(f"state id {index} out of range [0, {len(self.graph.states) - 1}]")
        self._enter(index, 0.0, previous=None)
        self._events: tuple[str, ...] = ()

    def _enter(self, index: int, blend: float, previous: int | None) -> None:
        self._state = index
        self._spec = self.graph.states[index]
        self._time = 0.0
        self._first_tick = True
        self._blend = blend
        self._previous = previous

    # -- queries ---------------------------------------------------------------------------------

    @property
    def state(self) -> int:
        """Id (index in the document) of the current state."""
        return self._state

    @property
    def state_name(self) -> str:
        return self._spec.name

    @property
    def clip(self) -> str:
        return self._spec.clip

    @property
    def interruptible(self) -> bool:
        """Whether the current state accepts new commands."""
        return self._spec.interruptible

    @property
    def locomotion(self) -> float:
        """The current state's locomotion speed scale."""
        return self._spec.locomotion

    @property
    def time_in_state(self) -> float:
        return self._time

    @property
    def finished(self) -> bool:
        """True once the clip has played to its end (a looping clip: once one cycle has played)."""
        return self._time >= self._spec.duration - TIME_EPSILON

    @property
    def normalized_time(self) -> float:
        d = self._spec.duration
        if self._spec.loop:
            return (self._time % d) / d
        return min(self._time / d, 1.0)

    @property
    def blend_weight(self) -> float:
        if self._previous is None or self._blend <= 0.0:
            return 1.0
        return min(self._time / self._blend, 1.0)

    @property
    def events(self) -> tuple[str, ...]:
        """Events fired during the last tick."""
        return self._events

    def frame(self) -> AnimFrame:
        """A snapshot of the player after the last tick."""
        prev = None if self._previous is None else self.graph.states[self._previous].clip
        return AnimFrame(
            state=self._state,
            state_name=self._spec.name,
            clip=self._spec.clip,
            normalized_time=self.normalized_time,
            blend_weight=self.blend_weight,
            previous_clip=prev if self.blend_weight < 1.0 else None,
            time_in_state=self._time,
            events=self._events,
            previous_state=self._previous if self._previous is not None and self.blend_weight < 1.0 else -1,
        )

    # -- the tick --------------------------------------------------------------------------------

    def update(self, command: int | None, grounded: bool, vz: float, dt: float) -> tuple[str, ...]:
        """Advance one tick and return the events it fired.

        Args:
            command: the command offered this tick. A state that is not interruptible ignores it:
                its command conditions never match.
            grounded: whether the feet are on a floor.
            vz: vertical velocity (m/s), tested by ``vz_sign`` conditions.
            dt: the tick length (s), > 0.
        """
        offered = command if self._spec.interruptible else None
        sign = _vz_sign(vz)
        finished = self.finished
        for t in self._outgoing[self._state]:
            c = t.condition
            if c.commands is not None and (offered is None or offered not in c.commands):
                continue
            if c.grounded is not None and c.grounded != grounded:
                continue
            if c.vz_sign is not None and c.vz_sign != sign:
                continue
            if self._time < c.min_time - TIME_EPSILON:
                continue
            if c.finished is not None and c.finished != finished:
                continue
            self._enter(t.target, t.blend, previous=self._state)
            break

        t0, t1 = self._time, self._time + dt
        first = self._first_tick
        self._time, self._first_tick = t1, False
        spec = self._spec
        if not spec.events:
            self._events = ()
            return self._events
        d = spec.duration
        fired: list[tuple[float, str]] = []
        for ev in spec.events:
            at = ev.time * d
            if spec.loop:
                hi = math.floor((t1 + TIME_EPSILON - at) / d)
                lo = -1 if first else math.floor((t0 + TIME_EPSILON - at) / d)
                fired.extend((at + k * d, ev.name) for k in range(lo + 1, hi + 1) if k >= 0)
            elif (first or t0 + TIME_EPSILON < at) and at <= t1 + TIME_EPSILON:
                fired.append((at, ev.name))
        fired.sort(key=lambda x: x[0])
        self._events = tuple(name for _, name in fired)
        return self._events
