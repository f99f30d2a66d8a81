"""The A3C trainer on a Ray cluster (``npc-sdk train --backend ray``): rollout actors, a learner.

Each rollout worker is a Ray actor (:class:`RolloutActor`) that owns its envs and a copy of the
network: a :class:`~npc_sdk.train.a3c.Worker`, whose local network takes the learner's weights before
each rollout. The driver is the
learner. It sends every actor the current weights and the curriculum's stage; an actor plays
``n_steps`` decisions in each of its envs and returns the episodes it finished and the clipped
gradient of the same A3C loss (:meth:`Worker.compute`). Each actor has ``CALLS_IN_FLIGHT`` (2) calls
queued, so it starts its next rollout the moment one ends; the driver sends it another on the weights
at hand, then applies every gradient that has come back since its last step in one step of the run's
optimizer (their mean, :func:`~npc_sdk.train.a3c.apply_gradients`) while the actors play: the
learner's work and the transfers overlap the rollouts, and its cost per worker falls as workers grow
(one step per gradient capped a cluster at about 7 workers). The weights go out once per step, one
object-store reference for every actor. Each gradient is computed on weights that lack the actor's
own two previous gradients and those the other actors sent meanwhile: asynchronous, as with Hogwild;
``RUN/learner.csv`` records each step's gradients and their staleness (the steps taken since the
weights each was computed on). An actor sends its gradient's largest entries only
(``a3c.gradient_density``, 0.3 % by default: :class:`GradientCompressor`, top-k with error
feedback), carrying the rest into its next gradient: 0.07 MB instead of 11.6 MB a rollout, which
is what lets one learner keep up with about 60 workers (docs/training-at-scale.md). The loss, the
n-step/GAE returns and the optimizer are the local backend's own code, and the local backend (one
step per gradient) is the reference it is tested against (with whole gradients, the same first
update).

Everything else is the local backend's (:mod:`npc_sdk.train.trainer`): the config, the curriculum
(owned by the driver, its stage sent with every call), ``metrics.csv``, ``losses.csv``, checkpoints,
``--resume``, Ctrl-C, the progress bar and the summary. With ``pretrain`` configured, the imitation's
episodes are played on the actors too (:class:`RayEpisodes`).

Faults: an actor that dies (``ray.kill``, its node lost, or an exception in its env) is replaced by a
new one with a fresh seed; training goes on, and ``RUN/events.log`` and standard error say so. An
actor that fails three times in a row stops the run with its error. A dead driver is recovered by
``--resume`` from the last checkpoint, as with the local backend.

Without an address, a local Ray instance is started with one CPU per worker; ``address="auto"`` or
``HOST:PORT`` joins a running cluster (``ray start --head``). Weights and gradients travel as flat
float32 arrays through Ray's object store; the pretraining's labelled states are put there once.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
import traceback
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

try:
    import ray
    from ray.exceptions import RayError, RayTaskError
except ImportError as e:  # the backend is an extra: npc-sdk[ray]
    raise ImportError(
        "the Ray backend needs ray: pip install 'npc-sdk[ray]' (ray, version pinned in constraints.txt)"
    ) from e

from npc_sdk.errors import NpcSdkError
from npc_sdk.train.a3c import Report, Worker, apply_gradients, worker_envs, worker_seeds
from npc_sdk.train.curriculum import STAGES
from npc_sdk.train.models import ModelSpec, NavNet

__all__ = [
    "GradientCompressor",
    "RayEpisodes",
    "RayWorkers",
    "RolloutActor",
    "SparseGradient",
    "actor_name",
    "start_actors",
    "start_ray",
]

MAX_FAILURES_IN_A_ROW = 3
"""Consecutive failures of one actor's slot after which the run stops with the error."""
CALLS_IN_FLIGHT = 2
"""Rollout calls queued on each actor: when one returns, the next is playing already, so the actor
does not wait for the learner's round trip (the gradient's transfer, its update, the next call)."""


class _Value:
    """A value the learner thread and the monitor share (the local backend's ``mp.Value``)."""

    def __init__(self, value: int) -> None:
        self.value = value


def _flat(tensors) -> np.ndarray:
    return parameters_to_vector([t.detach() for t in tensors]).numpy()


