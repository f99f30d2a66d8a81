"""README, docs/ and spec/ read as a reference: no development log in them (history lives in git)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "spec").rglob("*.md"))]
DEVELOPMENT_WORDING = re.compile(
    r"\bsession \d|\b(?:this|last|next|previous) session\b|runs/exp/|reported blocked|\buntracked\b"
    r"|\bpartly built\b|\|\s*planned\s*\|",
    re.IGNORECASE,
)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_pages_carry_no_development_log(page):
    hits = [
        f"{page.relative_to(ROOT)}:{n}: {line.strip()}"
        for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1)
        if DEVELOPMENT_WORDING.search(line)
    ]
    assert hits == []


def test_the_pattern_catches_what_it_is_for():
    for text in ("### Session 6: what", "measured this session", "in runs/exp/pre3", "| x | planned |"):
        assert DEVELOPMENT_WORDING.search(text), text
    for text in ("raw `session.run` per NPC", "a route planned on the scene", "one session of play"):
        assert not DEVELOPMENT_WORDING.search(text), text


def test_the_benchmark_tables_are_the_results_json():
    """docs/benchmarks.md's marked tables are what bench/summary.py writes from bench/results/."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_summary", ROOT / "bench" / "summary.py")
    summary = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(summary)
    page = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    for name, block in (
        ("sim", summary.sim_block()),
        ("runtime", summary.runtime_block()),
        ("ray", summary.ray_block()),
    ):
        assert block is not None, f"bench/results/ holds no {name} results: the {name} table has no source"
        inside = page.split(f"<!-- {name} -->", 1)[1].split(f"<!-- /{name} -->", 1)[0]
        assert inside.strip() == block.strip(), (
            f"run .venv/bin/python bench/summary.py --write docs/benchmarks.md ({name})"
        )
    table = ["| figure | measured | budget | command |", "|---|---|---|---|"]
    table += [f"| {a} | {b} | {c} | `{d}` |" for a, b, c, d in summary.rows()]
    inside = page.split("<!-- summary -->", 1)[1].split("<!-- /summary -->", 1)[0]
    assert inside.strip() == "\n".join(table)


def _guided_results():
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_guided", ROOT / "bench" / "guided_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_guided_tables_are_the_committed_evaluations():
    """docs/results.md's and the shipped policy's guided tables are bench/results/guided-eval/'s eval.json."""
    guided = _guided_results()
    rows = guided.conditions(Path("runs/guided-eval"))
    results = guided.saved_results(ROOT / "bench" / "results" / "guided-eval", rows)
    assert len(results) == len(rows) * len(guided.AGENTS)
    report = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    policy = (ROOT / "npc_sdk" / "policies" / "README.md").read_text(encoding="utf-8")
    for i, row in enumerate(rows):
        cells = guided._shown(guided._row_results(results, i))
        assert cells.count("ep.)") == 3
        assert f"| {cells} | yes |" in report or f"| {cells} | **no** |" in report, row["label"]
        assert f"| {row['label']} | {cells} |" in policy, row["label"]
    # The table's policy is the shipped one.
    assert all(
        results[(i, "policy")]["checkpoint"] == "npc_sdk/policies/guided.onnx" for i in range(len(rows))
    )


def test_the_policy_readme_says_how_the_a3c_phase_ended():
    end = _guided_results()._a3c_end
    curriculum = {"hard_threshold": 0.97, "max_episodes": 5200}
    assert end({"stage": "done", "success_rate": 0.975}, curriculum) == (
        "until the hard stage's moving average reached 97%"
    )
    by_budget = end({"stage": "done", "success_rate": 0.84}, curriculum)
    assert by_budget.startswith("stopped by the episode budget (`curriculum.max_episodes` 5200) at")
    assert "84%" in by_budget
    by_clock = end({"stage": "hard", "success_rate": 0.82}, curriculum)
    assert by_clock.startswith("stopped by `--max-minutes` at a hard-stage moving average of 82%")


def _figure(r: dict) -> str:
    lo, hi = r["success_ci95"]
    return f"{r['success_rate']:g} [{lo:.2f}, {hi:.2f}]"


def test_the_real_level_runs_figures_are_their_eval_files():
    """docs/real-levels.md's figures for the runs that were not shipped (the fine-tune on the market,
    the second run from the shipped weights) are the eval.json files kept in bench/results/."""
    page = (ROOT / "docs" / "real-levels.md").read_text(encoding="utf-8")
    tune = ROOT / "bench" / "results" / "finetune-market"
    market = json.loads((tune / "eval.json").read_text())
    assert f"| after 20 min on the market | **{_figure(market)}** | {market['spl']:.2f} |" in page
    office = json.loads((tune / "on-office.json").read_text())
    assert f"reaches {_figure(office)}" in " ".join(page.split())
    rows = {
        "00-props-policy": "| the city, hard, 3 props on the route |",
        "01-paper-policy": "| the paper's test phase, 8 random boxes |",
        "08-suite-policy": "| office |",
        "09-suite-policy": "| market |",
        "10-suite-policy": "| keep |",
        "11-suite-policy": "| parking deck |",
        "12-suite-policy": "| village |",
        "13-upper-policy": "| starts on upper floors and roofs |",
        "14-jumpstairs-policy": "| jump stairs of 0.3 m risers |",
        "15-blocked-policy": "| blocked routes (rooms:101) |",
    }
    section = page[page.index("## A second run from the shipped weights") :]
    lines = section[: section.index("\n## ")].splitlines()
    for folder, start in rows.items():
        r = json.loads((ROOT / "bench" / "results" / "levels3-candidate" / folder / "eval.json").read_text())
        (line,) = [ln for ln in lines if ln.startswith(start)]
        assert _figure(r) in line.replace("**", ""), (folder, line)
    section = page[page.index("## A third run, from scratch on the level mix") :]
    lines = section[: section.index("\n## ")].splitlines()
    third = ("08-suite-policy", "09-suite-policy", "10-suite-policy", "11-suite-policy", "13-upper-policy")
    for folder in third:
        r = json.loads(
            (ROOT / "bench" / "results" / "levels-scratch-candidate" / folder / "eval.json").read_text()
        )
        (line,) = [ln for ln in lines if ln.startswith(rows[folder])]
        assert _figure(r) in line.replace("**", ""), (folder, line)


def test_the_mesh_level_figures_are_their_eval_files():
    """docs/mesh-levels.md's evaluation of the imported house is bench/results/mesh-levels/'s files."""
    page = (ROOT / "docs" / "mesh-levels.md").read_text(encoding="utf-8")
    rows = {
        "policy": "| guided (shipped) |",
        "astar-stale": "| A*, the same stale route |",
        "finetuned": "| guided, fine-tuned 20 min on the house |",
        "astar": "| A*, props known |",
    }
    for agent, start in rows.items():
        r = json.loads((ROOT / "bench" / "results" / "mesh-levels" / f"house-{agent}.json").read_text())
        assert r["episodes"] == 200 and r["prop_layout"] == "choke_cluster"
        (line,) = [ln for ln in page.splitlines() if ln.startswith(start)]
        assert _figure(r) in line.replace("**", ""), (agent, line)
        assert f"| {r['spl']:.2f} |" in line
