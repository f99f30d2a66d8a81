"""The level generators and the walk graph held to what the controller does on them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from npc_sdk.runtime.contract import LINK_CODES
from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME as CODE
from npc_sdk.sim_reference.astar_agent import AStarAgent
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.levels import (
    JUMP_RISERS,
    JUMP_TREAD,
    LEVEL_KINDS,
    WALK_RISERS,
    WALK_TREADS,
    level_document,
)
from npc_sdk.sim_reference.navgraph import MIN_JUMP_TREAD, WalkGraph
from npc_sdk.sim_reference.routes import link_kinds, route_nodes
from npc_sdk.sim_reference.scene import load_scene, parse_scene
from npc_sdk.sim_reference.tasks import Task
from npc_sdk.sim_reference.world import World


@pytest.mark.parametrize("kind", sorted(LEVEL_KINDS))
def test_each_level_kind_is_a_seeded_valid_scene_with_floors_over_floors_or_climbs(kind):
    doc = level_document(kind, 3)
    assert doc == level_document(kind, 3) and doc != level_document(kind, 4)  # seeded
    scene = load_scene(f"{kind}:3")
    assert scene.to_json() == parse_scene(doc).to_json()
    graph = WalkGraph.from_world(World.from_scene(scene, cache=False))
    env = NavEnv(scene, cache=False)
    start = env.sampler._spawn(np.random.default_rng(0))
    reached, _ = graph.search(start).reached()
    walkable = np.flatnonzero(~np.isnan(graph.heights.reshape(-1)))
    assert len(reached) > 0.8 * len(walkable)  # one connected level
    heights = graph.heights.reshape(-1)[reached]
    assert (heights >= 2.0).sum() > 200  # floors, roofs or terraces to go up to and come down from
    stairs = [o for o in doc["objects"] if o["type"] == "stairs"]
    assert stairs
    for o in stairs:  # the palette: walkable risers on any tread, jump risers on 1 m treads
        riser = (o["top"] - o["bottom"]) / o["steps"]
        axis = 0 if o["up"] in ("+x", "-x") else 1
        tread = (o["max"][axis] - o["min"][axis]) / o["steps"]
        if riser > max(WALK_RISERS) + 1e-6:
            assert riser <= max(JUMP_RISERS) + 1e-6 and tread >= MIN_JUMP_TREAD, o
        else:
            assert min(WALK_TREADS) - 1e-6 <= tread <= 5.0, o
    if kind == "rooms":  # the ground floor runs on under the upper floor: a layered floor
        both = ~np.isnan(graph.heights[0]) & (np.abs(graph.heights[1:] - 3.0) < 1e-3).any(axis=0)
        assert both.sum() > 500


def test_object_codes_vary_over_shapes_across_levels():
    """Hosts code a floor as a building or a platform, stairs as stairs or a platform: the
    generators draw both, so a policy cannot tie a code to a shape."""
    codes: dict[str, set[str]] = {"slab": set(), "stairs": set(), "wall": set()}
    for seed in range(4):
        for o in level_document("rooms", seed)["objects"]:
            if o["type"] in codes:
                codes[o["type"]].add(o["code"])
    assert codes["slab"] == {"platform", "building"}
    assert codes["stairs"] >= {"stairs", "platform"}
    assert codes["wall"] >= {"wall", "building"}


def _stairs_scene(riser: float, tread: float, steps: int = 4) -> dict:
    top = round(riser * steps, 4)
    run = steps * tread
    return {
        "format": "npc-sdk/scene", "version": 1,
        "metadata": {"name": f"stairs-{riser}-{tread}", "size": [30, 20], "height": 6},
        "ground": {"z": 0},
        "objects": [
            {"type": "stairs", "min": [10, 8], "max": [10 + run, 11], "bottom": 0, "top": top, "steps": steps,
             "up": "+x"},
            {"type": "box", "footprint": [[10 + run, 8], [14 + run, 8], [14 + run, 11], [10 + run, 11]],
             "top": top},
        ],
        "spawns": [{"min": [2, 2], "max": [6, 6]}],
    }  # fmt: skip


PALETTE = [(r, t) for r in WALK_RISERS for t in WALK_TREADS] + [(r, JUMP_TREAD) for r in JUMP_RISERS]


@pytest.mark.parametrize(("riser", "tread"), PALETTE)
def test_every_stair_the_generators_build_is_climbed_and_descended(riser, tread):
    """Each riser and tread the generators make: the graph links the foot to the top and back, and
    the controller, driven by the A* follower, walks or jumps it both ways from three approaches."""
    env = NavEnv(parse_scene(_stairs_scene(riser, tread)), difficulty="hard", cache=False)
    g = env.walk_graph
    top = (10 + 4 * tread + 2.25, 9.75, round(4 * riser, 4))
    for k, (spawn, goal, yaw) in enumerate(
        [((6.25, 9.75, 0.0), top, 0.0), ((5.25, 9.25, 0.0), top, 1.5), (top, (5.75, 9.75, 0.0), math.pi)]
    ):
        cost, nodes = g.astar(g.nearest_node(*spawn), g.node_at(*goal))
        assert math.isfinite(cost), (riser, tread, k)
        kinds = link_kinds(g, nodes)
        if k < 2 and riser > max(WALK_RISERS):
            assert kinds.count(LINK_CODES["jump_up"]) == 4  # one jump per riser
        env.reset(seed=k, options={"task": Task("hard", spawn, yaw, goal, 10.0)})
        assert AStarAgent(env).play()["success"], (riser, tread, k)


@pytest.mark.parametrize(("riser", "tread"), [(0.5, 0.67), (0.3, 0.75), (0.4, 0.5)])
def test_jump_stairs_too_short_for_a_run_up_are_not_offered(riser, tread):
    """Jump risers on treads under MIN_JUMP_TREAD: the controller's forward jump fails there (0-3 of 6
    at 0.75-0.9 m), so the graph offers no way up, and a task there is never drawn; down is a drop."""
    scene = parse_scene(_stairs_scene(riser, tread))
    g = WalkGraph.from_world(World.from_scene(scene, cache=False))
    top = (10 + 4 * tread + 2.25, 9.75, round(4 * riser, 4))
    up, _ = g.astar(g.nearest_node(6.25, 9.75, 0.0), g.node_at(*top))
    down, _ = g.astar(g.node_at(*top), g.nearest_node(6.25, 9.75, 0.0))
    assert up == math.inf and math.isfinite(down)


def _doorway() -> dict:
    """A wall at x = 10-10.5 with a 1.4 m doorway at y 5-6.4."""
    objects = [
        {"type": "wall", "footprint": [[10, 0], [10.5, 0], [10.5, 5], [10, 5]], "top": 3},
        {"type": "wall", "footprint": [[10, 6.4], [10.5, 6.4], [10.5, 12], [10, 12]], "top": 3},
    ]
    return {
        "format": "npc-sdk/scene", "version": 1,
        "metadata": {"name": "doorway", "size": [20, 12], "height": 5},
        "ground": {"z": 0}, "objects": objects, "spawns": [{"min": [1, 1], "max": [5, 11]}],
    }  # fmt: skip


@pytest.mark.parametrize(
    ("crate", "passable"),
    [(None, True), ((5.4, 6.0), False), ((5.0, 5.35), True), ((5.0, 5.7), False), ((5.0, 5.95), False)],
)
def test_a_crate_in_a_doorway_closes_it_when_the_body_cannot_pass(crate, passable):
    """The 1.4 m doorway is open; a 0.6 m crate in its middle leaves 0.4 m on each side and closes
    it; one against a jamb that leaves 1.05 m lets the 0.6 m body by (and the follower walks
    through); one that leaves 0.45 m closes it, and so does one that leaves 0.7 m: a passage of one
    0.5 m cell is closed to the graph, a margin on the safe side of the body's 0.6 m."""
    from npc_sdk.sim_reference.world import Obstacle

    env = NavEnv(parse_scene(_doorway()), difficulty="hard", cache=False)
    g = env.walk_graph
    boxes = () if crate is None else (Obstacle(9.7, crate[0], 10.8, crate[1], 0.0, 1.5),)
    spawn, goal = (5.25, 5.75, 0.0), (15.25, 5.75, 0.0)
    cost, _ = g.astar(g.node_at(*spawn), g.node_at(*goal), boxes)
    assert math.isfinite(cost) == passable
    if passable:
        env.reset(options={"task": Task("hard", spawn, 0.0, goal, 10.0, boxes)})
        assert AStarAgent(env).play()["success"]


