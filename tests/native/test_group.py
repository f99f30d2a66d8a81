"""libnpc_runtime's group (npc_sdk.h on the native core) with the host's inference, against the
Python NpcGroup: whole episodes in the reference sim give the same commands and trajectories."""

from __future__ import annotations

import math
from pathlib import Path

import cffi
import numpy as np
import pytest

from npc_sdk.native import build, cdef
from npc_sdk.policies import policy_path
from npc_sdk.runtime import NpcGroup, OnnxPolicy, Route
from npc_sdk.runtime.contract import GOAL_HEIGHT, GOAL_RADIUS
from npc_sdk.sim_reference.body import AgentBody
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.raycast import RaySensor


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    ffi = cffi.FFI()
    ffi.cdef(cdef())
    return ffi, ffi.dlopen(str(build(tmp_path_factory.mktemp("native"))))


@pytest.fixture(scope="module")
def policy():
    return OnnxPolicy(policy_path())


class Hosted:
    """A native group whose policy callback runs the ONNX model through onnxruntime in Python."""

    def __init__(self, native, policy, greedy=False, seed=0, contract=None):
        self.ffi, self.lib = native
        self.policy, self.calls, self.fail, self.zero = policy, 0, 0, False
        t, f = policy.contract.frame_stack, policy.contract.linear_size

        @self.ffi.callback("npc_policy_fn")
        def run(user, n, visual, linear, probs):
            self.calls += 1
            if self.fail:
                return self.fail
            if self.zero:  # a broken host model: every probability 0
                self.ffi.memmove(probs, bytes(4 * 6 * n), 4 * 6 * n)
                return 0
            v = np.frombuffer(self.ffi.buffer(visual, 4 * n * t * 900), np.float32).reshape(n, t, 30, 30)
            lin = np.frombuffer(self.ffi.buffer(linear, 4 * n * t * f), np.float32).reshape(n, t * f)
            out = self.policy.run(v, lin)["probs"].astype(np.float32)
            self.ffi.memmove(probs, out.tobytes(), out.nbytes)
            return 0

        self._run = run  # keep the callback alive
        path = str(contract or policy_path().with_name(policy_path().stem + ".npc.json")).encode()
        out = self.ffi.new("npc_group **")
        assert self.lib.npc_group_create_hosted(path, run, self.ffi.NULL, int(greedy), seed, out) == 0, (
            self.error()
        )
        self.g = self.ffi.gc(out[0], self.lib.npc_group_destroy)

    def error(self) -> str:
        return self.ffi.string(self.lib.npc_last_error()).decode()

    def add(self, p, yaw, goal):
        out = self.ffi.new("int32_t *")
        assert self.lib.npc_add(self.g, *p, yaw, *goal, out) == 0, self.error()
        return out[0]

    def set_route(self, npc, route: Route):
        w = np.ascontiguousarray(route.waypoints, np.float64)
        k = np.ascontiguousarray(route.kinds, np.int32)
        rc = self.lib.npc_set_route(self.g, npc, len(w), self.ffi.from_buffer("double[]", w),
                                    self.ffi.from_buffer("int32_t[]", k))  # fmt: skip
        assert rc == 0, self.error()

    def blocked(self, npc) -> tuple[bool, tuple[float, float, float]]:
        flag, where = self.ffi.new("int32_t *"), self.ffi.new("double[3]")
        assert self.lib.npc_route_blocked(self.g, npc, flag, where) == 0, self.error()
        return bool(flag[0]), tuple(where)

    def due(self) -> bool:
        out = self.ffi.new("int32_t *")
        assert self.lib.npc_decision_due(self.g, out) == 0
        return bool(out[0])

    def update(self, dt, sensors: dict[int, dict]):
        ids = list(sensors)
        n = len(ids)
        cs = self.ffi.new("npc_sensors[]", max(n, 1))
        keep = []
        for k, i in enumerate(ids):
            s = sensors[i]
            cs[k].x, cs[k].y, cs[k].z = s["position"]
            cs[k].support_height = s["support_height"]
            cs[k].touch_wall = int(s.get("touch_wall", False))
            if "visual" in s:
                img = np.ascontiguousarray(s["visual"], np.uint8)
                keep.append(img)
                cs[k].visual = self.ffi.from_buffer("uint8_t[]", img)
        outs = self.ffi.new("npc_output[]", max(n, 1))
        self._outs = outs  # the structs below are views into it: it must outlive them
        rc = self.lib.npc_update(self.g, dt, n, self.ffi.new("int32_t[]", ids), cs, outs)
        return rc, {ids[k]: outs[k] for k in range(n)}

    def update_sensed(self, dt, bodies: dict[int, tuple[float, float, bool]]):
        """npc_update_sensed: positions and touches only; the core senses in its level."""
        ids = list(bodies)
        n = len(ids)
        cb = self.ffi.new("npc_body[]", max(n, 1))
        for k, i in enumerate(ids):
            cb[k].x, cb[k].y, touched = bodies[i]
            cb[k].touch_wall = int(touched)
        outs = self.ffi.new("npc_output[]", max(n, 1))
        self._outs = outs
        rc = self.lib.npc_update_sensed(self.g, dt, n, self.ffi.new("int32_t[]", ids), cb, outs)
        return rc, {ids[k]: outs[k] for k in range(n)}


