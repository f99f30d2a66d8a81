"""Sensing in the native core: the level file the sim writes, memory-mapped by ``npc_level_load``,
gives the images and support heights of the sim's own ray caster and world (``raycast.py``,
``World.support_height``), bit for bit, on the city, the bench levels, a generated jump-stairs level
and a level imported from a glTF mesh."""

from __future__ import annotations

import math

import cffi
import numpy as np
import pytest

from npc_sdk.native import build, cdef
from npc_sdk.runtime import contract
from npc_sdk.runtime.controller import ControllerParams
from npc_sdk.sim_reference.level_file import level_bytes, write_level
from npc_sdk.sim_reference.navgraph import WalkGraph
from npc_sdk.sim_reference.raycast import RaySensor
from npc_sdk.sim_reference.scene import load_scene
from npc_sdk.sim_reference.world import World


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    ffi = cffi.FFI()
    ffi.cdef(cdef())
    return ffi, ffi.dlopen(str(build(tmp_path_factory.mktemp("native"))))


def _load(lib, path):
    ffi, c = lib
    out = ffi.new("npc_level **")
    status = c.npc_level_load(str(path).encode(), out)
    return status, out[0], ffi.string(c.npc_last_error()).decode()


def _poses(world: World, n: int, seed: int):
    """n eyes on walkable nodes (feet + eye height), yaws, goals and boxes near them."""
    graph = WalkGraph.from_world(world, ControllerParams())
    nodes = np.flatnonzero(~np.isnan(graph.heights.reshape(-1)))
    rng = np.random.default_rng(seed)
    eye = ControllerParams().eye_height
    for node in rng.choice(nodes, n):
        x, y, z = graph.position(int(node))
        x, y = x + rng.uniform(-0.2, 0.2), y + rng.uniform(-0.2, 0.2)
        yaw = rng.uniform(-math.pi, math.pi)
        gx, gy = x + 6 * math.cos(yaw + 0.3), y + 6 * math.sin(yaw + 0.3)
        goal = (gx, gy, z, contract.GOAL_RADIUS, contract.GOAL_HEIGHT)
        boxes = []
        for _ in range(int(rng.integers(0, 4))):
            bx, by = x + rng.uniform(-5, 5), y + rng.uniform(-5, 5)
            code = float(
                rng.choice([contract.OBJECT_CODE_BY_NAME["obstacle"], contract.OBJECT_CODE_BY_NAME["wall"]])
            )
            boxes.append(
                (
                    bx,
                    by,
                    z,
                    bx + rng.uniform(0.3, 1.2),
                    by + rng.uniform(0.3, 1.2),
                    z + rng.uniform(0.3, 1.5),
                    code,
                )
            )
        yield (x, y, z + eye), yaw, goal, np.array(boxes, float).reshape(-1, 7)


@pytest.mark.parametrize(
    ("name", "poses"),
    [("city", 150), ("bench/levels/office.json", 120), ("bench/levels/keep.json", 120), ("jumpstairs:1", 80),
     ("examples/levels/artist_house.json", 120)],
)  # fmt: skip
def test_native_images_and_support_heights_equal_the_sims(lib, tmp_path, name, poses):
    ffi, c = lib
    world = World.from_scene(load_scene(name), cache=False)
    path = write_level(world, tmp_path / "level.npclevel")
    status, level, error = _load(lib, path)
    assert status == c.NPC_OK, error
    try:
        sensor = RaySensor(world.heightfield)
        out = np.zeros(contract.IMAGE_SIZE**2, np.uint8)
        pixels = 0
        for eye, yaw, goal, boxes in _poses(world, poses, seed=len(name)):
            want = sensor.cast(eye, yaw, goal, boxes if len(boxes) else None).copy()
            n = len(boxes)
            bp = ffi.cast("double *", ffi.from_buffer(boxes)) if n else ffi.NULL
            status = c.npc_level_image(
                level, eye, yaw, goal, n, bp, ffi.cast("uint8_t *", ffi.from_buffer(out))
            )
            assert status == c.NPC_OK
            np.testing.assert_array_equal(out.reshape(want.shape), want)
            pixels += out.size
            obstacles = tuple(_obstacles(boxes))
            height = ffi.new("double *")
            step = ControllerParams().step_height
            for dz in (-0.5, 0.0, 0.4):
                x, y, z = eye[0], eye[1], eye[2] - ControllerParams().eye_height + dz
                assert c.npc_level_support_height(level, x, y, z, step, n, bp, height) == c.NPC_OK
                assert height[0] == world.support_height(x, y, z, step, obstacles)
        assert pixels == poses * 900
    finally:
        c.npc_level_destroy(level)


