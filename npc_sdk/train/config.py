"""Training configuration: typed dataclasses, the Table I presets, strict YAML/TOML loading.

A config file holds any subset of the sections below; it overrides the chosen preset field by field.
Every unknown key or mistyped value is a :class:`~npc_sdk.errors.ConfigError` naming the file and the
JSON path of the field. The resolved config is saved in every run directory.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from npc_sdk.errors import ConfigError
from npc_sdk.io import atomic_write_text
from npc_sdk.runtime.contract import DEFAULT_ALPHA, DEFAULT_MAX_RANGE, FRAME_STACK_FF, FRAME_STACK_LSTM
from npc_sdk.task_params import (
    DEFAULT_MAX_DECISIONS,
    DEFAULT_TICKS_PER_DECISION,
    DEFAULT_TIME_LIMIT_FACTOR,
    PROP_CODES,
    PROP_LAYOUTS,
    ROUTE_SOURCES,
    TASK_DEFAULTS,
)
from npc_sdk.validation import FieldChecker, describe, parse_json_text

__all__ = [
    "EVAL_AGENTS",
    "PRESETS",
    "TABLE_I_PRESETS",
    "TRAIN_BACKENDS",
    "A3CConfig",
    "CurriculumConfig",
    "DistillConfig",
    "EnvConfig",
    "ModelConfig",
    "PretrainConfig",
    "TrainConfig",
    "config_from_dict",
    "load_config",
]


_INT_MAX = 2**31 - 1
"""The largest value of an integer field that says none."""
MODEL_CORES = ("ff", "lstm")
"""The network cores (``model.core``)."""
MODEL_ENCODERS = ("paper", "compact")
"""The visual encoders of ``npc_sdk.train.models``: the paper's (Fig. 2) and a compact one."""
OPTIMIZERS = ("adam", "rmsprop")
"""The shared optimizers (``a3c.optimizer``)."""


def _int(default: int, hi: int = _INT_MAX, *, lo: int = 0) -> Any:
    """An integer field in [lo, hi]. The upper bounds keep a run within a machine (memory, time):
    envs_per_worker 100000 or hidden 2**31 - 1 passed once and then exhausted memory."""
    return field(default=default, metadata={"range": (lo, hi)})


def _real(default: float, hi: float = math.inf, *, positive: bool = False) -> Any:
    """A finite number field in [0, hi], or (0, hi] when ``positive``."""
    return field(default=default, metadata={"range": (0.0, hi), "lo_open": positive})


def _fraction(default: float) -> Any:
    """A share or a probability: a number in [0, 1]."""
    return _real(default, 1.0)


def _choice(default: str, choices: tuple[str, ...]) -> Any:
    """A name among ``choices``."""
    return field(default=default, metadata={"choices": choices})


