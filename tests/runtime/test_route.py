"""Level 0 in the runtime: routes, progress tracking, the route fields of a guided frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from npc_sdk.errors import ContractError, InputError
from npc_sdk.runtime import contract
from npc_sdk.runtime.contract import LINK_CODES, NUM_LINK_KINDS, ROUTE_FIELDS, linear_offsets, linear_size
from npc_sdk.runtime.route import Route, RouteParams, RouteTracker, route_frame

WALK, STEP_UP, JUMP_UP, DROP, GAP = (LINK_CODES[k] for k in contract.LINK_KINDS)


def l_route() -> Route:
    """10 m east, a 1 m jump up onto a roof, then 6 m north on the roof."""
    return Route(
        [(0, 0, 0), (10, 0, 0), (11, 0, 1), (11, 6, 1)],
        ["walk", "walk", "jump_up", "walk"],
    )


def test_route_validates_its_input():
    with pytest.raises(InputError, match=r"shape \(1, 3\), expected \(M, 3\) with M >= 2"):
        Route([(0, 0, 0)])
    with pytest.raises(InputError, match=r"route waypoint 1 is .*nan.*expected finite"):
        Route([(0, 0, 0), (1, float("nan"), 0)])
    with pytest.raises(InputError, match="3 waypoints and 2 link kinds"):
        Route([(0, 0, 0), (1, 0, 0), (2, 0, 0)], ["walk", "walk"])
    with pytest.raises(InputError, match="route link kind 1 is 'climb', expected one of walk, step_up"):
        Route([(0, 0, 0), (1, 0, 0)], ["walk", "climb"])
    with pytest.raises(InputError, match=r"route link kind 1 is 7, expected a link kind code 0\.\.4"):
        Route([(0, 0, 0), (1, 0, 0)], [0, 7])
    with pytest.raises(InputError, match="expected a list of"):
        Route("abc")
    r = Route([(0, 0, 0), (3, 4, 0)], [JUMP_UP, DROP])
    assert r.kinds.tolist() == [WALK, DROP]  # the first waypoint has no link into it
    assert r.length == 5.0 and r.cumulative.tolist() == [0.0, 5.0]


def test_progress_lookahead_and_the_next_link():
    r = l_route()
    tr = RouteTracker(r)
    f = tr.update((2.0, 0.4, 0.0))
    assert f.segment == 0 and f.progress == pytest.approx(2.0)
    assert f.target == pytest.approx((3.0, 0.0, 0.0))  # 1 m on along the route
    assert f.next_kind == JUMP_UP and f.next_distance == pytest.approx(8.0)
    assert f.next_end == (11.0, 0.0, 1.0)
    assert f.remaining == pytest.approx(r.length - 2.0)
    assert not f.off_route
    # Near the take-off the lookahead stops at the jump's start.
    f = tr.update((9.5, 0.0, 0.0))
    assert f.target == pytest.approx((10.0, 0.0, 0.0))
    assert f.next_distance == pytest.approx(0.5)
    # On the jump link: head for the landing.
    f = tr.update((10.3, 0.0, 0.0))
    assert f.segment == 1 and f.target == (11.0, 0.0, 1.0) and f.next_kind == JUMP_UP
    assert f.next_distance == 0.0
    # Landed on the roof: the progress is on the roof's segment, nothing special ahead.
    f = tr.update((11.0, 1.0, 1.0))
    assert f.segment == 2 and f.target == pytest.approx((11.0, 2.0, 1.0))
    assert f.next_kind == WALK and f.next_distance == RouteParams().link_horizon
    assert f.next_end == f.target


def test_a_missed_jump_goes_back_to_the_take_off_and_the_floor_counts():
    r = l_route()
    tr = RouteTracker(r)
    tr.update((11.0, 2.0, 1.0))
    # Fallen off below the roof, 2 m along it: the roof's segment is 1 m up, the ground's segment
    # nearer in height; the tracker matches the ground and the jump again.
    f = tr.update((10.2, 0.5, 0.0))
    assert f.segment in (0, 1) and f.next_kind == JUMP_UP
    assert not f.off_route


def test_off_route_beside_or_below():
    r = l_route()
    tr = RouteTracker(r)
    assert not tr.update((5.0, 2.9, 0.0)).off_route
    assert tr.update((5.0, 3.5, 0.0)).off_route
    # Far away: the whole route is searched, the nearest segment wins.
    f = tr.update((11.5, 5.0, 1.0))
    assert f.segment == 2 and not f.off_route
    assert tr.update((11.0, 5.0, -1.0)).off_route  # 2 m below the roof's segment


def test_params_from_metadata():
    assert RouteParams.from_dict(RouteParams().to_dict()) == RouteParams()
    with pytest.raises(ContractError, match=r"m.onnx: metadata route.radius: unknown field"):
        RouteParams.from_dict({"radius": 1}, file="m.onnx")
    with pytest.raises(ContractError, match="route parameter lookahead is -1, expected metres"):
        RouteParams.from_dict({"lookahead": -1})
    with pytest.raises(ContractError, match="expected an object"):
        RouteParams.from_dict([1, 2])


def test_route_frame_fields_in_the_agents_frame():
    r = l_route()
    tr = RouteTracker(r)
    pos = (2.0, 0.0, 0.0)
    # Facing north (+y): the target 2 m east is to the right.
    f = route_frame(tr.update(pos), pos, math.pi / 2)
    assert f.dtype == np.float32 and f.shape == (sum(x.size for x in ROUTE_FIELDS),)
    start = linear_size(True)  # the route fields follow L_t
    off = {f.name: linear_offsets(True, True)[f.name] - start for f in ROUTE_FIELDS}
    d = f[off["route_direction"] : off["route_direction"] + 3]
    assert d == pytest.approx([0.0, -1.0, 0.0], abs=1e-6)
    assert f[off["route_distance"]] == pytest.approx(1.0 / RouteParams().distance_scale)
    assert f[off["route_height"]] == 0.0
    kind = f[off["next_link"] : off["next_link"] + NUM_LINK_KINDS]
    assert kind.tolist() == [0, 0, 1, 0, 0]
    assert f[off["next_link_distance"]] == pytest.approx(0.8)
    b = f[off["next_link_bearing"] : off["next_link_bearing"] + 2]
    assert b == pytest.approx([0.0, -1.0], abs=1e-6)
    assert f[off["next_link_reach"]] == 1.0  # 9 m away, capped
    assert f[off["route_remaining"]] == pytest.approx((r.length - 2.0) / 100.0)
    assert f[off["off_route"]] == 0.0


def test_simplified_keeps_links_and_stays_close():
    xs = np.arange(0, 10.5, 0.5)
    pts = [(x, 0.02 * math.sin(x), 0.0) for x in xs] + [(10.0, 0.5, 1.0), (10.0, 1.0, 1.0), (10.0, 3.0, 1.0)]
    kinds = ["walk"] * len(xs) + ["jump_up", "walk", "walk"]
    r = Route(pts, kinds)
    s = r.simplified(0.25)
    assert len(s) == 4  # start, take-off, landing, end
    assert s.kinds.tolist() == [WALK, WALK, JUMP_UP, WALK]
    assert s.waypoints[1] == pytest.approx((10.0, 0.02 * math.sin(10.0), 0.0))
    assert abs(s.length - r.length) < 0.05


@given(
    st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(0, 10)), min_size=2, max_size=12),
    st.lists(st.tuples(st.floats(-60, 60), st.floats(-60, 60), st.floats(-2, 12)), min_size=1, max_size=8),
)
def test_tracker_features_are_finite_and_in_range(points, positions):
    r = Route(points, [WALK] + [i % NUM_LINK_KINDS for i in range(1, len(points))])
    tr = RouteTracker(r)
    for p in positions:
        f = tr.update(p)
        assert 0 <= f.segment < len(points) - 1
        assert -1e-9 <= f.progress <= r.length + 1e-9
        assert 0 <= f.remaining <= r.length + 1e-9
        frame = route_frame(f, p, 0.7)
        assert np.isfinite(frame).all() and (np.abs(frame) <= 1.0 + 1e-6).all()
        assert frame[5 : 5 + NUM_LINK_KINDS].sum() == 1.0


def test_goal_horizon_gives_the_route_goal():
    """Past ROUTE_GOAL_HORIZON of route, the goal fields look at the point that far on along it, and
    s_t counts the route to it; nearer, the goal itself (contract 1.2)."""
    r = Route([(0, 0, 0), (0, 30, 0), (60, 30, 0)])  # 90 m: north, then east
    params = RouteParams()
    assert params.goal_horizon == contract.ROUTE_GOAL_HORIZON == 40.0
    off = linear_offsets(True, True)["route_remaining"] - linear_size(True)
    tr = RouteTracker(r, params)
    f = tr.update((0.0, 0.0, 0.0))
    assert f.goal == pytest.approx((10.0, 30.0, 0.0)) and f.remaining == pytest.approx(90.0)
    assert route_frame(f, (0.0, 0.0, 0.0), 0.0, params)[off] == pytest.approx(0.4)  # 40 m, not 90
    f = tr.update((5.0, 29.0, 0.0))  # 35 m along: the route goal moves on with the NPC
    assert f.goal == pytest.approx((45.0, 30.0, 0.0))  # 75 m along
    f = tr.update((25.0, 30.0, 0.0))  # 55 m along, 35 m left: the goal itself
    assert f.goal is None and f.remaining == pytest.approx(35.0)
    assert route_frame(f, (25.0, 30.0, 0.0), 0.0, params)[off] == pytest.approx(0.35)
    # A horizon of 0 (a contract 1.1 model's route metadata has none) keeps the goal itself.
    old = RouteParams.from_dict({k: v for k, v in params.to_dict().items() if k != "goal_horizon"})
    assert old.goal_horizon == 0.0
    f = RouteTracker(r, old).update((0.0, 0.0, 0.0))
    assert f.goal is None and route_frame(f, (0.0, 0.0, 0.0), 0.0, old)[off] == pytest.approx(0.9)
    with pytest.raises(ContractError, match=r"goal_horizon is -1, expected metres in \[0, 1000\]"):
        RouteParams.from_dict({"goal_horizon": -1})


def test_a_stall_on_the_route_is_blocked_until_progress_or_a_new_route():
    """Less than BLOCKED_PROGRESS metres in BLOCKED_SECONDS while on the route: blocked, at the route's
    point BLOCKED_AHEAD on; progress or a new route clears it, off the route it never fires."""
    r = Route([(0, 0, 0), (20, 0, 0)])
    tr = RouteTracker(r)
    dt = 0.1
    assert not tr.update((2.0, 0.2, 0.0), dt).blocked  # the first update anchors the timer
    states = []
    for k in range(1, 45):  # pressed against a prop: 0.2 m of progress in 4.4 s
        f = tr.update((2.0 + 0.2 * k / 44, 0.2, 0.0), dt)
        states.append(f.blocked)
    first = states.index(True)
    assert first + 1 == round(contract.BLOCKED_SECONDS / dt)  # the 40th update after the anchor
    assert all(states[first:])
    assert f.blocked_at == pytest.approx((2.2 + contract.BLOCKED_AHEAD, 0.0, 0.0))
    f = tr.update((2.0 + contract.BLOCKED_PROGRESS + 0.01, 0.2, 0.0), dt)  # got past it
    assert not f.blocked and f.blocked_at is None and tr.stalled == 0.0
    for _ in range(60):  # standing still, far beside the route: off_route, never blocked
        f = tr.update((10.0, 5.0, 0.0), dt)
        assert f.off_route and not f.blocked
    for _ in range(60):  # back on it and still: blocked again, then a new route starts the timer
        f = tr.update((10.0, 0.5, 0.0), dt)
    assert f.blocked
    tr.reset(Route([(10, 0, 0), (10, 20, 0)]))
    assert not tr.update((10.0, 0.5, 0.0), dt).blocked and tr.stalled == 0.0


def test_without_elapsed_time_nothing_blocks_and_bad_rules_are_refused():
    tr = RouteTracker(Route([(0, 0, 0), (20, 0, 0)]))
    assert not any(tr.update((1.0, 0.0, 0.0)).blocked for _ in range(100))
    with pytest.raises(InputError, match=r"elapsed is -1\.0, expected seconds in \[0, 1000\]"):
        tr.update((1.0, 0.0, 0.0), -1.0)
    with pytest.raises(InputError, match="blocked_seconds is 0, expected a number in"):
        RouteTracker(Route([(0, 0, 0), (1, 0, 0)]), blocked_seconds=0)
    quick = RouteTracker(Route([(0, 0, 0), (20, 0, 0)]), blocked_seconds=1.0, blocked_progress=2.0)
    fs = [quick.update((1.0 + 0.1 * k, 0.0, 0.0), 0.25) for k in range(6)]
    assert [f.blocked for f in fs] == [False, False, False, False, True, True]