def _tensor(flat: np.ndarray) -> torch.Tensor:
    """A float32 array from the object store as a tensor, without copying it. The array is read-only
    there; every caller only reads the tensor (into parameters, or as a gradient the optimizer reads)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
        return torch.from_numpy(flat)


class SparseGradient(NamedTuple):
    """A gradient's largest entries: their flat ``indices`` (unique, int32) and ``values`` (float32)."""

    indices: np.ndarray
    values: np.ndarray


THRESHOLD_SAMPLE = 100_000
"""Entries the compressor's magnitude threshold is estimated from (every n-th one of the gradient)."""


class GradientCompressor:
    """Top-k sparsification with error feedback (``a3c.gradient_density``; Lin et al. 2018, Deep
    Gradient Compression): each gradient is added to what the previous ones left unsent, the entries of
    the largest magnitude (``density`` of them) are sent and zeroed, the rest waits for the next
    rollout. Nothing is dropped, only delayed. The threshold is the magnitude the sent share would
    have in an evenly strided sample of :data:`THRESHOLD_SAMPLE` entries (a full selection costs 3x
    more), so a gradient sends about, not exactly, that share. At density 1 the gradient goes whole."""

    def __init__(self, size: int, density: float) -> None:
        self.size, self.density = size, density
        self.residual = np.zeros(size, np.float32) if density < 1.0 else None
        self.stride = max(1, size // THRESHOLD_SAMPLE)
        # Buffers reused every rollout: fresh 11.6 MB arrays cost their page faults each time.
        self._magnitude = np.empty(size if density < 1.0 else 0, np.float32)
        self._mask = np.empty(size if density < 1.0 else 0, np.bool_)

    def encode(self, flat: np.ndarray) -> np.ndarray | SparseGradient:
        """What to send of the flat gradient ``flat``: itself at density 1, else its largest entries."""
        if self.residual is None:
            return flat
        self.residual += flat
        return self._select()

    def encode_tensors(self, grads: list[torch.Tensor]) -> np.ndarray | SparseGradient:
        """:meth:`encode` of a gradient given one tensor per parameter (added into the carried entries
        in place, without building the flat copy first)."""
        if self.residual is None:
            return _flat(grads)
        offset = 0
        for g in grads:
            n = g.numel()
            self.residual[offset : offset + n] += g.detach().reshape(-1).numpy()
            offset += n
        if offset != self.size:
            raise ValueError(f"a gradient of {offset} entries for a compressor of {self.size}")
        return self._select()

    def _select(self) -> SparseGradient:
        acc = self.residual
        assert acc is not None
        magnitude = np.abs(acc, out=self._magnitude)
        sample = magnitude[:: self.stride]
        keep = max(1, round(len(sample) * self.density))
        threshold = np.partition(sample, len(sample) - keep)[len(sample) - keep]
        if threshold == 0:
            np.greater(magnitude, threshold, out=self._mask)
        else:
            np.greater_equal(magnitude, threshold, out=self._mask)
        chosen = np.flatnonzero(self._mask)
        sent = SparseGradient(chosen.astype(np.int32), acc[chosen])  # fancy indexing copies
        acc[chosen] = 0.0
        return sent


def _add(total: np.ndarray, grads: np.ndarray | SparseGradient) -> None:
    """Add an actor's gradient, whole or sparse, into ``total`` (its indices are unique)."""
    if isinstance(grads, SparseGradient):
        total[grads.indices] += grads.values
    else:
        total += grads


def _mean(batch: list[np.ndarray | SparseGradient], size: int) -> np.ndarray:
    """The mean of the gradients in ``batch`` (a lone whole one is returned as it is, unread)."""
    if len(batch) == 1 and not isinstance(batch[0], SparseGradient):
        return batch[0]
    total = np.zeros(size, np.float32)
    for g in batch:
        _add(total, g)
    total /= len(batch)
    return total


@ray.remote(num_cpus=1)
class RolloutActor:
    """One rollout worker: its envs, a copy of the network, a :class:`Worker` over them."""

    def __init__(self, rank: int, seed: int, config: dict[str, Any], replay=None, env_factory=None) -> None:
        from npc_sdk.train.envs import model_spec

        cfg, self.envs = worker_envs(config, seed, env_factory)
        self.rank, self.seed, self.config = rank, seed, cfg
        self.spec = model_spec(cfg)  # the network the Worker plays (``local``): the learner sends its weights
        # The pretraining plays the config's env: the worker's own, or one built when first asked for.
        self.teacher_env = self.envs[0] if env_factory is None else None
        self.stage = "easy"
        self.worker: Worker | None = None
        self.replay = replay
        self.compressor: GradientCompressor | None = None

    def _worker(self) -> Worker:
        if self.worker is None:
            self.worker = Worker(
                self.envs, None, None, self.config, self.seed, lambda: self.stage, self.replay, spec=self.spec
            )
        return self.worker

    def step(self, weights: np.ndarray, stage: str):
        """A rollout and its gradient from ``weights``: ``(episodes, stats, played, gradient)``, the
        gradient flat and whole, or its largest entries (:class:`GradientCompressor`, at
        ``a3c.gradient_density`` < 1), or None when nothing was played.

        The weights go straight into the network the worker plays (one copy, from the object store's
        read-only array)."""
        self.stage = stage
        worker = self._worker()
        vector_to_parameters(_tensor(weights), worker.local.parameters())
        episodes, stats, played, grads = worker.compute(sync=False)
        if grads is None:
            return episodes, stats, played, None
        if self.compressor is None:
            size = sum(g.numel() for g in grads)
            self.compressor = GradientCompressor(size, self.config.a3c.gradient_density)
        return episodes, stats, played, self.compressor.encode_tensors(grads)

    def node(self) -> str:
        """Where this actor runs: its node's IP and id (for the run's events.log)."""
        context = ray.get_runtime_context()
        return f"{ray.util.get_node_ip_address()} {context.get_node_id()[:12]}"

    def set_replay(self, replay) -> None:
        """The pretraining's labelled states, for the replay term (before the first :meth:`step`)."""
        self.replay = replay
        self.worker = None

    def _teacher_env(self):
        """The config's env for the pretraining (the A* teacher needs the reference sim)."""
        if self.teacher_env is None:
            from npc_sdk.train.envs import make_env

            self.teacher_env = make_env(self.config)
        return self.teacher_env

    def expert(self, seeds: list[int], difficulty: str, reward_scale: float, gamma: float):
        """A* plays the tasks of ``seeds``: its labelled states and how many it reached."""
        from npc_sdk.train.demos import Demonstrations
        from npc_sdk.train.imitation import collect_expert_seeds, make_teacher

        env = self._teacher_env()
        data = Demonstrations()
        wins = collect_expert_seeds(
            env, make_teacher(env, self.config.pretrain), seeds, difficulty, data, reward_scale, gamma
        )
        return data.arrays(), wins

    def dagger(
        self, weights: np.ndarray, spec: dict[str, Any], seeds: list[int], beta: float, draw_seed: int
    ):
        """The network plays the tasks of ``seeds`` with A* labelling every grounded state (DAgger);
        A*'s command is played instead with probability ``beta``. Returns the labelled states, the
        successes and the episode lengths."""
        from npc_sdk.train.demos import Demonstrations
        from npc_sdk.train.imitation import make_teacher, play_seeds

        net = NavNet(ModelSpec(**spec))
        vector_to_parameters(torch.from_numpy(np.array(weights)), net.parameters())
        env = self._teacher_env()
        data = Demonstrations()
        generator = torch.Generator().manual_seed(draw_seed)
        rng = np.random.default_rng(draw_seed)
        wins, lengths = play_seeds(
            net, env, seeds, generator=generator, teacher=make_teacher(env, self.config.pretrain), data=data,
            beta=beta, rng=rng,
        )  # fmt: skip
        return data.arrays(), wins, lengths


CONNECT_TIMEOUT = 10.0
"""Seconds ``--address`` is given to answer before training starts (a TCP connect to its port)."""


def check_address(address: str) -> None:
    """``--address`` as Ray takes it (``HOST:PORT``, ``ray://HOST:PORT``, ``auto``), and reachable:
    a clear error naming it, instead of Ray's ValueError or a connect that does not end."""
    import socket

    if address in ("auto", "local"):
        return
    target = address[len("ray://") :] if address.startswith("ray://") else address
    host, sep, port = target.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise NpcSdkError(
            f"--address {address!r}: expected HOST:PORT (e.g. 10.0.0.5:6379), ray://HOST:PORT or auto"
        )
    octets = host.split(".")
    if all(o.isdigit() for o in octets) and (len(octets) != 4 or any(int(o) > 255 for o in octets)):
        raise NpcSdkError(f"--address {address!r}: {host} is not an IPv4 address")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT).close()
    except OSError as e:
        raise NpcSdkError(
            f"--address {address}: the Ray cluster cannot be reached ({e.strerror or e}) within "
            f"{CONNECT_TIMEOUT:g} s: start it there with `ray start --head --port {port}`, or check it"
        ) from None