@dataclass
class EnvConfig:
    """The environment every worker trains in."""

    scene: str = "city"
    """Scene file, or a bundled scene name (city, playground)."""
    frame_stack: int = _int(FRAME_STACK_FF, 16, lo=1)
    """T, frames stacked in the observation (4 for FF, 8 for LSTM presets)."""
    animation_status: bool = True
    """Include S_t = (g_t, h_t) in the observation (False for VAR1)."""
    ticks_per_decision: int = _int(DEFAULT_TICKS_PER_DECISION, 600, lo=1)
    """Physics ticks of 1/60 s a command is repeated for (one decision every 0.1 s)."""
    max_decisions: int = _int(DEFAULT_MAX_DECISIONS, 100_000, lo=1)
    """Decisions before an episode is truncated."""
    time_limit_factor: float = _real(DEFAULT_TIME_LIMIT_FACTOR, 1000.0)
    """Truncate sooner: after this many times the decisions the shortest path needs, plus 5 s (0: off)."""
    alpha: float = _real(DEFAULT_ALPHA, 100.0)
    """Per-decision penalty of Eq. 2."""
    max_range: float = _real(DEFAULT_MAX_RANGE, 1000.0, positive=True)
    """Range (m) of the visual sensor's rays."""
    hard_max_distance: float = _real(TASK_DEFAULTS.hard_max_distance, 1000.0, positive=True)
    """Hard goals lie within this straight-line distance (m) of the spawn."""
    hard_max_path: float = _real(TASK_DEFAULTS.hard_max_path, 5000.0, positive=True)
    """...and within this walking distance (m) along the walkable graph."""
    random_obstacles: int = _int(0, 64)
    """Obstacle boxes placed at random per training episode (the test phase uses its own)."""
    route: bool = False
    """Route-guided observation: each linear frame carries the route fields after L_t (level 0, the
    route planned on the static scene; spec/route.md). False for the Table I presets."""
    route_props: int = _int(0, 16)
    """Props placed per training episode on the route's ground cells, which the route does not know
    (needs ``route``)."""
    route_replan: bool = False
    """On ``off_route``, the env plans a new route from where the character stands, as a host answers
    the flag (needs ``route``; the route still does not know the props)."""
    start_anywhere: float = _fraction(0.0)
    """Share of easy and hard training tasks that start on any open floor (upper floors and roofs
    included) instead of the scene's spawn regions, so that going down is learnt."""
    prop_layout: str = _choice("route", PROP_LAYOUTS)
    """Where the props stand: ``route`` (on the route's ground cells, the shipped policy's rule),
    ``choke``, ``cluster``, ``wall``, ``mixed`` (each prop one of those four), ``choke_cluster``,
    ``block`` or ``any`` (each prop one of all five kinds) (``sim_reference.routes.place_props``)."""
    prop_codes: list[str] = field(default_factory=lambda: ["obstacle"], metadata={"choices": PROP_CODES})
    """Object codes the props are seen as, one drawn per prop: ``obstacle``, ``wall``, ``building``."""
    code_variation: float = _fraction(0.0)
    """Share of training episodes whose rays report another host's object coding
    (``sim_reference.env.HOST_CODINGS``: slabs as buildings, stairs as platforms, ...)."""
    route_source: str = _choice("sdk", ROUTE_SOURCES)
    """Where the routes come from: ``sdk`` (the walk graph), ``recast`` (a Recast/Detour NavMesh of the
    scene, baked at the character's radius with off-mesh links) or ``mixed`` (each episode either)."""
    scenes: list[str] = field(default_factory=list)
    """More scenes to train on besides ``scene`` (files, bundled names, ``city:SEED`` for a generated
    city or ``KIND:SEED`` for a generated level): each training episode is played in one of them all,
    drawn at random. The test phase uses ``scene`` (or ``npc-sdk eval --scene``)."""
    scene_share: float = _fraction(0.0)
    """With ``scenes``: the share of training episodes played in ``scene``, the others sharing the rest
    evenly; 0: every scene alike."""


@dataclass
class ModelConfig:
    """The network (``npc_sdk.train.models``)."""

    core: str = _choice("ff", MODEL_CORES)
    """``ff`` (Fig. 3) or ``lstm`` (Fig. 4)."""
    hidden: int = _int(256, 4096, lo=1)
    """Width of the FF core's two dense layers."""
    lstm_layers: int = _int(1, 8, lo=1)
    """Stacked LSTM layers (1 for VAR2, 2 for VAR3)."""
    lstm_size: int = _int(128, 4096, lo=1)
    """Units per LSTM layer."""
    encoder: str = _choice("paper", MODEL_ENCODERS)
    """The visual encoder: ``paper`` (Fig. 2), or ``compact`` (strided down to 6 x 6 before the dense
    layer; distilled students)."""


