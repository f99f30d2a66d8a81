"""The Ray backend on a local cluster: it learns, resumes, survives dead actors and drivers, pretrains
on its actors, and its first update is the local backend's."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import ray  # the npc-sdk[ray] extra, part of .[all], which make test installs
import ray.cloudpickle
import torch

from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.tasks import Task
from npc_sdk.train import ray_backend
from npc_sdk.train.a3c import Worker, apply_gradients, make_optimizer, worker_seeds
from npc_sdk.train.checkpoint import load_checkpoint
from npc_sdk.train.envs import make_env, model_spec
from npc_sdk.train.models import NavNet
from npc_sdk.train.trainer import train

# The actors unpickle this module's env factories by value: they cannot import the test module.
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

TASK = Task("easy", (3.0, 5.0, 0.0), 0.0, (7.0, 5.0, 0.0), 4.0)


class StraightAhead(NavEnv):
    """The trivial task: the goal 4 m straight ahead; 30 decisions to reach it (23 must be forward)."""

    def reset(self, *, seed=None, options=None):
        return super().reset(seed=seed, options={"task": TASK})


def straight_ahead(config):
    return StraightAhead("playground", max_decisions=30, frame_stack=config.env.frame_stack)


def rows(run: Path) -> list[dict]:
    with (run / "metrics.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _episodes(run: Path) -> int:
    """Episodes recorded so far (0 before metrics.csv exists)."""
    return len(rows(run)) if (run / "metrics.csv").exists() else 0


def test_the_ray_backend_learns_a_goal_straight_ahead(tiny_config, tmp_path):
    """To a fixed success: the curriculum leaves the easy stage when the moving average over 40
    episodes reaches 80 % (the task is an easy one whatever the stage). Asynchronous updates make the
    episode at which that happens vary from run to run; the success does not."""
    config = tiny_config(
        "base",
        curriculum={"max_episodes": 500, "window": 40, "easy_threshold": 0.8, "easy_review": 0.0},
        a3c={"workers": 2, "n_steps": 20, "lr": 3e-4},
    )
    result = train(config, tmp_path / "run", progress=False, backend="ray", env_factory=straight_ahead)
    assert result.episodes == 500
    success = [int(r["success"]) for r in rows(tmp_path / "run")]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    learnt = summary["stage_started"].get("hard")
    assert learnt is not None, f"80 % not reached in 500 episodes (last 40: {np.mean(success[-40:]):.2f})"
    assert np.mean(success[learnt - 40 : learnt]) >= 0.8 and np.mean(success[-40:]) >= 0.6
    # Learnt, not there from the start: the near-uniform initial policy reaches the goal 1 time in 4
    # (its first 20 episodes, played while the first updates land).
    assert np.mean(success[:20]) <= np.mean(success[learnt - 40 : learnt]) - 0.3
    assert {r["worker"] for r in rows(tmp_path / "run")} == {"0", "1"}
    # Decisions count each applied rollout: the recorded episodes', the unfinished tails, and the
    # rollouts that land between the curriculum's end and the learner's stop (a few of 20).
    walked = sum(int(r["length"]) for r in rows(tmp_path / "run"))
    assert summary["workers"] == 2 and walked <= summary["decisions"] <= walked + 200
    # The learner's log: a step per row, every gradient applied once, each no staler than the calls
    # in flight allow (its actor's own queued ones and the other actor's).
    with (tmp_path / "run" / "learner.csv").open(newline="") as f:
        steps = list(csv.DictReader(f))
    assert [int(r["step"]) for r in steps] == list(range(1, len(steps) + 1))
    assert all(1 <= int(r["gradients"]) <= 4 for r in steps)  # at most every call in flight
    assert all(0 <= float(r["mean_staleness"]) <= int(r["max_staleness"]) <= 8 for r in steps)
    assert not ray.is_initialized()  # the local instance it started is shut down


def test_with_one_worker_and_a_seed_both_backends_make_the_same_first_update(tiny_config):
    """With whole gradients (``a3c.gradient_density`` 1) the first update is the local backend's; with
    sparse ones (the default) the actor sends that same gradient's largest entries, exactly."""
    config = tiny_config("base", a3c={"workers": 1, "gradient_density": 1.0})
    seed = worker_seeds(config.seed, 0, 1)[0]

    def fresh():
        torch.manual_seed(config.seed)
        net = NavNet(model_spec(config))
        return net, make_optimizer(config.a3c.optimizer, net, config.a3c.lr)

    local, local_opt = fresh()
    torch.manual_seed(seed)
    worker = Worker([make_env(config)], local, local_opt, config, seed, lambda: "easy")
    worker.step()

    learner, opt = fresh()
    ray_backend.start_ray(None, 1)
    try:
        actor = ray_backend.RolloutActor.remote(0, seed, config.to_dict())
        flat = ray_backend._flat(learner.parameters())
        _, stats, played, grads = ray.get(actor.step.remote(flat, "easy"))
        ray.kill(actor)  # its CPU, the local instance's only one, for the next
        sparse_config = tiny_config("base", a3c={"workers": 1})
        sparse_actor = ray_backend.RolloutActor.remote(0, seed, sparse_config.to_dict())
        _, _, _, sparse = ray.get(sparse_actor.step.remote(flat, "easy"))
    finally:
        ray.shutdown()
    assert isinstance(grads, np.ndarray) and isinstance(sparse, ray_backend.SparseGradient)
    density = sparse_config.a3c.gradient_density
    assert density == 0.003  # the default
    assert 0.8 * density < sparse.indices.size / grads.size < 1.2 * density
    assert sparse.indices.nbytes + sparse.values.nbytes < 100_000  # Ray returns it inline
    np.testing.assert_array_equal(sparse.values, grads[sparse.indices])  # the same rollout's gradient
    unsent = np.delete(np.abs(grads), sparse.indices)
    assert np.abs(sparse.values).min() >= unsent.max()  # its largest entries
    apply_gradients(learner, opt, ray_backend._unflat(grads, learner))
    assert played == config.a3c.n_steps and np.isfinite(stats["loss"])
    for (name, a), b in zip(local.state_dict().items(), learner.state_dict().values(), strict=True):
        assert torch.allclose(a, b, atol=1e-7, rtol=0), name
    assert not torch.equal(learner.policy.weight, fresh()[0].policy.weight)  # an update happened


