"""Build ``artist_house.glb``: a level made the way a level artist makes one, to show ``npc-sdk scene
import`` a mesh that exists only as glTF. Rooms behind 0.2 m walls with doorways, a staircase of
0.3 m treads to an upper floor, a loading ramp to a dock, crates in and beside doorways, a low
mezzanine sheet: every piece a closed trimesh box or wedge, named as artists name nodes
(``SM_Wall_North``, ``Stairs_Main``, ``Crate_03``), in glTF's frame (y up).

    python examples/levels/build_artist_house.py [OUT.glb]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
Z_UP_TO_Y_UP = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)


def box(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float) -> trimesh.Trimesh:
    """A closed box over [x0, x1] x [y0, y1] x [z0, z1] (z up), outward normals."""
    m = trimesh.creation.box(extents=(x1 - x0, y1 - y0, z1 - z0))
    m.apply_translation(((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2))
    return m


def wedge(x0: float, y0: float, x1: float, y1: float, h0: float, h1: float) -> trimesh.Trimesh:
    """A ramp over [x0, x1] x [y0, y1], its slope ``h0`` high at x0 and ``h1`` at x1, solid to the ground."""
    v = [(x0, y0, 0), (x1, y0, 0), (x1, y1, 0), (x0, y1, 0), (x0, y0, h0), (x1, y0, h1), (x1, y1, h1)]
    v.append((x0, y1, h0))
    faces = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4), (3, 6, 2), (3, 7, 6)]
    if h1 > 0:
        faces += [(1, 2, 6), (1, 6, 5)]
    if h0 > 0:
        faces += [(0, 4, 7), (0, 7, 3)]
    return trimesh.Trimesh(np.array(v, float), np.array(faces), process=False)


def level() -> dict[str, trimesh.Trimesh]:
    """The level's named nodes (z up)."""
    h = 3.0  # storey height
    t = 0.2  # wall thickness
    n: dict[str, trimesh.Trimesh] = {"SM_Ground": box(-4, -4, -0.1, 34, 26, 0.0)}
    # the house: 20 x 14 m, two rooms on the ground floor, the hall's upper floor over its east part
    n["SM_Wall_South_A"] = box(0, 0, 0, 6, t, h * 2)
    n["SM_Wall_South_B"] = box(7.6, 0, 0, 20, t, h * 2)  # a 1.6 m front door at x 6..7.6
    n["SM_Wall_North"] = box(0, 14 - t, 0, 20, 14, h * 2)
    n["SM_Wall_West"] = box(0, 0, 0, t, 14, h * 2)
    n["SM_Wall_East_A"] = box(20 - t, 0, 0, 20, 5, h)
    n["SM_Wall_East_B"] = box(20 - t, 7, 0, 20, 14, h)  # the back door at y 5..7, onto the dock
    n["SM_Wall_East_Upper"] = box(20 - t, 0, h, 20, 14, h * 2)
    n["SM_Wall_Inner_A"] = box(9, t, 0, 9 + t, 6, h)
    n["SM_Wall_Inner_B"] = box(9, 7.4, 0, 9 + t, 14 - t, h)  # a 1.4 m inner doorway at y 6..7.4
    # stairs in the hall: 15 risers of 0.2 m, treads 0.3 m, rising along +x to the upper floor's edge
    treads = [box(9.5 + 0.3 * k, 10, 0, 9.8 + 0.3 * k, 12, 0.2 * (k + 1)) for k in range(15)]
    n["Stairs_Main"] = trimesh.util.concatenate(treads)
    n["Floor_Upper"] = box(14, t, h - 0.3, 20 - t, 14 - t, h)  # the upper floor, 0.3 m thick
    # a low mezzanine in the west room: a walkable deck 0.9 m up, reached by a short ramp from the east
    n["Deck_Mezzanine"] = box(1, 9, 0.7, 5, 13.5, 0.9)
    n["Ramp_Deck"] = wedge(5, 11, 8, 12.5, 0.9, 0.0)
    # outside: a loading dock east of the back door, 1.2 m high, and its ramp from the yard
    n["Platform_Dock"] = box(21, 3, 0, 27, 9, 1.2)
    n["Ramp_Loading"] = wedge(27, 3, 33, 5, 1.2, 0.0)
    n["SM_Trim_Dock"] = box(20, 5, 0, 20.01, 7, 0.01)  # a sliver at the door: nothing to stand on
    # props: crates as artists scatter them, one half in the inner doorway, a stack by the front door
    n["Crate_01"] = box(9.2, 6.0, 0, 9.9, 6.6, 0.7)
    n["Crate_02"] = box(4.6, 0.6, 0, 5.6, 1.6, 1.0)
    n["Crate_03"] = box(4.6, 0.6, 1.0, 5.4, 1.4, 1.8)
    n["Barrel_01"] = box(14, 2, 0, 14.6, 2.6, 1.0)
    n["Crate_Dock"] = box(23, 6.5, 1.2, 24, 7.5, 2.2)
    n["Prop_Table"] = box(16, 4, h, 17.5, 5, h + 0.8)  # on the upper floor
    return n


def write(out: Path) -> Path:
    scene = trimesh.Scene()
    for name, mesh in level().items():
        mesh = mesh.copy()
        mesh.apply_transform(Z_UP_TO_Y_UP)  # glTF is y up by its specification
        scene.add_geometry(mesh, node_name=name, geom_name=name)
    out.write_bytes(scene.export(file_type="glb"))
    return out


if __name__ == "__main__":
    print(f"wrote {write(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / 'artist_house.glb')}")
