"""``npc-sdk reproduce``: Table I trained, tested and compared, resumable.

For each seed, then each configuration (Base, VAR1, VAR2, VAR3), the run in ``OUT/PRESET-seedS``:

1. trains to the curriculum's end (resuming from its checkpoint; a finished run is skipped);
2. runs the test phase of section V on hard tasks with random obstacles (``OUT/PRESET-seedS/test``).

The A* baseline plays the same test episodes once, first (``OUT/astar/test``). Then the report
(``docs/results.md`` by default, figures beside it) is written from whatever exists, finished or not: a
table with test success and its 95 % Wilson interval, SPL, episodes to 50 % and 90 %, wall-clock; Fig.
9-, 10- and 11-style figures; and the paper's claims set against the measurements with Fisher's exact
test. ``max_minutes`` bounds one invocation, so a reproduction can run in slices.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write_text
from npc_sdk.train.config import PRESETS, TABLE_I_PRESETS, CurriculumConfig, load_config

__all__ = ["TABLE_I", "RunState", "fisher_exact", "reproduce", "run_states", "write_report"]

TABLE_I = TABLE_I_PRESETS
PAPER_EPISODES = CurriculumConfig().max_episodes
"""The paper's episode budget per run."""
KEPT_SECTION = "## Guided navigation"
"""A report's section that :func:`write_report` keeps (``bench/guided_results.py`` writes it)."""
LABELS = {"base": "Base", "var1": "VAR1", "var2": "VAR2", "var3": "VAR3", "astar": "A* baseline"}
MODELS = {
    "base": "FF, with animation status",
    "var1": "FF, without animation status",
    "var2": "LSTM (1 layer), with animation status",
    "var3": "LSTM (2 layers), with animation status",
    "astar": "A* on the walkable graph + path follower",
}
TEST_DIR = "test"


@dataclass
class RunState:
    """What one training run directory holds."""

    preset: str
    seed: int
    path: Path
    status: str
    """``pending`` (nothing yet), ``partial`` (checkpointed, not finished) or ``finished``."""
    episodes: int = 0
    to_50: int | None = None
    """Episode at which the easy stage reached 50 % (the hard stage began)."""
    to_90: int | None = None
    """Episode at which hard success reached 90 %."""
    seconds: float = 0.0
    train_success: float = 0.0
    test: dict[str, Any] | None = None
    """The test phase's eval.json, once run."""


def _run_dir(out: Path, preset: str, seed: int) -> Path:
    return out / f"{preset}-seed{seed}"


def _state(out: Path, preset: str, seed: int, threshold: float) -> RunState:
    path = _run_dir(out, preset, seed)
    st = RunState(preset, seed, path, "pending")
    summary_f = path / "summary.json"
    if summary_f.exists():
        s = json.loads(summary_f.read_text())
        st.status = "finished" if s.get("stage") == "done" else "partial"
        st.episodes = int(s.get("episodes", 0))
        st.seconds = float(s.get("seconds", 0.0))
        st.train_success = float(s.get("success_rate", 0.0))
        started = s.get("stage_started", {})
        st.to_50 = int(started["hard"]) if "hard" in started else None
        if "done" in started and st.train_success >= threshold:
            st.to_90 = int(started["done"])
    elif (path / "checkpoints" / "latest.pt").exists():
        # Training now, or killed before it wrote its summary: the checkpoint says how far it got.
        from npc_sdk.train.checkpoint import load_checkpoint

        st.status = "partial"
        ckpt = load_checkpoint(path)
        st.episodes = int(ckpt.get("episodes", 0))
        st.seconds = float(ckpt.get("elapsed", 0.0))
    test_f = path / TEST_DIR / "eval.json"
    if st.status == "finished" and test_f.exists():
        st.test = json.loads(test_f.read_text())
    return st


def run_states(out: str | Path, seeds: int, presets: tuple[str, ...] = TABLE_I) -> list[RunState]:
    """The state of every run of a reproduction in ``out``, seed-major."""
    threshold = PRESETS["base"].curriculum.hard_threshold
    return [_state(Path(out), p, s, threshold) for s in range(seeds) for p in presets]


