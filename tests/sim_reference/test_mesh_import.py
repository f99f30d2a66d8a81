"""npc-sdk scene import: a level's triangle mesh into a scene, voxelised as Recast rasterises, with
stairs and ramps fitted, and a round trip (export, import) that gives back the same world."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import trimesh

from npc_sdk.cli import main
from npc_sdk.errors import SceneError
from npc_sdk.runtime.controller import ControllerParams
from npc_sdk.sim_reference.mesh import Z_UP_TO_Y_UP, scene_glb
from npc_sdk.sim_reference.mesh_import import (
    UP_AXES,
    CodeRules,
    ImportParams,
    load_code_rules,
    mesh_to_document,
    read_level_mesh,
)
from npc_sdk.sim_reference.navgraph import WalkGraph
from npc_sdk.sim_reference.scene import load_scene, parse_scene
from npc_sdk.sim_reference.world import World, build_heightfield


def _round_trip(name: str, tmp_path):
    scene = load_scene(name)
    path = tmp_path / "level.glb"
    path.write_bytes(scene_glb(scene))
    doc, report = mesh_to_document(read_level_mesh(path), params=ImportParams(margin=0.0))
    return scene, parse_scene(doc), report


@pytest.mark.parametrize(
    "name",
    ["playground", "bench/levels/office.json", "bench/levels/keep.json", "bench/levels/parking.json",
     "jumpstairs:1", "rooms:3", "compound:2"],
)  # fmt: skip
def test_an_exported_level_imports_back_as_the_same_world_and_walk_graph(name, tmp_path):
    scene, back, report = _round_trip(name, tmp_path)
    a, b = build_heightfield(scene), build_heightfield(back)
    assert (a.nx, a.ny) == (b.nx, b.ny)
    np.testing.assert_array_equal(a.count, b.count)
    live = np.arange(a.layers)[:, None, None] < a.count[None]
    np.testing.assert_allclose(a.bottom[live], b.bottom[live], atol=1e-6)
    np.testing.assert_allclose(a.top[live], b.top[live], atol=0.01)  # heights round up to 1 cm
    np.testing.assert_array_equal(a.code[live], b.code[live])
    ga = WalkGraph.from_world(World.from_scene(scene, cache=False), ControllerParams())
    gb = WalkGraph.from_world(World.from_scene(back, cache=False), ControllerParams())
    np.testing.assert_array_equal(np.isnan(ga.heights), np.isnan(gb.heights))
    np.testing.assert_allclose(ga.heights, gb.heights, atol=0.01)
    np.testing.assert_array_equal(ga.foot[2], gb.foot[2])  # jump stairs keep their jump rules
    assert report.fitted and not report.closed_columns


@pytest.mark.parametrize("name", ["bench/levels/market.json", "bench/levels/village.json"])
def test_diagonal_outlines_round_trip_within_a_cell(name, tmp_path):
    """Walls along diagonals: a cell whose centre lies on the outline, or within half a cell of a thin
    wall's face, may take the wall (the import is conservative there). A few cells, never a floor."""
    scene, back, _ = _round_trip(name, tmp_path)
    a, b = build_heightfield(scene), build_heightfield(back)
    assert (a.count != b.count).sum() <= 10
    ga = WalkGraph.from_world(World.from_scene(scene, cache=False), ControllerParams())
    gb = WalkGraph.from_world(World.from_scene(back, cache=False), ControllerParams())
    walk_a, walk_b = ~np.isnan(ga.heights), ~np.isnan(gb.heights)
    assert (walk_a != walk_b).sum() <= 0.002 * walk_a.sum()
    both = walk_a & walk_b
    assert (np.abs(ga.heights[both] - gb.heights[both]) > 0.01).sum() <= 10  # the wall's top there


