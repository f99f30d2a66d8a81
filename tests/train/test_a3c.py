"""The A3C pieces in numbers: the loss and returns, the shared optimizer, the network shapes, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.tasks import Task
from npc_sdk.train.a3c import SharedAdam, Worker, a3c_loss, make_optimizer
from npc_sdk.train.config import load_config
from npc_sdk.train.curriculum import Curriculum
from npc_sdk.train.envs import model_spec
from npc_sdk.train.models import ModelSpec, NavNet


def test_network_shapes_and_recurrent_state():
    ff = NavNet(ModelSpec(4, 19))
    logits, value, state = ff(torch.zeros(3, 4, 30, 30), torch.zeros(3, 76))
    assert logits.shape == (3, 6) and value.shape == (3,) and state is None
    assert ff.visual.out_features == 64 * 13 * 13
    convs = [m for m in ff.visual.net if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (128, (4, 4), (2, 2)),
        (64, (2, 2), (1, 1)),
    ]
    lstm = NavNet(ModelSpec(8, 19, core="lstm", lstm_layers=2))
    _, _, (h, c) = lstm(torch.zeros(2, 8, 30, 30), torch.zeros(2, 152))
    assert h.shape == c.shape == (2, 2, 128)
    # A sequence with a done in the middle equals two separate runs from a fresh state.
    v, li = torch.randn(4, 8, 30, 30), torch.randn(4, 152)
    seq_logits, _ = lstm.forward_sequence(v, li, None, torch.tensor([False, True, False, False]))
    _, _, s = lstm(v[:1], li[:1], None)
    b, _, _ = lstm(v[1:2], li[1:2], s)
    c2, _, _ = lstm(v[2:3], li[2:3], None)
    assert torch.allclose(seq_logits[1], b[0], atol=1e-6) and torch.allclose(seq_logits[2], c2[0], atol=1e-6)
    # Any pattern of episode ends, from a given state, equals stepping one decision at a time.
    v, li = torch.randn(7, 8, 30, 30), torch.randn(7, 152)
    start = (torch.randn(2, 1, 128), torch.randn(2, 1, 128))
    dones = torch.tensor([True, False, True, True, False, False, True])
    seq_logits, seq_values = lstm.forward_sequence(v, li, start, dones)
    state = start
    for t in range(7):
        lg, val, state = lstm(v[t : t + 1], li[t : t + 1], state)
        assert torch.allclose(seq_logits[t], lg[0], atol=1e-5) and torch.allclose(
            seq_values[t], val[0], atol=1e-5
        )
        if dones[t]:
            state = None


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


def test_curriculum_thresholds_and_budget():
    from npc_sdk.train.config import CurriculumConfig

    c = Curriculum(CurriculumConfig(window=4, max_episodes=20))
    for s in (1, 0, 1, 0):
        assert c.record("easy", bool(s)) is None or c.stage == "hard"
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


@pytest.mark.parametrize("core", ["ff", "lstm"])
def test_the_cores_input_weights_give_both_branches_a_similar_say(core):
    torch.manual_seed(0)
    net = NavNet(ModelSpec(4, 19, core=core))
    w = net.core[0].weight if core == "ff" else net.core.weight_ih_l0
    nv = net.visual.out_features
    assert w[:, :nv].abs().max() <= nv**-0.5 and w[:, nv:].abs().max() <= 30**-0.5
    assert w[:, nv:].abs().max() > 0.9 * 30**-0.5  # drawn over the whole range, not left at zero
    # On scene observations the two branches move the core's first units by comparable amounts.
    env = NavEnv("playground")
    obs, _ = env.reset(seed=0)
    v = torch.from_numpy(obs["visual"])[None]
    li = torch.from_numpy(obs["linear"])[None]
    with torch.no_grad():
        from_visual = (net.visual(v) @ w[:, :nv].T).std()
        from_linear = (net.linear(li) @ w[:, nv:].T).std()
    assert 0.2 < float(from_linear / from_visual) < 5.0