class OnOnnxruntime(Hosted):
    """A native group on its onnxruntime backend: npc_group_create, as a C host calls it."""

    def __init__(self, native, policy, greedy=False, seed=0, model=None):
        import os

        import onnxruntime

        self.ffi, self.lib = native
        lib = sorted(Path(onnxruntime.__file__).parent.joinpath("capi").glob("libonnxruntime.so*"))[0]
        os.environ["NPC_ONNXRUNTIME"] = str(lib)
        out = self.ffi.new("npc_group **")
        rc = self.lib.npc_group_create(str(model or policy_path()).encode(), int(greedy), seed, out)
        assert rc == 0, self.error()
        self.g = self.ffi.gc(out[0], self.lib.npc_group_destroy)


def _episode(native, policy, seed: int, greedy: bool, frames: int = 600, backend=None):
    """Two NPCs of the city, each with its route, driven in the reference sim by the Python group;
    the native group gets the same sensors every frame and must answer the same."""
    env = NavEnv("city", route=True, route_props=3)
    tasks = []
    for k in range(2):
        env.reset(seed=seed + k, options={"difficulty": "hard"})
        tasks.append(env.task)
    py = NpcGroup(policy, greedy=greedy, seed=seed)
    c = (backend or Hosted)(native, policy, greedy=greedy, seed=seed)
    bodies, sensor, state = {}, RaySensor(env.world.heightfield), {}
    for t in tasks:
        i = py.add(t.spawn, t.yaw, t.goal, route=t.route)
        assert c.add(t.spawn, t.yaw, t.goal) == i
        c.set_route(i, t.route)
        body = AgentBody(env.world)
        body.reset(*t.spawn, t.yaw)
        bodies[i] = body
        state[i] = (*t.spawn, t.yaw, False)
    commands = 0
    for frame in range(frames):
        due = py.decision_due()
        assert c.due() == due, frame
        sensors = {}
        for i, t in zip(bodies, tasks, strict=True):
            x, y, z, yaw, touched = state[i]
            s = {
                "position": (x, y, z),
                "support_height": env.world.support_height(x, y, z, py.params.step_height),
                "touch_wall": touched,
            }
            if due:
                s["visual"] = sensor.cast(
                    (x, y, z + py.params.eye_height), yaw, (*t.goal, GOAL_RADIUS, GOAL_HEIGHT)
                )
            sensors[i] = s
        want = py.update(1 / 60, sensors)
        rc, got = c.update(1 / 60, sensors)
        assert rc == 0, c.error()
        for i, o in want.items():
            g = got[i]
            assert (g.command, bool(g.decided), bool(g.reached_goal)) == (
                o.command,
                o.decided,
                o.reached_goal,
            ), frame
            ctl = o.controller
            assert [g.x, g.y, g.z, g.yaw, g.vx, g.vy, g.vz, g.yaw_rate, g.anim_time] == pytest.approx(
                [ctl.x, ctl.y, ctl.z, ctl.yaw, ctl.vx, ctl.vy, ctl.vz, ctl.yaw_rate, ctl.anim_time], abs=1e-9
            ), frame
            assert (g.grounded, g.anim_state, g.accepted_command) == (
                ctl.grounded,
                ctl.anim_state,
                ctl.accepted_command,
            )
            off, progress = c.ffi.new("int32_t *"), c.ffi.new("double *")
            assert c.lib.npc_route_status(c.g, i, off, progress) == 0
            want_route = (o.off_route, o.route_progress)
            assert (bool(off[0]), progress[0]) == pytest.approx(want_route, abs=1e-9)  # the deprecated poll
            assert (bool(g.off_route), g.route_progress) == pytest.approx(want_route, abs=1e-9)
            blocked, where = c.blocked(i)
            assert blocked == o.blocked == bool(g.blocked), frame
            if blocked:
                assert where == pytest.approx(o.blocked_at, abs=1e-9)
            commands += o.decided
            body = bodies[i]
            body.touched_wall = False
            x, y, _ = body.physics_step(ctl.vx, ctl.vy, 1 / 60, ctl.z)
            state[i] = (x, y, ctl.z, ctl.yaw, body.touched_wall)
    return commands


