"""The Ray learner's capacity, measured on 2 cores: synthetic actors that replay a recorded gradient at a
set rate (no env, no network: each sleeps its rollout's time, then hands back the gradient), against
the real learner loop (``ray_backend.RayWorkers``: the results in since the last step averaged into
one optimizer step, the weights put once per step).

For the base and the guided networks it first times real rollouts (a ``Worker`` of the preset on its
env, one core, each gradient flattened and compressed as an actor sends it) to know one worker's
gradients per second, then offers the learner 1 to 64 synthetic actors, each replaying that worker's
last gradient at its rate times ``--speedup`` (so few actors saturate the learner without the cores
they would need), and counts the gradients the learner absorbs per second and the CPU its process
spends on each (every thread of it: the learner loop and Ray's own threads). Two capacities follow:

- the learner's own: gradients per second of its process's CPU (1 / its CPU per gradient at
  saturation), what it absorbs on a core of its own, as on a cluster's head node where the actors'
  work is on their nodes. The learner's capacity in worker-equivalents is that over one real
  worker's rate;
- on these 2 shared cores: the gradients per second it absorbed while the 64 synthetic actors' own
  Ray calls (1 to 2.5 ms of CPU each on this machine) shared the two cores with it.

Each is measured with whole gradients and with the sparse ones actors send by default
(``a3c.gradient_density``). bench/ray_scaling.py runs it (its ``learner`` part):

    .venv/bin/python bench/ray_scaling.py --parts learner [--capacity-seconds 20] [--speedup 40]
"""

from __future__ import annotations

import csv
import json
import tempfile
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np


def _worker_rate(preset: str, rollouts: int, density: float) -> tuple[float, object, int]:
    """(gradients/s of one real worker of ``preset``, the last gradient it sent, decisions a rollout).

    The worker does what a Ray actor does per rollout: ``Worker.compute``, the gradient flattened, and
    at ``density`` < 1 its largest entries picked (``GradientCompressor``), all of it timed."""
    import torch

    from npc_sdk.train.a3c import Worker, worker_envs
    from npc_sdk.train.config import load_config
    from npc_sdk.train.envs import model_spec
    from npc_sdk.train.ray_backend import GradientCompressor

    torch.set_num_threads(1)
    config = load_config(None, preset)
    cfg, envs = worker_envs(config.to_dict(), 0, None)
    worker = Worker(envs, None, None, cfg, 0, lambda: "hard", None, spec=model_spec(cfg))
    worker.compute(sync=False)  # the envs' first resets and the first batches out of the way
    compressor = GradientCompressor(sum(p.numel() for p in worker.local.parameters()), density)
    t = time.perf_counter()
    played = 0
    sent = None
    for _ in range(rollouts):
        _, _, n, g = worker.compute(sync=False)
        played += n
        sent = compressor.encode_tensors(g) if g is not None else sent
    seconds = time.perf_counter() - t
    assert sent is not None
    return rollouts / seconds, sent, played // rollouts


def _nbytes(sent) -> int:
    return sum(a.nbytes for a in sent) if isinstance(sent, tuple) else sent.nbytes


def _cpu() -> float:
    """CPU seconds of this process, every thread: the learner's loop and Ray's own threads in it."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _absorb(preset: str, grads, played: int, period: float, actors: int, seconds: float) -> dict:
    """Gradients per second the learner applies with ``actors`` synthetic actors of ``period`` s."""
    import ray
    import torch

    from npc_sdk.train.a3c import make_optimizer
    from npc_sdk.train.config import load_config
    from npc_sdk.train.envs import model_spec
    from npc_sdk.train.models import NavNet
    from npc_sdk.train.ray_backend import RayWorkers

    @ray.remote(num_cpus=0)
    class Replay:
        def __init__(self, grads, period: float, played: int) -> None:
            self.grads, self.period, self.played = grads, period, played

        def set_replay(self, replay) -> None:
            del replay

        def node(self) -> str:
            return "synthetic"

        def step(self, weights, stage: str):
            del weights, stage
            time.sleep(self.period)
            return [], None, self.played, self.grads

    config = load_config(None, preset)
    net = NavNet(model_spec(config))
    with tempfile.TemporaryDirectory() as tmp:
        run = SimpleNamespace(
            config=config,
            decisions0=0,
            curriculum=SimpleNamespace(stage="hard"),
            generation=0,
            ray_token="bench",
            shared=net,
            optimizer=make_optimizer(config.a3c.optimizer, net, config.a3c.lr),
            lock=threading.Lock(),
            dir=Path(tmp),
        )
        ref = ray.put(grads)
        pool = [Replay.remote(ref, period, played) for _ in range(actors)]
        ray.get([a.set_replay.remote(None) for a in pool])  # every actor up before the clock starts
        torch.set_num_threads(1)
        workers = RayWorkers(run, pool, None)
        time.sleep(min(2.0, seconds / 4))  # the first calls' round trips
        d0, t0, c0 = workers.decisions.value, time.perf_counter(), _cpu()
        time.sleep(seconds)
        d1, t1, c1 = workers.decisions.value, time.perf_counter(), _cpu()
        workers.shut_down()
        assert workers.error is None, workers.error
        with (Path(tmp) / "learner.csv").open(newline="") as f:
            steps = list(csv.DictReader(f))
    applied = (d1 - d0) / played / (t1 - t0)  # each gradient counts its rollout's decisions
    cpu_ms = (c1 - c0) * 1000 / max((d1 - d0) / played, 1)
    return {
        "actors": actors,
        "offered_per_s": round(actors / period, 1),
        "absorbed_per_s": round(applied, 1),
        "learner_cpu_ms_per_gradient": round(cpu_ms, 3),
        "mean_gradients_per_step": round(sum(int(r["gradients"]) for r in steps) / max(len(steps), 1), 2),
        "mean_staleness": round(float(np.mean([float(r["mean_staleness"]) for r in steps])), 2)
        if steps
        else None,
    }


def measure(seconds: float = 20.0, speedup: float = 40.0, rollouts: int = 20, actors: str = "1,4,16,64",
            densities: list[float] | None = None) -> dict:  # fmt: skip
    """The learner's capacity for the base and the guided networks at each gradient density (default:
    whole gradients and ``a3c.gradient_density``'s default), with ``ray`` already started on this
    machine's cores."""
    from npc_sdk.train.config import A3CConfig

    if densities is None:
        densities = sorted({1.0, A3CConfig().gradient_density}, reverse=True)
    result: dict = {"speedup": speedup, "seconds": seconds, "presets": {}}
    for preset in ("base", "guided"):
        for density in densities:
            rate, grads, played = _worker_rate(preset, rollouts, density)
            period = 1.0 / (rate * speedup)
            rows = [_absorb(preset, grads, played, period, int(n), seconds) for n in actors.split(",")]
            shared = max(r["absorbed_per_s"] for r in rows)
            cpu_ms = min(r["learner_cpu_ms_per_gradient"] for r in rows)
            entry = {
                "worker_gradients_per_s": round(rate, 3),
                "decisions_per_rollout": played,
                "gradient_mb": round(_nbytes(grads) / 1e6, 3),
                "rows": rows,
                "capacity_gradients_per_s": round(1000.0 / cpu_ms, 1),
                "worker_equivalents": round(1000.0 / cpu_ms / rate, 1),
                "shared_cores_gradients_per_s": shared,
                "shared_cores_worker_equivalents": round(shared / rate, 1),
            }
            print(json.dumps({preset: {f"{density:g}": entry}}), flush=True)
            result["presets"].setdefault(preset, {})[f"{density:g}"] = entry
    return result