def test_ray_runs_resume_like_local_ones(tiny_config, tmp_path):
    run = tmp_path / "run"
    config = tiny_config("base", curriculum={"max_episodes": 150}, a3c={"workers": 2}, checkpoint_every=4)
    # max_seconds counts the whole call: Ray's start and its actors' too (about 10 s here).
    first = train(config, run, progress=False, backend="ray", max_seconds=16.0)
    assert first.interrupted and first.episodes < 150
    saved = load_checkpoint(run)["episodes"]
    assert saved == first.episodes == len(rows(run))
    again = train(None, run, resume=True, progress=False, backend="ray")
    assert again.episodes == 150 and again.stage == "done"
    assert [int(r["episode"]) for r in rows(run)] == list(range(1, 151))
    assert load_checkpoint(run)["generation"] == 1 and load_checkpoint(run)["final"]


def test_a_killed_actor_is_replaced_and_training_goes_on(tiny_config, tmp_path):
    run = tmp_path / "run"
    config = tiny_config("base", curriculum={"max_episodes": 60}, a3c={"workers": 2})
    killed = []

    def kill_worker_0():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            time.sleep(0.2)
            if not (ray.is_initialized() and _episodes(run) >= 5):
                continue
            names = [a["name"] for a in ray.util.list_named_actors(all_namespaces=True)]
            target = [n for n in names if n.endswith("-worker-0-0")]
            if target:
                ray.kill(ray.get_actor(target[0]))
                killed.append(target[0])

    timer = threading.Thread(target=kill_worker_0, daemon=True)
    timer.start()
    result = train(config, run, progress=False, backend="ray")
    timer.join(timeout=5)
    assert killed, "the test never found worker 0's actor to kill"
    assert result.episodes == 60 and result.stage == "done"
    log = (run / "events.log").read_text()
    assert "worker 0 died" in log and "replaced by a new actor" in log
    assert [int(r["episode"]) for r in rows(run)] == list(range(1, 61))


