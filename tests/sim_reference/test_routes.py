"""Routes in the reference sim: planned on the static scene, props they do not know, guided frames."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from npc_sdk.errors import InputError
from npc_sdk.runtime.contract import LINK_CODES, linear_offsets, linear_size
from npc_sdk.runtime.route import Route, RouteTracker, route_frame
from npc_sdk.sim_reference.astar_agent import AStarAgent
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.routes import link_kinds, place_props, plan_route, route_nodes
from npc_sdk.sim_reference.tasks import TRIP_DISTANCE, Task


@pytest.fixture(scope="module")
def env():
    return NavEnv("playground", difficulty="hard", route=True, route_props=3)


def test_a_route_runs_from_the_spawn_to_the_goal_with_its_links(env):
    g = env.walk_graph
    # Up the tall stairs of the playground (0.5 m risers: jumps) to their top, 2 m up.
    spawn, goal = (17.0, 15.0, 0.0), (23.75, 15.25, 2.0)
    nodes = route_nodes(g, spawn, goal)
    kinds = link_kinds(g, nodes)
    assert kinds.count(LINK_CODES["jump_up"]) == 4  # one per 0.5 m riser
    route = plan_route(g, spawn, goal)
    assert route.waypoints[0].tolist() == list(spawn) and route.waypoints[-1].tolist() == list(goal)
    assert (route.kinds == LINK_CODES["jump_up"]).sum() == 4
    assert len(route) < len(nodes)  # string-pulled: the walk on the flat keeps only its corners
    # Within the tolerance of the cells it was planned through.
    pts = np.array([g.position(n) for n in nodes])
    for p in route.waypoints[1:-1]:
        assert np.min(np.linalg.norm(pts - p, axis=1)) < 1e-9  # waypoints are cells of the path
    # Unreachable goal (none in the baked scene): the straight line.
    assert plan_route(g, spawn, (-5.0, -5.0, 0.0)).waypoints.tolist() == [list(spawn), [-5.0, -5.0, 0.0]]


def test_props_stand_on_the_route_and_leave_the_goal_reachable(env):
    g = env.walk_graph
    spawn, goal = (3.0, 12.0, 0.0), (37.0, 12.0, 0.0)
    nodes = route_nodes(g, spawn, goal)
    for seed in range(10):
        props = place_props(g, np.random.default_rng(seed), nodes, 3, spawn, goal)
        assert 1 <= len(props) <= 3
        for o in props:
            cx, cy = (o.x0 + o.x1) / 2, (o.y0 + o.y1) / 2
            assert min(math.dist((cx, cy), g.position(n)[:2]) for n in nodes) <= 0.3 * math.sqrt(2) + 1e-9
            assert math.dist((cx, cy), spawn[:2]) >= 3.0 and math.dist((cx, cy), goal[:2]) >= 3.0
            assert 0.6 <= o.x1 - o.x0 <= 1.6 and 1.0 <= o.top <= 2.0
        cost, _ = g.astar(nodes[0], nodes[-1], props)
        assert math.isfinite(cost)
    # The same seed, the same props.
    a = place_props(g, np.random.default_rng(4), nodes, 3, spawn, goal)
    assert a == place_props(g, np.random.default_rng(4), nodes, 3, spawn, goal)


def test_env_gives_route_guided_frames_and_the_route_ignores_the_props(env):
    obs, info = env.reset(seed=3)
    task = env.task
    assert (
        task.route is env.route and info["props"] == task.props and info["obstacles"] == len(task.obstacles)
    )
    assert obs["linear"].shape == (4 * linear_size(True, True),)
    # The route is the static scene's: the same as planning it without any obstacle.
    again = plan_route(env.walk_graph, task.spawn, task.goal)
    assert again.waypoints.tolist() == task.route.waypoints.tolist()
    # The frame's route part is the runtime's route_frame at the spawn.
    start = linear_size(True)
    tracker = RouteTracker(task.route, env.route_params)
    expected = route_frame(tracker.update(task.spawn), task.spawn, task.yaw, env.route_params)
    np.testing.assert_array_equal(obs["linear"][-linear_size(True, True) :][start:], expected)
    off = linear_offsets(True, True)["off_route"]
    assert obs["linear"][-linear_size(True, True) + off] == 0.0
    with pytest.raises(InputError, match="route_props needs route=True"):
        NavEnv("playground", route_props=2)


def test_on_off_route_the_env_plans_again_from_where_the_agent_stands_as_a_host_does():
    replanning = NavEnv("playground", difficulty="hard", route=True, route_props=3, route_replan=True)
    _, info = replanning.reset(seed=3)
    assert info["replans"] == 0
    task = replanning.task
    # A stale route 6 m beside the real one (more than OFF_ROUTE_DISTANCE, 3 m): off the route at once.
    beside = Route(task.route.waypoints + np.array([0.0, 6.0, 0.0]), task.route.kinds)
    stale = dataclasses.replace(task, route=beside)
    _, info = replanning.reset(options={"task": stale})
    assert info["off_route"] and replanning.route is beside
    obs, _, _, _, info = replanning.step(3)  # turn right: still off, and grounded
    c = replanning.body.controller
    assert info["off_route"] and info["replans"] == 1 and replanning.replans == 1
    new = replanning.route
    assert new is not beside
    planned = plan_route(replanning.walk_graph, (c.x, c.y, c.z), task.goal)
    assert new.waypoints.tolist() == planned.waypoints.tolist()
    assert replanning.tracker.route is new and replanning.replanned == [new]  # kept for the pictures
    # The next observation follows the new route: the runtime's route_frame on it, and on it again.
    obs, _, _, _, info = replanning.step(3)
    assert not info["off_route"] and info["replans"] == 1
    tracker = RouteTracker(new, replanning.route_params)
    expected = route_frame(tracker.update((c.x, c.y, c.z)), (c.x, c.y, c.z), c.yaw, replanning.route_params)
    np.testing.assert_array_equal(obs["linear"][-linear_size(True, True) :][linear_size(True) :], expected)
    # Without route_replan the stale route stays, off or not.
    keeping = NavEnv("playground", difficulty="hard", route=True, route_props=3)
    keeping.reset(options={"task": stale})
    for _ in range(3):
        _, _, _, _, info = keeping.step(3)
    assert info["off_route"] and info["replans"] == 0 and keeping.route is beside
    with pytest.raises(InputError, match="route_replan needs route=True"):
        NavEnv("playground", route_replan=True)


def test_a_star_that_knows_the_props_beats_the_stale_route():
    env = NavEnv("city", difficulty="hard", route=True, route_props=3)
    wins = {True: 0, False: 0}
    for knows in (True, False):
        for k in range(12):
            env.reset(seed=500 + k)
            agent = AStarAgent(env, knows_obstacles=knows)
            agent.reset()
            done, info = False, {}
            while not done:
                _, _, terminated, truncated, info = env.step(agent.act())
                done = terminated or truncated
            wins[knows] += info["success"]
    assert wins[True] == 12
    assert wins[False] <= 8  # the props on its route stop it in a third of the tasks or more


def test_trip_tasks_cross_the_city():
    env = NavEnv("city", difficulty="trip", route=True, route_props=3, max_decisions=20_000)
    obs, _ = env.reset(seed=1)
    task = env.task
    lo, hi = TRIP_DISTANCE
    assert task.difficulty == "trip" and lo <= math.dist(task.spawn[:2], task.goal[:2]) <= hi
    assert task.route.length >= lo
    # The time limit follows the path: 3 x its walking time plus 5 s, in decisions of 0.1 s.
    assert env.decision_limit == math.ceil(3.0 * task.shortest_path / (1.4 * 0.1) + 50)
    again, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs["linear"], again["linear"])  # seeded
    assert isinstance(env.task, Task) and env.task.goal == task.goal


def _two_doors() -> dict:
    """A 30 x 20 m yard cut by a wall at x = 15 with a door at y 4-5.5 and another at y 14-15.5."""

    def wall(y0, y1):
        return {"type": "wall", "footprint": [[15, y0], [15.5, y0], [15.5, y1], [15, y1]], "top": 3.0}

    return {
        "format": "npc-sdk/scene", "version": 1,
        "metadata": {"name": "two-doors", "size": [30, 20], "height": 5},
        "ground": {"z": 0},
        "objects": [wall(0, 4), wall(5.5, 14), wall(15.5, 20)],
        "spawns": [{"min": [2, 2], "max": [8, 8]}],
    }  # fmt: skip


def test_blocked_on_the_route_the_env_plans_around_the_place_as_a_host_does():
    """A crate fills the near door, which the route takes: the agent pressed against it is blocked,
    and the env's new route goes through the other door, around the blocked place."""
    from npc_sdk.runtime.contract import BLOCKED_RADIUS
    from npc_sdk.sim_reference.scene import parse_scene
    from npc_sdk.sim_reference.world import Obstacle

    scene = parse_scene(_two_doors())
    env = NavEnv(scene, difficulty="hard", route=True, route_replan=True, cache=False)
    g = env.walk_graph
    spawn, goal = (5.25, 4.75, 0.0), (25.25, 4.75, 0.0)
    route = plan_route(g, spawn, goal)
    assert max(route.waypoints[:, 1]) < 6.0  # through the near door
    crate = Obstacle(14.6, 3.9, 16.0, 5.6, 0.0, 1.5)
    task = Task("hard", spawn, 0.0, goal, 40.0, (crate,), route, props=1)
    env.reset(options={"task": task})
    follower = AStarAgent(env, knows_obstacles=False, replan_after=10**6)  # walks the stale route
    follower.reset()
    info, steps = {}, 0
    while not info.get("blocked_replans") and steps < 400:
        _, _, _, _, info = env.step(follower.act())
        steps += 1
    assert info["blocked_replans"] == 1 and info["replans"] >= 1
    (place,) = env.blocked_places
    assert math.dist(place[:2], (14.6, 4.75)) < 2.0  # before the crate
    new = env.route
    assert new is env.replanned[-1] and max(new.waypoints[:, 1]) > 14.0  # through the far door
    start = new.waypoints[0]
    for a, b in zip(new.waypoints[:-1], new.waypoints[1:], strict=True):
        for t in np.linspace(0, 1, 20):  # away from the place, but for the way out of it
            p = a + t * (b - a)
            assert math.dist(p[:2], place[:2]) >= BLOCKED_RADIUS - 0.5 or math.dist(p[:2], start[:2]) < 1.5
    # No other way: the route through the place is still the answer (an area cost, not a wall).
    only = plan_route(g, spawn, goal, avoid=((15.25, 4.75, 0.0), (15.25, 14.75, 0.0)))
    assert only.waypoints[-1].tolist() == list(goal) and len(only) >= 2


