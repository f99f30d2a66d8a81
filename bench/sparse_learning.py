"""What sparse gradients and staleness do to learning: the Ray backend's learning test on the
straight-ahead task (``tests/train/test_ray_backend.py``: the goal 4 m ahead, 2 workers, the tiny
config's base network, 500 episodes) at each ``a3c.gradient_density`` and seed. Per run: the episode
at which the moving average over 40 episodes reached 80 % (the curriculum's switch), the success of
the last 40 episodes, and the learner's mean staleness (``learner.csv``). Writes
bench/results/sparse_learning.json; docs/training-at-scale.md, "Staleness and sparse updates".

    .venv/bin/python bench/sparse_learning.py [--densities 1,0.01,0.003,0.001] [--seeds 0,1,2]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--densities", default="1,0.01,0.003,0.001", help="a3c.gradient_density values")
    ap.add_argument("--seeds", default="0,1,2", help="config seeds")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "sparse_learning.json"))
    args = ap.parse_args()
    sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "train"), str(ROOT / "bench")]
    import test_ray_backend as straight  # the learning test's env factory and metrics reader
    from conftest import _tiny_config
    from machine import machine, write_result

    from npc_sdk.train.trainer import train

    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in (int(s) for s in args.seeds.split(",")):
            for density in (float(d) for d in args.densities.split(",")):
                config = _tiny_config(
                    "base",
                    seed=seed,
                    curriculum={"max_episodes": 500, "window": 40, "easy_threshold": 0.8, "easy_review": 0.0},
                    a3c={"workers": 2, "n_steps": 20, "lr": 3e-4, "gradient_density": density},
                )
                run = Path(tmp) / f"seed{seed}-density{density:g}"
                train(config, run, progress=False, backend="ray", env_factory=straight.straight_ahead)
                summary = json.loads((run / "summary.json").read_text())
                success = [int(r["success"]) for r in straight.rows(run)]
                with (run / "learner.csv").open(newline="") as f:
                    staleness = [float(r["mean_staleness"]) for r in csv.DictReader(f)]
                runs.append(
                    {
                        "seed": seed,
                        "gradient_density": density,
                        "learnt_at": summary["stage_started"].get("hard"),
                        "last40_success": round(float(np.mean(success[-40:])), 3),
                        "mean_staleness": round(float(np.mean(staleness)), 2),
                    }
                )
                print(runs[-1], flush=True)
    result = {
        "command": " ".join([".venv/bin/python", "bench/sparse_learning.py", *sys.argv[1:]]),
        "machine": machine(cores_used=2),
        "runs": runs,
    }
    return write_result(Path(args.out), result)


if __name__ == "__main__":
    raise SystemExit(main())
