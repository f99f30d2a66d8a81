"""Training runs end to end: smoke run, checkpoints and resume, a killed worker, Ctrl-C."""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
import signal
import threading

import pytest
import torch

from npc_sdk.errors import ConfigError
from npc_sdk.train.a3c import make_optimizer
from npc_sdk.train.curriculum import Curriculum
from npc_sdk.train.envs import model_spec
from npc_sdk.train.models import NavNet
from npc_sdk.train.trainer import TrainingError, load_checkpoint, restore, train


@pytest.fixture
def tiny(tiny_config):
    """``tiny(episodes=24, **a3c)``: the tests' tiny config with 2 workers and short windows."""

    def make(episodes=24, **a3c):
        return tiny_config(
            "base",
            env={"max_decisions": 40},
            curriculum={"max_episodes": episodes, "window": 8},
            a3c={"workers": 2, "n_steps": 20, **a3c},
            checkpoint_every=8,
        )

    return make


def rows(run):
    with (run / "metrics.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_smoke_train_writes_the_run_directory(tiny, tmp_path):
    run = tmp_path / "run"
    result = train(tiny(), run, progress=False)
    assert result.episodes == 24 and result.stage == "done" and not result.interrupted
    m = rows(run)
    assert [int(r["episode"]) for r in m] == list(range(1, 25))
    assert {r["worker"] for r in m} == {"0", "1"}
    assert all(r["stage"] == "easy" and int(r["length"]) <= 40 for r in m)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["episodes"] == 24 and summary["workers"] == 2
    assert summary["last_losses"] and all(v == v and abs(v) < 1e6 for v in summary["last_losses"].values())
    assert (run / "losses.csv").read_text().startswith("decisions,episodes,policy_loss,value_loss,entropy")
    ckpt = load_checkpoint(run)  # weights_only=True
    assert ckpt["episodes"] == 24 and ckpt["final"] and ckpt["config"]["preset"] == "base"
    assert json.loads((run / "config.json").read_text()) == tiny().to_dict()
    with pytest.raises(ConfigError, match="already holds a run"):
        train(tiny(), run, progress=False)


def test_checkpoint_restores_the_same_state(tiny, tmp_path):
    run = tmp_path / "run"
    train(tiny(16), run, progress=False)
    ckpt = load_checkpoint(run)
    config = tiny(16)
    shared = NavNet(model_spec(config))
    shared.share_memory()
    optimizer = make_optimizer("adam", shared, config.a3c.lr)
    curriculum = Curriculum(config.curriculum)
    restore(ckpt, shared, optimizer, curriculum)
    for k, v in shared.state_dict().items():
        assert torch.equal(v, ckpt["model"][k])
    params = [p for g in optimizer.param_groups for p in g["params"]]
    for i, p in enumerate(params):
        for key, value in optimizer.state[p].items():
            assert torch.equal(value, ckpt["optimizer"]["state"][i][key]) and value.is_shared()
    assert curriculum.state_dict() == ckpt["curriculum"]
    assert float(ckpt["optimizer"]["state"][0]["step"]) > 0


def test_resume_continues_the_budget(tiny, tmp_path):
    run = tmp_path / "run"
    # 200 episodes of up to 40 decisions take well over the 3 s the first run is given.
    first = train(tiny(200), run, progress=False, max_seconds=3.0)
    assert first.interrupted and first.episodes < 200
    saved = load_checkpoint(run)["episodes"]
    with (run / "losses.csv").open("a") as f:  # a row written after the checkpoint (killed then)
        f.write(f"999999,{saved + 1000},1,1,1\n")
    again = train(None, run, resume=True, progress=False)
    assert again.episodes == 200 and again.stage == "done"
    eps = [int(r["episode"]) for r in rows(run)]
    assert eps == list(range(1, 201)), "no episode lost or counted twice across the resume"
    assert load_checkpoint(run)["generation"] == 1 and saved == first.episodes
    losses = (run / "losses.csv").read_text().splitlines()
    assert losses[0].startswith("decisions,episodes,")
    assert all(int(r.split(",")[1]) <= 200 for r in losses[1:])  # cut back to the checkpoint
    with pytest.raises(ConfigError, match="differs from the run being resumed"):
        train(tiny(400), run, resume=True, progress=False)


def test_a_killed_worker_stops_the_run_with_a_clear_error(tiny, tmp_path):
    run = tmp_path / "run"

    def kill_one():
        children = [p for p in mp.active_children() if p.name.startswith("npc-sdk-worker")]
        if children:
            os.kill(children[0].pid, signal.SIGKILL)

    timer = threading.Timer(4.0, kill_one)
    timer.start()
    try:
        with pytest.raises(TrainingError, match=r"worker npc-sdk-worker-\d died with exit code -9"):
            train(tiny(10_000), run, progress=False, max_seconds=60)
    finally:
        timer.cancel()
    # The checkpoint is kept for --resume, with every episode the run recorded.
    assert load_checkpoint(run)["episodes"] == len(rows(run))


def test_ctrl_c_stops_cleanly_and_saves(tiny, tmp_path):
    run = tmp_path / "run"
    timer = threading.Timer(4.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        result = train(tiny(10_000), run, progress=False, max_seconds=60)
    finally:
        timer.cancel()
    assert result.interrupted and result.episodes < 10_000
    assert load_checkpoint(run)["episodes"] == result.episodes
    assert len(rows(run)) == result.episodes


def test_a_failing_worker_reports_its_traceback(tiny, tmp_path, monkeypatch):
    from npc_sdk.train import a3c

    def boom(self):
        raise RuntimeError("boom from a worker")

    monkeypatch.setattr(a3c.Worker, "step", boom)  # inherited by the forked workers
    with pytest.raises(TrainingError, match=r"worker \d failed:\nTraceback(.|\n)*boom from a worker"):
        train(tiny(10_000), tmp_path / "run", progress=False, max_seconds=60)


def test_a_bad_scene_fails_before_any_worker_starts(tiny, tmp_path):
    from npc_sdk.errors import SceneError

    config = tiny()
    config.env.scene = str(tmp_path / "missing-scene.json")
    with pytest.raises(SceneError, match=r"missing-scene.json: \$: cannot be read"):
        train(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_lstm_preset_trains_and_carries_its_state(tiny_config, tmp_path):
    config = tiny_config("var3", curriculum={"max_episodes": 6}, a3c={"n_steps": 8})
    result = train(config, tmp_path / "run", progress=False)
    assert result.episodes == 6
    ckpt = load_checkpoint(tmp_path / "run")
    assert ckpt["model_spec"]["core"] == "lstm" and ckpt["model_spec"]["lstm_layers"] == 2
    assert ckpt["model_spec"]["frames"] == 8
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert all(v == v for v in summary["last_losses"].values())


def test_sigterm_stops_a_background_run_cleanly(tmp_path):
    """A job started in the background (SIGINT ignored, as shells do) stops on SIGTERM with a checkpoint."""
    import subprocess
    import sys
    import time

    run = tmp_path / "run"
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps({"env": {"max_decisions": 40}, "curriculum": {"window": 8}}))
    cmd = [sys.executable, "-m", "npc_sdk.cli", "train", "--config", str(cfg), "--scene", "playground"]
    cmd += ["--workers", "2", "--episodes", "100000", "--out", str(run), "--no-progress"]
    proc = subprocess.Popen(
        cmd, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN), stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (run / "metrics.csv").exists():
            time.sleep(0.2)
        while time.monotonic() < deadline and len(rows(run)) < 5:
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err.decode()  # interrupted (resumable), as after Ctrl-C
    summary = json.loads((run / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert load_checkpoint(run)["episodes"] == summary["episodes"] == len(rows(run))


def test_a_max_minutes_stop_exits_0_and_resumes(tmp_path, capsys):
    from npc_sdk.cli import main

    run = tmp_path / "run"
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps({"env": {"max_decisions": 40}, "curriculum": {"window": 8}}))
    argv = ["train", "--config", str(cfg), "--scene", "playground", "--workers", "2", "--episodes", "100000"]
    assert main([*argv, "--out", str(run), "--max-minutes", "0.1", "--no-progress"]) == 0
    said = capsys.readouterr().out
    assert "stopped after --max-minutes" in said and "--resume" in said
    first = load_checkpoint(run)["episodes"]
    assert main(["train", "--out", str(run), "--resume", "--max-minutes", "0.05", "--no-progress"]) == 0
    assert load_checkpoint(run)["episodes"] >= first


def test_resuming_a_run_killed_before_its_first_checkpoint_says_it_starts_over(tiny, tmp_path, capsys):
    run = tmp_path / "run"
    train(tiny(4), run, progress=False)
    (run / "checkpoints" / "latest.pt").unlink()  # as if killed before the first checkpoint
    again = train(None, run, resume=True, progress=False)
    err = capsys.readouterr().err
    assert f"{run}: no checkpoint yet" in err and "starting over" in err
    assert again.episodes == 4
    assert [int(r["episode"]) for r in rows(run)] == [1, 2, 3, 4]  # not 8: the old rows are gone


def test_sigterm_during_the_pretraining_stops_with_a_line_not_a_traceback(tmp_path):
    """A stop in the pretraining says how much of it is saved and what --resume does, exit 130."""
    import subprocess
    import sys
    import time

    run = tmp_path / "run"
    cfg = tmp_path / "pre.json"
    pretrain = {"hard_episodes": 2000, "easy_episodes": 0, "dagger_rounds": 0, "replay_coef": 0.0}
    cfg.write_text(json.dumps({"env": {"max_decisions": 40}, "pretrain": pretrain}))
    cmd = [sys.executable, "-m", "npc_sdk.cli", "train", "--config", str(cfg), "--scene", "playground"]
    cmd += ["--workers", "1", "--out", str(run), "--no-progress"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (run / "pretrain").is_dir():  # the pretraining began,
            time.sleep(0.1)  # after its stop handlers were in place: no race with a busy machine
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    text = err.decode()
    assert proc.returncode == 130, text
    assert f"{run}: stopped during the pretraining, with " in text and "--resume goes on from there" in text
    assert "Traceback" not in text
    assert not (run / "checkpoints" / "latest.pt").exists()


def test_init_fine_tunes_from_an_exported_policy_or_a_run(tiny_exports, tmp_path, capsys):
    """--init: the weights of an exported policy (its float initializers) or of a run, no
    pretraining, the curriculum at its hard stage; the preset is the policy's own; a network of
    another shape, an int8 model or a missing file is refused with one line naming it."""
    from npc_sdk.cli import main
    from npc_sdk.errors import NpcSdkError
    from npc_sdk.train.checkpoint import build_model, initial_weights, load_checkpoint

    run, onnx_path, _ = tiny_exports["guided"]
    spec, weights = initial_weights(onnx_path)
    model = build_model(load_checkpoint(run))
    assert spec == model.spec
    for k, v in model.state_dict().items():
        assert torch.equal(weights[k], v), k
    spec2, weights2 = initial_weights(run)
    assert spec2 == spec and all(torch.equal(weights2[k], weights[k]) for k in weights)
    out = tmp_path / "tuned"
    argv = ["train", "--init", str(onnx_path), "--scene", "playground", "--out", str(out)]
    argv += ["--episodes", "3", "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    saved = json.loads((out / "config.json").read_text())
    assert saved["preset"] == "guided" and saved["init"] == str(onnx_path) and saved["env"]["scenes"] == []
    ckpt = load_checkpoint(out)
    assert ckpt["curriculum"]["stage_started"].get("hard") == 0 and "pretrain" not in ckpt
    assert not (out / "demos").exists()
    base_onnx = tiny_exports["base"][1]
    assert main(["train", "--preset", "guided", "--init", str(base_onnx), "--out", str(tmp_path / "x")]) == 1
    assert "is not this config's" in capsys.readouterr().err
    with pytest.raises(NpcSdkError, match="int8 model cannot start a run"):
        initial_weights(tiny_exports["base"][2].int8_path)
    with pytest.raises(NpcSdkError, match=r"none\.onnx: no such policy file"):
        initial_weights(tmp_path / "none.onnx")


def test_init_with_after_init_imitates_on_top_of_the_given_weights(tiny_exports, tmp_path):
    """pretrain.after_init: an --init run plays its A* episodes and DAgger rounds from the given
    weights (the first DAgger round's network is the policy's, moved only by the cloning), keeps the
    labelled states for the replay, and reports the imitation in its checkpoint; the curriculum still
    starts at its hard stage."""
    from npc_sdk.cli import main
    from npc_sdk.train.checkpoint import initial_weights, load_checkpoint

    _, onnx_path, _ = tiny_exports["guided"]
    cfg = tmp_path / "carry.json"
    pre = {"after_init": True, "hard_episodes": 2, "easy_episodes": 1, "epochs": 1}
    pre |= {"dagger_rounds": 1, "dagger_episodes": 1, "replay_coef": 1.0}
    cfg.write_text(json.dumps({"pretrain": pre}))
    out = tmp_path / "carried"
    argv = ["train", "--init", str(onnx_path), "--config", str(cfg), "--scene", "playground"]
    argv += ["--out", str(out), "--episodes", "2", "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    ckpt = load_checkpoint(out)
    report = ckpt["pretrain"]
    assert report["episodes"] == 4 and report["samples"] > 0 and len(report["rounds"]) == 1
    assert ckpt["curriculum"]["stage_started"].get("hard") == 0
    assert (out / "demos").is_dir()
    _, start = initial_weights(onnx_path)
    _, imitated = initial_weights(out / "checkpoints" / "pretrained.pt")
    assert set(start) == set(imitated)
    moved = [k for k in start if not torch.equal(start[k], imitated[k])]
    assert moved, "the imitation left the given weights as they were"
    # the fits moved the policy a little from where it started, not to a fresh network
    drift = max(float((start[k] - imitated[k]).abs().max()) for k in start)
    assert 0 < drift < 0.5


def test_a_binary_metrics_table_is_refused_naming_it(tiny, tmp_path, capsys):
    """A metrics.csv that is not the trainer's (binary, another table) stops --resume and plot with
    one line naming the file, instead of a UnicodeDecodeError."""
    from npc_sdk.cli import main
    from npc_sdk.errors import NpcSdkError

    run = tmp_path / "run"
    train(tiny(4), run, progress=False)
    (run / "metrics.csv").write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(NpcSdkError, match=r"metrics\.csv: not a CSV table of npc-sdk train \(byte 0"):
        train(None, run, resume=True, progress=False)
    assert main(["plot", str(run), "-o", str(tmp_path / "p.png")]) == 1
    assert "metrics.csv: not a CSV table of npc-sdk train" in capsys.readouterr().err
    (run / "metrics.csv").write_text("a,b\n1,2\n")
    with pytest.raises(
        NpcSdkError, match=r"metrics\.csv: not a table of npc-sdk train \(no column 'episode'\)"
    ):
        train(None, run, resume=True, progress=False)


def test_resuming_with_a_config_of_another_network_names_both(tiny, tmp_path):
    """config.json edited to an LSTM after an ff run: --resume says the checkpoint holds another
    network, naming both, instead of torch's size-mismatch lines."""
    run = tmp_path / "run"
    train(tiny(4), run, progress=False)
    cfg = json.loads((run / "config.json").read_text())
    cfg["model"]["core"] = "lstm"
    cfg["env"]["frame_stack"] = 8
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(
        ConfigError,
        match=r"latest\.pt: \$\.model: holds a network .*'core': 'ff'.*config\.json builds .*'core': 'lstm'",
    ):
        train(None, run, resume=True, progress=False)


def test_a_garbage_checkpoint_is_one_line_naming_the_file_and_what_it_is(tmp_path):
    from npc_sdk.errors import NpcSdkError
    from npc_sdk.train.checkpoint import load_checkpoint

    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"garbage bytes")
    with pytest.raises(NpcSdkError) as e:
        load_checkpoint(junk)
    assert str(e.value) == f"{junk}: not a readable npc-sdk checkpoint (not a file torch.save wrote)"
    evil = tmp_path / "evil.pt"
    torch.save({"f": print}, evil)
    with pytest.raises(NpcSdkError) as e:
        load_checkpoint(evil)
    assert "\n" not in str(e.value) and "Unsupported global: GLOBAL print" in str(e.value)


def test_one_process_per_run_directory_and_a_killed_one_does_not_block_its_resume(tmp_path):
    """Two `npc-sdk train` on one --out: the second stops at once with a line naming the first's pid;
    after the first is killed (SIGKILL: no cleanup), --resume takes the directory."""
    import subprocess
    import sys
    import time

    run = tmp_path / "run"
    cfg = tmp_path / "slow.json"
    cfg.write_text(json.dumps({"env": {"max_decisions": 40}, "curriculum": {"max_episodes": 100000}}))
    cmd = [sys.executable, "-m", "npc_sdk.cli", "train", "--config", str(cfg), "--scene", "playground"]
    cmd += ["--workers", "1", "--out", str(run), "--no-progress"]
    first = subprocess.Popen(cmd, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (run / "config.json").exists():
            time.sleep(0.1)
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        assert second.returncode == 1, second.stderr
        assert f"{run}: another npc-sdk train (pid {first.pid}) is using this run directory" in second.stderr
        resumed = [*cmd[:4], "--out", str(run), "--resume", "--no-progress", "--max-minutes", "0.05"]
        busy = subprocess.run(resumed, capture_output=True, text=True, timeout=120, check=False)
        assert busy.returncode == 1 and "is using this run directory" in busy.stderr
    finally:
        first.kill()
        first.wait(timeout=60)
    resumed = [sys.executable, "-m", "npc_sdk.cli", "train", "--out", str(run), "--resume", "--no-progress"]
    again = subprocess.run([*resumed, "--max-minutes", "0.05"], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "is using this run directory" not in again.stderr
