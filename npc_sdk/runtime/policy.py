"""OnnxPolicy: an exported npc-sdk policy in onnxruntime, with its contract checked.

The contract travels in the model's metadata (``spec/onnx.md``). Loading refuses a model whose contract
major version differs from this runtime's, names both versions, and checks every tensor's name, dtype
and shape before each run, since onnxruntime does not always.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from npc_sdk.errors import ContractError, InputError
from npc_sdk.runtime.contract import (
    CONTRACT_VERSION,
    IMAGE_SIZE,
    LINK_KINDS,
    METADATA_KEYS,
    NUM_COMMANDS,
    TensorNames,
    linear_size,
)
from npc_sdk.runtime.route import RouteParams
from npc_sdk.validation import parse_json_text

__all__ = ["OnnxPolicy", "PolicyContract", "contract_from_metadata"]


@dataclass(frozen=True)
class PolicyContract:
    """What a model's metadata says about the observation and the commands it expects."""

    version: str
    frame_stack: int
    linear_size: int
    animation_status: bool
    decision_interval: float
    recurrent: bool
    lstm_layers: int
    lstm_size: int
    metadata: dict[str, str]
    route: RouteParams | None = None
    """The route parameters of a route-guided policy (its ``route`` metadata); None for the others."""

    def json(self, key: str) -> Any:
        return json.loads(self.metadata[key])


def _major(version: str) -> int:
    try:
        return int(version.split(".")[0])
    except ValueError:
        return -1


def contract_from_metadata(meta: dict[str, str], path: str, *, route_support: bool = True) -> PolicyContract:
    """The contract that a model's metadata strings (``spec/onnx.md``) carry, each field checked: a bad
    one is a ContractError naming ``path`` and the field. ``OnnxPolicy`` reads it from the model; a
    golden-vector replay from the model's ``X.npc.json`` sidecar."""
    missing = [k for k in METADATA_KEYS if k not in meta]
    if missing:
        raise ContractError(f"{path}: not an npc-sdk policy (metadata lacks {', '.join(missing)})")
    version = meta["contract_version"]
    if _major(version) != _major(CONTRACT_VERSION):
        raise ContractError(
            f"{path}: contract version {version} is incompatible with this runtime's "
            f"{CONTRACT_VERSION} (major versions differ); re-export the policy with a matching npc-sdk"
        )
    try:  # strict JSON, as every other document: duplicate keys, NaN and Infinity are refused
        model = parse_json_text(meta["model"])
        observation = parse_json_text(meta["observation"])
        route_meta = parse_json_text(meta["route"]) if "route" in meta else None
    except ValueError as e:
        raise ContractError(f"{path}: metadata is not valid JSON ({e})") from None
    if (
        not isinstance(observation, dict)
        or isinstance(observation.get("linear_size"), bool)
        or not isinstance(observation.get("linear_size"), int)
    ):
        raise ContractError(
            f"{path}: metadata observation is {meta['observation'][:80]!r}, expected an object "
            "with an integer linear_size"
        )
    frame_stack, interval = _checked_numbers(meta, model, path)
    route = None
    if route_meta is not None:
        if not route_support:
            raise ContractError(
                f"{path}: a route-guided policy (contract {version}, metadata 'route'); this "
                "host has no route tracking: give it routes (npc_sdk.runtime.route, contract >= 1.1) "
                "or use a policy without route guidance"
            )
        kinds = route_meta.pop("link_kinds", list(LINK_KINDS)) if isinstance(route_meta, dict) else None
        if kinds != list(LINK_KINDS):
            raise ContractError(
                f"{path}: metadata route.link_kinds is {kinds!r}, expected {list(LINK_KINDS)}"
            )
        route = RouteParams.from_dict(route_meta, file=path)
    contract = PolicyContract(
        version=version,
        frame_stack=frame_stack,
        linear_size=int(observation["linear_size"]),
        animation_status=meta["animation_status"] == "true",
        decision_interval=interval,
        recurrent=model["core"] == "lstm",
        lstm_layers=int(model.get("lstm_layers", 1)),
        lstm_size=int(model.get("lstm_size", 128)),
        metadata=meta,
        route=route,
    )
    expected_size = linear_size(contract.animation_status, route is not None)
    if contract.linear_size != expected_size:
        raise ContractError(
            f"{path}: metadata observation.linear_size is {contract.linear_size}, expected "
            f"{expected_size} for animation_status={contract.animation_status} and "
            f"route={'yes' if route is not None else 'no'}"
        )
    return contract


