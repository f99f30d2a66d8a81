"""The network: shapes, the recurrent state, the cores' input weights."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.train.models import ModelSpec, NavNet, select_commands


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


@pytest.mark.parametrize("core", ["ff", "lstm"])
def test_the_cores_input_weights_give_both_branches_a_similar_say(core):
    torch.manual_seed(0)
    net = NavNet(ModelSpec(4, 19, core=core))
    w = net.core[0].weight if core == "ff" else net.core.weight_ih_l0
    assert w is net.core.input_weight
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


def test_one_command_selection_greedy_or_drawn_from_the_softmax():
    logits = torch.tensor([[0.0, 3.0, 0.0, 0.0, 0.0, 0.0], [5.0, 0.0, 0.0, 0.0, 0.0, 9.0]])
    assert select_commands(logits, True, None).tolist() == [1, 5]
    g = torch.Generator().manual_seed(3)
    drawn = torch.stack([select_commands(logits, False, g) for _ in range(4000)])
    # Row 1 draws command 1 with probability e^3 / (e^3 + 5) = 0.80.
    share = float((drawn[:, 0] == 1).float().mean())
    assert abs(share - np.exp(3) / (np.exp(3) + 5)) < 0.03
    again = torch.Generator().manual_seed(3)
    assert torch.equal(select_commands(logits, False, again), drawn[0])  # seeded
