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

import re
from pathlib import Path
from typing import Any

import torch

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write
from npc_sdk.train.models import ModelSpec, NavNet

__all__ = [
    "CHECKPOINT_FORMAT",
    "build_model",
    "initial_weights",
    "load_checkpoint",
    "make_checkpoint",
    "save_checkpoint",
]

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
    except Exception as e:  # torch explains itself over several lines: say what the file is instead
        with p.open("rb") as f:
            zipped = f.read(4) == b"PK\x03\x04"  # what torch.save writes
        text = str(e)
        found = re.search(r"WeightsUnpickler error: ([^.]*)", text)  # the reason, in torch's long text
        lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
        why = "not a file torch.save wrote" if not zipped else (found[1] if found else (lines or ["?"])[0])
        why += "" if not zipped or not found else "; it holds objects other than tensors and plain data"
        raise NpcSdkError(f"{p}: not a readable npc-sdk checkpoint ({why})") from None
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


def initial_weights(source: str | Path) -> tuple[ModelSpec, dict[str, torch.Tensor]]:
    """The network spec and weights to start a run from (``npc-sdk train --init``): an exported policy
    (``.onnx``, its float weights: the initializers the exporter names ``net.<parameter>``), a
    checkpoint, or a run directory's latest checkpoint."""
    p = Path(source)
    if p.suffix != ".onnx":
        ckpt = load_checkpoint(p)
        return ModelSpec(**ckpt["model_spec"]), dict(ckpt["model"])
    import json

    import onnx
    from onnx import numpy_helper

    try:
        model = onnx.load(str(p))
    except FileNotFoundError as e:
        raise NpcSdkError(f"{p}: no such policy file") from e
    except Exception as e:
        raise NpcSdkError(f"{p}: not a readable ONNX model ({e})") from e
    meta = {m.key: m.value for m in model.metadata_props}
    try:
        spec = ModelSpec(**json.loads(meta["model"]))
    except (KeyError, TypeError, ValueError) as e:
        raise NpcSdkError(f"{p}: metadata model is missing or not a network spec ({e})") from None
    weights = {
        i.name[len("net.") :]: torch.from_numpy(numpy_helper.to_array(i).copy())
        for i in model.graph.initializer
        if i.name.startswith("net.")
    }
    expected = NavNet(spec).state_dict()
    missing = sorted(set(expected) - set(weights))
    if missing:
        raise NpcSdkError(
            f"{p}: holds no float weights for {missing[0]} (an int8 model cannot start a run: "
            "use the float policy)"
        )
    for k, v in expected.items():
        if tuple(weights[k].shape) != tuple(v.shape):
            raise NpcSdkError(
                f"{p}: weight {k} has shape {tuple(weights[k].shape)}, expected {tuple(v.shape)}"
            )
    return spec, {k: weights[k] for k in expected}
