"""Training throughput, local backend against Ray, and where the Ray learner saturates.

For each backend and worker count it trains the base preset on the city's easy tasks for
``--seconds`` of wall clock (a fresh run each time, ``npc_sdk.train.trainer.train``) and measures the
steady state from the run's ``metrics.csv``: decisions per second (the finished episodes' lengths over
the time they took) and episodes per minute, leaving out the first ``--warmup`` seconds (workers
starting, Ray's actors building their envs). Then it times the learner alone: one update as the Ray
driver applies it (the flat gradient back to tensors, Adam, the new weights flattened and put in the
object store), and from the measured updates per worker per second says how many workers one learner
can keep up with, for 8, 32 and 128 workers. Writes bench/results/ray_scaling.json.

    .venv/bin/python bench/ray_scaling.py [--seconds 90] [--warmup 20] [--workers 1,2]
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import time
from pathlib import Path

BUDGET = {"ray_throughput_within_pct": 15.0}


def steady_rate(run: Path, warmup: float) -> tuple[float, float, int]:
    """(decisions/s, episodes/min, episodes counted) after ``warmup`` seconds of the run."""
    with (run / "metrics.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if float(r["time"]) >= warmup]
    if len(rows) < 2:
        return 0.0, 0.0, len(rows)
    t0, t1 = float(rows[0]["time"]), float(rows[-1]["time"])
    decisions = sum(int(r["length"]) for r in rows[1:])
    span = max(t1 - t0, 1e-9)
    return decisions / span, (len(rows) - 1) / span * 60.0, len(rows) - 1


def learner_updates_per_second(seconds: float = 10.0) -> dict[str, float]:
    """What the Ray driver does per update, on the base network, as fast as it can."""
    import numpy as np
    import ray
    import torch

    from npc_sdk.train import ray_backend
    from npc_sdk.train.a3c import apply_gradients, make_optimizer
    from npc_sdk.train.config import load_config
    from npc_sdk.train.envs import model_spec
    from npc_sdk.train.models import NavNet

    torch.set_num_threads(1)
    config = load_config(None, "base")
    net = NavNet(model_spec(config))
    opt = make_optimizer(config.a3c.optimizer, net, config.a3c.lr)
    grads = (
        np.random.default_rng(0).normal(0, 1e-3, sum(p.numel() for p in net.parameters())).astype(np.float32)
    )
    started = ray_backend.start_ray(None, 1)
    try:
        n, t = 0, time.perf_counter()
        while time.perf_counter() - t < seconds:
            apply_gradients(net, opt, ray_backend._unflat(grads, net))
            ray.put(ray_backend._flat(net.parameters()))
            n += 1
        per_s = n / (time.perf_counter() - t)
    finally:
        if started:
            ray.shutdown()
    return {
        "updates_per_s": round(per_s, 1),
        "parameters": int(grads.size),
        "ms_per_update": round(1000 / per_s, 2),
    }


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine, write_result

    from npc_sdk.train.config import load_config
    from npc_sdk.train.trainer import train

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=90.0, help="wall clock per run (default 90)")
    ap.add_argument("--warmup", type=float, default=20.0, help="seconds left out at the start (default 20)")
    ap.add_argument("--workers", default="1,2", help="worker counts (default 1,2)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "ray_scaling.json"))
    args = ap.parse_args()
    counts = [int(w) for w in args.workers.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for workers in counts:
            for backend in ("local", "ray"):
                config = load_config(None, "base", {"a3c": {"workers": workers}})
                run = Path(tmp) / f"{backend}-{workers}"
                train(config, run, progress=False, max_seconds=args.seconds, backend=backend)
                dps, epm, n = steady_rate(run, args.warmup)
                rows.append(
                    {"backend": backend, "workers": workers, "decisions_per_s": round(dps, 1),
                     "episodes_per_min": round(epm, 1), "episodes_measured": n}
                )  # fmt: skip
                print(rows[-1], flush=True)
    for workers in counts:
        local = next(r for r in rows if r["backend"] == "local" and r["workers"] == workers)
        ray_row = next(r for r in rows if r["backend"] == "ray" and r["workers"] == workers)
        ray_row["vs_local"] = round(ray_row["decisions_per_s"] / max(local["decisions_per_s"], 1e-9), 3)
    learner = learner_updates_per_second()
    config = load_config(None, "base")
    ray_rows = [r for r in rows if r["backend"] == "ray"]
    per_worker = max(r["decisions_per_s"] / r["workers"] for r in ray_rows) / config.a3c.n_steps
    learner["updates_per_worker_per_s"] = round(per_worker, 2)
    learner["workers_one_learner_keeps_up_with"] = int(learner["updates_per_s"] / max(per_worker, 1e-9))
    learner["demand_updates_per_s"] = {str(n): round(n * per_worker, 1) for n in (8, 32, 128)}
    result = {
        "command": " ".join([".venv/bin/python", "bench/ray_scaling.py", *sys.argv[1:]]),
        "machine": machine(cores_used=max(counts)),
        "seconds_per_run": args.seconds,
        "warmup": args.warmup,
        "runs": rows,
        "learner": learner,
        "budget": BUDGET,
    }
    return write_result(args.out, result)


if __name__ == "__main__":
    raise SystemExit(main())
