"""A training run: worker processes, the curriculum, metrics, checkpoints, resume.

Run directory::

    RUN/config.json           the resolved config
    RUN/metrics.csv           one row per episode
    RUN/losses.csv            mean loss terms (policy, value, entropy) every 50 updates
    RUN/checkpoints/latest.pt written atomically every ``checkpoint_every`` episodes and at the end
    RUN/checkpoints/pretrained.pt  the network after the ``pretrain`` phase, when there is one
    RUN/demos/*.npy           the pretraining's labelled states, with ``pretrain.replay_coef``
    RUN/pretrain/             the pretraining's saved steps while it runs (``--resume`` goes on after
                              the last one), deleted when it ends
    RUN/summary.json          written at the end: episodes, stage reached, success, wall-clock
    RUN/tb/                   TensorBoard events, when tensorboard is installed

:func:`train` reads top to bottom: the config is checked (:func:`_resolve_config`), the shared model
is built or restored (:class:`_Run`), the imitation runs when configured, the workers start
(:class:`_Workers`), a monitor takes their reports until the curriculum ends or the run is stopped
(:class:`_Monitor`), then the workers are shut down and the summary written. Checkpoints and their
format are :mod:`npc_sdk.train.checkpoint`'s.
"""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
import queue as queue_mod
import secrets
import shutil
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
from npc_sdk.io import atomic_write_text
from npc_sdk.sim_reference.scene import load_scene
from npc_sdk.train.a3c import (
    Report,
    WorkerArgs,
    WorkerPool,
    load_shared_optimizer_state,
    make_optimizer,
    worker_main,
    worker_seeds,
)
from npc_sdk.train.checkpoint import (
    CHECKPOINT_FORMAT,
    build_model,
    initial_weights,
    load_checkpoint,
    make_checkpoint,
    save_checkpoint,
)
from npc_sdk.train.config import TRAIN_BACKENDS, TrainConfig, config_from_dict
from npc_sdk.train.curriculum import STAGES, Curriculum
from npc_sdk.train.envs import model_spec
from npc_sdk.train.models import NavNet
from npc_sdk.train.pretrain_state import PretrainState
from npc_sdk.validation import read_json_document

__all__ = [
    "CHECKPOINT_FORMAT",
    "METRICS_COLUMNS",
    "TrainResult",
    "TrainingError",
    "build_model",
    "load_checkpoint",
    "restore",
    "train",
]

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
LOSS_WINDOW = 50
"""Updates averaged into one row of losses.csv."""


class TrainingError(NpcSdkError):
    """A training run failed (a worker died, a loss went non-finite)."""


def restore(
    ckpt: dict[str, Any], shared: NavNet, optimizer: torch.optim.Optimizer, curriculum: Curriculum
) -> None:
    """Load a checkpoint's model, shared optimizer statistics and curriculum in place; a checkpoint of
    another network than the run's config.json builds is a ConfigError naming both."""
    spec = ckpt.get("model_spec")
    if spec is not None and spec != shared.spec.to_dict():
        raise ConfigError(
            f"holds a network {spec}, but config.json builds {shared.spec.to_dict()}",
            file=ckpt.get("path", "checkpoint"),
            path="$.model",
            expected="the config the run was started with",
        )
    try:
        shared.load_state_dict(ckpt["model"])
    except RuntimeError as e:  # torch's size mismatch, reported on many lines
        raise ConfigError(
            f"its weights do not fit the network of config.json ({str(e).splitlines()[0]})",
            file=ckpt.get("path", "checkpoint"),
            path="$.model",
        ) from None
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
            from npc_sdk.train.reports import read_table

            for r in read_table(path, ("episode",)):
                try:
                    if int(r["episode"]) <= keep_until:
                        rows.append(r)
                except (TypeError, ValueError):
                    raise NpcSdkError(
                        f"{path}: episode {r['episode']!r} is not a number (a damaged table?)"
                    ) from None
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
        try:
            lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
        except UnicodeDecodeError:
            lines = []  # not the trainer's table: started afresh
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
            report = q.get(timeout=0.1)
        except queue_mod.Empty:
            continue
        if report.kind == "error":
            return report.failure()
    return f"worker {proc.name} died with exit code {proc.exitcode} and no report (killed, or out of memory)"


