"""Sensing in the native core against the sim's numba ray caster: one core, onnxruntime with one thread.

In the same run, on the 400 m city:

- **the image**: one 30 x 30 image of object codes from random street poses (the goal in view), cast
  by the native core (``npc_level_image`` on the level file, through cffi in ABI mode) and by the
  reference sim's numba caster (``RaySensor.cast``); every image is compared, code for code;
- **the whole NPC per decision** at 1, 128 and 1,000 NPCs, every NPC deciding on the frame (phases 0):
  the native group on its onnxruntime backend bound to the level (``npc_update_sensed``: support
  heights, images, observations, the policy, every controller) against the same group fed by a host
  that casts with the numba caster and reads the world's support heights (``npc_update``), per NPC.

Each figure is the best of many timed repeats (the least disturbed). Writes
bench/results/native_sensing.json.

    .venv/bin/python bench/native_sensing.py
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BUDGET = {"native_image_us": 40.0}


def _best(fn, seconds: float) -> float:
    fn()
    best = float("inf")
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or best == float("inf"):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _street_poses(world, n: int, rng):
    """n eyes on walkable ground cells of the city with a goal 6-20 m ahead, in view."""
    from npc_sdk.runtime import contract
    from npc_sdk.runtime.controller import ControllerParams
    from npc_sdk.sim_reference.navgraph import WalkGraph

    graph = WalkGraph.from_world(world, ControllerParams())
    ground = np.flatnonzero((graph.heights[0] == 0.0).reshape(-1))
    eye = ControllerParams().eye_height
    out = []
    for node in rng.choice(ground, n):
        x, y, z = graph.position(int(node))
        yaw = rng.uniform(-math.pi, math.pi)
        d = rng.uniform(6, 20)
        goal = (x + d * math.cos(yaw), y + d * math.sin(yaw), 0.0, contract.GOAL_RADIUS, contract.GOAL_HEIGHT)
        out.append(((x, y, z + eye), yaw, goal))
    return out


def _images(ffi, lib, level, world, poses, seconds: float) -> dict:
    from npc_sdk.sim_reference.raycast import RaySensor

    sensor = RaySensor(world.heightfield)
    out = np.zeros(900, np.uint8)
    op = ffi.cast("uint8_t *", ffi.from_buffer(out))
    eyes = [ffi.new("double[3]", e) for e, _, _ in poses]
    goals = [ffi.new("double[5]", g) for _, _, g in poses]
    differ = 0
    for (eye, yaw, goal), e, g in zip(poses, eyes, goals, strict=True):
        want = sensor.cast(eye, yaw, goal)
        assert lib.npc_level_image(level, e, yaw, g, 0, ffi.NULL, op) == 0
        differ += int(np.count_nonzero(out.reshape(30, 30) != want))

    def native():
        for (_, yaw, _), e, g in zip(poses, eyes, goals, strict=True):
            lib.npc_level_image(level, e, yaw, g, 0, ffi.NULL, op)

    def numba():
        for eye, yaw, goal in poses:
            sensor.cast(eye, yaw, goal)

    n = len(poses)
    t_native, t_numba = _best(native, seconds) / n, _best(numba, seconds) / n
    row = {
        "poses": n,
        "native_image_us": round(t_native * 1e6, 2),
        "numba_image_us": round(t_numba * 1e6, 2),
        "native_over_numba": round(t_native / t_numba, 3),
        "pixels_differing": differ,
        "pixels": n * 900,
    }
    print(json.dumps(row))
    return row


def _npcs(ffi, lib, model, level, world, poses, n: int, seconds: float) -> dict:
    """One row: the whole NPC per decision with the core sensing, and with the host casting (numba)."""
    from npc_sdk.runtime.controller import ControllerParams
    from npc_sdk.sim_reference.raycast import RaySensor

    p = ControllerParams()
    sensor = RaySensor(world.heightfield)
    groups = []
    for _ in range(2):
        out = ffi.new("npc_group **")
        assert lib.npc_group_create(str(model).encode(), 0, 0, out) == 0, ffi.string(lib.npc_last_error())
        groups.append(ffi.gc(out[0], lib.npc_group_destroy))
    sensed, hosted = groups
    assert lib.npc_group_set_level(sensed, level) == 0
    ids = ffi.new("int32_t[]", n)
    idp = ffi.new("int32_t *")
    starts = [poses[k % len(poses)] for k in range(n)]
    for g in groups:
        for k, (eye, yaw, goal) in enumerate(starts):
            assert lib.npc_add(g, eye[0], eye[1], eye[2] - p.eye_height, yaw, *goal[:3], idp) == 0
            ids[k] = idp[0]
    bodies = ffi.new("npc_body[]", n)
    sensors = ffi.new("npc_sensors[]", n)
    outs = ffi.new("npc_output[]", n)
    images = np.zeros((n, 900), np.uint8)
    image_ptrs = [ffi.cast("uint8_t *", ffi.from_buffer(images[k])) for k in range(n)]
    for k, (eye, _, _) in enumerate(starts):
        bodies[k].x, bodies[k].y = eye[0], eye[1]
        sensors[k].x, sensors[k].y, sensors[k].z = eye[0], eye[1], eye[2] - p.eye_height

    def deciding(g):
        for k in range(n):  # every NPC decides on the next update
            lib.npc_set_phase(g, ids[k], 0.0)

    def core():
        lib.npc_update_sensed(sensed, 1 / 60, n, ids, bodies, outs)

    def host():
        for k, (eye, yaw, goal) in enumerate(starts):
            images[k] = sensor.cast(eye, yaw, goal).reshape(-1)
            feet = eye[2] - p.eye_height
            sensors[k].support_height = world.support_height(eye[0], eye[1], feet, p.step_height)
            sensors[k].visual = image_ptrs[k]
        lib.npc_update(hosted, 1 / 60, n, ids, sensors, outs)

    def timed(fn, g):
        best = float("inf")
        end = time.perf_counter() + seconds
        while time.perf_counter() < end or best == float("inf"):
            g_due = ffi.new("int32_t *")
            lib.npc_decision_due(g, g_due)
            if not g_due[0]:  # the decision clocks: run frames until every NPC is due again
                fn()
                continue
            t = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t)
        return best

    deciding(sensed)
    deciding(hosted)
    t_core, t_host = timed(core, sensed), timed(host, hosted)
    row = {
        "npcs": n,
        "core_sensing_us_per_npc": round(t_core / n * 1e6, 1),
        "host_numba_sensing_us_per_npc": round(t_host / n * 1e6, 1),
        "core_over_host": round(t_core / t_host, 3),
    }
    print(json.dumps(row))
    return row


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="timed seconds per measurement")
    ap.add_argument("--poses", type=int, default=2000, help="street poses for the image timing")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "native_sensing.json"))
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import cffi

    from npc_sdk.io import atomic_write_text
    from npc_sdk.native import build, cdef, onnxruntime_library
    from npc_sdk.policies import policy_path
    from npc_sdk.sim_reference.level_file import write_level
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.world import World

    os.environ["NPC_ONNXRUNTIME"] = str(onnxruntime_library())
    ffi = cffi.FFI()
    ffi.cdef(cdef())
    rng = np.random.default_rng(0)
    world = World.from_scene(load_scene("city"))
    poses = _street_poses(world, args.poses, rng)
    with tempfile.TemporaryDirectory() as tmp:
        lib = ffi.dlopen(str(build(tmp)))
        path = write_level(world, Path(tmp) / "city.npclevel")
        out = ffi.new("npc_level **")
        assert lib.npc_level_load(str(path).encode(), out) == 0
        level = out[0]
        image = _images(ffi, lib, level, world, poses, args.seconds)
        rows = [_npcs(ffi, lib, policy_path(), level, world, poses, n, args.seconds) for n in (1, 128, 1000)]
        lib.npc_level_destroy(level)
    result = {
        "command": ".venv/bin/python bench/native_sensing.py",
        "machine": machine(cores_used=1),
        "budget": BUDGET,
        "image": image,
        "rows": rows,
    }
    atomic_write_text(Path(args.out), json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
