"""Validation of animation graph documents: every bad case names the file, the JSON path and the fix."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import pytest

from npc_sdk.anim_graph import AnimGraphError, default_graph, load_graph, parse_graph

SCHEMA = json.loads((Path(__file__).resolve().parents[2] / "spec" / "anim_graph.schema.json").read_text())


def _minimal() -> dict:
    return {
        "format": "npc-sdk/anim-graph",
        "version": 1,
        "name": "tiny",
        "initial": "idle",
        "states": [
            {"name": "idle", "clip": "Idle", "duration": 1.0, "loop": True},
            {"name": "walk", "clip": "Walk", "duration": 1.0, "loop": True},
        ],
        "transitions": [
            {"from": "*", "to": "walk", "conditions": {"command": ["forward"]}},
            {"from": "walk", "to": "idle", "conditions": {"command": ["none"]}},
        ],
    }


def test_default_graph_is_valid_and_matches_schema():
    g = default_graph()
    jsonschema.validate(g.document, SCHEMA)
    names = [s.name for s in g.states]
    for required in (
        "idle",
        "walk",
        "walk_back",
        "turn_left",
        "turn_right",
        "jump_takeoff",
        "jump_air",
        "fall",
        "land",
        "jump_forward_takeoff",
        "jump_forward_air",
        "jump_forward_land",
    ):
        assert required in names
    takeoff = g.states[g.state_index("jump_takeoff")]
    assert not takeoff.interruptible
    assert takeoff.locomotion == 0.0
    assert [(e.name, e.time) for e in takeoff.events] == [("jump_impulse", 0.8)]


def test_minimal_document_compiles(tmp_path):
    f = tmp_path / "tiny.json"
    f.write_text(json.dumps(_minimal()))
    g = load_graph(f)
    assert g.source == str(f)
    assert g.initial == 0
    assert [t.target for t in g.outgoing(0)] == [1]
    assert [t.target for t in g.outgoing(1)] == [0]
    jsonschema.validate(_minimal(), SCHEMA)


@pytest.mark.parametrize(
    ("mutate", "path", "fragment"),
    [
        (lambda d: d.update(colour="red"), "$.colour", "unknown key"),
        (lambda d: d["states"][1].update(speed=2), "$.states[1].speed", "unknown key"),
        (
            lambda d: d["transitions"][0]["conditions"].update(running=True),
            "$.transitions[0].conditions.running",
            "unknown key",
        ),
        (
            lambda d: d["states"][0].update(events=[{"name": "x", "time": 0.5, "w": 1}]),
            "$.states[0].events[0].w",
            "unknown key",
        ),
        (lambda d: d.pop("states"), "$.states", "is missing"),
        (lambda d: d.update(states=[]), "$.states", "is empty"),
        (lambda d: d["states"][1].pop("clip"), "$.states[1].clip", "is missing"),
        (
            lambda d: d["states"].append({"name": "walk", "clip": "W2", "duration": 1}),
            "$.states[2].name",
            "duplicate state 'walk'",
        ),
        (
            lambda d: d["transitions"].append({"from": "walk", "to": "run"}),
            "$.transitions[2].to",
            "unknown state 'run'",
        ),
        (
            lambda d: d["transitions"].append({"from": ["walk", "swim"], "to": "idle"}),
            "$.transitions[2].from[1]",
            "unknown state 'swim'",
        ),
        (lambda d: d.update(initial="sleep"), "$.initial", "unknown state 'sleep'"),
        (
            lambda d: d["states"].append({"name": "orphan", "clip": "O", "duration": 1}),
            "$.states[2]",
            "unreachable",
        ),
        (lambda d: d["states"][1].update(duration=-0.5), "$.states[1].duration", "is -0.5"),
        (lambda d: d["states"][1].update(duration=0), "$.states[1].duration", "is 0"),
        (lambda d: d["states"][1].update(duration=math.nan), "$.states[1].duration", "is nan"),
        (lambda d: d["states"][1].update(duration=math.inf), "$.states[1].duration", "is inf"),
        (lambda d: d["states"][1].update(duration="1s"), "$.states[1].duration", "is the string '1s'"),
        (
            lambda d: d["states"][1].update(events=[{"name": "step", "time": 1.5}]),
            "$.states[1].events[0].time",
            "is 1.5",
        ),
        (
            lambda d: d["states"][1].update(events=[{"name": "step", "time": -0.1}]),
            "$.states[1].events[0].time",
            "is -0.1",
        ),
        (
            lambda d: d["states"][1].update(
                duration=1e-12, loop=True, events=[{"name": "step", "time": 0.5}]
            ),
            "$.states[1].duration",
            "is 1e-12 s for a state with events",
        ),
        (lambda d: d["states"][1].update(loop="yes"), "$.states[1].loop", "is the string 'yes'"),
        (lambda d: d["states"][1].update(locomotion=3), "$.states[1].locomotion", "is 3"),
        (lambda d: d["transitions"][0].update(blend=-1), "$.transitions[0].blend", "is -1"),
        (
            lambda d: d["transitions"][0]["conditions"].update(command=["fly"]),
            "$.transitions[0].conditions.command[0]",
            "unknown command 'fly'",
        ),
        (
            lambda d: d["transitions"][0]["conditions"].update(command=["forward", "forward"]),
            "$.transitions[0].conditions.command[1]",
            "listed twice",
        ),
        (
            lambda d: d["transitions"][0]["conditions"].update(vz_sign="up"),
            "$.transitions[0].conditions.vz_sign",
            "is the string 'up'",
        ),
        (
            lambda d: d["transitions"][0]["conditions"].update(min_time=math.nan),
            "$.transitions[0].conditions.min_time",
            "is nan",
        ),
        (lambda d: d["transitions"][0].update(to="*"), "$.transitions[0].to", '"*" is only allowed'),
        (
            lambda d: d["transitions"].append({"from": "walk", "to": "walk"}),
            "$.transitions[2].to",
            "to itself",
        ),
        (lambda d: d.update(format="other"), "$.format", "is the string 'other'"),
        (lambda d: d.update(version=2), "$.version", "is the number 2"),
        (lambda d: d.update(version=True), "$.version", "is a boolean"),
        (
            lambda d: d["transitions"][0]["conditions"].update(command=[["forward"]]),
            "$.transitions[0].conditions.command[0]",
            "unknown command ['forward']",
        ),
        (
            lambda d: d["transitions"][0]["conditions"].update(vz_sign=["up"]),
            "$.transitions[0].conditions.vz_sign",
            "is an array",
        ),
    ],
)
def test_bad_documents_name_the_field(document_error, mutate, path, fragment):
    doc = _minimal()
    mutate(doc)
    err = document_error(doc, load_graph, parse_graph, AnimGraphError)
    assert str(err.file) in str(err)
    assert err.path == path, str(err)
    assert fragment in str(err), str(err)


def test_locked_state_needs_an_exit(document_error):
    doc = _minimal()
    doc["states"].append({"name": "stuck", "clip": "S", "duration": 0.5, "interruptible": False})
    doc["transitions"].append({"from": "*", "to": "stuck", "conditions": {"command": ["jump"]}})
    err = document_error(doc, load_graph, parse_graph, AnimGraphError)
    assert err.path == "$.states[2]"
    assert "no transition out" in str(err)
    doc["transitions"].append({"from": "stuck", "to": "idle", "conditions": {"finished": True}})
    assert len(parse_graph(doc).states) == 3


def test_command_transition_from_locked_state_is_rejected(document_error):
    doc = _minimal()
    doc["states"].append({"name": "stuck", "clip": "S", "duration": 0.5, "interruptible": False})
    doc["transitions"] += [
        {"from": "*", "to": "stuck", "conditions": {"command": ["jump"]}},
        {"from": "stuck", "to": "walk", "conditions": {"command": ["forward"]}},
        {"from": "stuck", "to": "idle", "conditions": {"finished": True}},
    ]
    err = document_error(doc, load_graph, parse_graph, AnimGraphError)
    assert err.path == "$.transitions[3].conditions.command"
    assert "not interruptible" in str(err)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(AnimGraphError, match="cannot be read"):
        load_graph(tmp_path / "missing.json")
    f = tmp_path / "broken.json"
    f.write_text('{"format": "npc-sdk/anim-graph",')
    with pytest.raises(AnimGraphError, match=r"not valid JSON: .* line 1"):
        load_graph(f)
    f.write_text("[1, 2]")
    with pytest.raises(AnimGraphError, match=r"\$: is an array \(expected an object\)"):
        load_graph(f)


def test_schema_rejects_what_the_validator_rejects(tmp_path):
    """The JSON Schema and the validator agree on structural errors (semantic ones are validator-only)."""
    structural = [
        lambda d: d.update(colour="red"),
        lambda d: d["states"][1].update(duration=-0.5),
        lambda d: d["states"][1].update(events=[{"name": "step", "time": 1.5}]),
        lambda d: d["transitions"][0]["conditions"].update(command=["fly"]),
        lambda d: d["transitions"][0]["conditions"].update(vz_sign="up"),
        lambda d: d["states"][1].pop("clip"),
        lambda d: d["transitions"][0].update(to="*"),
    ]
    for mutate in structural:
        doc = _minimal()
        mutate(doc)
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(doc, SCHEMA)
        with pytest.raises(AnimGraphError):
            parse_graph(doc)
