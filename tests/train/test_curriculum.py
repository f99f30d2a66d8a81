"""The curriculum: its thresholds and budget, and the hard stage's easy review episodes."""

from __future__ import annotations

import pytest

from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.train.a3c import Worker, make_optimizer
from npc_sdk.train.config import CurriculumConfig, load_config
from npc_sdk.train.curriculum import Curriculum
from npc_sdk.train.envs import model_spec
from npc_sdk.train.models import NavNet


def test_curriculum_thresholds_and_budget():
    from npc_sdk.train.config import CurriculumConfig

    c = Curriculum(CurriculumConfig(window=4, max_episodes=20))
    assert [c.record("easy", bool(s)) for s in (1, 0, 1, 0)] == [None, None, None, "hard"]
    assert c.stage == "hard" and c.stage_started["hard"] == 4  # 50 % over a full window of 4
    assert c.record("easy", True) is None and len(c.recent) == 0  # a late easy episode: budget only
    for _ in range(3):
        assert c.record("hard", True) is None
    assert c.record("hard", True) == "done" and c.done
    assert c.success_rate == 1.0  # the final success stays readable
    d = Curriculum(CurriculumConfig(window=4, max_episodes=6))
    for _ in range(6):
        d.record("easy", False)
    assert d.stage == "done" and d.episodes == 6
    e = Curriculum(CurriculumConfig(window=4, max_episodes=20))
    e.load_state_dict(c.state_dict())
    assert e.state_dict() == c.state_dict()


@pytest.mark.parametrize("review", [0.0, 0.5])
def test_hard_stage_mixes_in_easy_review_episodes(review):
    config = load_config(
        None, "base", {"env": {"scene": "playground"}, "curriculum": {"easy_review": review}}
    )
    shared = NavNet(model_spec(config))
    env = NavEnv("playground", max_decisions=5, time_limit_factor=0)
    worker = Worker(
        env, shared, make_optimizer("adam", shared, 1e-4), config, seed=4, difficulty=lambda: "hard"
    )
    played = []
    while len(played) < 40:
        played += [e["difficulty"] for e in worker.step()[0]]
    easy = played.count("easy") / len(played)
    if review == 0.0:
        assert easy == 0.0
    else:
        assert 0.3 < easy < 0.7
    # The easy stage never draws hard episodes.
    worker.difficulty = lambda: "easy"
    assert {worker._next_difficulty("easy") for _ in range(50)} == {"easy"}


def test_hard_stage_mixes_in_upper_starts_and_the_curriculum_counts_only_hard():
    config = load_config(
        None,
        "base",
        {"env": {"scene": "playground"}, "curriculum": {"easy_review": 0.2, "upper_share": 0.3}},
    )
    shared = NavNet(model_spec(config))
    env = NavEnv("playground", max_decisions=5, time_limit_factor=0)
    worker = Worker(
        env, shared, make_optimizer("adam", shared, 1e-4), config, seed=4, difficulty=lambda: "hard"
    )
    drawn = [worker._next_difficulty("hard") for _ in range(400)]
    share = {d: drawn.count(d) / len(drawn) for d in ("easy", "upper", "hard")}
    assert 0.12 < share["easy"] < 0.28 and 0.22 < share["upper"] < 0.38 and 0.4 < share["hard"] < 0.6
    played = []
    while len(played) < 12:
        played += worker.step()[0]
    assert {e["difficulty"] for e in played} <= {"easy", "upper", "hard"}
    c = Curriculum(CurriculumConfig(window=4, max_episodes=100))
    c._enter("hard")
    for _ in range(10):
        c.record("upper", True)  # counts towards the budget, not the hard moving average
    assert c.episodes == 10 and len(c.recent) == 0 and c.stage == "hard"
