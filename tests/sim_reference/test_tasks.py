"""The walkable graph and the task sampler: distances, reachability, jump links, obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME as CODE
from npc_sdk.sim_reference.navgraph import WalkGraph
from npc_sdk.sim_reference.scene import load_scene
from npc_sdk.sim_reference.tasks import TaskSampler
from npc_sdk.sim_reference.world import World


@pytest.fixture(scope="module")
def graph() -> WalkGraph:
    return WalkGraph.from_world(World.from_scene(load_scene("playground"), cache=False))


def test_surfaces_and_headroom(graph):
    hf = graph.world.heightfield
    ix, iy = hf.cell_of(8.2, 21.1)  # under the 4 m walkway: both floors are walkable
    assert graph.heights[0, iy, ix] == 0.0 and graph.heights[1, iy, ix] == pytest.approx(4.0)
    ix, iy = hf.cell_of(10.1, 5.0)  # the wall: no ground, its top (3 m) has headroom
    assert math.isnan(graph.heights[0, iy, ix]) and graph.codes[1, iy, ix] == CODE["wall"]


def _cost(graph, a, b):
    result = graph.search(graph.node_at(*a))
    goal = graph.node_at(*b)
    return result.cost(goal), result.path(goal)


def test_walk_and_jump_links(graph):
    d, path = _cost(graph, (12.25, 3.25, 0.0), (15.25, 3.25, 0.25))  # onto the 0.25 m step: walking
    assert d == pytest.approx(3.0) and len(path) == 7
    d, _ = _cost(graph, (12.25, 7.25, 0.0), (15.25, 7.25, 0.5))  # onto the 0.5 m ledge: one jump
    assert d == pytest.approx(3.0 + graph.jump_penalty)
    d, _ = _cost(graph, (18.25, 11.25, 0.0), (24.75, 11.25, 1.25))  # walkable stairs
    assert d == pytest.approx(6.5)
    d, _ = _cost(graph, (18.25, 15.25, 0.0), (23.75, 15.25, 2.0))  # 0.5 m risers: a jump per step
    assert d == pytest.approx(5.5 + 4 * graph.jump_penalty)
    # The deck (2 m) is reached by the ramp, not by a jump from the ground beside it.
    d, path = _cost(graph, (27.25, 6.75, 0.0), (29.25, 6.75, 2.0))
    assert d > 10.0 and any(20 < graph.position(n)[0] < 28 and graph.position(n)[2] > 0.5 for n in path)


def test_diagonal_walks_without_cutting_corners(graph):
    d, _ = _cost(graph, (2.25, 2.25, 0.0), (4.25, 4.25, 0.0))
    assert d == pytest.approx(4 * 0.5 * math.sqrt(2))
    # Past the wall's end at (10..10.3, 12): no diagonal across the wall's corner cell.
    d, _ = _cost(graph, (9.75, 11.75, 0.0), (10.75, 12.25, 0.0))
    assert d > math.hypot(1.0, 0.5)


def test_windowed_search_matches_the_full_search(graph):
    start = graph.node_at(12.25, 7.25, 0.0)
    full = graph.search(start)
    near = graph.search(start, max_cost=6.0)
    nodes, costs = near.reached()
    assert nodes.size > 50 and costs.max() <= 6.0
    for n, c in zip(nodes, costs, strict=True):
        assert full.cost(int(n)) == pytest.approx(c)
    path = near.path(int(nodes[int(np.argmax(costs))]))
    assert path[0] == start and len(path) >= 2


def test_walls_cut_the_graph(graph):
    d, _ = _cost(graph, (9.25, 5.25, 0.0), (11.25, 5.25, 0.0))
    assert d > 2.0 + 6.0  # around the wall's end at y = 12 or 2


def test_sampler_distances_and_reachability(graph):
    s = TaskSampler(graph)
    rng = np.random.default_rng(5)
    for _ in range(15):
        t = s.sample(rng, "easy")
        assert 1.5 <= math.dist(t.spawn, t.goal) <= 4.5
        assert math.isfinite(t.shortest_path) and t.shortest_path >= math.dist(t.spawn[:2], t.goal[:2]) - 1e-9
        assert t.spawn[2] == 0.0
        t = s.sample(rng, "hard")
        assert math.dist(t.spawn, t.goal) <= 30.0 and t.goal[2] > 0.0
        level, ix, iy = graph.unravel(graph.node_at(*t.goal))
        assert graph.codes[level, iy, ix] in (CODE["building"], CODE["platform"], CODE["stairs"])


def test_sampler_is_seeded_and_obstacles_keep_the_goal_reachable(graph):
    s = TaskSampler(graph, obstacles=5)
    a = [s.sample(np.random.default_rng(9), "hard") for _ in range(2)]
    assert a[0] == a[1]
    rng = np.random.default_rng(3)
    for _ in range(5):
        t = s.sample(rng, "hard")
        assert len(t.obstacles) == 5
        result = graph.search(graph.node_at(*t.spawn), obstacles=t.obstacles)
        goal = graph.node_at(*t.goal)
        assert math.isfinite(result.cost(goal)) and result.cost(goal) <= s.hard_max_path
        # The task's shortest path is the length (m) of that cheapest path, through the cell centres.
        assert graph.path_length(result.path(goal)) == pytest.approx(t.shortest_path)
        for o in t.obstacles:
            assert math.dist(((o.x0 + o.x1) / 2, (o.y0 + o.y1) / 2), t.spawn[:2]) >= 2.0


def test_bad_difficulty(graph):
    from npc_sdk.errors import NpcSdkError

    with pytest.raises(NpcSdkError, match="difficulty 'medium'"):
        TaskSampler(graph).sample(np.random.default_rng(0), "medium")


def test_no_side_steps_onto_a_slope_steeper_than_the_body_width_allows(graph):
    # The playground ramp rises 0.125 m per cell along +x from x = 20. From the ground beside it, a
    # side step onto its 0.19 m cell would meet 0.31 m a cell further up (past the 0.27 m step the
    # graph allows): not a link. Onto its 0.06 m cell (0.19 m beside) it is a plain step.
    d, _ = _cost(graph, (20.25, 1.75, 0.0), (20.25, 2.25, 0.0625))
    assert d == pytest.approx(0.5)
    d, _ = _cost(graph, (20.75, 1.75, 0.0), (20.75, 2.25, 0.1875))
    assert d > 0.5


def test_easy_goals_on_structures(graph):
    s = TaskSampler(graph, easy_on_structures=1.0)
    rng = np.random.default_rng(5)
    for _ in range(30):
        t = s.sample(rng, "easy")
        assert t.goal[2] >= 0.5 and t.spawn[2] == 0.0  # up on a structure, from the ground
        assert 1.5 <= math.dist(t.spawn, t.goal) <= 4.5
        result = graph.search(graph.node_at(*t.spawn))
        goal = graph.node_at(*t.goal)
        assert result.cost(goal) <= 3 * 4.5
        assert graph.path_length(result.path(goal)) == pytest.approx(t.shortest_path)
    plain = TaskSampler(graph, easy_on_structures=0.0)
    ups = [plain.sample(rng, "easy").goal[2] >= 0.5 for _ in range(30)]
    assert sum(ups) < 10  # spawn-region starts: mostly ground goals
    mixed = TaskSampler(graph, easy_on_structures=0.5)
    share = np.mean([mixed.sample(rng, "easy").goal[2] >= 0.5 for _ in range(60)])
    assert 0.3 < share < 0.8


def test_hard_jump_share(graph):
    """A training emphasis: with share 1 every hard task's route takes a jump up; 0 (the test
    phase) draws the same tasks as before the option existed; a share outside [0, 1] is refused."""
    from npc_sdk.errors import NpcSdkError
    from npc_sdk.runtime.contract import LINK_CODES

    jumpy = TaskSampler(graph, routes=True, hard_jump_share=1.0)
    rng = np.random.default_rng(3)
    for _ in range(8):
        t = jumpy.sample(rng, "hard")
        assert LINK_CODES["jump_up"] in t.route.kinds
    plain, same = TaskSampler(graph, routes=True), TaskSampler(graph, routes=True, hard_jump_share=0.0)
    a = [plain.sample(np.random.default_rng(s), "hard") for s in range(5)]
    b = [same.sample(np.random.default_rng(s), "hard") for s in range(5)]
    assert [t.goal for t in a] == [t.goal for t in b]
    natural = sum(LINK_CODES["jump_up"] in plain.sample(rng, "hard").route.kinds for _ in range(20))
    assert natural < 20  # the playground's hard goals do not all take a jump
    with pytest.raises(NpcSdkError, match=r"hard_jump_share 1\.5"):
        TaskSampler(graph, hard_jump_share=1.5)