def reproduce(
    out: str | Path = "runs/repro",
    *,
    episodes: int = PAPER_EPISODES,
    seeds: int = 3,
    presets: tuple[str, ...] = TABLE_I,
    config: str | Path | None = None,
    scene: str | None = None,
    workers: int | None = None,
    test_episodes: int = 100,
    test_obstacles: int = 8,
    max_minutes: float | None = None,
    report: str | Path = "docs/results.md",
    progress: bool = True,
) -> Path:
    """Train, test and report Table I (see the module docstring); returns the report's path.

    ``config`` (a YAML/TOML/JSON file) overrides every preset alike; ``scene`` and ``workers`` too.
    """
    from npc_sdk.train.evaluate import evaluate
    from npc_sdk.train.trainer import train

    for p in presets:
        if p not in PRESETS:
            raise NpcSdkError(f"unknown preset {p!r}: expected some of {', '.join(TABLE_I)}")
    if seeds < 1 or episodes < 1 or test_episodes < 1:
        raise NpcSdkError("seeds, episodes and test episodes must be >= 1")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    deadline = None if max_minutes is None else time.monotonic() + 60.0 * max_minutes
    test_kw: dict[str, Any] = {
        "episodes": test_episodes,
        "obstacles": test_obstacles,
        "difficulty": "hard",
        "seed": 0,
    }
    out_of_time = False
    astar_test = out / "astar" / TEST_DIR
    if not (astar_test / "eval.json").exists():  # first: it needs no training and takes a minute
        print("reproduce: A* baseline: test phase")
        evaluate(agent="astar", scene=scene, out=astar_test, progress=progress, **test_kw)
    for seed in range(seeds):
        for preset in presets:
            run = _run_dir(out, preset, seed)
            overrides: dict[str, Any] = {"seed": seed, "curriculum": {"max_episodes": episodes}}
            if scene:
                overrides["env"] = {"scene": scene}
            if workers is not None:
                overrides["a3c"] = {"workers": workers}
            cfg = load_config(config, preset, overrides)
            st = _state(out, preset, seed, cfg.curriculum.hard_threshold)
            if st.status != "finished":
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 5.0:
                    out_of_time = True
                    break
                print(
                    f"reproduce: {preset} seed {seed}: {'resuming' if st.status == 'partial' else 'training'}"
                )
                result = train(cfg, run, resume=st.status == "partial", progress=progress, max_seconds=left)
                if result.stage != "done":
                    out_of_time = True
                    break
            if not (run / TEST_DIR / "eval.json").exists():
                print(f"reproduce: {preset} seed {seed}: test phase")
                evaluate(run, out=run / TEST_DIR, progress=progress, **test_kw)
        if out_of_time:
            break
    path = write_report(out, report, seeds=seeds, presets=presets, planned_episodes=episodes)
    print(f"reproduce: wrote {path}" + (" (time is up: run again to continue)" if out_of_time else ""))
    return path


# -- statistics --------------------------------------------------------------------------------------


def fisher_exact(a_succ: int, a_n: int, b_succ: int, b_n: int) -> float:
    """Two-sided p-value of Fisher's exact test on the 2 x 2 table of successes and failures."""
    total_succ, n = a_succ + b_succ, a_n + b_n

    def p(k: int) -> float:
        return math.comb(a_n, k) * math.comb(b_n, total_succ - k) / math.comb(n, total_succ)

    lo, hi = max(0, total_succ - b_n), min(a_n, total_succ)
    observed = p(a_succ)
    return min(1.0, sum(q for k in range(lo, hi + 1) if (q := p(k)) <= observed * (1 + 1e-9)))


def _pooled(states: list[RunState]) -> tuple[int, int]:
    tests = [s.test for s in states if s.test]
    return sum(sum(t["successes"]) for t in tests), sum(len(t["successes"]) for t in tests)


