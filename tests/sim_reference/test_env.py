"""NavEnv: gymnasium's checker, determinism, vector envs, reward on scripted trajectories, errors."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import npc_sdk.sim_reference  # noqa: F401  (registers npc_sdk/Nav-v0)
from npc_sdk.errors import InputError
from npc_sdk.runtime.contract import DEFAULT_ALPHA, GOAL_RADIUS
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.tasks import Task


def make(**kw) -> NavEnv:
    return NavEnv("playground", **kw)


def test_check_env_has_no_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make("npc_sdk/Nav-v0", scene="playground").unwrapped)
    assert [str(w.message) for w in caught] == []


def test_spaces_and_options():
    env = make()
    assert env.action_space == gym.spaces.Discrete(6)
    assert env.observation_space["visual"].shape == (4, 30, 30)
    assert env.observation_space["linear"].shape == (4 * 19,)
    var1 = make(animation_status=False, frame_stack=8)
    obs, _ = var1.reset(seed=0)
    assert obs["visual"].shape == (8, 30, 30) and obs["linear"].shape == (8 * 17,)
    assert make(easy_radius=2.0).sampler.easy_radius == 2.0
    _, info = make().reset(seed=0, options={"difficulty": "hard"})
    assert info["difficulty"] == "hard"
    assert set(info) == {
        "success",
        "distance",
        "path_length",
        "shortest_path",
        "difficulty",
        "decisions",
        "animation_state",
        "obstacles",
    }


def rollout(env, seed, n=120):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(int(rng.integers(6)))
        out.append((obs, r, info["distance"]))
        if term or trunc:
            obs, _ = env.reset()
    return out, env.trajectory


def _same(a, b):
    if isinstance(a, dict):
        return all(np.array_equal(a[k], b[k]) for k in a)
    if isinstance(a, tuple):
        return all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def test_same_seed_same_trajectory_bit_for_bit():
    a, ta = rollout(make(random_obstacles=3), 11)
    b, tb = rollout(make(random_obstacles=3), 11)
    assert ta == tb
    assert all(_same(x, y) for x, y in zip(a, b, strict=True))
    _, tc = rollout(make(random_obstacles=3), 12)
    assert tc != ta


def test_async_vector_env():
    envs = gym.vector.AsyncVectorEnv([lambda: gym.make("npc_sdk/Nav-v0", scene="playground")] * 2)
    try:
        obs, _ = envs.reset(seed=[1, 2])
        assert obs["visual"].shape == (2, 4, 30, 30)
        obs, rewards, _term, _trunc, _infos = envs.step(np.array([0, 2]))
        assert rewards.shape == (2,) and obs["linear"].shape == (2, 76)
    finally:
        envs.close()


def test_reward_on_a_scripted_walk_to_the_goal():
    env = make()
    task = Task("easy", (3.0, 5.0, 0.0), 0.0, (7.0, 5.0, 0.0), 4.0)
    env.reset(seed=0, options={"task": task})
    rewards, infos = [], []
    terminated = False
    while not terminated:
        _, r, terminated, truncated, info = env.step(0)
        rewards.append(r)
        infos.append(info)
        assert not truncated
    # Each full decision walks 6 ticks x 1.4 m/s / 60 = 0.14 m closer: reward 0.14 - alpha.
    assert rewards[0] == pytest.approx(0.14 - DEFAULT_ALPHA, abs=1e-9)
    assert all(r == pytest.approx(0.14 - DEFAULT_ALPHA, abs=1e-9) for r in rewards[:-1])
    # The touch ends the decision early, when the body reaches the goal cylinder: 4 - 0.8 = 3.2 m.
    last = infos[-1]
    assert last["success"] and last["distance"] <= GOAL_RADIUS + env.params.body_radius + 1e-9
    assert sum(rewards) == pytest.approx(4.0 - last["distance"] - len(rewards) * DEFAULT_ALPHA + 100.0)
    assert len(rewards) == math.ceil(3.2 / 0.14)
    assert last["path_length"] == pytest.approx(4.0 - last["distance"])


def test_path_distance_follows_the_walkable_path_and_leaves_the_reward_alone():
    """With path_distance the info carries the graph's cost to the goal; the reward stays Eq. 2."""
    task = Task("easy", (3.0, 5.0, 0.0), 0.0, (7.0, 5.0, 0.0), 4.0)
    plain, shaped = make(), NavEnv("playground", path_distance=True)
    assert "path_distance" not in plain.reset(seed=0, options={"task": task})[1]
    _, info = shaped.reset(seed=0, options={"task": task})
    g = shaped.walk_graph
    cost, _ = g.astar(g.nearest_node(*task.spawn), g.nearest_node(*task.goal))
    assert info["path_distance"] == pytest.approx(cost)
    before, terminated = info["path_distance"], False
    while not terminated:
        _, r, terminated, _, info = shaped.step(0)
        _, r_plain, *_ = plain.step(0)
        assert r == r_plain
        assert info["path_distance"] <= before + 1e-9  # walking straight at the goal: never further
        before = info["path_distance"]
    assert info["success"] and info["path_distance"] == 0.0


