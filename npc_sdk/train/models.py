"""The paper's network (section III-B, Figs. 2-4) as encoder -> core -> heads.

- Visual encoder (Fig. 2): conv 128 filters 4 x 4 stride 2, ReLU, conv 64 filters 2 x 2 stride 1, ReLU;
  the T stacked frames are its input channels. The ``compact`` encoder (for distilled students,
  ``npc-sdk distill``) strides down to a small map before the dense layer: conv 32 4 x 4 stride 2, conv
  32 3 x 3 stride 2 (6 x 6), 1,152 features instead of 10,816.
- Linear encoder: two dense ReLU layers of 30.
- Core: ``ff`` (Fig. 3) two dense ReLU layers of ``hidden`` units, or ``lstm`` (Fig. 4) 1 or 2 stacked
  LSTM layers of 128 whose state ``(h, c)`` is an explicit input and output.
- Heads: policy logits over the 6 commands, and the state value.

The trainer and the ONNX exporter both build the network from this module, so they cannot drift.
"""

from __future__ import annotations

import typing
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass

import torch
from torch import nn

from npc_sdk.runtime.contract import IMAGE_SIZE, NUM_COMMANDS
from npc_sdk.train.config import MODEL_ENCODERS

__all__ = [
    "ENCODERS",
    "FeedForwardCore",
    "ModelSpec",
    "NavNet",
    "RecurrentCore",
    "build_core",
    "model_cost",
    "select_commands",
]

ENCODERS = MODEL_ENCODERS
"""The visual encoders: the paper's (Fig. 2) and a compact one for distilled students."""

State = tuple[torch.Tensor, torch.Tensor]


@dataclass(frozen=True)
class ModelSpec:
    """Everything needed to rebuild a network (stored in checkpoints and model metadata)."""

    frames: int
    """T, the stacked frames (visual channels)."""
    linear_size: int
    """F, floats per linear frame (19, or 17 without the animation status)."""
    core: str = "ff"
    """``ff`` or ``lstm``."""
    hidden: int = 256
    """Width of the two dense layers of the ff core."""
    lstm_layers: int = 1
    lstm_size: int = 128
    encoder: str = "paper"
    """The visual encoder: ``paper`` (Fig. 2) or ``compact`` (:data:`ENCODERS`)."""

    def to_dict(self) -> dict:
        return asdict(self)


