"""A scene as the triangles a game engine holds: the input of a NavMesh bake (Recast), and of export.

:func:`scene_triangles` turns every primitive into a closed surface of triangles (metres, z up), each
with the object code of its solid: prisms (walls, boxes, slabs, buildings) as their top, sides and,
when they stand above the ground, bottom; ramps as their sloped top, sides and ends; stairs as one
block per tread; and the ground floor as a plane over the whole scene. Top faces wind
counter-clockwise seen from above (their normals point up), as Recast's walkable-slope test wants.
"""

from __future__ import annotations

import itertools
import json
import struct

import numpy as np

from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME, OBJECT_CODES
from npc_sdk.sim_reference.scene import DIRECTIONS, Rect, Scene, Solid

__all__ = ["KINDS", "Z_UP_TO_Y_UP", "node_name", "scene_glb", "scene_triangles", "triangulate"]

GROUND = OBJECT_CODE_BY_NAME["ground"]


def triangulate(poly: tuple[tuple[float, float], ...]) -> list[tuple[int, int, int]]:
    """Ear-clipping triangulation of a simple polygon (either winding): index triples, each
    counter-clockwise."""
    pts = [tuple(map(float, p)) for p in poly]
    n = len(pts)
    area = 0.5 * sum(pts[i - 1][0] * pts[i][1] - pts[i][0] * pts[i - 1][1] for i in range(n))
    order = list(range(n)) if area > 0 else list(range(n))[::-1]
    tris: list[tuple[int, int, int]] = []

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def inside(p, a, b, c) -> bool:
        return cross(a, b, p) >= -1e-12 and cross(b, c, p) >= -1e-12 and cross(c, a, p) >= -1e-12

    guard = 0
    while len(order) > 3 and guard < 10 * n * n:
        guard += 1
        m = len(order)
        for k in range(m):
            i0, i1, i2 = order[k - 1], order[k], order[(k + 1) % m]
            a, b, c = pts[i0], pts[i1], pts[i2]
            if cross(a, b, c) <= 1e-12:  # reflex or flat: not an ear
                continue
            if any(inside(pts[j], a, b, c) for j in order if j not in (i0, i1, i2)):
                continue
            tris.append((i0, i1, i2))
            order.pop(k)
            break
        else:  # no ear (rounding): fan out what is left
            break
    for k in range(1, len(order) - 1):
        tris.append((order[0], order[k], order[k + 1]))
    return tris


class _Mesh:
    def __init__(self) -> None:
        self.verts: list[tuple[float, float, float]] = []
        self.tris: list[tuple[int, int, int]] = []
        self.codes: list[int] = []
        self.kinds: list[int] = []
        self.kind = 0

    def add(self, pts, tris, code: int) -> None:
        base = len(self.verts)
        self.verts.extend(pts)
        self.tris.extend((a + base, b + base, c + base) for a, b, c in tris)
        self.codes.extend([code] * len(tris))
        self.kinds.extend([self.kind] * len(tris))

    def quad(self, a, b, c, d, code: int) -> None:
        """The quad a-b-c-d (in that order around it) as two triangles."""
        self.add([a, b, c, d], [(0, 1, 2), (0, 2, 3)], code)

    def prism(self, poly, bottom: float, top: float, code: int, with_bottom: bool) -> None:
        tri = triangulate(poly)
        self.add([(x, y, top) for x, y in poly], tri, code)
        if with_bottom:
            self.add([(x, y, bottom) for x, y in poly], [(a, c, b) for a, b, c in tri], code)
        n = len(poly)
        for i in range(n):
            (xa, ya), (xb, yb) = poly[i], poly[(i + 1) % n]
            self.quad((xa, ya, bottom), (xb, yb, bottom), (xb, yb, top), (xa, ya, top), code)


def _slope_frame(s: Solid) -> tuple[Rect, tuple[float, float]]:
    assert s.rect is not None
    return s.rect, DIRECTIONS[s.up]