def train(
    config: TrainConfig | None,
    run_dir: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
    max_seconds: float | None = None,
    backend: str = "local",
    address: str | None = None,
    env_factory=None,
) -> TrainResult:
    """Train (or resume) the run in ``run_dir``.

    Args:
        config: the run's config; with ``resume`` it must be None or equal the saved one.
        max_seconds: stop (and checkpoint) after this much wall-clock of this call, the pretraining
            included, e.g. to fit a time slot (a pretraining that takes longer runs to its end, and the
            run stops as A3C would start).
        backend: ``local`` (worker processes forked on this machine, Hogwild updates) or ``ray`` (Ray
            actors and a learner here, :mod:`npc_sdk.train.ray_backend`); a run started with one
            resumes with either.
        address: with ``ray``, the cluster to join (``auto`` or ``HOST:PORT``); None starts a local one.
        env_factory: builds each worker's envs from the config, instead of
            :func:`~npc_sdk.train.envs.make_env`: a host's own gymnasium env with the same observation
            and action spaces. For ``ray`` it must pickle (a module-level function the actors can
            import). The pretraining, when configured, still plays the config's env.
    """
    if backend not in TRAIN_BACKENDS:
        raise NpcSdkError(f"backend {backend!r}: expected one of {', '.join(TRAIN_BACKENDS)}")
    if address is not None and backend != "ray":
        raise NpcSdkError("an address is for the ray backend: add --backend ray")
    started = time.perf_counter()
    run_dir = Path(run_dir)
    config = _resolve_config(config, run_dir, resume)  # checks everything, writes nothing
    lock = _lock_run(run_dir)  # one process per run directory; held until this call returns
    try:
        return _train_locked(
            config, run_dir, resume, progress, max_seconds, env_factory, backend, address, started
        )
    finally:
        lock.close()


def _lock_run(run_dir: Path):
    """An exclusive lock on ``RUN/.lock`` (flock: the kernel drops it when its process ends, so a
    killed run never blocks its --resume); a second process gets a clear error naming the first."""
    import fcntl

    run_dir.mkdir(parents=True, exist_ok=True)
    f = (run_dir / ".lock").open("a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        holder = f.read().strip() or "?"
        f.close()
        raise NpcSdkError(
            f"{run_dir}: another npc-sdk train (pid {holder}) is using this run directory: wait for it "
            "to end (or stop it), or give another --out"
        ) from None
    f.seek(0)
    f.truncate()
    f.write(str(os.getpid()))
    f.flush()
    return f


def _train_locked(config, run_dir, resume, progress, max_seconds, env_factory, backend, address, started):
    """:func:`train`'s body, with the run directory locked and the config resolved."""
    ray_backend = _import_ray_backend() if backend == "ray" else None
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "checkpoints").mkdir(exist_ok=True)
    config.save(run_dir / "config.json")
    run = _Run(config, run_dir, resume)
    started_ray = ray_backend is not None and ray_backend.start_ray(address, config.resolved_workers())
    try:
        actors = ray_backend.start_actors(run, env_factory) if ray_backend is not None else None
        imitate = config.pretrain.enabled and (not config.init or config.pretrain.after_init)
        if run.ckpt is None and imitate:
            _pretrain_or_stop(run, progress, None if actors is None else ray_backend.RayEpisodes(actors))
        replay = None
        if config.pretrain.replay_coef > 0 and imitate:
            from npc_sdk.train.demos import load_replay

            replay = load_replay(run_dir / "demos")  # memory-mapped: the forked workers share its pages
        metrics = _Metrics(run_dir / "metrics.csv", keep_until=run.curriculum.episodes if resume else None)
        if actors is None:
            workers = _Workers(run, replay, env_factory)
        else:
            workers = ray_backend.RayWorkers(run, actors, replay, env_factory)
        monitor = _Monitor(run, workers, metrics, progress, replay is not None)
        try:
            monitor.watch(None if max_seconds is None else max_seconds - (monitor.t0 - started))
        finally:
            workers.shut_down()
            monitor.close()
    finally:
        if started_ray:
            import ray

            ray.shutdown()
    if monitor.error is not None:
        run.save(workers.decisions.value, monitor.elapsed())
        raise TrainingError(
            f"{run_dir}: {monitor.error}\nThe last checkpoint is kept; fix the cause and run with --resume."
        )
    run.save(workers.decisions.value, monitor.elapsed(), final=run.curriculum.done)
    return _summarise(run, workers, monitor)