def start_ray(address: str | None, workers: int) -> bool:
    """Connect to the cluster at ``address``, or start a local instance with a CPU per worker. True
    when this call started it (and the caller shuts it down)."""
    if ray.is_initialized():
        return False
    if address:
        check_address(address)
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    return True


class RayWorkers:
    """The rollout actors and the learner thread: what the trainer's monitor watches (the local
    backend's ``_Workers``, with the same ``queue``, ``decisions``, ``stage``, ``dead`` and
    ``shut_down``)."""

    def __init__(self, run, actors: list, replay: dict[str, np.ndarray] | None, env_factory=None) -> None:
        config = run.config
        self.run = run
        self.actors = actors
        self.count = len(actors)
        self.queue: queue.Queue = queue.Queue()
        self.decisions = _Value(run.decisions0)
        self.stage = _Value(STAGES.index(run.curriculum.stage))
        self.error: str | None = None
        self.replaced = 0
        self.started = [0] * self.count
        """Per worker, the replacements started (their names count up)."""
        self._config = config.to_dict()
        self._env_factory = env_factory
        self._seeds = worker_seeds(config.seed, run.generation, self.count)
        self._replay = None
        if replay is not None:  # put once; every actor (and every replacement) reads the same copy
            self._replay = ray.put({k: np.asarray(v) for k, v in replay.items()})
            ray.get([a.set_replay.remote(self._replay) for a in actors])
        for rank, where in enumerate(ray.get([a.node.remote() for a in actors])):
            self._log(f"worker {rank} runs on node {where}")
        density = config.a3c.gradient_density
        if density < 1.0:
            self._log(
                f"actors send the largest {density:.2%} of each gradient's entries, the rest carried over "
                "(a3c.gradient_density)"
            )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._learn, name="npc-sdk-ray-learner", daemon=True)
        self._thread.start()

    def _new(self, rank: int, seed: int):
        self.started[rank] += 1
        name = actor_name(self.run.ray_token, rank, self.started[rank])
        return RolloutActor.options(  # type: ignore[attr-defined]  # ray.remote adds it
            name=name
        ).remote(rank, seed, self._config, self._replay, self._env_factory)

    def _weights(self):
        """The learner's current weights in the object store (copied under the lock, put outside it)."""
        with self.run.lock:
            flat = _flat(self.run.shared.parameters())
        return ray.put(flat)

    def _log(self, text: str) -> None:
        line = f"{time.strftime('%Y-%m-%d %H:%M:%S')} {text}"
        print(f"{self.run.dir}: {text}", file=sys.stderr)
        with (self.run.dir / "events.log").open("a") as f:
            f.write(line + "\n")

    def _learn(self) -> None:
        try:
            self._loop()
        except Exception:
            self.error = f"the Ray learner failed:\n{traceback.format_exc()}"

    def _loop(self) -> None:
        """Send rollouts, and apply the gradients that have come back since the last step in one
        optimizer step (their mean): the learner's cost per worker falls as the workers grow, where one
        step per gradient capped the cluster at about 7 workers (docs/training-at-scale.md). Each
        gradient's staleness (the steps taken since the weights it was computed on) goes to
        ``learner.csv`` with the step."""
        weights = self._weights()
        version = 0  # optimizer steps taken: the weights a call carries are of this version
        stage = STAGES[self.stage.value]
        inflight: dict = {}  # call -> (rank, which actor of that rank: self.started[rank], version)
        failures = [0] * self.count
        log = _LearnerLog(self.run.dir / "learner.csv")
        size = sum(p.numel() for p in self.run.shared.parameters())

        def submit(rank: int, count: int = 1) -> None:
            for _ in range(count):
                inflight[self.actors[rank].step.remote(weights, stage)] = (rank, self.started[rank], version)

        for r in range(self.count):
            submit(r, CALLS_IN_FLIGHT)
        try:
            while inflight and not self._stop.is_set():
                ready, _ = ray.wait(list(inflight), num_returns=1, timeout=0.2)
                if not ready:
                    continue
                rest = [c for c in inflight if c != ready[0]]
                if rest:  # every other result that is in already: one step for them all
                    more, _ = ray.wait(rest, num_returns=len(rest), timeout=0)
                    ready += more
                batch: list[np.ndarray | SparseGradient] = []
                staleness: list[int] = []
                results = _gather(ready)
                for call in ready:
                    rank, which, v = inflight.pop(call)
                    outcome = self._outcome(results[call], rank, which == self.started[rank], failures)
                    if outcome is None:
                        return  # self.error says why
                    episodes, stats, played, grads, calls = outcome
                    stage = STAGES[self.stage.value]
                    if stage != "done":
                        submit(rank, calls)
                    if grads is not None:
                        batch.append(grads)
                        staleness.append(version - v)
                        self.decisions.value += played
                    for ep in episodes:
                        self.queue.put(Report("episode", rank, ep))
                    if stats is not None:
                        self.queue.put(Report("update", rank, stats))
                if batch:
                    mean = _mean(batch, size)
                    with self.run.lock:
                        apply_gradients(self.run.shared, self.run.optimizer, _unflat(mean, self.run.shared))
                    version += 1
                    weights = self._weights()
                    log.write(version, staleness)
        finally:
            log.close()

    def _outcome(self, result, rank: int, current: bool, failures: list[int]):
        """One call's ``result`` (its return value, or the RayError it raised):
        ``(episodes, stats, played, gradient or None, calls to submit)``; a dead actor is replaced (its
        queue refilled); None when a worker failed too often (``self.error``)."""
        if isinstance(result, RayError):  # the actor died, its env raised, or its node (and result) was lost
            e = result
            if not current:  # a call queued on an actor already replaced: it died with it
                return [], None, 0, None, 0
            failures[rank] += 1
            if failures[rank] >= MAX_FAILURES_IN_A_ROW:
                self.error = f"worker {rank} failed {failures[rank]} times in a row:\n{e}"
                return None
            self.replaced += 1
            seed = int(np.random.SeedSequence([self._seeds[rank], self.replaced]).generate_state(1)[0])
            self._log(f"worker {rank} died ({_why(e)}); replaced by a new actor")
            try:
                ray.kill(self.actors[rank])
            except Exception as kill_error:  # already gone: nothing to stop
                self._log(f"worker {rank}: ray.kill of the dead actor said {kill_error}")
            self.actors[rank] = self._new(rank, seed)
            return [], None, 0, None, CALLS_IN_FLIGHT  # the new actor's queue
        episodes, stats, played, grads = result
        if current:
            failures[rank] = 0
        # Pipelined: the actor has its next call queued already and plays it while this gradient is
        # applied; the call sent now, on the weights at hand, keeps CALLS_IN_FLIGHT queued. Its
        # weights lack this gradient and the ones of the calls before it.
        return episodes, stats, played, grads, 1 if current else 0  # a replaced actor's late result

    def dead(self) -> str | None:
        """The run's fatal error, if the learner met one (a replaced actor is not one)."""
        if self.error is None and not self._thread.is_alive() and not self._stop.is_set():
            self.error = "the Ray learner thread stopped"
        return self.error

    def shut_down(self) -> None:
        """Stop the learner and the actors (a local Ray instance is shut down by its starter)."""
        self._stop.set()
        self._thread.join(timeout=30)
        for a in self.actors:
            try:
                ray.kill(a)
            except Exception as e:  # an actor that is gone already
                print(f"{self.run.dir}: stopping a Ray actor: {e}", file=sys.stderr)