def test_an_episode_sensed_in_the_core_equals_the_sims(native, policy, tmp_path):
    """Three NPCs of a bench level among its props, driven by the sim's physics: the Python group gets
    the sim's images and support heights (the props and the other NPCs' bodies as boxes), the native
    group bound to the level file only positions; every frame's commands and poses agree."""
    from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME
    from npc_sdk.sim_reference.level_file import write_level
    from npc_sdk.sim_reference.world import Obstacle

    env = NavEnv("bench/levels/office.json", route=True, route_props=3)
    tasks = []
    for k in range(3):
        env.reset(seed=11 + k, options={"difficulty": "hard"})
        tasks.append(env.task)
    props = [o for t in tasks for o in t.obstacles]
    rows = np.array([o.row for o in props], np.float64).reshape(-1, 7)
    ffi, lib = native
    level = ffi.new("npc_level **")
    path = write_level(env.world, tmp_path / "office.npclevel")
    assert lib.npc_level_load(str(path).encode(), level) == 0
    py = NpcGroup(policy, greedy=True, seed=5)
    c = Hosted(native, policy, greedy=True, seed=5)
    assert lib.npc_group_set_level(c.g, level[0]) == 0, c.error()
    assert lib.npc_set_boxes(c.g, len(rows), ffi.from_buffer("double[]", rows)) == 0, c.error()
    sensor, bodies, state = RaySensor(env.world.heightfield), {}, {}
    for t in tasks:
        i = py.add(t.spawn, t.yaw, t.goal, route=t.route)
        assert c.add(t.spawn, t.yaw, t.goal) == i
        c.set_route(i, t.route)
        bodies[i] = AgentBody(env.world)
        bodies[i].reset(*t.spawn, t.yaw)
        bodies[i].set_obstacles(tuple(props))
        state[i] = (*t.spawn, t.yaw, False)
    r, h, step = py.params.body_radius, py.params.body_height, py.params.step_height
    decisions = 0
    try:
        for frame in range(400):
            deciding = set(py.deciding())
            sensors = {}
            for i, t in zip(bodies, tasks, strict=True):
                x, y, z, yaw, touched = state[i]
                s = {
                    "position": (x, y, z),
                    "support_height": env.world.support_height(x, y, z, step, tuple(props)),
                    "touch_wall": touched,
                }
                if i in deciding:
                    others = [
                        Obstacle(ox - r, oy - r, ox + r, oy + r, oz, oz + h, OBJECT_CODE_BY_NAME["obstacle"])
                        for j, (ox, oy, oz, _, _) in state.items()
                        if j != i
                    ]
                    boxes = np.array([o.row for o in (*props, *others)], np.float64).reshape(-1, 7)
                    s["visual"] = sensor.cast((x, y, z + py.params.eye_height), yaw,
                                              (*t.goal, GOAL_RADIUS, GOAL_HEIGHT), boxes).copy()  # fmt: skip
                sensors[i] = s
            want = py.update(1 / 60, sensors)
            rc, got = c.update_sensed(1 / 60, {i: (v[0], v[1], v[4]) for i, v in state.items()})
            assert rc == 0, c.error()
            for i, o in want.items():
                g, ctl = got[i], o.controller
                assert (g.command, bool(g.decided)) == (o.command, o.decided), frame
                assert [g.x, g.y, g.z, g.yaw] == pytest.approx([ctl.x, ctl.y, ctl.z, ctl.yaw], abs=1e-9), (
                    frame
                )
                decisions += o.decided
                bodies[i].touched_wall = False
                x, y, _ = bodies[i].physics_step(ctl.vx, ctl.vy, 1 / 60, ctl.z)
                state[i] = (x, y, ctl.z, ctl.yaw, bodies[i].touched_wall)
        assert decisions >= 3 * 400 // 6 - 3  # every NPC decided every 0.1 s
    finally:
        lib.npc_group_set_level(c.g, ffi.NULL)
        lib.npc_level_destroy(level[0])


