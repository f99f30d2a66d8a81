"""The Ray learner's capacity, measured on 2 cores: synthetic actors that replay a recorded gradient at a
set rate (no env, no network: each sleeps its rollout's time, then hands back the gradient), against
the real learner loop (``ray_backend.RayWorkers``: the results in since the last step averaged into
one optimizer step, the weights put once per step).

For the base and the guided networks it first times real rollouts (a ``Worker`` of the preset on its
env, one core) to know one worker's gradients per second, then offers the learner 1 to 64 synthetic
actors, each replaying at that real worker's rate times ``--speedup`` (so few actors saturate the
learner without the cores they would need), and counts the gradients the learner absorbs per second
(``RUN/learner.csv``). The learner's capacity in worker-equivalents is its saturated absorb rate over
one real worker's rate. Writes bench/results/learner_capacity.json.

    .venv/bin/python bench/learner_capacity.py [--seconds 20] [--speedup 40]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

BUDGET = {"guided_worker_equivalents": 64}


def _worker_rate(preset: str, rollouts: int) -> tuple[float, np.ndarray, int]:
    """(gradients/s of one real worker of ``preset``, one flat gradient it computed, decisions a rollout)."""
    import torch

    from npc_sdk.train.a3c import Worker, worker_envs
    from npc_sdk.train.config import load_config
    from npc_sdk.train.envs import model_spec
    from npc_sdk.train.ray_backend import _flat

    torch.set_num_threads(1)
    config = load_config(None, preset)
    cfg, envs = worker_envs(config.to_dict(), 0, None)
    worker = Worker(envs, None, None, cfg, 0, lambda: "hard", None, spec=model_spec(cfg))
    worker.compute(sync=False)  # the envs' first resets and the first batches out of the way
    t = time.perf_counter()
    played = 0
    grads = None
    for _ in range(rollouts):
        _, _, n, g = worker.compute(sync=False)
        played += n
        grads = g if g is not None else grads
    seconds = time.perf_counter() - t
    assert grads is not None
    return rollouts / seconds, _flat(grads), played // rollouts


def _absorb(preset: str, grads: np.ndarray, played: int, period: float, actors: int, seconds: float) -> dict:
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
        d0, t0 = workers.decisions.value, time.perf_counter()
        time.sleep(seconds)
        d1, t1 = workers.decisions.value, time.perf_counter()
        workers.shut_down()
        assert workers.error is None, workers.error
        with (Path(tmp) / "learner.csv").open(newline="") as f:
            steps = list(csv.DictReader(f))
    applied = (d1 - d0) / played / (t1 - t0)  # each gradient counts its rollout's decisions
    return {
        "actors": actors,
        "offered_per_s": round(actors / period, 1),
        "absorbed_per_s": round(applied, 1),
        "mean_gradients_per_step": round(sum(int(r["gradients"]) for r in steps) / max(len(steps), 1), 2),
        "mean_staleness": round(float(np.mean([float(r["mean_staleness"]) for r in steps])), 2)
        if steps
        else None,
    }


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0, help="seconds each learner measurement runs")
    ap.add_argument("--speedup", type=float, default=40.0, help="synthetic actors replay this much faster")
    ap.add_argument("--rollouts", type=int, default=20, help="real rollouts timed per preset")
    ap.add_argument("--actors", default="1,4,16,64", help="synthetic actor counts")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "learner_capacity.json"))
    args = ap.parse_args()
    import ray

    from npc_sdk.io import atomic_write_text

    result: dict = {"command": ".venv/bin/python bench/learner_capacity.py", "budget": BUDGET, "presets": {}}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        for preset in ("base", "guided"):
            rate, grads, played = _worker_rate(preset, args.rollouts)
            period = 1.0 / (rate * args.speedup)
            rows = [
                _absorb(preset, grads, played, period, int(n), args.seconds) for n in args.actors.split(",")
            ]
            capacity = max(r["absorbed_per_s"] for r in rows)
            entry = {
                "worker_gradients_per_s": round(rate, 3),
                "decisions_per_rollout": played,
                "gradient_mb": round(grads.nbytes / 1e6, 2),
                "rows": rows,
                "capacity_gradients_per_s": capacity,
                "worker_equivalents": round(capacity / rate, 1),
            }
            print(json.dumps({preset: entry}))
            result["presets"][preset] = entry
    finally:
        ray.shutdown()
    result["machine"] = machine(cores_used=2)
    atomic_write_text(Path(args.out), json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
