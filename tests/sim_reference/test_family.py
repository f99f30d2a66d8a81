"""Training on a family of scenes: generated cities by name, and episodes drawn over several envs."""

from __future__ import annotations

import json

import pytest

from npc_sdk.errors import ConfigError, InputError, SceneError
from npc_sdk.sim_reference.astar_agent import AStarAgent
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.family import SceneFamily
from npc_sdk.sim_reference.generator import city_document, playground_document
from npc_sdk.sim_reference.scene import load_scene, parse_scene


def test_city_seed_names_the_generated_city(tmp_path):
    from npc_sdk.apps.scenes import write_generated_city

    path, _ = write_generated_city(400.0, 35.0, 101, tmp_path / "c.json")
    assert load_scene("city:101").to_json() == load_scene(path).to_json()  # what scene generate writes
    assert load_scene("city:7").to_json() == load_scene("city").to_json()  # the bundled city
    assert load_scene("city:102").name == "city-400x400x35-seed102"
    with pytest.raises(SceneError, match=r"city:x: .*cannot be read"):
        load_scene("city:x")  # not a seed: read as a file name, which does not exist


def _yard(tmp_path) -> str:
    """The playground with another name and one more box: a second scene of the same size."""
    doc = playground_document()
    doc["metadata"]["name"] = "playground-variant"
    box = json.loads(json.dumps(next(o for o in doc["objects"] if o.get("type") == "box")))
    box["id"] = "extra-box"
    for p in box["footprint"]:
        p[0] += 1.5
    doc["objects"].append(box)
    path = tmp_path / "variant.json"
    path.write_text(json.dumps(doc))
    return str(path)


def test_a_family_draws_each_episode_from_its_envs_by_its_seed(tmp_path):
    def family():
        return SceneFamily(
            [NavEnv("playground", difficulty="hard"), NavEnv(_yard(tmp_path), difficulty="hard")]
        )

    a, b = family(), family()
    names_a, names_b = [], []
    for k in range(16):
        obs_a, _ = a.reset(seed=5) if k == 0 else a.reset()
        obs_b, _ = b.reset(seed=5) if k == 0 else b.reset()
        names_a.append(a.scene.name)
        names_b.append(b.scene.name)
        assert (obs_a["visual"] == obs_b["visual"]).all() and a.task == b.task  # seeded: the same
        assert a.walk_graph is a.current.walk_graph and a.task is a.current.task  # the drawn env's
    assert names_a == names_b and set(names_a) == {"playground", "playground-variant"}
    # A* follows across the switches (its graph is the drawn env's at each reset).
    wins = 0
    for _ in range(6):
        a.reset()
        agent = AStarAgent(a)
        agent.reset()
        done = False
        while not done:
            _, _, terminated, truncated, info = a.step(agent.act())
            done = terminated or truncated
        wins += info["success"]
    assert wins >= 5
    with pytest.raises(InputError, match="at least one env"):
        SceneFamily([])
    with pytest.raises(InputError, match="observation or action space differs"):
        SceneFamily([NavEnv("playground"), NavEnv("playground", route=True)])


def test_the_config_trains_on_scenes_and_tests_on_scene(tiny_config, tmp_path):
    from npc_sdk.train.envs import make_env

    config = tiny_config("base", env={"scenes": [_yard(tmp_path)]})
    assert isinstance(make_env(config), SceneFamily) and len(make_env(config).envs) == 2
    assert isinstance(make_env(config, test=True), NavEnv)  # the test phase: scene alone
    for bad, message in (("city", "a list of at most 64 strings"), ([3], r"scenes\[0\]")):
        with pytest.raises(ConfigError, match=message):
            tiny_config("base", env={"scenes": bad})
    from npc_sdk.train.trainer import train

    broken = tiny_config("base", env={"scenes": [str(tmp_path / "missing.json")]})
    with pytest.raises(SceneError, match=r"missing\.json"):
        train(broken, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()  # refused before anything was written


def test_generated_documents_parse_for_any_seed():
    for seed in (0, 1, 12345):
        assert parse_scene(city_document(seed=seed)).name == f"city-400x400x35-seed{seed}"


def test_a_family_gives_its_first_scene_the_share_asked_for(tmp_path):
    envs = [NavEnv("playground", difficulty="hard"), NavEnv(_yard(tmp_path), difficulty="hard")]
    weighted = SceneFamily(envs, first_share=0.8)
    weighted.reset(seed=3)
    first = sum(weighted.reset()[1] is not None and weighted.current is envs[0] for _ in range(60))
    assert 40 <= first <= 58  # about 48 of 60
    even = SceneFamily(envs)
    even.reset(seed=3)
    assert 15 <= sum(even.reset()[1] is not None and even.current is envs[0] for _ in range(60)) <= 45
    with pytest.raises(InputError, match=r"first_share 1\.5"):
        SceneFamily(envs, first_share=1.5)
    with pytest.raises(InputError, match=r"first_share 0\.5"):
        SceneFamily(envs[:1], first_share=0.5)