def test_blocked_equals_the_python_group(native, policy):
    """An NPC the host's physics hold in place on its route: both groups say blocked on the same frame,
    at the same place, and a new route clears it in both."""
    py = NpcGroup(policy, greedy=True)
    c = Hosted(native, policy, greedy=True)
    route = Route([(3.0, 3.0, 0.0), (20.0, 3.0, 0.0), (20.0, 9.0, 0.5)], ["walk", "walk", "step_up"])
    for g in (py, c):
        g.add((3.0, 3.0, 0.0), 0.0, (20.0, 9.0, 0.5))
        g.set_route(0, route)
    img = np.ones((30, 30), np.uint8)
    flags = []
    for frame in range(300):
        s = {0: {"position": (3.2, 3.1, 0.0), "support_height": 0.0, "visual": img}}
        want = py.update(1 / 60, s)[0]
        rc, _ = c.update(1 / 60, s)
        assert rc == 0, c.error()
        blocked, where = c.blocked(0)
        assert (blocked, blocked or None) == (want.blocked, want.blocked or None), frame
        if blocked:
            assert where == pytest.approx(want.blocked_at, abs=1e-12)
        flags.append(blocked)
    assert 235 <= flags.index(True) <= 250 and flags[-1]  # 4 s of 1/60 s frames, then held
    assert c.blocked(0)[1] == pytest.approx((4.2, 3.0, 0.0), abs=1e-9)
    for g in (py, c):
        g.set_route(0, Route([(3.2, 3.1, 0.0), (3.2, 9.0, 0.0)]))
    assert c.blocked(0) == (False, (0.0, 0.0, 0.0))
    with pytest.warns(DeprecationWarning):
        assert py.route_blocked(0) == (False, None)  # a new route clears the flag in both
    ffi, lib = native
    assert lib.npc_route_blocked(c.g, 7, ffi.new("int32_t *"), ffi.new("double[3]")) == lib.NPC_ERR_ARGUMENT
    assert "npc_route_blocked: no NPC with id 7" in c.error()
    assert lib.npc_route_blocked(c.g, 0, ffi.NULL, ffi.new("double[3]")) == lib.NPC_ERR_ARGUMENT


def test_staggered_decisions_equal_the_python_group(native, policy):
    """12 NPCs on their default phases, sampled: each frame the same NPCs decide, with the same
    commands and poses, in C and in Python; only the deciding ones get an image. A phase set later
    moves the next decision alike; out of range is refused in both."""
    ffi, lib = native
    py, c = NpcGroup(policy, greedy=False, seed=5), Hosted(native, policy, seed=5)
    for g in (py, c):
        for k in range(12):
            g.add((3.0 + k, 3.0, 0.0), 0.1 * k, (20.0, 9.0, 0.0))
    phase = ffi.new("double *")
    assert lib.npc_phase(c.g, 7, phase) == 0 and phase[0] == py.phase(7)
    rng = np.random.default_rng(2)
    pos = {k: (3.0 + k, 3.0, 0.0) for k in range(12)}
    counts = []
    for frame in range(60):
        if frame == 20:
            py.set_phase(3, 0.09)
            assert lib.npc_set_phase(c.g, 3, 0.09) == 0, c.error()
        due = py.deciding()
        flag = ffi.new("int32_t *")
        assert [k for k in range(12) if lib.npc_deciding(c.g, k, flag) == 0 and flag[0]] == due
        s = {
            k: {"position": pos[k], "support_height": 0.0}
            | ({"visual": rng.integers(0, 9, (30, 30)).astype(np.uint8)} if k in due else {})
            for k in range(12)
        }
        want = py.update(1 / 60, s)
        rc, got = c.update(1 / 60, s)
        assert rc == 0, c.error()
        for k in range(12):
            assert (got[k].decided, got[k].command) == (want[k].decided, want[k].command), (frame, k)
            assert (got[k].x, got[k].y, got[k].yaw) == pytest.approx(
                (want[k].controller.x, want[k].controller.y, want[k].controller.yaw), abs=1e-9
            )
            pos[k] = (got[k].x, got[k].y, got[k].z)
        counts.append(len(due))
    assert counts[0] == 12 and max(counts[1:]) <= 4 and min(counts[1:]) >= 1
    assert c.calls == sum(1 for n in counts if n)  # one policy call per frame with a decision
    assert lib.npc_set_phase(c.g, 3, 0.1) == lib.NPC_ERR_RANGE
    assert "NPC 3 phase is 0.1, expected seconds in [0, 0.1)" in c.error()
    assert lib.npc_set_phase(c.g, 3, float("nan")) == lib.NPC_ERR_RANGE
    assert lib.npc_deciding(c.g, 99, flag) == lib.NPC_ERR_ARGUMENT and "no NPC with id 99" in c.error()
    assert lib.npc_phase(c.g, 0, ffi.NULL) == lib.NPC_ERR_ARGUMENT
    # A deciding NPC without its image is refused, naming it, in both.
    due = py.deciding()
    s = {k: {"position": pos[k], "support_height": 0.0} for k in range(12)}
    rc, _ = c.update(1 / 60, s)
    assert rc == lib.NPC_ERR_ARGUMENT and f"NPC {due[0]}: this update decides" in c.error()


