"""Imitation of the A* teacher before A3C: returns by hand, the fit, determinism, and a run that
pretrains once, checkpoints, and resumes without pretraining again."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from npc_sdk.errors import ConfigError, NpcSdkError
from npc_sdk.train.checkpoint import load_checkpoint
from npc_sdk.train.demos import Demonstrations
from npc_sdk.train.envs import model_spec
from npc_sdk.train.imitation import pretrain
from npc_sdk.train.models import NavNet
from npc_sdk.train.trainer import train


def test_returns_are_discounted_from_each_labelled_decision():
    d = Demonstrations()
    obs = {"visual": np.zeros((4, 30, 30), np.float32), "linear": np.zeros(76, np.float32)}
    for c in (0, 2, 5):
        d.add(obs, c)
    # Four decisions, the second one in the air (no sample): samples at decisions 0, 2 and 3.
    d.set_returns(0, [-0.1, -0.1, 0.2, 10.0], [0, 2, 3], 0.5)
    assert d.returns == pytest.approx([-0.1 + 0.5 * (-0.1 + 0.5 * (0.2 + 0.5 * 10)), 0.2 + 0.5 * 10, 10.0])
    assert d.histogram() == [1, 0, 1, 0, 0, 1] and len(d) == 3
    assert d.visual[0].dtype == np.uint8


@pytest.fixture
def config(tiny_config):
    """``config(**pretrain)``: the tiny config with a small pretraining, 2 workers, 8 episodes."""

    def make(**pre):
        values = {
            "hard_episodes": 2,
            "easy_episodes": 6,
            "epochs": 3,
            "dagger_rounds": 1,
            "dagger_episodes": 2,
        }
        return tiny_config(
            "base",
            env={"max_decisions": 40},
            a3c={"workers": 2, "n_steps": 20},
            curriculum={"max_episodes": 8},
            pretrain={"dagger_beta": 0.3, **values, **pre},
            checkpoint_every=4,
        )

    return make


def test_pretraining_fits_the_teacher_and_is_seeded(config):
    torch.set_num_threads(1)
    c = config()

    def run():
        torch.manual_seed(0)
        net = NavNet(model_spec(c))
        return net, pretrain(c, net, progress=False)

    net, report = run()
    fits = report["fits"]
    assert len(fits) == 3 + 2 and fits[0]["samples"] == report["teacher"]["samples"] > 0
    assert fits[2]["accuracy"] > fits[0]["accuracy"] and fits[2]["loss"] < fits[0]["loss"]
    assert report["teacher"]["easy_success"] > 0  # A* reaches goals within the 40-decision limit
    assert report["rounds"][0]["samples"] > report["teacher"]["samples"]  # DAgger added labelled states
    assert report["episodes"] == 2 + 6 + 2
    again, report2 = run()
    for k, v in net.state_dict().items():
        assert torch.equal(v, again.state_dict()[k]), k
    assert [f["loss"] for f in report2["fits"]] == [f["loss"] for f in fits]


def test_a_run_pretrains_once_and_resumes_from_the_pretrained_weights(config, tmp_path, monkeypatch):
    run = tmp_path / "run"
    first = train(config(replay_coef=0.5), run, progress=False, max_seconds=0.0)  # stops as A3C starts
    assert first.interrupted and first.episodes < 8
    ckpt = load_checkpoint(run)
    report = ckpt["pretrain"]
    assert report["samples"] > 0 and ckpt["elapsed"] >= report["seconds"]
    assert load_checkpoint(run / "checkpoints" / "pretrained.pt")["episodes"] == 0
    # Resumed, the run does not pretrain again: it starts A3C from the checkpoint's weights.
    import npc_sdk.train.imitation as imitation

    def again(*args, **kwargs):
        raise AssertionError("pretrained twice")

    monkeypatch.setattr(imitation, "pretrain", again)
    result = train(None, run, resume=True, progress=False)
    assert result.stage == "done" and result.episodes == 8
    summary = json.loads((run / "summary.json").read_text())
    assert summary["pretrain"] == report and summary["seconds"] >= report["seconds"]
    assert load_checkpoint(run)["pretrain"] == report
    assert (run / "losses.csv").read_text().splitlines()[0].endswith(",loss,replay")
    # The labelled states stay on disk for the replay term: as many as the pretraining gathered.
    from npc_sdk.train.demos import load_replay

    replay = load_replay(run / "demos")
    assert len(replay["commands"]) == report["samples"] and replay["visual"].dtype == np.uint8
    (run / "demos" / "linear.npy").write_bytes(b"broken")
    with pytest.raises(NpcSdkError, match=r"linear\.npy: the pretraining's labelled states cannot be read"):
        train(None, run, resume=True, progress=False)


def test_a_stopped_pretraining_resumes_after_its_last_step_and_ends_as_an_unbroken_one(
    config, tmp_path, monkeypatch
):
    import npc_sdk.train.imitation as imitation

    torch.set_num_threads(1)
    monkeypatch.setattr(imitation, "EXPERT_CHUNK", 3)  # 2 hard + 6 easy: steps of 2, 3, 3 episodes
    c = config(dagger_rounds=2)

    def fresh():
        torch.manual_seed(0)
        return NavNet(model_spec(c))

    whole = fresh()
    report = pretrain(c, whole, progress=False, state_dir=tmp_path / "whole")
    assert report["episodes"] == 2 + 6 + 2 * 2
    # Stopped in the first DAgger round's fit: the A* chunks and the cloning are saved (4 steps of 6).
    fit, calls = imitation.fit, []

    def stopping(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return fit(*args, **kwargs)

    monkeypatch.setattr(imitation, "fit", stopping)
    folder = tmp_path / "stopped"
    with pytest.raises(KeyboardInterrupt):
        pretrain(c, fresh(), progress=False, state_dir=folder)
    from npc_sdk.train.pretrain_state import PretrainState

    assert PretrainState(folder).describe() == "4 of its 6 steps"
    parts = sorted(f.name for f in folder.glob("part-*.npz"))
    assert parts == ["part-001.npz", "part-002.npz", "part-003.npz"]
    monkeypatch.setattr(imitation, "fit", fit)
    (folder / "part-005.npz").write_bytes(b"a part newer than state.pt, from a stop mid-save")
    resumed = fresh()
    again = pretrain(c, resumed, progress=False, state_dir=folder, resume=True)
    for k, v in whole.state_dict().items():
        assert torch.equal(v, resumed.state_dict()[k]), k
    timed = zip(report["fits"], again["fits"], strict=True)
    assert again["fits"] == [{**f, "seconds": g["seconds"]} for f, g in timed]
    assert again["teacher"] == report["teacher"] and again["rounds"] == report["rounds"]
    # Another config's steps are refused, naming the file and field; a fresh start forgets them.
    with pytest.raises(NpcSdkError, match=r"state\.pt: 6 of 6 steps saved, this config has 5 \(field 'of'\)"):
        pretrain(config(dagger_rounds=1), fresh(), progress=False, state_dir=folder, resume=True)
    (folder / "state.pt").write_bytes(b"broken")
    with pytest.raises(NpcSdkError, match=r"state\.pt: the pretraining's saved steps cannot be read"):
        pretrain(c, fresh(), progress=False, state_dir=folder, resume=True)
    pretrain(c, fresh(), progress=False, state_dir=folder)
    assert PretrainState(folder).describe() == "6 of its 6 steps"


def test_a_run_stopped_in_its_pretraining_resumes_it_and_then_drops_its_steps(
    config, tmp_path, monkeypatch, capsys
):
    import npc_sdk.train.imitation as imitation

    fit = imitation.fit

    def stopping(*args, **kwargs):
        if len(args[1]) > 0 and stopping.calls == 1:  # the DAgger round's fit: A* and cloning are saved
            raise KeyboardInterrupt
        stopping.calls += 1
        return fit(*args, **kwargs)

    stopping.calls = 0
    monkeypatch.setattr(imitation, "fit", stopping)
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(config(), run, progress=False)
    assert "stopped during the pretraining, with 3 of its 4 steps saved" in capsys.readouterr().err
    assert not (run / "checkpoints" / "latest.pt").exists()
    monkeypatch.setattr(imitation, "fit", fit)
    result = train(None, run, resume=True, progress=False)
    assert f"{run}: resuming the pretraining after 3 of its 4 steps" in capsys.readouterr().err
    assert result.stage == "done" and result.episodes == 8
    assert load_checkpoint(run)["pretrain"]["episodes"] == 2 + 6 + 2
    assert not (run / "pretrain").exists()  # its steps are in the checkpoint now


def test_replay_without_a_pretraining_is_a_config_error(config, tiny_config, tmp_path):
    c = config(hard_episodes=0, easy_episodes=0, replay_coef=1.0)
    with pytest.raises(
        ConfigError, match=r"\$\.pretrain\.replay_coef: needs the labelled states of a pretraining"
    ):
        train(c, tmp_path / "run", progress=False)
    assert not (tmp_path / "run" / "checkpoints").exists()
    lstm = tiny_config("var2", pretrain={"hard_episodes": 1})
    with pytest.raises(ConfigError, match=r"\$\.pretrain: fits single decisions, not sequences"):
        train(lstm, tmp_path / "lstm", progress=False)


def _yard(mirrored: bool) -> dict:
    """A 20 x 20 m scene of boxes with different codes and heights, none symmetric; mirrored through
    y = 10 when asked (footprints reflected, their points reversed to keep the orientation)."""
    boxes = [
        ("wall", [[5, 2], [5.5, 2], [5.5, 12], [5, 12]], 2.5),
        ("building", [[10, 11], [16, 11], [16, 17], [10, 17]], 2.0),
        ("platform", [[2, 14], [8, 14], [8, 15], [2, 15]], 1.0),
        ("stairs", [[12, 3], [14, 3], [14, 7], [12, 7]], 0.5),
        ("ramp", [[16, 5], [19, 5], [19, 6], [16, 6]], 3.5),
    ]
    objects = []
    for code, footprint, top in boxes:
        if mirrored:
            footprint = [[x, 20 - y] for x, y in reversed(footprint)]
        objects.append({"type": "box", "footprint": footprint, "top": top, "code": code})
    return {
        "format": "npc-sdk/scene",
        "version": 1,
        "metadata": {"name": "yard", "size": [20, 20], "height": 6},
        "ground": {"z": 0},
        "objects": objects,
    }


def _frame(position, goal, yaw, previous, touch_wall, animation_status):
    from npc_sdk.runtime.observation import linear_frame

    return linear_frame(
        position, goal, yaw, True, 0.0, touch_wall, False, previous, 0.3, animation_status=animation_status
    )


def test_mirror_is_what_the_sensors_see_in_the_mirrored_world():
    """The image and the linear frame of a pose in the mirrored scene are the mirror of the pose's own."""
    from npc_sdk.runtime.contract import linear_size
    from npc_sdk.sim_reference.raycast import RaySensor
    from npc_sdk.sim_reference.scene import parse_scene
    from npc_sdk.sim_reference.world import World
    from npc_sdk.train.imitation import mirror

    worlds = [World.from_scene(parse_scene(_yard(m)), cache=False) for m in (False, True)]
    a, b = (RaySensor(w.heightfield) for w in worlds)
    rng = np.random.default_rng(3)
    goal = (14.0, 15.0, 2.0)
    mirrored_goal = (14.0, 5.0, 2.0)
    seen = set()
    for k in range(40):
        x, y, yaw = rng.uniform(1, 19), rng.uniform(1, 19), rng.uniform(-np.pi, np.pi)
        image = a.cast((x, y, 1.6), yaw, goal=(*goal, 0.5, 1.0)).copy()
        other = b.cast((x, 20 - y, 1.6), -yaw, goal=(*mirrored_goal, 0.5, 1.0))
        assert np.array_equal(image[:, ::-1], other), k
        seen.update(np.unique(image).tolist())
        for status in (True, False):
            touch = {"touch_wall": k % 2 == 0, "animation_status": status}
            frames = [_frame((x, y, 0.0), goal, yaw, p, **touch) for p in (2, 3, 0, 5)]
            twins = [_frame((x, 20 - y, 0.0), mirrored_goal, -yaw, p, **touch) for p in (3, 2, 0, 5)]
            lin = np.concatenate(frames)[None]
            assert lin.shape == (1, 4 * linear_size(status))
            v, m, c = mirror(image[None, None], lin, np.array([2]), status)
            np.testing.assert_allclose(m[0], np.concatenate(twins), atol=1e-6)
            assert c.tolist() == [3]
            # Its own inverse.
            v2, m2, c2 = mirror(v, m, c, status)
            assert np.array_equal(v2, image[None, None]) and np.array_equal(m2, lin) and c2.tolist() == [2]
    assert {1, 2, 3, 4, 5, 6, 8} <= seen  # every code of the yard was in view somewhere