@pytest.mark.parametrize("layout", ["choke", "cluster", "wall", "mixed", "choke_cluster", "block", "any"])
def test_prop_layouts_stand_where_they_hurt_and_leave_a_way_for_the_body(layout):
    """Each layout places its boxes on or beside the route's cells, the goal still reachable around
    them with the body's width, the detour bounded; ``cluster`` and ``block`` boxes touch; ``block``
    shuts the route's way there (the path around no longer passes it); ``any`` draws clusters among its
    kinds; codes are drawn as asked."""
    from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME as CODE
    from npc_sdk.sim_reference.routes import DETOUR_MAX

    env = NavEnv("rooms:2", difficulty="hard", route=True, route_props=3, prop_layout=layout,
                 prop_codes=("obstacle", "wall"), cache=False)  # fmt: skip
    g = env.walk_graph
    codes, placed, clustered = set(), 0, 0
    for seed in range(6):
        env.reset(seed=seed)
        t = env.task
        props = t.obstacles[len(t.obstacles) - t.props :]
        placed += len(props)
        nodes = route_nodes(g, t.spawn, t.goal)
        base, _ = g.astar(nodes[0], nodes[-1])
        cost, around = g.astar(nodes[0], nodes[-1], t.obstacles)
        assert base <= cost <= base + DETOUR_MAX + 1e-6
        pts = np.array([g.position(n) for n in nodes])
        for o in props:
            codes.add(o.code)
            cx, cy = (o.x0 + o.x1) / 2, (o.y0 + o.y1) / 2
            assert np.min(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)) < 3.0  # at the route
            assert math.dist((cx, cy), t.spawn[:2]) >= 3.0 and math.dist((cx, cy), t.goal[:2]) >= 3.0
        touching = any(
            a.x0 <= b.x1 + 0.03 and b.x0 <= a.x1 + 0.03 and a.y0 <= b.y1 + 0.03 and b.y0 <= a.y1 + 0.03
            for i, a in enumerate(props)
            for b in props[i + 1 :]
        )
        if layout in ("cluster", "block") and len(props) >= 2:
            assert touching
        clustered += touching
        if layout == "block":
            assert t.props >= 2  # only tasks whose way a cluster shuts
            c = (np.mean([(o.x0 + o.x1) / 2 for o in props]), np.mean([(o.y0 + o.y1) / 2 for o in props]))
            assert min(math.dist(g.position(n)[:2], c) for n in around) > 0.9
    assert placed >= 6
    assert codes <= {CODE["obstacle"], CODE["wall"]} and len(codes) == 2
    if layout == "any":
        assert clustered >= 1  # its cluster and block kinds are drawn too


def test_props_in_choke_points_stand_in_doorways_and_at_stair_feet():
    from npc_sdk.sim_reference.routes import _choke_points, _path_arrays

    env = NavEnv("rooms:2", difficulty="hard", route=True, cache=False)
    g = env.walk_graph
    narrow_or_foot = 0
    for seed in range(5):
        env.reset(seed=seed)
        nodes = route_nodes(g, env.task.spawn, env.task.goal)
        pts, _ = _path_arrays(g, nodes)
        chokes = _choke_points(g, pts)
        assert 0 < len(chokes) < len(nodes)
        narrow_or_foot += len(chokes)
        props = place_props(g, np.random.default_rng(seed), nodes, 3, env.task.spawn, env.task.goal,
                            layout="choke")  # fmt: skip
        for o in props:
            c = ((o.x0 + o.x1) / 2, (o.y0 + o.y1) / 2)
            assert min(math.dist(c, pts[i, :2]) for i in chokes) < 0.5
    assert narrow_or_foot > 10
    with pytest.raises(ValueError, match="prop layout 'heap'"):
        place_props(g, np.random.default_rng(0), nodes, 3, env.task.spawn, env.task.goal, layout="heap")
