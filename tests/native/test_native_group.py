"""NativeNpcGroup: NpcGroup's API on the native core through ctypes, the same commands and poses as
the Python group for the same sensors, with the host sensing and with the core sensing."""

from __future__ import annotations

import numpy as np
import pytest

from npc_sdk.errors import InputError
from npc_sdk.policies import policy_path
from npc_sdk.runtime import NpcGroup, OnnxPolicy
from npc_sdk.runtime.contract import GOAL_HEIGHT, GOAL_RADIUS
from npc_sdk.runtime.native_group import OUTPUT, NativeNpcGroup
from npc_sdk.runtime.native_level import NativeLevel
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.level_file import write_level
from npc_sdk.sim_reference.raycast import RaySensor


@pytest.fixture
def tasks():
    env = NavEnv("bench/levels/parking.json", route=True, route_props=0)
    out = []
    for k in range(3):
        env.reset(seed=31 + k, options={"difficulty": "hard"})
        out.append(env.task)
    return env, out


@pytest.mark.parametrize("sensed", [False, True], ids=["host-senses", "core-senses"])
def test_the_native_group_answers_as_the_python_group(tasks, tmp_path, monkeypatch, sensed, add_twins):
    monkeypatch.setenv("NPC_SDK_CACHE", str(tmp_path / "cache"))
    env, ts = tasks
    py = NpcGroup(OnnxPolicy(policy_path()), greedy=True, seed=4)
    nat = NativeNpcGroup(policy_path(), greedy=True, seed=4)
    if sensed:
        nat.sense_in(NativeLevel(write_level(env.world, tmp_path / "parking.npclevel")))
    sensor = RaySensor(env.world.heightfield)
    bodies, state = add_twins(py, nat, ts, env.world)
    p, decided = py.params, 0
    r, h = p.body_radius, p.body_height
    for _ in range(240):
        deciding = set(py.deciding())
        assert set(nat.deciding()) == deciding
        sensors = {}
        for i, t in zip(bodies, ts, strict=True):
            x, y, z, yaw, touched = state[i]
            s = {"position": (x, y, z), "touch_wall": touched,
                 "support_height": env.world.support_height(x, y, z, p.step_height)}  # fmt: skip
            if i in deciding:
                others = [(ox - r, oy - r, oz, ox + r, oy + r, oz + h, 7.0)
                          for j, (ox, oy, oz, _, _) in state.items() if j != i] if sensed else []  # fmt: skip
                boxes = np.array(others, np.float64).reshape(-1, 7)
                s["visual"] = sensor.cast((x, y, z + p.eye_height), yaw, (*t.goal, GOAL_RADIUS, GOAL_HEIGHT),
                                          boxes if len(boxes) else None).copy()  # fmt: skip
            sensors[i] = s
        want = py.update(1 / 60, sensors)
        got = nat.update(
            1 / 60, {i: {"position": s["position"]} for i, s in sensors.items()} if sensed else sensors
        )
        for i, o in want.items():
            g, c = got[i], o.controller
            assert (int(g["command"]), bool(g["decided"])) == (o.command, o.decided)
            assert [g["x"], g["y"], g["z"], g["yaw"]] == pytest.approx([c.x, c.y, c.z, c.yaw], abs=1e-9)
            assert (bool(g["off_route"]), float(g["route_progress"])) == pytest.approx(
                (o.off_route, o.route_progress), abs=1e-9
            )
            decided += o.decided
            x, y, _ = bodies[i].physics_step(c.vx, c.vy, 1 / 60, c.z)
            state[i] = (x, y, c.z, c.yaw, bodies[i].touched_wall)
            bodies[i].touched_wall = False
    assert decided >= 3 * 240 // 6 - 3


def test_arrays_in_records_out_and_bad_calls_refused():
    nat = NativeNpcGroup(policy_path(), greedy=True)
    ids = [nat.add((5.0 + k, 5.0, 0.0), 0.0, (20.0, 5.0, 0.0)) for k in range(4)]
    out = nat.update_arrays(1 / 60, np.array([[5.0 + k, 5.0, 0.0] for k in range(4)]), np.zeros(4),
                            images=np.ones((4, 30, 30), np.uint8))  # fmt: skip
    assert out.dtype == OUTPUT and list(out["id"]) == ids and out["decided"].all()
    with pytest.raises(InputError, match="support heights are needed"):
        nat.update_arrays(1 / 60, np.zeros((4, 3)))
    with pytest.raises(InputError, match="sensors lack NPC"):
        nat.update(1 / 60, {})
    nat.remove(ids[0])
    assert nat.ids == ids[1:]
    with pytest.raises(InputError, match="no NPC with id"):
        nat.remove(999)
