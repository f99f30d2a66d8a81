"""Reading run directories for reports: training curves (Fig. 9)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from npc_sdk.errors import NpcSdkError

__all__ = ["plot_runs", "read_metrics", "read_table"]


def read_metrics(run: str | Path) -> list[dict[str, str]]:
    """The rows of a run's metrics.csv."""
    p = Path(run) / "metrics.csv"
    if not p.exists():
        raise NpcSdkError(f"{p}: no metrics here; expected a run directory made by npc-sdk train")
    return read_table(p, ("episode",))


def read_table(path: Path, columns: tuple[str, ...]) -> list[dict[str, str]]:
    """The rows of a CSV file the trainer wrote, with ``columns`` among its headers; an unreadable,
    binary or foreign file is an NpcSdkError naming it (the run's other files are untouched)."""
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            header = reader.fieldnames or []
    except UnicodeDecodeError as e:
        raise NpcSdkError(f"{path}: not a CSV table of npc-sdk train (byte {e.start} is not UTF-8)") from None
    except (OSError, csv.Error) as e:
        raise NpcSdkError(f"{path}: cannot be read as a CSV table ({e})") from None
    missing = [c for c in columns if c not in header]
    if missing:
        raise NpcSdkError(f"{path}: not a table of npc-sdk train (no column {missing[0]!r})")
    return rows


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