def test_moving_away_costs_only_alpha():
    env = make()
    env.reset(seed=0, options={"task": Task("easy", (3.0, 5.0, 0.0), 0.0, (7.0, 5.0, 0.0), 4.0)})
    for _ in range(3):
        _, r, *_ = env.step(1)  # backwards
        assert r == pytest.approx(-DEFAULT_ALPHA)
    _, r, *_ = env.step(0)  # forward again: not beyond the best distance yet
    assert r == pytest.approx(-DEFAULT_ALPHA)


def test_truncation_and_errors():
    env = make(max_decisions=3)
    env.reset(seed=0, options={"task": Task("easy", (3.0, 5.0, 0.0), 0.0, (7.0, 5.0, 0.0), 4.0)})
    with pytest.raises(InputError, match="action 6 is not in Discrete"):
        env.step(6)
    results = [env.step(2) for _ in range(3)]
    assert [r[3] for r in results] == [False, False, True]
    with pytest.raises(InputError, match="step\\(\\) before reset"):
        make().step(0)
    with pytest.raises(InputError, match="unknown reset options: speed"):
        make().reset(seed=0, options={"speed": 2})
    with pytest.raises(InputError, match="difficulty 'medium'"):
        make(difficulty="medium")


def test_render_shows_the_agents_view():
    from npc_sdk.sim_reference.render import PALETTE

    env = make(render_mode="rgb_array")
    env.reset(seed=0, options={"task": Task("easy", (3.0, 5.0, 0.0), 0.0, (6.0, 5.0, 0.0), 3.0)})
    img = env.render()
    assert img.shape == (240, 240, 3) and img.dtype == np.uint8
    # The goal 3 m ahead, 1 m tall, seen from eyes at 1.6 m: below the horizon, in the centre columns.
    goal = (img == PALETTE[8]).all(axis=-1)
    rows, cols = np.nonzero(goal)
    assert rows.size and rows.min() > 120 and abs(cols.mean() - 120) < 8
    assert make().render() is None


def test_docstring_observation_table_matches_the_contract():
    import re

    from npc_sdk.runtime.contract import linear_fields

    section = NavEnv.__doc__.split("## Observation Space", 1)[1].split("## Rewards", 1)[0]
    rows = re.findall(r"^\s*\| (\d+) \| (\w+) ", section, re.M)
    table = [(int(o), name) for o, name in rows if name in {f.name for f in linear_fields()}]
    offset, expected = 0, []
    for f in linear_fields():
        expected.append((offset, f.name))
        offset += f.size
    assert table == expected


def test_time_limit_follows_the_shortest_path():
    env = make()
    env.reset(seed=0, options={"task": Task("easy", (3.0, 5.0, 0.0), 0.0, (6.0, 5.0, 0.0), 3.0)})
    assert env.decision_limit == math.ceil(3 * 3.0 / 0.14 + 50) == 115
    results = [env.step(2) for _ in range(115)]  # turning in place never arrives
    assert [r[3] for r in results].index(True) == 114
    off = make(time_limit_factor=0, max_decisions=77)
    off.reset(seed=0, options={"task": Task("easy", (3.0, 5.0, 0.0), 0.0, (6.0, 5.0, 0.0), 3.0)})
    assert off.decision_limit == 77


def test_the_world_cache_keeps_the_most_recent_worlds_only(monkeypatch):
    """The per-process world cache is keyed by a digest of the scene, not its JSON, and drops the least
    recently used world beyond its size."""
    from npc_sdk.runtime.controller import ControllerParams
    from npc_sdk.sim_reference import env as env_module
    from npc_sdk.sim_reference.scene import load_scene

    monkeypatch.setattr(env_module, "_CACHE_SIZE", 2)
    monkeypatch.setattr(env_module, "_WORLDS", type(env_module._WORLDS)())
    params = ControllerParams()
    scenes = [load_scene(f"rooms:{s}") for s in (1, 2, 3)]
    first = env_module._world(scenes[0], params, cache=True)
    assert env_module._world(scenes[0], params, cache=True) is first  # a hit
    env_module._world(scenes[1], params, cache=True)
    env_module._world(scenes[0], params, cache=True)  # scenes[0] most recent again
    env_module._world(scenes[2], params, cache=True)  # drops scenes[1]
    keys = [k[0] for k in env_module._WORLDS]
    assert len(keys) == 2 and all(len(k) == 64 for k in keys)
    assert keys == [env_module._scene_key(scenes[0]), env_module._scene_key(scenes[2])]
    assert env_module._world(scenes[0], params, cache=True) is first
