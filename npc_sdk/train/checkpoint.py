"""Checkpoints: the format, writing one atomically, reading one back, and the network it holds.

A checkpoint is a dict of tensors and plain data (``torch.load(weights_only=True)`` reads it):

- ``format`` (``CHECKPOINT_FORMAT``) and ``version``;
- ``model`` (the state dict) and ``model_spec`` (:class:`~npc_sdk.train.models.ModelSpec` as a dict);
- ``optimizer`` (the shared optimizer's state), ``config`` (the run's whole config), ``curriculum``;
- ``episodes``, ``decisions``, ``elapsed`` (seconds of training so far), ``generation`` (how many
  times the run started; seeds the workers of a resumed run afresh), ``final`` (the curriculum ended);
- ``pretrain``, the imitation's report, when the run had one.

Export and evaluation read checkpoints through this module alone, without the multiprocessing trainer.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write
from npc_sdk.train.models import ModelSpec, NavNet

__all__ = ["CHECKPOINT_FORMAT", "build_model", "load_checkpoint", "make_checkpoint", "save_checkpoint"]

CHECKPOINT_FORMAT = "npc-sdk/checkpoint"
CHECKPOINT_VERSION = 1


def make_checkpoint(
    model: NavNet,
    optimizer: torch.optim.Optimizer,
    config,
    curriculum,
    *,
    decisions: int,
    generation: int,
    elapsed: float,
    pretrained: dict[str, Any] | None,
    final: bool = False,
) -> dict[str, Any]:
    """The checkpoint of a run at this moment (the model's tensors copied)."""
    state = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "model": {k: v.detach().clone() for k, v in model.state_dict().items()},
        "optimizer": optimizer.state_dict(),
        "model_spec": model.spec.to_dict(),
        "config": config.to_dict(),
        "curriculum": curriculum.state_dict(),
        "episodes": curriculum.episodes,
        "decisions": decisions,
        "generation": generation,
        "elapsed": elapsed,
        "final": final,
    }
    if pretrained is not None:
        state["pretrain"] = pretrained
    return state


def save_checkpoint(state: dict[str, Any], path: Path) -> None:
    """Write ``state`` to ``path`` through a temporary file and a rename: never half a checkpoint."""
    atomic_write(path, lambda tmp: torch.save(state, tmp))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint file, or the latest checkpoint of a run directory, with weights_only=True."""
    p = Path(path)
    if p.is_dir():
        p = p / "checkpoints" / "latest.pt"
    try:
        ckpt = torch.load(p, weights_only=True, map_location="cpu")
    except FileNotFoundError as e:
        raise NpcSdkError(f"{p}: no checkpoint there (train first, or pass a run directory)") from e
    except Exception as e:
        raise NpcSdkError(f"{p}: not a readable npc-sdk checkpoint ({e})") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        found = ckpt.get("format") if isinstance(ckpt, dict) else None
        raise NpcSdkError(f"{p}: not an npc-sdk checkpoint (format {found!r})")
    ckpt["path"] = str(p)
    return ckpt


def build_model(ckpt: dict[str, Any]) -> NavNet:
    """The network a checkpoint holds, its weights loaded."""
    model = NavNet(ModelSpec(**ckpt["model_spec"]))
    model.load_state_dict(ckpt["model"])
    return model
