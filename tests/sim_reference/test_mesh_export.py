"""npc-sdk scene export: a scene as binary glTF 2.0 that a third-party reader (trimesh) loads as the
same triangles, y up by a rotation, one named node per object code."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import trimesh  # a dev dependency: a glTF reader that is not ours

from npc_sdk.cli import main
from npc_sdk.runtime.contract import OBJECT_CODES
from npc_sdk.sim_reference.mesh import KINDS, Z_UP_TO_Y_UP, node_name, scene_glb, scene_triangles
from npc_sdk.sim_reference.scene import load_scene


def _chunks(data: bytes) -> tuple[dict, bytes]:
    magic, version, total = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, total) == (b"glTF", 2, len(data))
    n, kind = struct.unpack_from("<I4s", data, 12)
    assert kind == b"JSON" and n % 4 == 0
    document = json.loads(data[20 : 20 + n])
    m, kind = struct.unpack_from("<I4s", data, 20 + n)
    assert kind == b"BIN\0" and m % 4 == 0 and 28 + n + m == len(data)
    return document, data[28 + n : 28 + n + m]


@pytest.mark.parametrize("name", ["playground", "bench/levels/office.json", "bench/levels/keep.json"])
def test_an_exported_scene_loads_elsewhere_as_its_own_triangles_rotated_y_up(name, tmp_path):
    scene = load_scene(name)
    data = scene_glb(scene)
    document, binary = _chunks(data)
    assert document["asset"]["version"] == "2.0" and document["buffers"][0]["byteLength"] <= len(binary)
    verts, tris, codes, kinds = scene_triangles(scene, kinds=True)
    path = tmp_path / "level.glb"
    path.write_bytes(data)
    loaded = trimesh.load(path, force="scene", process=False)
    present = {
        (node_name(o.name, kind), o.code, k)
        for o in OBJECT_CODES
        for k, kind in enumerate(KINDS)
        if np.any((codes == o.code) & (kinds == k))
    }
    assert set(loaded.geometry) == {name for name, _, _ in present}
    for name, code, k in present:
        g = loaded.geometry[name]
        got = np.asarray(g.vertices)[np.asarray(g.faces)] @ Z_UP_TO_Y_UP  # back to z up (a rotation)
        want = verts[tris[(codes == code) & (kinds == k)]]
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, atol=1e-4 * max(scene.width, scene.depth))  # float32
    assert np.isclose(np.linalg.det(Z_UP_TO_Y_UP), 1.0)  # a rotation, never a mirror
    ground = loaded.geometry["ground"]
    np.testing.assert_allclose(ground.face_normals, [[0.0, 1.0, 0.0]] * len(ground.faces), atol=1e-6)
    low, high = loaded.bounds
    assert np.isclose(high[1], verts[:, 2].max(), atol=1e-3) and np.isclose(low[1], 0.0, atol=1e-3)
    nodes = {n["name"]: n["extras"]["object_code"] for n in document["nodes"]}
    assert all(nodes[name] == code for name, code, _ in present)


def test_the_command_writes_a_glb_and_refuses_another_suffix(tmp_path, capsys):
    out = tmp_path / "city.glb"
    assert main(["scene", "export", "city", "-o", str(out)]) == 0
    said = capsys.readouterr().out
    triangles = len(scene_triangles(load_scene("city"))[1])
    assert f"{triangles} triangles" in said and out.read_bytes()[:4] == b"glTF"
    assert main(["scene", "export", "city", "-o", str(tmp_path / "city.obj")]) == 1
    assert "must end in .glb" in capsys.readouterr().err
    assert not (tmp_path / "city.obj").exists()
