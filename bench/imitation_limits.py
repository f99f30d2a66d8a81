"""What holds a trained network back on hard tasks: randomness, time, and what A* says where it fails.

A diagnostic for the training benchmark (docs/benchmarks.md, "What we learned about training", item
9). For one checkpoint it plays ``--episodes`` hard tasks of its run's scene without obstacles (seeds
70,000+), sampling:

- ``temperatures``: success at each sampling temperature (logits divided by T) at the run's limits;
- ``limit``: one pass at temperature 1 without the time limit (``time_limit_factor`` 0, ``--max``
  decisions), and the success had the episode stopped at each limit;
- ``failures``: at temperature 1 and the run's limits, A* labels every decision (its command from where
  the character stands); over the last 100 decisions of each failed episode it counts A*'s commands,
  what the network chose instead, and the probability the network gave A*'s command. It also records
  where each failure ended;
- ``anatomy`` (the same pass): success by the goal's object code; each failure's kind by the highest
  point the character reached (``never_climbed``: below 0.2 m; ``reached_goal_level``: within 0.1 m
  of the goal's height or above; else ``partial``); and how often the start of A*'s climb (the first
  point of its path above 0.1 m) lay within the 90-degree view (occlusion ignored) while the
  character stood on the ground, for the successes and the failures.

One core. Writes bench/results/imitation_limits.json.

    .venv/bin/python bench/imitation_limits.py RUN/checkpoints/pretrained.pt [--episodes 40] [--max 2000]
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np


def _pass(net, env, episodes: int, seed: int, temperature: float, teacher=None):
    """One pass over the tasks: per task the decision it succeeded at (None: failed) and, with a
    teacher, the (label, chosen, p(label)) of every grounded decision."""
    import torch

    from npc_sdk.runtime.contract import OBJECT_CODES

    gen = torch.Generator().manual_seed(1)
    outcomes, traces, ends = [], [], []
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k, options={"difficulty": "hard"})
        if teacher is not None:
            teacher.reset()
        done, t, trace = False, 0, []
        top, in_view = 0.0, []
        while not done:
            c = env.body.controller
            top = max(top, c.z)
            with torch.no_grad():
                logits, _, _ = net(
                    torch.from_numpy(obs["visual"])[None], torch.from_numpy(obs["linear"])[None]
                )
            probs = torch.softmax(logits[0] / temperature, -1)
            command = int(torch.multinomial(probs, 1, generator=gen))
            if teacher is not None:
                label = teacher.label()
                if label is not None:
                    trace.append((label, command, float(torch.softmax(logits[0], -1)[label])))
                    if c.z < 0.1 and (up := np.flatnonzero(teacher.path[:, 2] > 0.1)).size:
                        px, py = teacher.path[up[0], :2]
                        bearing = math.atan2(py - c.y, px - c.x) - c.yaw
                        in_view.append(abs(math.remainder(bearing, math.tau)) <= math.pi / 4)
            obs, _, terminated, truncated, info = env.step(command)
            done, t = terminated or truncated, t + 1
        outcomes.append(t if info["success"] else None)
        traces.append(trace)
        c = env.body.controller
        graph = env.walk_graph
        level, ix, iy = graph.unravel(graph.node_at(*env.task.goal))
        ends.append(
            {
                "x": round(c.x, 1),
                "y": round(c.y, 1),
                "z": round(c.z, 2),
                "distance": round(info["distance"], 1),
                "goal_code": OBJECT_CODES[int(graph.codes[level, iy, ix])].name,
                "goal_z": round(env.task.goal[2], 2),
                "highest_z": round(max(top, c.z), 2),
                "climb_start_in_view": round(float(np.mean(in_view)), 3) if in_view else None,
            }
        )
    return outcomes, traces, ends


def _analyse(outcomes, traces, ends, result: dict) -> None:
    """The failures (A*'s labels and the commands chosen over the last 100 decisions) and the
    anatomy of the pass (success by goal code, how the failures ended) into ``result``."""
    from npc_sdk.runtime.contract import COMMANDS

    labels, pairs, p_label = Counter(), Counter(), {}
    for o, trace in zip(outcomes, traces, strict=True):
        if o is None:
            for label, chosen, p in trace[-100:]:
                labels[COMMANDS[label].name] += 1
                pairs[f"{COMMANDS[label].name} -> {COMMANDS[chosen].name}"] += 1
                p_label.setdefault(COMMANDS[label].name, []).append(p)
    result["failures"] = {
        "success": sum(o is not None for o in outcomes) / len(outcomes),
        "failed": sum(o is None for o in outcomes),
        "astar_labels_last_100": dict(labels),
        "label_to_chosen": dict(pairs.most_common()),
        "mean_p_of_label": {k: round(float(np.mean(v)), 3) for k, v in p_label.items()},
        "ends": [e for o, e in zip(outcomes, ends, strict=True) if o is None],
    }
    by_goal: dict[str, list[int]] = {}
    kinds: Counter = Counter()
    views: dict[str, list[float]] = {"success": [], "failure": []}
    for o, e in zip(outcomes, ends, strict=True):
        tally = by_goal.setdefault(e["goal_code"], [0, 0])
        tally[0] += o is not None
        tally[1] += 1
        if e["climb_start_in_view"] is not None:
            views["success" if o is not None else "failure"].append(e["climb_start_in_view"])
        if o is None:
            top = e["highest_z"]
            level = e["goal_z"] - 0.1
            kinds["never_climbed" if top < 0.2 else "reached_goal_level" if top >= level else "partial"] += 1
    result["anatomy"] = {
        "success_by_goal_code": {k: {"success": v[0], "tasks": v[1]} for k, v in sorted(by_goal.items())},
        "failure_kinds": dict(kinds),
        "climb_start_in_view_mean": {k: round(float(np.mean(v)), 3) if v else None for k, v in views.items()},
        "tasks": [dict(e, success=o is not None) for o, e in zip(outcomes, ends, strict=True)],
    }


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint", help="a checkpoint file or run directory")
    ap.add_argument("--episodes", type=int, default=40, help="hard tasks per measurement")
    ap.add_argument("--temperatures", default="1.0,0.5,0.3", help="comma-separated sampling temperatures")
    ap.add_argument("--max", type=int, default=2000, help="decisions of the pass without a time limit")
    ap.add_argument("--seed", type=int, default=70_000, help="first task seed")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "imitation_limits.json"))
    args = ap.parse_args()

    import torch

    from npc_sdk.io import atomic_write_text
    from npc_sdk.train.checkpoint import build_model, load_checkpoint
    from npc_sdk.train.config import config_from_dict
    from npc_sdk.train.envs import make_env
    from npc_sdk.train.imitation import make_teacher

    torch.set_num_threads(1)
    ckpt = load_checkpoint(args.checkpoint)
    net = build_model(ckpt)
    net.eval()
    config_dict = ckpt["config"]

    def env_with(**changes):
        d = copy.deepcopy(config_dict)
        d["env"].update(changes)
        return make_env(config_from_dict(d))

    def run(env, temperature: float, teacher=None):
        return _pass(net, env, args.episodes, args.seed, temperature, teacher)

    def rate(outcomes) -> float:
        return sum(o is not None for o in outcomes) / len(outcomes)

    result: dict = {"machine": machine(cores_used=1), "args": vars(args), "checkpoint": ckpt["path"]}
    env = env_with()
    result["temperatures"] = {}
    for temp in (float(x) for x in args.temperatures.split(",")):
        result["temperatures"][str(temp)] = rate(run(env, temp)[0])
        print(f"temperature {temp}: success {result['temperatures'][str(temp)]:.3f}", flush=True)

    unlimited, _, _ = run(env_with(time_limit_factor=0.0, max_decisions=args.max), 1.0)
    limits = [m for m in (250, 300, 400, 500, 750, 1000, 1500, 2000, 3000) if m <= args.max]
    result["limit"] = {
        "success_at": {
            str(m): sum(o is not None and o <= m for o in unlimited) / len(unlimited) for m in limits
        },
        "decisions_to_success": unlimited,
    }
    print("without the time limit:", result["limit"]["success_at"], flush=True)

    outcomes, traces, ends = run(env, 1.0, teacher=make_teacher(env, config_from_dict(config_dict).pretrain))
    _analyse(outcomes, traces, ends, result)
    print("anatomy:", json.dumps({k: v for k, v in result["anatomy"].items() if k != "tasks"}), flush=True)
    print("failures:", json.dumps({k: v for k, v in result["failures"].items() if k != "ends"}), flush=True)
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
