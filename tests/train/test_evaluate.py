"""The test phase and the training plots."""

from __future__ import annotations

import json

import pytest

from npc_sdk.cli import main
from npc_sdk.errors import NpcSdkError
from npc_sdk.train.evaluate import evaluate, wilson_interval


@pytest.fixture(scope="module")
def run(tiny_run):
    return tiny_run("base")


def test_wilson_interval_numbers():
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_eval_is_deterministic_on_a_fixed_seed(run, tmp_path):
    a = evaluate(run, episodes=4, seed=3, difficulty="easy", obstacles=2, out=tmp_path / "a", progress=False)
    b = evaluate(run, episodes=4, seed=3, difficulty="easy", obstacles=2, out=tmp_path / "b", progress=False)
    assert (a.successes, a.lengths, a.final_distances, a.spl) == (
        b.successes,
        b.lengths,
        b.final_distances,
        b.spl,
    )
    c = evaluate(run, episodes=4, seed=4, difficulty="easy", obstacles=2, out=tmp_path / "c", progress=False)
    assert c.final_distances != a.final_distances  # other seeds, other tasks
    data = json.loads((tmp_path / "a" / "eval.json").read_text())
    assert data["episodes"] == 4 and data["success_ci95"] == list(wilson_interval(sum(a.successes), 4))
    assert 0.0 <= a.spl <= a.success_rate <= 1.0
    assert (tmp_path / "a" / "test_success.png").read_bytes()[:4] == b"\x89PNG"


def test_eval_and_plot_commands(run, tmp_path, capsys):
    out = tmp_path / "ev"
    assert (
        main(
            [
                "eval",
                str(run),
                "--episodes",
                "3",
                "--difficulty",
                "easy",
                "--render",
                "1",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "3 test episodes" in text and "95 % CI" in text and "SPL" in text
    assert (out / "episode_000.png").exists()
    png = tmp_path / "fig9.png"
    assert main(["plot", str(run), str(run), "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["eval", str(tmp_path / "nothing"), "--no-progress"]) == 1
    assert "no checkpoint there" in capsys.readouterr().err


def test_eval_of_the_astar_baseline(tmp_path, capsys):
    r = evaluate(agent="astar", scene="playground", episodes=8, seed=1, out=tmp_path / "a", progress=False)
    assert r.agent == "astar" and r.checkpoint == "" and r.preset == "astar"
    assert r.success_rate >= 7 / 8
    # SPL by hand from the per-episode figures: mean of S * l / max(p, l).
    terms = [
        s * ell / max(p, ell) for s, p, ell in zip(r.successes, r.path_lengths, r.shortest_paths, strict=True)
    ]
    assert r.spl == pytest.approx(sum(terms) / 8, abs=1e-5)
    assert 0.0 < r.spl <= r.success_rate
    data = json.loads((tmp_path / "a" / "eval.json").read_text())
    assert data["agent"] == "astar" and len(data["path_lengths"]) == 8
    argv = [
        "eval",
        "--agent",
        "astar",
        "--scene",
        "playground",
        "--episodes",
        "2",
        "--out",
        str(tmp_path / "b"),
    ]
    assert main([*argv, "--no-progress"]) == 0
    assert "astar on hard tasks" in capsys.readouterr().out
    assert main(["eval", "--episodes", "2"]) == 1  # a policy eval needs a run: the library says so
    assert "evaluating a policy needs a run directory" in capsys.readouterr().err
    assert main(["eval", "runs/x", "--agent", "astar"]) == 1
    assert "agent astar plays without a policy: leave out runs/x" in capsys.readouterr().err


def test_eval_with_props_on_the_route_and_the_stale_baseline(tmp_path, capsys):
    kw = {"scene": "city", "episodes": 6, "seed": 2, "obstacles": 0, "props": 3, "progress": False}
    known = evaluate(agent="astar", out=tmp_path / "known", **kw)
    stale = evaluate(agent="astar-stale", out=tmp_path / "stale", **kw)
    assert known.preset == "astar" and stale.preset == "astar-stale"
    # The same episodes for both: the same boxes, all of them props on the route.
    assert known.placed_props == stale.placed_props == known.placed_obstacles
    assert sum(known.placed_props) >= 6 and known.props == 3 and known.obstacles == 0
    assert known.shortest_paths == stale.shortest_paths
    assert sum(known.successes) >= sum(stale.successes)
    data = json.loads((tmp_path / "stale" / "eval.json").read_text())
    assert data["agent"] == "astar-stale" and data["placed_props"] == stale.placed_props
    with pytest.raises(NpcSdkError, match=r"episodes 0, obstacles 8, props 0: expected episodes >= 1"):
        evaluate(agent="astar", episodes=0, props=0, progress=False, out=tmp_path / "none")
    assert main(["eval", "--agent", "astar-stale", "--episodes", "1", "--scene", "playground", "--props", "2",
                 "--obstacles", "0", "--out", str(tmp_path / "cli"), "--no-progress"]) == 0  # fmt: skip
    assert "astar-stale on hard tasks, 1 test episodes" in capsys.readouterr().out


def test_eval_of_an_exported_policy_plays_as_its_checkpoint(tiny_exports, tmp_path):
    """An .onnx plays through onnxruntime in its preset's env: the same episodes and the same seeded
    commands as the checkpoint it was exported from (feed-forward, recurrent and route-guided)."""
    for preset in ("base", "var2", "guided"):
        run, onnx_path, _ = tiny_exports[preset]
        kw = dict(episodes=3, seed=1, difficulty="easy", obstacles=1, max_decisions=30, progress=False)
        a = evaluate(run, out=tmp_path / f"{preset}-ckpt", **kw)
        b = evaluate(onnx_path, out=tmp_path / f"{preset}-onnx", **kw)
        assert (b.checkpoint, b.preset, b.props) == (str(onnx_path), preset, a.props)
        assert (b.successes, b.lengths, b.replan) == (a.successes, a.lengths, a.replan)
        assert b.final_distances == pytest.approx(a.final_distances, abs=1e-4)


def test_eval_refuses_an_exported_policy_for_another_controller(tiny_exports, tmp_path):
    import onnx

    _, onnx_path, _ = tiny_exports["base"]
    model = onnx.load(str(onnx_path))
    for prop in model.metadata_props:
        if prop.key == "controller_params":
            params = json.loads(prop.value)
            params["walk_speed"] *= 2
            prop.value = json.dumps(params)
    other = tmp_path / "faster.onnx"
    onnx.save(model, str(other))
    with pytest.raises(NpcSdkError, match=r"faster\.onnx: metadata controller_params differ"):
        evaluate(other, episodes=1, out=tmp_path / "ev", progress=False)
    model = onnx.load(str(onnx_path))
    for prop in model.metadata_props:
        if prop.key == "training":
            prop.value = "[1, 2]"
    broken = tmp_path / "broken.onnx"
    onnx.save(model, str(broken))
    unreadable = r"broken\.onnx: metadata training, .*\(training is not an object\)"
    with pytest.raises(NpcSdkError, match=unreadable):
        evaluate(broken, episodes=1, out=tmp_path / "ev2", progress=False)
