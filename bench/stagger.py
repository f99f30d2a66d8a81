"""Staggered decisions: the worst host frame of 128 NPCs, with every NPC deciding on one frame and
with the default phases spread over the decision interval. One core, onnxruntime with one thread.

The NPCs walk the default city (the shipped route-guided policy, each on its route). Every frame of
1/60 s the "host" casts the 30 x 30 image of each NPC that decides this frame (the reference sim's
ray caster, the cost a host's ``intersect_ray`` calls stand for), reads the support heights, and
calls the group's update; the host's physics is the controller's own pose. A frame's cost is all
of that. For the Python runtime (``NpcGroup``) and the native core (``npc_update`` on its
onnxruntime backend, through cffi) it reports the worst frame, the 99th percentile, the mean and
the mean of the frames without a decision, over ``--seconds`` of play after the first frame
(where every new NPC decides whatever its phase). Writes bench/results/stagger.json.

    .venv/bin/python bench/stagger.py [--npcs 128] [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _tasks(n: int):
    from npc_sdk.sim_reference.env import NavEnv

    env = NavEnv("city", route=True)
    tasks = []
    for k in range(n):
        env.reset(seed=10_000 + k, options={"difficulty": "hard"})
        tasks.append(env.task)
    return env, tasks


def _play(frames: int, group, tasks, env, sensor, *, native=None) -> list[float]:
    """Seconds per host frame: rays for the deciding NPCs, support heights, the update."""
    from npc_sdk.runtime.contract import GOAL_HEIGHT, GOAL_RADIUS

    step, eye = group_params(group, native)
    pose = {k: (*t.spawn, t.yaw) for k, t in enumerate(tasks)}
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        due = set(deciding(group, native, len(tasks)))
        sensors = {}
        for k, t in enumerate(tasks):
            x, y, z, yaw = pose[k]
            s = {"position": (x, y, z), "support_height": env.world.support_height(x, y, z, step)}
            if k in due:
                s["visual"] = sensor.cast((x, y, z + eye), yaw, (*t.goal, GOAL_RADIUS, GOAL_HEIGHT)).copy()
            sensors[k] = s
        out = update(group, native, sensors)
        for k in out:
            pose[k] = out[k]
        times.append(time.perf_counter() - t0)
    return times


def group_params(group, native):
    if native is None:
        return group.params.step_height, group.params.eye_height
    return native["step"], native["eye"]


def deciding(group, native, n: int) -> list[int]:
    if native is None:
        return group.deciding()
    lib, flag = native["lib"], native["flag"]
    return [k for k in range(n) if lib.npc_deciding(group, k, flag) == 0 and flag[0]]


def update(group, native, sensors: dict[int, dict]) -> dict[int, tuple[float, float, float, float]]:
    if native is None:
        out = group.update(1 / 60, sensors)
        return {k: (o.controller.x, o.controller.y, o.controller.z, o.controller.yaw) for k, o in out.items()}
    lib, ffi = native["lib"], native["ffi"]
    cs, outs, ids = native["sensors"], native["outs"], native["ids"]
    keep = []
    for k, s in sensors.items():
        cs[k].x, cs[k].y, cs[k].z = s["position"]
        cs[k].support_height = s["support_height"]
        if "visual" in s:
            img = s["visual"]
            keep.append(img)
            cs[k].visual = ffi.from_buffer("uint8_t[]", img)
        else:
            cs[k].visual = ffi.NULL
    rc = lib.npc_update(group, 1 / 60, len(sensors), ids, cs, outs)
    assert rc == 0, ffi.string(lib.npc_last_error()).decode()
    return {k: (outs[k].x, outs[k].y, outs[k].z, outs[k].yaw) for k in range(len(sensors))}


def _summary(times: list[float]) -> dict[str, float]:
    t = np.array(times[1:]) * 1e3  # after the first frame, where every new NPC decides
    return {
        "worst_frame_ms": round(float(t.max()), 2),
        "p99_frame_ms": round(float(np.percentile(t, 99)), 2),
        "mean_frame_ms": round(float(t.mean()), 2),
        "first_frame_ms": round(times[0] * 1e3, 2),
    }


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--npcs", type=int, default=128, help="NPCs in the group")
    ap.add_argument("--seconds", type=float, default=10.0, help="seconds of play (60 frames a second)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "stagger.json"))
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import cffi

    from npc_sdk.io import atomic_write_text
    from npc_sdk.native import build, cdef, onnxruntime_library
    from npc_sdk.policies import policy_path
    from npc_sdk.runtime import NpcGroup, OnnxPolicy
    from npc_sdk.sim_reference.raycast import RaySensor

    frames = int(round(args.seconds * 60))
    env, tasks = _tasks(args.npcs)
    sensor = RaySensor(env.world.heightfield)
    policy = OnnxPolicy(policy_path(), threads=1)
    rows = {}
    for stagger in (False, True):
        py = NpcGroup(policy, greedy=False, seed=0, stagger=stagger)
        for t in tasks:
            py.add(t.spawn, t.yaw, t.goal, route=t.route)
        rows[f"python_{'staggered' if stagger else 'one_frame'}"] = _summary(
            _play(frames, py, tasks, env, sensor)
        )
    os.environ["NPC_ONNXRUNTIME"] = str(onnxruntime_library())
    ffi = cffi.FFI()
    ffi.cdef(cdef())
    with tempfile.TemporaryDirectory() as tmp:
        lib = ffi.dlopen(str(build(tmp)))
        for stagger in (False, True):
            out = ffi.new("npc_group **")
            assert lib.npc_group_create(str(policy_path()).encode(), 0, 0, out) == 0
            group = ffi.gc(out[0], lib.npc_group_destroy)
            idp = ffi.new("int32_t *")
            for k, t in enumerate(tasks):
                assert lib.npc_add(group, *t.spawn, t.yaw, *t.goal, idp) == 0 and idp[0] == k
                w = np.ascontiguousarray(t.route.waypoints, np.float64)
                kinds = np.ascontiguousarray(t.route.kinds, np.int32)
                rc = lib.npc_set_route(group, k, len(w), ffi.from_buffer("double[]", w),
                                       ffi.from_buffer("int32_t[]", kinds))  # fmt: skip
                assert rc == 0
                if not stagger:
                    assert lib.npc_set_phase(group, k, 0.0) == 0
            native = {
                "lib": lib,
                "ffi": ffi,
                "flag": ffi.new("int32_t *"),
                "sensors": ffi.new("npc_sensors[]", len(tasks)),
                "outs": ffi.new("npc_output[]", len(tasks)),
                "ids": ffi.new("int32_t[]", list(range(len(tasks)))),
                "step": policy.contract.json("controller_params")["step_height"],
                "eye": policy.contract.json("controller_params")["eye_height"],
            }
            times = _play(frames, group, tasks, env, sensor, native=native)
            rows[f"native_{'staggered' if stagger else 'one_frame'}"] = _summary(times)
    for core in ("python", "native"):
        one, spread = rows[f"{core}_one_frame"], rows[f"{core}_staggered"]
        rows[f"{core}_worst_frame_ratio"] = round(one["worst_frame_ms"] / spread["worst_frame_ms"], 2)
    result = {
        "machine": machine(cores_used=1),
        "npcs": args.npcs,
        "frames": frames,
        "command": "python bench/stagger.py",
        **rows,
    }
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
