"""The A* baseline: the planner agrees with Dijkstra, the follower reaches goals through the six commands."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from npc_sdk.runtime.contract import COMMAND_CODES
from npc_sdk.sim_reference.astar_agent import SMOOTH_SPACING, SMOOTH_TOLERANCE, AStarAgent, string_pulled
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.navgraph import WalkGraph
from npc_sdk.sim_reference.scene import load_scene
from npc_sdk.sim_reference.world import World


@pytest.fixture(scope="module")
def graph() -> WalkGraph:
    return WalkGraph.from_world(World.from_scene(load_scene("playground"), cache=False))


@pytest.fixture(scope="module")
def city() -> NavEnv:
    return NavEnv("city", random_obstacles=8)


def test_astar_costs_equal_dijkstra(graph):
    rng = np.random.default_rng(3)
    reached, _ = graph.search(graph.node_at(3.25, 3.25, 0.0)).reached()
    for start, goal in rng.choice(reached, size=(25, 2)):
        cost, path = graph.astar(int(start), int(goal))
        full = graph.search(int(start))
        assert cost == pytest.approx(full.cost(int(goal)), abs=1e-9)
        assert path[0] == start and path[-1] == goal
        assert graph.path_length(path) >= math.dist(graph.position(start), graph.position(goal)) - 1e-9


def test_distance_to_goal_field_equals_astar_from_every_node(graph):
    """search_to searches the reversed edges: a drop is one way, so the field is not a search from
    the goal; each node's cost must equal A* from that node to the goal."""
    rng = np.random.default_rng(5)
    reached, _ = graph.search(graph.node_at(3.25, 3.25, 0.0)).reached()
    levels = np.array([graph.unravel(int(n))[0] for n in reached])
    goals = [*rng.choice(reached[levels > 0], 3), *rng.choice(reached[levels == 0], 2)]
    asymmetric = 0
    for goal in goals:
        field = graph.search_to(int(goal), margin=100.0)
        assert field.cost(int(goal)) == 0.0
        for start in rng.choice(reached, 20):
            cost, _ = graph.astar(int(start), int(goal))
            assert field.cost(int(start)) == pytest.approx(cost, abs=1e-9)
            asymmetric += not math.isclose(cost, graph.search(int(goal)).cost(int(start)), abs_tol=1e-9)
            if math.isfinite(cost):  # its parents walk a path of that cost to the goal
                node, walked = int(start), 0.0
                while node != goal:
                    nxt = int(field._global(np.array([field.parent[field._local(node)]]))[0])
                    walked += field.cost(node) - field.cost(nxt)
                    node = nxt
                assert walked == pytest.approx(cost, abs=1e-6)
    assert asymmetric > 0  # roof goals: climbing up costs more than dropping down


def test_astar_unreachable_and_obstacles(graph):
    from npc_sdk.sim_reference.world import Obstacle

    inside = graph.nearest_node(10.15, 5.0, 3.0)  # the wall's top is a surface, but nothing leads up
    cost, path = graph.astar(graph.node_at(3.25, 3.25, 0.0), inside)
    assert cost == math.inf and path == []
    a, b = graph.node_at(2.25, 5.25, 0.0), graph.node_at(7.75, 5.25, 0.0)
    free, _ = graph.astar(a, b)
    box = (Obstacle(4.0, 3.0, 6.0, 8.0, 0.0, 2.0),)
    around, path = graph.astar(a, b, box)
    assert free == pytest.approx(5.5) and around > free
    assert not any(4.0 < graph.position(n)[0] < 6.0 and 3.0 < graph.position(n)[1] < 8.0 for n in path)


def test_ledge_cost_keeps_paths_off_edges(graph):
    # Along the 4 m walkway (2 m wide): with an edge cost the path keeps to the cells off both edges.
    a, b = graph.node_at(6.25, 21.25, 4.0), graph.node_at(30.25, 20.75, 4.0)
    plain, _ = graph.astar(a, b)
    cost, eroded = graph.astar(a, b, edge_cost=2.0)
    ys = [graph.position(n)[1] for n in eroded[2:-2]]
    assert all(20.5 < y < 21.5 for y in ys) and plain <= cost < math.inf


