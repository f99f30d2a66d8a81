"""Labelled states of the imitation: the visual codec and the demonstration store.

Images are kept as their uint8 object codes (a quarter of the float32 memory) and decoded by the
runtime's own conversion. :class:`Demonstrations` collects states with their commands and value
targets; :meth:`Demonstrations.save` writes them as ``.npy`` files, which :func:`load_replay` maps back
read-only for the A3C workers' replay (``pretrain.replay_coef``). numpy and the runtime only: the
A3C worker imports this without the A* teacher.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write
from npc_sdk.runtime.contract import NUM_COMMANDS
from npc_sdk.runtime.observation import CODE_VALUES, visual_frames

__all__ = ["Demonstrations", "decode_visual", "encode_visual", "load_replay"]


def encode_visual(values: np.ndarray) -> np.ndarray:
    """Stacked visual frames (float32 code values) back to their uint8 object codes: a quarter of the
    memory, for keeping many labelled states."""
    return np.rint(values * (len(CODE_VALUES) - 1)).astype(np.uint8)


def decode_visual(codes: np.ndarray) -> np.ndarray:
    """uint8 object codes of stacked frames (any leading shape) to the float32 values the network
    sees, by the runtime's own conversion (:func:`~npc_sdk.runtime.observation.visual_frames`)."""
    codes = np.asarray(codes)
    return visual_frames(codes.reshape(-1, *codes.shape[-2:])).reshape(codes.shape)


def _save_array(tmp: Path, array: np.ndarray) -> None:
    np.save(tmp, array)


@dataclass
class Demonstrations:
    """Labelled states: images as uint8 codes (a quarter of the memory), linear frames, commands,
    and the value targets (NaN where unknown)."""

    visual: list[np.ndarray] = field(default_factory=list)
    linear: list[np.ndarray] = field(default_factory=list)
    commands: list[int] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.commands)

    def add(self, obs: dict[str, np.ndarray], command: int) -> None:
        self.visual.append(encode_visual(obs["visual"]))
        self.linear.append(obs["linear"].copy())
        self.commands.append(int(command))
        self.returns.append(math.nan)

    def extend(self, arrays: dict[str, np.ndarray]) -> None:
        """Append labelled states gathered elsewhere, as :meth:`arrays` gives them (a Ray actor's part
        of a phase)."""
        self.visual.extend(arrays["visual"])
        self.linear.extend(arrays["linear"])
        self.commands.extend(int(c) for c in arrays["commands"])
        self.returns.extend(float(g) for g in arrays["returns"])

    def set_returns(self, start: int, rewards: list[float], steps: list[int], gamma: float) -> None:
        """Discounted returns of one episode for its samples from ``start`` on (``steps[k]`` is the
        decision sample ``start + k`` was taken at; ``rewards`` has one reward per decision)."""
        g, out = 0.0, [0.0] * len(rewards)
        for t in reversed(range(len(rewards))):
            g = rewards[t] + gamma * g
            out[t] = g
        for k, t in enumerate(steps):
            self.returns[start + k] = out[t]

    def arrays(self) -> dict[str, np.ndarray]:
        """The labelled states as arrays: ``visual`` (uint8 codes), ``linear``, ``commands`` (int64)
        and ``returns``; at least one state."""
        return {
            "visual": np.stack(self.visual),
            "linear": np.stack(self.linear),
            "commands": np.array(self.commands, np.int64),
            "returns": np.array(self.returns, np.float64),
        }

    def histogram(self) -> list[int]:
        return np.bincount(np.array(self.commands, np.int64), minlength=NUM_COMMANDS).tolist()

    def save(self, folder: Path) -> None:
        """Write the labelled states as ``.npy`` files (each to a temporary name, then renamed)."""
        folder.mkdir(parents=True, exist_ok=True)
        arrays = self.arrays()
        for name in ("visual", "linear", "commands"):  # the value targets are the pretraining's own
            atomic_write(folder / f"{name}.npy", functools.partial(_save_array, array=arrays[name]))


def load_replay(folder: Path) -> dict[str, np.ndarray]:
    """The labelled states :meth:`Demonstrations.save` wrote, memory-mapped (read-only, so forked
    workers share the pages)."""
    out = {}
    for name in ("visual", "linear", "commands"):
        path = folder / f"{name}.npy"
        try:
            out[name] = np.load(path, mmap_mode="r")
        except (OSError, ValueError) as e:
            raise NpcSdkError(f"{path}: the pretraining's labelled states cannot be read ({e})") from e
    if not len(out["visual"]) == len(out["linear"]) == len(out["commands"]) > 0:
        raise NpcSdkError(f"{folder}: visual, linear and commands differ in length (a partial write?)")
    return out