def _pretrain_or_stop(run: _Run, progress: bool, runner) -> None:
    """The pretraining, which Ctrl-C or SIGTERM stop with a line on what ``--resume`` then does (it
    goes on after the last saved step) and :class:`KeyboardInterrupt` for the caller (exit 130)."""
    handlers = _install_stop_handlers()
    try:
        run.pretrain(progress, runner=runner)
    except KeyboardInterrupt:
        done = run.pretrain_state.describe() if run.pretrain_state.exists() else "none of its steps"
        print(
            f"\n{run.dir}: stopped during the pretraining, with {done} saved: "
            "npc-sdk train --resume goes on from there",
            file=sys.stderr,
        )
        raise
    finally:
        _restore_handlers(handlers)


def _import_ray_backend():
    try:
        from npc_sdk.train import ray_backend
    except ImportError as e:
        raise NpcSdkError(str(e)) from None
    return ray_backend


def _resolve_config(config: TrainConfig | None, run: Path, resume: bool) -> TrainConfig:
    """The run's config (the saved one when resuming), checked before anything is written."""
    latest = run / "checkpoints" / "latest.pt"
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
    for scene in (config.env.scene, *config.env.scenes):
        loaded = load_scene(scene)  # a bad scene fails here, once, before any worker starts
        if Path(str(scene)).is_file():  # a user's level: the env's checks too (spawns with open ground)
            from npc_sdk.sim_reference.navgraph import check_scene_runs

            check_scene_runs(loaded)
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
    return config


class _Run:
    """The shared model, its optimizer and the curriculum: built afresh, or restored from the run's
    latest checkpoint; and how to checkpoint them."""

    def __init__(self, config: TrainConfig, run_dir: Path, resume: bool) -> None:
        self.config, self.dir = config, run_dir
        self.latest = run_dir / "checkpoints" / "latest.pt"
        self.lock = threading.Lock()
        self.ray_token = secrets.token_hex(4)
        """Tells this run's Ray actors apart from others on the same cluster (in their names)."""
        torch.manual_seed(config.seed)
        self.shared = NavNet(model_spec(config))
        self.shared.share_memory()
        self.optimizer = make_optimizer(config.a3c.optimizer, self.shared, config.a3c.lr)
        self.curriculum = Curriculum(config.curriculum)
        self.generation, self.elapsed0, self.decisions0 = 0, 0.0, 0
        self.ckpt: dict[str, Any] | None = None
        self.resume = resume
        self.pretrain_state = PretrainState(run_dir / "pretrain")
        if resume and not self.latest.exists():
            if config.pretrain.enabled and self.pretrain_state.exists():
                print(
                    f"{run_dir}: resuming the pretraining after {self.pretrain_state.describe()}",
                    file=sys.stderr,
                )
            else:
                print(
                    f"{run_dir}: no checkpoint yet (the run stopped before its first one, written after "
                    "the pretraining's first step or the first 100 episodes): starting over",
                    file=sys.stderr,
                )
        if resume and self.latest.exists():
            self.ckpt = load_checkpoint(self.latest)
            restore(self.ckpt, self.shared, self.optimizer, self.curriculum)
            self.generation = int(self.ckpt["generation"]) + 1
            self.elapsed0 = float(self.ckpt["elapsed"])
            self.decisions0 = int(self.ckpt["decisions"])
        self.pretrained: dict[str, Any] | None = self.ckpt.get("pretrain") if self.ckpt is not None else None
        if self.ckpt is None and config.init:  # fine-tuning: the given weights, the hard stage at once
            spec, weights = initial_weights(config.init)
            if spec != self.shared.spec:
                raise ConfigError(
                    f"the network of {config.init} ({spec.to_dict()}) is not this config's "
                    f"({self.shared.spec.to_dict()})",
                    path="$.init",
                    expected="the preset the policy was trained with (and its env's observation)",
                )
            self.shared.load_state_dict(weights)
            self.curriculum._enter("hard")

    def pretrain(self, progress: bool, runner=None) -> None:
        """The imitation (its episodes on ``runner``'s actors, if given), resumable step by step from
        ``RUN/pretrain/``, then a checkpoint of it (``pretrained.pt``, and ``latest.pt``: a run killed
        from here on resumes A3C from these weights), and the steps are deleted."""
        keep = self.dir / "demos" if self.config.pretrain.replay_coef > 0 else None
        self.pretrained = _pretrain(
            self.config, self.shared, progress, keep, runner, self.pretrain_state.folder, self.resume
        )
        self.elapsed0 = self.pretrained["seconds"]
        state = self._state(0, self.elapsed0)
        save_checkpoint(state, self.dir / "checkpoints" / "pretrained.pt")  # the imitation alone
        save_checkpoint(state, self.latest)
        shutil.rmtree(self.pretrain_state.folder, ignore_errors=True)  # its steps are in the checkpoint now

    def _state(self, decisions: int, elapsed: float, final: bool = False) -> dict[str, Any]:
        return make_checkpoint(
            self.shared,
            self.optimizer,
            self.config,
            self.curriculum,
            decisions=decisions,
            generation=self.generation,
            elapsed=elapsed,
            pretrained=self.pretrained,
            final=final,
        )

    def save(self, decisions: int, elapsed: float, final: bool = False) -> None:
        with self.lock:  # the Ray backend's learner thread updates the model between checkpoints
            state = self._state(int(decisions), elapsed, final)
        save_checkpoint(state, self.latest)


