"""A host's game loop with the npc-sdk runtime, the reference sim standing in for the engine.

The "engine" owns what a game engine owns: a pymunk body per NPC (collisions with the walls and the
props), the support height under each one, a ray caster for the 30 x 30 view, and a navigation query
for routes (the sim's walk graph, baked without the props, like a NavMesh baked before they were
placed). The npc-sdk runtime (``NpcGroup``, numpy + onnxruntime only) decides every 0.1 s for all NPCs
in one batched call and drives each NPC's controller every frame; when an NPC leaves its route, or is
blocked on it, the loop plans a new one from where it stands (around the places it was blocked at),
as a host answers ``off_route`` and ``blocked``.

``npc-sdk play`` and ``examples/play_in_python_loop.py`` run it; read :func:`play` as the template
of a host loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["play"]


@dataclass
class _Npc:
    """What the host keeps of one NPC: its task, the engine's body, and what it saw and did."""

    task: Any
    body: Any
    boxes: np.ndarray
    pose: tuple[float, float, float, float]
    resolved: tuple[float, float] | None = None
    """The velocity the engine's physics resolved last frame (None before the first)."""
    touched: bool = False
    points: list[tuple] = field(default_factory=list)
    done: bool = False
    seconds: float | None = None
    replans: int = 0
    replanned: list[list] = field(default_factory=list)
    blocked_at: list[tuple[float, float, float]] = field(default_factory=list)

    def record(self, k: int) -> dict:
        """What ``play`` reports of NPC ``k``: its walk, route, props and how it ended."""
        task = self.task
        return {
            "name": f"NPC {k}",
            "points": self.points,
            "goal": task.goal,
            "obstacles": list(task.obstacles),
            "route": None if task.route is None else task.route.waypoints.tolist(),
            "replanned": self.replanned,
            "success": self.done,
            "seconds": self.seconds,
            "distance": math.dist(self.points[-1][:3], task.goal),
            "replans": self.replans,
            "blocked": len(self.blocked_at),
            "start": task.spawn,
        }


def play(
    policy_path: str | None = None,
    scene: str = "city",
    npcs: int = 6,
    seconds: float = 60.0,
    seed: int = 0,
    difficulty: str = "hard",
    props: int = 3,
    fps: int = 60,
    prop_layout: str = "route",
) -> list[dict]:
    """Run ``npcs`` NPCs until each reached its goal or ``seconds`` passed; one record per NPC.
    ``prop_layout`` says where the props stand (``task_params.PROP_LAYOUTS``: e.g. ``choke`` in
    doorways and at stair feet, ``block`` a cluster that shuts the route's way)."""
    from npc_sdk.runtime.contract import GOAL_HEIGHT, GOAL_RADIUS
    from npc_sdk.runtime.group import NpcGroup
    from npc_sdk.runtime.policy import OnnxPolicy
    from npc_sdk.sim_reference.body import AgentBody
    from npc_sdk.sim_reference.navgraph import WalkGraph
    from npc_sdk.sim_reference.raycast import RaySensor
    from npc_sdk.sim_reference.routes import plan_route
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.tasks import TaskSampler
    from npc_sdk.sim_reference.world import World

    world = World.from_scene(load_scene(scene))
    if policy_path is None:
        group = NpcGroup.from_default_policy(greedy=False, seed=seed)
    else:
        group = NpcGroup(OnnxPolicy(policy_path), greedy=False, seed=seed)
    graph = WalkGraph.from_world(world, group.params)
    guided = group.route_guided
    sampler = TaskSampler(graph, routes=guided, props=props if guided else 0, prop_layout=prop_layout)
    rng = np.random.default_rng(seed)
    sensor = RaySensor(world.heightfield)
    npc: dict[int, _Npc] = {}
    for _ in range(npcs):
        task = sampler.sample(rng, difficulty)
        body = AgentBody(world, group.params)
        body.set_obstacles(task.obstacles)
        body.reset(*task.spawn, task.yaw)
        i = group.add(task.spawn, task.yaw, task.goal, route=task.route)
        boxes = np.array([o.row for o in task.obstacles], np.float64).reshape(-1, 7)
        npc[i] = _Npc(
            task=task, body=body, boxes=boxes, pose=(*task.spawn, task.yaw), points=[(*task.spawn, -1, True)]
        )
    dt = 1.0 / fps
    for frame in range(round(seconds * fps)):
        due = set(group.deciding())  # rays for the NPCs deciding this frame only
        sensors: dict[int, dict[str, Any]] = {}
        for i, n in npc.items():
            if n.done:
                continue
            x, y, z, yaw = n.pose
            s = {
                "position": (x, y, z),
                "touch_wall": n.touched,
                "support_height": world.support_height(x, y, z, group.params.step_height, n.task.obstacles),
            }
            if n.resolved is not None:
                s["velocity"] = n.resolved
            if i in due:
                gx, gy, gz = n.task.goal
                goal = (gx, gy, gz, GOAL_RADIUS, GOAL_HEIGHT)
                s["visual"] = sensor.cast((x, y, z + group.params.eye_height), yaw, goal, n.boxes).copy()
            sensors[i] = s
        out = group.update(dt, sensors)
        for i, n in list(npc.items()):
            if n.done:
                continue
            o = out[i]
            c = o.controller
            n.body.touched_wall = False
            x, y, n.resolved = n.body.physics_step(c.vx, c.vy, dt, c.z)  # the engine's physics
            n.touched = n.body.touched_wall
            n.pose = (x, y, c.z, c.yaw)
            if o.decided:
                n.points.append((x, y, c.z, o.command, c.grounded))
                if (o.off_route or o.blocked) and c.grounded and not n.done:  # the host plans again
                    if o.blocked and o.blocked_at is not None:  # around where it could not go (Detour: an
                        # area cost there)
                        n.blocked_at.append(o.blocked_at)
                    route = plan_route(graph, (x, y, c.z), n.task.goal, avoid=tuple(n.blocked_at))
                    group.set_route(i, route)
                    n.replans += 1
                    n.replanned.append(route.waypoints.tolist())
            if o.reached_goal:  # arrived: the host takes the NPC out of the group
                n.done = True
                n.points.append((x, y, c.z, o.command, c.grounded))
                n.seconds = (frame + 1) * dt
                group.remove(i)
        if all(n.done for n in npc.values()):
            break
    return [n.record(k) for k, n in enumerate(npc.values())]
