"""Routes from a real NavMesh: Recast/Detour through npc-sdk's shim (needs librecast-dev and g++)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from npc_sdk.runtime.contract import LINK_CODES
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.mesh import scene_triangles, triangulate
from npc_sdk.sim_reference.recast import RecastNavMesh, designer_links
from npc_sdk.sim_reference.scene import load_scene, parse_scene


@pytest.fixture(scope="module")
def playground():
    env = NavEnv("playground", difficulty="hard", route=True, cache=False)
    return env, RecastNavMesh(env.scene, env.walk_graph)


def test_scene_triangles_close_every_solid_with_tops_facing_up():
    scene = load_scene("playground")
    verts, tris, codes = scene_triangles(scene)
    assert tris.max() < len(verts) and len(codes) == len(tris)
    a, b, c = (verts[tris[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    horizontal = np.abs(normal[:, 2]) > 1e-9
    up = normal[:, 2] > 0
    assert up[horizontal].sum() > (~up[horizontal]).sum()  # tops up, the few bottoms (slabs) down
    area = 0.5 * np.linalg.norm(normal, axis=1)
    assert (area > 1e-12).all()
    ground = codes == 1
    assert area[ground].sum() == pytest.approx(scene.width * scene.depth)
    # An L-shaped (concave) polygon: ear clipping covers it exactly, every triangle counter-clockwise.
    poly = ((0, 0), (4, 0), (4, 1), (1, 1), (1, 3), (0, 3))
    tri = triangulate(poly)
    p = np.array(poly, float)
    tri_area = [
        0.5 * ((p[j] - p[i])[0] * (p[k] - p[i])[1] - (p[j] - p[i])[1] * (p[k] - p[i])[0]) for i, j, k in tri
    ]
    assert len(tri) == 4 and min(tri_area) > 0 and sum(tri_area) == pytest.approx(6.0)


def test_recast_bakes_a_navmesh_and_routes_with_link_kinds(playground):
    """Detour's path up the playground's jump stairs (0.5 m risers on 1 m treads): four jump_up
    links in a row, each starting where the one before ended, read from the polygon path."""
    env, nm = playground
    assert nm.polygons > 50
    route = nm.route((17.25, 15.25, 0.0), (23.5, 15.0, 2.0))
    assert route is not None
    assert route.kinds.tolist().count(LINK_CODES["jump_up"]) == 4
    jumps = np.flatnonzero(route.kinds == LINK_CODES["jump_up"])
    assert (np.diff(jumps) == 1).all()  # consecutive links: the straight path alone would lose some
    assert route.waypoints[0].tolist() == [17.25, 15.25, 0.0] and route.waypoints[-1][2] == pytest.approx(2.0)
    # Walkable stairs and a ramp are NavMesh, not links: only walks.
    up = nm.route((17.25, 11.25, 0.0), (24.75, 11.25, 1.25))
    assert up is not None and set(up.kinds.tolist()) == {LINK_CODES["walk"]}
    # Off the NavMesh: no route.
    assert nm.route((17.25, 15.25, 0.0), (38.0, 38.0, 9.0)) is None
    # Down the jump stairs: drops.
    down = nm.route((23.5, 15.0, 2.0), (17.25, 15.25, 0.0))
    assert down is not None and down.kinds.tolist().count(LINK_CODES["drop"]) == 4
    links = designer_links(env.scene, env.walk_graph)
    assert sum(k == LINK_CODES["jump_up"] for *_, k in links) >= 5  # 4 risers and the high ledge


def _two_doors() -> dict:
    def wall(y0, y1):
        return {"type": "wall", "footprint": [[15, y0], [15.5, y0], [15.5, y1], [15, y1]], "top": 3.0}

    return {
        "format": "npc-sdk/scene", "version": 1,
        "metadata": {"name": "two-doors", "size": [30, 20], "height": 5},
        "ground": {"z": 0}, "objects": [wall(0, 4), wall(5.5, 14), wall(15.5, 20)],
        "spawns": [{"min": [2, 2], "max": [8, 8]}],
    }  # fmt: skip


def test_a_blocked_place_costs_more_as_a_detour_filter_charges_it():
    env = NavEnv(parse_scene(_two_doors()), difficulty="hard", route=True, cache=False)
    nm = RecastNavMesh(env.scene, env.walk_graph)
    start, goal = (5.25, 4.75, 0.0), (25.25, 4.75, 0.0)
    near = nm.route(start, goal)
    assert near is not None and max(near.waypoints[:, 1]) < 6.0  # through the near door
    around = nm.route(start, goal, avoid=((15.25, 4.75, 0.0),))
    assert around is not None and max(around.waypoints[:, 1]) > 13.5  # through the far door
    assert around.length > near.length + 7.0  # 20 m straight, 27.6 m by the far door
    both = nm.route(start, goal, avoid=((15.25, 4.75, 0.0), (15.25, 14.75, 0.0)))
    assert both is not None  # no other way: through a blocked place after all


def test_the_recast_source_plays_the_sdk_sources_tasks_and_props_with_other_routes():
    sdk = NavEnv("rooms:2", difficulty="hard", route=True, route_props=3, prop_layout="mixed", cache=False)
    rc = NavEnv("rooms:2", difficulty="hard", route=True, route_props=3, prop_layout="mixed",
                route_source="recast", cache=False)  # fmt: skip
    corners = {"sdk": 0, "recast": 0}
    for k in range(6):
        sdk.reset(seed=k)
        rc.reset(seed=k)
        a, b = sdk.task, rc.task
        assert dataclasses.replace(b, route=a.route, route_source="sdk") == a
        assert b.route_source == "recast" and a.route_source == "sdk"
        assert (
            math.dist(b.route.waypoints[0], a.spawn) < 1e-9
            and math.dist(b.route.waypoints[-1], a.goal) < 1e-9
        )
        corners["sdk"] += len(a.route)
        corners["recast"] += len(b.route)
    assert corners["recast"] < corners["sdk"]  # a NavMesh's corners only
    mixed = NavEnv("rooms:2", difficulty="hard", route=True, route_source="mixed", cache=False)
    sources = set()
    for k in range(12):
        mixed.reset(seed=k)
        sources.add(mixed.task.route_source)
    assert sources == {"sdk", "recast"}
