"""Episodes and wall-clock to 90 % hard success: preset base, 2 workers, the default city scene.

The run is resumable: each invocation trains for at most --minutes, then this script reads the run's
metrics and reports where the curriculum stands. Run it again until the run is done.

    .venv/bin/python bench/train_to_success.py [--minutes 30] [--run bench/results/train_to_success/run]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def first_reaching(successes: list[int], threshold: float, window: int) -> int | None:
    """1-based index of the first episode whose moving average over ``window`` reaches ``threshold``."""
    total = 0
    for i, s in enumerate(successes):
        total += s
        if i >= window:
            total -= successes[i - window]
        if i + 1 >= window and total / window >= threshold:
            return i + 1
    return None


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--run", default=str(Path(__file__).parent / "results" / "train_to_success" / "run"))
    ap.add_argument("--preset", default="base")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    from npc_sdk.train.config import load_config
    from npc_sdk.train.reports import plot_runs, read_metrics
    from npc_sdk.train.trainer import train

    run = Path(args.run)
    resume = (run / "checkpoints" / "latest.pt").exists()
    config = None if resume else load_config(None, args.preset, {"a3c": {"workers": args.workers}})
    result = train(config, run, resume=resume, progress=True, max_seconds=args.minutes * 60)
    rows = read_metrics(run)
    summary = json.loads((run / "summary.json").read_text())
    started = summary.get("stage_started", {})
    easy = [int(r["success"]) for r in rows if r["stage"] == "easy"]
    reached = result.stage == "done" and result.success_rate >= 0.9
    out = {
        "preset": args.preset,
        "workers": args.workers,
        "machine": machine(cores_used=args.workers),
        "episodes": result.episodes,
        "stage": result.stage,
        "wall_clock_min": round(result.seconds / 60, 1),
        "episodes_to_50pct_easy": started.get("hard"),
        "easy_episodes_to_50pct": first_reaching(easy, 0.5, 100),
        "hard_stage_started_at_episode": started.get("hard"),
        "episodes_to_90pct_hard": started.get("done") if reached else None,
        "final_success_moving_average": round(result.success_rate, 3),
        "reached_90pct_hard": reached,
    }
    plot_runs([run], run.parent / "curve.png")
    from npc_sdk.io import atomic_write_text

    atomic_write_text(run.parent / "train_to_success.json", json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
