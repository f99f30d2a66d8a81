"""Reading run directories for reports: training curves (Fig. 9)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from npc_sdk.errors import NpcSdkError

__all__ = ["plot_runs", "read_metrics"]


def read_metrics(run: str | Path) -> list[dict[str, str]]:
    """The rows of a run's metrics.csv."""
    p = Path(run) / "metrics.csv"
    try:
        with p.open(newline="") as f:
            return list(csv.DictReader(f))
    except FileNotFoundError as e:
        raise NpcSdkError(f"{p}: no metrics here; expected a run directory made by npc-sdk train") from e


def _stage_marks(run: Path) -> dict[str, int]:
    for name in ("summary.json",):
        f = run / name
        if f.exists():
            return {k: int(v) for k, v in json.loads(f.read_text()).get("stage_started", {}).items()}
    from npc_sdk.train.checkpoint import load_checkpoint

    try:
        return {k: int(v) for k, v in load_checkpoint(run)["curriculum"]["stage_started"].items()}
    except NpcSdkError:
        return {}


def _eval_curve(path: Path) -> tuple[str, list[int]]:
    """The label and per-episode successes of an ``npc-sdk eval`` result (eval.json or its folder)."""
    from npc_sdk.errors import ConfigError
    from npc_sdk.validation import read_json_document

    f = path / "eval.json" if path.is_dir() else path
    d = read_json_document(f, ConfigError)
    if not isinstance(d, dict) or not isinstance(d.get("successes"), list):
        raise NpcSdkError(f"{f}: not an npc-sdk eval result (no successes list)")
    who = d.get("preset") if d.get("agent") == "policy" else d.get("agent")
    return f"{who}, {d.get('difficulty')} test phase ({d.get('success_rate', 0):.2f})", [
        int(x) for x in d["successes"]
    ]


def plot_runs(runs: list[str | Path], out: str | Path, window: int = 100) -> Path:
    """Fig. 9: training success, moving average of the last ``window`` episodes, every run on one plot.
    An ``npc-sdk eval`` result (its eval.json or folder) is drawn as its test curve (Fig. 10), so a
    policy and the A* baseline on the same episodes share one figure."""
    from npc_sdk.plotting import plot_success_curves

    curves, marks = {}, {}
    tests = 0
    for r in runs:
        run = Path(r)
        if run.name == "eval.json" or (run / "eval.json").exists():
            label, successes = _eval_curve(run)
            curves[label] = successes
            tests += 1
            continue
        rows = read_metrics(run)
        preset = "?"
        if (run / "config.json").exists():
            preset = json.loads((run / "config.json").read_text()).get("preset", "?")
        label = f"{run.name} ({preset})"
        curves[label] = [int(row["success"]) for row in rows]
        marks[label] = _stage_marks(run)
    kind = "Test-phase success (Fig. 10 style)" if tests == len(curves) else "Success (Fig. 9 style)"
    if not tests:
        kind = "Training success (Fig. 9 style)"
    return plot_success_curves(curves, out, window=window, stage_marks=marks, title=f"{kind}, moving average")
