"""libnpc_runtime's observation, route tracking and reward against the Python runtime."""

from __future__ import annotations

import json
import math
from importlib import resources

import cffi
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from npc_sdk.native import build, cdef
from npc_sdk.runtime import contract
from npc_sdk.runtime.observation import linear_frame, visual_frames
from npc_sdk.runtime.reward import ProgressReward, touches_goal
from npc_sdk.runtime.route import Route, RouteParams, RouteTracker, route_frame

HEALTH = [HealthCheck.function_scoped_fixture]


def _guided() -> dict:
    ref = resources.files("npc_sdk.policies").joinpath("guided.npc.json")
    return json.loads(ref.read_text(encoding="utf-8"))


def _var1() -> dict:
    """A contract without the animation status and the route (VAR1's layout)."""
    doc = _guided()
    doc["animation_status"] = False
    offsets = contract.linear_offsets(False, False)
    doc["observation"]["linear_fields"] = [
        {"name": f.name, "symbol": f.symbol, "offset": offsets[f.name], "size": f.size}
        for f in contract.linear_fields(False, False)
    ]
    doc["observation"]["linear_size"] = contract.linear_size(False, False)
    doc["observation"]["route"] = False
    del doc["route"]
    return doc


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    ffi = cffi.FFI()
    ffi.cdef(cdef())
    return ffi, ffi.dlopen(str(build(tmp_path_factory.mktemp("native"))))


def _spec(native, doc: dict):
    ffi, lib = native
    text = json.dumps(doc).encode()
    spec = ffi.new("npc_observation_spec *")
    rc = lib.npc_observation_spec_load(text, len(text), spec)
    return rc, (spec if rc == 0 else ffi.string(lib.npc_last_error()).decode())


def test_spec_from_the_shipped_contract(native):
    rc, s = _spec(native, _guided())
    assert rc == 0
    p = RouteParams()
    assert (s.frame_stack, s.animation_status, s.route, s.linear_size) == (4, 1, 1, 35)
    assert (s.distance_scale, s.height_scale, s.reward_clip, s.alpha) == (
        contract.DISTANCE_SCALE,
        contract.HEIGHT_SCALE,
        contract.REWARD_CLIP,
        contract.DEFAULT_ALPHA,
    )
    assert (s.lookahead, s.link_horizon, s.route_distance_scale, s.route_height_scale) == (
        p.lookahead,
        p.link_horizon,
        p.distance_scale,
        p.height_scale,
    )
    assert (s.remaining_scale, s.off_route_distance, s.off_route_height) == (
        p.remaining_scale,
        p.off_route_distance,
        p.off_route_height,
    )
    shipped = RouteParams.from_dict({k: v for k, v in _guided()["route"].items() if k != "link_kinds"})
    assert s.goal_horizon == shipped.goal_horizon  # the shipped 1.2 model: 40 (a 1.1 one has none: 0)
    rc, s = _spec(native, _var1())
    assert rc == 0 and (s.animation_status, s.route, s.linear_size) == (0, 0, 17)
    assert sum(f.size for f in contract.ROUTE_FIELDS) == native[1].NPC_RT_ROUTE_SIZE
    assert native[1].NPC_RT_NUM_LINK_KINDS == contract.NUM_LINK_KINDS
    assert native[1].NPC_RT_IMAGE_SIZE == contract.IMAGE_SIZE
    assert len(contract.OBJECT_CODES) == native[1].NPC_RT_NUM_CODES