@dataclass
class A3CConfig:
    """A3C (Mnih et al. 2016) with asynchronous Hogwild updates."""

    workers: int = _int(0, 256)
    """Worker processes; 0 means one per core."""
    envs_per_worker: int = _int(1, 64, lo=1)
    """Envs each worker steps in lockstep, their commands picked by one batched forward pass (each
    update covers that many rollouts). 1 is textbook A3C. 4 plays 1.7x the decisions per second on a
    CPU but makes a quarter of the updates per episode: on the city's easy stage it had not reached 50 %
    after 1,200-1,700 episodes where 1 got there in 800-1,100 (docs/benchmarks.md)."""
    n_steps: int = _int(20, 10_000, lo=1)
    """Rollout length for the n-step returns."""
    gamma: float = _fraction(0.99)
    """Discount factor."""
    gae_lambda: float = _fraction(1.0)
    """GAE lambda; 1.0 gives plain n-step returns."""
    entropy_coef: float = 0.001
    """Weight of the entropy bonus. 0.001, not A3C's usual 0.01: on the city's hard tasks, 0.01 pulled
    the policy back to uniform (entropy 1.789 of ln 6 = 1.792) and agents drifted away from the goal;
    0.001 let them close in (docs/benchmarks.md)."""
    value_coef: float = 0.5
    """Weight of the value loss."""
    lr: float = _real(2e-4, 1.0, positive=True)
    """Learning rate of the shared optimizer. With the branch-balanced initialisation of the core
    (``npc_sdk.train.models``), one worker on easy tasks reached 98 % success (moving 100) by episode
    1,000 at 3e-4, then fell back to 18 %; at 1e-4 it reached 94 % by episode 1,800, then 68 %
    (docs/benchmarks.md). 2e-4 sits between the two."""
    optimizer: str = _choice("adam", OPTIMIZERS)
    """``adam`` or ``rmsprop``, with statistics shared by all workers."""
    reward_scale: float = _real(0.1, positive=True)
    """The learner multiplies rewards by this (the env's reward stays Eq. 2): the +100 of a goal touch
    becomes 10, so value targets stay small next to the policy gradient that shares the network."""
    path_shaping: float = 0.0
    """Weight of a potential-based shaping term (Ng et al. 1999) added to the learner's reward:
    ``w * (d_t - gamma * d_t+1)``, with ``d`` the walkable graph's path cost to the goal (0 at the
    goal). It pays for progress along the way to the goal, where Eq. 2 pays only for closing the
    straight-line distance (which a wall under a roof goal stops); being potential-based, it leaves
    the optimal policy unchanged. The env's reward, the observation's ``r_t`` and the reported
    returns stay Eq. 2. 0 turns it off (the paper's reward alone)."""
    max_grad_norm: float = _real(40.0, positive=True)
    """Gradient clipping (global L2 norm) per worker update."""
    gradient_density: float = _real(0.003, 1.0, positive=True)
    """Ray backend only: the share of its gradient's entries an actor sends the learner per rollout,
    the largest by magnitude; the rest is carried into its next gradient (error feedback, as in Deep
    Gradient Compression, Lin et al. 2018), so no part of a gradient is dropped, only delayed. At 0.003
    a base or guided gradient travels as 0.07 MB instead of 11.6 MB, small enough for Ray to return it
    inline, and the learner absorbs it for a fraction of the cost (docs/training-at-scale.md). 1 sends
    it whole; the local backend, whose workers update the shared model in place, ignores it."""
    torch_threads: int = _int(1, 64, lo=1)
    """Torch threads per worker (1 avoids oversubscribing the cores)."""


@dataclass
class CurriculumConfig:
    """The two-step curriculum of section III-F."""

    easy_radius: float = _real(TASK_DEFAULTS.easy_radius, 1000.0, positive=True)
    """Easy goals lie within this distance (m)."""
    easy_threshold: float = _fraction(0.5)
    """Move to hard tasks when the moving-average success reaches this."""
    hard_threshold: float = _fraction(0.9)
    """Stop when the moving-average success on hard tasks reaches this."""
    easy_on_structures: float = _fraction(TASK_DEFAULTS.easy_on_structures)
    """Share of easy goals that stand on a structure (roof, ramp, stairs, platform), the spawn on open
    ground within ``easy_radius``: the paper places its targets "in one of the buildings". Without
    them no easy task asked for a climb, and hard-stage agents stopped at the wall below the goal."""
    hard_jump_share: float = _fraction(TASK_DEFAULTS.hard_jump_share)
    """Share of hard training tasks drawn among goals whose path takes a jump up (jumping stairs, a
    ledge); 0 keeps the natural share (~7 % of the city's hard tasks). The test phase never uses it."""
    upper_share: float = _fraction(0.0)
    """Share of the hard stage's episodes that start on an upper floor or a roof with a goal below or
    across (``upper`` tasks), so that going down is learnt; they count towards the budget, not the
    hard moving average."""
    easy_review: float = _fraction(0.2)
    """Share of the hard stage's episodes that are easy ones again (the paper's conclusion: "a training
    strategy that combines easy and difficult episodes"). They count towards the budget, not the hard
    moving average."""
    window: int = _int(100, 100_000, lo=1)
    """Episodes in the moving average."""
    max_episodes: int = _int(6000, 10_000_000, lo=1)
    """Episode budget of the whole run."""


