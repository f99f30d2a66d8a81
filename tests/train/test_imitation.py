"""Imitation of the A* teacher before A3C: returns by hand, the fit, determinism, and a run that
pretrains once, checkpoints, and resumes without pretraining again."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from npc_sdk.train.config import load_config
from npc_sdk.train.envs import model_spec
from npc_sdk.train.imitation import Demonstrations, pretrain
from npc_sdk.train.models import NavNet
from npc_sdk.train.trainer import load_checkpoint, train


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


def config(**pre):
    values = {"hard_episodes": 2, "easy_episodes": 6, "epochs": 3, "dagger_rounds": 1, "dagger_episodes": 2}
    return load_config(
        None,
        "base",
        {
            "env": {"scene": "playground", "max_decisions": 40},
            "a3c": {"workers": 2},
            "curriculum": {"max_episodes": 8, "window": 4},
            "pretrain": {**values, **pre},
            "checkpoint_every": 4,
        },
    )


def test_pretraining_fits_the_teacher_and_is_seeded():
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


def test_a_run_pretrains_once_and_resumes_from_the_pretrained_weights(tmp_path, monkeypatch):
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
    from npc_sdk.train.imitation import load_replay

    replay = load_replay(run / "demos")
    assert len(replay["commands"]) == report["samples"] and replay["visual"].dtype == np.uint8
    (run / "demos" / "linear.npy").write_bytes(b"broken")
    with pytest.raises(Exception, match=r"linear\.npy: the pretraining's labelled states cannot be read"):
        train(None, run, resume=True, progress=False)


def test_replay_without_a_pretraining_is_a_config_error(tmp_path):
    c = config(hard_episodes=0, easy_episodes=0, replay_coef=1.0)
    with pytest.raises(
        Exception, match=r"\$\.pretrain\.replay_coef: needs the labelled states of a pretraining"
    ):
        train(c, tmp_path / "run", progress=False)
    assert not (tmp_path / "run" / "checkpoints").exists()
    lstm = load_config(None, "var2", {"env": {"scene": "playground"}, "pretrain": {"hard_episodes": 1}})
    with pytest.raises(Exception, match=r"\$\.pretrain: fits single decisions, not sequences"):
        train(lstm, tmp_path / "lstm", progress=False)