def _gather(calls: list) -> dict:
    """Each call's return value, or the RayError it raised: one ``ray.get`` for them all (about 0.15
    ms of the learner's CPU a call less than one each, at 64 actors), one each when one of them failed."""
    try:
        return dict(zip(calls, ray.get(calls), strict=True))
    except RayError:
        out: dict = {}
        for call in calls:
            try:
                out[call] = ray.get(call)
            except RayError as e:
                out[call] = e
        return out


class _LearnerLog:
    """``learner.csv``: per optimizer step, the gradients it applied and their staleness."""

    def __init__(self, path: Path) -> None:
        new = not path.exists()
        self.f = path.open("a", buffering=1 << 16)
        if new:
            self.f.write("step,gradients,mean_staleness,max_staleness\n")

    def write(self, step: int, staleness: list[int]) -> None:
        self.f.write(f"{step},{len(staleness)},{sum(staleness) / len(staleness):.2f},{max(staleness)}\n")

    def close(self) -> None:
        self.f.close()


def _why(e: Exception) -> str:
    """One line on why an actor's call failed: the env's own exception, or how the actor died."""
    cause = getattr(e, "cause", None)
    if isinstance(e, RayTaskError) and cause is not None:
        return f"{type(cause).__name__} in its env or network: {cause}"[:300]
    text = str(e).strip()
    return f"{type(e).__name__}: {text.splitlines()[0] if text else 'no message'}"[:300]