class _Workers:
    """The worker processes (forked), and what they share with the main process: the stage, the stop
    event, the report queue and the decision counter."""

    def __init__(self, run: _Run, replay: dict[str, np.ndarray] | None, env_factory=None) -> None:
        config = run.config
        ctx = mp.get_context("fork")
        self.stage = ctx.Value("i", STAGES.index(run.curriculum.stage))
        self.stop = ctx.Event()
        self.queue = ctx.Queue()
        self.decisions = ctx.Value("q", run.decisions0)
        self.count = config.resolved_workers()
        seeds = worker_seeds(config.seed, run.generation, self.count)
        self.procs = []
        shared = (run.shared, run.optimizer, self.stage, self.stop, self.queue, self.decisions, replay)
        for rank in range(self.count):
            args = WorkerArgs(rank, seeds[rank], config.to_dict(), run.shared.spec.to_dict(), env_factory)
            name = f"npc-sdk-worker-{rank}"
            p = ctx.Process(target=worker_main, args=(args, *shared), name=name, daemon=True)
            p.start()
            self.procs.append(p)

    def dead(self) -> str | None:
        """Why a worker died, if one has: its own error report if it sent one, else its exit code."""
        dead = [p for p in self.procs if not p.is_alive()]
        return _dead_worker_report(self.queue, dead[0]) if dead else None

    def shut_down(self) -> None:
        """Tell the workers to stop and wait for them (15 s, then terminate)."""
        self.stop.set()
        deadline = time.perf_counter() + 15.0
        while any(p.is_alive() for p in self.procs) and time.perf_counter() < deadline:
            while True:  # a worker cannot exit while its queued reports are unread: drain them
                try:
                    self.queue.get_nowait()
                except queue_mod.Empty:
                    break
            for p in self.procs:
                p.join(timeout=0.1)
        for p in self.procs:
            if p.is_alive():
                p.terminate()
                p.join(timeout=5)