def _edit(doc, path, value):
    node = doc
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("contract_version",), "2.0.0", "$.contract_version: is a major version this runtime does not read"),
        (
            ("observation", "linear_fields", 4, "name"),
            "height",
            "$.observation.linear_fields[4].name: is another",
        ),
        (("observation", "linear_fields", 9, "offset"), 19, "$.observation.linear_fields[9].offset: is 19"),
        (("observation", "linear_size"), 36, "$.observation.linear_size: differs from the sum"),
        (("observation", "reward_clip"), 0, "$.observation.reward_clip: is 0"),
        (("route", "lookahead"), KeyError, "$.route.lookahead: missing"),
        (("route", "link_kinds", 2), "jump", "$.route.link_kinds[2]: is another link kind"),
        (("frame_stack",), 2.5, "$.frame_stack: is not a whole number"),
        (("animation_status",), "yes", "$.animation_status: is a string (expected true or false)"),
    ],
)
def test_a_contract_of_another_layout_is_refused(native, path, value, message):
    rc, err = _spec(native, _edit(_guided(), path, value))
    assert rc == native[1].NPC_ERR_CONTRACT
    assert err.startswith(message), err


coords = st.floats(-1000, 1000)


@settings(max_examples=200, deadline=None, suppress_health_check=HEALTH)
@given(
    p=st.tuples(coords, coords, st.floats(-5, 60)),
    g=st.tuples(coords, coords, st.floats(-5, 60)),
    yaw=st.floats(-10, 10),
    flags=st.tuples(st.booleans(), st.booleans(), st.booleans()),
    previous=st.integers(-1, 5),
    reward=st.floats(-200, 200),
    status=st.booleans(),
)
def test_linear_frames_equal_python(native, p, g, yaw, flags, previous, reward, status):
    ffi, lib = native
    _, spec = _spec(native, _guided() if status else _var1())
    inp = ffi.new("npc_linear_input *")
    inp.x, inp.y, inp.z = p
    inp.goal_x, inp.goal_y, inp.goal_z = g
    inp.yaw, inp.reward, inp.previous_command = yaw, reward, previous
    inp.grounded, inp.touch_wall, inp.touch_goal = flags
    size = contract.linear_size(status)
    out = ffi.new("float[]", size)
    assert lib.npc_linear_frame(spec, inp, out) == 0
    want = linear_frame(
        p, g, yaw, flags[0], p[2], flags[1], flags[2], None if previous < 0 else previous, reward,
        animation_status=status,
    )  # fmt: skip
    np.testing.assert_array_equal(np.frombuffer(ffi.buffer(out), np.float32), want)


def test_bad_linear_input_is_refused(native):
    ffi, lib = native
    _, spec = _spec(native, _guided())
    inp = ffi.new("npc_linear_input *")
    out = ffi.new("float[]", 19)
    inp.previous_command = 6
    assert lib.npc_linear_frame(spec, inp, out) == lib.NPC_ERR_RANGE
    inp.previous_command, inp.goal_y = -1, math.nan
    assert lib.npc_linear_frame(spec, inp, out) == lib.NPC_ERR_RANGE
    assert lib.npc_linear_frame(spec, ffi.NULL, out) == lib.NPC_ERR_ARGUMENT
    assert ffi.string(lib.npc_last_error()) == b"npc_linear_frame: a NULL argument"


def test_visual_frames_equal_python(native):
    ffi, lib = native
    codes = np.random.default_rng(0).integers(0, len(contract.OBJECT_CODES), (30, 30), dtype=np.int32)
    out = ffi.new("float[900]")
    assert lib.npc_visual_frame(ffi.from_buffer("int32_t[]", codes), out) == 0
    np.testing.assert_array_equal(
        np.frombuffer(ffi.buffer(out), np.float32).reshape(30, 30), visual_frames(codes[None])[0]
    )
    bad = codes.copy()
    bad[29, 29] = 9
    before = bytes(ffi.buffer(out))
    assert lib.npc_visual_frame(ffi.from_buffer("int32_t[]", bad), out) == lib.NPC_ERR_RANGE
    assert bytes(ffi.buffer(out)) == before  # nothing written
    assert ffi.string(lib.npc_last_error()) == b"npc_visual_frame: pixel 899 holds code 9, expected 0..8"


