"""``npc-sdk export``: a trained policy as a self-describing ONNX model (``spec/onnx.md``).

The graph takes the stacked observation and returns logits, probabilities, the value, the greedy
command and its action vector (the command table is baked into the graph); LSTM policies also take
and return their recurrent state. The model's ``metadata_props`` carry the whole contract: version,
observation layout, object codes, frame stack, animation status, command table, decision interval,
controller parameters, animation graph, and a training summary.
"""

from __future__ import annotations

import json
import logging
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from torch import nn

from npc_sdk import __version__
from npc_sdk.anim_graph import default_graph
from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write, atomic_write_text
from npc_sdk.runtime import contract
from npc_sdk.runtime.contract import ACTION_VECTORS, ONNX_OPSET, TensorNames
from npc_sdk.runtime.controller import ControllerParams
from npc_sdk.runtime.route import RouteParams
from npc_sdk.train.checkpoint import build_model, load_checkpoint
from npc_sdk.train.config import config_from_dict
from npc_sdk.train.models import NavNet, model_cost

__all__ = ["ExportReport", "PolicyGraph", "contract_metadata", "export_policy", "torch_reference"]


class PolicyGraph(nn.Module):
    """The network plus what a host needs from it: softmax, greedy command, action vector."""

    def __init__(self, net: NavNet) -> None:
        super().__init__()
        self.net = net
        self.register_buffer("action_table", torch.tensor(ACTION_VECTORS, dtype=torch.float32))

    def forward(self, visual, linear, h_in=None, c_in=None):
        state = None if h_in is None else (h_in, c_in)
        logits, value, state = self.net(visual, linear, state)
        probs = torch.softmax(logits, dim=-1)
        command = torch.argmax(logits, dim=-1)
        action = self.action_table[command]
        if state is None:
            return logits, probs, value, command, action
        return logits, probs, value, command, action, state[0], state[1]


def route_metadata() -> dict[str, Any]:
    """The ``route`` metadata of a route-guided policy: how progress becomes features, the link kinds."""
    return {**RouteParams().to_dict(), "link_kinds": list(contract.LINK_KINDS)}


ENVELOPE_KEYS = (
    "scenes", "hard_max_distance", "hard_max_path", "max_decisions", "route_props", "random_obstacles",
    "prop_layout", "prop_codes", "code_variation", "start_anywhere", "route_source", "route_replan",
)  # fmt: skip
"""The env settings that say where a policy has been trained (``training.envelope``)."""


def training_envelope(config) -> dict[str, Any]:
    """Where the policy was trained, as its model card states it: the scenes and their share, the
    task distances, the props and their codes, the upper-floor starts, the route source."""
    import dataclasses

    env, curriculum = dataclasses.asdict(config.env), dataclasses.asdict(config.curriculum)
    out = {"scene": env["scene"], "scene_share": env["scene_share"], **{k: env[k] for k in ENVELOPE_KEYS}}
    return out | {k: curriculum[k] for k in ("upper_share", "hard_jump_share", "easy_review")}


def _lstm(ckpt: dict[str, Any]) -> tuple[int, int] | None:
    spec = ckpt["model_spec"]
    return (int(spec["lstm_layers"]), int(spec["lstm_size"])) if spec["core"] == "lstm" else None


def contract_metadata(ckpt: dict[str, Any], net: NavNet) -> dict[str, str]:
    """The metadata_props of an exported policy, from its checkpoint and its network (built from it)."""
    config = config_from_dict(ckpt["config"], file=ckpt.get("path"))
    params = ControllerParams()
    status, route = config.env.animation_status, config.env.route
    offsets = contract.linear_offsets(status, route)
    layout = [
        {"name": f.name, "symbol": f.symbol, "offset": offsets[f.name], "size": f.size}
        for f in contract.linear_fields(status, route)
    ]
    curriculum = ckpt["curriculum"]
    recent = curriculum.get("recent", [])
    training = {
        "preset": config.preset,
        "episodes": int(ckpt["episodes"]),
        "stage": curriculum["stage"],
        "final_success": (sum(recent) / len(recent)) if recent else None,
        "decisions": int(ckpt["decisions"]),
        "seconds": round(float(ckpt["elapsed"]), 1),
        "scene": config.env.scene,
        "envelope": training_envelope(config),
    }
    return {
        "contract_version": contract.CONTRACT_VERSION,
        "observation": json.dumps(
            {
                "linear_fields": layout,
                "linear_size": contract.linear_size(status, route),
                "route": route,
                "image_size": contract.IMAGE_SIZE,
                "field_of_view": contract.FIELD_OF_VIEW,
                "max_range": config.env.max_range,
                "distance_scale": contract.DISTANCE_SCALE,
                "height_scale": contract.HEIGHT_SCALE,
                "reward_clip": contract.REWARD_CLIP,
                "alpha": config.env.alpha,
            }
        ),
        "object_codes": json.dumps(
            [{"code": o.code, "name": o.name, "value": o.value} for o in contract.OBJECT_CODES]
        ),
        "frame_stack": str(config.env.frame_stack),
        "animation_status": "true" if config.env.animation_status else "false",
        "commands": json.dumps(
            [
                {"code": c.code, "name": c.name, "action_vector": list(c.action_vector)}
                for c in contract.COMMANDS
            ]
        ),
        "decision_interval": repr(config.env.ticks_per_decision * params.tick),
        "controller_params": json.dumps(params.to_dict()),
        "anim_graph": default_graph().to_json(),
        "model": json.dumps(ckpt["model_spec"]),
        "training": json.dumps(training),
        **({"route": json.dumps(route_metadata())} if route else {}),
        "host": json.dumps(contract.host_layout(status, route, config.env.frame_stack, _lstm(ckpt))),
        "cost": json.dumps(model_cost(net)),
    }