@pytest.mark.parametrize("greedy", [False, True])
def test_episodes_equal_the_python_group(native, policy, greedy):
    assert _episode(native, policy, seed=11, greedy=greedy) >= 2 * 50  # a decision every 0.1 s each


@pytest.mark.parametrize("greedy", [False, True])
def test_the_onnxruntime_backend_equals_the_python_group(native, policy, greedy):
    """npc_group_create: the model runs in onnxruntime's C library, loaded by the core itself."""
    assert _episode(native, policy, seed=5, greedy=greedy, backend=OnOnnxruntime) >= 2 * 50


def test_onnxruntime_backend_errors(native, policy, tmp_path):
    import os
    import shutil

    ffi, lib = native
    out = ffi.new("npc_group **")
    assert lib.npc_group_create(str(tmp_path / "none.onnx").encode(), 0, 0, out) == lib.NPC_ERR_IO
    assert "none.onnx: cannot be read" in ffi.string(lib.npc_last_error()).decode()
    broken = tmp_path / "broken.onnx"
    broken.write_bytes(b"not a model")
    shutil.copy(policy_path().with_name("guided.npc.json"), tmp_path / "broken.npc.json")
    OnOnnxruntime(native, policy)  # sets NPC_ONNXRUNTIME
    assert lib.npc_group_create(str(broken).encode(), 0, 0, out) == lib.NPC_ERR_IO  # a bad model file: IO
    assert str(broken) in ffi.string(lib.npc_last_error()).decode() and out[0] == ffi.NULL
    lonely = tmp_path / "lonely.onnx"
    shutil.copy(policy_path(), lonely)  # no contract beside it
    assert lib.npc_group_create(str(lonely).encode(), 0, 0, out) == lib.NPC_ERR_IO
    assert "lonely.npc.json: cannot be read" in ffi.string(lib.npc_last_error()).decode()
    old = os.environ["NPC_ONNXRUNTIME"]
    os.environ["NPC_ONNXRUNTIME"] = str(tmp_path / "libnothing.so")
    try:
        assert lib.npc_group_create(str(policy_path()).encode(), 0, 0, out) == lib.NPC_ERR_INTERNAL
        assert "set NPC_ONNXRUNTIME to its path" in ffi.string(lib.npc_last_error()).decode()
    finally:
        os.environ["NPC_ONNXRUNTIME"] = old
    int8 = OnOnnxruntime(native, policy, model=policy_path(int8=True))  # the int8 model and its contract
    assert int8.add((1.0, 1.0, 0.0), 0.0, (5.0, 1.0, 0.0)) == 0


def test_a_sidecar_beside_another_model_is_refused_by_shape(native, policy, tmp_path):
    """npc_group_create checks the model's declared inputs and output against its sidecar: a
    frame_stack of 8 or 2 beside the 4-frame model is refused at creation with both shapes named,
    not at the first decision; so is a model whose linear input is wider than the sidecar says."""
    import json
    import shutil

    import onnx
    from onnx import TensorProto, helper, numpy_helper

    ffi, lib = native
    out = ffi.new("npc_group **")
    OnOnnxruntime(native, policy)  # sets NPC_ONNXRUNTIME
    model = tmp_path / "other.onnx"
    shutil.copy(policy_path(), model)
    doc = json.loads(policy_path().with_name("guided.npc.json").read_text())
    frames, linear = doc["frame_stack"], doc["observation"]["linear_size"]
    for other in (8, 2):
        (tmp_path / "other.npc.json").write_text(json.dumps(dict(doc, frame_stack=other)))
        assert lib.npc_group_create(str(model).encode(), 0, 0, out) == lib.NPC_ERR_CONTRACT
        text = ffi.string(lib.npc_last_error()).decode()
        message = (
            f'input "visual" is float[-1, {frames}, 30, 30], the sidecar contract says '
            f"float[-1, {other}, 30, 30]"
        )
        assert str(model) in text and message in text, text
        assert out[0] == ffi.NULL
    # a model whose linear input is 5 wider than the sidecar's 4 frames of linear_size
    wide = frames * linear + 5
    graph = helper.make_graph(
        [
            helper.make_node("MatMul", ["linear", "w"], ["logits"]),
            helper.make_node("Softmax", ["logits"], ["probs"]),
        ],
        "wide",
        [
            helper.make_tensor_value_info("visual", TensorProto.FLOAT, ["n", frames, 30, 30]),
            helper.make_tensor_value_info("linear", TensorProto.FLOAT, ["n", wide]),
        ],
        [helper.make_tensor_value_info("probs", TensorProto.FLOAT, ["n", 6])],
        [numpy_helper.from_array(np.zeros((wide, 6), np.float32), "w")],
    )
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), model)
    (tmp_path / "other.npc.json").write_text(json.dumps(doc))
    assert lib.npc_group_create(str(model).encode(), 0, 0, out) == lib.NPC_ERR_CONTRACT
    text = ffi.string(lib.npc_last_error()).decode()
    message = f'input "linear" is float[-1, {wide}], the sidecar contract says float[-1, {frames * linear}]'
    assert message in text, text
    shutil.copy(policy_path(), model)
    (tmp_path / "other.npc.json").write_text(json.dumps(doc))  # the right sidecar: accepted
    assert lib.npc_group_create(str(model).encode(), 0, 0, out) == lib.NPC_OK
    lib.npc_group_destroy(out[0])