@pytest.mark.parametrize("kind", sorted(LEVEL_KINDS))
def test_a_star_executes_what_the_graph_offers_on_every_level_kind(kind):
    """Hard tasks and starts on upper floors in each kind: A* that knows the props reaches every
    goal, through every kind of link the graph makes there (drops and jumps included)."""
    env = NavEnv(f"{kind}:1", difficulty="hard", route=True, route_props=3, prop_layout="mixed", cache=False)
    seen: set[int] = set()
    wins = 0
    for k in range(10):
        env.reset(seed=k, options={"difficulty": "hard" if k % 2 else "upper"})
        seen.update(link_kinds(env.walk_graph, route_nodes(env.walk_graph, env.task.spawn, env.task.goal)))
        wins += AStarAgent(env).play()["success"]
    assert wins == 10
    assert {LINK_CODES["walk"], LINK_CODES["drop"]} <= seen
    if kind in ("jumpstairs", "terraces"):
        assert LINK_CODES["jump_up"] in seen


def test_upper_tasks_start_high_and_go_down_or_across():
    env = NavEnv("rooms:2", difficulty="upper", route=True, cache=False)
    below = 0
    for k in range(12):
        env.reset(seed=k)
        t = env.task
        assert t.difficulty == "upper" and t.spawn[2] >= 2.0
        assert 14.0 <= t.shortest_path <= 60.0  # 15-45 m of graph cost, through cell centres
        below += t.goal[2] <= t.spawn[2] - 1.0
    assert below >= 6


