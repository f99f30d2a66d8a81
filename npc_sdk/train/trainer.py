"""A training run: worker processes, the curriculum, metrics, checkpoints, resume.

Run directory::

    RUN/config.json           the resolved config
    RUN/metrics.csv           one row per episode
    RUN/losses.csv            mean loss terms (policy, value, entropy) every 50 updates
    RUN/checkpoints/latest.pt written atomically every ``checkpoint_every`` episodes and at the end
    RUN/checkpoints/pretrained.pt  the network after the ``pretrain`` phase, when there is one
    RUN/demos/*.npy           the pretraining's labelled states, with ``pretrain.replay_coef``
    RUN/summary.json          written at the end: episodes, stage reached, success, wall-clock
    RUN/tb/                   TensorBoard events, when tensorboard is installed

Checkpoints hold only tensors and plain data, so ``torch.load(weights_only=True)`` reads them.
"""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
import queue as queue_mod
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from npc_sdk.errors import ConfigError, NpcSdkError
from npc_sdk.io import atomic_write, atomic_write_text
from npc_sdk.sim_reference.scene import load_scene
from npc_sdk.train.a3c import WorkerArgs, load_shared_optimizer_state, make_optimizer, worker_main
from npc_sdk.train.config import TrainConfig, config_from_dict
from npc_sdk.train.curriculum import STAGES, Curriculum
from npc_sdk.train.envs import model_spec
from npc_sdk.train.models import ModelSpec, NavNet
from npc_sdk.validation import read_json_document

__all__ = [
    "CHECKPOINT_FORMAT",
    "METRICS_COLUMNS",
    "TrainingError",
    "build_model",
    "load_checkpoint",
    "restore",
    "train",
]

CHECKPOINT_FORMAT = "npc-sdk/checkpoint"
LOSS_COLUMNS = ("policy_loss", "value_loss", "entropy", "loss")
METRICS_COLUMNS = (
    "episode",
    "worker",
    "stage",
    "success",
    "return",
    "length",
    "final_distance",
    "path_length",
    "shortest_path",
    "time",
)


class TrainingError(NpcSdkError):
    """A training run failed (a worker died, a loss went non-finite)."""


def _atomic_torch_save(obj: Any, path: Path) -> None:
    atomic_write(path, lambda tmp: torch.save(obj, tmp))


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
        raise NpcSdkError(f"{p}: not an npc-sdk checkpoint (format {_format_of(ckpt)!r})")
    ckpt["path"] = str(p)
    return ckpt


def _format_of(obj: Any) -> Any:
    return obj.get("format") if isinstance(obj, dict) else None


def build_model(ckpt: dict[str, Any]) -> NavNet:
    model = NavNet(ModelSpec(**ckpt["model_spec"]))
    model.load_state_dict(ckpt["model"])
    return model


def restore(
    ckpt: dict[str, Any], shared: NavNet, optimizer: torch.optim.Optimizer, curriculum: Curriculum
) -> None:
    """Load a checkpoint's model, shared optimizer statistics and curriculum in place."""
    shared.load_state_dict(ckpt["model"])
    load_shared_optimizer_state(optimizer, ckpt["optimizer"])
    curriculum.load_state_dict(ckpt["curriculum"])


@dataclass
class TrainResult:
    run_dir: Path
    episodes: int
    stage: str
    success_rate: float
    seconds: float
    interrupted: bool = False
    """Stopped before the curriculum's end (by the time limit or a signal); resumable."""
    signalled: bool = False
    """Stopped by Ctrl-C or SIGTERM (as opposed to ``max_seconds``)."""


class _Metrics:
    def __init__(self, path: Path, keep_until: int | None) -> None:
        self.path = path
        rows = []
        if keep_until is not None and path.exists():
            with path.open(newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["episode"]) <= keep_until]
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, METRICS_COLUMNS)
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, path)
        self.file = path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, METRICS_COLUMNS)

    def write(self, row: dict[str, Any]) -> None:
        self.writer.writerow(row)
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def _cut_losses(path: Path, columns: tuple[str, ...], keep_until: int | None) -> None:
    """Start ``losses.csv`` afresh, or (resuming) keep its rows up to the checkpoint's episode count, as
    ``metrics.csv`` is: rows written after the checkpoint describe updates the resumed run redoes."""
    header = "decisions,episodes," + ",".join(columns) + "\n"
    rows: list[str] = []
    if keep_until is not None and path.exists():
        lines = path.read_text().splitlines(keepends=True)
        if lines and lines[0] == header:
            rows = [ln for ln in lines[1:] if ln.count(",") and int(ln.split(",")[1]) <= keep_until]
    atomic_write_text(path, header + "".join(rows))