def test_a_failed_update_changes_nothing(native, policy):
    c = Hosted(native, policy, seed=3)
    a = c.add((10.0, 10.0, 0.0), 0.0, (20.0, 10.0, 0.0))
    img = np.ones((30, 30), np.uint8)
    good = {a: {"position": (10.0, 10.0, 0.0), "support_height": 0.0, "visual": img}}
    rc, first = c.update(1 / 60, good)
    assert rc == 0 and first[a].decided
    for _ in range(5):
        c.update(1 / 60, {a: {"position": (10.0, 10.0, 0.0), "support_height": 0.0}})
    twin = Hosted(native, policy, seed=3)
    twin.add((10.0, 10.0, 0.0), 0.0, (20.0, 10.0, 0.0))
    twin.update(1 / 60, good)
    for _ in range(5):
        twin.update(1 / 60, {0: {"position": (10.0, 10.0, 0.0), "support_height": 0.0}})
    bad_image = img.copy()
    bad_image[3, 4] = 9
    quiet = {a: {"position": (10.0, 10.0, 0.0), "support_height": 0.0}}
    refused = [
        (0.0, good, c.lib.NPC_ERR_RANGE, "dt is 0, expected seconds in (0, 1]"),
        (1 / 60, {a: {**good[a], "position": (math.nan, 0.0, 0.0)}}, c.lib.NPC_ERR_RANGE, "NPC 0 position"),
        (
            1 / 60,
            {a: {**good[a], "support_height": 2e6}},
            c.lib.NPC_ERR_RANGE,
            "NPC 0 support_height is 2e+06",
        ),
        (1 / 60, {a: {**good[a], "visual": bad_image}}, c.lib.NPC_ERR_RANGE, "code 9 at pixel 94"),
        (1 / 60, quiet, c.lib.NPC_ERR_ARGUMENT, "sensors need its visual image"),
        (1 / 60, {}, c.lib.NPC_ERR_ARGUMENT, "n is 0, the group has 1 NPCs"),
        (1 / 60, {7: good[a]}, c.lib.NPC_ERR_ARGUMENT, "no NPC with id 7"),
    ]
    for dt, sensors, code, message in refused:
        rc, _ = c.update(dt, sensors)
        assert rc == code and message in c.error(), (message, c.error())
    c.fail = 17  # the host's policy fails: nothing moves either
    rc, _ = c.update(1 / 60, good)
    assert rc == c.lib.NPC_ERR_INTERNAL and "the host's policy returned 17" in c.error()
    c.fail = 0
    for k in range(30):
        s = {"position": (10.0 + 0.01 * k, 10.0, 0.0), "support_height": 0.0}
        if c.due():
            s["visual"] = img
        assert twin.due() == c.due()
        rc1, o1 = c.update(1 / 60, {a: s})
        rc2, o2 = twin.update(1 / 60, {0: s})
        assert rc1 == rc2 == 0
        assert (o1[a].command, o1[a].x, o1[a].yaw) == (o2[0].command, o2[0].x, o2[0].yaw)