def _ramp(mesh: _Mesh, s: Solid) -> None:
    """A ramp: its sloped top, the ground under it, its two sides and its two ends."""
    r, (ux, uy) = _slope_frame(s)
    corners = [(r.x0, r.y0), (r.x1, r.y0), (r.x1, r.y1), (r.x0, r.y1)]

    def h(x: float, y: float) -> float:
        return s.surface(x, y)

    top = [(x, y, h(x, y)) for x, y in corners]
    mesh.quad(top[0], top[1], top[2], top[3], s.code)  # counter-clockwise from above
    base = [(x, y, s.bottom) for x, y in corners]
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        if h(*a) - s.bottom < 1e-9 and h(*b) - s.bottom < 1e-9:
            continue  # the low end of a ramp from the ground: no face
        mesh.quad(base[i], base[(i + 1) % 4], top[(i + 1) % 4], top[i], s.code)
    del ux, uy


def _stairs(mesh: _Mesh, s: Solid) -> None:
    """Stairs: a block from the ground to each tread's height, one per tread."""
    r, (ux, uy) = _slope_frame(s)
    n = s.steps
    for k in range(n):
        h = s.low + (s.top - s.low) * (k + 1) / n
        if ux:
            span = (r.x1 - r.x0) / n
            a = r.x0 + k * span if ux > 0 else r.x1 - (k + 1) * span
            poly = ((a, r.y0), (a + span, r.y0), (a + span, r.y1), (a, r.y1))
        else:
            span = (r.y1 - r.y0) / n
            a = r.y0 + k * span if uy > 0 else r.y1 - (k + 1) * span
            poly = ((r.x0, a), (r.x1, a), (r.x1, a + span), (r.x0, a + span))
        mesh.prism(poly, s.bottom, h, s.code, with_bottom=False)


KINDS = ("prism", "ramp", "stairs")
"""The primitive kinds :func:`scene_triangles` tells apart with ``kinds``."""


def scene_triangles(scene: Scene, ground: bool = True, kinds: bool = False) -> tuple[np.ndarray, ...]:
    """The scene's triangles: vertices (N, 3) float64 (metres, z up), triangles (M, 3) int32 (top
    faces counter-clockwise seen from above), and each triangle's object code (M,) uint8; with
    ``kinds``, then each triangle's primitive kind (M,) uint8, an index into :data:`KINDS`. With
    ``ground``, the ground floor (z = 0) is a plane of two triangles over the whole scene."""
    mesh = _Mesh()
    if ground:
        w, d = scene.width, scene.depth
        mesh.quad((0.0, 0.0, 0.0), (w, 0.0, 0.0), (w, d, 0.0), (0.0, d, 0.0), GROUND)
    for s in scene.solids:
        mesh.kind = KINDS.index(s.kind)
        if s.kind == "prism":
            mesh.prism(s.polygon, s.bottom, s.top, s.code, with_bottom=s.bottom > 1e-9)
        elif s.kind == "ramp":
            _ramp(mesh, s)
        else:
            _stairs(mesh, s)
    verts = np.asarray(mesh.verts, np.float64).reshape(-1, 3)
    tris = np.asarray(mesh.tris, np.int32).reshape(-1, 3)
    codes = np.asarray(mesh.codes, np.uint8)
    a, b, c = (verts[tris[:, k]] for k in range(3))
    solid = np.linalg.norm(np.cross(b - a, c - a), axis=1) > 1e-9  # a ramp's side at its low end: none
    if kinds:
        return verts, tris[solid], codes[solid], np.asarray(mesh.kinds, np.uint8)[solid]
    return verts, tris[solid], codes[solid]


Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""npc-sdk's frame (z up) to glTF's (y up, by its specification): a rotation of -90 degrees about x,
``(x, y, z) -> (x, z, -y)``, never a mirror, so windings and handedness survive."""

_COLOURS = {
    "ground": (0.55, 0.55, 0.5),
    "wall": (0.75, 0.72, 0.65),
    "building": (0.45, 0.5, 0.6),
    "ramp": (0.85, 0.6, 0.3),
    "stairs": (0.8, 0.4, 0.7),
    "platform": (0.4, 0.65, 0.55),
    "obstacle": (0.8, 0.2, 0.25),
}
"""Base colours of the exported materials, so the level reads at a glance in an engine's viewer."""


