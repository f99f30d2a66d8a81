"""Play an exported policy in a Python game loop: the reference sim stands in for the engine.

The "engine" here owns what a game engine owns: a pymunk body per NPC (collisions), the support height
under each one, and a ray caster for the 30 x 30 view. The npc-sdk runtime (``NpcGroup``, numpy +
onnxruntime only) decides every 0.1 s for all NPCs in one batched call and drives each NPC's
controller every frame. Writes a Fig. 11-style picture of the trajectories.

    .venv/bin/python examples/play_in_python_loop.py POLICY.onnx [--scene city] [--npcs 4] [-o play.png]
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def play(
    policy_path: str,
    scene: str = "city",
    npcs: int = 4,
    seconds: float = 40.0,
    seed: int = 0,
    difficulty: str = "easy",
    fps: int = 60,
) -> list[dict]:
    from npc_sdk.runtime.contract import GOAL_HEIGHT, GOAL_RADIUS
    from npc_sdk.runtime.group import NpcGroup
    from npc_sdk.runtime.policy import OnnxPolicy
    from npc_sdk.sim_reference.body import AgentBody
    from npc_sdk.sim_reference.navgraph import WalkGraph
    from npc_sdk.sim_reference.raycast import RaySensor
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.tasks import TaskSampler
    from npc_sdk.sim_reference.world import World

    world = World.from_scene(load_scene(scene))
    sampler = TaskSampler(WalkGraph.from_world(world))
    rng = np.random.default_rng(seed)
    group = NpcGroup(OnnxPolicy(policy_path), greedy=False, seed=seed)
    sensor = RaySensor(world.heightfield)
    npc = {}
    for _ in range(npcs):
        task = sampler.sample(rng, difficulty)
        body = AgentBody(world, group.params)
        body.reset(*task.spawn, task.yaw)
        i = group.add(task.spawn, task.yaw, task.goal)
        npc[i] = {
            "task": task,
            "body": body,
            "pose": (*task.spawn, task.yaw),
            "resolved": None,
            "touched": False,
            "points": [(*task.spawn, -1, True)],
            "done": False,
        }
    dt = 1.0 / fps
    for _ in range(round(seconds * fps)):
        due = group.decision_due()
        sensors = {}
        for i, n in npc.items():
            x, y, z, yaw = n["pose"]
            s = {
                "position": (x, y, z),
                "touch_wall": n["touched"],
                "support_height": world.support_height(x, y, z, group.params.step_height),
            }
            if n["resolved"] is not None:
                s["velocity"] = n["resolved"]
            if due:
                s["visual"] = sensor.cast(
                    (x, y, z + group.params.eye_height), yaw, (*n["task"].goal, GOAL_RADIUS, GOAL_HEIGHT)
                ).copy()
            sensors[i] = s
        out = group.update(dt, sensors)
        for i, n in list(npc.items()):
            c = out[i].controller
            n["body"].touched_wall = False
            x, y, n["resolved"] = n["body"].physics_step(c.vx, c.vy, dt, c.z)  # the engine's physics
            n["touched"] = n["body"].touched_wall
            n["pose"] = (x, y, c.z, c.yaw)
            if out[i].decided:
                n["points"].append((x, y, c.z, out[i].command, c.grounded))
            if out[i].reached_goal and not n["done"]:
                n["done"] = True
                n["points"].append((x, y, c.z, out[i].command, c.grounded))
                n["reached_after"] = sum(1 for p in n["points"] if p[3] >= 0)
        if all(n["done"] for n in npc.values()):
            break
    return [
        {
            "points": n["points"],
            "goal": n["task"].goal,
            "obstacles": [],
            "success": n["done"],
            "decisions": n.get("reached_after"),
            "start": n["task"].spawn,
        }
        for n in npc.values()
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policy", help="an exported policy (npc-sdk export)")
    ap.add_argument("--scene", default="city")
    ap.add_argument("--npcs", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--difficulty", choices=("easy", "hard"), default="easy")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-o", "--output", default="play.png")
    args = ap.parse_args(argv)
    from npc_sdk.sim_reference.render import fit_view, render_scene
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.world import World

    results = play(args.policy, args.scene, args.npcs, args.seconds, args.seed, args.difficulty)
    scene = load_scene(args.scene)
    done = sum(r["success"] for r in results)
    render_scene(
        scene,
        World.from_scene(scene).heightfield,
        args.output,
        trajectories=results,
        title=f"{len(results)} NPCs driven by the runtime: {done} reached their goal",
        view=fit_view(results, pad=6.0),
    )
    for k, r in enumerate(results):
        dist = math.dist(r["points"][-1][:3], r["goal"])
        print(
            f"NPC {k}: {'reached its goal' if r['success'] else f'{dist:.1f} m from its goal'} "
            f"after {len(r['points']) - 1} decisions"
        )
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