def test_membership_and_routes(native, policy):
    c = Hosted(native, policy)
    lib, ffi = c.lib, c.ffi
    ids = [c.add((10.0 + k, 10.0, 0.0), 0.0, (30.0, 10.0, 0.0)) for k in range(3)]
    assert ids == [0, 1, 2]
    assert lib.npc_remove(c.g, 1) == 0
    assert lib.npc_remove(c.g, 1) == lib.NPC_ERR_ARGUMENT and "no NPC with id 1" in c.error()
    img = np.ones((30, 30), np.uint8)
    rc, out = c.update(1 / 60, {i: {"position": (10.0 + i, 10.0, 0.0), "support_height": 0.0, "visual": img}
                                for i in (0, 2)})  # fmt: skip
    assert rc == 0 and set(out) == {0, 2} and all(o.id == i for i, o in out.items())
    w = ffi.new("double[6]", [0, 0, 0, 1, 0, 0])
    assert (
        lib.npc_set_route(c.g, 2, 1, w, ffi.NULL) == lib.NPC_ERR_ARGUMENT
        and "n is 1 (expected >= 2)" in c.error()
    )
    w[3] = math.inf
    assert lib.npc_set_route(c.g, 2, 2, w, ffi.NULL) == lib.NPC_ERR_RANGE and "not finite" in c.error()
    assert lib.npc_set_route(c.g, 9, 2, w, ffi.NULL) == lib.NPC_ERR_ARGUMENT
    assert lib.npc_route_status(c.g, 0, ffi.NULL, ffi.new("double *")) == lib.NPC_ERR_ARGUMENT
    out = ffi.new("int32_t *")
    assert (
        lib.npc_add(c.g, math.nan, 0, 0, 0, 1, 1, 1, out) == lib.NPC_ERR_RANGE
        and "new NPC position" in c.error()
    )
    assert lib.npc_add(c.g, 0, 0, 0, 0, 1, 1, 1, out) == 0 and out[0] == 3  # ids are never reused


def test_bad_contracts_are_refused(native, policy, tmp_path):
    import json

    ffi, lib = native
    out = ffi.new("npc_group **")
    cb = ffi.callback("npc_policy_fn", lambda *a: 0)
    assert (
        lib.npc_group_create_hosted(str(tmp_path / "none.json").encode(), cb, ffi.NULL, 0, 0, out)
        == lib.NPC_ERR_IO
    )
    assert "cannot be read" in ffi.string(lib.npc_last_error()).decode() and out[0] == ffi.NULL
    doc = json.loads(policy_path().with_name("guided.npc.json").read_text())
    doc["model"]["core"] = "lstm"
    bad = tmp_path / "lstm.npc.json"
    bad.write_text(json.dumps(doc))
    assert lib.npc_group_create_hosted(str(bad).encode(), cb, ffi.NULL, 0, 0, out) == lib.NPC_ERR_CONTRACT
    assert "$.model.core: is a recurrent policy" in ffi.string(lib.npc_last_error()).decode()
    bad.write_text("{")
    assert lib.npc_group_create_hosted(str(bad).encode(), cb, ffi.NULL, 0, 0, out) == lib.NPC_ERR_CONTRACT
    assert ffi.string(lib.npc_last_error()).decode().startswith(f"{bad}: JSON line 1 column 2")
    assert (
        lib.npc_group_create_hosted(str(bad).encode(), ffi.NULL, ffi.NULL, 0, 0, out) == lib.NPC_ERR_ARGUMENT
    )
    # The sidecar is checked as OnnxPolicy checks metadata: its version, its code table, its strings.
    for change, message in (
        (
            lambda d: d.update(contract_version="1.4.0\u00ff"),
            "$.contract_version: is not a version MAJOR.MINOR.PATCH",
        ),
        (
            lambda d: d.update(contract_version="1.x"),
            "$.contract_version: is not a version MAJOR.MINOR.PATCH",
        ),
        (lambda d: d.update(object_codes=d["object_codes"][:3]), "$.object_codes: has 3 codes"),
        (
            lambda d: d["object_codes"][2].update(name="obstacle"),
            "$.object_codes[2].name: names another code",
        ),
        (lambda d: d["training"].update(scene="x" * (2 << 20)), "a string longer than 1 MiB"),
    ):
        doc = json.loads(policy_path().with_name("guided.npc.json").read_text())
        change(doc)
        bad.write_text(json.dumps(doc))
        assert lib.npc_group_create_hosted(str(bad).encode(), cb, ffi.NULL, 0, 0, out) == lib.NPC_ERR_CONTRACT
        assert message in ffi.string(lib.npc_last_error()).decode(), message


