"""Loading and validating animation graph documents (``spec/anim_graph.md``).

A document is strict JSON: every unknown key, missing field, bad type or bad reference is an
:class:`~npc_sdk.errors.AnimGraphError` naming the file and the JSON path of the field. A valid
document compiles into an immutable :class:`AnimGraph` that :class:`~npc_sdk.anim_graph.AnimPlayer`
plays.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from npc_sdk.errors import AnimGraphError
from npc_sdk.validation import FieldChecker, describe, read_json_document

__all__ = [
    "FORMAT",
    "VERSION",
    "AnimGraph",
    "Condition",
    "Event",
    "State",
    "Transition",
    "default_graph",
    "load_graph",
    "parse_graph",
]

FORMAT = "npc-sdk/anim-graph"
VERSION = 1
ANY_STATE = "*"
VZ_SIGNS = {"negative": -1, "zero": 0, "positive": 1}
VZ_EPSILON = 1e-3
"""|vz| at or below this (m/s) counts as zero for the ``vz_sign`` condition."""
MIN_EVENT_DURATION = 1e-3
"""The shortest clip (s) a state with events may have: a tick fires the events of every cycle it passes,
so a looping 1e-12 s state would fire 1e10 events a tick."""

# Command names the conditions may test. Kept here (numpy-free, no runtime import) and checked
# against npc_sdk.runtime.contract by tests, since anim_graph sits below runtime in the imports.
COMMAND_NAMES: dict[str, int] = {
    "none": -1,
    "forward": 0,
    "backward": 1,
    "turn_left": 2,
    "turn_right": 3,
    "jump": 4,
    "jump_forward": 5,
}


@dataclass(frozen=True, slots=True)
class Event:
    """A named event at a normalised time of its state's clip."""

    name: str
    time: float


@dataclass(frozen=True, slots=True)
class State:
    """One animation state."""

    name: str
    clip: str
    duration: float
    loop: bool
    locomotion: float
    interruptible: bool
    events: tuple[Event, ...]


@dataclass(frozen=True, slots=True)
class Condition:
    """The conditions of one transition; a field left None is not tested."""

    commands: frozenset[int] | None = None
    grounded: bool | None = None
    vz_sign: int | None = None
    min_time: float = 0.0
    finished: bool | None = None


@dataclass(frozen=True, slots=True)
class Transition:
    """A transition from a state (or any of ``sources``) to ``target``."""

    sources: frozenset[int] | None
    """Indices of the states it leaves from; None means any state (``"*"``)."""
    target: int
    condition: Condition
    blend: float


@dataclass(frozen=True, slots=True)
class AnimGraph:
    """A validated animation graph. States are referred to by index (the ``anim_state`` id)."""

    name: str
    states: tuple[State, ...]
    transitions: tuple[Transition, ...]
    initial: int
    document: Mapping[str, Any]
    """The JSON document it came from, for embedding into models and FMUs."""
    source: str | None = None

    @property
    def event_names(self) -> tuple[str, ...]:
        """The events' names, each once, in order of first appearance over the states in document
        order: an event's id (``npc_output.events`` in the C ABI) is its index here."""
        return tuple(dict.fromkeys(e.name for s in self.states for e in s.events))

    def state_index(self, name: str) -> int:
        """The id of the state called ``name``."""
        for i, s in enumerate(self.states):
            if s.name == name:
                return i
        raise KeyError(f"animation graph {self.name!r} has no state {name!r}")

    def outgoing(self, index: int) -> tuple[Transition, ...]:
        """Transitions that may fire from state ``index``, in document order."""
        return tuple(
            t for t in self.transitions if t.target != index and (t.sources is None or index in t.sources)
        )

    def reachable(self) -> list[int]:
        """The states the player can reach from the initial one, by any sequence of transitions."""
        seen, todo = {self.initial}, [self.initial]
        while todo:
            for t in self.outgoing(todo.pop()):
                if t.target not in seen:
                    seen.add(t.target)
                    todo.append(t.target)
        return sorted(seen)

    def accepts_commands(self) -> bool:
        """Whether some state the player can reach is interruptible: otherwise no command is ever
        accepted (an NPC driven by it never moves by its policy)."""
        return any(self.states[i].interruptible for i in self.reachable())

    def to_json(self) -> str:
        """The document as compact JSON text."""
        return json.dumps(self.document, separators=(",", ":"), sort_keys=False)