def _checked_numbers(meta: dict[str, str], model: object, path: str) -> tuple[int, float]:
    """frame_stack and decision_interval from the metadata, and the controller parameters and
    animation graph it carries, each checked: a bad one is a ContractError naming the field."""
    from npc_sdk.anim_graph import parse_graph
    from npc_sdk.errors import NpcSdkError
    from npc_sdk.runtime.controller import ControllerParams

    try:
        frame_stack = int(meta["frame_stack"])
    except ValueError:
        frame_stack = 0
    if not 1 <= frame_stack <= 64:
        raise ContractError(f"{path}: metadata frame_stack is {meta['frame_stack']!r}, expected 1..64")
    try:
        interval = float(meta["decision_interval"])
    except ValueError:
        interval = math.nan
    if not (math.isfinite(interval) and 0 < interval <= 10):
        raise ContractError(
            f"{path}: metadata decision_interval is {meta['decision_interval']!r}, "
            "expected seconds in (0, 10]"
        )
    if not isinstance(model, dict) or model.get("core") not in ("ff", "lstm"):
        raise ContractError(f"{path}: metadata model is {model!r}, expected an object with core ff or lstm")
    for key, parse in (
        ("controller_params", lambda d: ControllerParams.from_dict(d, file="controller_params")),
        ("anim_graph", lambda d: parse_graph(d, file="anim_graph")),
    ):
        try:
            document = parse_json_text(meta[key])
        except ValueError as e:
            raise ContractError(f"{path}: metadata {key}: not valid JSON ({e})") from None
        try:
            parse(document)
        except (NpcSdkError, TypeError) as e:  # the error names the field: "{key}: $.path: ..."
            raise ContractError(f"{path}: metadata {e}") from None
    return frame_stack, interval


