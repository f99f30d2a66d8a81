"""Reference-simulation throughput on the paper-scale city (400 x 400 x 35 m), pinned to one core.

Measures: env decisions per second (all sensors on, single env, steady state and with resets; and
route-guided, the route tracked and its 16 fields built every decision, 3 props on the route), the
time of one 30 x 30 ray-cast image, and the world's memory and build/load time. Writes JSON to
bench/results/sim_throughput.json and prints a summary.

    .venv/bin/python bench/sim_throughput.py [--decisions 20000] [--images 5000]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BUDGET = {"decisions_per_s": 5000, "us_per_image": 50, "world_mb": 64, "world_build_s": 2.0}


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine, write_result

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--decisions", type=int, default=20000)
    ap.add_argument("--images", type=int, default=5000)
    ap.add_argument("--scene", default="city")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "sim_throughput.json"))
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    from npc_sdk.sim_reference.env import NavEnv
    from npc_sdk.sim_reference.raycast import RaySensor
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.world import World, build_heightfield, load_or_build_heightfield

    scene = load_scene(args.scene)
    build_heightfield(scene)  # compile the numba kernels outside the timing
    t = time.perf_counter()
    hf = build_heightfield(scene)
    build_s = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as cache:
        load_or_build_heightfield(scene, cache=Path(cache))
        t = time.perf_counter()
        load_or_build_heightfield(scene, cache=Path(cache))
        load_s = time.perf_counter() - t
    t = time.perf_counter()
    world = World.from_scene(scene, cache=False)
    world_s = time.perf_counter() - t

    rng = np.random.default_rng(0)
    sensor = RaySensor(hf)
    spawns = scene.spawns
    poses = []
    for _ in range(args.images):
        r = spawns[int(rng.integers(len(spawns)))]
        x, y = rng.uniform(r.x0, r.x1), rng.uniform(r.y0, r.y1)
        poses.append(
            (
                (x, y, 1.6),
                rng.uniform(-np.pi, np.pi),
                (x + rng.uniform(-5, 5), y + rng.uniform(-5, 5), 0.0, 0.5, 1.0),
            )
        )
    sensor.cast(*poses[0])
    t = time.perf_counter()
    for eye, yaw, goal in poses:
        sensor.cast(eye, yaw, goal)
    us_image = (time.perf_counter() - t) / len(poses) * 1e6

    env = NavEnv(scene, difficulty="hard", max_decisions=10**9)
    env.reset(seed=0)
    commands = rng.integers(0, 6, size=args.decisions)
    commands[rng.random(args.decisions) < 0.6] = 0  # mostly walking, like a policy heading somewhere
    t = time.perf_counter()
    for c in commands:
        env.step(int(c))
    steady = args.decisions / (time.perf_counter() - t)

    guided = None
    try:
        env = NavEnv(scene, difficulty="hard", max_decisions=10**9, route=True, route_props=3)
    except TypeError:  # a version without routes (A/B runs against older code)
        env = None
    if env is not None:
        env.reset(seed=0)
        t = time.perf_counter()
        for c in commands:
            env.step(int(c))
        guided = args.decisions / (time.perf_counter() - t)

    env = NavEnv(scene, difficulty="easy")
    env.reset(seed=1)
    n = 0
    t = time.perf_counter()
    for c in commands[: args.decisions // 2]:
        _, _, term, trunc, _ = env.step(int(c))
        n += 1
        if term or trunc:
            env.reset()
    with_resets = n / (time.perf_counter() - t)

    result = {
        "scene": scene.name,
        "machine": machine(cores_used=1),
        "env_decisions_per_s": round(steady, 1),
        "env_decisions_per_s_easy_with_resets": round(with_resets, 1),
        "env_decisions_per_s_guided": None if guided is None else round(guided, 1),
        "us_per_image": round(us_image, 2),
        "world_heightfield_mb": round(hf.nbytes / 2**20, 2),
        "world_faces": len(world.faces),
        "world_build_s": round(build_s, 3),
        "world_load_from_cache_s": round(load_s, 4),
        "world_total_from_scene_s": round(world_s, 3),
        "budget": BUDGET,
    }

    return write_result(args.out, result)


if __name__ == "__main__":
    raise SystemExit(main())
