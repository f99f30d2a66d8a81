"""What the base network can do on hard tasks when shown the way: behaviour cloning from the A* baseline.

A diagnostic for the training benchmark (docs/benchmarks.md): if A3C stays far below what the same
network, with the same observation and commands, reaches by imitating A*, the observation suffices and
the learning is what falls short. Collects A* episodes (hard and easy tasks of the city, seeds
10,000+ and 20,000+), fits the base preset's network to A*'s commands (cross-entropy, Adam 3e-4,
batches of 128), then plays 40 hard test tasks (seeds 90,000+, no obstacles), greedily and sampling.
Each DAgger round (Ross et al. 2011) plays 60 more hard tasks with the network, taking A*'s command
with probability 0.3, labels every state with the command A* would send from there (it plans again
from where the character stands), and trains 2 more epochs on all the data. One core.
Writes bench/results/imitation_ceiling.json.

    .venv/bin/python bench/imitation_ceiling.py [--hard 300] [--easy 100] [--epochs 4] [--dagger 2]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hard", type=int, default=300, help="A* episodes on hard tasks")
    ap.add_argument("--easy", type=int, default=100, help="A* episodes on easy tasks")
    ap.add_argument("--epochs", type=int, default=4, help="epochs of the first fit")
    ap.add_argument("--dagger", type=int, default=2, help="DAgger rounds")
    ap.add_argument("--test", type=int, default=40, help="hard test episodes per evaluation")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "imitation_ceiling.json"))
    args = ap.parse_args()

    import torch

    from npc_sdk.io import atomic_write_text
    from npc_sdk.sim_reference.astar_agent import AStarAgent
    from npc_sdk.train.config import load_config
    from npc_sdk.train.envs import make_env, model_spec
    from npc_sdk.train.imitation import Demonstrations, choose
    from npc_sdk.train.imitation import fit as fit_commands
    from npc_sdk.train.models import NavNet

    torch.set_num_threads(1)
    config = load_config(None, "base", {})
    env = make_env(config)
    expert = AStarAgent(env)
    rng = np.random.default_rng(0)
    gen = torch.Generator().manual_seed(0)
    data = Demonstrations()
    store = data.add

    def collect(episodes: int, difficulty: str, seed0: int) -> float:
        wins = 0
        for k in range(episodes):
            obs, info = env.reset(seed=seed0 + k, options={"difficulty": difficulty})
            expert.reset()
            done = False
            while not done:
                command = expert.act()
                store(obs, command)
                obs, _, terminated, truncated, info = env.step(command)
                done = terminated or truncated
            wins += info["success"]
        return wins / max(episodes, 1)

    def play(net, episodes: int, seed0: int, greedy: bool, label: bool = False, beta: float = 0.0):
        wins, lengths = 0, []
        for k in range(episodes):
            obs, info = env.reset(seed=seed0 + k, options={"difficulty": "hard"})
            if label:
                expert.reset()
            done, n = False, 0
            while not done:
                command = choose(net, obs, greedy, gen)
                if label:
                    if env.body.controller.grounded:
                        expert._plan()  # from where the network's character stands
                    e = expert.act()
                    store(obs, e)
                    if rng.random() < beta:
                        command = e
                obs, _, terminated, truncated, info = env.step(command)
                done, n = terminated or truncated, n + 1
            wins += info["success"]
            lengths.append(n)
        return {"success": wins / episodes, "mean_length": float(np.mean(lengths))}

    def fit(net, epochs: int, log: list) -> None:
        for entry in fit_commands(net, data, epochs, rng):
            log.append(entry)
            print(f"  fit: {log[-1]}", flush=True)

    t0 = time.perf_counter()
    expert_hard = collect(args.hard, "hard", 10_000)
    expert_easy = collect(args.easy, "easy", 20_000)
    result: dict = {
        "machine": machine(cores_used=1),
        "args": vars(args),
        "expert": {"hard_success": expert_hard, "easy_success": expert_easy, "samples": len(data),
                   "command_histogram": data.histogram(),
                   "seconds": round(time.perf_counter() - t0, 1)},
        "fits": [],
        "rounds": [],
    }  # fmt: skip
    print("expert:", result["expert"], flush=True)
    torch.manual_seed(0)
    net = NavNet(model_spec(config))
    fit(net, args.epochs, result["fits"])
    for r in range(args.dagger + 1):
        if r:
            labelled = play(net, 60, 30_000 + 1000 * (r - 1), greedy=False, label=True, beta=0.3)
            fit(net, 2, result["fits"])
        else:
            labelled = None
        entry = {"round": r, "labelled_play": labelled, "greedy": play(net, args.test, 90_000, True),
                 "sampled": play(net, args.test, 90_000, False), "samples": len(data)}  # fmt: skip
        result["rounds"].append(entry)
        print(f"round {r}: {entry}", flush=True)
    result["seconds"] = round(time.perf_counter() - t0, 1)
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