class _Monitor:
    """The main process's loop: takes the workers' reports until the curriculum ends, the time is up,
    a worker fails or the run is stopped; writes metrics, losses, TensorBoard, the progress bar and
    the periodic checkpoints."""

    def __init__(
        self, run: _Run, workers: WorkerPool, metrics: _Metrics, progress: bool, replay: bool
    ) -> None:
        self.run, self.workers, self.metrics = run, workers, metrics
        config = run.config
        self.tb = _tensorboard(run.dir)
        self.bar = None
        if progress:
            from tqdm import tqdm

            self.bar = tqdm(
                total=config.curriculum.max_episodes,
                initial=run.curriculum.episodes,
                unit="ep",
                desc=f"train {config.preset}",
                dynamic_ncols=True,
            )
        self.t0 = time.perf_counter()
        self.last_dec, self.last_t, self.rate = workers.decisions.value, self.t0, 0.0
        self.interrupted = self.signalled = False
        self.error: str | None = None
        self.last_losses: dict[str, float] = {}
        self.loss_sums: list[dict[str, float]] = []
        self.loss_columns = LOSS_COLUMNS + (("replay",) if replay else ())
        losses = run.dir / "losses.csv"
        _cut_losses(losses, self.loss_columns, run.curriculum.episodes if run.ckpt is not None else None)
        self.losses_file = losses.open("a")

    def elapsed(self) -> float:
        """Seconds of training in the run so far, earlier sittings included."""
        return self.run.elapsed0 + time.perf_counter() - self.t0

    def watch(self, max_seconds: float | None) -> None:
        """Take reports until the run ends; the outcome is left in ``interrupted``, ``signalled`` and
        ``error``."""
        # Ctrl-C and SIGTERM both stop cleanly with a checkpoint. A shell starts background jobs with
        # SIGINT ignored, so the handler is installed here rather than trusted to be Python's default.
        handlers = _install_stop_handlers()
        curriculum, workers = self.run.curriculum, self.workers
        last_check = self.t0
        try:
            while not curriculum.done:
                if max_seconds is not None and time.perf_counter() - self.t0 > max_seconds:
                    self.interrupted = True
                    break
                if time.perf_counter() - last_check > 0.5:
                    last_check = time.perf_counter()
                    self.error = workers.dead()
                    if self.error is not None:
                        break
                try:
                    report: Report = workers.queue.get(timeout=0.5)
                except queue_mod.Empty:
                    continue
                if report.kind == "error":
                    self.error = report.failure()
                    break
                if report.kind == "update":
                    self._update(report.payload)
                else:
                    self._episode(report.rank, report.payload)
        except KeyboardInterrupt:
            self.interrupted = self.signalled = True
        finally:
            _restore_handlers(handlers)

    def _update(self, losses: dict[str, float]) -> None:
        decisions = int(self.workers.decisions.value)
        self.last_losses = losses
        self.loss_sums.append(losses)
        if len(self.loss_sums) >= LOSS_WINDOW:
            means = {k: sum(d[k] for d in self.loss_sums) / len(self.loss_sums) for k in self.loss_columns}
            self.losses_file.write(
                f"{decisions},{self.run.curriculum.episodes},"
                + ",".join(f"{means[k]:.6g}" for k in self.loss_columns)
                + "\n"
            )
            self.losses_file.flush()
            self.loss_sums = []
        if self.tb is not None:
            for k, v in losses.items():
                self.tb.add_scalar(f"loss/{k}", v, decisions)

    def _episode(self, rank: int, e: dict[str, Any]) -> None:
        curriculum, workers = self.run.curriculum, self.workers
        new_stage = curriculum.record(e["difficulty"], e["success"])
        now = time.perf_counter()
        if now - self.last_t >= 2.0:
            self.rate = (workers.decisions.value - self.last_dec) / (now - self.last_t)
            self.last_dec, self.last_t = workers.decisions.value, now
        self.metrics.write(
            {
                "episode": curriculum.episodes,
                "worker": rank,
                "stage": e["difficulty"],
                "success": int(e["success"]),
                "return": f"{e['return']:.4f}",
                "length": e["length"],
                "final_distance": f"{e['final_distance']:.3f}",
                "path_length": f"{e['path_length']:.3f}",
                "shortest_path": f"{e['shortest_path']:.3f}",
                "time": f"{self.run.elapsed0 + now - self.t0:.2f}",
            }
        )
        if self.tb is not None:
            self.tb.add_scalar("episode/success_ma", curriculum.success_rate, curriculum.episodes)
            self.tb.add_scalar("episode/return", e["return"], curriculum.episodes)
        if new_stage is not None:
            workers.stage.value = STAGES.index(new_stage)
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(
                stage=curriculum.stage,
                success=f"{curriculum.success_rate:.2f}",
                dec_s=f"{self.rate:.0f}",
                refresh=False,
            )
        if curriculum.episodes % self.run.config.checkpoint_every == 0:
            self.run.save(workers.decisions.value, self.elapsed())

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.metrics.close()
        self.losses_file.close()
        if self.tb is not None:
            self.tb.close()


def _summarise(run: _Run, workers: _Workers, monitor: _Monitor) -> TrainResult:
    """Write ``summary.json`` and return the run's result."""
    c = run.curriculum
    seconds = monitor.elapsed()
    summary = {
        "preset": run.config.preset,
        "episodes": c.episodes,
        "stage": c.stage,
        "stage_started": c.stage_started,
        "success_rate": c.success_rate,
        "decisions": int(workers.decisions.value),
        "seconds": round(seconds, 1),
        "interrupted": monitor.interrupted,
        "workers": workers.count,
        "last_losses": monitor.last_losses,
    }
    if run.pretrained is not None:
        summary["pretrain"] = run.pretrained
    atomic_write_text(run.dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    return TrainResult(
        run.dir, c.episodes, c.stage, c.success_rate, seconds, monitor.interrupted, monitor.signalled
    )


def _pretrain(
    config: TrainConfig,
    shared: NavNet,
    progress: bool,
    keep: Path | None,
    runner=None,
    state_dir: Path | None = None,
    resume: bool = False,
) -> dict[str, Any]:
    """Imitation of A* before the workers start, on as many torch threads as there will be workers."""
    from npc_sdk.train.imitation import pretrain

    threads = torch.get_num_threads()
    torch.set_num_threads(config.resolved_workers())
    try:
        return pretrain(
            config, shared, progress=progress, keep=keep, runner=runner, state_dir=state_dir, resume=resume
        )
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
