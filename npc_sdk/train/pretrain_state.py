"""The saved steps of a resumable pretraining (:func:`npc_sdk.train.imitation.pretrain`).

A pretraining of a few hundred teacher episodes and DAgger rounds takes an hour or more on two cores;
a run stopped in it (a session's end, Ctrl-C, SIGTERM) goes on with ``npc-sdk train --resume`` after
its last saved step instead of starting over, and ends with the same network and labelled states as
an uninterrupted one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write
from npc_sdk.train.checkpoint import save_checkpoint
from npc_sdk.train.demos import Demonstrations

__all__ = ["PretrainState"]


class PretrainState:
    """The saved steps of a resumable pretraining in one folder: ``part-NNN.npz``, the labelled states
    each step added, and ``state.pt``, written last (the network, the generators, the report, and how
    many steps and states are done). Every file goes to a temporary name first, then is renamed: a
    stop at any point leaves the last whole step, and a part newer than ``state.pt`` is ignored."""

    VERSION = 1

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / "state.pt"

    def clear(self) -> None:
        """Forget earlier steps (a pretraining that starts over); the folder exists afterwards."""
        self.folder.mkdir(parents=True, exist_ok=True)
        if self.folder.is_dir():
            for f in self.folder.iterdir():
                if f.name == "state.pt" or (f.name.startswith("part-") and f.suffix == ".npz"):
                    f.unlink()

    def exists(self) -> bool:
        return self.path.is_file()

    def describe(self) -> str:
        """What a resume continues after, for the user ("12 of 20 steps")."""
        saved = self._read()
        return f"{saved['steps']} of its {saved['of']} steps"

    def save(self, steps: int, of: int, first: int, net, rng, generator, data, report, wins, seconds) -> None:
        """Save step ``steps`` of ``of``: the states from ``first`` on as a new part, then the rest."""
        if len(data) > first:
            rows = {
                "visual": np.stack(data.visual[first:]),
                "linear": np.stack(data.linear[first:]),
                "commands": np.array(data.commands[first:], np.int64),
                "returns": np.array(data.returns[first:], np.float64),
            }
            atomic_write(self.folder / f"part-{steps:03d}.npz", lambda tmp: np.savez(tmp, **rows))  # type: ignore[arg-type]  # numpy's stub reads **rows as allow_pickle
        state = {
            "version": self.VERSION,
            "steps": steps,
            "of": of,
            "samples": len(data),
            "net": net.state_dict(),
            "rng": rng.bit_generator.state,
            "generator": generator.get_state(),
            "report": report,
            "wins": wins,
            "seconds": float(seconds),
        }
        save_checkpoint(state, self.path)

    def _read(self) -> dict[str, Any]:
        try:
            saved = torch.load(self.path, weights_only=True, map_location="cpu")
        except Exception as e:
            raise NpcSdkError(f"{self.path}: the pretraining's saved steps cannot be read ({e})") from e
        if not isinstance(saved, dict) or saved.get("version") != self.VERSION:
            raise NpcSdkError(f"{self.path}: not a pretraining state of this version (field 'version')")
        return saved

    def load(self, net, rng, generator, data: Demonstrations, of: int) -> dict[str, Any] | None:
        """Restore the saved steps into ``net``, the generators and ``data``; None when nothing is
        saved. ``of`` is the number of steps of this config: a state with more is refused."""
        if not self.exists():
            return None
        saved = self._read()
        if not 0 < saved["steps"] <= of or saved["of"] != of:
            raise NpcSdkError(
                f"{self.path}: {saved['steps']} of {saved['of']} steps saved, "
                f"this config has {of} (field 'of')"
            )
        parts = sorted(f for f in self.folder.glob("part-*.npz") if int(f.stem[5:]) <= saved["steps"])
        for f in parts:
            try:
                with np.load(f) as part:
                    data.extend({k: part[k] for k in ("visual", "linear", "commands", "returns")})
            except (OSError, ValueError, KeyError) as e:
                raise NpcSdkError(
                    f"{f}: a part of the pretraining's labelled states cannot be read ({e})"
                ) from e
        if len(data) != saved["samples"]:
            raise NpcSdkError(
                f"{self.folder}: {len(data)} labelled states in its parts, state.pt says {saved['samples']} "
                "(field 'samples'): delete the folder to start the pretraining over"
            )
        net.load_state_dict(saved["net"])
        rng.bit_generator.state = saved["rng"]
        generator.set_state(saved["generator"])
        return saved
