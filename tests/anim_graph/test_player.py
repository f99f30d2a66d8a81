"""AnimPlayer: transitions in document order, event timing, blends, locked states."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from npc_sdk.anim_graph import AnimGraphError, AnimPlayer, default_graph, parse_graph

TICK = 1 / 60


def _doc(states, transitions, initial="a"):
    return {
        "format": "npc-sdk/anim-graph",
        "version": 1,
        "name": "t",
        "initial": initial,
        "states": states,
        "transitions": transitions,
    }


def test_jump_sequence_of_the_default_graph():
    p = AnimPlayer(default_graph())
    assert p.state_name == "idle"
    p.update(4, True, 0.0, TICK)
    assert p.state_name == "jump_takeoff"
    assert not p.interruptible
    fired_at = []
    for i in range(1, 30):
        if "jump_impulse" in p.update(4, True, 0.0, TICK):
            fired_at.append(i)
    # 0.8 * 0.25 s = 0.2 s = the 12th tick of the state (ticks 0..11 cover 0.2 s).
    assert fired_at == [11]
    p.update(4, False, 3.0, TICK)
    assert p.state_name == "jump_air"
    p.update(0, False, 1.0, TICK)
    assert p.state_name == "jump_air", "a command must not interrupt the flight"
    p.update(0, False, -0.5, TICK)
    assert p.state_name == "fall"
    p.update(0, True, 0.0, TICK)
    assert p.state_name == "land"
    assert p.events == ("land",)
    for _ in range(10):
        p.update(0, True, 0.0, TICK)
    assert p.state_name == "land" and not p.finished  # 11 ticks of a 0.2 s clip
    p.update(0, True, 0.0, TICK)
    assert p.state_name == "land" and p.finished  # 12 ticks = 0.2 s
    p.update(0, True, 0.0, TICK)
    assert p.state_name == "idle"
    p.update(0, True, 0.0, TICK)
    assert p.state_name == "walk"


def test_transitions_are_tried_in_document_order():
    doc = _doc(
        [
            {"name": "a", "clip": "A", "duration": 1, "loop": True},
            {"name": "b", "clip": "B", "duration": 1, "loop": True},
            {"name": "c", "clip": "C", "duration": 1, "loop": True},
        ],
        [
            {"from": "a", "to": "c", "conditions": {"grounded": True}},
            {"from": "*", "to": "b", "conditions": {"grounded": True}},
            {"from": ["b", "c"], "to": "a", "conditions": {"grounded": False}},
        ],
    )
    p = AnimPlayer(parse_graph(doc))
    p.update(None, True, 0.0, 0.01)
    assert p.state_name == "c"  # the first listed transition wins over "*"
    p.update(None, True, 0.0, 0.01)
    assert p.state_name == "b"  # "*" fires from c, never to c itself
    p.update(None, False, 0.0, 0.01)
    assert p.state_name == "a"


def test_conditions_vz_sign_min_time_finished():
    doc = _doc(
        [
            {"name": "a", "clip": "A", "duration": 0.5},
            {"name": "b", "clip": "B", "duration": 1, "loop": True},
            {"name": "c", "clip": "C", "duration": 1, "loop": True},
        ],
        [
            {"from": "a", "to": "b", "conditions": {"finished": True}},
            {"from": "b", "to": "c", "conditions": {"vz_sign": "negative", "min_time": 0.25}},
            {"from": "c", "to": "a", "conditions": {"vz_sign": "zero"}},
        ],
    )
    p = AnimPlayer(parse_graph(doc))
    for _ in range(5):
        p.update(None, True, 0.0, 0.1)
    assert p.state_name == "a" and p.finished and p.normalized_time == 1.0
    p.update(None, True, 0.0, 0.1)
    assert p.state_name == "b"
    p.update(None, True, -1.0, 0.1)
    p.update(None, True, -1.0, 0.1)
    assert p.state_name == "b"  # 0.2 s < min_time
    p.update(None, True, 0.0005, 0.1)  # |vz| <= 1e-3 is zero, not negative
    assert p.state_name == "b"
    p.update(None, True, -1.0, 0.1)
    assert p.state_name == "c"
    p.update(None, True, 0.0, 0.1)
    assert p.state_name == "a"


def test_looping_events_fire_once_per_cycle_and_on_entry():
    doc = _doc(
        [
            {
                "name": "a",
                "clip": "A",
                "duration": 1.0,
                "loop": True,
                "events": [{"name": "zero", "time": 0.0}, {"name": "half", "time": 0.5}],
            }
        ],
        [],
    )
    p = AnimPlayer(parse_graph(doc))
    fired = []
    for _ in range(240):  # 2.4 s: cycles start at 0, 1, 2; halves at 0.5, 1.5
        fired += p.update(None, True, 0.0, 0.01)
    assert fired == ["zero", "half", "zero", "half", "zero"]
    assert math.isclose(p.normalized_time, 0.4, abs_tol=1e-9)
    # One big step across several cycles fires every occurrence, in time order.
    p.reset()
    assert p.update(None, True, 0.0, 2.2) == ("zero", "half", "zero", "half", "zero")


def test_blend_weight_and_previous_clip():
    g = default_graph()
    p = AnimPlayer(g)
    p.update(0, True, 0.0, TICK)  # idle -> walk, blend 0.15 s
    f = p.frame()
    assert f.state_name == "walk" and f.previous_clip == "Idle"
    assert math.isclose(f.blend_weight, TICK / 0.15)
    for _ in range(9):
        p.update(0, True, 0.0, TICK)
    f = p.frame()
    assert f.blend_weight == 1.0 and f.previous_clip is None


def test_reset_by_name_and_bad_id():
    p = AnimPlayer()
    p.reset("fall")
    assert p.state_name == "fall"
    with pytest.raises(IndexError):
        p.reset(99)
    with pytest.raises(KeyError):
        p.reset("swim")


# ---------------------------------------------------------------------------------------------------
# Property: every document the validator accepts plays without raising.
# ---------------------------------------------------------------------------------------------------

COMMANDS = ["none", "forward", "backward", "turn_left", "turn_right", "jump", "jump_forward"]


@st.composite
def documents(draw):
    n = draw(st.integers(1, 6))
    names = [f"s{i}" for i in range(n)]
    states = []
    for name in names:
        s = {"name": name, "clip": name.upper(), "duration": draw(st.floats(0.01, 3.0))}
        if draw(st.booleans()):
            s["loop"] = draw(st.booleans())
        if draw(st.booleans()):
            s["interruptible"] = draw(st.booleans())
        if draw(st.booleans()):
            s["locomotion"] = draw(st.floats(0.0, 2.0))
        s["events"] = [
            {"name": draw(st.sampled_from(["jump_impulse", "step", "land"])), "time": draw(st.floats(0, 1))}
            for _ in range(draw(st.integers(0, 3)))
        ]
        states.append(s)
    transitions = []
    for _ in range(draw(st.integers(0, 10))):
        t = {
            "from": draw(
                st.one_of(
                    st.just("*"),
                    st.sampled_from(names),
                    st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True),
                )
            ),
            "to": draw(st.sampled_from(names)),
        }
        cond = {}
        if draw(st.booleans()):
            cond["command"] = draw(st.lists(st.sampled_from(COMMANDS), min_size=1, max_size=3, unique=True))
        if draw(st.booleans()):
            cond["grounded"] = draw(st.booleans())
        if draw(st.booleans()):
            cond["vz_sign"] = draw(st.sampled_from(["negative", "zero", "positive"]))
        if draw(st.booleans()):
            cond["min_time"] = draw(st.floats(0, 2))
        if draw(st.booleans()):
            cond["finished"] = draw(st.booleans())
        t["conditions"] = cond
        if draw(st.booleans()):
            t["blend"] = draw(st.floats(0, 0.5))
        if t["from"] == t["to"] or t["from"] == [t["to"]]:
            t["from"] = "*"
        if "command" in cond and t["from"] != "*":
            t["from"] = "*"  # a command condition on an explicit locked source is rejected
        transitions.append(t)
    # Keep most generated documents valid: make every state reachable, and give locked states an exit.
    for i, name in enumerate(names):
        if draw(st.booleans()):
            transitions.append({"from": "*", "to": name, "conditions": {"min_time": draw(st.floats(0, 1))}})
        if i and draw(st.booleans()):
            transitions.append({"from": names[i - 1], "to": name, "conditions": {"finished": True}})
        if n > 1 and states[i].get("interruptible") is False:
            transitions.append({"from": name, "to": names[(i + 1) % n], "conditions": {"finished": True}})
    return _doc(states, transitions, initial=draw(st.sampled_from(names)))


@given(
    doc=documents(),
    inputs=st.lists(
        st.tuples(st.integers(-1, 5) | st.none(), st.booleans(), st.floats(-20, 20), st.floats(1e-4, 0.1)),
        min_size=1,
        max_size=200,
    ),
)
def test_every_accepted_document_plays(doc, inputs):
    try:
        graph = parse_graph(doc)
    except AnimGraphError:
        assume(False)
        return
    p = AnimPlayer(graph)
    for command, grounded, vz, dt in inputs:
        events = p.update(command, grounded, vz, dt)
        assert all(isinstance(e, str) for e in events)
        f = p.frame()
        assert 0.0 <= f.normalized_time <= 1.0
        assert 0.0 <= f.blend_weight <= 1.0
        assert 0 <= f.state < len(graph.states)