def test_the_city_round_trips_within_a_stated_tolerance(tmp_path):
    """The 400 m city: footprints whose edges pass exactly through cell centres on diagonals may land
    on the other side; at most 0.01 % of its cells differ, and no height by more than a rounding."""
    scene, back, _ = _round_trip("city", tmp_path)
    a, b = build_heightfield(scene), build_heightfield(back)
    differ = a.count != b.count
    assert differ.mean() < 1e-4
    same = ~differ[None] & (np.arange(a.layers)[:, None, None] < a.count[None])
    assert np.abs(a.top[same] - b.top[same]).max() <= 0.01
    assert np.abs(a.bottom[same] - b.bottom[same]).max() <= 1e-6


def _write(tmp_path, nodes: dict[str, trimesh.Trimesh], up: str = "y", name: str = "level.glb"):
    """A glTF file of z-up meshes, written in the frame ``up`` names."""
    to_file = np.eye(4)
    to_file[:3, :3] = np.linalg.inv(UP_AXES[up])
    scene = trimesh.Scene()
    for n, m in nodes.items():
        m = m.copy()
        m.apply_transform(to_file)
        scene.add_geometry(m, node_name=n, geom_name=n)
    path = tmp_path / name
    path.write_bytes(scene.export(file_type="glb"))
    return path


def _box(x0, y0, z0, x1, y1, z1):
    m = trimesh.creation.box(extents=(x1 - x0, y1 - y0, z1 - z0))
    m.apply_translation(((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2))
    return m


def _level():
    return {
        "Ground": _box(0, 0, -0.2, 12, 10, 0),
        "Wall_Thin": _box(4.1, 1, 0, 4.25, 9, 2.5),  # 0.15 m: thinner than a cell
        "Crate": _box(6, 6, 0, 7, 7, 1),
        "Floor_Upper": _box(8, 1, 2.7, 11, 9, 3.0),
        "Pillar": _box(8, 1, 0, 8.5, 1.5, 2.7),
    }


@pytest.mark.parametrize("up", ["y", "z", "-x"])
def test_any_up_axis_gives_the_same_scene_by_a_rotation(up, tmp_path):
    path = _write(tmp_path, _level(), up)
    doc, _ = mesh_to_document(read_level_mesh(path, up=up), params=ImportParams(margin=0.0))
    ref, _ = mesh_to_document(
        read_level_mesh(_write(tmp_path, _level(), "z", "z.glb"), up="z"), params=ImportParams(margin=0.0)
    )
    assert doc["objects"] == ref["objects"]
    assert np.isclose(np.linalg.det(UP_AXES[up]), 1.0)


def test_thin_walls_stand_closed_solids_fill_and_upper_floors_keep_the_room_below(tmp_path):
    path = _write(tmp_path, _level())
    doc, report = mesh_to_document(read_level_mesh(path), params=ImportParams(margin=0.0))
    hf = build_heightfield(parse_scene(doc))
    assert hf.spans(int(4.17 / 0.5), 10) == [(0.0, 2.5, 2)]  # the 0.15 m wall: one cell, full height
    assert hf.spans(12, 12) == [(0.0, 1.0, 7)]  # the crate: solid from the ground, an obstacle
    room = hf.spans(19, 10)  # under the upper floor: the slab alone, open below
    assert room == [(pytest.approx(2.7), pytest.approx(3.0), 6)]
    assert hf.spans(16, 2) == [
        (0.0, pytest.approx(3.0), 6)
    ]  # the pillar holds the floor up (its top: the floor)
    parts = {p[0]: p[1] for p in report.parts}
    assert parts == {"Crate": "obstacle", "Floor_Upper": "platform", "Ground": "ground", "Pillar": "wall",
                     "Wall_Thin": "wall"}  # fmt: skip


def test_a_shell_without_its_bottom_is_solid_and_a_floor_sheet_is_not(tmp_path):
    """A box drawn without its bottom face on the ground fills in; a single sheet (a deck of one face)
    is a thin floor with the air under it left open."""
    shell = _box(2, 2, 0, 4, 4, 3)
    keep = shell.face_normals[:, 2] > -0.5
    shell = trimesh.Trimesh(shell.vertices, shell.faces[keep], process=False)
    sheet = trimesh.Trimesh(
        [[6, 2, 2], [9, 2, 2], [9, 5, 2], [6, 5, 2]], [[0, 1, 2], [0, 2, 3]], process=False
    )
    path = _write(tmp_path, {"Ground": _box(0, 0, -0.1, 10, 8, 0), "Block": shell, "Deck": sheet})
    doc, report = mesh_to_document(read_level_mesh(path), params=ImportParams(margin=0.0))
    hf = build_heightfield(parse_scene(doc))
    assert hf.spans(5, 5) == [(0.0, 3.0, 2)]
    assert hf.spans(15, 7) == [(pytest.approx(1.99), pytest.approx(2.0), 6)]
    assert report.pockets > 0


def test_code_rules_come_first_and_a_bad_mapping_names_its_field(tmp_path):
    good = tmp_path / "codes.json"
    good.write_text(json.dumps({"format": "npc-sdk/codes", "version": 1,
                                "rules": [{"match": "pillar*", "code": "building"}]}))  # fmt: skip
    rules = load_code_rules(good)
    assert rules.code_of(["Pillar", "mesh", ""]) == ("building", "pillar*")
    assert rules.code_of(["SM_Wall_01", "", ""])[0] == "wall"
    assert CodeRules().code_of(["Thing", "Thing", "Concrete"]) == ("wall", None)
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps({"format": "npc-sdk/codes", "version": 1, "rules": [{"match": "x", "code": "lava"}]})
    )
    with pytest.raises(SceneError, match=r"bad.json: \$\.rules\[0\]\.code: is the string 'lava'"):
        load_code_rules(bad)