def _obstacles(boxes):
    from npc_sdk.sim_reference.world import Obstacle

    for b in boxes:
        yield Obstacle(b[0], b[1], b[3], b[4], b[2], b[5], int(b[6]))


def test_support_heights_on_ramps_and_stairs_read_their_true_surface(lib, tmp_path):
    """Points spread over the playground's ramps and stairs (and across cells' edges), every one the
    world's value: the inclines' tables in the file are what the support height reads."""
    ffi, c = lib
    world = World.from_scene(load_scene("playground"), cache=False)
    path = write_level(world, tmp_path / "p.npclevel")
    status, level, error = _load(lib, path)
    assert status == c.NPC_OK, error
    rng = np.random.default_rng(3)
    height = ffi.new("double *")
    try:
        for _ in range(4000):
            x, y, z = rng.uniform(0, 40), rng.uniform(0, 40), rng.uniform(0, 6)
            assert c.npc_level_support_height(level, x, y, z, 0.3, 0, ffi.NULL, height) == c.NPC_OK
            assert height[0] == world.support_height(x, y, z, 0.3)
    finally:
        c.npc_level_destroy(level)


def test_a_broken_level_file_is_refused_with_its_field_named(lib, tmp_path):
    ffi, c = lib
    data = bytearray(level_bytes(World.from_scene(load_scene("playground"), cache=False)))
    status, _, error = _load(lib, tmp_path / "missing.npclevel")
    assert status == c.NPC_ERR_IO and "missing.npclevel: cannot be opened" in error
    bad = tmp_path / "bad.npclevel"
    bad.write_bytes(b"NOTALEVEL" + bytes(200))
    status, _, error = _load(lib, bad)
    assert status == c.NPC_ERR_RANGE and "is not a level file" in error
    bad.write_bytes(bytes(data[:100]))
    status, _, error = _load(lib, bad)
    assert status == c.NPC_ERR_RANGE and "shorter than a level file's header" in error
    bad.write_bytes(bytes(data[:400]))  # the header, then less than the arrays it lists
    status, _, error = _load(lib, bad)
    assert (
        status == c.NPC_ERR_RANGE and "array count at offset 160 (6400 bytes) lies outside the file" in error
    )
    broken = bytearray(data)
    broken[8:12] = (2).to_bytes(4, "little")
    bad.write_bytes(bytes(broken))
    status, _, error = _load(lib, bad)
    assert status == c.NPC_ERR_RANGE and "version is 2, expected 1" in error
    good = tmp_path / "good.npclevel"
    good.write_bytes(bytes(data))
    status, level, error = _load(lib, good)
    assert status == c.NPC_OK, error
    out = ffi.new("uint8_t[900]")
    assert c.npc_level_image(level, [1.0, math.nan, 1.0], 0.0, ffi.NULL, 0, ffi.NULL, out) == c.NPC_ERR_RANGE
    assert "not finite" in ffi.string(c.npc_last_error()).decode()
    assert c.npc_level_image(level, [1.0, 1.0, 1.0], 0.0, ffi.NULL, -1, ffi.NULL, out) == c.NPC_ERR_ARGUMENT
    assert c.npc_level_destroy(level) == c.NPC_OK


