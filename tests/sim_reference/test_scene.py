"""Scene documents: the bundled scenes load, and every bad case names the file and JSON path."""

from __future__ import annotations

import copy
import json
import math

import pytest

from npc_sdk.errors import SceneError
from npc_sdk.sim_reference.generator import city_document, playground_document
from npc_sdk.sim_reference.scene import bundled_scene_path, load_scene, parse_scene


def test_bundled_scenes_load_and_match_their_generators():
    city = load_scene("city")
    assert (city.width, city.depth, city.height) == (400.0, 400.0, 35.0)
    assert city.seed == 7
    assert len(city.solids) > 100
    assert json.loads(bundled_scene_path("city").read_text()) == city_document(400, 35, 7)
    play = load_scene("playground")
    assert play.name == "playground" and len(play.spawns) == 2
    assert json.loads(bundled_scene_path("playground").read_text()) == playground_document()


def test_city_has_every_feature():
    doc = city_document(400, 35, 7)
    types = [o["type"] for o in doc["objects"]]
    assert {"building", "slab", "stairs", "ramp", "wall", "box"} <= set(types)
    heights = [o["height"] for o in doc["objects"] if o["type"] == "building"]
    assert max(heights) <= 35 and max(heights) >= 20  # towers
    access = [a for o in doc["objects"] for a in o.get("access", [])]
    risers = {round(o["top"] / o["steps"], 2) for o in doc["objects"] if o["type"] == "stairs"}
    risers |= {round(3.0 / a["steps"], 2) for a in access if a["type"] == "stairs"}  # approximate
    assert any(a["type"] == "ramp" for a in access) and any(a["type"] == "stairs" for a in access)
    walkways = [o for o in doc["objects"] if o["type"] == "slab" and o["top"] >= 4]
    assert walkways, "elevated walkways over streets"


def test_generator_is_seeded():
    assert city_document(200, 30, 3) == city_document(200, 30, 3)
    assert city_document(200, 30, 3) != city_document(200, 30, 4)
    s = parse_scene(city_document(200, 30, 3))
    assert s.width == 200 and s.height == 30


def _bad(doc, document_error):
    return document_error(doc, load_scene, parse_scene, SceneError)


@pytest.mark.parametrize(
    ("mutate", "path", "fragment"),
    [
        (lambda d: d.update(weather="rain"), "$.weather", "unknown key"),
        (lambda d: d["metadata"].update(author="x"), "$.metadata.author", "unknown key"),
        (lambda d: d["objects"][0].update(colour="red"), "$.objects[0].colour", "unknown key"),
        (
            lambda d: d["objects"][0].update(footprint=[[10, 2], [10.3, 2], [10.3, 2]]),
            "$.objects[0].footprint[2]",
            "repeats the previous point",
        ),
        (
            lambda d: d["objects"][0].update(footprint=[[10, 2], [11, 2], [12, 2]]),
            "$.objects[0].footprint",
            "degenerate",
        ),
        (
            lambda d: d["objects"][0].update(footprint=[[10, 2], [11, 2]]),
            "$.objects[0].footprint",
            "fewer than 3 points",
        ),
        (
            lambda d: d["objects"][0].update(footprint=[[0, 0], [2, 2], [2, 0], [0, 2]]),
            "$.objects[0].footprint",
            "self-intersecting",
        ),
        (lambda d: d["objects"][0].update(bottom=2.0, top=1.0), "$.objects[0].top", "not above the bottom"),
        (lambda d: d["objects"][3].update(top=0.0), "$.objects[3].top", "not above the bottom"),
        (lambda d: d["objects"][0].update(top=math.nan), "$.objects[0].top", "is nan"),
        (
            lambda d: d["objects"][0]["footprint"][0].__setitem__(0, math.inf),
            "$.objects[0].footprint[0][0]",
            "is inf",
        ),
        (
            lambda d: d["objects"][0]["footprint"][1].__setitem__(0, 45.0),
            "$.objects[0].footprint[1][0]",
            "is 45",
        ),
        (lambda d: d["objects"][0].update(top=12.0), "$.objects[0].top", "is 12"),
        (lambda d: d["objects"][3].update(max=[19, 5]), "$.objects[3].max", "not above and right of min"),
        (lambda d: d["objects"][3].update(up="north"), "$.objects[3].up", "is the string 'north'"),
        (lambda d: d["objects"][5].update(steps=0), "$.objects[5].steps", "is the number 0"),
        (lambda d: d["objects"][4].update(thickness=3.0), "$.objects[4].thickness", "is 3"),
        (lambda d: d["objects"][0].update(type="tree"), "$.objects[0].type", "is the string 'tree'"),
        (lambda d: d["objects"][0].update(code="goal"), "$.objects[0].code", "is the string 'goal'"),
        (
            lambda d: d["objects"][8]["access"][0].update(offset=7.0),
            "$.objects[8].access[0].offset",
            "runs past the side",
        ),
        (
            lambda d: d["objects"][8]["access"][0].update(length=40.0),
            "$.objects[8].access[0]",
            "reaches outside the scene",
        ),
        (lambda d: d["ground"].update(z=1.0), "$.ground.z", "is 1.0"),
        (lambda d: d["metadata"].update(size=[40]), "$.metadata.size", "is an array"),
        (lambda d: d.update(spawns=[]), "$.spawns", "is an array"),
        (lambda d: d["spawns"][0].update(max=[50, 8]), "$.spawns[0].max[0]", "is 50"),
        (lambda d: d.update(format="other"), "$.format", "is the string 'other'"),
        # Hardening, round 3: what a TypeError reached the user with, and what was accepted silently.
        (lambda d: d["objects"][0].update(code=["wall"]), "$.objects[0].code", "is an array"),
        (lambda d: d["objects"][3].update(up=["+x"]), "$.objects[3].up", "is an array"),
        (
            lambda d: d["objects"][8]["access"][0].update(side={"x": 1}),
            "$.objects[8].access[0].side",
            "is an object",
        ),
        (lambda d: d["objects"][0].update(id=""), "$.objects[0].id", "is an empty string"),
        (lambda d: d["metadata"].update(name="a\ud800"), "$.metadata.name", "holds a lone surrogate"),
    ],
)
def test_bad_scenes(document_error, mutate, path, fragment):
    doc = copy.deepcopy(playground_document())
    mutate(doc)
    err = _bad(doc, document_error)
    assert err.path == path, str(err)
    assert fragment in str(err), str(err)


def test_unreadable_and_unknown(tmp_path):
    with pytest.raises(SceneError, match="cannot be read"):
        load_scene(tmp_path / "nope.json")
    f = tmp_path / "x.json"
    f.write_text("{")
    with pytest.raises(SceneError, match="not valid JSON"):
        load_scene(f)
    with pytest.raises(SceneError, match="no bundled scene 'moon'"):
        bundled_scene_path("moon")


def test_schema_accepts_the_bundled_scenes_and_the_spec_example():
    import re
    from pathlib import Path

    import jsonschema

    spec = Path(__file__).resolve().parents[2] / "spec"
    schema = json.loads((spec / "scene.schema.json").read_text())
    for name in ("city", "playground"):
        jsonschema.validate(json.loads(bundled_scene_path(name).read_text()), schema)
    example = re.search(r"```json\n(.*?)```", (spec / "scene.md").read_text(), re.S).group(1)
    doc = json.loads(example)
    jsonschema.validate(doc, schema)
    scene = parse_scene(doc)
    assert [s.kind for s in scene.solids] == ["prism", "prism", "stairs", "prism"]
    bad = copy.deepcopy(doc)
    bad["objects"][0]["colour"] = "red"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)
