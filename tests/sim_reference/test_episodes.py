"""The one episode loop: every agent plays through ``play_episode``, the same seed the same episode."""

from __future__ import annotations

import numpy as np

from npc_sdk.sim_reference.astar_agent import AStarAgent
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.episodes import POLICIES, FunctionAgent, play_episode, record_episode


def test_play_episode_plays_an_agent_to_the_end_and_repeats_on_its_seed():
    env = NavEnv("playground", difficulty="easy", cache=False)
    agent = FunctionAgent(POLICIES["random"]())
    a = play_episode(env, agent, 11, "easy")
    walk_a = [tuple(p) for p in env.trajectory]
    b = play_episode(env, agent, 11, "easy")
    assert [tuple(p) for p in env.trajectory] == walk_a  # the agent's generator is seeded per episode
    assert a.decisions == b.decisions == a.info["decisions"] == len(walk_a) - 1  # the start, then each
    assert a.rewards == b.rewards and all(np.isfinite(a.rewards))
    assert a.success == bool(a.info["success"])
    c = play_episode(env, agent, 12, "easy")
    assert [tuple(p) for p in env.trajectory] != walk_a
    assert c.decisions == c.info["decisions"]


def test_the_astar_follower_is_an_agent_and_reaches_what_it_plans_for():
    env = NavEnv("playground", difficulty="easy", cache=False)
    follower = AStarAgent(env)
    wins = sum(play_episode(env, follower, seed, "easy").success for seed in range(5))
    assert wins == 5


def test_a_recorded_episode_is_the_played_one():
    env = NavEnv("playground", difficulty="easy", cache=False)
    rec = record_episode(env, POLICIES["greedy"](), 3, "easy")
    episode = play_episode(env, FunctionAgent(POLICIES["greedy"]()), 3, "easy")
    assert rec["decisions"] == episode.decisions and rec["success"] == episode.success
    assert len(rec["points"]) == len(env.trajectory)