def _route(native, waypoints, kinds):
    ffi, lib = native
    w = np.ascontiguousarray(waypoints, np.float64)
    k = np.ascontiguousarray(kinds, np.int32)
    out = ffi.new("npc_route **")
    rc = lib.npc_route_create(len(w), ffi.from_buffer("double[]", w), ffi.from_buffer("int32_t[]", k), out)
    if rc:
        return rc, ffi.string(lib.npc_last_error()).decode()
    return rc, ffi.gc(out[0], lib.npc_route_destroy)


@st.composite
def routes(draw):
    m = draw(st.integers(2, 14))
    start = np.array([draw(st.floats(-50, 50)), draw(st.floats(-50, 50)), 0.0])
    steps = [
        (
            draw(st.floats(-6, 6)),
            draw(st.floats(-6, 6)),
            draw(st.sampled_from([0.0, 0.0, 0.25, 0.5, 2.0, -3.0])),
        )
        for _ in range(m - 1)
    ]
    pts = np.concatenate([start[None], start + np.cumsum(np.array(steps), axis=0)])
    if draw(st.booleans()):
        pts[1] = pts[0]  # a zero-length segment
    kinds = [0] + [draw(st.integers(0, contract.NUM_LINK_KINDS - 1)) for _ in range(m - 1)]
    return pts, kinds


STEPS = st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-1, 1)), max_size=40)


@settings(max_examples=120, deadline=None, suppress_health_check=HEALTH)
@given(
    route=routes(),
    walk=STEPS,
    yaw=st.floats(-4, 4),
    jump=st.floats(0, 1),
    horizon=st.sampled_from([None, 0.0, 10.0, 40.0]),
)
def test_route_tracking_equals_python(native, route, walk, yaw, jump, horizon):
    """Progress, features, the blocked rule and the route frame, with the goal horizon absent (1.1),
    0, or one the drawn routes (up to about 110 m) pass."""
    ffi, lib = native
    pts, kinds = route
    doc = _guided()
    if horizon is None:
        doc["route"].pop("goal_horizon", None)  # a contract 1.1 model: no goal horizon
    else:
        doc["route"]["goal_horizon"] = horizon
    _, spec = _spec(native, doc)
    params = RouteParams.from_dict({k: v for k, v in doc["route"].items() if k != "link_kinds"})
    assert spec.goal_horizon == params.goal_horizon == (horizon or 0.0)
    rc, r = _route(native, pts, kinds)
    assert rc == 0
    py = RouteTracker(Route(pts, kinds), params)
    tracker, feats, frame = (
        ffi.new("npc_route_tracker *"),
        ffi.new("npc_route_features *"),
        ffi.new("float[16]"),
    )
    assert lib.npc_route_tracker_reset(tracker, r) == 0
    length = ffi.new("double *")
    assert lib.npc_route_length(r, length) == 0
    assert length[0] == pytest.approx(Route(pts, kinds).length, abs=1e-9)
    p = pts[0] + np.array([0.3, -0.2, 0.0])
    elapsed, blocked = 0.7, 0
    for i, step in enumerate([(0.0, 0.0, 0.0), *walk]):
        p = p + np.array(step)
        if i == len(walk) // 2:  # a jump to a point along the route, possibly far: the global search
            p = pts[0] + jump * (pts[-1] - pts[0]) + np.array([0.5, 0.5, 0.0])
        want = py.update(p, elapsed)  # the blocked rule's clock: 4 s in 6 updates
        assert lib.npc_route_tracker_update(tracker, spec, *p, elapsed, feats) == 0
        assert (feats.segment, feats.next_kind, bool(feats.off_route), bool(feats.blocked)) == (
            want.segment,
            want.next_kind,
            want.off_route,
            want.blocked,
        )
        blocked += want.blocked
        if want.blocked:
            assert list(feats.blocked_at) == pytest.approx(list(want.blocked_at), abs=1e-9)
        got = [feats.progress, feats.next_distance, feats.remaining, *feats.target, *feats.next_end]
        expected = [want.progress, want.next_distance, want.remaining, *want.target, *want.next_end]
        assert got == pytest.approx(expected, abs=1e-9)
        assert bool(feats.has_goal) == (want.goal is not None)
        if want.goal is not None:
            assert list(feats.goal) == pytest.approx(list(want.goal), abs=1e-9)
            assert want.remaining > params.goal_horizon > 0
        assert lib.npc_route_frame(spec, feats, *p, yaw, frame) == 0
        np.testing.assert_allclose(
            np.frombuffer(ffi.buffer(frame), np.float32), route_frame(want, p, yaw, params), atol=1e-6
        )