def node_name(code: str, kind: str) -> str:
    """The exported node of a code's primitives of one kind: the code's name (``wall``); for ramps and
    stairs of another code, ``CODE.KIND`` (``platform.stairs``), so that an import fits them again."""
    return code if kind == "prism" or kind == code else f"{code}.{kind}"


def scene_glb(scene: Scene, triangles: tuple[np.ndarray, ...] | None = None) -> bytes:
    """The scene's triangles (``triangles``: :func:`scene_triangles` with ``kinds``, computed when not
    given) as a binary glTF 2.0 file (``.glb``): y up (:data:`Z_UP_TO_Y_UP`), metres, one node, mesh
    and material per object code and primitive kind, named by :func:`node_name` (``wall``,
    ``stairs``, ``platform.stairs``) so that an engine, or an import back, maps names to codes. The
    vertices are shared by the primitives (one float32 POSITION accessor), each node's triangles its
    own uint32 index accessor; the asset's ``extras.npc_sdk`` says the scene, the frame and the codes."""
    verts, tris, codes, kinds = scene_triangles(scene, kinds=True) if triangles is None else triangles
    positions = (verts @ Z_UP_TO_Y_UP.T).astype("<f4")
    blobs: list[bytes] = [positions.tobytes()]
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": positions.nbytes, "target": 34962}]
    accessors: list[dict] = [
        {
            "bufferView": 0,
            "componentType": 5126,
            "count": len(positions),
            "type": "VEC3",
            "min": positions.min(axis=0).tolist(),
            "max": positions.max(axis=0).tolist(),
        }
    ]
    meshes, nodes, materials = [], [], []
    offset = positions.nbytes
    for code, (k, kind) in itertools.product(OBJECT_CODES, enumerate(KINDS)):
        mine = tris[(codes == code.code) & (kinds == k)]
        if not len(mine):
            continue
        name = node_name(code.name, kind)
        index = np.ascontiguousarray(mine, "<u4").reshape(-1)
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": index.nbytes, "target": 34963})
        accessors.append(
            {"bufferView": len(views) - 1, "componentType": 5125, "count": len(index), "type": "SCALAR"}
        )
        blobs.append(index.tobytes())
        offset += index.nbytes
        colour = _COLOURS.get(code.name, (0.6, 0.6, 0.6))
        materials.append(
            {
                "name": name,
                "pbrMetallicRoughness": {"baseColorFactor": [*colour, 1.0], "metallicFactor": 0.0},
            }
        )
        meshes.append(
            {
                "name": name,
                "primitives": [
                    {
                        "attributes": {"POSITION": 0},
                        "indices": len(accessors) - 1,
                        "material": len(materials) - 1,
                    }
                ],
            }
        )
        nodes.append({"name": name, "mesh": len(meshes) - 1, "extras": {"object_code": code.code}})
    binary = b"".join(blobs)
    document = {
        "asset": {
            "version": "2.0",
            "generator": "npc-sdk scene export",
            "extras": {
                "npc_sdk": {
                    "scene": scene.name,
                    "frame": "y up, metres; npc-sdk's (x, y, z) is glTF's (x, z, -y)",
                    "object_codes": {o.name: o.code for o in OBJECT_CODES},
                }
            },
        },
        "scene": 0,
        "scenes": [{"name": scene.name, "nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(binary)}],
    }
    text = json.dumps(document, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 4)  # chunks are 4-byte aligned: JSON pads with spaces, BIN with zeros
    binary += b"\0" * (-len(binary) % 4)
    total = 12 + 8 + len(text) + 8 + len(binary)
    return b"".join(
        [
            struct.pack("<4sII", b"glTF", 2, total),
            struct.pack("<I4s", len(text), b"JSON"),
            text,
            struct.pack("<I4s", len(binary), b"BIN\0"),
            binary,
        ]
    )
