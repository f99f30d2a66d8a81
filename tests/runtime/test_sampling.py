"""The runtime's command sampler: SplitMix64's published outputs, the draw rule, bad seeds."""

from __future__ import annotations

import pytest

from npc_sdk.errors import InputError
from npc_sdk.runtime.sampling import CommandSampler


def test_splitmix64_reference_words():
    s = CommandSampler(0)
    assert [s.next_u64() for _ in range(3)] == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]


def test_draws_follow_the_probabilities():
    s = CommandSampler(12345)
    probs = [0.5, 0.0, 0.25, 0.125, 0.125, 0.0]
    counts = [0] * 6
    for _ in range(20000):
        counts[s.sample(probs)] += 1
    assert counts[1] == counts[5] == 0  # a zero weight is never drawn
    for k in (0, 2, 3, 4):
        assert counts[k] / 20000 == pytest.approx(probs[k], abs=0.015)
    assert CommandSampler(3).sample([0, 0, 0, 2.0, 0, 0]) == 3  # weights need not sum to 1


def test_same_seed_same_commands_and_bad_seeds():
    probs = [0.2, 0.1, 0.3, 0.1, 0.2, 0.1]
    a, b = CommandSampler(2**64 - 1), CommandSampler(2**64 - 1)
    assert [a.sample(probs) for _ in range(50)] == [b.sample(probs) for _ in range(50)]
    for seed in (-1, 2**64, 1.5, True, "0"):
        with pytest.raises(InputError, match=r"expected an integer in \[0, 2\*\*64\)"):
            CommandSampler(seed)