def test_bad_routes_are_refused(native):
    lib = native[1]
    ok = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
    for pts, kinds, message in (
        (ok[:1], [0], "route of 1 waypoints, expected 2..1000000"),
        ([[0, 0, 0], [math.nan, 0, 0]], [0, 0], "route waypoint 1 is not finite"),
        ([[0, 0, 0], [2e6, 0, 0]], [0, 0], "route waypoint 1 lies beyond 1e6 m"),
        (ok, [0, 0, 5], "route link kind 2 is 5, expected a code 0..4"),
    ):
        rc, err = _route(native, pts, kinds)
        assert rc == lib.NPC_ERR_RANGE and err == message


def test_reward_and_goal_touch_equal_python(native):
    ffi, lib = native
    rng = np.random.default_rng(1)
    py, rw, out = ProgressReward(0.01), ffi.new("npc_reward *"), ffi.new("double *")
    py.reset(20.0)
    assert lib.npc_reward_reset(rw, 0.01, 20.0) == 0
    for d in rng.uniform(0, 25, 200).tolist():
        touched = d < 1.0
        assert lib.npc_reward_step(rw, d, touched, out) == 0
        assert out[0] == py.step(d, touched)
    assert lib.npc_reward_step(rw, -1.0, 0, out) == lib.NPC_ERR_RANGE
    assert lib.npc_reward_reset(rw, math.nan, 1.0) == lib.NPC_ERR_RANGE
    goal = (5.0, 5.0, 1.0)
    for _ in range(500):
        a = tuple(rng.uniform([4, 4, -1.5], [6.5, 6.5, 2.5]).tolist())
        got = ffi.new("int32_t *")
        assert lib.npc_touches_goal(ffi.new("double[3]", a), ffi.new("double[3]", goal), 0.3, 1.8, got) == 0
        assert bool(got[0]) == touches_goal(a, goal, 0.3, 1.8)


def test_sampling_equals_python(native):
    """Seeded sampling draws the same commands in C as npc_sdk.runtime.sampling, and greedy takes the
    first most likely command."""
    from npc_sdk.runtime.sampling import CommandSampler

    ffi, lib = native
    rng = np.random.default_rng(4)
    for seed in (0, 7, 2**63 + 5, 2**64 - 1):
        s, py = ffi.new("npc_sampler *"), CommandSampler(seed)
        word, command = ffi.new("uint64_t *"), ffi.new("int32_t *")
        assert lib.npc_sampler_seed(s, seed) == 0
        assert [lib.npc_sampler_next(s, word) or word[0] for _ in range(5)] == [
            py.next_u64() for _ in range(5)
        ]
        for _ in range(300):
            p = rng.dirichlet(np.full(6, 0.3)).astype(np.float32)
            p[rng.integers(6)] = 0.0
            assert lib.npc_sample_command(s, ffi.from_buffer("float[]", p), 6, command) == 0
            assert command[0] == py.sample(p.tolist())
    tie = np.array([0.1, 0.4, 0.1, 0.4, 0.0, 0.0], np.float32)
    assert lib.npc_greedy_command(ffi.from_buffer("float[]", tie), 6, command) == 0
    assert command[0] == int(np.argmax(tie)) == 1
    bad = np.array([0.1, -0.4, 0.1, 0.4, 0.0, 0.0], np.float32)
    assert lib.npc_greedy_command(ffi.from_buffer("float[]", bad), 6, command) == lib.NPC_ERR_RANGE
    assert ffi.string(lib.npc_last_error()).startswith(b"npc_greedy_command: probability 1 is -0.4")