def _parse_state(c: FieldChecker, raw: Any, path: str) -> State:
    d = c.obj(
        raw,
        path,
        required=("name", "clip", "duration"),
        optional=("loop", "locomotion", "interruptible", "events", "description"),
    )
    if "description" in d:
        c.string(d["description"], f"{path}.description")
    events = []
    for j, ev in enumerate(c.array(d.get("events", []), f"{path}.events")):
        ep = f"{path}.events[{j}]"
        e = c.obj(ev, ep, required=("name", "time"), optional=())
        events.append(Event(c.string(e["name"], f"{ep}.name"), c.number(e["time"], f"{ep}.time", 0.0, 1.0)))
    duration = c.number(d["duration"], f"{path}.duration", 0.0, lo_open=True)
    if events and duration < MIN_EVENT_DURATION:
        raise c.fail(
            f"{path}.duration",
            f"is {duration!r} s for a state with events",
            f"at least {MIN_EVENT_DURATION} s (each tick fires every cycle it passes)",
        )
    return State(
        name=c.string(d["name"], f"{path}.name"),
        clip=c.string(d["clip"], f"{path}.clip"),
        duration=duration,
        loop=c.boolean(d.get("loop", False), f"{path}.loop"),
        locomotion=c.number(d.get("locomotion", 1.0), f"{path}.locomotion", 0.0, 2.0),
        interruptible=c.boolean(d.get("interruptible", True), f"{path}.interruptible"),
        events=tuple(sorted(events, key=lambda e: e.time)),
    )


def _parse_condition(c: FieldChecker, raw: Any, path: str) -> Condition:
    d = c.obj(raw, path, required=(), optional=("command", "grounded", "vz_sign", "min_time", "finished"))
    commands = None
    if "command" in d:
        names = c.array(d["command"], f"{path}.command", non_empty=True)
        codes = []
        for k, n in enumerate(names):
            if not isinstance(n, str) or n not in COMMAND_NAMES:
                raise c.fail(
                    f"{path}.command[{k}]",
                    f"unknown command {n!r}",
                    "one of " + ", ".join(COMMAND_NAMES),
                )
            if COMMAND_NAMES[n] in codes:
                raise c.fail(f"{path}.command[{k}]", f"command {n!r} is listed twice")
            codes.append(COMMAND_NAMES[n])
        commands = frozenset(codes)
    vz_sign = None
    if "vz_sign" in d:
        if not isinstance(d["vz_sign"], str) or d["vz_sign"] not in VZ_SIGNS:
            raise c.fail(
                f"{path}.vz_sign", f"is {describe(d['vz_sign'])}", '"negative", "zero" or "positive"'
            )
        vz_sign = VZ_SIGNS[d["vz_sign"]]
    return Condition(
        commands=commands,
        grounded=c.boolean(d["grounded"], f"{path}.grounded") if "grounded" in d else None,
        vz_sign=vz_sign,
        min_time=c.number(d.get("min_time", 0.0), f"{path}.min_time", 0.0),
        finished=c.boolean(d["finished"], f"{path}.finished") if "finished" in d else None,
    )


def _state_ref(c: FieldChecker, value: Any, path: str, index: Mapping[str, int]) -> int:
    name = c.string(value, path)
    if name not in index:
        raise c.fail(path, f"names unknown state {name!r}", "one of " + ", ".join(index))
    return index[name]


def _parse_transition(c: FieldChecker, raw: Any, path: str, index: Mapping[str, int]) -> Transition:
    d = c.obj(raw, path, required=("from", "to"), optional=("conditions", "blend", "description"))
    if "description" in d:
        c.string(d["description"], f"{path}.description")
    src = d["from"]
    sources: frozenset[int] | None
    if src == ANY_STATE:
        sources = None
    elif isinstance(src, list):
        items = c.array(src, f"{path}.from", non_empty=True)
        sources = frozenset(_state_ref(c, s, f"{path}.from[{k}]", index) for k, s in enumerate(items))
    else:
        sources = frozenset({_state_ref(c, src, f"{path}.from", index)})
    if d["to"] == ANY_STATE:
        raise c.fail(f"{path}.to", '"*" is only allowed in "from"', "a state name")
    target = _state_ref(c, d["to"], f"{path}.to", index)
    if sources is not None and sources == {target}:
        raise c.fail(f"{path}.to", "a transition from a state to itself never fires", "another state")
    return Transition(
        sources=sources,
        target=target,
        condition=_parse_condition(c, d.get("conditions", {}), f"{path}.conditions"),
        blend=c.number(d.get("blend", 0.0), f"{path}.blend", 0.0),
    )