def _tensorboard(run_dir: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(run_dir / "tb"))


def _dead_worker_report(q, proc) -> str:
    """Why a worker died: its own error report if it sent one, else its exit code."""
    deadline = time.perf_counter() + 1.0
    while time.perf_counter() < deadline:
        try:
            kind, rank, payload = q.get(timeout=0.1)
        except queue_mod.Empty:
            continue
        if kind == "error":
            return f"worker {rank} failed:\n{payload}"
    return f"worker {proc.name} died with exit code {proc.exitcode} and no report (killed, or out of memory)"


def train(
    config: TrainConfig | None,
    run_dir: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
    max_seconds: float | None = None,
) -> TrainResult:
    """Train (or resume) the run in ``run_dir``.

    Args:
        config: the run's config; with ``resume`` it must be None or equal the saved one.
        max_seconds: stop (and checkpoint) after this much wall-clock, e.g. to fit a time slot.
    """
    run = Path(run_dir)
    ckpt_dir = run / "checkpoints"
    latest = ckpt_dir / "latest.pt"
    if resume:
        if not (run / "config.json").exists():
            raise ConfigError("no run to resume here (config.json missing)", file=run, path="$")
        saved = config_from_dict(
            read_json_document(run / "config.json", ConfigError), file=str(run / "config.json")
        )
        if config is not None and config.to_dict() != saved.to_dict():
            raise ConfigError(
                "differs from the run being resumed",
                file=run / "config.json",
                path="$",
                expected="no --preset/--config/--workers/--episodes/--seed changes with --resume",
            )
        config = saved
    else:
        if config is None:
            raise ConfigError("a config is needed to start a run", path="$")
        if latest.exists():
            raise ConfigError(
                "already holds a run", file=run, path="$", expected="--resume, or another --out"
            )
    assert config is not None
    load_scene(config.env.scene)  # a bad scene fails here, once, before any worker starts
    if config.pretrain.enabled and config.model.core != "ff":
        raise ConfigError(
            "fits single decisions, not sequences: the LSTM presets cannot use it yet",
            path="$.pretrain",
            expected="a feed-forward preset (base, var1), or no pretrain section",
        )
    if config.pretrain.replay_coef > 0 and not config.pretrain.enabled:
        raise ConfigError(
            "needs the labelled states of a pretraining",
            path="$.pretrain.replay_coef",
            expected="pretrain.hard_episodes or easy_episodes > 0, or replay_coef 0",
        )
    run.mkdir(parents=True, exist_ok=True)
    ckpt_dir.mkdir(exist_ok=True)
    config.save(run / "config.json")

    spec = model_spec(config)
    torch.manual_seed(config.seed)
    shared = NavNet(spec)
    shared.share_memory()
    optimizer = make_optimizer(config.a3c.optimizer, shared, config.a3c.lr)
    curriculum = Curriculum(config.curriculum)
    generation, elapsed0, decisions0 = 0, 0.0, 0
    ckpt = None
    if resume and not latest.exists():
        print(
            f"{run}: no checkpoint yet (the run stopped before its first one, written after the "
            "pretraining or the first 100 episodes): starting over",
            file=sys.stderr,
        )
    if resume and latest.exists():
        ckpt = load_checkpoint(latest)
        restore(ckpt, shared, optimizer, curriculum)
        generation = int(ckpt["generation"]) + 1
        elapsed0 = float(ckpt["elapsed"])
        decisions0 = int(ckpt["decisions"])
    pretrained = ckpt.get("pretrain") if ckpt is not None else None
    if ckpt is None and config.pretrain.enabled:
        keep = run / "demos" if config.pretrain.replay_coef > 0 else None
        pretrained = _pretrain(config, shared, progress, keep)
        elapsed0 = pretrained["seconds"]
        state = _checkpoint(shared, optimizer, spec, config, curriculum, 0, generation, elapsed0, pretrained)
        _atomic_torch_save(state, ckpt_dir / "pretrained.pt")  # the imitation alone, to eval or export
        _atomic_torch_save(state, latest)  # killed from here on, --resume starts A3C from these weights
    metrics = _Metrics(run / "metrics.csv", keep_until=curriculum.episodes if resume else None)
    tb = _tensorboard(run)

    replay = None
    if config.pretrain.replay_coef > 0:
        from npc_sdk.train.imitation import load_replay

        replay = load_replay(run / "demos")  # memory-mapped: the forked workers share its pages
    ctx = mp.get_context("fork")
    stage = ctx.Value("i", STAGES.index(curriculum.stage))
    stop = ctx.Event()
    q = ctx.Queue()
    decisions = ctx.Value("q", decisions0)
    n_workers = config.resolved_workers()
    seeds = np.random.SeedSequence([config.seed, generation]).generate_state(n_workers)
    procs = []
    for rank in range(n_workers):
        args = WorkerArgs(rank, int(seeds[rank]), config.to_dict(), spec.to_dict())
        p = ctx.Process(
            target=worker_main,
            args=(args, shared, optimizer, stage, stop, q, decisions, replay),
            name=f"npc-sdk-worker-{rank}",
            daemon=True,
        )
        p.start()
        procs.append(p)

    def save(final: bool = False) -> None:
        elapsed = elapsed0 + time.perf_counter() - t0
        state = _checkpoint(
            shared, optimizer, spec, config, curriculum, int(decisions.value), generation, elapsed, pretrained
        )
        state["final"] = final
        _atomic_torch_save(state, latest)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=config.curriculum.max_episodes,
            initial=curriculum.episodes,
            unit="ep",
            desc=f"train {config.preset}",
            dynamic_ncols=True,
        )
    t0 = time.perf_counter()
    last_dec, last_t = decisions.value, t0
    rate = 0.0
    interrupted = False
    signalled = False
    error = None
    last_losses: dict[str, float] = {}
    loss_sums: list[dict[str, float]] = []
    losses_path = run / "losses.csv"
    loss_columns = LOSS_COLUMNS + (("replay",) if replay is not None else ())
    _cut_losses(losses_path, loss_columns, curriculum.episodes if ckpt is not None else None)
    losses_file = losses_path.open("a")
    last_check = t0
    # Ctrl-C and SIGTERM both stop cleanly with a checkpoint. A shell starts background jobs with
    # SIGINT ignored, so the handler is installed here rather than trusted to be Python's default.
    handlers = _install_stop_handlers()
    try:
        while not curriculum.done:
            if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
                interrupted = True
                break
            if time.perf_counter() - last_check > 0.5:
                last_check = time.perf_counter()
                dead = [p for p in procs if not p.is_alive()]
                if dead:
                    error = _dead_worker_report(q, dead[0])
                    break
            try:
                kind, rank, payload = q.get(timeout=0.5)
            except queue_mod.Empty:
                continue
            if kind == "error":
                error = f"worker {rank} failed:\n{payload}"
                break
            if kind == "update":
                last_losses = payload
                loss_sums.append(payload)
                if len(loss_sums) >= 50:
                    means = {k: sum(d[k] for d in loss_sums) / len(loss_sums) for k in loss_columns}
                    losses_file.write(
                        f"{int(decisions.value)},{curriculum.episodes},"
                        + ",".join(f"{means[k]:.6g}" for k in loss_columns)
                        + "\n"
                    )
                    losses_file.flush()
                    loss_sums = []
                if tb is not None:
                    for k, v in payload.items():
                        tb.add_scalar(f"loss/{k}", v, int(decisions.value))
                continue
            new_stage = curriculum.record(payload["difficulty"], payload["success"])
            now = time.perf_counter()
            if now - last_t >= 2.0:
                rate = (decisions.value - last_dec) / (now - last_t)
                last_dec, last_t = decisions.value, now
            metrics.write(
                {
                    "episode": curriculum.episodes,
                    "worker": rank,
                    "stage": payload["difficulty"],
                    "success": int(payload["success"]),
                    "return": f"{payload['return']:.4f}",
                    "length": payload["length"],
                    "final_distance": f"{payload['final_distance']:.3f}",
                    "path_length": f"{payload['path_length']:.3f}",
                    "shortest_path": f"{payload['shortest_path']:.3f}",
                    "time": f"{elapsed0 + now - t0:.2f}",
                }
            )
            if tb is not None:
                tb.add_scalar("episode/success_ma", curriculum.success_rate, curriculum.episodes)
                tb.add_scalar("episode/return", payload["return"], curriculum.episodes)
            if new_stage is not None:
                stage.value = STAGES.index(new_stage)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(
                    stage=curriculum.stage,
                    success=f"{curriculum.success_rate:.2f}",
                    dec_s=f"{rate:.0f}",
                    refresh=False,
                )
            if curriculum.episodes % config.checkpoint_every == 0:
                save()
    except KeyboardInterrupt:
        interrupted = signalled = True
    finally:
        _restore_handlers(handlers)
        stop.set()
        deadline = time.perf_counter() + 15.0
        while any(p.is_alive() for p in procs) and time.perf_counter() < deadline:
            while True:  # a worker cannot exit while its queued reports are unread: drain them
                try:
                    q.get_nowait()
                except queue_mod.Empty:
                    break
            for p in procs:
                p.join(timeout=0.1)
        for p in procs:
            if p.is_alive():
                p.terminate()
                p.join(timeout=5)
        if bar is not None:
            bar.close()
        metrics.close()
        losses_file.close()
        if tb is not None:
            tb.close()
    if error is not None:
        save()
        raise TrainingError(
            f"{run}: {error}\nThe last checkpoint is kept; fix the cause and run with --resume."
        )
    save(final=curriculum.done)
    seconds = elapsed0 + time.perf_counter() - t0
    result = TrainResult(
        run, curriculum.episodes, curriculum.stage, curriculum.success_rate, seconds, interrupted, signalled
    )
    summary = {
        "preset": config.preset,
        "episodes": curriculum.episodes,
        "stage": curriculum.stage,
        "stage_started": curriculum.stage_started,
        "success_rate": curriculum.success_rate,
        "decisions": int(decisions.value),
        "seconds": round(seconds, 1),
        "interrupted": interrupted,
        "workers": n_workers,
        "last_losses": last_losses,
    }
    if pretrained is not None:
        summary["pretrain"] = pretrained
    atomic_write_text(run / "summary.json", json.dumps(summary, indent=2) + "\n")
    return result