def test_starts_anywhere_put_some_starts_on_upper_floors():
    plain = NavEnv("rooms:2", difficulty="hard", cache=False)
    anywhere = NavEnv("rooms:2", difficulty="hard", start_anywhere=1.0, cache=False)
    high = 0
    for k in range(20):
        plain.reset(seed=k)
        anywhere.reset(seed=k)
        assert plain.task.spawn[2] == 0.0
        high += anywhere.task.spawn[2] > 1.0
    assert high >= 3


def test_host_codings_remap_what_the_rays_report():
    from npc_sdk.sim_reference.env import HOST_CODINGS, host_coding

    rng = np.random.default_rng(0)
    tables = [host_coding(rng) for _ in range(40)]
    for t in tables:
        assert t[CODE["goal"]] == CODE["goal"] and t[CODE["ground"]] == CODE["ground"] and t[0] == 0
        assert (t != np.arange(len(t))).any()
    assert any(t[CODE["platform"]] == CODE["building"] for t in tables)
    assert len(HOST_CODINGS) >= 5
    env = NavEnv("rooms:2", difficulty="hard", code_variation=1.0, cache=False)
    same = NavEnv("rooms:2", difficulty="hard", cache=False)
    differ = 0
    for k in range(6):
        a, _ = env.reset(seed=k)
        b, _ = same.reset(seed=k)
        assert env.task == same.task  # the coding is drawn after the task: the same episodes
        differ += not np.array_equal(a["visual"], b["visual"])
    assert differ >= 1