class VisualEncoder(nn.Module):
    def __init__(self, frames: int, kind: str = "paper") -> None:
        super().__init__()
        if kind == "paper":  # (filters, kernel, stride) per layer, and the side of the last map
            layers, side = ((128, 4, 2), (64, 2, 1)), (IMAGE_SIZE - 4) // 2 + 1 - 1  # 14, then 13
        elif kind == "compact":
            layers, side = ((32, 4, 2), (32, 3, 2)), ((IMAGE_SIZE - 4) // 2 + 1 - 3) // 2 + 1  # 14, then 6
        else:
            raise ValueError(f"encoder {kind!r}: expected one of {', '.join(ENCODERS)}")
        convs: list[nn.Module] = []
        channels = frames
        for filters, kernel, stride in layers:
            convs += [nn.Conv2d(channels, filters, kernel_size=kernel, stride=stride), nn.ReLU()]
            channels = filters
        self.net = nn.Sequential(*convs, nn.Flatten())
        self.out_features = channels * side * side

    def forward(self, visual: torch.Tensor) -> torch.Tensor:
        return self.net(visual)


class LinearEncoder(nn.Module):
    def __init__(self, in_features: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(in_features, 30), nn.ReLU(), nn.Linear(30, 30), nn.ReLU())
        self.out_features = 30

    def forward(self, linear: torch.Tensor) -> torch.Tensor:
        return self.net(linear)


@contextmanager
def _native_lstm() -> Iterator[None]:
    """A context running LSTMs on torch's native CPU kernels, not oneDNN's.

    On this project's 2-core Xeon, oneDNN's LSTM took 1.4 s for forward and backward of a 20-step
    rollout one step at a time (87 ms as one sequence) where the native kernels take 25 ms, and a
    batch-1 step 6 ms where they take 1.2 ms (docs/benchmarks.md). The feed-forward presets keep
    oneDNN, which is as fast or faster for their convolutions.
    """
    before = torch.backends.mkldnn.enabled
    torch.backends.mkldnn.enabled = False  # type: ignore[assignment]  # a module-level switch torch types as a descriptor
    try:
        yield
    finally:
        torch.backends.mkldnn.enabled = before


class FeedForwardCore(nn.Sequential):
    """The ``ff`` core (Fig. 3): two dense ReLU layers of ``hidden`` units; no state."""

    recurrent = False

    def __init__(self, features: int, hidden: int) -> None:
        super().__init__(nn.Linear(features, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.width = hidden

    @property
    def input_weight(self) -> torch.Tensor:
        return typing.cast(nn.Linear, self[0]).weight

    def initial_state(self, batch: int) -> None:
        return None

    def step(self, x: torch.Tensor, state: State | None) -> tuple[torch.Tensor, None]:
        """One decision of a batch: ``x`` [N, features]."""
        return self(x), None

    def sequence(self, x: torch.Tensor, state: State | None, dones: torch.Tensor) -> torch.Tensor:
        """A rollout of one agent, ``x`` [L, features]: each step on its own."""
        return self(x)


class RecurrentCore(nn.LSTM):
    """The ``lstm`` core (Fig. 4): ``layers`` stacked LSTM layers of ``size`` units whose state ``(h, c)``
    ([layers, N, size] each) is an explicit input and output. Runs on torch's native kernels."""

    recurrent = True

    def __init__(self, features: int, size: int, layers: int) -> None:
        super().__init__(features, size, num_layers=layers)
        self.width = size

    @property
    def input_weight(self) -> torch.Tensor:
        return typing.cast(torch.Tensor, self.weight_ih_l0)

    def initial_state(self, batch: int) -> State:
        shape = (self.num_layers, batch, self.hidden_size)
        return torch.zeros(shape), torch.zeros(shape)

    def step(self, x: torch.Tensor, state: State | None) -> tuple[torch.Tensor, State]:
        """One decision of a batch: ``x`` [N, features]; a missing ``state`` starts from zeros."""
        if state is None:
            state = self.initial_state(x.shape[0])
        with _native_lstm():
            out, state = self(x.unsqueeze(0), state)
        return out.squeeze(0), state

    def sequence(self, x: torch.Tensor, state: State | None, dones: torch.Tensor) -> torch.Tensor:
        """A rollout of one agent, ``x`` [L, features], from ``state``; the state resets after the steps
        marked in ``dones``. One LSTM call per stretch between episode ends (not one per step: the
        input projection then runs as one matrix product, and backward is one sequence)."""
        ends = [int(t) + 1 for t in torch.nonzero(dones[:-1]).flatten()]
        outs, start = [], 0
        with _native_lstm():
            for stop in [*ends, x.shape[0]]:
                out, state = self(x[start:stop].unsqueeze(1), state)
                outs.append(out[:, 0])
                state, start = self.initial_state(1), stop
        return torch.cat(outs)


def build_core(spec: ModelSpec, features: int) -> FeedForwardCore | RecurrentCore:
    """The core ``spec.core`` names, reading ``features`` inputs."""
    if spec.core == "ff":
        return FeedForwardCore(features, spec.hidden)
    if spec.core == "lstm":
        return RecurrentCore(features, spec.lstm_size, spec.lstm_layers)
    raise ValueError(f"core {spec.core!r}: expected 'ff' or 'lstm'")


class NavNet(nn.Module):
    """The policy and value network.

    ``forward(visual [N, T, 30, 30], linear [N, T*F], state)`` returns ``(logits [N, 6], value [N],
    state)``; ``state`` is ``(h, c)`` of shape ``[layers, N, 128]`` for the LSTM core and None for ff.
    """

    def __init__(self, spec: ModelSpec) -> None:
        super().__init__()
        if spec.core not in ("ff", "lstm"):
            raise ValueError(f"core {spec.core!r}: expected 'ff' or 'lstm'")
        self.spec = spec
        self.visual = VisualEncoder(spec.frames, spec.encoder)
        self.linear = LinearEncoder(spec.frames * spec.linear_size)
        self.core = build_core(spec, self.visual.out_features + self.linear.out_features)
        self._balance_branches()
        self.policy = nn.Linear(self.core.width, NUM_COMMANDS)
        self.value = nn.Linear(self.core.width, 1)
        # Small initial logits: a near-uniform policy, so early episodes explore every command.
        nn.init.orthogonal_(self.policy.weight, gain=0.01)
        nn.init.zeros_(self.policy.bias)
        nn.init.orthogonal_(self.value.weight, gain=1.0)
        nn.init.zeros_(self.value.bias)

    def _balance_branches(self) -> None:
        """Initialise the core's input weights by each branch's own fan-in.

        The concatenated input has 10,816 visual features and 30 linear ones; torch's default init
        draws every column from U(±1/sqrt(10,846)), so at the start the linear branch (goal direction
        and distance: what the first decisions hinge on) moved the core's units about 10x less than
        the visual one, and the policy stayed near uniform for hundreds of episodes (the LSTM's default,
        U(±1/sqrt(128)) for every column, is as lopsided). Drawing each branch's columns from
        U(±1/sqrt(its width)) gives both a similar say. The layers and their sizes are the paper's;
        only the starting weights change.
        """
        nv, nl = self.visual.out_features, self.linear.out_features
        w = self.core.input_weight
        with torch.no_grad():
            w[:, :nv].uniform_(-(nv**-0.5), nv**-0.5)
            w[:, nv:].uniform_(-(nl**-0.5), nl**-0.5)

    @property
    def recurrent(self) -> bool:
        return self.core.recurrent

    def initial_state(self, batch: int) -> State | None:
        return self.core.initial_state(batch)

    def features(self, visual: torch.Tensor, linear: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.visual(visual), self.linear(linear)], dim=-1)

    def forward(
        self, visual: torch.Tensor, linear: torch.Tensor, state: State | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, State | None]:
        x, state = self.core.step(self.features(visual, linear), state)
        return self.policy(x), self.value(x).squeeze(-1), state

    def forward_sequence(
        self, visual: torch.Tensor, linear: torch.Tensor, state: State | None, dones: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A rollout of L steps of one agent ([L, T, 30, 30], [L, T*F]).

        The LSTM state resets after the steps marked in ``dones``.
        """
        h = self.core.sequence(self.features(visual, linear), state, dones)
        return self.policy(h), self.value(h).squeeze(-1)


def model_cost(net: NavNet) -> dict[str, int]:
    """The network's parameters and its floating-point operations per decision (one NPC, one step:
    a multiply and an add count two), from its layers' shapes."""
    flops = 0

    def count(module: nn.Module, inputs, output) -> None:
        nonlocal flops
        if isinstance(module, nn.Conv2d):
            k = module.kernel_size[0] * module.kernel_size[1] * module.in_channels // module.groups
            flops += 2 * output.numel() * k
        elif isinstance(module, nn.Linear):
            flops += 2 * module.in_features * module.out_features * (output.numel() // module.out_features)
        elif isinstance(module, nn.LSTM):
            for layer in range(module.num_layers):
                width = module.input_size if layer == 0 else module.hidden_size
                flops += 2 * 4 * module.hidden_size * (width + module.hidden_size)

    hooks = [
        m.register_forward_hook(count)
        for m in net.modules()
        if isinstance(m, (nn.Conv2d, nn.Linear, nn.LSTM))
    ]
    try:
        spec = net.spec
        with torch.no_grad():
            net(
                torch.zeros(1, spec.frames, IMAGE_SIZE, IMAGE_SIZE),
                torch.zeros(1, spec.frames * spec.linear_size),
                net.initial_state(1),
            )
    finally:
        for h in hooks:
            h.remove()
    return {"parameters": int(sum(p.numel() for p in net.parameters())), "flops": int(flops)}


def select_commands(logits: torch.Tensor, greedy: bool, generator: torch.Generator | None) -> torch.Tensor:
    """One command per row of ``logits`` [N, 6]: the most likely, or one drawn from their softmax with
    ``generator``. The worker, the evaluation and the imitation all choose through it."""
    if greedy:
        return logits.argmax(-1)
    return torch.multinomial(torch.softmax(logits, -1), 1, generator=generator)[:, 0]