class OnnxPolicy:
    """An exported policy.

    Args:
        path: the ``.onnx`` file.
        threads: onnxruntime intra-op threads (set explicitly: the default takes every core).
        route_support: whether the host tracks routes (``NpcGroup`` does). A route-guided model (one
            with ``route`` metadata) is refused with a :class:`ContractError` by a host without.
    """

    def __init__(self, path: str | Path, threads: int = 1, *, route_support: bool = True) -> None:
        import onnxruntime as ort

        if not isinstance(path, (str, Path)) or not str(path):
            raise ContractError(f"model path is {path!r}, expected the path of a .onnx file")
        if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= 256:
            raise InputError(
                f"threads is {threads!r}, expected an integer in 1..256 (onnxruntime intra-op threads)"
            )
        self.path = Path(path)
        if not self.path.exists():
            raise ContractError(f"{self.path}: no such model file")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types for unreadable models
            raise ContractError(f"{self.path}: not a loadable ONNX model ({e})") from e
        meta = dict(self.session.get_modelmeta().custom_metadata_map)
        self.contract = contract_from_metadata(meta, str(self.path), route_support=route_support)
        frame_stack = self.contract.frame_stack
        expected_in = TensorNames.INPUTS_LSTM if self.contract.recurrent else TensorNames.INPUTS_FF
        expected_out = TensorNames.OUTPUTS_LSTM if self.contract.recurrent else TensorNames.OUTPUTS_FF
        names_in = tuple(i.name for i in self.session.get_inputs())
        names_out = tuple(o.name for o in self.session.get_outputs())
        if names_in != expected_in or names_out != expected_out:
            raise ContractError(
                f"{self.path}: tensors {names_in} -> {names_out}, expected {expected_in} -> {expected_out}"
            )
        self._outputs = list(names_out)
        shapes = {i.name: i.shape for i in self.session.get_inputs()}
        want = {
            TensorNames.VISUAL: (frame_stack, IMAGE_SIZE, IMAGE_SIZE),
            TensorNames.LINEAR: (frame_stack * self.contract.linear_size,),
        }
        for name, dims in want.items():
            got = tuple(shapes[name][1:])
            if any(isinstance(g, int) and g != w for g, w in zip(got, dims, strict=False)) or len(got) != len(
                dims
            ):
                raise ContractError(
                    f"{self.path}: input {name} has shape {shapes[name]}, but the metadata (frame_stack "
                    f"{frame_stack}, linear_size {self.contract.linear_size}) asks for (N, "
                    f"{', '.join(map(str, dims))})"
                )

    @property
    def recurrent(self) -> bool:
        return self.contract.recurrent

    def initial_state(self, batch: int) -> tuple[np.ndarray, np.ndarray] | None:
        if not self.recurrent:
            return None
        shape = (self.contract.lstm_layers, batch, self.contract.lstm_size)
        return np.zeros(shape, np.float32), np.zeros(shape, np.float32)

    def _check(self, name: str, a: np.ndarray, shape: tuple[int, ...], values: bool = True) -> None:
        if not isinstance(a, np.ndarray) or a.dtype != np.float32:
            raise InputError(
                f"{name}: expected a float32 numpy array, got {getattr(a, 'dtype', type(a).__name__)}"
            )
        if a.shape != shape:
            raise InputError(f"{name}: shape {a.shape}, expected {shape}")
        if values and not np.isfinite(a).all():
            raise InputError(f"{name}: holds NaN or infinite values")

    def run(
        self,
        visual: np.ndarray,
        linear: np.ndarray,
        state: tuple[np.ndarray, np.ndarray] | None = None,
        *,
        check_values: bool = True,
    ) -> dict[str, np.ndarray]:
        """One batched decision. Returns every output by name (``spec/onnx.md``).

        Dtypes and shapes are always checked. ``check_values=False`` skips the scan of every input
        value for NaN and infinity, for callers that built the inputs from values they validated
        (``NpcGroup``: that scan was 2 % of a 128-NPC decision).
        """
        c = self.contract
        n = visual.shape[0] if isinstance(visual, np.ndarray) and visual.ndim == 4 else -1
        if n < 1:
            raise InputError(
                f"visual: shape {getattr(visual, 'shape', None)}, expected (N, {c.frame_stack}, "
                f"{IMAGE_SIZE}, {IMAGE_SIZE}) with N >= 1"
            )
        self._check("visual", visual, (n, c.frame_stack, IMAGE_SIZE, IMAGE_SIZE), check_values)
        self._check("linear", linear, (n, c.frame_stack * c.linear_size), check_values)
        feeds = {TensorNames.VISUAL: visual, TensorNames.LINEAR: linear}
        if c.recurrent:
            if state is None:
                state = self.initial_state(n)
            assert state is not None
            shape = (c.lstm_layers, n, c.lstm_size)
            self._check("h_in", state[0], shape, check_values)
            self._check("c_in", state[1], shape, check_values)
            feeds[TensorNames.H_IN], feeds[TensorNames.C_IN] = state
        out = dict(zip(self._outputs, self.session.run(self._outputs, feeds), strict=True))
        if not all(np.isfinite(v).all() for v in out.values() if v.dtype.kind == "f"):
            raise ContractError(f"{self.path}: the model produced NaN or infinite outputs")
        cmd = out[TensorNames.COMMAND]
        if (
            cmd.min(initial=0) < 0
            or cmd.max(initial=0) >= NUM_COMMANDS
            or not math.isfinite(float(cmd.sum()))
        ):
            raise ContractError(f"{self.path}: command outside 0..{NUM_COMMANDS - 1}")
        return out