@dataclass
class PretrainConfig:
    """Imitation of the A* baseline before A3C (``npc_sdk.train.imitation``): behaviour cloning from
    its episodes, then DAgger rounds. Off while both episode counts are 0."""

    hard_episodes: int = _int(0, 100_000)
    """A* episodes on hard tasks to clone."""
    easy_episodes: int = _int(0, 100_000)
    """A* episodes on easy tasks to clone."""
    upper_episodes: int = _int(0, 100_000)
    """A* episodes on ``upper`` tasks (a start on an upper floor or a roof) to clone."""
    epochs: int = _int(4, 1000, lo=1)
    """Passes over the A* samples."""
    dagger_rounds: int = _int(0, 100)
    """DAgger rounds after the cloning."""
    dagger_episodes: int = _int(60, 100_000, lo=1)
    """Hard episodes the network plays (and A* labels) per round."""
    dagger_beta: float = _fraction(0.3)
    """Chance per decision that A*'s command is played instead of the network's in those episodes."""
    dagger_epochs: int = _int(2, 1000)
    """Passes over all the samples after each round."""
    lr: float = _real(3e-4, 1.0, positive=True)
    """Adam's learning rate for the fits."""
    mirror: bool = True
    """Show half of each fitting batch mirrored left to right, turns swapped (``imitation.mirror``)."""
    replay_coef: float = 0.0
    """During A3C, each update also adds this times the cross-entropy of the policy against A*'s
    commands on ``replay_batch`` samples drawn from the pretraining's labelled states (kept in
    ``RUN/demos/``): the demonstrations stay in the loss, as in DQfD (Hester et al. 2018), so the
    policy gradient refines the imitation rather than forgetting it. 0: off."""
    replay_batch: int = _int(32, 4096, lo=1)
    """Samples of the labelled states per update (with ``replay_coef``)."""
    teacher_turn_tolerance: float = _real(0.2, 3.14159, positive=True)
    """Heading error (rad) under which the teacher says ``forward`` rather than turn
    (``AStarAgent.turn_tolerance``)."""
    teacher_smooth: bool = False
    """The teacher follows its path string-pulled on flat runs, not cell by cell
    (``AStarAgent.smooth``)."""
    teacher_route_weight: float = _real(0.0, 100.0)
    """The teacher keeps to the episode's route where it is free: metres of cost per metre of distance
    from it for each cell its path enters (``AStarAgent.route_weight``). 0: the cheapest path, wherever
    it runs."""
    after_init: bool = False
    """With ``init`` (``npc-sdk train --init``), run this imitation on top of the given weights too (its
    A* episodes, cloning and DAgger rounds start from them; the labelled states are replayed as
    ``replay_coef`` says) rather than skipping it: a policy carried on to a new training mix. Off: a
    fine-tune goes straight to A3C."""

    @property
    def enabled(self) -> bool:
        return self.hard_episodes + self.easy_episodes + self.upper_episodes > 0