def _unflat(flat: np.ndarray, model: NavNet) -> list[torch.Tensor]:
    """A flat gradient back to one tensor per parameter of ``model``."""
    params = list(model.parameters())
    parts = torch.split(_tensor(flat), [p.numel() for p in params])
    return [g.view_as(p) for g, p in zip(parts, params, strict=True)]


class RayEpisodes:
    """The pretraining's episodes on the actors (:func:`npc_sdk.train.imitation.pretrain`'s ``runner``):
    task seeds split across the actors in contiguous chunks, the results put back in seed order."""

    def __init__(self, actors: list) -> None:
        self.actors = actors

    def _chunks(self, seeds: list[int]) -> list[list[int]]:
        k = len(self.actors)
        bounds = np.linspace(0, len(seeds), k + 1).round().astype(int)
        return [seeds[bounds[i] : bounds[i + 1]] for i in range(k)]

    def expert(self, seeds: list[int], difficulty: str, reward_scale: float, gamma: float):
        parts = self._chunks(seeds)
        refs = [
            a.expert.remote(c, difficulty, reward_scale, gamma)
            for a, c in zip(self.actors, parts, strict=True)
            if c
        ]
        results = ray.get(refs)
        return [r[0] for r in results], sum(r[1] for r in results)

    def dagger(self, net: NavNet, seeds: list[int], beta: float, draw_seed: int):
        weights = ray.put(_flat(net.parameters()))
        spec = net.spec.to_dict()
        parts = self._chunks(seeds)
        refs = [
            a.dagger.remote(weights, spec, c, beta, draw_seed + i)
            for i, (a, c) in enumerate(zip(self.actors, parts, strict=True))
            if c
        ]
        results = ray.get(refs)
        return [r[0] for r in results], sum(r[1] for r in results), [n for r in results for n in r[2]]


def actor_name(token: str, rank: int, n: int) -> str:
    """The Ray name of worker ``rank``'s ``n``-th actor (0 first, then its replacements) in the run
    whose actors carry ``token``: ``npc-sdk-TOKEN-worker-RANK-N``."""
    return f"npc-sdk-{token}-worker-{rank}-{n}"


def start_actors(run, env_factory=None) -> list:
    """The rollout actors of ``run``, one per worker (:func:`actor_name` ``..., rank, 0``), started
    before its pretraining, which plays on them. ``run.ray_token`` tells this run's actors apart from
    others on the same cluster."""
    cfg = run.config.to_dict()
    seeds = worker_seeds(run.config.seed, run.generation, run.config.resolved_workers())
    return [
        RolloutActor.options(  # type: ignore[attr-defined]  # ray.remote adds it
            name=actor_name(run.ray_token, r, 0)
        ).remote(r, seed, cfg, None, env_factory)
        for r, seed in enumerate(seeds)
    ]