def _example_inputs(net: NavNet, batch: int) -> tuple[torch.Tensor, ...]:
    s = net.spec
    args: tuple[torch.Tensor, ...] = (
        torch.zeros(batch, s.frames, contract.IMAGE_SIZE, contract.IMAGE_SIZE),
        torch.zeros(batch, s.frames * s.linear_size),
    )
    if net.recurrent:
        state = net.initial_state(batch)
        assert state is not None
        args += state
    return args


def torch_reference(net: NavNet, visual: np.ndarray, linear: np.ndarray, state=None):
    """The torch outputs the ONNX graph must reproduce, as numpy arrays."""
    graph = PolicyGraph(net).eval()
    with torch.no_grad():
        args = [torch.from_numpy(visual), torch.from_numpy(linear)]
        if state is not None:
            args += [torch.from_numpy(state[0]), torch.from_numpy(state[1])]
        return [o.numpy() for o in graph(*args)]


@dataclass
class ExportReport:
    path: str
    bytes: int
    max_abs_diff: float
    """Largest difference between torch and onnxruntime over the parity checks."""
    opset: int = 0
    """The ONNX opset written (with the lowest IR version it needs, ``ir_version``)."""
    ir_version: int = 0
    parameters: int = 0
    """The network's weights (the ``cost`` metadata)."""
    flops: int = 0
    """Floating-point operations of one NPC's decision (the ``cost`` metadata)."""
    int8_path: str | None = None
    """With ``int8``: the quantized model (the output); ``bytes`` is then the float model's size."""
    int8_bytes: int | None = None
    int8_agreement: float | None = None
    """Share of held-out scene observations where the int8 model's greedy command equals the float model's."""
    int8_speedup: float | None = None
    int8_mean_logit_error: float | None = None
    """Mean |logit difference| between the int8 and float models on those observations."""
    int8_decisive_agreement: float | None = None
    """Agreement on the observations where the float model is decisive: its top two logits at least
    ``DECISIVE_MARGIN`` apart. Near-ties flip under any small error; these should not."""


DECISIVE_MARGIN = 0.5


MAX_DEFAULT_OPSET = 17
"""The default opset is the lowest the graph converts to, and at most this (Unity Sentis reads 15;
onnxruntime 1.17, refusing IR 10, reads the IR version that goes with it)."""


def _lower_opset(model: onnx.ModelProto, opset: int | None) -> onnx.ModelProto:
    """``model`` at ``opset`` (None: the lowest it converts to, at most MAX_DEFAULT_OPSET), with the
    lowest IR version that opset needs."""
    from onnx import helper, version_converter

    top = min(MAX_DEFAULT_OPSET, ONNX_OPSET) if opset is None else opset
    if not 7 <= top <= ONNX_OPSET:
        raise NpcSdkError(f"--opset {top}: expected an opset in [7, {ONNX_OPSET}]")
    best, lowest = None, None
    for target in range(top, 6, -1):
        try:
            converted = version_converter.convert_version(model, target) if target != ONNX_OPSET else model
        except Exception:  # onnx raises bare RuntimeErrors for "no adapter": the graph needs a newer opset
            break
        best, lowest = converted, target
        if opset is not None:
            break
    if best is None:
        raise NpcSdkError(
            f"--opset {top}: the policy's graph needs a newer opset (its operators have no adapter)"
        )
    if opset is not None and lowest != opset:
        raise NpcSdkError(f"--opset {opset}: the policy's graph cannot be written at that opset")
    out = onnx.ModelProto()
    out.CopyFrom(best)
    out.ir_version = helper.find_min_ir_version_for(list(out.opset_import))
    return out


