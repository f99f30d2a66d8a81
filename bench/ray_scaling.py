"""Training on Ray: throughput against the local backend, and the learner's capacity.

``throughput``: for each backend and worker count it trains the base preset on the city's easy tasks
for ``--seconds`` of wall clock (a fresh run each time, ``npc_sdk.train.trainer.train``) and measures
the steady state from the run's ``metrics.csv``: decisions per second (the finished episodes' lengths
over the time they took) and episodes per minute, leaving out the first ``--warmup`` seconds (workers
starting, Ray's actors building their envs).

``learner``: how many workers one learner keeps up with, in worker-equivalents of the base and the
guided networks, with whole and with sparse gradients (``learner_capacity.py``: synthetic actors
replaying a real worker's gradient at a set rate against the real learner loop, 1 to 64 of them, on
this machine's 2 cores). Budget: 64 worker-equivalents of the guided network.

Writes bench/results/ray_scaling.json (a part not measured keeps its figures there).

    .venv/bin/python bench/ray_scaling.py [--parts throughput,learner] [--seconds 90] [--workers 1,2]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
from pathlib import Path

BUDGET = {"guided_worker_equivalents": 64}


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


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import write_result

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=90.0, help="wall clock per training run (default 90)")
    ap.add_argument("--warmup", type=float, default=20.0, help="seconds left out at the start (default 20)")
    ap.add_argument("--workers", default="1,2", help="worker counts (default 1,2)")
    ap.add_argument(
        "--parts",
        default="throughput,learner",
        help="what to measure: throughput (the training runs), learner (its capacity), or both (default); "
        "a part not measured keeps its figures from --out",
    )
    ap.add_argument("--capacity-seconds", type=float, default=20.0, help="seconds per capacity measurement")
    ap.add_argument("--speedup", type=float, default=40.0, help="synthetic actors replay this much faster")
    ap.add_argument("--actors", default="1,4,16,64", help="synthetic actor counts (default 1,4,16,64)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "ray_scaling.json"))
    args = ap.parse_args()
    parts = set(args.parts.split(","))
    if not parts or parts - {"throughput", "learner"}:
        ap.error(f"--parts {args.parts!r}: expected throughput, learner or both")
    out = Path(args.out)
    result = json.loads(out.read_text()) if out.exists() else {}
    result["budget"] = BUDGET
    if "throughput" in parts:
        result.update(throughput(args))
    if "learner" in parts:
        result["learner"] = learner(args)
    return write_result(out, result)


def throughput(args) -> dict:
    """Each backend and worker count trained for ``args.seconds``: the steady state's rates."""
    from machine import machine

    from npc_sdk.train.config import load_config
    from npc_sdk.train.trainer import train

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
    return {
        "command": " ".join([".venv/bin/python", "bench/ray_scaling.py", *sys.argv[1:]]),
        "machine": machine(cores_used=max(counts)),
        "seconds_per_run": args.seconds,
        "warmup": args.warmup,
        "runs": rows,
    }


def learner(args) -> dict:
    """The learner's capacity in worker-equivalents (``learner_capacity.measure``) on a local Ray of
    this machine's two cores."""
    import ray
    from learner_capacity import measure
    from machine import machine

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        result = measure(args.capacity_seconds, args.speedup, actors=args.actors)
    finally:
        ray.shutdown()
    result["command"] = " ".join([".venv/bin/python", "bench/ray_scaling.py", *sys.argv[1:]])
    result["machine"] = machine(cores_used=2)
    return result


if __name__ == "__main__":
    raise SystemExit(main())