class FailsOnce(NavEnv):
    """An env whose 20th step raises, once per marker file: the first actor's env breaks."""

    marker: Path

    def step(self, action):
        self._steps = getattr(self, "_steps", 0) + 1
        if self._steps == 20 and not self.marker.exists():
            self.marker.write_text("failed")
            raise RuntimeError("the env broke")
        return super().step(action)


def failing_env_factory(marker: Path):
    def build(config):
        env = FailsOnce("playground", max_decisions=30)
        env.marker = marker
        return env

    return build


def test_an_actor_whose_env_raises_is_replaced(tiny_config, tmp_path):
    run = tmp_path / "run"
    config = tiny_config("base", curriculum={"max_episodes": 30}, a3c={"workers": 1})
    factory = failing_env_factory(tmp_path / "failed")
    result = train(config, run, progress=False, backend="ray", env_factory=factory)
    assert result.episodes == 30 and (tmp_path / "failed").exists()
    log = (run / "events.log").read_text()
    assert "worker 0 died (RuntimeError in its env or network: the env broke); replaced" in log


def test_a_dead_driver_is_recovered_by_resume(tiny_config, tmp_path):
    run = tmp_path / "run"
    cfg = tmp_path / "tiny.json"
    tiny = {
        "env": {"scene": "playground", "max_decisions": 30},
        "curriculum": {"window": 4},
        "checkpoint_every": 4,
    }
    cfg.write_text(json.dumps(tiny))
    cmd = [sys.executable, "-m", "npc_sdk.cli", "train", "--config", str(cfg), "--backend", "ray"]
    cmd += ["--workers", "2", "--episodes", "40", "--out", str(run), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (
            (run / "checkpoints" / "latest.pt").exists() and _episodes(run) >= 8
        ):
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and the local Ray it started
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    saved = load_checkpoint(run)["episodes"]
    assert 4 <= saved < 40
    again = train(None, run, resume=True, progress=False, backend="ray")
    assert again.episodes == 40 and again.stage == "done"
    assert [int(r["episode"]) for r in rows(run)] == list(range(1, 41))


def test_the_pretraining_plays_on_the_actors(tiny_config, tmp_path):
    pretrain = dict(hard_episodes=3, easy_episodes=2, epochs=1, dagger_rounds=1, dagger_episodes=2)
    config = tiny_config("guided", curriculum={"max_episodes": 4}, a3c={"workers": 2}, pretrain=pretrain)
    local = train(config, tmp_path / "local", progress=False)
    remote = train(config, tmp_path / "ray", progress=False, backend="ray")
    assert local.episodes == remote.episodes == 4
    a = json.loads((tmp_path / "local" / "summary.json").read_text())["pretrain"]
    b = json.loads((tmp_path / "ray" / "summary.json").read_text())["pretrain"]
    # The teacher's episodes are the same tasks, split over the actors: the same labelled states.
    assert a["teacher"] == b["teacher"] and a["fits"][0]["samples"] == b["fits"][0]["samples"]
    assert b["episodes"] == 3 + 2 + 2 and b["rounds"][0]["samples"] > b["teacher"]["samples"]


def test_a_bad_or_unreachable_address_is_one_line_not_a_hang():
    """--address is checked before Ray is asked: a malformed one and a port nothing listens on (on
    this machine) are refused with a line naming them (a connect has a timeout: no hang)."""
    import pytest

    from npc_sdk.errors import NpcSdkError
    from npc_sdk.train.ray_backend import check_address

    for bad, message in (
        ("nonsense", "expected HOST:PORT"),
        ("256.0.0.1:1", "256.0.0.1 is not an IPv4 address"),
        ("10.0.0.5:99999", "expected HOST:PORT"),
        ("127.0.0.1:1", "the Ray cluster cannot be reached"),
    ):
        with pytest.raises(NpcSdkError, match=message):
            check_address(bad)


def _ray_start(args: list[str], env: dict[str, str]) -> None:
    out = subprocess.run([str(Path(sys.executable).with_name("ray")), "start", *args], env=env,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr


def _processes_of(token: str) -> list[int]:
    """The processes whose environment carries ``token``: every one a test's ``ray start`` began."""
    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if f"NPC_SDK_RAY_TEST={token}".encode() in (proc / "environ").read_bytes():
                    found.append(int(proc.name))
            except OSError:  # gone, or not ours to read
                continue
    return found


def test_a_run_on_a_two_node_cluster_loses_a_node_and_goes_on(tmp_path):
    """A head and a second node started with `ray start` on the loopback address (a CPU each), and
    `npc-sdk train --backend ray --address` joining them, as a user runs it: its two actors run one on
    each node; the second node's raylet killed mid-run loses its actor, and the run goes on with the
    head's, events.log saying so; Ctrl-C then stops it with a checkpoint. Every process the test
    started is stopped. (The driver is a process of its own: a fresh interpreter, as on a cluster.)"""
    import tempfile
    import uuid

    token = uuid.uuid4().hex
    temp = tempfile.mkdtemp(prefix="r", dir="/tmp")  # Ray's socket paths must stay short
    env = {**os.environ, "NPC_SDK_RAY_TEST": token, "RAY_AUTH_MODE": "disabled",  # loopback only
           "RAY_health_check_period_ms": "500", "RAY_health_check_timeout_ms": "500",
           "RAY_health_check_failure_threshold": "3"}  # fmt: skip
    port = 6500 + os.getpid() % 400
    run = tmp_path / "run"
    cfg = tmp_path / "tiny.json"
    tiny = {"env": {"scene": "playground", "max_decisions": 30}, "curriculum": {"window": 4}}
    cfg.write_text(json.dumps(tiny))
    driver = None
    try:
        _ray_start(["--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=1",
                    "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp}",
                    f"--node-manager-port={port + 1}", f"--object-manager-port={port + 2}",
                    "--min-worker-port=21000", "--max-worker-port=21200"], env)  # fmt: skip
        _ray_start([f"--address=127.0.0.1:{port}", "--node-ip-address=127.0.0.1", "--num-cpus=1",
                    "--disable-usage-stats", f"--node-manager-port={port + 11}",
                    f"--object-manager-port={port + 12}", "--min-worker-port=21300",
                    "--max-worker-port=21500"], env)  # fmt: skip
        cmd = [sys.executable, "-m", "npc_sdk.cli", "train", "--config", str(cfg), "--backend", "ray",
               "--address", f"127.0.0.1:{port}", "--workers", "2", "--episodes", "100000",
               "--out", str(run), "--no-progress"]  # fmt: skip
        driver = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 300
        flag = f"--node_manager_port={port + 11}".encode()
        killed = []
        while time.monotonic() < deadline and not killed and driver.poll() is None:
            time.sleep(0.2)
            if _episodes(run) >= 3:
                for p in _processes_of(token):
                    if flag in Path(f"/proc/{p}/cmdline").read_bytes():
                        os.kill(p, signal.SIGKILL)
                        killed.append(p)
        at_kill = _episodes(run)
        events = run / "events.log"
        while time.monotonic() < deadline and driver.poll() is None:
            time.sleep(0.2)
            if events.exists() and " died " in events.read_text() and _episodes(run) >= at_kill + 3:
                break
        driver.send_signal(signal.SIGINT)  # Ctrl-C: a checkpoint, then exit 130
        _, err = driver.communicate(timeout=120)
        assert killed, (
            f"the second node's raylet was never killed ({_episodes(run)} episodes):\n{err[-3000:]}"
        )
        assert driver.returncode == 130, err[-3000:]
        log = events.read_text()
        nodes = {line.split("runs on node ")[1] for line in log.splitlines() if "runs on node " in line}
        assert len(nodes) == 2, log  # one actor on each node
        assert "worker 1 died" in log or "worker 0 died" in log, log
        assert _episodes(run) >= at_kill + 3  # episodes went on after the loss
        summary = json.loads((run / "summary.json").read_text())
        assert summary["interrupted"] and summary["episodes"] == _episodes(run)
    finally:
        if driver is not None and driver.poll() is None:
            driver.kill()
            driver.wait(timeout=30)
        # Until none is left: a raylet killed mid-sweep may have started a worker just before.
        sweep_until = time.monotonic() + 30
        while (left := _processes_of(token)) and time.monotonic() < sweep_until:
            for p in left:
                try:
                    os.kill(p, signal.SIGKILL)
                except ProcessLookupError:
                    continue
            time.sleep(0.2)
        shutil.rmtree(temp, ignore_errors=True)
    assert _processes_of(token) == []


def test_the_gradient_compressor_sends_the_largest_entries_and_carries_the_rest():
    """Error feedback: what each gradient does not send waits in the residual, so over rounds the
    entries sent plus the residual add up to every gradient given; each round sends the entries of the
    largest magnitude, about ``density`` of them."""
    rng = np.random.default_rng(0)
    size, density = 2_888_815, 0.01  # the base network's parameters
    compressor = ray_backend.GradientCompressor(size, density)
    given = np.zeros(size, np.float64)
    sent = np.zeros(size, np.float64)
    for _ in range(4):
        g = rng.standard_normal(size).astype(np.float32) * rng.uniform(0.1, 2.0, size).astype(np.float32)
        before = compressor.residual.copy()
        out = compressor.encode(g)
        assert isinstance(out, ray_backend.SparseGradient)
        assert out.indices.dtype == np.int32 and out.values.dtype == np.float32
        assert np.unique(out.indices).size == out.indices.size
        assert 0.9 * density < out.indices.size / size < 1.1 * density  # the sampled threshold's share
        carried = before + g
        np.testing.assert_array_equal(out.values, carried[out.indices])
        assert np.abs(out.values).min() >= np.abs(compressor.residual).max()  # the largest went
        assert not compressor.residual[out.indices].any()
        given += g
        sent[out.indices] += out.values
    np.testing.assert_allclose(sent + compressor.residual, given, atol=1e-4)
    # A small gradient is sampled whole: exactly the top share, here 3 of 300.
    small = ray_backend.GradientCompressor(300, density)
    out = small.encode(np.arange(300, dtype=np.float32) - 150.0)
    assert sorted(out.indices.tolist()) == [0, 1, 299]  # |-150|, |-149| and |149|
    # An all-zero gradient sends nothing rather than everything.
    assert ray_backend.GradientCompressor(300, density).encode(np.zeros(300, np.float32)).indices.size == 0
    # At density 1 the gradient goes whole, as it is.
    whole = rng.standard_normal(10).astype(np.float32)
    assert ray_backend.GradientCompressor(10, 1.0).encode(whole) is whole


def test_the_learner_averages_whole_and_sparse_gradients_alike():
    rng = np.random.default_rng(1)
    dense = [rng.standard_normal(50).astype(np.float32) for _ in range(3)]
    idx = np.array([3, 7, 49], np.int32)
    sparse = ray_backend.SparseGradient(idx, np.array([1.0, -2.0, 4.0], np.float32))
    as_dense = np.zeros(50, np.float32)
    as_dense[idx] = sparse.values
    np.testing.assert_allclose(
        ray_backend._mean([*dense, sparse], 50), np.mean([*dense, as_dense], axis=0), rtol=1e-6
    )
    assert ray_backend._mean(dense[:1], 50) is dense[0]  # one whole gradient: applied as it came
    np.testing.assert_array_equal(ray_backend._mean([sparse], 50), as_dense)