def export_policy(
    source: str | Path,
    output: str | Path,
    *,
    int8: bool = False,
    seed: int = 0,
    opset: int | None = None,
) -> ExportReport:
    """Export the checkpoint (or run directory) ``source`` to ``output`` and verify it against torch.

    ``opset``: the ONNX opset to write (None: the lowest the graph converts to, at most 17), with the
    IR version that goes with it. ``int8``: ``output`` is the statically quantized model (calibrated
    on observations from the policy's scene); the float model it was made from is checked against
    torch and compared with it, but not kept.
    """
    import tempfile

    if int8:
        out = Path(output)
        if out.suffix != ".onnx":
            raise NpcSdkError(f"{out}: the output must end in .onnx")
        with tempfile.TemporaryDirectory(prefix="npc-sdk-export-") as tmp:
            report = export_policy(source, Path(tmp) / out.name, seed=seed, opset=opset)
            ckpt = load_checkpoint(source)
            net = build_model(ckpt).eval()
            _quantize(report, ckpt, net, Path(report.path), seed, out)
        meta = contract_metadata(ckpt, net)
        quantized = onnx.load(str(out))
        del quantized.metadata_props[:]  # exactly the float model's contract, nothing the quantizer added
        for key, value in meta.items():
            quantized.metadata_props.add(key=key, value=value)
        atomic_write(out, lambda tmp: onnx.save(quantized, str(tmp)))
        write_contract_json(meta, contract_json_path(out))
        report.path = str(out)
        return report
    ckpt = load_checkpoint(source)
    net = build_model(ckpt).eval()
    graph = PolicyGraph(net).eval()
    out = Path(output)
    if out.suffix != ".onnx":
        raise NpcSdkError(f"{out}: the output must end in .onnx")
    names_in = TensorNames.INPUTS_LSTM if net.recurrent else TensorNames.INPUTS_FF
    names_out = TensorNames.OUTPUTS_LSTM if net.recurrent else TensorNames.OUTPUTS_FF
    n = torch.export.Dim("N", min=1, max=65536)
    shapes: dict[str, Any] = {"visual": {0: n}, "linear": {0: n}}
    if net.recurrent:
        shapes.update({"h_in": {1: n}, "c_in": {1: n}})
    # The exporter's registry logs a warning for each torchvision operator it cannot find: the
    # policies use none of them.
    logging.getLogger("torch.onnx._internal.exporter._registration").setLevel(logging.ERROR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's deprecation chatter about its own internals
        program = torch.onnx.export(
            graph,
            _example_inputs(net, 2),
            dynamo=True,
            dynamic_shapes=shapes,
            input_names=list(names_in),
            output_names=list(names_out),
            opset_version=ONNX_OPSET,
            verbose=False,
        )
    if program is None:
        raise NpcSdkError(f"{ckpt['path']}: torch.onnx.export returned no program")
    model = _lower_opset(program.model_proto, opset)
    meta = contract_metadata(ckpt, net)
    for key, value in meta.items():
        model.metadata_props.add(key=key, value=value)
    model.producer_name = "npc-sdk"
    model.producer_version = __version__  # npc-sdk's, not the exporter's torch
    onnx.checker.check_model(model, full_check=True)
    atomic_write(out, lambda tmp: onnx.save(model, str(tmp)))
    diff = verify_parity(net, out, seed=seed)
    cost = json.loads(meta["cost"])
    report = ExportReport(
        str(out), out.stat().st_size, diff, parameters=cost["parameters"], flops=cost["flops"]
    )
    write_contract_json(meta, contract_json_path(out))
    report.opset = int(next(o.version for o in model.opset_import if o.domain in ("", "ai.onnx")))
    report.ir_version = int(model.ir_version)
    return report


def contract_json_path(model: Path) -> Path:
    """``X.npc.json`` beside ``X.onnx``: the contract for hosts that cannot read ``metadata_props``."""
    return model.with_name(model.stem + ".npc.json")


_PLAIN = {"contract_version": str, "frame_stack": int, "decision_interval": float}


def write_contract_json(meta: dict[str, str], path: Path) -> Path:
    """The model's metadata as one JSON document (the same content; plain-text values typed), so a
    JavaScript, C# or C host reads the contract without parsing protobuf."""
    doc: dict[str, Any] = {}
    for key, value in meta.items():
        if key == "animation_status":
            doc[key] = value == "true"
        elif key in _PLAIN:
            doc[key] = _PLAIN[key](value)
        else:
            doc[key] = json.loads(value)
    return atomic_write_text(path, json.dumps(doc, indent=1) + "\n")


def verify_parity(
    net: NavNet, path: str | Path, *, seed: int = 0, steps: int = 20, tol: float = 1e-5
) -> float:
    """Compare onnxruntime with torch at batch 1 and 3 (20 recurrent steps for LSTM); raise past ``tol``,
    a difference relative to each output's magnitude (absolute where it is below 1)."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(seed)
    s = net.spec
    worst = 0.0
    for batch in (1, 3):
        state = None
        if net.recurrent:
            init = net.initial_state(batch)
            assert init is not None
            state = (init[0].numpy(), init[1].numpy())
        for _ in range(steps if net.recurrent else 1):
            visual = (rng.integers(0, 9, (batch, s.frames, 30, 30)) / 8).astype(np.float32)
            linear = rng.uniform(-1, 1, (batch, s.frames * s.linear_size)).astype(np.float32)
            ref = torch_reference(net, visual, linear, state)
            feeds = {"visual": visual, "linear": linear}
            if state is not None:
                feeds.update({"h_in": state[0], "c_in": state[1]})
            got = sess.run(None, feeds)
            for name, r, g in zip(sess.get_outputs(), ref, got, strict=True):
                if r.dtype.kind in "iu":
                    if not np.array_equal(r, g):
                        raise NpcSdkError(
                            f"{path}: ONNX output {name.name} differs from torch at batch {batch}"
                        )
                else:  # relative to the output's magnitude, absolute below 1 (float32 carries 7 digits)
                    worst = max(worst, float((np.abs(r - g) / np.maximum(np.abs(r), 1.0)).max()))
            if state is not None:
                state = (ref[5], ref[6])
    if worst > tol:
        raise NpcSdkError(f"{path}: ONNX outputs differ from torch by {worst:.3g} (> {tol:g})")
    return worst


def _observations(ckpt: dict[str, Any], count: int, seed: int) -> dict[str, np.ndarray]:
    """``count`` observations from the policy's own scene, under random commands (seeded)."""
    from npc_sdk.train.envs import make_env

    env = make_env(config_from_dict(ckpt["config"]))
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    visual, linear = [], []
    for _ in range(count):
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(len(ACTION_VECTORS))))
        visual.append(obs["visual"])
        linear.append(obs["linear"])
        if terminated or truncated:
            obs, _ = env.reset()
    return {"visual": np.stack(visual), "linear": np.stack(linear)}


