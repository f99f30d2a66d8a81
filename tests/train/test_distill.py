"""npc-sdk distill: a compact student learns an exported policy's action distributions (DAgger), is
resumable, and exports with the teacher's contract."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from npc_sdk.cli import main
from npc_sdk.errors import ConfigError, NpcSdkError
from npc_sdk.runtime import OnnxPolicy
from npc_sdk.train.checkpoint import build_model, load_checkpoint
from npc_sdk.train.distill import DistillConfig, distill
from npc_sdk.train.models import ModelSpec, NavNet, model_cost


def test_the_compact_encoder_costs_a_twelfth_of_the_papers():
    paper = model_cost(NavNet(ModelSpec(4, 23)))
    compact = model_cost(NavNet(ModelSpec(4, 23, hidden=64, encoder="compact")))
    assert paper == {"parameters": 2_889_295, "flops": 19_981_976}  # conv 128 and 64, then 10,846 x 256
    assert compact["flops"] * 12 < paper["flops"] and compact["parameters"] * 30 < paper["parameters"]
    with pytest.raises(ValueError, match="encoder 'tiny'"):
        NavNet(ModelSpec(4, 23, encoder="tiny"))


def test_distillation_fits_the_teachers_distribution_resumes_and_exports(tiny_exports, tmp_path):
    teacher = tiny_exports["guided"][1]
    run = tmp_path / "student"
    cfg = DistillConfig(rounds=3, episodes=3, epochs=2, max_minutes=1e-6, hidden=16)
    first = distill(teacher, run, cfg, progress=False)
    assert len(first["rounds"]) == 1 and "resume" in first["stopped"]  # stopped after round 0
    assert first["rounds"][0]["beta"] == 1.0 and first["rounds"][0]["states"] > 0
    with pytest.raises(NpcSdkError, match="a distillation is there already"):
        distill(teacher, run, cfg, progress=False)
    done = distill(None, run, resume=True, max_minutes=60, progress=False)
    assert [r["beta"] for r in done["rounds"]] == [1.0, 0.5, 0.25] and "stopped" not in done
    states = [r["states"] for r in done["rounds"]]
    assert states == sorted(states) and states[0] < states[-1]  # every round's states are kept
    ckpt = load_checkpoint(run)
    assert ckpt["model_spec"]["encoder"] == "compact" and ckpt["model_spec"]["hidden"] == 16
    # The fit moves the student towards the teacher's distributions on its own labels.
    labels = np.load(run / "labels" / "round0.npz")
    net = build_model(ckpt).eval()
    from npc_sdk.train.demos import decode_visual

    with torch.no_grad():
        logits, _, _ = net(
            torch.from_numpy(decode_visual(labels["visual"])), torch.from_numpy(labels["linear"])
        )
    probs = torch.from_numpy(labels["probs"])
    ce = float(-(probs * torch.log_softmax(logits, -1)).sum(-1).mean())
    assert ce < float(np.log(6))  # better than the uniform start's cross-entropy
    out = tmp_path / "small.onnx"
    assert main(["export", str(run), "-o", str(out)]) == 0
    small, big = OnnxPolicy(out).contract, OnnxPolicy(teacher).contract
    assert (small.frame_stack, small.linear_size, small.route, small.animation_status) == (
        big.frame_stack, big.linear_size, big.route, big.animation_status,
    )  # fmt: skip
    meta = json.loads(OnnxPolicy(out).contract.metadata["model"])
    assert meta["encoder"] == "compact"


def test_bad_settings_and_calls_are_refused(tmp_path, capsys):
    with pytest.raises(ConfigError, match="encoder is 'huge'"):
        DistillConfig(encoder="huge").check()
    with pytest.raises(ConfigError, match="rounds is 0"):
        DistillConfig(rounds=0).check()
    with pytest.raises(NpcSdkError, match="no distillation to resume"):
        distill(None, tmp_path / "none", resume=True, progress=False)
    assert main(["distill", "--out", str(tmp_path / "x")]) == 2
    assert "give the TEACHER.onnx" in capsys.readouterr().err
