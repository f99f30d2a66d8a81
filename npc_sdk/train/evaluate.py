"""The test phase of section V: a frozen policy, obstacles placed at random, seeds disjoint from training.

Reports the success rate with its 95 % Wilson interval, the mean episode length, the path walked, SPL
(Anderson et al. 2018, with the walkable graph's shortest paths), a Fig. 10-style moving-average curve,
and optionally Fig. 11-style pictures of the first episodes.

Two agents play the same episodes: a trained policy (``agent="policy"``), or the classic baseline
(``agent="astar"``: A* on the walkable graph and a path follower, through the same six commands,
controller and animations; :mod:`npc_sdk.sim_reference.astar_agent`).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write_text
from npc_sdk.sim_reference.astar_agent import AStarAgent
from npc_sdk.train.config import TrainConfig, config_from_dict
from npc_sdk.train.envs import make_env
from npc_sdk.train.trainer import build_model, load_checkpoint

__all__ = ["AGENTS", "EVAL_SEED_BASE", "EvalReport", "evaluate", "wilson_interval"]

AGENTS = ("policy", "astar")

EVAL_SEED_BASE = 2**40
"""Test-phase episode seeds start here; training seeds are 32-bit, so the two never meet."""


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass
class EvalReport:
    checkpoint: str
    """The policy's checkpoint ("" for the A* baseline)."""
    agent: str
    preset: str
    difficulty: str
    episodes: int
    seed: int
    obstacles: int
    greedy: bool
    success_rate: float
    success_ci95: tuple[float, float]
    mean_length: float
    spl: float
    mean_path_length: float
    """Metres walked per episode, mean over all episodes."""
    mean_shortest_path: float
    """Metres of the graph's shortest path per episode (ℓ of SPL), mean over all episodes."""
    successes: list[int]
    lengths: list[int]
    final_distances: list[float]
    """Metres from the goal when each episode ended."""
    path_lengths: list[float]
    """Metres walked in each episode (p of SPL)."""
    shortest_paths: list[float]
    """Metres of each episode's shortest path (ℓ of SPL)."""
    output_dir: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def evaluate(
    source: str | Path | None = None,
    *,
    agent: str = "policy",
    scene: str | None = None,
    episodes: int = 100,
    seed: int = 0,
    difficulty: str = "hard",
    obstacles: int = 8,
    greedy: bool = False,
    render: int = 0,
    out: str | Path | None = None,
    progress: bool = True,
) -> EvalReport:
    """Run the test phase of the checkpoint (or run directory) ``source``, or of the A* baseline.

    ``scene`` overrides the scene the policy trained on (the A* baseline's default is the city).
    """
    if agent not in AGENTS:
        raise NpcSdkError(f"agent {agent!r}: expected one of {', '.join(AGENTS)}")
    if agent == "policy":
        if source is None:
            raise NpcSdkError("evaluating a policy needs a run directory or checkpoint")
        ckpt = load_checkpoint(source)
        config = config_from_dict(ckpt["config"], file=ckpt["path"])
        model = build_model(ckpt).eval()
        checkpoint, label = str(ckpt["path"]), config.preset
        default_out = Path(ckpt["path"]).parent.parent
    else:
        config, model, checkpoint, label = TrainConfig(), None, "", "astar"
        default_out = Path("runs") / "astar"
    if scene is not None:
        config.env.scene = scene
    torch.set_num_threads(1)
    env = make_env(config, random_obstacles=obstacles)
    follower = AStarAgent(env) if agent == "astar" else None
    out_dir = Path(out) if out else default_out / f"eval-{difficulty}-seed{seed}"
    out_dir.mkdir(parents=True, exist_ok=True)
    successes, lengths, distances, walked, shortest_paths, spl_terms, records = [], [], [], [], [], [], []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, unit="ep", desc=f"eval {label} {difficulty}", dynamic_ncols=True)
    for i in range(episodes):
        ep_seed = EVAL_SEED_BASE + seed * 1_000_003 + i
        gen = torch.Generator().manual_seed(ep_seed)
        obs, info = env.reset(seed=ep_seed, options={"difficulty": difficulty})
        if follower is not None:
            follower.reset()
        state = model.initial_state(1) if model is not None else None
        done = False
        while not done:
            if follower is not None:
                action = follower.act()
            else:
                with torch.no_grad():
                    logits, _, state = model(
                        torch.from_numpy(obs["visual"])[None], torch.from_numpy(obs["linear"])[None], state
                    )
                if greedy:
                    action = int(logits.argmax(-1))
                else:
                    action = int(torch.multinomial(F.softmax(logits, -1)[0], 1, generator=gen))
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        s = int(info["success"])
        successes.append(s)
        lengths.append(int(info["decisions"]))
        distances.append(round(float(info["distance"]), 6))
        walked.append(round(float(info["path_length"]), 6))
        shortest = float(info["shortest_path"])
        shortest_paths.append(shortest)
        spl_terms.append(
            s * shortest / max(float(info["path_length"]), shortest) if shortest > 0 else float(s)
        )
        if i < render:
            from npc_sdk.sim_reference.episodes import overlay

            task = env.task
            assert task is not None
            records.append(
                overlay({"points": env.trajectory, "goal": task.goal, "obstacles": list(task.obstacles)})
            )
        if bar is not None:
            bar.update(1)
            bar.set_postfix(success=f"{np.mean(successes):.2f}", refresh=False)
    if bar is not None:
        bar.close()
    n_succ = int(sum(successes))
    report = EvalReport(
        checkpoint=checkpoint,
        agent=agent,
        preset=label,
        difficulty=difficulty,
        episodes=episodes,
        seed=seed,
        obstacles=obstacles,
        greedy=greedy,
        success_rate=n_succ / episodes,
        success_ci95=wilson_interval(n_succ, episodes),
        mean_length=float(np.mean(lengths)),
        spl=float(np.mean(spl_terms)),
        mean_path_length=float(np.mean(walked)),
        mean_shortest_path=float(np.mean(shortest_paths)),
        successes=successes,
        lengths=lengths,
        final_distances=distances,
        path_lengths=walked,
        shortest_paths=[round(x, 6) for x in shortest_paths],
        output_dir=str(out_dir),
    )
    atomic_write_text(out_dir / "eval.json", json.dumps(report.to_dict(), indent=2) + "\n")
    from npc_sdk.plotting import plot_success_curves

    plot_success_curves(
        {f"{label} ({difficulty}, test phase)": successes},
        out_dir / "test_success.png",
        title=f"Test-phase success, moving average (Fig. 10 style): {report.success_rate:.2f} "
        f"[{report.success_ci95[0]:.2f}, {report.success_ci95[1]:.2f}]",
    )
    if records:
        from npc_sdk.sim_reference.render import fit_view, render_scene

        for k, rec in enumerate(records):
            render_scene(
                env.scene,
                env.world.heightfield,
                out_dir / f"episode_{k:03d}.png",
                trajectories=[rec],
                title=f"{label}, {difficulty} test episode {k}: "
                f"{'success' if successes[k] else 'failure'} in {lengths[k]} decisions",
                view=fit_view([rec]),
            )
    return report