def _checkpoint(shared, optimizer, spec, config, curriculum, decisions, generation, elapsed, pretrained):
    state = {
        "format": CHECKPOINT_FORMAT,
        "version": 1,
        "model": {k: v.detach().clone() for k, v in shared.state_dict().items()},
        "optimizer": optimizer.state_dict(),
        "model_spec": spec.to_dict(),
        "config": config.to_dict(),
        "curriculum": curriculum.state_dict(),
        "episodes": curriculum.episodes,
        "decisions": decisions,
        "generation": generation,
        "elapsed": elapsed,
        "final": False,
    }
    if pretrained is not None:
        state["pretrain"] = pretrained
    return state


def _pretrain(config: TrainConfig, shared: NavNet, progress: bool, keep: Path | None) -> dict[str, Any]:
    """Imitation of A* before the workers start, on as many torch threads as there will be workers."""
    from npc_sdk.train.imitation import pretrain

    threads = torch.get_num_threads()
    torch.set_num_threads(config.resolved_workers())
    try:
        return pretrain(config, shared, progress=progress, keep=keep)
    finally:
        torch.set_num_threads(threads)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _install_stop_handlers() -> dict[int, Any]:
    """SIGINT and SIGTERM raise KeyboardInterrupt in the training loop (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}


def _restore_handlers(handlers: dict[int, Any]) -> None:
    for sig, handler in handlers.items():
        signal.signal(sig, handler)
