"""``npc-sdk reproduce``: runs, resumes, skips finished runs, and reports with the paper's claims."""

from __future__ import annotations

import json

import pytest

from npc_sdk.cli import main
from npc_sdk.train.reproduce import fisher_exact, reproduce, run_states


def test_fisher_exact_against_known_values():
    # R: fisher.test(matrix(c(8, 2, 2, 8), 2))$p.value = 0.02301
    #    fisher.test(matrix(c(3, 1, 1, 3), 2))$p.value = 0.4857
    assert fisher_exact(8, 10, 2, 10) == pytest.approx(0.02301, abs=1e-5)
    assert fisher_exact(3, 4, 1, 4) == pytest.approx(0.4857, abs=1e-4)
    assert fisher_exact(5, 10, 5, 10) == pytest.approx(1.0)


def test_a_small_reproduction_end_to_end(tmp_path, capsys):
    cfg = tmp_path / "tiny.json"
    cfg.write_text(
        json.dumps(
            {
                "env": {"scene": "playground", "max_decisions": 40},
                "curriculum": {"window": 4},
                "a3c": {"workers": 2, "envs_per_worker": 1},
            }
        )
    )
    out, report = tmp_path / "repro", tmp_path / "docs" / "results.md"
    kw = dict(episodes=10, seeds=1, presets=("base", "var1"), config=cfg, test_episodes=3, report=report)
    # A first invocation with no time left trains nothing and says what is pending (A* needs no
    # training: it is tested at once).
    reproduce(out, max_minutes=0.0, progress=False, **kw)
    text = report.read_text()
    assert "not started" in text and "Incomplete" in text and "| A* baseline |" in text
    reproduce(out, progress=False, **kw)
    states = run_states(out, 1, ("base", "var1"))
    assert [s.status for s in states] == ["finished", "finished"]
    assert all(s.episodes >= 10 and s.test and len(s.test["successes"]) == 3 for s in states)
    text = report.read_text()
    assert "| Base | FF, with animation status | 0 | finished" in text and "| VAR1 |" in text
    assert "| A* baseline |" in text and "Base beats VAR1" in text and "Fisher's exact test" in text
    assert "Incomplete" not in text
    figs = report.parent / "results"
    assert {p.name for p in figs.glob("fig9*.png")} and {p.name for p in figs.glob("fig10*.png")}
    assert list(figs.glob("fig11_*.png"))
    # Run again: finished runs and tests are skipped, nothing is retrained.
    before = (out / "base-seed0" / "metrics.csv").read_text()
    capsys.readouterr()
    assert (
        main(
            [
                "reproduce",
                "--out",
                str(out),
                "--episodes",
                "10",
                "--seeds",
                "1",
                "--presets",
                "base,var1",
                "--config",
                str(cfg),
                "--test-episodes",
                "3",
                "--report",
                str(report),
                "--no-progress",
            ]
        )
        == 0
    )
    said = capsys.readouterr().out
    assert "training" not in said and "test phase" not in said and "wrote" in said
    assert (out / "base-seed0" / "metrics.csv").read_text() == before
    # A run with a checkpoint and no summary yet (training now, or killed): its checkpoint's progress.
    (out / "var1-seed0" / "summary.json").unlink()
    var1 = run_states(out, 1, ("base", "var1"))[1]
    assert var1.status == "partial" and var1.episodes >= 10 and var1.seconds > 0