@dataclass
class TrainConfig:
    """A whole training run."""

    preset: str = "base"
    seed: int = _int(0, 2**31 - 1)
    env: EnvConfig = field(default_factory=EnvConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    a3c: A3CConfig = field(default_factory=A3CConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    checkpoint_every: int = _int(100, 1_000_000, lo=1)
    """Write a checkpoint every this many episodes (and at the end)."""
    init: str = ""
    """Weights to start from (``npc-sdk train --init``): an exported policy (``.onnx``), a checkpoint or
    a run directory. The pretraining and its replay are skipped, and the curriculum starts at its hard
    stage: fine-tuning a trained policy, e.g. on one level. Empty: from scratch."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def resolved_workers(self) -> int:
        return self.a3c.workers or (
            len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        )

    def save(self, path: str | Path) -> Path:
        return atomic_write_text(path, json.dumps(self.to_dict(), indent=2) + "\n")


def _preset(name: str, **changes: dict[str, Any]) -> TrainConfig:
    c = TrainConfig(preset=name)
    for section, values in changes.items():
        setattr(c, section, dataclasses.replace(getattr(c, section), **values))
    return c


PRESETS: dict[str, TrainConfig] = {
    # Table I: Base = FF with the animation status; VAR1 = FF without it; VAR2 = LSTM, one layer;
    # VAR3 = LSTM, two layers of 128, visual sequence of 8 (section III-B). LSTM presets stack 8 frames.
    "base": _preset("base"),
    "var1": _preset("var1", env={"animation_status": False}),
    "var2": _preset("var2", env={"frame_stack": FRAME_STACK_LSTM}, model={"core": "lstm", "lstm_layers": 1}),
    "var3": _preset("var3", env={"frame_stack": FRAME_STACK_LSTM}, model={"core": "lstm", "lstm_layers": 2}),
    # The product's default: Base's network and sensors plus the route fields, trained with 3 props on
    # every route and 4 random boxes beside it, a quarter of the hard tasks up jumping stairs or a
    # ledge; imitation of A* that knows the boxes and keeps to the route where it is free (privileged
    # teacher, DAgger), then A3C past the curriculum's usual 90 %. The shipped policy's exact config
    # is npc_sdk/policies/guided-train.json.
    "guided": _preset(
        "guided",
        env={"route": True, "route_props": 3, "random_obstacles": 4, "route_replan": True},
        a3c={"lr": 3e-5},
        curriculum={
            "easy_review": 0.1,
            "max_episodes": 5200,  # + 760 imitation episodes: 5,960
            "hard_threshold": 0.97,
            "hard_jump_share": 0.25,
        },
        pretrain={
            "hard_episodes": 300,
            "easy_episodes": 60,
            "epochs": 4,
            "dagger_rounds": 4,
            "dagger_episodes": 100,
            "dagger_beta": 0.2,
            "dagger_epochs": 2,
            "replay_coef": 1.0,
            "teacher_route_weight": 0.5,
            "teacher_smooth": True,
        },
    ),
}
TABLE_I_PRESETS = tuple(name for name, preset in PRESETS.items() if not preset.env.route)
"""The paper's configurations, Table I (the reproduction): the presets without a route; the route-guided
ones are the product's."""
TRAIN_BACKENDS = ("local", "ray")
"""Where training's rollout workers run: forked processes on this machine, or Ray actors."""
EVAL_AGENTS = ("policy", "astar", "astar-stale")
"""Who plays a test phase (``npc_sdk.train.evaluate``): a trained policy, A* that knows every obstacle
and prop, or the same follower on the stale route."""


def bound(key: str) -> int | float:
    """The largest value of config field ``key``, a dotted path from the top (``seed``,
    ``a3c.workers``, ``env.route_props``): the CLI's flags that set one share it, so a flag and its
    config field refuse the same values."""
    obj: Any = TrainConfig
    *sections, name = key.split(".")
    for section in sections:
        obj = {f.name: f for f in fields(obj)}[section].default_factory
    spec = {f.name: f for f in fields(obj)}.get(name)
    if spec is None or "range" not in spec.metadata:
        raise KeyError(f"config field {key!r} has no range")
    return spec.metadata["range"][1]


_MAY_BE_EMPTY = {"init"}
"""String fields whose empty value means "none" (``init``: from scratch)."""
_MAX_LIST = 64
"""Entries of a list field (``env.scenes``) at most."""


def _apply(obj: Any, data: Any, path: str, c: FieldChecker) -> None:
    """Set the fields of ``obj`` that ``data`` holds, each checked against its type and the range or
    choices in its metadata."""
    specs = {f.name: f for f in fields(obj)}
    d = c.obj(data, path, required=(), optional=tuple(specs))
    for key, value in d.items():
        p = f"{path}.{key}"
        current = getattr(obj, key)
        meta = specs[key].metadata
        if dataclasses.is_dataclass(current):
            _apply(current, value, p, c)
            continue
        if isinstance(current, list):  # a list of strings (scenes)
            if not isinstance(value, list) or len(value) > _MAX_LIST:
                raise c.fail(p, f"is {describe(value)}", f"a list of at most {_MAX_LIST} strings")
            items = [c.string(v, f"{p}[{i}]") for i, v in enumerate(value)]
            names = meta.get("choices")
            if names is not None:
                if not items:
                    raise c.fail(p, "is empty", "a list of one or more of " + ", ".join(names))
                for i, v in enumerate(items):
                    if v not in names:
                        raise c.fail(f"{p}[{i}]", f"is {describe(v)}", "one of " + ", ".join(names))
            setattr(obj, key, items)
        elif isinstance(current, bool):
            setattr(obj, key, c.boolean(value, p))
        elif isinstance(current, int):
            lo, hi = meta.get("range", (0, _INT_MAX))
            setattr(obj, key, c.integer(value, p, lo, hi))
        elif isinstance(current, float):
            lo, hi = meta.get("range", (0.0, math.inf))
            setattr(obj, key, c.number(value, p, lo, hi, lo_open=meta.get("lo_open", False)))
        elif key in _MAY_BE_EMPTY and value == "":
            setattr(obj, key, "")
        else:
            text = c.string(value, p)
            choices = meta.get("choices")
            if choices and text not in choices:
                raise c.fail(p, f"is {describe(value)}", "one of " + ", ".join(choices))
            setattr(obj, key, text)


def load_config(
    path: str | Path | None = None, preset: str = "base", overrides: dict[str, Any] | None = None
) -> TrainConfig:
    """The ``preset``, updated by the YAML/TOML/JSON file at ``path`` and then by ``overrides``."""
    if preset not in PRESETS:
        raise ConfigError(
            f"unknown preset {preset!r}", path="$.preset", expected="one of " + ", ".join(PRESETS)
        )
    config = copy.deepcopy(PRESETS[preset])
    if path is not None:
        p = Path(path)
        c = FieldChecker(ConfigError, str(p))
        try:
            text = p.read_bytes().decode("utf-8")
        except OSError as e:
            raise ConfigError(f"cannot be read: {e.strerror or e}", file=p) from e
        except UnicodeDecodeError as e:
            raise ConfigError(
                f"is not UTF-8 text (byte {e.start}): a config file was expected", file=p
            ) from None
        data = _parse(text, p)
        if isinstance(data, dict) and "preset" in data:
            raise c.fail("$.preset", "cannot be set in a config file", "the --preset option")
        _apply(config, data, "$", c)
    if overrides:
        _apply(config, overrides, "$", FieldChecker(ConfigError, "command line"))
    return config


def config_from_dict(data: dict[str, Any], file: str | None = None) -> TrainConfig:
    """Rebuild a config saved with :meth:`TrainConfig.to_dict` (run directories, checkpoints)."""
    c = FieldChecker(ConfigError, file)
    d = c.obj(data, "$", required=("preset",), optional=tuple(f.name for f in fields(TrainConfig)))
    preset = d["preset"]
    if preset not in PRESETS:
        raise c.fail("$.preset", f"is {describe(preset)}", "one of " + ", ".join(PRESETS))
    config = copy.deepcopy(PRESETS[preset])
    _apply(config, {k: v for k, v in d.items() if k != "preset"}, "$", c)
    return config


def _parse(text: str, path: Path) -> Any:
    suffix = path.suffix.lower()
    try:
        if suffix == ".toml":
            return tomllib.loads(text)
        if suffix in (".yaml", ".yml"):
            return _yaml_load(text)
        if suffix == ".json":
            return parse_json_text(text)
    except RecursionError:
        raise ConfigError("nests too deep to be a config", file=path) from None
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, ValueError) as e:
        raise ConfigError(f"is not valid {suffix[1:].upper()}: {e}", file=path) from e
    except Exception as e:  # yaml.YAMLError, without importing yaml where it is not needed
        if type(e).__module__.startswith("yaml"):
            raise ConfigError(f"is not valid YAML: {e}", file=path) from e
        raise
    raise ConfigError(f"has suffix {suffix!r}", file=path, expected=".yaml, .yml, .toml or .json")


def _yaml_load(text: str) -> Any:
    """YAML with ``3e-4`` read as a number: YAML 1.1 (PyYAML) wants ``3.0e-4`` and reads ``3e-4`` as a
    string, which every learning-rate setting would trip on."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
        list("-+0123456789"),
    )
    return yaml.load(text, Loader=Loader) or {}  # a SafeLoader subclass


@dataclass(frozen=True)
class DistillConfig:
    """A distillation run's settings (written to ``RUN/distill.json``)."""

    encoder: str = "compact"
    """The student's visual encoder (``models.ENCODERS``)."""
    hidden: int = 64
    """The width of the student's two dense layers."""
    rounds: int = 6
    """Rounds of play, label and fit."""
    episodes: int = 100
    """Episodes per round."""
    epochs: int = 3
    """Passes over all the states so far after each round."""
    batch: int = 256
    lr: float = 1e-3
    value_coef: float = 0.5
    seed: int = 0
    max_minutes: float = 30.0
    """Stop after the round that passes this many minutes of this invocation (resume with
    ``--resume``)."""

    def check(self) -> None:
        if self.encoder not in MODEL_ENCODERS:
            raise ConfigError(
                f"encoder is {self.encoder!r}", path="$.encoder", expected=" or ".join(MODEL_ENCODERS)
            )
        for name, lo in (("hidden", 1), ("rounds", 1), ("episodes", 1), ("epochs", 0), ("batch", 1)):
            value = getattr(self, name)
            if not isinstance(value, int) or value < lo:
                raise ConfigError(f"{name} is {value!r}", path=f"$.{name}", expected=f"an integer >= {lo}")
        if not (self.lr > 0 and self.value_coef >= 0 and self.max_minutes > 0):
            raise ConfigError(
                "lr, value_coef or max_minutes out of range", expected="lr > 0, max_minutes > 0"
            )
