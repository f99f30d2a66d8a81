"""bench/levels: the hand-authored suite is valid, documented, never trained on, and playable."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from npc_sdk.sim_reference.astar_agent import AStarAgent
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.navgraph import check_scene_runs
from npc_sdk.sim_reference.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]
LEVELS = sorted((ROOT / "bench" / "levels").glob("*.json"))


def test_the_suite_holds_five_levels_each_with_its_picture_and_row():
    assert len(LEVELS) >= 5
    readme = (ROOT / "bench" / "levels" / "README.md").read_text(encoding="utf-8")
    for path in LEVELS:
        assert f"[`{path.name}`]({path.name})" in readme, path.name
        assert (ROOT / "docs" / "levels" / f"{path.stem}.png").stat().st_size > 10_000, path.stem
        doc = json.loads(path.read_text(encoding="utf-8"))
        assert "seed" not in doc["metadata"] and doc["description"].count("by hand")  # not generated


@pytest.mark.parametrize("path", LEVELS, ids=lambda p: p.stem)
def test_each_level_validates_and_a_star_reaches_its_goals_past_choke_props(path):
    scene = load_scene(path)
    open_cells, nodes = check_scene_runs(scene)
    assert open_cells > 100 and nodes > 5000
    env = NavEnv(scene, difficulty="hard", route=True, route_props=3, prop_layout="mixed", cache=False)
    wins = 0
    for k in range(6):
        env.reset(seed=k, options={"difficulty": "hard" if k % 2 else "upper"})
        wins += AStarAgent(env).play()["success"]
    assert wins == 6


def test_no_training_config_names_a_hand_authored_level():
    """The suite measures levels a policy has not seen: no preset, no shipped config trains on it."""
    from npc_sdk.train.config import PRESETS

    texts = [json.dumps(p.to_dict()) for p in PRESETS.values()]
    texts += [p.read_text(encoding="utf-8") for p in (ROOT / "npc_sdk" / "policies").glob("*.json")]
    for text in texts:
        assert "bench/levels" not in text and not any(p.stem + ".json" in text for p in LEVELS)