def _quantize(
    report: ExportReport, ckpt: dict[str, Any], net: NavNet, path: Path, seed: int, q: Path
) -> None:
    """Static int8 (QDQ) quantization calibrated on observations from the policy's scene.

    Agreement and speed are measured on other observations than the calibration ones.
    """
    import onnxruntime as ort
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

    calib = _observations(ckpt, 256, seed)
    held_out = _observations(ckpt, 256, seed + 1)

    def feeds(data: dict[str, np.ndarray], rows: slice) -> dict[str, np.ndarray]:
        f = {"visual": data["visual"][rows], "linear": data["linear"][rows]}
        if net.recurrent:
            init = net.initial_state(len(f["visual"]))
            assert init is not None
            f.update({"h_in": init[0].numpy(), "c_in": init[1].numpy()})
        return f

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.batches = iter([feeds(calib, slice(i, i + 16)) for i in range(0, 256, 16)])

        def get_next(self):
            return next(self.batches, None)

    atomic_write(
        q,
        lambda tmp: quantize_static(
            str(path),
            str(tmp),
            Reader(),
            quant_format=QuantFormat.QDQ,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            # Per-channel weight scales: on the train_to_success policy greedy agreement went from
            # 12.5 % (one scale per tensor) to 93.6 %, mean logit error 0.07 (docs/benchmarks.md).
            per_channel=True,
        ),
    )
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    f32 = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    i8 = ort.InferenceSession(str(q), opts, providers=["CPUExecutionProvider"])
    test = feeds(held_out, slice(0, 256))
    a, logits_a = f32.run(["command", "logits"], test)
    b, logits_b = i8.run(["command", "logits"], test)
    top2 = np.sort(logits_a, axis=1)[:, -2:]
    decisive = top2[:, 1] - top2[:, 0] >= DECISIVE_MARGIN
    batch = feeds(held_out, slice(0, 128))

    def speed(sess) -> float:
        sess.run(None, batch)
        best = float("inf")
        for _ in range(3):
            t = time.perf_counter()
            sess.run(None, batch)
            best = min(best, time.perf_counter() - t)
        return best

    report.int8_path = str(q)
    report.int8_bytes = q.stat().st_size
    report.int8_agreement = float((a == b).mean())
    report.int8_speedup = speed(f32) / speed(i8)
    report.int8_mean_logit_error = float(np.abs(logits_a - logits_b).mean())
    report.int8_decisive_agreement = float((a == b)[decisive].mean()) if decisive.any() else 1.0
