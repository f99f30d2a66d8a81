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
    from npc_sdk.train.trainer import load_checkpoint

    try:
        return {k: int(v) for k, v in load_checkpoint(run)["curriculum"]["stage_started"].items()}
    except NpcSdkError:
        return {}


def plot_runs(runs: list[str | Path], out: str | Path, window: int = 100) -> Path:
    """Fig. 9: training success, moving average of the last ``window`` episodes, every run on one plot."""
    from npc_sdk.plotting import plot_success_curves

    curves, marks = {}, {}
    for r in runs:
        run = Path(r)
        rows = read_metrics(run)
        preset = "?"
        if (run / "config.json").exists():
            preset = json.loads((run / "config.json").read_text()).get("preset", "?")
        label = f"{run.name} ({preset})"
        curves[label] = [int(row["success"]) for row in rows]
        marks[label] = _stage_marks(run)
    return plot_success_curves(
        curves,
        out,
        window=window,
        stage_marks=marks,
        title=f"Training success, moving average of the last {window} episodes (Fig. 9 style)",
    )