def test_the_python_group_senses_through_the_native_core(tmp_path, monkeypatch, add_twins):
    """NpcGroup.sense_in(NativeLevel): the Python host passes positions only; three NPCs among a
    bench level's props decide as a group fed the sim's own sensors (props and each other's bodies)."""
    from npc_sdk.policies import policy_path
    from npc_sdk.runtime import NpcGroup, OnnxPolicy
    from npc_sdk.runtime.native_level import NativeLevel
    from npc_sdk.sim_reference.env import NavEnv
    from npc_sdk.sim_reference.world import Obstacle

    monkeypatch.setenv("NPC_SDK_CACHE", str(tmp_path / "cache"))  # the library is built from the sources
    env = NavEnv("bench/levels/office.json", route=True, route_props=3)
    tasks = []
    for k in range(3):
        env.reset(seed=21 + k, options={"difficulty": "hard"})
        tasks.append(env.task)
    props = tuple(o for t in tasks for o in t.obstacles)
    rows = np.array([o.row for o in props], np.float64).reshape(-1, 7)
    policy = OnnxPolicy(policy_path())
    py, native = NpcGroup(policy, greedy=True, seed=2), NpcGroup(policy, greedy=True, seed=2)
    level = NativeLevel(write_level(env.world, tmp_path / "office.npclevel"))
    native.sense_in(level, rows)
    sensor = RaySensor(env.world.heightfield)
    bodies, state = add_twins(py, native, tasks, env.world, props)
    p = py.params
    moved = 0.0
    for _ in range(300):
        deciding = set(py.deciding())
        full, bare = {}, {}
        for i, t in zip(bodies, tasks, strict=True):
            x, y, z, yaw, touched = state[i]
            full[i] = {"position": (x, y, z), "touch_wall": touched,
                       "support_height": env.world.support_height(x, y, z, p.step_height, props)}  # fmt: skip
            bare[i] = {"position": (x, y, z), "touch_wall": touched}
            if i in deciding:
                r, code = p.body_radius, contract.OBJECT_CODE_BY_NAME["obstacle"]
                others = [Obstacle(ox - r, oy - r, ox + r, oy + r, oz, oz + p.body_height, code)
                          for j, (ox, oy, oz, _, _) in state.items() if j != i]  # fmt: skip
                boxes = np.array([o.row for o in (*props, *others)], np.float64)
                eye = (x, y, z + p.eye_height)
                full[i]["visual"] = sensor.cast(
                    eye, yaw, (*t.goal, contract.GOAL_RADIUS, contract.GOAL_HEIGHT), boxes
                ).copy()
        want, got = py.update(1 / 60, full), native.update(1 / 60, bare)
        for i, o in want.items():
            g = got[i]
            assert (g.command, g.decided) == (o.command, o.decided)
            assert (g.controller.x, g.controller.y, g.controller.z) == (
                o.controller.x,
                o.controller.y,
                o.controller.z,
            )
            bodies[i].touched_wall = False
            x, y, _ = bodies[i].physics_step(o.controller.vx, o.controller.vy, 1 / 60, o.controller.z)
            moved += math.dist((x, y), state[i][:2])
            state[i] = (x, y, o.controller.z, o.controller.yaw, bodies[i].touched_wall)
    assert moved > 10.0  # they walked
    level.close()
    with pytest.raises(Exception, match="closed"):
        level.image((1, 1, 1), 0.0)


def test_typed_sensors_are_read_as_they_are_and_sensed_when_left_out(tmp_path, monkeypatch):
    """NpcSensors is the primary form: read field by field; a group sensing in a level fills in the
    support height and image an NpcSensors leaves out, and a group that does not says what is missing."""
    from npc_sdk.errors import InputError
    from npc_sdk.policies import policy_path
    from npc_sdk.runtime import NpcGroup, NpcSensors, OnnxPolicy
    from npc_sdk.runtime.native_level import NativeLevel

    monkeypatch.setenv("NPC_SDK_CACHE", str(tmp_path / "cache"))
    world = World.from_scene(load_scene("playground"), cache=False)
    policy = OnnxPolicy(policy_path())
    typed, plain = NpcGroup(policy, greedy=True), NpcGroup(policy, greedy=True)
    level = NativeLevel(write_level(world, tmp_path / "p.npclevel"))
    typed.sense_in(level)
    plain.sense_in(level)
    a = typed.add((5.0, 5.0, 0.0), 0.0, (12.0, 5.0, 0.0))
    b = plain.add((5.0, 5.0, 0.0), 0.0, (12.0, 5.0, 0.0))
    feet = (5.0, 5.0, 0.0)
    for _ in range(30):
        ot = typed.update(1 / 60, {a: NpcSensors(feet)})[a]
        op = plain.update(1 / 60, {b: {"position": feet}})[b]
        assert (ot.command, ot.controller.x, ot.controller.yaw) == (
            op.command,
            op.controller.x,
            op.controller.yaw,
        )
        feet = (ot.controller.x, ot.controller.y, ot.controller.z)
    host = NpcGroup(policy, greedy=True)
    c = host.add((5.0, 5.0, 0.0), 0.0, (12.0, 5.0, 0.0))
    with pytest.raises(InputError, match=f"NPC {c} support_height is None"):
        host.update(1 / 60, {c: NpcSensors((5.0, 5.0, 0.0))})
