"""Distillation: a smaller student learns a trained policy's own action distributions.

``npc-sdk distill TEACHER.onnx --encoder compact --hidden 64 --out RUN`` plays rounds of episodes in the
teacher's training distribution (its preset's env and curriculum, with its observation and route
parameters: ``evaluate.onnx_player``; the training emphasis included, e.g. the guided preset's quarter
of hard tasks up jumping stairs, which the test phase's distribution leaves out). In
round 0 the teacher plays; from round 1 on the student plays and the teacher's command replaces the
student's with a probability that halves each round (DAgger: the student learns to recover from the
states its own mistakes lead to). The teacher labels every state visited with its command
probabilities and its value; after each round the student is fitted to all the states so far (the
cross-entropy to the teacher's distribution, plus the value's squared error). Each round ends in a
checkpoint of the usual format (``RUN/checkpoints/latest.pt``, the teacher's config with the
student's network), so ``npc-sdk export RUN`` writes a policy with the teacher's contract, and a run
stopped by ``--max-minutes`` goes on with ``--resume``.
"""

from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write, atomic_write_text
from npc_sdk.sim_reference.episodes import play_episode
from npc_sdk.train.agents import PolicyAgent
from npc_sdk.train.checkpoint import load_checkpoint, make_checkpoint, save_checkpoint
from npc_sdk.train.config import DistillConfig, TrainConfig
from npc_sdk.train.curriculum import Curriculum
from npc_sdk.train.demos import decode_visual, encode_visual
from npc_sdk.train.envs import make_env, model_spec
from npc_sdk.train.models import NavNet, model_cost

__all__ = ["DistillConfig", "distill"]  # DistillConfig lives in train.config (torch-free, for the CLI)

DIFFICULTIES = ("easy", "hard", "hard", "upper")
"""The tasks of a round's episodes, in turn: the teacher's training mix, hard goals weighted."""


class _Labels:
    """The states visited, with the teacher's probabilities and value for each."""

    def __init__(self) -> None:
        self.visual: list[np.ndarray] = []
        self.linear: list[np.ndarray] = []
        self.probs: list[np.ndarray] = []
        self.value: list[float] = []

    def __len__(self) -> int:
        return len(self.probs)

    def add(self, obs: dict[str, np.ndarray], probs: np.ndarray, value: float) -> None:
        self.visual.append(encode_visual(obs["visual"]))
        self.linear.append(np.asarray(obs["linear"], np.float32).copy())
        self.probs.append(probs.astype(np.float32))
        self.value.append(float(value))

    def save(self, path: Path) -> None:
        arrays: dict[str, Any] = {
            "visual": np.stack(self.visual),
            "linear": np.stack(self.linear),
            "probs": np.stack(self.probs),
            "value": np.array(self.value, np.float32),
        }

        def write(tmp: Path) -> None:
            with tmp.open("wb") as f:  # a file, not a name: savez would add .npz to the temporary's
                np.savez(f, **arrays)

        atomic_write(path, write)

    def load(self, path: Path) -> None:
        with np.load(path) as d:
            self.visual.extend(d["visual"])
            self.linear.extend(d["linear"])
            self.probs.extend(d["probs"])
            self.value.extend(float(v) for v in d["value"])


class _Labelling:
    """An agent: the student plays (a :class:`PolicyAgent`), the teacher labels each state; with
    probability ``beta`` the teacher's own drawn command is played instead."""

    def __init__(self, student: PolicyAgent, teacher, labels: _Labels, beta: float, rng: np.random.Generator):
        self.student, self.teacher, self.labels, self.beta, self.rng = student, teacher, labels, beta, rng
        self.state = None

    def reset(self, seed: int) -> None:
        self.student.reset(seed)
        self.state = self.teacher.initial_state(1)

    def act(self, obs: dict[str, np.ndarray]) -> int:
        v, lin = torch.from_numpy(obs["visual"])[None], torch.from_numpy(obs["linear"])[None]
        logits, value, self.state = self.teacher(v, lin, self.state)
        probs = torch.softmax(logits.float(), -1)[0].numpy()
        self.labels.add(obs, probs, float(value.reshape(-1)[0]))
        command = self.student.act(obs) if self.beta < 1 else 0
        if self.beta >= 1 or self.rng.random() < self.beta:
            command = int(self.rng.choice(len(probs), p=probs / probs.sum()))
        return command


def _fit(net: NavNet, opt, labels: _Labels, cfg: DistillConfig, rng: np.random.Generator) -> dict[str, float]:
    """The student fitted to every label: cross-entropy to the teacher's distribution (its own
    entropy subtracted: the KL divergence), plus ``value_coef`` times half the value's squared error."""
    visual, linear = np.stack(labels.visual), np.stack(labels.linear)
    probs, value = (
        torch.from_numpy(np.stack(labels.probs)),
        torch.from_numpy(np.array(labels.value, np.float32)),
    )
    entropy = float(-(probs * probs.clamp_min(1e-12).log()).sum(-1).mean())
    n, kl, agree = len(probs), 0.0, 0
    for _ in range(cfg.epochs):
        perm = rng.permutation(n)
        kl, agree = 0.0, 0
        for b in range(0, n, cfg.batch):
            idx = perm[b : b + cfg.batch]
            logits, v, _ = net(torch.from_numpy(decode_visual(visual[idx])), torch.from_numpy(linear[idx]))
            target = probs[idx]
            ce = -(target * F.log_softmax(logits, -1)).sum(-1).mean()
            loss = ce + cfg.value_coef * 0.5 * (v - value[idx]).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            kl += float(ce.detach()) * len(idx)
            agree += int((logits.argmax(-1) == target.argmax(-1)).sum())
    return {
        "states": n,
        "kl": round(kl / n - entropy, 4) if cfg.epochs else math.nan,
        "agreement": round(agree / n, 4),
    }