def test_mirror_refuses_a_linear_size_of_another_layout():
    from npc_sdk.errors import NpcSdkError
    from npc_sdk.train.imitation import mirror

    with pytest.raises(NpcSdkError, match=r"expected \[N, T \* 19\]"):
        mirror(np.zeros((1, 4, 30, 30)), np.zeros((1, 70)), np.zeros(1, np.int64))


def test_make_teacher_is_the_pretrain_sections_teacher():
    from npc_sdk.sim_reference.env import NavEnv
    from npc_sdk.train.config import PretrainConfig
    from npc_sdk.train.imitation import make_teacher

    env = NavEnv("playground", route=True)
    p = PretrainConfig(teacher_turn_tolerance=0.3, teacher_smooth=True, teacher_route_weight=0.5)
    t = make_teacher(env, p)
    assert (t.field, t.turn_tolerance, t.smooth, t.route_weight) == (True, 0.3, True, 0.5)
    d = make_teacher(env, PretrainConfig())
    assert (d.turn_tolerance, d.smooth, d.route_weight) == (0.2, False, 0.0)


def test_choose_carries_a_recurrent_state_from_one_decision_to_the_next():
    """choose() hands back the LSTM's state; fed back, the net decides as one stepped by hand does, and
    a feed-forward net has none."""
    from npc_sdk.train.imitation import choose
    from npc_sdk.train.models import ModelSpec

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    obs = [
        {
            "visual": rng.integers(0, 9, (8, 30, 30)).astype(np.float32),
            "linear": rng.normal(size=8 * 19).astype(np.float32),
        }
        for _ in range(3)
    ]
    lstm = NavNet(ModelSpec(frames=8, linear_size=19, core="lstm", lstm_size=16))
    state, by_hand = None, None
    for o in obs:
        _, state = choose(lstm, o, True, torch.Generator().manual_seed(0), state)
        with torch.no_grad():
            _, _, by_hand = lstm(
                torch.from_numpy(o["visual"])[None], torch.from_numpy(o["linear"])[None], by_hand
            )
    assert all(torch.equal(a, b) for a, b in zip(state, by_hand, strict=True))
    with torch.no_grad():
        _, _, fresh = lstm(
            torch.from_numpy(obs[-1]["visual"])[None], torch.from_numpy(obs[-1]["linear"])[None]
        )
    assert not torch.equal(state[0], fresh[0])  # the state of three steps is not that of one
    ff = NavNet(ModelSpec(frames=4, linear_size=19))
    four = {"visual": obs[0]["visual"][:4], "linear": obs[0]["linear"][: 4 * 19]}
    command, none = choose(ff, four, True, torch.Generator().manual_seed(0))
    assert none is None and 0 <= command < 6