def test_bad_meshes_are_refused_with_the_file_named(tmp_path):
    with pytest.raises(SceneError, match=r"level\.fbx.*expected a \.glb, \.gltf or \.obj"):
        read_level_mesh(tmp_path / "level.fbx")
    broken = tmp_path / "broken.glb"
    broken.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(SceneError, match=r"broken\.glb.*cannot be read as a mesh"):
        read_level_mesh(broken)
    with pytest.raises(SceneError, match="up axis"):
        read_level_mesh(broken, up="w")


def test_the_command_imports_an_obj_and_the_scene_validates(tmp_path, capsys):
    scene = trimesh.Scene()
    for n, m in _level().items():
        m = m.copy()
        m.apply_transform(np.vstack([np.hstack([Z_UP_TO_Y_UP, np.zeros((3, 1))]), [0, 0, 0, 1]]))
        scene.add_geometry(m, node_name=n, geom_name=n)
    obj = tmp_path / "level.obj"
    obj.write_text(scene.export(file_type="obj"))
    out = tmp_path / "level.json"
    assert main(["scene", "import", str(obj), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Crate: obstacle" in text and f"wrote {out}" in text
    doc = json.loads(out.read_text())
    assert doc["metadata"]["source"]["file"] == "level.obj"
    assert main(["scene", "validate", str(out)]) == 0


def test_the_spec_lists_the_default_rules_in_their_order():
    from pathlib import Path

    from npc_sdk.sim_reference.mesh_import import BUILTIN_RULES

    text = (Path(__file__).parents[2] / "spec" / "scene.md").read_text(encoding="utf-8")
    rows = re.findall(r"^   \| `(\w+)` \| (`.*`) \|$", text, flags=re.M)
    listed = [(p, code) for code, patterns in rows for p in re.findall(r"`([^`]+)`", patterns)]
    assert listed == list(BUILTIN_RULES)


def test_the_shipped_artist_house_is_its_glb_imported(tmp_path):
    """examples/levels/artist_house.json is what `scene import` makes of artist_house.glb today, and the
    glb what its build script writes."""
    import runpy
    from pathlib import Path

    here = Path(__file__).parents[2] / "examples" / "levels"
    built = runpy.run_path(str(here / "build_artist_house.py"))["write"](tmp_path / "artist_house.glb")
    doc, report = mesh_to_document(read_level_mesh(built), name="artist_house")
    shipped = json.loads((here / "artist_house.json").read_text())
    assert json.loads(json.dumps(doc)) == shipped
    assert [k for _, k in report.fitted] == ["stairs", "ramp", "ramp"] and report.boxes == 30