def _student(teacher_config: TrainConfig, cfg: DistillConfig) -> tuple[TrainConfig, NavNet]:
    config = copy.deepcopy(teacher_config)
    config.model.encoder, config.model.hidden, config.model.core = cfg.encoder, cfg.hidden, "ff"
    return config, NavNet(model_spec(config))


def _round(env, net, teacher, labels, round_: int, cfg: DistillConfig, bar) -> dict[str, Any]:
    """One round's episodes (the teacher's share of the commands halving each round)."""
    beta = 1.0 if round_ == 0 else 0.5**round_
    rng = np.random.default_rng([cfg.seed, round_])
    agent = _Labelling(PolicyAgent(net.eval(), greedy=False), teacher, labels, beta, rng)
    wins = 0
    for k in range(cfg.episodes):
        seed = 1_000_000 * (round_ + 1) + k + cfg.seed * 10_000_000
        ep = play_episode(env, agent, seed, DIFFICULTIES[k % len(DIFFICULTIES)])
        wins += ep.success
        if bar is not None:
            bar.update(1)
    net.train()
    return {"round": round_, "beta": beta, "episodes": cfg.episodes, "success": round(wins / cfg.episodes, 3)}


def distill(
    teacher_path: str | Path,
    out: str | Path,
    cfg: DistillConfig | None = None,
    *,
    resume: bool = False,
    max_minutes: float | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Distil the exported policy ``teacher_path`` into a student in the run directory ``out``
    (``max_minutes``: this invocation's budget, else the config's). Returns the run's report
    (``RUN/distill.json``)."""
    from npc_sdk.train.evaluate import onnx_player

    run = Path(out)
    state_path = run / "distill.json"
    if resume:
        if not state_path.exists():
            raise NpcSdkError(f"{run}: no distillation to resume (no distill.json)")
        saved = json.loads(state_path.read_text(encoding="utf-8"))
        cfg = DistillConfig(**saved["config"])
        teacher_path = saved["teacher"]
    elif state_path.exists():
        raise NpcSdkError(f"{run}: a distillation is there already; pass --resume or another --out")
    cfg = cfg or DistillConfig()
    cfg.check()
    teacher, teacher_config = onnx_player(teacher_path)
    config, net = _student(teacher_config, cfg)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    labels = _Labels()
    report: dict[str, Any] = {
        "teacher": str(teacher_path),
        "config": asdict(cfg),
        "rounds": [],
        "elapsed": 0.0,
    }
    if resume:
        report = saved
        ckpt = load_checkpoint(run)
        net.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        for r in report["rounds"]:
            labels.load(run / "labels" / f"round{r['round']}.npz")
    torch.manual_seed(cfg.seed + len(report["rounds"]))
    # The teacher's training distribution, not the test phase's: a student that never sees the jump
    # stairs the teacher trained on does not learn them (0.54 against the teacher's 0.71 there).
    env = make_env(config, test=False, route_params=getattr(teacher, "route_params", None))
    report["student"] = model_cost(net)
    started = time.perf_counter()
    t0 = started - float(report["elapsed"])
    budget = 60 * (cfg.max_minutes if max_minutes is None else max_minutes)
    bar = _progress(progress, cfg, len(report["rounds"]))
    try:
        for round_ in range(len(report["rounds"]), cfg.rounds):
            start = len(labels)
            row = _round(env, net, teacher, labels, round_, cfg, bar)
            labels_path = run / "labels" / f"round{round_}.npz"
            labels_path.parent.mkdir(parents=True, exist_ok=True)
            _since(labels, start).save(labels_path)
            row.update(_fit(net, opt, labels, cfg, np.random.default_rng([cfg.seed, round_, 1])))
            report["rounds"].append(row)
            report["elapsed"] = round(time.perf_counter() - t0, 1)
            _save(run, net, opt, config, report)
            if time.perf_counter() - started > budget and round_ + 1 < cfg.rounds:
                report["stopped"] = f"after --max-minutes {budget / 60:g}: continue with --resume"
                break
        else:
            report.pop("stopped", None)
    finally:
        if bar is not None:
            bar.close()
    atomic_write_text(state_path, json.dumps(report, indent=1) + "\n")
    return report


def _since(labels: _Labels, start: int) -> _Labels:
    """The labels from ``start`` on (one round's), as their own store."""
    out = _Labels()
    out.visual, out.linear = labels.visual[start:], labels.linear[start:]
    out.probs, out.value = labels.probs[start:], labels.value[start:]
    return out


def _save(run: Path, net: NavNet, opt, config: TrainConfig, report: dict) -> None:
    curriculum = Curriculum(config.curriculum)
    curriculum.episodes = sum(r["episodes"] for r in report["rounds"])
    ckpt = make_checkpoint(
        net,
        opt,
        config,
        curriculum,
        decisions=sum(r["states"] for r in report["rounds"][-1:]),
        generation=len(report["rounds"]),
        elapsed=float(report["elapsed"]),
        pretrained={"distilled_from": report["teacher"], "rounds": report["rounds"]},
        final=len(report["rounds"]) >= report["config"]["rounds"],
    )
    save_checkpoint(ckpt, run / "checkpoints" / "latest.pt")
    atomic_write_text(run / "distill.json", json.dumps(report, indent=1) + "\n")


def _progress(progress: bool, cfg: DistillConfig, done: int):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=cfg.rounds * cfg.episodes, initial=done * cfg.episodes, desc="distill", unit="ep")