def parse_graph(document: Any, *, file: str | Path | None = None) -> AnimGraph:
    """Validate a parsed JSON document and compile it into an :class:`AnimGraph`.

    Raises:
        AnimGraphError: naming ``file``, the JSON path of the bad field and what was expected.
    """
    c = FieldChecker(AnimGraphError, None if file is None else str(file))
    d = c.obj(
        document,
        "$",
        required=("format", "version", "name", "initial", "states", "transitions"),
        optional=("description",),
    )
    if d["format"] != FORMAT:
        raise c.fail("$.format", f"is {describe(d['format'])}", f'"{FORMAT}"')
    if isinstance(d["version"], bool) or d["version"] != VERSION:
        raise c.fail("$.version", f"is {describe(d['version'])}", f"{VERSION}")
    name = c.string(d["name"], "$.name")
    if "description" in d:
        c.string(d["description"], "$.description")

    raw_states = c.array(d["states"], "$.states", non_empty=True)
    states: list[State] = []
    index: dict[str, int] = {}
    for i, raw in enumerate(raw_states):
        s = _parse_state(c, raw, f"$.states[{i}]")
        if s.name in index:
            raise c.fail(
                f"$.states[{i}].name",
                f"duplicate state {s.name!r} (also $.states[{index[s.name]}])",
                "unique state names",
            )
        index[s.name] = i
        states.append(s)

    initial = _state_ref(c, d["initial"], "$.initial", index)
    transitions = tuple(
        _parse_transition(c, raw, f"$.transitions[{i}]", index)
        for i, raw in enumerate(c.array(d["transitions"], "$.transitions"))
    )

    for i, t in enumerate(transitions):
        if t.condition.commands is None or t.sources is None:
            continue
        locked = [states[s].name for s in sorted(t.sources) if not states[s].interruptible]
        if locked:
            raise c.fail(
                f"$.transitions[{i}].conditions.command",
                f"never fires from {', '.join(locked)}: that state is not interruptible, "
                "so it ignores commands",
                "no command condition on transitions leaving a locked state",
            )

    graph = AnimGraph(
        name=name,
        states=tuple(states),
        transitions=transitions,
        initial=initial,
        document=document,
        source=c.file,
    )
    _check_reachability(c, graph)
    _check_exits(c, graph)
    return graph


def _check_reachability(c: FieldChecker, graph: AnimGraph) -> None:
    seen = {graph.initial}
    frontier = [graph.initial]
    while frontier:
        s = frontier.pop()
        for t in graph.outgoing(s):
            if t.target not in seen:
                seen.add(t.target)
                frontier.append(t.target)
    for i, state in enumerate(graph.states):
        if i not in seen:
            raise c.fail(
                f"$.states[{i}]",
                f"state {state.name!r} is unreachable from the initial state "
                f"{graph.states[graph.initial].name!r}",
                "a transition that leads to it",
            )


def _check_exits(c: FieldChecker, graph: AnimGraph) -> None:
    for i, s in enumerate(graph.states):
        if s.interruptible:
            continue
        exits = [t for t in graph.outgoing(i) if t.condition.commands is None]
        if not exits:
            raise c.fail(
                f"$.states[{i}]",
                f"locked state {s.name!r} (interruptible: false) has no transition out that "
                "does not depend on a command, so a character entering it would stay forever",
                "a transition without a command condition leaving it",
            )


def load_graph(path: str | Path) -> AnimGraph:
    """Read, validate and compile the animation graph at ``path``."""
    return parse_graph(read_json_document(path, AnimGraphError), file=path)


def default_graph() -> AnimGraph:
    """The default humanoid graph shipped with npc-sdk (``npc_sdk/anim_graph/default_humanoid.json``)."""
    ref = resources.files("npc_sdk.anim_graph").joinpath("default_humanoid.json")
    return parse_graph(json.loads(ref.read_text(encoding="utf-8")), file="default_humanoid.json")
