"""The A3C pieces in numbers: the loss and returns, the shared optimizer, the rollout, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.tasks import Task
from npc_sdk.train.a3c import Rollout, SharedAdam, Worker, a3c_loss, make_optimizer
from npc_sdk.train.config import load_config
from npc_sdk.train.envs import model_spec
from npc_sdk.train.models import ModelSpec, NavNet


def test_nstep_returns_by_hand():
    # Three steps, no done, bootstrap V(s3) = 2: returns 1 + .9(0 + .9(1 + .9 * 2)) etc. with values 0.
    logits = torch.zeros(3, 6, requires_grad=True)
    values = torch.zeros(3, requires_grad=True)
    rewards = torch.tensor([1.0, 0.0, 1.0])
    dones = torch.tensor([False, False, False])
    boot = torch.tensor([0.0, 0.0, 2.0])
    loss, stats = a3c_loss(logits, values, torch.tensor([0, 1, 2]), rewards, dones, boot, 0.9, 1.0, 0.0, 1.0)
    r2 = 1.0 + 0.9 * 2.0
    r1 = 0.0 + 0.9 * r2
    r0 = 1.0 + 0.9 * r1
    assert stats["value_loss"] == pytest.approx(0.5 * (r0**2 + r1**2 + r2**2) / 3)
    assert stats["entropy"] == pytest.approx(np.log(6))
    # A terminal step cuts the return: after done the bootstrap is 0.
    loss, stats = a3c_loss(
        logits,
        values,
        torch.tensor([0, 1, 2]),
        rewards,
        torch.tensor([False, True, False]),
        torch.tensor([0.0, 0.0, 2.0]),
        0.9,
        1.0,
        0.0,
        1.0,
    )
    assert stats["value_loss"] == pytest.approx(0.5 * (1.0**2 + 0.0**2 + 2.8**2) / 3)  # R0 = 1 + .9 * R1 = 1
    loss.backward()
    assert torch.isfinite(logits.grad).all()


def test_shared_adam_state_is_shared():
    model = NavNet(ModelSpec(4, 19))
    model.share_memory()
    opt = make_optimizer("adam", model, 1e-3)
    assert isinstance(opt, SharedAdam)
    for group in opt.param_groups:
        for p in group["params"]:
            assert all(v.is_shared() for v in opt.state[p].values())
    rms = make_optimizer("rmsprop", model, 1e-3)
    assert all(v.is_shared() for g in rms.param_groups for p in g["params"] for v in rms.state[p].values())


TASK = Task("easy", (3.0, 5.0, 0.0), 0.0, (7.0, 5.0, 0.0), 4.0)


class StraightAhead(NavEnv):
    """The trivial task: the goal 4 m straight ahead; 30 decisions to reach it (23 must be forward)."""

    def reset(self, *, seed=None, options=None):
        return super().reset(seed=seed, options={"task": TASK})


@pytest.mark.parametrize(("preset", "budget"), [("base", 260), ("var2", 220)])
def test_learns_a_goal_straight_ahead_above_chance(preset, budget):
    """Both cores learn the trivial task: the LSTM presets' failure on the city (docs/results.md) is
    not a broken recurrent path."""
    torch.set_num_threads(1)
    config = load_config(None, preset, {"env": {"scene": "playground"}, "a3c": {"lr": 3e-4}})
    torch.manual_seed(0)
    shared = NavNet(model_spec(config))
    worker = Worker(
        StraightAhead("playground", max_decisions=30, frame_stack=config.env.frame_stack),
        shared,
        make_optimizer("adam", shared, 3e-4),
        config,
        seed=0,
        difficulty=lambda: "easy",
    )
    episodes = []
    losses = []
    while len(episodes) < budget:
        finished, stats, _ = worker.step()
        episodes += finished
        losses.append(stats["loss"])
    assert all(np.isfinite(losses))
    success = [e["success"] for e in episodes]
    first, last = np.mean(success[:40]), np.mean(success[-40:])
    # The near-uniform initial policy (chance) reaches the goal in about 1 of 4 episodes.
    assert first < 0.5
    assert last >= 0.8, f"success went from {first:.2f} to {last:.2f} in {len(episodes)} episodes"


def test_path_shaping_is_potential_based():
    """w * (d_t - gamma * d_t+1), 0 at the goal: over an episode it sums to w * (d_0 - gamma^T d_T)
    discounted, so the best policy is unchanged (Ng et al. 1999); off without path distances."""
    config = load_config(None, "base", {"env": {"scene": "playground"}, "a3c": {"path_shaping": 0.5}})
    shared = NavNet(model_spec(config))
    env = NavEnv("playground", max_decisions=30, path_distance=True)
    w = Worker(env, shared, make_optimizer("adam", shared, 1e-4), config, seed=1, difficulty=lambda: "easy")
    gamma = config.a3c.gamma
    w.to_goal[0] = 4.0
    assert w._shaping(0, {"path_distance": 3.0}, False) == pytest.approx(0.5 * (4.0 - gamma * 3.0))
    assert w._shaping(0, {"path_distance": 2.5}, True) == pytest.approx(0.5 * 3.0)  # the goal: d = 0
    w.to_goal[0] = 2.0
    assert w._shaping(0, {}, False) == 0.0  # an env without path distances
    # Discounted, the terms telescope: sum_t gamma^t F_t = w * (d_0 - gamma^T d_T).
    d = [6.0, 5.5, 5.8, 4.0, 4.1, 3.0]
    w.to_goal[0] = d[0]
    total = sum(gamma**t * w._shaping(0, {"path_distance": d[t + 1]}, False) for t in range(5))
    assert total == pytest.approx(0.5 * (d[0] - gamma**5 * d[5]))
    # A worker with shaping trains on finite losses.
    stats = [w.step()[1] for _ in range(3)]
    assert all(np.isfinite(s["loss"]) for s in stats if s)


@pytest.mark.parametrize("preset", ["base", "var3"])
def test_a_worker_steps_several_envs_in_lockstep(preset):
    config = load_config(None, preset, {"env": {"scene": "playground"}, "a3c": {"n_steps": 10}})

    def run():
        torch.manual_seed(0)
        shared = NavNet(model_spec(config))
        envs = [NavEnv("playground", max_decisions=7, frame_stack=config.env.frame_stack) for _ in range(3)]
        opt = make_optimizer("adam", shared, 1e-4)
        w = Worker(envs, shared, opt, config, seed=5, difficulty=lambda: "easy")
        played, episodes, losses = 0, [], []
        for _ in range(3):
            eps, stats, n = w.step()
            played, episodes, losses = played + n, episodes + eps, [*losses, stats["loss"]]
        return played, episodes, losses, w

    played, episodes, losses, w = run()
    assert played == 3 * 3 * 10  # 3 updates of 3 rollouts of 10 decisions
    assert len(episodes) >= 9 and all(e["length"] <= 7 for e in episodes)  # every env ran its episodes
    assert all(np.isfinite(losses))
    if preset == "var3":
        assert w.state[0].shape == (2, 3, 128)  # one recurrent state per env
    # The envs got distinct tasks, and the same seed replays the same run.
    assert len({tuple(e.task.spawn) for e in w.envs}) == 3
    again = run()
    assert again[1] == episodes and again[2] == pytest.approx(losses)


def test_the_rollout_lays_the_envs_end_to_end_with_their_bootstraps():
    r = Rollout(2)
    frame = lambda x: (torch.full((1, 2, 2), float(x)), torch.full((3,), float(x)))  # noqa: E731
    for t in range(3):
        r.add(0, *frame(t), action=t, reward=0.1 * t, done=t == 1, boot=0.5 if t == 1 else 0.0)
    for t in range(2):
        r.add(1, *frame(10 + t), action=5 - t, reward=1.0, done=False, boot=0.0)
    assert r.played == 5 and r.unfinished() == [0, 1]
    r.bootstrap(0, 2.0)
    r.bootstrap(1, 3.0)
    r.close()
    flat = r.flat()
    assert flat["actions"].tolist() == [0, 1, 2, 5, 4]
    assert flat["dones"].tolist() == [False, True, True, False, True]  # each rollout's last step closed
    assert flat["boots"].tolist() == [0.0, 0.5, 2.0, 0.0, 3.0]
    assert flat["rewards"].tolist() == pytest.approx([0.0, 0.1, 0.2, 1.0, 1.0])
    assert flat["visual"][:, 0, 0, 0].tolist() == [0, 1, 2, 10, 11] and flat["linear"].shape == (5, 3)
    visual, linear, dones = r.env(1)
    assert (
        visual.shape == (2, 1, 2, 2) and linear[:, 0].tolist() == [10, 11] and dones.tolist() == [False, True]
    )
    assert set(r.flat(images=False)) == {"actions", "rewards", "dones", "boots"}