def test_group_under_sanitizers(tmp_path):
    """The group driver, built with ASan and UBSan, runs NPCs that join, take routes and leave, and
    has its bad calls refused, with no report from either sanitizer."""
    import subprocess

    driver = build(tmp_path, sanitize=True).with_name("group_driver")
    contract = policy_path().with_name("guided.npc.json")
    run = subprocess.run([str(driver), str(contract), "300"], capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stdout[-500:] + run.stderr
    lines = run.stdout.splitlines()
    assert len(lines) == 301 and lines[-1] == "refused 12"
    commands = {int(c) for line in lines[:-1] for c in line.split()[1:5]}
    words = {w for line in lines[:-1] for w in line.split()[8:]}  # clips and events by name
    from npc_sdk.anim_graph import default_graph

    graph = default_graph()
    assert words <= {st.clip for st in graph.states} | set(graph.event_names)
    assert "Idle" in words and "jump_impulse" in words and "land" in words
    assert len(commands) >= 3 and commands <= set(range(6))  # the policy's probabilities move them
    assert run.stderr == ""


def test_groups_on_two_threads_share_nothing(native, policy):
    """Two groups on the onnxruntime backend, each driven by its own thread, end exactly where the
    same groups driven one after the other end (spec/c_abi.md, "Threads")."""
    import threading

    img = np.ones((30, 30), np.uint8)
    img[:12] = 0

    def drive(seed: int) -> list[tuple]:
        c = OnOnnxruntime(native, policy, seed=seed)
        ids = [c.add((10.0 + k, 10.0, 0.0), 0.5 * k, (25.0, 12.0, 0.0)) for k in range(4)]
        pos = {i: (10.0 + i, 10.0, 0.0) for i in ids}
        trace = []
        for _ in range(120):
            due = c.due()
            rc, out = c.update(1 / 60, {i: {"position": pos[i], "support_height": 0.0,
                                            **({"visual": img} if due else {})} for i in ids})  # fmt: skip
            assert rc == 0, c.error()
            pos = {i: (o.x, o.y, o.z) for i, o in out.items()}
            trace.append(tuple((o.command, o.x, o.y, o.yaw) for o in out.values()))
        return trace

    alone = [drive(1), drive(2)]
    together: dict[int, list] = {}
    threads = [threading.Thread(target=lambda s=s: together.__setitem__(s, drive(s))) for s in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [together[1], together[2]] == alone
    assert alone[0] != alone[1]  # different seeds, different walks


def test_the_wheel_carries_every_native_source():
    """pyproject's package data lists every file of npc_sdk/native, so an installed package can build
    the library and the FMU."""
    import fnmatch
    import tomllib

    from npc_sdk.native import source_dir

    root = Path(__file__).resolve().parents[2]
    patterns = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"][
        "npc_sdk"
    ]
    for f in source_dir().rglob("*"):
        if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".py":
            rel = f.relative_to(source_dir().parent).as_posix()
            assert any(fnmatch.fnmatch(rel, p) for p in patterns), rel


def test_the_native_core_replays_every_golden_vector(tmp_path):
    """spec/vectors on the core, built with ASan and UBSan: the controller, the observation, route
    tracking, sampling and a hosted group fed the recorded probabilities, every case equal."""
    import subprocess

    driver = build(tmp_path, sanitize=True).with_name("vectors_asan")
    vectors = Path(__file__).resolve().parents[2] / "spec" / "vectors"
    run = subprocess.run(
        [str(driver), str(vectors), str(tmp_path)], capture_output=True, text=True, check=False
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    passed = int(run.stdout.splitlines()[-1].split()[0])
    assert run.stdout.splitlines()[-1] == f"{passed} passed, 0 failed" and passed >= 350
    assert run.stderr == ""


def test_a_hosted_policy_of_zero_probabilities_is_refused(native, policy):
    """All-zero probabilities from the host's model are a refused update (NPC_ERR_RANGE), not command 0."""
    lib = native[1]
    c = Hosted(native, policy)
    c.add((3.0, 3.0, 0.0), 0.0, (9.0, 3.0, 0.0))
    c.zero = True
    s = {0: {"position": (3.0, 3.0, 0.0), "support_height": 0.0, "visual": np.ones((30, 30), np.uint8)}}
    rc, _ = c.update(1 / 60, s)
    assert rc == lib.NPC_ERR_RANGE and "NPC row 0 probabilities that sum to 0" in c.error()
    c.zero = False
    rc, out = c.update(1 / 60, s)  # the refused frame changed nothing: this one decides as the first
    assert rc == 0 and out[0].decided == 1
