"""ONNX export: the contract in the metadata, torch parity, int8, opsets, the export command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest

from npc_sdk.cli import main
from npc_sdk.runtime import contract
from npc_sdk.runtime.contract import METADATA_KEYS, TensorNames
from npc_sdk.runtime.policy import OnnxPolicy
from npc_sdk.train.models import ModelSpec, NavNet


def test_export_contract_and_parity(tiny_exports):
    for preset, (_run, path, report) in tiny_exports.items():
        model = onnx.load(str(path))
        onnx.checker.check_model(model, full_check=True)
        meta = {p.key: p.value for p in model.metadata_props}
        assert set(METADATA_KEYS) <= set(meta)
        assert meta["contract_version"] == contract.CONTRACT_VERSION
        from npc_sdk import __version__

        assert (model.producer_name, model.producer_version) == ("npc-sdk", __version__)
        assert json.loads(meta["commands"]) == [
            {"code": c.code, "name": c.name, "action_vector": list(c.action_vector)}
            for c in contract.COMMANDS
        ]
        assert float(meta["decision_interval"]) == pytest.approx(0.1)
        assert json.loads(meta["training"])["preset"] == preset
        assert json.loads(meta["anim_graph"])["name"] == "default-humanoid"
        lstm = preset == "var2"
        assert [i.name for i in model.graph.input] == list(
            TensorNames.INPUTS_LSTM if lstm else TensorNames.INPUTS_FF
        )
        assert [o.name for o in model.graph.output] == list(
            TensorNames.OUTPUTS_LSTM if lstm else TensorNames.OUTPUTS_FF
        )
        assert meta["frame_stack"] == ("8" if lstm else "4")
        assert report.max_abs_diff <= 1e-5
        # What the network costs: its weights and a decision's operations.
        cost = json.loads(meta["cost"])
        net = NavNet(ModelSpec(**json.loads(meta["model"])))
        weights = sum(p.numel() for p in net.parameters())
        assert cost["parameters"] == report.parameters == weights
        assert (
            cost["flops"] == report.flops > weights
        )  # each weight used once at least, a multiply and an add


def test_the_host_key_states_the_layout_a_host_builds_and_the_envelope_where_it_trained(tiny_exports):
    """Contract 1.4: ``host`` gives the tensors as the graph has them, the stacking, the image rule
    and each linear field's offset, axes and formula; ``training.envelope`` the training envelope."""
    for preset, (_run, path, _report) in tiny_exports.items():
        model = onnx.load(str(path))
        meta = {p.key: p.value for p in model.metadata_props}
        host = json.loads(meta["host"])
        graph_inputs = {
            i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim]
            for i in model.graph.input
        }
        assert [i["name"] for i in host["inputs"]] == list(graph_inputs)
        for i in host["inputs"]:
            fixed = [d for d in i["shape"] if isinstance(d, int)]
            assert fixed == [d for d in graph_inputs[i["name"]] if isinstance(d, int) and d > 0], preset
        assert host["outputs"] == [o.name for o in model.graph.output]
        observation = json.loads(meta["observation"])
        assert [(f["name"], f["offset"], f["size"]) for f in host["linear_fields"]] == [
            (f["name"], f["offset"], f["size"]) for f in observation["linear_fields"]
        ]
        frames = {f["name"]: f["frame"] for f in host["linear_fields"]}
        assert frames["goal_direction"] == frames["forward"] == "world" and frames["reward"] == "none"
        assert all(f["value"] for f in host["linear_fields"])
        assert host["stacking"]["frames"] == int(meta["frame_stack"])
        assert host["decisions"]["phase_step"] == contract.PHASE_STEP
        envelope = json.loads(meta["training"])["envelope"]
        assert envelope["scene"] == json.loads(meta["training"])["scene"]
        assert {"route_props", "prop_codes", "start_anywhere", "upper_share", "route_source"} <= set(envelope)
        OnnxPolicy(path)  # a 1.4 model with the key loads


def test_int8_variant(tiny_exports):
    _, _path, report = tiny_exports["base"]
    assert report.int8_bytes < report.bytes / 3
    assert report.int8_agreement >= 0.8
    assert OnnxPolicy(report.int8_path).contract.frame_stack == 4


def test_export_command(tiny_exports, tmp_path, capsys):
    run = tiny_exports["base"][0]
    out = tmp_path / "p.onnx"
    assert main(["export", str(run), "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert "onnx.checker passed; torch parity" in said
    report = tiny_exports["base"][2]
    assert f"{report.parameters:,} parameters, {report.flops / 1e6:.2f} MFLOP a decision" in said
    assert OnnxPolicy(out).contract.linear_size == 19
    assert main(["export", str(tmp_path / "none"), "-o", str(out)]) == 1
    assert "no checkpoint there" in capsys.readouterr().err


def test_the_contract_also_sits_beside_the_model_and_int8_carries_the_same(tiny_exports):
    _, path, report = tiny_exports["base"]
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    side = json.loads(path.with_name(path.stem + ".npc.json").read_text())
    assert set(side) == set(meta)
    assert side["contract_version"] == meta["contract_version"] and side["frame_stack"] == int(
        meta["frame_stack"]
    )
    assert side["animation_status"] is True and side["decision_interval"] == float(meta["decision_interval"])
    assert side["observation"] == json.loads(meta["observation"])
    q = onnx.load(report.int8_path)
    assert {p.key: p.value for p in q.metadata_props} == meta
    int8_side = json.loads(
        Path(report.int8_path).with_name(Path(report.int8_path).stem + ".npc.json").read_text()
    )
    assert int8_side == side


def test_opset_ir_version_and_int8_output(tiny_exports, tmp_path, capsys):
    """The default export is the lowest opset the graph needs (at most 17) with its IR version, so
    older runtimes load it; --opset 15 gives the same outputs; --int8 -o X.onnx writes the int8 model
    to X.onnx."""
    run, path, report = tiny_exports["base"]
    model = onnx.load(str(path))
    opset = next(o.version for o in model.opset_import if o.domain in ("", "ai.onnx"))
    assert (
        opset <= 17
        and model.ir_version <= 9
        and (report.opset, report.ir_version) == (opset, model.ir_version)
    )
    assert model.ir_version == onnx.helper.find_min_ir_version_for(list(model.opset_import))
    out15 = tmp_path / "p15.onnx"
    assert main(["export", str(run), "-o", str(out15), "--opset", "15"]) == 0
    assert "opset 15, IR 8" in capsys.readouterr().out
    rng = np.random.default_rng(0)
    v = (rng.integers(0, 9, (3, 4, 30, 30)) / 8).astype(np.float32)
    lin = rng.uniform(-1, 1, (3, 4 * 19)).astype(np.float32)
    a, b = OnnxPolicy(path).run(v, lin), OnnxPolicy(out15).run(v, lin)
    assert all(np.allclose(a[k], b[k], atol=1e-6) for k in a)
    with pytest.raises(SystemExit) as exit_:  # refused by argparse with its range
        main(["export", str(run), "-o", str(tmp_path / "p.onnx"), "--opset", "5"])
    assert exit_.value.code == 2 and "5 is outside [7, 18]" in capsys.readouterr().err
    q = tmp_path / "q.onnx"
    assert main(["export", str(run), "-o", str(q), "--int8"]) == 0
    text = capsys.readouterr().out
    assert f"wrote {q} (int8" in text and "the float model it was made from" in text
    assert any(n.op_type == "QuantizeLinear" for n in onnx.load(str(q)).graph.node)
    assert q.with_name("q.npc.json").exists() and not (tmp_path / "q.int8.onnx").exists()
