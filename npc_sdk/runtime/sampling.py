"""Seeded command sampling, the same in every runtime (``spec/c_abi.md``, "Sampling").

A policy's probabilities become a command through one small, fully specified generator, so the
Python runtime and the native C core sample the same commands from the same seed: SplitMix64
(Steele, Lea and Flood 2014) gives 64-bit words, the top 53 bits of one make a uniform ``u`` in
[0, 1), and the command is the first ``k`` whose running sum of probabilities exceeds ``u`` times
their total. numpy's generators are not used here: their streams are not promised to stay the same
across numpy versions, and a C host could not reproduce them.
"""

from __future__ import annotations

from collections.abc import Sequence

from npc_sdk.errors import InputError

__all__ = ["CommandSampler"]

_MASK = (1 << 64) - 1
_GAMMA = 0x9E3779B97F4A7C15
_UNIT = 2.0**-53


class CommandSampler:
    """One stream of commands. ``seed``: an integer in [0, 2**64)."""

    def __init__(self, seed: int = 0) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= _MASK:
            raise InputError(f"seed is {seed!r}, expected an integer in [0, 2**64)")
        self.state = seed

    def next_u64(self) -> int:
        """The next 64-bit word (SplitMix64)."""
        self.state = z = (self.state + _GAMMA) & _MASK
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
        return z ^ (z >> 31)

    def uniform(self) -> float:
        """A uniform double in [0, 1) from the next word's top 53 bits."""
        return (self.next_u64() >> 11) * _UNIT

    def sample(self, probs: Sequence[float]) -> int:
        """A command drawn from ``probs`` (non-negative weights, summed in order as doubles)."""
        weights = [float(p) for p in probs]
        total = 0.0
        for w in weights:
            total += w
        u = self.uniform() * total
        acc, last = 0.0, 0
        for k, w in enumerate(weights):
            if w > 0.0:
                last = k
            acc += w
            if u < acc:
                return k
        return last  # u rounded up to the total: the last command with weight
