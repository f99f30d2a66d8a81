"""OnnxPolicy and NpcGroup on exported tiny runs, and the runtime's parity with the reference simulation."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from npc_sdk.cli import main
from npc_sdk.errors import ContractError, InputError
from npc_sdk.runtime import contract
from npc_sdk.runtime.group import NpcGroup
from npc_sdk.runtime.policy import OnnxPolicy
from npc_sdk.runtime.sampling import CommandSampler
from npc_sdk.train.checkpoint import build_model, load_checkpoint


def test_policy_batches_and_checks_its_inputs(tiny_exports):
    p = OnnxPolicy(tiny_exports["base"][1])
    out = p.run(np.zeros((5, 4, 30, 30), np.float32), np.zeros((5, 76), np.float32))
    assert out["probs"].shape == (5, 6) and out["command"].dtype == np.int64
    assert np.allclose(out["probs"].sum(1), 1.0, atol=1e-6)
    assert np.array_equal(out["action_vector"], np.array(contract.ACTION_VECTORS, np.float32)[out["command"]])
    with pytest.raises(InputError, match=r"linear: shape \(5, 75\), expected \(5, 76\)"):
        p.run(np.zeros((5, 4, 30, 30), np.float32), np.zeros((5, 75), np.float32))
    with pytest.raises(InputError, match="float32"):
        p.run(np.zeros((1, 4, 30, 30)), np.zeros((1, 76), np.float32))
    bad = np.zeros((1, 76), np.float32)
    bad[0, 3] = np.nan
    with pytest.raises(InputError, match="NaN"):
        p.run(np.zeros((1, 4, 30, 30), np.float32), bad)
    with pytest.raises(InputError, match="visual: shape"):
        p.run(np.zeros((4, 30, 30), np.float32), bad)
    r = OnnxPolicy(tiny_exports["var2"][1])
    o1 = r.run(np.zeros((2, 8, 30, 30), np.float32), np.zeros((2, 152), np.float32))
    assert o1["h_out"].shape == (1, 2, 128)
    with pytest.raises(InputError, match="h_in: shape"):
        r.run(
            np.zeros((2, 8, 30, 30), np.float32),
            np.zeros((2, 152), np.float32),
            (np.zeros((1, 3, 128), np.float32), np.zeros((1, 3, 128), np.float32)),
        )


def test_policy_refuses_another_major_version(tiny_exports, tmp_path):
    model = onnx.load(str(tiny_exports["base"][1]))
    for p in model.metadata_props:
        if p.key == "contract_version":
            p.value = "2.1.0"
    bad = tmp_path / "v2.onnx"
    onnx.save(model, str(bad))
    with pytest.raises(
        ContractError,
        match=r"contract version 2\.1\.0 is incompatible with this runtime's "
        + re.escape(contract.CONTRACT_VERSION),
    ):
        OnnxPolicy(bad)
    del model.metadata_props[:]
    onnx.save(model, str(bad))
    with pytest.raises(ContractError, match="not an npc-sdk policy"):
        OnnxPolicy(bad)
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(ContractError, match="not a loadable ONNX model"):
        OnnxPolicy(tmp_path / "junk.onnx")


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("frame_stack", "3", r"input visual has shape \['N', 4, 30, 30\], but the metadata \(frame_stack 3"),
        ("frame_stack", "four", r"metadata frame_stack is 'four', expected 1\.\.64"),
        ("decision_interval", "0", r"metadata decision_interval is '0', expected seconds in \(0, 10\]"),
        ("decision_interval", "nan", r"metadata decision_interval is 'nan'"),
        ("controller_params", '{"gravity": 1e308}', r"metadata controller_params: \$\.gravity: is 1e\+308"),
        ("anim_graph", '{"format": "x"}', r"metadata anim_graph: \$\.version: is missing"),
        ("anim_graph", "[", r"metadata anim_graph: not valid JSON"),
        ("model", '{"core": "gru"}', r"metadata model is \{'core': 'gru'\}"),
        ("observation", "[]", r"metadata observation is '\[\]', expected an object with an integer"),
        ("model", '{"core": "ff", "core": "lstm"}', r"metadata is not valid JSON \(duplicate key 'core'"),
        ("controller_params", '{"gravity": NaN}', r"metadata controller_params: not valid JSON"),
    ],
)
def test_metadata_that_would_not_run_is_refused_at_load(tiny_exports, tmp_path, key, value, message):
    """Documents that load can run: the frame stack matches the model's input shape, the decision
    interval is a time, and the controller parameters and animation graph in the metadata parse."""
    model = onnx.load(str(tiny_exports["base"][1]))
    for p in model.metadata_props:
        if p.key == key:
            p.value = value
    bad = tmp_path / "bad.onnx"
    onnx.save(model, str(bad))
    with pytest.raises(ContractError, match=message):
        OnnxPolicy(bad)


def test_a_route_guided_policy_carries_its_route_contract(tiny_exports, tmp_path):
    from npc_sdk.runtime.route import Route, RouteParams

    path = tiny_exports["guided"][1]
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    route = json.loads(meta["route"])
    assert route == {**RouteParams().to_dict(), "link_kinds": list(contract.LINK_KINDS)}
    layout = json.loads(meta["observation"])
    assert layout["route"] is True and layout["linear_size"] == contract.linear_size(True, True) == 35
    assert [f["name"] for f in layout["linear_fields"]][-len(contract.ROUTE_FIELDS) :] == [
        f.name for f in contract.ROUTE_FIELDS
    ]
    policy = OnnxPolicy(path)
    assert policy.contract.route == RouteParams() and policy.contract.linear_size == 35
    assert OnnxPolicy(tiny_exports["base"][1]).contract.route is None
    # A host without route tracking refuses it, naming the file and what it lacks.
    with pytest.raises(ContractError, match=r"guided.onnx: a route-guided policy .* no route tracking"):
        OnnxPolicy(path, route_support=False)
    OnnxPolicy(tiny_exports["base"][1], route_support=False)  # the paper's policies need none
    # Bad route metadata is a contract error naming the field.
    model = onnx.load(str(path))
    for p in model.metadata_props:
        if p.key == "route":
            p.value = json.dumps({**route, "lookahead": -2})
    bad = tmp_path / "bad_route.onnx"
    onnx.save(model, str(bad))
    with pytest.raises(ContractError, match=r"bad_route.onnx: metadata route parameter lookahead is -2"):
        OnnxPolicy(bad)
    # The group: routes per NPC, replaced by set_route; a bad route leaves the old one.
    g = NpcGroup(policy)
    a = g.add((1.0, 1.0, 0.0), 0.0, (9.0, 1.0, 0.0))
    assert g.route(a).waypoints.tolist() == [[1.0, 1.0, 0.0], [9.0, 1.0, 0.0]]  # straight by default
    g.set_route(a, [(1, 1, 0), (5, 1, 0), (5, 5, 1)], ["walk", "walk", "jump_up"])
    with pytest.raises(InputError, match="route link kind 2 is 'fly'"):
        g.set_route(a, [(1, 1, 0), (5, 1, 0), (5, 5, 1)], ["walk", "walk", "fly"])
    assert g.route(a).kinds.tolist() == [0, 0, 2]
    out = g.update(1 / 60, _sensors(g, (1.0, 1.0, 0.0)))[a]
    assert out.decided and not out.off_route and out.route_progress == pytest.approx(0.0)
    g.set_route(a, Route([(20, 20, 0), (30, 20, 0)]))
    g.update(0.1, _sensors(g, (1.0, 1.0, 0.0)))
    assert g.update(1 / 60, _sensors(g, (1.0, 1.0, 0.0)))[a].off_route
    # Past the goal horizon, the goal fields look at the route goal 40 m on along the route.
    far = g.add((0.0, 0.0, 0.0), 0.0, (60.0, 30.0, 0.0), route=Route([(0, 0, 0), (0, 30, 0), (60, 30, 0)]))
    out = g.update(0.1, {**_sensors(g, (1.0, 1.0, 0.0)), far: _sensors(g, (0.0, 0.0, 0.0))[far]})[far]
    row = g._npcs[far].row
    frame = g._stack.linear[row, -1]
    d, dist = frame[0:3], frame[3]
    assert d == pytest.approx(np.array([10.0, 30.0, 0.0]) / math.hypot(10.0, 30.0), abs=1e-6)
    assert dist == 1.0  # 31.6 m, capped at DISTANCE_SCALE
    assert (out.off_route, out.route_progress) == (False, pytest.approx(0.0))
    g.remove(far)
    # Held in place on its route (a prop the route does not know): blocked after BLOCKED_SECONDS,
    # at the route's point BLOCKED_AHEAD on; a new route clears it at once.
    g.set_route(a, Route([(1, 1, 0), (12, 1, 0)]))
    outs = [g.update(0.1, _sensors(g, (1.0, 1.0, 0.0)))[a] for _ in range(60)]
    first = [o.blocked for o in outs].index(True)
    assert 38 <= first <= 42 and all(o.blocked for o in outs[first:])
    assert outs[-1].blocked_at == pytest.approx((2.0, 1.0, 0.0)) and not outs[-1].off_route
    with pytest.warns(DeprecationWarning, match="read blocked and blocked_at of the NpcOutput"):
        assert g.route_blocked(a) == (True, pytest.approx((2.0, 1.0, 0.0)))  # the deprecated poll
    g.set_route(a, Route([(1, 1, 0), (1, 12, 0)]))
    with pytest.warns(DeprecationWarning, match="read off_route and route_progress of the NpcOutput"):
        assert g.route_status(a) == (False, pytest.approx(outs[-1].route_progress))
    with pytest.warns(DeprecationWarning):
        assert g.route_blocked(a) == (False, None)  # the new route cleared it
    assert not g.update(0.1, _sensors(g, (1.0, 1.0, 0.0)))[a].blocked
    plain = NpcGroup(OnnxPolicy(tiny_exports["base"][1]))
    b = plain.add((1.0, 1.0, 0.0), 0.0, (9.0, 1.0, 0.0))
    with pytest.raises(ContractError, match="is not route-guided; it takes no route"):
        plain.set_route(b, [(1, 1, 0), (2, 1, 0)])
    assert plain.route(b) is None
    assert not plain.update(0.1, _sensors(plain, (1.0, 1.0, 0.0)))[b].blocked


def _sensors(group, pose, visual=True):
    img = np.ones((30, 30), np.uint8)
    return {
        i: {"position": pose, "support_height": 0.0, "visual": img if visual else None} for i in group.ids
    }


def test_group_decides_once_per_interval_and_keeps_the_command(tiny_exports):
    g = NpcGroup(OnnxPolicy(tiny_exports["base"][1]), greedy=False, seed=1, stagger=False)
    a = g.add((5.0, 5.0, 0.0), 0.0, (8.0, 5.0, 0.0))
    b = g.add((2.0, 2.0, 0.0), 1.0, (2.0, 6.0, 0.0))
    decided = []
    for _frame in range(18):
        out = g.update(1 / 60, _sensors(g, (5.0, 5.0, 0.0), visual=g.decision_due()))
        decided.append(out[a].decided)
        assert out[a].decided == out[b].decided
        assert all(
            math.isfinite(v) for v in (out[a].controller.vx, out[a].controller.z, out[b].controller.yaw)
        )
    assert [i for i, d in enumerate(decided) if d] == [0, 6, 12]
    g2 = NpcGroup(OnnxPolicy(tiny_exports["base"][1]))
    g2.add((5.0, 5.0, 0.0), 0.0, (8.0, 5.0, 0.0))
    frames = [g2.update(1 / 30, _sensors(g2, (5.0, 5.0, 0.0), visual=g2.decision_due())) for _ in range(9)]
    assert [i for i, f in enumerate(frames) if f[0].decided] == [0, 3, 6]
    g.remove(a)
    assert g.ids == [b]
    with pytest.raises(InputError, match="no NPC with id 0"):
        g.reset(a, (0, 0, 0), 0.0, (1, 1, 0))


def test_staggered_npcs_decide_once_per_interval_each_a_share_of_them_per_frame(tiny_exports):
    """By default NPC k decides interval * frac(k * 0.618...) into the interval: after the first
    frame, where every new NPC decides, 12 NPCs at 60 Hz decide 1 to 3 per frame over the 6 frames
    (NPC k decides ceil(6 - 60 * phase) frames after its first decision, then every 6)."""
    from npc_sdk.runtime.group import default_phase

    g = NpcGroup(OnnxPolicy(tiny_exports["base"][1]), greedy=False, seed=1)
    ids = [g.add((5.0, 5.0 + k, 0.0), 0.0, (8.0, 5.0, 0.0)) for k in range(12)]
    assert [round(g.phase(i), 6) for i in ids[:4]] == [0.0, 0.061803, 0.023607, 0.085410]
    assert g.phase(5) == default_phase(5, 0.1)
    frames = []
    for _frame in range(25):
        due = g.deciding()
        # Only the NPCs deciding this frame need an image; the others send none.
        sensors = {
            i: {"position": (5.0, 5.0 + i, 0.0), "support_height": 0.0}
            | ({"visual": np.ones((30, 30), np.uint8)} if i in due else {})
            for i in ids
        }
        out = g.update(1 / 60, sensors)
        assert sorted(i for i in ids if out[i].decided) == due
        frames.append(due)
    assert frames[0] == ids
    assert [len(f) for f in frames[1:7]] == [2, 2, 2, 1, 3, 2]
    assert [len(f) for f in frames[7:13]] == [2, 2, 2, 1, 3, 2]
    for i in ids:  # each one every 6 frames
        seen = [k for k, f in enumerate(frames) if i in f]
        assert seen[0] == 0 and set(np.diff(seen[1:])) == {6}, (i, seen)
    # A deciding NPC without its image is refused, naming it; the group is unchanged.
    due = g.deciding()
    with pytest.raises(InputError, match=f"NPC {due[0]}: this update decides, so sensors need its visual"):
        g.update(1 / 60, {i: {"position": (5.0, 5.0 + i, 0.0), "support_height": 0.0} for i in ids})
    assert g.deciding() == due
    # An explicit phase at add, and a new one later; out of range is refused.
    k = g.add((1.0, 1.0, 0.0), 0.0, (2.0, 1.0, 0.0), phase=0.05)
    assert g.phase(k) == 0.05
    with pytest.raises(InputError, match=r"new NPC phase is 0.1, expected seconds in \[0, 0.1\)"):
        g.add((1.0, 1.0, 0.0), 0.0, (2.0, 1.0, 0.0), phase=0.1)
    with pytest.raises(InputError, match=r"NPC 0 phase is -0.01"):
        g.set_phase(0, -0.01)
    g.set_phase(0, 0.05)
    assert g.phase(0) == 0.05


def test_group_sampling_is_seeded(tiny_exports):
    def commands(seed):
        g = NpcGroup(OnnxPolicy(tiny_exports["base"][1]), greedy=False, seed=seed)
        ids = [g.add((5.0, 5.0, 0.0), k, (8.0, 5.0, 0.0)) for k in range(8)]
        out = g.update(1 / 60, _sensors(g, (5.0, 5.0, 0.0)))
        return [out[i].command for i in ids]

    assert commands(3) == commands(3)
    assert commands(3) != commands(4) or commands(3) != commands(5)


def test_group_rejects_bad_sensors(tiny_exports):
    g = NpcGroup(OnnxPolicy(tiny_exports["base"][1]))
    i = g.add((5.0, 5.0, 0.0), 0.0, (8.0, 5.0, 0.0))
    with pytest.raises(InputError, match="NPC 0 position is \\(nan"):
        g.update(
            1 / 60,
            {i: {"position": (math.nan, 0, 0), "support_height": 0.0, "visual": np.zeros((30, 30), int)}},
        )
    with pytest.raises(InputError, match="sensors need its visual image"):
        g.update(1 / 60, {i: {"position": (5, 5, 0), "support_height": 0.0}})
    with pytest.raises(InputError, match="support_height is inf"):
        g.update(
            1 / 60,
            {i: {"position": (5, 5, 0), "support_height": math.inf, "visual": np.zeros((30, 30), np.uint8)}},
        )
    with pytest.raises(InputError, match="sensors lack NPC 0"):
        g.update(1 / 60, {})
    with pytest.raises(InputError, match="dt is 0"):
        g.update(0, {})


@pytest.mark.parametrize("preset", ["base", "guided"])
def test_runtime_in_the_sim_gives_the_envs_commands_and_trajectory(tiny_exports, preset):
    """The runtime acts in the reference sim as a host engine would (raw sensors every frame) and must
    reproduce, exactly, the env-based greedy evaluation of the same policy on the same task."""
    from npc_sdk.runtime.contract import GOAL_HEIGHT, GOAL_RADIUS
    from npc_sdk.sim_reference.body import AgentBody
    from npc_sdk.sim_reference.env import NavEnv
    from npc_sdk.sim_reference.raycast import RaySensor
    from npc_sdk.sim_reference.tasks import Task

    # Seeded sampling, the same on both sides, so the episode turns, jumps and backs up: the tiny
    # policy is still close to uniform.
    run, path, _ = tiny_exports[preset]
    guided = preset == "guided"
    net = build_model(load_checkpoint(run)).eval()
    sampler = CommandSampler(7)
    task = Task("easy", (3.0, 5.0, 0.0), 0.3, (7.0, 6.0, 0.0), 4.5)
    env = NavEnv("playground", max_decisions=60, time_limit_factor=0, route=guided)
    obs, _ = env.reset(seed=0, options={"task": task})
    env_commands, done = [], False
    while not done:
        with torch.no_grad():
            logits, _, _ = net(torch.from_numpy(obs["visual"])[None], torch.from_numpy(obs["linear"])[None])
        probs = torch.softmax(logits, -1)[0].numpy()
        command = sampler.sample(probs.tolist())
        env_commands.append(command)
        obs, _, terminated, truncated, _ = env.step(command)
        done = terminated or truncated
    env_trajectory = [p[:3] for p in env.trajectory]

    # The same world, driven by the runtime: the host owns physics, support heights, touches, images.
    group = NpcGroup(OnnxPolicy(path), greedy=False, seed=7)
    native = _NativeGroup(path, seed=7)  # the native core, on onnxruntime's C library, beside it
    body = AgentBody(env.world)
    body.reset(*task.spawn, task.yaw)
    sensor = RaySensor(env.world.heightfield)
    npc = group.add(task.spawn, task.yaw, task.goal, route=env.route)
    assert native.add(task.spawn, task.yaw, task.goal, env.route if guided else None) == npc
    assert group.route_guided == guided
    x, y, z = task.spawn
    yaw, resolved, touched = task.yaw, None, False
    rt_commands, rt_trajectory = [], [(x, y, z)]
    for frame in range(60 * 6):
        if group.decision_due() and frame:
            rt_trajectory.append((x, y, z))
        s = {
            "position": (x, y, z),
            "support_height": env.world.support_height(x, y, z, group.params.step_height),
            "touch_wall": touched,
        }
        if resolved is not None:
            s["velocity"] = resolved
        if group.decision_due():
            s["visual"] = sensor.cast(
                (x, y, z + group.params.eye_height), yaw, (*task.goal, GOAL_RADIUS, GOAL_HEIGHT)
            ).copy()
        o = group.update(1 / 60, {npc: s})[npc]
        assert native.update(1 / 60, s) == (o.command, o.controller.x, o.controller.y, o.controller.z)
        if o.decided:
            rt_commands.append(o.command)
        c = o.controller
        body.touched_wall = False
        x, y, resolved = body.physics_step(c.vx, c.vy, 1 / 60, c.z)
        z, yaw, touched = c.z, c.yaw, body.touched_wall
        if o.reached_goal or len(rt_commands) > len(env_commands):
            break
    assert len(env_commands) >= 20 and len(set(env_commands)) >= 3, env_commands  # a varied episode
    assert rt_commands[: len(env_commands)] == env_commands
    n = min(len(env_trajectory), len(rt_trajectory))
    assert n >= len(env_commands)
    for a, b in zip(env_trajectory[:n], rt_trajectory[:n], strict=True):
        assert a == pytest.approx(b, abs=1e-9)


class _NativeGroup:
    """One NPC in a group of the native core (npc_group_create), for the sim test above."""

    def __init__(self, model, seed):
        import os
        import tempfile

        import cffi

        from npc_sdk.native import build, cdef, onnxruntime_library

        os.environ["NPC_ONNXRUNTIME"] = str(onnxruntime_library())
        self.ffi = cffi.FFI()
        self.ffi.cdef(cdef())
        self._tmp = tempfile.TemporaryDirectory()
        self.lib = self.ffi.dlopen(str(build(self._tmp.name)))
        out = self.ffi.new("npc_group **")
        assert self.lib.npc_group_create(str(model).encode(), 0, seed, out) == 0, self._error()
        self.g = self.ffi.gc(out[0], self.lib.npc_group_destroy)
        self.out = self.ffi.new("npc_output *")

    def _error(self):
        return self.ffi.string(self.lib.npc_last_error()).decode()

    def add(self, p, yaw, goal, route):
        idp = self.ffi.new("int32_t *")
        assert self.lib.npc_add(self.g, *p, yaw, *goal, idp) == 0
        if route is not None:
            w = np.ascontiguousarray(route.waypoints, np.float64)
            k = np.ascontiguousarray(route.kinds, np.int32)
            rc = self.lib.npc_set_route(self.g, idp[0], len(w), self.ffi.from_buffer("double[]", w),
                                        self.ffi.from_buffer("int32_t[]", k))  # fmt: skip
            assert rc == 0, self._error()
        self.id = idp[0]
        return idp[0]

    def update(self, dt, s):
        sn = self.ffi.new("npc_sensors *")
        sn.x, sn.y, sn.z = s["position"]
        sn.support_height, sn.touch_wall = s["support_height"], int(s["touch_wall"])
        image = None
        if "visual" in s:
            image = np.ascontiguousarray(s["visual"], np.uint8)
            sn.visual = self.ffi.from_buffer("uint8_t[]", image)
        assert self.lib.npc_update(self.g, dt, 1, self.ffi.new("int32_t *", self.id), sn, self.out) == 0, (
            self._error()
        )
        o = self.out[0]
        return o.command, o.x, o.y, o.z


def test_group_rows_stay_packed_when_npcs_leave(tiny_exports):
    g = NpcGroup(OnnxPolicy(tiny_exports["base"][1]))
    ids = [g.add((2.0 + k, 3.0, 0.0), 0.0, (8.0, 5.0, 0.0)) for k in range(10)]  # grows past 8 rows
    for _ in range(7):
        g.update(
            1 / 60,
            {
                i: {
                    "position": (2.0 + i, 3.0, 0.0),
                    "support_height": 0.0,
                    "visual": np.full((30, 30), i % 9, np.uint8),
                }
                for i in g.ids
            },
        )
    before = {i: g._stack.visual[g._npcs[i].row].copy() for i in ids}
    g.remove(ids[2])
    g.remove(ids[0])
    assert sorted(g._npcs[i].row for i in g.ids) == list(range(8))
    for i in g.ids:  # every NPC kept its own frames
        assert np.array_equal(g._stack.visual[g._npcs[i].row], before[i])


@pytest.mark.parametrize("preset", ["base", "guided"])
def test_play_command_and_example(tiny_exports, tmp_path, preset, capsys):
    import subprocess
    import sys

    from npc_sdk.apps.play import play

    out = tmp_path / "play.png"
    argv = [
        str(tiny_exports[preset][1]),
        "--scene",
        "playground",
        "--npcs",
        "3",
        "--seconds",
        "4",
        "-o",
        str(out),
    ]
    assert main(["play", *argv]) == 0
    text = capsys.readouterr().out
    assert out.read_bytes()[:4] == b"\x89PNG" and "of 3 NPCs reached their goal" in text
    results = play(str(tiny_exports[preset][1]), "playground", npcs=3, seconds=2.0)
    assert len(results) == 3
    for r in results:
        assert len(r["points"]) >= 2  # decided at least once and moved through the engine's physics
        assert all(math.isfinite(v) for p in r["points"] for v in p[:3])
        if preset == "guided":  # each NPC got its route from the start to its goal
            assert r["route"][0] == pytest.approx(list(r["start"])) and r["route"][-1] == pytest.approx(
                list(r["goal"])
            )
        else:
            assert r["route"] is None and r["obstacles"] == []
    if preset == "guided":  # the example is the same command
        example = Path(__file__).resolve().parents[2] / "examples" / "play_in_python_loop.py"
        run = subprocess.run(
            [sys.executable, str(example), *argv[:-1], str(tmp_path / "example.png")],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert run.returncode == 0, run.stderr
        assert (tmp_path / "example.png").exists() and "of 3 NPCs reached their goal" in run.stdout


def test_play_places_the_props_as_its_layout_says(tiny_exports, capsys):
    """--prop-layout reaches the task sampler: the props play stands are the sampler's for that layout
    and seed, and choke props differ from props strewn along the route."""
    from npc_sdk.apps.play import play
    from npc_sdk.sim_reference.navgraph import WalkGraph
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.tasks import TaskSampler
    from npc_sdk.sim_reference.world import World

    path = str(tiny_exports["guided"][1])
    office = str(Path(__file__).resolve().parents[2] / "bench" / "levels" / "office.json")
    runs = {
        lay: play(path, office, npcs=2, seconds=0.1, seed=4, prop_layout=lay) for lay in ["route", "choke"]
    }
    params = NpcGroup(OnnxPolicy(path)).params
    graph = WalkGraph.from_world(World.from_scene(load_scene(office)), params)
    for lay, results in runs.items():
        sampler = TaskSampler(graph, routes=True, props=3, prop_layout=lay)
        rng = np.random.default_rng(4)
        for r in results:
            task = sampler.sample(rng, "hard")
            assert r["obstacles"] == list(task.obstacles) and len(task.obstacles) > 0
    assert [r["obstacles"] for r in runs["route"]] != [r["obstacles"] for r in runs["choke"]]
    with pytest.raises(SystemExit):
        main(["play", path, "--prop-layout", "doorway"])
    assert "invalid choice: 'doorway'" in capsys.readouterr().err


def test_a_refused_call_changes_nothing(tiny_exports):
    """Two groups in lockstep; one of them also gets each failing call. Their outputs stay equal."""
    path = tiny_exports["base"][1]
    a = NpcGroup(OnnxPolicy(path), greedy=False, seed=3, stagger=False)
    b = NpcGroup(OnnxPolicy(path), greedy=False, seed=3, stagger=False)
    for g in (a, b):
        g.add((5.0, 5.0, 0.0), 0.0, (8.0, 5.0, 0.0))
        g.add((2.0, 2.0, 0.0), 1.0, (2.0, 6.0, 0.0))
    rng = np.random.default_rng(0)

    def sensors(g, frame, **bad):
        out = {}
        for i in g.ids:
            img = rng.integers(0, 9, (30, 30)).astype(np.uint8) if g.decision_due() else None
            out[i] = {"position": (5.0 + 0.01 * frame + i, 5.0, 0.0), "support_height": 0.0, "visual": img}
        for i, changes in bad.items():
            out[int(i[1:])].update(changes)
        return out

    failing = [
        ({"n1": {"position": (float("nan"), 0.0, 0.0)}}, "NPC 1 position is"),
        ({"n1": {"support_height": float("nan")}}, "NPC 1 support_height is nan"),
        ({"n1": {"visual": np.full((30, 30), 9, np.uint8)}}, "NPC 1 visual holds codes 9..9"),
        ({"n0": {"velocity": (1.0, 2.0, 3.0)}}, "NPC 0 velocity has 3 values"),
        ({"n1": {"touch_wall": "no"}}, "NPC 1 touch_wall is 'no', expected a bool"),
    ]
    for frame in range(40):
        state = rng.bit_generator.state
        good_a = sensors(a, frame)
        rng.bit_generator.state = state
        good_b = sensors(b, frame)
        if frame % 6 == 0:  # a decision frame, and others: the failing call first, on b alone
            bad, message = failing[(frame // 6) % len(failing)]
            rng.bit_generator.state = state
            with pytest.raises(InputError, match=message):
                b.update(1 / 60, sensors(b, frame, **bad))
            with pytest.raises(InputError, match=r"new NPC position is \(1e\+308, 0\.0, 0\.0\)"):
                b.add((1e308, 0.0, 0.0), 0.0, (1.0, 1.0, 0.0))
            with pytest.raises(InputError, match="dt is True"):
                b.update(True, good_b)
        oa, ob = a.update(1 / 60, good_a), b.update(np.float64(1 / 60), good_b)
        assert len(b.ids) == 2
        for i in a.ids:
            assert (oa[i].command, oa[i].decided) == (ob[i].command, ob[i].decided)
            assert oa[i].controller == ob[i].controller


def test_a_model_that_fails_changes_nothing(tiny_exports):
    """A model answering NaN (or a command out of range) is refused with ContractError, and the group
    is as it was: its twin, which never saw the failing call, gives the same frames after it."""
    from npc_sdk.errors import ContractError

    path = tiny_exports["guided"][1]
    a, b = (NpcGroup(OnnxPolicy(path), greedy=False, seed=3) for _ in range(2))
    for g in (a, b):
        for k in range(3):
            g.add((5.0 + k, 5.0, 0.0), 0.3 * k, (12.0, 9.0, 0.0))
    rng = np.random.default_rng(1)

    def sensors(g, frame):
        return {
            i: {
                "position": (5.0 + i + 0.01 * frame, 5.0, 0.0),
                "support_height": 0.0,
                "touch_wall": frame % 4 == 0,
            }
            | ({"visual": rng.integers(0, 9, (30, 30)).astype(np.uint8)} if i in g.deciding() else {})
            for i in g.ids
        }

    real = b.policy.session.run
    for frame in range(30):
        state = rng.bit_generator.state
        sa = sensors(a, frame)
        rng.bit_generator.state = state
        sb = sensors(b, frame)
        if frame in (8, 13) and b.decision_due():
            for bad in ("nan", "command"):

                def broken(names, feeds, bad=bad):
                    out = real(names, feeds)
                    k = [n.name for n in b.policy.session.get_outputs()]
                    if bad == "nan":
                        out[k.index("probs")][:] = np.nan
                    else:
                        out[k.index("command")][:] = 7
                    return out

                b.policy.session.run = broken
                with pytest.raises(ContractError, match=r"NaN or infinite|command outside"):
                    b.update(1 / 60, sb)
                b.policy.session.run = real
        oa, ob = a.update(1 / 60, sa), b.update(1 / 60, sb)
        for i in a.ids:
            assert (oa[i].command, oa[i].decided, oa[i].controller) == (
                ob[i].command,
                ob[i].decided,
                ob[i].controller,
            )
            assert (oa[i].off_route, oa[i].route_progress) == (ob[i].off_route, ob[i].route_progress)


def test_bad_constructor_arguments_and_routes_are_refused_with_a_line(tiny_exports):
    from npc_sdk.runtime.route import Route

    base = tiny_exports["base"][1]
    with pytest.raises(InputError, match="policy is None, expected an OnnxPolicy"):
        NpcGroup(None)
    with pytest.raises(InputError, match=r"policy is 'x\.onnx', expected an OnnxPolicy"):
        NpcGroup("x.onnx")
    with pytest.raises(ContractError, match="model path is None"):
        OnnxPolicy(None)
    for threads in ("2", -1, 0, True):
        with pytest.raises(InputError, match=r"threads is .*, expected an integer in 1\.\.256"):
            OnnxPolicy(base, threads=threads)
    w = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)]
    with pytest.raises(InputError, match="route kinds is 3"):
        Route(w, kinds=3)
    for tol in ("a", math.nan, -1):
        with pytest.raises(InputError, match="route tolerance is"):
            Route(w).simplified(tol)
    g = NpcGroup(OnnxPolicy(base))
    with pytest.raises(ContractError, match=r"new NPC: the policy .* is not route-guided; it takes no route"):
        g.add((0, 0, 0), 0.0, (5, 0, 0), route=Route(w))
    i = g.add((0, 0, 0), 0.0, (5, 0, 0))
    with pytest.raises(ContractError, match=rf"NPC {i}: the policy .* is not route-guided"):
        g.reset(i, (0, 0, 0), 0.0, (5, 0, 0), route=Route(w))
    img = np.zeros((30, 30), np.uint8)
    with pytest.raises(InputError, match="NPC 0 touch_wall is array"):
        g.update(
            1 / 60,
            {
                i: {
                    "position": (0, 0, 0),
                    "support_height": 0.0,
                    "touch_wall": np.array([1, 0]),
                    "visual": img,
                }
            },
        )
    guided = NpcGroup(OnnxPolicy(tiny_exports["guided"][1]))
    k = guided.add((0, 0, 0), 0.0, (5, 0, 0))
    with pytest.raises(InputError, match="set_route takes a Route, or waypoints and kinds"):
        guided.set_route(k, Route(w), kinds=[0, 0])