def test_nearest_node_at_a_ledge(graph):
    # Feet at ground level with the centre over the wall's cell: the nearest ground node is beside it.
    node = graph.nearest_node(10.15, 5.0, 0.0)
    x, _, z = graph.position(node)
    assert z == 0.0 and abs(x - 10.15) <= 0.75 and graph.node_at(10.15, 5.0, 0.0) is None


def _play(env, agent, seed, difficulty):
    env.reset(seed=seed, options={"difficulty": difficulty})
    agent.reset()
    done, info, commands = False, {}, []
    while not done:
        a = agent.act()
        commands.append(a)
        _, _, term, trunc, info = env.step(a)
        done = term or trunc
    return info, commands


def test_follower_reaches_playground_goals_with_jumps():
    env = NavEnv("playground", max_decisions=400)
    agent = AStarAgent(env)
    results = [_play(env, agent, s, "hard") for s in range(12)]
    assert sum(info["success"] for info, _ in results) >= 11
    assert any(5 in cmds for _, cmds in results)  # some paths need a jump forward (0.5 m risers)


def test_follower_on_city_hard_tasks_with_obstacles(city):
    agent = AStarAgent(city)
    wins = [_play(city, agent, 500 + s, "hard")[0]["success"] for s in range(12)]
    assert sum(wins) >= 11


def test_follower_is_deterministic(city):
    agent = AStarAgent(city)
    a = _play(city, agent, 77, "hard")
    b = _play(city, agent, 77, "hard")
    assert a[1] == b[1] and a[0]["path_length"] == b[0]["path_length"]


def test_field_teacher_labels_any_state_and_reaches_hard_goals():
    """The teacher mode: one distance-to-goal field per episode (with the follower's ledge cost, so
    its costs are A*'s), then the command A* would send from wherever the character stands. The
    learner's detours (a random command one decision in five) may take longer than the test phase's
    500-decision cap: 800 here."""
    env = NavEnv("city", max_decisions=800)
    teacher = AStarAgent(env, field=True)
    rng = np.random.default_rng(0)
    wins, airborne, detoured = 0, 0, 0
    for k in range(4):
        env.reset(seed=500 + k, options={"difficulty": "hard"})
        teacher.reset()
        g, c = env.walk_graph, env.body.controller
        start, goal = g.nearest_node(c.x, c.y, c.z), g.node_at(*env.task.goal)
        cost, _ = g.astar(start, goal, edge_cost=teacher.edge_cost)
        assert teacher.planned_cost == pytest.approx(cost, abs=1e-6)
        done = False
        while not done:
            label = teacher.label()
            if label is None:
                assert not c.grounded
                airborne += 1
                label = 0
            elif k % 2 and rng.random() < 0.2:  # a learner's detours: the labels must bring it back
                label = int(rng.integers(6))
                detoured += 1
            _, _, terminated, truncated, info = env.step(label)
            done = terminated or truncated
        wins += info["success"]
    assert wins == 4 and airborne > 0 and detoured > 0
    # Where the field does not reach (a state out of its window), no path: it turns on the spot.
    env.reset(seed=500, options={"difficulty": "hard"})
    teacher.reset()
    teacher._to_goal = None
    assert teacher.label() == COMMAND_CODES["turn_left"] and len(teacher.path) == 0