def test_a_dagger_agent_with_beta_one_plays_the_teacher_and_labels_its_states():
    """DaggerAgent: the student decides, the teacher labels every grounded state; with beta 1 the
    teacher's command is played, so the episode is the teacher's own (TeacherAgent's)."""
    from npc_sdk.sim_reference.astar_agent import AStarAgent
    from npc_sdk.sim_reference.env import NavEnv
    from npc_sdk.sim_reference.episodes import play_episode
    from npc_sdk.train.agents import DaggerAgent, PolicyAgent, TeacherAgent

    env = NavEnv("playground", difficulty="easy", cache=False)
    teacher = AStarAgent(env)
    taught = Demonstrations()
    alone = play_episode(env, TeacherAgent(teacher, taught), 5, "easy")
    walk = [tuple(p) for p in env.trajectory]
    from npc_sdk.train.models import ModelSpec

    net = NavNet(ModelSpec(frames=4, linear_size=env.observation_space["linear"].shape[0] // 4)).eval()
    student = PolicyAgent(net, generator=torch.Generator().manual_seed(0))
    labelled = Demonstrations()
    dagger = play_episode(
        env, DaggerAgent(student, teacher, labelled, beta=1.0, rng=np.random.default_rng(0)), 5, "easy"
    )
    assert [tuple(p) for p in env.trajectory] == walk and dagger.decisions == alone.decisions
    assert len(labelled) == len(taught) > 0
