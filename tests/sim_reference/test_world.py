"""World geometry on the playground: ramps climb, walls block, high steps need a jump, floors layer."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from npc_sdk.errors import SceneError
from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME as CODE
from npc_sdk.sim_reference.body import AgentBody
from npc_sdk.sim_reference.generator import playground_document
from npc_sdk.sim_reference.scene import load_scene, parse_scene
from npc_sdk.sim_reference.world import Obstacle, World, build_heightfield, load_or_build_heightfield


@pytest.fixture(scope="module")
def world() -> World:
    return World.from_scene(load_scene("playground"), cache=False)


@pytest.fixture
def body(world) -> AgentBody:
    return AgentBody(world)


def walk(body: AgentBody, command: int, seconds: float):
    outs = [body.tick(command) for _ in range(round(seconds / body.params.tick))]
    return outs


def test_heightfield_spans(world):
    hf = world.heightfield
    assert (hf.nx, hf.ny, hf.cell) == (80, 80, 0.5)
    # Under the walkway (y 20..22, top 4, 0.3 thick) one span 3.7..4.0 coded platform.
    assert hf.spans(*hf.cell_of(8.2, 21.1)) == [(pytest.approx(3.7), pytest.approx(4.0), CODE["platform"])]
    # The ramp rises along +x from 0 to 2 over x 20..28: at the cell centre x = 24.25, 1.0625 m.
    ((b, t, c),) = hf.spans(*hf.cell_of(24.3, 3.0))
    assert (b, c) == (0.0, CODE["ramp"]) and t == pytest.approx(2.0 * 4.25 / 8)
    # Stairs: 5 steps to 1.25 over x 20..25; x = 22.25 is on step 3 (0.75 m).
    ((_, t, c),) = hf.spans(*hf.cell_of(22.3, 11.0))
    assert c == CODE["stairs"] and t == pytest.approx(0.75)
    assert hf.spans(*hf.cell_of(2.0, 2.0)) == []


def test_support_height(world):
    step = 0.3
    assert world.support_height(15.0, 3.0, 0.0, step) == pytest.approx(0.25)  # low step: climbable
    assert world.support_height(15.0, 7.0, 0.0, step) == 0.0  # high ledge: not without a jump
    assert world.support_height(15.0, 7.0, 0.3, step) == pytest.approx(0.5)  # feet high enough in a jump
    assert world.support_height(8.0, 21.0, 0.0, step) == 0.0  # under the walkway: the ground
    assert world.support_height(8.0, 21.0, 4.0, step) == pytest.approx(4.0)  # on the walkway
    box = (Obstacle(1, 1, 2, 2, 0.0, 0.2),)
    assert world.support_height(1.5, 1.5, 0.0, step, box) == pytest.approx(0.2)


def test_walls_block_and_are_touched(body):
    body.reset(5.0, 5.0, 0.0, 0.0)
    walk(body, 0, 5.0)
    x, _y, _z = body.position
    assert x == pytest.approx(10.0 - body.params.body_radius, abs=0.02)
    assert body.touched_wall


def test_low_step_walks_high_ledge_blocks_jump_climbs(body):
    body.reset(12.5, 3.0, 0.0, 0.0)
    walk(body, 0, 1.5)
    assert body.position[0] > 14.5 and body.position[2] == pytest.approx(0.25)
    body.reset(12.5, 7.0, 0.0, 0.0)
    walk(body, 0, 2.0)
    assert body.position[0] == pytest.approx(14.0 - body.params.body_radius, abs=0.02)
    assert body.position[2] == 0.0
    # Jumping forward while pressed against the ledge goes up, not forward (the wall takes the momentum)...
    walk(body, 5, 0.3)
    walk(body, -1, 1.0)
    assert body.position[0] < 14.0 and body.position[2] == 0.0
    # ... but a forward jump from half a metre away lands on it.
    body.reset(13.2, 7.0, 0.0, 0.0)
    walk(body, 5, 0.3)
    walk(body, -1, 1.0)
    x, _, z = body.position
    assert 14.0 < x < 16.0 and z == pytest.approx(0.5)


def test_ramp_climbs_to_the_deck_and_the_agent_falls_off_its_edge(body):
    body.reset(18.0, 3.5, 0.0, 0.0)
    outs = walk(body, 0, 11.0)
    heights = [o.z for o in outs if 20.0 < o.x < 28.0]
    # Up the ramp, monotonically, on its true surface (2 m over 8 m): the last sample before x = 28 is
    # within two ticks' walk (1.4 m/s / 60 each; the feet take the support of the tick's start) of the top.
    assert heights == sorted(heights)
    assert heights[-1] == pytest.approx(2.0, abs=2 * 2.0 * 1.4 / 60 / 8)
    on_deck = [o for o in outs if 28.5 < o.x < 33.5]
    assert on_deck and all(o.z == pytest.approx(2.0) for o in on_deck)
    outs = walk(body, 0, 2.0)  # off the far edge at x = 34
    assert [s for s in dict.fromkeys(o.anim_state_name for o in outs)] == ["walk", "fall", "land", "idle"]
    x, _, z = body.position
    assert x > 34.0 and z == 0.0


def test_stairs_walkable_and_tall_stairs_need_jumps(body):
    body.reset(18.0, 11.0, 0.0, 0.0)
    walk(body, 0, 4.8)
    assert body.position[2] == pytest.approx(1.25)  # 0.25 m risers walk
    body.reset(18.0, 15.0, 0.0, 0.0)
    walk(body, 0, 3.0)
    assert body.position[2] == 0.0 and body.position[0] < 20.0  # 0.5 m risers block walking


def test_walkway_is_layered(body):
    body.reset(8.0, 16.0, 0.0, math.pi / 2)
    outs = walk(body, 0, 5.0)
    assert body.position[1] > 22.5  # walked under it
    assert all(o.z == 0.0 for o in outs)


def test_obstacles_block(world):
    b = AgentBody(world)
    b.set_obstacles((Obstacle(6.0, 4.0, 7.0, 6.0, 0.0, 1.5),))
    b.reset(3.0, 5.0, 0.0, 0.0)
    walk(b, 0, 4.0)
    assert b.position[0] == pytest.approx(6.0 - b.params.body_radius, abs=0.02)
    b.set_obstacles(())
    walk(b, 0, 1.0)
    assert b.position[0] > 7.0


def test_layer_overflow_is_a_scene_error():
    doc = playground_document()
    for k in range(5):
        doc["objects"].append(
            {"type": "slab", "footprint": [[1, 1], [2, 1], [2, 2], [1, 2]], "top": 1.0 + k, "thickness": 0.2}
        )
    with pytest.raises(SceneError, match=r"\$\.objects\[14\]: stacks more than 4"):
        build_heightfield(parse_scene(doc))


def test_cache_is_memory_mapped_and_identical(tmp_path):
    scene = load_scene("playground")
    built = build_heightfield(scene)
    first = load_or_build_heightfield(scene, cache=tmp_path)
    again = load_or_build_heightfield(scene, cache=tmp_path)
    assert isinstance(again.top, np.memmap) and not again.top.flags.writeable
    for name in ("count", "bottom", "top", "code"):
        assert np.array_equal(getattr(built, name), getattr(first, name))
        assert np.array_equal(getattr(built, name), getattr(again, name))
    assert len(list(tmp_path.iterdir())) == 1


def _standard_stairs_scene(riser: float, tread: float, steps: int):
    """A building whose roof a flight of stairs reaches: ``steps`` risers of ``riser`` m on ``tread`` m."""
    from npc_sdk.sim_reference.scene_doc import document as _doc

    top = riser * steps
    objects = [
        {"type": "building", "id": "house", "min": [14, 4], "max": [24, 16], "height": top},
        {
            "type": "stairs",
            "id": "flight",
            "min": [14 - tread * steps, 9],
            "max": [14, 11],
            "bottom": 0,
            "top": top,
            "steps": steps,
            "up": "+x",
        },
    ]
    spawns = [{"min": [1, 1], "max": [6, 19]}]
    return parse_scene(
        _doc("stairs-as-built", 30, 10, None, objects, spawns, "standard stairs"), file="stairs.json"
    )


@pytest.mark.parametrize(("riser", "tread"), [(0.18, 0.28), (0.15, 0.25), (0.2, 0.3), (0.17, 0.29)])
def test_standard_stairs_are_walked_up(riser, tread):
    """Building-code stairs (two risers can fall between two 0.5 m cell centres) are walked: the
    support height is the stairs' true surface, the walk graph links their cells without a jump, and
    A* plans and follows a path up them to the roof."""
    from npc_sdk.sim_reference.astar_agent import AStarAgent
    from npc_sdk.sim_reference.env import NavEnv
    from npc_sdk.sim_reference.navgraph import WalkGraph
    from npc_sdk.sim_reference.tasks import Task

    steps = 10
    scene = _standard_stairs_scene(riser, tread, steps)
    world = World.from_scene(scene, cache=False)
    b = AgentBody(world)
    x0 = 14 - tread * steps - 2.0
    b.reset(x0, 10.0, 0.0, 0.0)
    outs = walk(b, 0, 6.0)  # forward only, never a jump
    assert {o.anim_state_name for o in outs} <= {"idle", "walk"}
    x, _, z = b.position
    assert z == pytest.approx(riser * steps) and x > 15.0  # on the roof
    # The graph: every link of the path up is a walk.
    g = WalkGraph.from_world(world)
    start, roof = g.node_at(x0, 10.0, 0.0), g.node_at(18.0, 10.0, riser * steps)
    cost, nodes = g.astar(start, roof)
    assert math.isfinite(cost) and nodes
    assert not any(g.is_jump(u, v) for u, v in itertools.pairwise(nodes))
    assert cost == pytest.approx(g.path_length(nodes), abs=2.0)  # no jump penalties
    # The A* follower walks it (it used to reach 1 of 10 such goals, jumping every cell edge).
    env = NavEnv(scene, max_decisions=200, cache=False)
    goal = (18.25, 10.25, riser * steps)
    env.reset(seed=0, options={"task": Task("hard", (x0, 10.0, 0.0), 0.0, goal, 10.0)})
    agent = AStarAgent(env)
    agent.reset()
    done, info = False, {}
    while not done:
        _, _, terminated, truncated, info = env.step(agent.act())
        done = terminated or truncated
    assert info["success"]
    assert 5 not in {c for *_, c, _ in env.trajectory}  # no jump forward on the way


def test_stairs_whose_risers_are_too_high_still_need_a_jump():
    world = World.from_scene(_standard_stairs_scene(0.4, 0.5, 5), cache=False)
    from npc_sdk.sim_reference.navgraph import WalkGraph

    g = WalkGraph.from_world(world)
    assert not g.climb.any()
    b = AgentBody(world)
    b.reset(9.0, 10.0, 0.0, 0.0)
    walk(b, 0, 3.0)
    assert b.position[2] == 0.0 and b.position[0] < 11.6  # blocked at the first 0.4 m riser