def _claim(name: str, better: str, worse: str, a: tuple[int, int], b: tuple[int, int]) -> str:
    if a[1] == 0 or b[1] == 0:
        missing = better if a[1] == 0 else worse
        return f"- **{name}**: not measured yet ({missing} has no finished, tested run)."
    pa, pb = a[0] / a[1], b[0] / b[1]
    pv = fisher_exact(a[0], a[1], b[0], b[1])
    numbers = (
        f"{better} {pa:.2f} ({a[0]}/{a[1]}) against {worse} {pb:.2f} ({b[0]}/{b[1]}), "
        f"Fisher's exact test p = {pv:.3g}"
    )
    if pa > pb and pv < 0.05:
        verdict = "**held**"
    elif pa < pb and pv < 0.05:
        verdict = "**did not hold**: the difference goes the other way"
    elif pa > pb:
        verdict = "**not shown**: the difference goes the claimed way but is within chance"
    else:
        verdict = "**not shown**: no difference in the claimed direction"
    return f"- **{name}**: {verdict}. {numbers}."


# -- the report --------------------------------------------------------------------------------------


def _fmt(x: int | None) -> str:
    return "—" if x is None else f"{x:,}"


def write_report(
    out: str | Path,
    report: str | Path,
    *,
    seeds: int,
    presets: tuple[str, ...] = TABLE_I,
    planned_episodes: int = PAPER_EPISODES,
) -> Path:
    """Write the results page (and its figures, in a folder beside it) from the runs in ``out``."""
    from npc_sdk.train.evaluate import wilson_interval

    out, report = Path(out), Path(report)
    fig_dir = report.parent / report.stem
    fig_dir.mkdir(parents=True, exist_ok=True)
    states = run_states(out, seeds, presets)
    astar_f = out / "astar" / TEST_DIR / "eval.json"
    astar = json.loads(astar_f.read_text()) if astar_f.exists() else None

    lines = [
        "# Results: Table I reproduced",
        "",
        "Written by `npc-sdk reproduce` from the runs in "
        f"`{out}` ({seeds} seed{'s' if seeds > 1 else ''} per configuration, a budget of "
        f"{planned_episodes:,} episodes each). Test phase (section V): hard tasks, random obstacles, "
        "seeds disjoint from training, the same episodes for every configuration and for A*. Success "
        "is given with its 95 % Wilson interval; SPL is Anderson et al.'s, with the walkable graph's "
        "shortest paths.",
        "",
        "| configuration | model | seed | training | test success [95 % CI] | SPL | episodes to 50 % | "
        "episodes to 90 % | wall-clock |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in states:
        if s.status == "pending":
            train_txt, test_txt, spl = "not started", "—", "—"
        else:
            train_txt = f"{s.status}, {s.episodes:,} episodes"
            test_txt, spl = "—", "—"
            if s.test:
                lo, hi = s.test["success_ci95"]
                test_txt = f"{s.test['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]"
                spl = f"{s.test['spl']:.2f}"
        lines.append(
            f"| {LABELS[s.preset]} | {MODELS[s.preset]} | {s.seed} | {train_txt} | {test_txt} | {spl} | "
            f"{_fmt(s.to_50)} | {_fmt(s.to_90)} | {s.seconds / 60:.0f} min |"
        )
    if astar:
        lo, hi = astar["success_ci95"]
        lines.append(
            f"| {LABELS['astar']} | {MODELS['astar']} | — | no training | {astar['success_rate']:.2f} "
            f"[{lo:.2f}, {hi:.2f}] | {astar['spl']:.2f} | — | — | — |"
        )
    pooled = {p: _pooled([s for s in states if s.preset == p]) for p in presets}
    if seeds > 1:
        lines += ["", "Pooled over seeds (test episodes of every finished run):", ""]
        lines += ["| configuration | test success [95 % CI] | episodes |", "|---|---|---|"]
        for p in presets:
            k, n = pooled[p]
            if n:
                lo, hi = wilson_interval(k, n)
                lines.append(f"| {LABELS[p]} | {k / n:.2f} [{lo:.2f}, {hi:.2f}] | {n} |")

    lines += _figures(states, astar, fig_dir)

    # Findings.
    lines += ["## The paper's claims against the measurements", ""]
    ff_lstm = _pooled([s for s in states if s.preset in ("var2", "var3")])
    base = pooled.get("base", (0, 0))
    lines.append(
        _claim(
            "Base beats VAR1 (the animation status matters)", "Base", "VAR1", base, pooled.get("var1", (0, 0))
        )
    )
    lines.append(_claim("FF beats LSTM at an equal budget", "Base", "VAR2 + VAR3", base, ff_lstm))
    a = (sum(astar["successes"]), len(astar["successes"])) if astar else (0, 0)
    lines.append(
        _claim("Classic A* reaches the maximum success (RL does not beat it)", "A*", "Base", a, base)
    )
    unfinished = [s for s in states if s.status != "finished"]
    if unfinished:
        lines += [
            "",
            f"**Incomplete:** {len(unfinished)} of {len(states)} runs are not finished "
            f"({', '.join(f'{LABELS[s.preset]} seed {s.seed} ({s.status})' for s in unfinished)}). "
            "Run the same `npc-sdk reproduce` command again to continue; finished runs are skipped.",
        ]
    lines.append("")
    kept = ""
    if report.exists():  # sections other tools write (``## Guided navigation``) stay as they are
        old = report.read_text(encoding="utf-8")
        if KEPT_SECTION in old:
            kept = old[old.index(KEPT_SECTION) :]
    atomic_write_text(report, "\n".join(lines) + ("\n" + kept if kept else ""))
    return report


def _figures(states: list, astar: dict | None, fig_dir: Path) -> list[str]:
    """The report's figures (Fig. 9-11 style), drawn into ``fig_dir``, and the lines that show them."""
    from npc_sdk.plotting import plot_success_curves
    from npc_sdk.train.reports import plot_runs

    lines: list[str] = []
    started = [s for s in states if s.status != "pending"]
    figures = []
    if started:
        plot_runs([s.path for s in started], fig_dir / "fig9_training.png")
        figures.append(
            ("Training success, moving average of 100 episodes (Fig. 9 style)", "fig9_training.png")
        )
    curves = {f"{LABELS[s.preset]} seed {s.seed}": s.test["successes"] for s in states if s.test}
    if astar:
        curves[LABELS["astar"]] = astar["successes"]
    if curves:
        plot_success_curves(
            curves,
            fig_dir / "fig10_test.png",
            title="Test-phase success, moving average (Fig. 10 style)",
        )
        figures.append(("Test-phase success, moving average (Fig. 10 style)", "fig10_test.png"))
    tested = [(s, s.test) for s in states if s.test]
    if tested:
        best, _ = max(tested, key=lambda st: (st[1]["success_rate"], st[1]["spl"]))
        pictures = _best_pictures(best, fig_dir)
        for k, name in enumerate(pictures):
            figures.append(
                (f"{LABELS[best.preset]} seed {best.seed}, test episode {k} (Fig. 11 style)", name)
            )
    if figures:
        lines += ["", "## Figures", ""]
        for caption, name in figures:
            lines += [f"![{caption}]({fig_dir.name}/{name})", "", f"*{caption}.*", ""]

    return lines


def _best_pictures(best: RunState, fig_dir: Path, n: int = 2) -> list[str]:
    """Fig. 11-style pictures of the best policy's first test episodes (rendered once, then kept)."""
    from npc_sdk.train.evaluate import evaluate

    src = best.path / TEST_DIR / "pictures"
    if not (src / "episode_000.png").exists():
        t = best.test
        assert t is not None
        evaluate(
            best.path,
            episodes=n,
            obstacles=t["obstacles"],
            difficulty=t["difficulty"],
            seed=t["seed"],
            render=n,
            out=src,
            progress=False,
        )
    names = []
    for k in range(n):
        f = src / f"episode_{k:03d}.png"
        if f.exists():
            name = f"fig11_{best.preset}_seed{best.seed}_episode{k}.png"
            shutil.copyfile(f, fig_dir / name)
            names.append(name)
    return names