def test_string_pulled_path_keeps_corners_slopes_and_jumps():
    # A staircase of cells on the flat, a ramp cell, a jump, then another staircase.
    path = np.array(
        [
            *([0, 0, 0], [0.5, 0, 0], [1, 0.5, 0], [1.5, 0.5, 0], [2, 1, 0], [2.5, 1, 0.3]),
            *([3, 1, 0.6], [3.5, 1, 0.6], [4, 1.5, 0.6], [4.5, 1.5, 0.6], [5, 2, 0.6]),
        ],
        float,
    )
    jumps = np.zeros(len(path) - 1, bool)
    jumps[5] = True  # (2.5, 1, 0.3) -> (3, 1, 0.6)
    pts, flags = string_pulled(path, jumps)
    assert len(flags) == len(pts) - 1
    np.testing.assert_array_equal(pts[0], path[0])
    np.testing.assert_array_equal(pts[-1], path[-1])
    # The ramp link and the jump keep their cells; the jump is still the link between them.
    k = next(i for i in range(len(pts)) if np.allclose(pts[i], path[5]))
    np.testing.assert_array_equal(pts[k - 1], path[4])
    np.testing.assert_array_equal(pts[k + 1], path[6])
    assert flags[k] and flags.sum() == 1
    # Flat runs: every cell within the tolerance of the new polyline, waypoints at most 0.5 m apart.
    steps = np.hypot(*np.diff(pts[:, :2], axis=0).T)
    assert steps.max() <= SMOOTH_SPACING + 1e-9
    for cell in path:
        near = min(_segment_distance(cell, a, b) for a, b in itertools.pairwise(pts))
        assert near <= SMOOTH_TOLERANCE + 1e-9
    # The pure pursuit's headings: the staircase turns at every cell, the pulled path at its corners.
    assert _heading_changes(pts[: k - 1]) < _heading_changes(path[:5])


def _segment_distance(p, a, b) -> float:
    d = b - a
    t = 0.0 if not d @ d else float(np.clip((p - a) @ d / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * d)))


def _heading_changes(pts) -> int:
    h = np.arctan2(*np.diff(pts[:, :2], axis=0).T[::-1])
    return int((np.abs(np.diff(h)) > 1e-6).sum())


def test_smoothed_follower_reaches_city_goals(city):
    agent = AStarAgent(city, smooth=True)
    wins = [_play(city, agent, 500 + s, "hard")[0]["success"] for s in range(12)]
    assert sum(wins) >= 11


def test_route_weight_pulls_the_field_to_the_route(graph):
    """With a route that bends away from the straight line, the field's path from the start bends
    towards it (the route's bend costs 3 m more to walk, so it is met halfway), and a node on the
    route costs no more than its walk."""
    a, b = graph.node_at(2.25, 5.25, 0.0), graph.node_at(7.75, 5.25, 0.0)
    route = np.array([[2.25, 5.25, 0.0], [5.25, 8.25, 0.0], [7.75, 5.25, 0.0]])
    plain = graph.search_to(b, (a,), margin=20.0)
    kept = graph.search_to(b, (a,), margin=20.0, route=route, route_weight=0.5)
    ys_plain = [graph.position(n)[1] for n in plain.path(a)]
    ys_kept = [graph.position(n)[1] for n in kept.path(a)]
    assert max(ys_plain) == 5.25 and plain.cost(a) == pytest.approx(5.5)
    assert max(ys_kept) >= 6.75 and plain.cost(a) < kept.cost(a) < plain.cost(a) + 3.0
    on_route = graph.node_at(4.25, 7.25, 0.0)  # on the route's first leg, 3 cells from b's leg
    assert kept.cost(on_route) <= plain.cost(on_route) + 0.5 * 0.5 * 10  # the way back to the route only


def test_route_teacher_keeps_to_the_route_and_follows_a_new_one():
    """The teacher with a route weight: its own episodes stay close to the route it was given (props
    aside), and when the host plans a new route it keeps to that one."""
    from npc_sdk.sim_reference.routes import plan_route

    env = NavEnv("city", route=True, route_props=3)
    teacher = AStarAgent(env, field=True, route_weight=0.5)
    wins, offsets = 0, []
    for k in range(4):
        env.reset(seed=600 + k, options={"difficulty": "hard"})
        teacher.reset()
        done = False
        while not done:
            label = teacher.label()
            c = env.body.controller
            offsets.append(math.dist(env.route_features.target[:2], (c.x, c.y)))
            _, _, term, trunc, info = env.step(COMMAND_CODES["forward"] if label is None else label)
            done = term or trunc
        wins += info["success"]
    assert wins >= 3
    assert np.median(offsets) <= 1.3  # the lookahead target 1 m on: the feet stay on the route
    env.reset(seed=600, options={"difficulty": "hard"})
    teacher.reset()
    first = teacher._to_goal
    c = env.body.controller
    env.route = plan_route(env.walk_graph, (c.x, c.y, c.z), env.task.goal)
    teacher.label()
    assert teacher._to_goal is not first and teacher._field_route is env.route
