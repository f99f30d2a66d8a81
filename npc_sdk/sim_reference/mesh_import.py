"""A level's triangle mesh into a scene: ``npc-sdk scene import LEVEL.glb|.gltf|.obj -o level.json``.

The importer reads the file with trimesh (every node's triangles in world space, the node, mesh and
material names beside them), turns the file's up axis into npc-sdk's z up by a rotation (glTF is y up by
its specification, as most OBJ exporters are; ``up`` says otherwise), gives every node an object code
from its names (:class:`CodeRules`), and then does what Recast's rasteriser does, in the sim's terms:

1. **Stairs and ramps** named as such are fitted first: a connected piece whose treads are equal
   risers along one axis becomes a ``stairs`` primitive, a plane sloping along one axis a ``ramp``,
   when it stands on the ground (both primitives are solid down to it). The walk graph knows their
   risers and slopes as the generated levels' own.
2. **Everything else is voxelised** into columns of ``cell`` metres. Down each column's centre a
   vertical line meets the surfaces; a closed surface (outward normals, as engines export them) is
   solid between a face looking down and the face looking up above it, a surface with nothing to close
   it (a floor plane, a roof sheet) is a thin span of ``cell_height``. Walls are vertical faces, which
   a vertical line never meets: each is moved half a cell into its solid and marks the columns it
   crosses, so the column whose centre it passes holds it, and a wall thinner than a cell still
   stands one cell thick. Heights are rounded to ``cell_height`` (tops up, bottoms down); spans closer
   than that merge; a column with more separate spans than the world holds closes its smallest gaps.
3. **Equal spans of neighbouring columns merge** into axis-aligned ``box`` primitives (greedy
   rectangles), so that the scene's physics, ray caster and walk graph are the ones every scene uses.

The ground is z = 0: the top of the nodes named as ground (``*ground*``, ``*terrain*``), or else the
mesh's lowest point, after the rotation. Spans at the ground are its floor; what lies below is cut.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from npc_sdk.errors import SceneError
from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME, OBJECT_CODES
from npc_sdk.runtime.controller import ControllerParams
from npc_sdk.sim_reference.scene import MAX_HEIGHT, MAX_SIZE, MAX_SOLIDS
from npc_sdk.sim_reference.scene_doc import FORMAT, VERSION
from npc_sdk.sim_reference.world import DEFAULT_CELL, DEFAULT_LAYERS
from npc_sdk.validation import FieldChecker, describe, read_json_document

__all__ = [
    "BUILTIN_RULES",
    "CODES_FORMAT",
    "UP_AXES",
    "CodeRules",
    "ImportParams",
    "ImportReport",
    "LevelMesh",
    "fit_kind",
    "import_level",
    "load_code_rules",
    "mesh_to_document",
    "read_level_mesh",
]

CODES_FORMAT = "npc-sdk/codes"
SUFFIXES = (".glb", ".gltf", ".obj")

UP_AXES: dict[str, np.ndarray] = {
    "z": np.eye(3),
    "-z": np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]),
    "y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),
    "x": np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]),
    "-x": np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]]),
}
"""The file's up axis to npc-sdk's z up: rotations (determinant +1), never mirrors. ``y`` (glTF's, and
most OBJ exporters') is ``(x, y, z) -> (x, -z, y)``, the inverse of ``scene export``'s."""

BUILTIN_RULES: tuple[tuple[str, str], ...] = (
    *((p, "ground") for p in ("*ground*", "*terrain*")),
    *((p, "stairs") for p in ("*stair*", "*step*")),
    *((p, "ramp") for p in ("*ramp*", "*slope*", "*incline*")),
    *((p, "obstacle") for p in ("*prop*", "*crate*", "*barrel*", "*obstacle*", "*cover*", "*box*")),
    *((p, "platform") for p in ("*platform*", "*floor*", "*slab*", "*roof*", "*bridge*", "*walkway*")),
    *((p, "platform") for p in ("*balcony*", "*deck*", "*landing*", "*mezzanine*")),
    *((p, "building") for p in ("*building*", "*house*", "*tower*")),
    *((p, "wall") for p in ("*wall*", "*fence*", "*rail*", "*parapet*", "*barrier*")),
)
"""The default mapping of names to object codes, tried in order on a node's name, then its mesh's,
then its material's (case-insensitive globs). A name none matches is ``wall``. ``scene export`` names
its nodes after the codes themselves, so an exported scene imports with the codes it had."""

_PRIMITIVE_CODES = ("wall", "building", "ramp", "stairs", "platform", "obstacle")
_GROUND = OBJECT_CODE_BY_NAME["ground"]
_PLATFORM = OBJECT_CODE_BY_NAME["platform"]


# ---------------------------------------------------------------------------------------------------
# Object codes from names
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CodeRules:
    """Names to object codes: ``rules`` (glob, code name) first, then, with ``builtin``, the default
    rules (:data:`BUILTIN_RULES`), then ``default``."""

    rules: tuple[tuple[str, str], ...] = ()
    builtin: bool = True
    default: str = "wall"
    source: str | None = None

    def code_of(self, names: Sequence[str]) -> tuple[str, str | None]:
        """The code name for a node with these names (node, mesh, material), and the rule that gave it
        (``None``: the default). After the file's own rules, a name that is a code's (``wall``), or
        ``scene export``'s ``CODE.KIND`` (``platform.stairs``), is that code."""
        for name in names:
            exported = _exported(name)
            if exported and not self.rules:
                return exported[0], "exported name"
        rules = self.rules + (BUILTIN_RULES if self.builtin else ())
        for pattern, code in rules:
            for name in names:
                if name and fnmatch.fnmatchcase(name.lower(), pattern.lower()):
                    return code, pattern
        return self.default, None


def _exported(name: str) -> tuple[str, str] | None:
    """(code, kind) of a node ``scene export`` names: ``CODE`` or ``CODE.ramp`` / ``CODE.stairs``."""
    code, _, kind = name.lower().partition(".")
    if code in (*_PRIMITIVE_CODES, "ground") and kind in ("", "ramp", "stairs"):
        return code, kind or "prism"
    return None


def fit_kind(names: Sequence[str], code: str) -> str | None:
    """Which primitive a node's pieces are fitted as: ``stairs`` or ``ramp`` for those codes, or an
    exported ``CODE.stairs`` / ``CODE.ramp``; ``None``: voxelised."""
    for name in names:
        exported = _exported(name)
        if exported and exported[1] != "prism":
            return exported[1]
    return code if code in ("stairs", "ramp") else None


def load_code_rules(path: str | Path | None) -> CodeRules:
    """A code mapping file (``spec/scene.md`` "Importing a mesh"), or the default rules for ``None``::

    {"format": "npc-sdk/codes", "version": 1,
     "rules": [{"match": "SM_Crate*", "code": "obstacle"}], "builtin": true, "default": "wall"}
    """
    if path is None:
        return CodeRules()
    c = FieldChecker(SceneError, str(path))
    d = c.obj(
        read_json_document(Path(path), SceneError),
        "$",
        ("format", "version"),
        ("rules", "builtin", "default"),
    )
    if d["format"] != CODES_FORMAT:
        raise c.fail("$.format", f"is {describe(d['format'])}", f'"{CODES_FORMAT}"')
    if isinstance(d["version"], bool) or d["version"] != 1:
        raise c.fail("$.version", f"is {describe(d['version'])}", "1")
    allowed = " ".join((*_PRIMITIVE_CODES, "ground"))

    def code(value: Any, where: str) -> str:
        if not isinstance(value, str) or value not in (*_PRIMITIVE_CODES, "ground"):
            raise c.fail(where, f"is {describe(value)}", f"one of {allowed}")
        return value

    raw = d.get("rules", [])
    if not isinstance(raw, list):
        raise c.fail("$.rules", f"is {describe(raw)}", "an array of {match, code}")
    rules = []
    for i, r in enumerate(raw):
        e = c.obj(r, f"$.rules[{i}]", ("match", "code"))
        pattern = c.string(e["match"], f"$.rules[{i}].match")
        if not pattern:
            raise c.fail(f"$.rules[{i}].match", "is empty", 'a glob such as "SM_Crate*"')
        rules.append((pattern, code(e["code"], f"$.rules[{i}].code")))
    builtin = d.get("builtin", True)
    if not isinstance(builtin, bool):
        raise c.fail("$.builtin", f"is {describe(builtin)}", "true or false")
    return CodeRules(tuple(rules), builtin, code(d.get("default", "wall"), "$.default"), str(path))


# ---------------------------------------------------------------------------------------------------
# Reading the mesh
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LevelMesh:
    """A level's triangles in npc-sdk's frame (metres, z up, not yet placed): ``verts`` (N, 3),
    ``tris`` (M, 3) and each triangle's ``part`` (M,), an index into ``parts``: (node, mesh, material)."""

    verts: np.ndarray
    tris: np.ndarray
    part: np.ndarray
    parts: tuple[tuple[str, str, str], ...]
    source: str
    up: str = "z"
    scale: float = 1.0


def read_level_mesh(path: str | Path, up: str = "y", scale: float = 1.0) -> LevelMesh:
    """Every node's triangles of a glTF 2.0 (``.glb``, ``.gltf``) or OBJ file, in world space (node
    transforms applied), rotated from the file's ``up`` axis to z up and scaled to metres."""
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise SceneError(
            f"is a {p.suffix or 'suffix-less'} file", file=p, expected="a .glb, .gltf or .obj mesh"
        )
    if up not in UP_AXES:
        raise SceneError(f"up axis {up!r} is unknown", file=p, expected="one of " + ", ".join(UP_AXES))
    if not (math.isfinite(scale) and scale > 0):
        raise SceneError(f"scale {scale!r} is not a positive number", file=p, expected="metres per unit > 0")
    if not p.is_file():
        raise SceneError("does not exist", file=p, expected="a mesh file")
    import trimesh  # the sim's mesh library: read here, and only here

    kwargs: dict[str, Any] = (
        {"split_objects": True, "group_material": False} if p.suffix.lower() == ".obj" else {}
    )
    try:
        loaded = trimesh.load_scene(p, process=False, **kwargs)
    except Exception as e:  # trimesh raises whatever its parser met: say which file it was
        raise SceneError(
            f"cannot be read as a mesh: {type(e).__name__}: {e}", file=p, expected="a valid mesh"
        ) from e
    rot = UP_AXES[up] * scale
    verts: list[np.ndarray] = []
    tris: list[np.ndarray] = []
    part: list[np.ndarray] = []
    parts: list[tuple[str, str, str]] = []
    base = 0
    for node in sorted(loaded.graph.nodes_geometry):
        transform, geometry_name = loaded.graph[node]
        geometry = loaded.geometry.get(geometry_name)
        faces = getattr(geometry, "faces", None)
        if geometry is None or faces is None or len(faces) == 0:
            continue  # a line, a point cloud or an empty mesh: nothing to stand on
        v = np.asarray(geometry.vertices, np.float64)
        m = np.asarray(transform, np.float64)
        world = v @ m[:3, :3].T + m[:3, 3]
        f = np.asarray(faces, np.int64)
        if np.linalg.det(m[:3, :3]) < 0:  # a mirrored node turns its windings over: turn them back
            f = f[:, ::-1]
        if not np.all(np.isfinite(world)):
            raise SceneError("has a vertex that is not a finite number", file=p, path=f"node {node!r}")
        material = getattr(getattr(geometry.visual, "material", None), "name", None) or ""
        verts.append(world @ rot.T)
        tris.append(f + base)
        part.append(np.full(len(f), len(parts), np.int32))
        parts.append((str(node), str(geometry_name), str(material)))
        base += len(v)
    if not parts:
        raise SceneError("holds no triangles", file=p, expected="a mesh with at least one triangle")
    return LevelMesh(
        np.concatenate(verts), np.concatenate(tris), np.concatenate(part), tuple(parts), str(p), up, scale
    )


# ---------------------------------------------------------------------------------------------------
# Voxelisation (numba)
# ---------------------------------------------------------------------------------------------------


@njit(cache=True)
def _covers(ax, ay, bx, by, px, py):
    """Whether point p is on the inner side of edge a->b of a counter-clockwise triangle. A point on
    the edge itself is in when the edge runs down or, level, to +x (the triangle's left and bottom
    edges): a point on an edge two triangles share is in one of them, and a rectangle holds the
    centres in [x0, x1) x [y0, y1), as the world's rasteriser does."""
    e = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
    if e > 0.0:
        return True
    if e < 0.0:
        return False
    return by < ay or (by == ay and bx > ax)


@njit(cache=True)
def _centre_hits(verts, tris, codes, cell, nx, ny, out_cell, out_z, out_up, out_code):
    """Where the vertical line through each column's centre meets each non-vertical triangle: its cell,
    height, whether the triangle faces up, and its code. Returns the count."""
    n = 0
    for t in range(tris.shape[0]):
        a = verts[tris[t, 0]]
        b = verts[tris[t, 1]]
        c = verts[tris[t, 2]]
        area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if area == 0.0:
            continue
        up = area > 0.0
        if not up:  # wind it counter-clockwise seen from above for the edge tests
            b, c = c, b
            area = -area
        xmin = min(a[0], b[0], c[0])
        xmax = max(a[0], b[0], c[0])
        ymin = min(a[1], b[1], c[1])
        ymax = max(a[1], b[1], c[1])
        ix0 = max(int(math.ceil(xmin / cell - 0.5)), 0)
        ix1 = min(int(math.floor(xmax / cell - 0.5)), nx - 1)
        iy0 = max(int(math.ceil(ymin / cell - 0.5)), 0)
        iy1 = min(int(math.floor(ymax / cell - 0.5)), ny - 1)
        for iy in range(iy0, iy1 + 1):
            py = (iy + 0.5) * cell
            for ix in range(ix0, ix1 + 1):
                px = (ix + 0.5) * cell
                if not (
                    _covers(a[0], a[1], b[0], b[1], px, py)
                    and _covers(b[0], b[1], c[0], c[1], px, py)
                    and _covers(c[0], c[1], a[0], a[1], px, py)
                ):
                    continue
                wa = (b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)
                wb = (c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)
                wc = area - wa - wb
                if n >= out_z.shape[0]:
                    return -1
                out_cell[n] = iy * nx + ix
                out_z[n] = (wa * a[2] + wb * b[2] + wc * c[2]) / area
                out_up[n] = up
                out_code[n] = codes[t]
                n += 1
    return n


@njit(cache=True)
def _clip(px, py, pz, m, axis, bound, keep_above):
    """Sutherland-Hodgman: the polygon (px, py, pz)[:m] clipped to coordinate ``axis`` >= or <=
    ``bound``, in place into new arrays. Returns them and the new count."""
    qx = np.empty(12)
    qy = np.empty(12)
    qz = np.empty(12)
    k = 0
    for i in range(m):
        j = (i + 1) % m
        ui = px[i] if axis == 0 else py[i]
        uj = px[j] if axis == 0 else py[j]
        di = (ui - bound) if keep_above else (bound - ui)
        dj = (uj - bound) if keep_above else (bound - uj)
        if di >= 0.0:
            qx[k], qy[k], qz[k] = px[i], py[i], pz[i]
            k += 1
        if (di >= 0.0) != (dj >= 0.0) and di != dj:
            s = di / (di - dj)
            qx[k] = px[i] + s * (px[j] - px[i])
            qy[k] = py[i] + s * (py[j] - py[i])
            qz[k] = pz[i] + s * (pz[j] - pz[i])
            k += 1
    return qx, qy, qz, k


@njit(cache=True)
def _wall_column(px, py, pz, x0, y0, cell, face, lonely):
    """The height range (lo, hi) a moved vertical triangle (px, py, pz)[:3] takes in the column of
    the square at (x0, y0); (inf, -inf) when the column does not hold it."""
    xmin, xmax, ymin, ymax, ux, uy, s0, s1, mx, my = face
    none = (np.inf, -np.inf)
    # a column holds the face when the face enters its square
    qx, qy, qz, m = _clip(px, py, pz, 3, 0, x0, True)
    qx, qy, qz, m = _clip(qx, qy, qz, m, 0, x0 + cell, False)
    qx, qy, qz, m = _clip(qx, qy, qz, m, 1, y0, True)
    qx, qy, qz, m = _clip(qx, qy, qz, m, 1, y0 + cell, False)
    if m == 0:
        return none
    lo = np.inf
    hi = -np.inf
    qx0 = np.inf
    qx1 = -np.inf
    qy0 = np.inf
    qy1 = -np.inf
    for i in range(m):
        lo = min(lo, qz[i])
        hi = max(hi, qz[i])
        qx0, qx1 = min(qx0, qx[i]), max(qx1, qx[i])
        qy0, qy1 = min(qy0, qy[i]), max(qy1, qy[i])
    # a face running along an axis must pass into the square's inside; a face standing across it
    # (constant on that axis) is in the square (x0, x0 + cell] holding that value: a face moved onto a
    # cell's edge came from the centre line of the cell below, and the world takes a centre on a
    # footprint's left or bottom edge, not its right or top
    if xmax > xmin and not (qx1 > x0 and qx0 < x0 + cell):
        return none
    if xmax == xmin and not (x0 < xmin <= x0 + cell):
        return none
    if ymax > ymin and not (qy1 > y0 and qy0 < y0 + cell):
        return none
    if ymax == ymin and not (y0 < ymin <= y0 + cell):
        return none
    # the column holds the face where its centre is beside the face, not past its ends (as the
    # world's rasteriser takes a cell whose centre is inside a footprint); a face beside no centre
    # marks its middle's column, so that a post thinner than a cell stands
    cx = x0 + 0.5 * cell
    cy = y0 + 0.5 * cell
    if uy == 0.0:  # along x: the centres in [x0, x1), as for a footprint
        beside = xmin <= cx < xmax
    elif ux == 0.0:
        beside = ymin <= cy < ymax
    else:
        sc = cx * ux + cy * uy
        beside = s0 - 1e-9 <= sc <= s1 + 1e-9
    middle = lonely and x0 < mx <= x0 + cell and y0 < my <= y0 + cell
    if not (beside or middle):
        return none
    return lo, hi


@njit(cache=True)
def _wall_spans(verts, tris, codes, vertical, cell, nx, ny, out_cell, out_lo, out_hi, out_code):
    """Vertical triangles, moved half a cell against their normal (into their solid): for each column
    the moved triangle crosses, its height range there. Returns the count."""
    n = 0
    px = np.empty(12)
    py = np.empty(12)
    pz = np.empty(12)
    for t in range(tris.shape[0]):
        if not vertical[t]:
            continue
        a = verts[tris[t, 0]]
        b = verts[tris[t, 1]]
        c = verts[tris[t, 2]]
        nxv = (b[1] - a[1]) * (c[2] - a[2]) - (b[2] - a[2]) * (c[1] - a[1])
        nyv = (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2])
        norm = math.sqrt(nxv * nxv + nyv * nyv)
        if norm == 0.0:
            continue
        ox = -nxv / norm * 0.5 * cell
        oy = -nyv / norm * 0.5 * cell
        for k, v in enumerate((a, b, c)):
            px[k] = v[0] + ox
            py[k] = v[1] + oy
            pz[k] = v[2]
        xmin = min(px[0], px[1], px[2])
        xmax = max(px[0], px[1], px[2])
        ymin = min(py[0], py[1], py[2])
        ymax = max(py[0], py[1], py[2])
        ux = -nyv / norm  # along the face
        uy = nxv / norm
        s0 = min(px[0] * ux + py[0] * uy, px[1] * ux + py[1] * uy, px[2] * ux + py[2] * uy)
        s1 = max(px[0] * ux + py[0] * uy, px[1] * ux + py[1] * uy, px[2] * ux + py[2] * uy)
        sm = 0.5 * (s0 + s1) - (px[0] * ux + py[0] * uy)
        mx = px[0] + sm * ux  # the face's middle, on the moved line
        my = py[0] + sm * uy
        if uy == 0.0:  # is the face beside no column's centre (a post thinner than a cell)?
            lonely = (math.ceil(xmin / cell - 0.5) + 0.5) * cell >= xmax
        elif ux == 0.0:
            lonely = (math.ceil(ymin / cell - 0.5) + 0.5) * cell >= ymax
        else:
            lonely = s1 - s0 < cell
        ix0 = max(int(math.floor(xmin / cell - 1e-7)), 0)
        ix1 = min(int(math.floor(xmax / cell)), nx - 1)
        iy0 = max(int(math.floor(ymin / cell - 1e-7)), 0)
        iy1 = min(int(math.floor(ymax / cell)), ny - 1)
        for iy in range(iy0, iy1 + 1):
            for ix in range(ix0, ix1 + 1):
                face = (xmin, xmax, ymin, ymax, ux, uy, s0, s1, mx, my)
                lo, hi = _wall_column(px, py, pz, ix * cell, iy * cell, cell, face, lonely)
                if hi <= lo:
                    continue
                if n >= out_lo.shape[0]:
                    return -1
                out_cell[n] = iy * nx + ix
                out_lo[n] = lo
                out_hi[n] = hi
                out_code[n] = codes[t]
                n += 1
    return n


MAX_RAW = 12
"""Separate spans a column may hold before enclosed pockets are filled and the world's layers apply."""

_SHEET_UP = 2
"""A span's bottom kind: the back of a face looking up that nothing closes below (a floor sheet; or
the top of a shell without a bottom face, whose inside is then a pocket of the solid)."""
_FACING_DOWN = 1
"""...a face looking down: an underside, the ceiling of the air below it."""
_WALL = 3
"""...a wall's face."""


@njit(cache=True)
def _columns(
    h_cell, h_z, h_up, h_code, w_cell, w_lo, w_hi, w_code, ncells, ch, out_b, out_t, out_c, out_k, count
):
    """Each column's solid spans from its centre hits (sorted by cell, then height) and wall spans
    (sorted by cell): solid from a face looking down to the face looking up above it (a winding count,
    so that nested solids hold), a thin span of ``ch`` for a face nothing closes; rounded to ``ch``
    (bottoms down, tops up); merged where they touch; the ground's own spans dropped. Each span keeps
    its code (the top's) and its bottom kind. Returns the number of columns that held more than
    ``MAX_RAW`` spans (their smallest gaps closed)."""
    MAXS = 64
    sb = np.empty(MAXS)
    st = np.empty(MAXS)
    sc = np.empty(MAXS, np.int64)
    sk = np.empty(MAXS, np.int64)
    nxg = out_b.shape[2]
    over = 0
    i = 0
    j = 0
    nh = h_cell.shape[0]
    nw = w_cell.shape[0]
    while i < nh or j < nw:
        cell = min(h_cell[i] if i < nh else ncells, w_cell[j] if j < nw else ncells)
        m = 0
        depth = 0
        start = 0.0
        while i < nh and h_cell[i] == cell:
            z = h_z[i]
            if not h_up[i]:
                if depth == 0:
                    start = z
                depth += 1
            elif depth > 0:
                depth -= 1
                if depth == 0 and m < MAXS:
                    sb[m], st[m], sc[m], sk[m] = start, z, h_code[i], _FACING_DOWN
                    m += 1
            elif m < MAXS:
                sb[m], st[m], sc[m], sk[m] = z - ch, z, h_code[i], _SHEET_UP
                m += 1
            i += 1
        if depth > 0 and m < MAXS:  # a face looking down that nothing closes: a sheet seen from below
            sb[m], st[m], sc[m], sk[m] = start, start + ch, 0, _FACING_DOWN
            m += 1
        while j < nw and w_cell[j] == cell:
            if m < MAXS:
                sb[m], st[m], sc[m], sk[m] = w_lo[j], w_hi[j], w_code[j], _WALL
                m += 1
            j += 1
        for k in range(m):
            sb[k] = max(math.floor(sb[k] / ch + 1e-3) * ch, 0.0)
            st[k] = math.ceil(st[k] / ch - 1e-3) * ch
            if st[k] <= sb[k]:
                st[k] = sb[k] + ch
        order = np.argsort(sb[:m], kind="mergesort")
        mb = np.empty(m)
        mt = np.empty(m)
        mc = np.empty(m, np.int64)
        mk = np.empty(m, np.int64)
        q = -1
        for k in order:
            if q >= 0 and sb[k] <= mt[q] + 0.5 * ch:
                if st[k] > mt[q] or (st[k] == mt[q] and sc[k] != 0 and mc[q] == 0):
                    mt[q] = max(mt[q], st[k])
                    mc[q] = sc[k]
            else:
                q += 1
                mb[q], mt[q], mc[q], mk[q] = sb[k], st[k], sc[k], sk[k]
        m = q + 1
        lo = 0  # the ground is z = 0: a span there no higher than a rounding is its floor
        while lo < m and mt[lo] <= ch + 1e-9:
            lo += 1
        m = _close_gaps(mb, mt, mc, mk, lo, m, MAX_RAW)
        if m < 0:
            over += 1
            m = -m
        iy = cell // nxg
        ix = cell - iy * nxg
        for k in range(lo, m):
            out_b[k - lo, iy, ix] = mb[k]
            out_t[k - lo, iy, ix] = mt[k]
            out_c[k - lo, iy, ix] = mc[k]
            out_k[k - lo, iy, ix] = mk[k]
        count[iy, ix] = m - lo
    return over


@njit(cache=True)
def _close_gaps(mb, mt, mc, mk, lo, m, most):
    """Close the smallest gaps of spans ``lo:m`` until at most ``most`` remain. Returns the new end,
    negated when any gap was closed."""
    closed = m - lo > most
    while m - lo > most:
        g = lo
        for k in range(lo, m - 1):
            if mb[k + 1] - mt[k] < mb[g + 1] - mt[g]:
                g = k
        mt[g] = mt[g + 1]
        mc[g] = mc[g + 1]
        for k in range(g + 1, m - 1):
            mb[k], mt[k], mc[k], mk[k] = mb[k + 1], mt[k + 1], mc[k + 1], mk[k + 1]
        m -= 1
    return -m if closed else m


@njit(cache=True)
def _fill_pockets(count, b, t, c, kind, opening):
    """Fill the air that lies inside solids: a pocket of air (air intervals of neighbouring columns
    that overlap by at least ``opening`` in height) that neither reaches the sky nor has a ceiling
    looking down at it is the inside of a shell drawn without its bottom (a box on the ground, a
    building's block). Openings lower than ``opening`` do not count: the thin edge of a wedge (a
    ramp's low end on a floor) would otherwise let the sky into it. Returns how many air intervals
    were filled."""
    L, ny, nx = b.shape
    n_nodes = (L + 1) * ny * nx
    label = np.full(n_nodes, -1, np.int64)
    queue = np.empty(n_nodes, np.int64)
    fill = np.zeros(n_nodes, np.bool_)
    filled = 0
    plane = ny * nx
    for start in range(n_nodes):
        k0 = start // plane
        cell0 = start - k0 * plane
        iy0 = cell0 // nx
        ix0 = cell0 - iy0 * nx
        n0 = count[iy0, ix0]
        if label[start] >= 0 or k0 > n0 or (k0 == 0 and n0 > 0 and b[0, iy0, ix0] <= 0.0):
            continue
        head = 0
        tail = 1
        queue[0] = start
        label[start] = start
        sky = False
        ceiling = False
        while head < tail:
            node = queue[head]
            head += 1
            k = node // plane
            cell = node - k * plane
            iy = cell // nx
            ix = cell - iy * nx
            n = count[iy, ix]
            if k == n:
                sky = True
            elif kind[k, iy, ix] == _FACING_DOWN:
                ceiling = True
            lo = 0.0 if k == 0 else t[k - 1, iy, ix]
            hi = np.inf if k == n else b[k, iy, ix]
            for d in range(4):
                jx = ix + (1 if d == 0 else -1 if d == 1 else 0)
                jy = iy + (1 if d == 2 else -1 if d == 3 else 0)
                if jx < 0 or jy < 0 or jx >= nx or jy >= ny:
                    continue
                nj = count[jy, jx]
                for kj in range(nj + 1):
                    lj = 0.0 if kj == 0 else t[kj - 1, jy, jx]
                    hj = np.inf if kj == nj else b[kj, jy, jx]
                    if hj <= lj or min(hi, hj) - max(lo, lj) < opening:
                        continue
                    other = kj * plane + jy * nx + jx
                    if label[other] < 0:
                        label[other] = start
                        queue[tail] = other
                        tail += 1
        if not sky and not ceiling:
            for q in range(tail):
                fill[queue[q]] = True
            filled += tail
    if filled == 0:
        return 0
    for iy in range(ny):  # merge the spans around each filled interval, top down
        for ix in range(nx):
            n = count[iy, ix]
            for k in range(n - 1, -1, -1):
                if not fill[k * plane + iy * nx + ix]:
                    continue
                if k == 0:
                    b[0, iy, ix] = 0.0
                    continue
                t[k - 1, iy, ix] = t[k, iy, ix]
                c[k - 1, iy, ix] = c[k, iy, ix]
                for q in range(k, n - 1):
                    b[q, iy, ix], t[q, iy, ix] = b[q + 1, iy, ix], t[q + 1, iy, ix]
                    c[q, iy, ix], kind[q, iy, ix] = c[q + 1, iy, ix], kind[q + 1, iy, ix]
                n -= 1
            count[iy, ix] = n
    return filled


@njit(cache=True)
def _limit_layers(count, b, t, c, kind, layers):
    """Close each column's smallest gaps until it holds at most ``layers`` spans. Returns how many
    columns needed it."""
    _, ny, nx = b.shape
    over = 0
    for iy in range(ny):
        for ix in range(nx):
            n = count[iy, ix]
            if n <= layers:
                continue
            over += 1
            mb = b[:n, iy, ix].copy()
            mt = t[:n, iy, ix].copy()
            mc = c[:n, iy, ix].copy()
            mk = kind[:n, iy, ix].copy()
            m = -_close_gaps(mb, mt, mc, mk, 0, n, layers)
            b[:m, iy, ix], t[:m, iy, ix], c[:m, iy, ix], kind[:m, iy, ix] = mb[:m], mt[:m], mc[:m], mk[:m]
            count[iy, ix] = m
    return over


@njit(cache=True)
def _rectangles(keys, out):
    """Greedy rectangles of equal keys over the (layers, ny, nx) grid ``keys`` (-1: empty): each a row
    run grown downwards while the next row holds the same run. Writes (key, ix0, iy0, ix1, iy1) rows
    (exclusive ends) into ``out``; returns their count."""
    layers, ny, nx = keys.shape
    used = np.zeros(keys.shape, np.bool_)
    n = 0
    for k in range(layers):
        for iy in range(ny):
            for ix in range(nx):
                key = keys[k, iy, ix]
                if key < 0 or used[k, iy, ix]:
                    continue
                x1 = ix + 1
                while x1 < nx and keys[k, iy, x1] == key and not used[k, iy, x1]:
                    x1 += 1
                y1 = iy + 1
                while y1 < ny:
                    ok = True
                    for x in range(ix, x1):
                        if keys[k, y1, x] != key or used[k, y1, x]:
                            ok = False
                            break
                    if not ok:
                        break
                    y1 += 1
                used[k, iy:y1, ix:x1] = True
                out[n, 0] = key
                out[n, 1] = ix
                out[n, 2] = iy
                out[n, 3] = x1
                out[n, 4] = y1
                n += 1
    return n


# ---------------------------------------------------------------------------------------------------
# Fitting stairs and ramps
# ---------------------------------------------------------------------------------------------------


def _pieces(tris: np.ndarray, verts: np.ndarray, members: np.ndarray) -> list[np.ndarray]:
    """The connected pieces of the triangles ``members`` (indices into ``tris``): triangles sharing a
    vertex position belong together."""
    if members.size == 0:
        return []
    keys = np.round(verts[tris[members]].reshape(-1, 3), 5)
    _, vid = np.unique(keys, axis=0, return_inverse=True)
    vid = vid.reshape(-1, 3)
    parent = list(range(int(vid.max()) + 1))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b, c in vid.tolist():
        ra, rb, rc = find(a), find(b), find(c)
        parent[rb] = ra
        parent[find(rc)] = ra
    roots = np.array([find(int(a)) for a in vid[:, 0]])
    return [members[roots == r] for r in np.unique(roots)]


def _normals(verts: np.ndarray, tris: np.ndarray) -> np.ndarray:
    a, b, c = (verts[tris[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def _fit_stairs(verts: np.ndarray, tris: np.ndarray, piece: np.ndarray, tol: float) -> dict | None:
    """A ``stairs`` primitive for a piece: equal treads rising along one axis, on the ground."""
    pts = verts[tris[piece]].reshape(-1, 3)
    if pts[:, 2].min() > tol:
        return None
    normals = _normals(verts, tris[piece])
    flat = piece[normals[:, 2] > 0.999]
    if flat.size == 0:
        return None
    heights = verts[tris[flat]][:, :, 2].mean(axis=1)
    groups = np.round(heights / tol)
    levels = np.array([heights[groups == g].mean() for g in np.unique(groups)])
    levels = levels[levels > tol]
    n = len(levels)
    if n < 2:
        return None
    riser = float(levels[-1] - levels[0]) / (n - 1)
    if riser <= 0 or np.abs(np.diff(levels) - riser).max() > 2 * tol:
        return None
    low = float(levels[0] - riser)
    if low < -2 * tol:
        return None
    low = 0.0 if low < 2 * tol else round(low, 6)
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    centres = []
    for h in levels:
        near = flat[np.abs(heights - h) <= tol]
        p = verts[tris[near]].reshape(-1, 3)
        centres.append(0.5 * (p[:, :2].min(axis=0) + p[:, :2].max(axis=0)))
    cs = np.array(centres)
    for axis, (plus, minus) in enumerate((("+x", "-x"), ("+y", "-y"))):
        along = np.diff(cs[:, axis])
        other = cs[:, 1 - axis]
        depth = (hi[axis] - lo[axis]) / n
        if np.abs(other - other[0]).max() > tol or depth <= 0:
            continue
        if np.all(np.abs(along - depth) <= tol):
            up = plus
        elif np.all(np.abs(along + depth) <= tol):
            up = minus
        else:
            continue
        return {
            "type": "stairs",
            "min": [float(lo[0]), float(lo[1])],
            "max": [float(hi[0]), float(hi[1])],
            "bottom": low,
            "top": round(float(levels[-1]), 6),
            "steps": n,
            "up": up,
        }
    return None


def _fit_ramp(verts: np.ndarray, tris: np.ndarray, piece: np.ndarray, tol: float) -> dict | None:
    """A ``ramp`` primitive for a piece: one plane sloping along an axis over its footprint, on the ground."""
    pts = verts[tris[piece]].reshape(-1, 3)
    if pts[:, 2].min() > tol:
        return None
    normals = _normals(verts, tris[piece])
    sloped = (normals[:, 2] > 0.2) & (normals[:, 2] < 0.9999)
    if not sloped.any():
        return None
    n0 = normals[sloped][0]
    if np.abs(normals[sloped] - n0).max() > 1e-3:
        return None
    axis = 0 if abs(n0[0]) > abs(n0[1]) else 1
    if abs(n0[1 - axis]) > 1e-3:
        return None  # slopes across the axes: not a ramp the format holds
    top = verts[tris[piece[sloped]]].reshape(-1, 3)
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    if np.abs(top[:, :2].min(axis=0) - lo).max() > tol or np.abs(top[:, :2].max(axis=0) - hi).max() > tol:
        return None  # the slope does not cover the piece's footprint (a landing, a side wall)
    rises_to_plus = n0[axis] < 0  # the surface rises against its normal's horizontal part
    return {
        "type": "ramp",
        "min": [float(lo[0]), float(lo[1])],
        "max": [float(hi[0]), float(hi[1])],
        "bottom": max(float(top[:, 2].min()), 0.0),
        "top": float(top[:, 2].max()),
        "up": ("+x", "+y")[axis] if rises_to_plus else ("-x", "-y")[axis],
    }


# ---------------------------------------------------------------------------------------------------
# The whole import
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImportParams:
    """How a mesh is voxelised; the defaults are the sim's (``spec/scene.md``)."""

    cell: float = DEFAULT_CELL
    """Column size (m): the world's heightfield cell."""
    cell_height: float = 0.01
    """Heights are rounded to this (m); a surface nothing closes is a span this thick."""
    margin: float = 1.0
    """Ground left around the mesh on each side (m)."""
    layers: int = DEFAULT_LAYERS
    """Separate spans a column may hold (the world's)."""
    walkable_slope: float = 45.0
    """Degrees: a sloped surface steeper than this is not fitted as a ramp."""
    step_height: float = field(default_factory=lambda: ControllerParams().step_height)
    """What the body climbs (m): air that opens to the rest by less than this is closed in (a pocket
    inside a shell drawn without its bottom)."""
    body_height: float = field(default_factory=lambda: ControllerParams().body_height)
    """The body's height (m): recorded with the scene's source only; the import does not use it (the
    walk graph takes the body's height from the controller's parameters)."""


@dataclass
class ImportReport:
    """What an import did: counts per node, the primitives it wrote, the columns it had to close."""

    source: str
    triangles: int
    parts: list[tuple[str, str, str | None, int]]
    """(node, code, rule that gave it or None for the default, triangles)."""
    fitted: list[tuple[str, str]]
    """(node, primitive type) of every stairs and ramp fitted."""
    unfitted: list[tuple[str, str]]
    """(node, code) of pieces named stairs or ramps that were voxelised instead, with the reason."""
    boxes: int
    closed_columns: int
    pockets: int
    """Air intervals filled as the inside of a solid drawn without its bottom."""
    size: tuple[float, float, float]
    seconds: float = 0.0

    def lines(self) -> list[str]:
        w, d, h = self.size
        out = [
            f"{self.source}: {self.triangles:,} triangles in {len(self.parts)} nodes -> "
            f"{w:g} x {d:g} x {h:g} m, {len(self.fitted)} stairs/ramps fitted, {self.boxes:,} boxes"
            f" ({self.seconds:.1f} s)"
        ]
        for node, code, rule, n in self.parts:
            out.append(f"  {node}: {code} ({'default' if rule is None else rule}), {n:,} triangles")
        for node, why in self.unfitted:
            out.append(f"  {node}: voxelised as boxes: {why}")
        if self.pockets:
            out.append(f"  {self.pockets:,} enclosed pockets of air filled (shells drawn without a bottom)")
        if self.closed_columns:
            out.append(
                f"  {self.closed_columns:,} columns held more separate spans than the world's layers: "
                "their smallest gaps were closed"
            )
        return out


def mesh_to_document(
    mesh: LevelMesh,
    rules: CodeRules | None = None,
    params: ImportParams | None = None,
    name: str | None = None,
) -> tuple[dict, ImportReport]:
    """A scene document (``spec/scene.md``) of a level mesh, and the report of what the import did."""
    t0 = time.perf_counter()
    rules = rules or CodeRules()
    prm = params or ImportParams()
    if not (prm.cell > 0 and prm.cell_height > 0 and prm.margin >= 0 and prm.layers >= 1):
        raise SceneError("import parameters out of range", file=mesh.source, expected="cell, cell_height > 0")
    tri_code, tri_fit, report_parts = _codes(mesh, rules)
    verts = mesh.verts.copy()
    verts[:, :2] += prm.margin - verts.min(axis=0)[:2]
    verts[:, 2] -= _ground_height(verts, mesh.tris, tri_code)
    extent = verts.max(axis=0)
    width = math.ceil((extent[0] + prm.margin) / prm.cell) * prm.cell
    depth = math.ceil((extent[1] + prm.margin) / prm.cell) * prm.cell
    top = max(math.ceil(extent[2] + 1.0), 1.0)
    if width > MAX_SIZE or depth > MAX_SIZE or top > MAX_HEIGHT:
        raise SceneError(
            f"is {width:g} x {depth:g} x {top:g} m after the import's rotation",
            file=mesh.source,
            expected=f"at most {MAX_SIZE:g} x {MAX_SIZE:g} x {MAX_HEIGHT:g} m (check --up and --scale)",
        )
    objects, keep, fitted, unfitted = _fit_pieces(mesh, verts, tri_code, tri_fit, prm)
    grid = (round(width / prm.cell), round(depth / prm.cell))
    boxes, closed, pockets = _voxelise(verts, mesh.tris[keep], tri_code[keep], grid, prm)
    objects.extend(boxes)
    if len(objects) > MAX_SOLIDS:
        raise SceneError(
            f"makes {len(objects):,} primitives",
            file=mesh.source,
            expected=f"at most {MAX_SOLIDS:,} (try a larger --cell)",
        )
    height = float(min(math.ceil(max([top, *(o["top"] + 1.0 for o in objects)])), MAX_HEIGHT))
    src = Path(mesh.source)
    document = {
        "format": FORMAT,
        "version": VERSION,
        "metadata": {
            "name": name or src.stem,
            "size": [width, depth],
            "height": height,
            "description": f"imported from {src.name} by npc-sdk scene import",
            "source": {
                "file": src.name,
                "sha256": hashlib.sha256(src.read_bytes()).hexdigest() if src.is_file() else "in memory",
                "import": {"up": mesh.up, "scale": mesh.scale, **asdict(prm)},
                "codes": rules.source or "built-in",
            },
        },
        "ground": {"z": 0},
        "objects": objects,
    }
    report = ImportReport(
        mesh.source,
        int(len(mesh.tris)),
        report_parts,
        fitted,
        unfitted,
        len(boxes),
        closed,
        pockets,
        (width, depth, height),
        time.perf_counter() - t0,
    )
    return document, report


def _codes(mesh: LevelMesh, rules: CodeRules) -> tuple[np.ndarray, np.ndarray, list]:
    """Each triangle's object code and what it is fitted as (0 voxelised, 1 stairs, 2 ramp), and the
    report's rows: (node, code, rule, triangles)."""
    codes, fits, rows = [], [], []
    counts = np.bincount(mesh.part, minlength=len(mesh.parts))
    for k, names in enumerate(mesh.parts):
        code, rule = rules.code_of(names)
        codes.append(OBJECT_CODE_BY_NAME[code])
        fits.append({"stairs": 1, "ramp": 2}.get(fit_kind(names, code) or "", 0))
        rows.append((names[0], code, rule, int(counts[k])))
    return np.asarray(codes, np.uint8)[mesh.part], np.asarray(fits, np.uint8)[mesh.part], rows


def _fit_pieces(
    mesh: LevelMesh, verts: np.ndarray, tri_code: np.ndarray, tri_fit: np.ndarray, prm: ImportParams
):
    """Stairs and ramp primitives of the pieces named so, the triangles left to voxelise, and the
    report's fitted and unfitted rows."""
    tris = mesh.tris
    normals = _normals(verts, tris)
    keep = np.ones(len(tris), bool)
    objects: list[dict] = []
    fitted: list[tuple[str, str]] = []
    unfitted: list[tuple[str, str]] = []
    tol = max(prm.cell_height, 1e-3)
    min_nz = math.cos(math.radians(prm.walkable_slope))
    names = {o.code: o.name for o in OBJECT_CODES}
    for fit_as, kind in ((1, "stairs"), (2, "ramp")):
        for piece in _pieces(tris, verts, np.nonzero(tri_fit == fit_as)[0]):
            node = mesh.parts[int(mesh.part[piece[0]])][0]
            fit = (_fit_stairs if kind == "stairs" else _fit_ramp)(verts, tris, piece, tol)
            if fit is not None and kind == "ramp":
                nz = normals[piece][:, 2]
                if nz[(nz > 0.2) & (nz < 0.9999)].min() < min_nz:
                    fit = None
            if fit is None:
                unfitted.append((node, f"not one {kind} standing on the ground along an axis"))
                continue
            code_name = names[int(tri_code[piece[0]])]
            fit = {**fit, "id": node}
            if code_name != kind:
                fit["code"] = "platform" if code_name == "ground" else code_name
            objects.append(fit)
            fitted.append((node, kind))
            keep[piece] = False
    return objects, keep, fitted, unfitted


def _voxelise(
    verts: np.ndarray, tris: np.ndarray, codes: np.ndarray, grid: tuple[int, int], prm: ImportParams
) -> tuple[list[dict], int, int]:
    """Box primitives of the triangles' columns, the columns whose gaps were closed, the pockets filled."""
    nx, ny = grid
    vertical = np.abs(_normals(verts, tris)[:, 2]) < 1e-6
    bound = int(sum(_bbox_cells(verts, tris[~vertical], prm.cell))) + 16
    h_cell = np.empty(bound, np.int64)
    h_z = np.empty(bound)
    h_up = np.empty(bound, np.bool_)
    h_code = np.empty(bound, np.uint8)
    nh = _centre_hits(verts, tris, codes, prm.cell, nx, ny, h_cell, h_z, h_up, h_code)
    wbound = int(sum(_bbox_cells(verts, tris[vertical], prm.cell, pad=2))) + 16
    w_cell = np.empty(wbound, np.int64)
    w_lo, w_hi = np.empty(wbound), np.empty(wbound)
    w_code = np.empty(wbound, np.uint8)
    nw = _wall_spans(verts, tris, codes, vertical, prm.cell, nx, ny, w_cell, w_lo, w_hi, w_code)
    assert nh >= 0 and nw >= 0, "hit buffers are sized from the triangles' bounding boxes"
    ho = np.lexsort((~h_up[:nh], h_z[:nh], h_cell[:nh]))  # at one height, a top closes before a bottom opens
    wo = np.argsort(w_cell[:nw], kind="stable")
    out_b = np.zeros((MAX_RAW, ny, nx))
    out_t = np.zeros((MAX_RAW, ny, nx))
    out_c = np.zeros((MAX_RAW, ny, nx), np.int64)
    out_k = np.zeros((MAX_RAW, ny, nx), np.int64)
    count = np.zeros((ny, nx), np.int64)
    closed = _columns(
        h_cell[:nh][ho], h_z[:nh][ho], h_up[:nh][ho], h_code[:nh][ho].astype(np.int64),
        w_cell[:nw][wo], w_lo[:nw][wo], w_hi[:nw][wo], w_code[:nw][wo].astype(np.int64),
        nx * ny, prm.cell_height, out_b, out_t, out_c, out_k, count,
    )  # fmt: skip
    pockets = _fill_pockets(count, out_b, out_t, out_c, out_k, prm.step_height)
    closed += _limit_layers(count, out_b, out_t, out_c, out_k, prm.layers)
    layers = max(int(count.max()), 1)
    boxes = _boxes(out_b[:layers], out_t[:layers], out_c[:layers], count, prm.cell)
    return boxes, int(closed), int(pockets)


def _ground_height(verts: np.ndarray, tris: np.ndarray, codes: np.ndarray) -> float:
    """The height that becomes z = 0: the lowest face looking up of the nodes named as ground
    (``*ground*``, ``*terrain*``), or, with none, the mesh's lowest point."""
    mine = tris[codes == _GROUND]
    if len(mine):
        up = _normals(verts, mine)[:, 2] > 0.5
        if up.any():
            return float(verts[mine[up]][:, :, 2].min())
    return float(verts[:, 2].min())


def _bbox_cells(verts: np.ndarray, tris: np.ndarray, cell: float, pad: int = 1) -> np.ndarray:
    """Per triangle, the columns its bounding box spans (an upper bound of its hits)."""
    if len(tris) == 0:
        return np.zeros(0)
    p = verts[tris]
    span = (p[:, :, :2].max(axis=1) - p[:, :, :2].min(axis=1)) / cell
    return np.prod(np.floor(span) + 1 + pad, axis=1)


def _boxes(
    out_b: np.ndarray, out_t: np.ndarray, out_c: np.ndarray, count: np.ndarray, cell: float
) -> list[dict]:
    """Box primitives of equal (bottom, top, code) spans in neighbouring columns."""
    layers, ny, nx = out_b.shape
    filled = np.arange(layers)[:, None, None] < count[None]
    if not filled.any():
        return []
    triples = np.stack([out_b[filled], out_t[filled], out_c[filled].astype(np.float64)], axis=1)
    uniq, inverse = np.unique(np.round(triples, 6), axis=0, return_inverse=True)
    keys = np.full((layers, ny, nx), -1, np.int64)
    keys[filled] = inverse.reshape(-1)
    rects = np.empty((int(filled.sum()), 5), np.int64)
    n = _rectangles(keys, rects)
    names = {o.code: o.name for o in OBJECT_CODES}
    out = []
    for key, ix0, iy0, ix1, iy1 in rects[:n].tolist():
        b, t, c = uniq[key]
        code = int(c)
        name = names.get(code, "wall")
        if code in (0, _GROUND) or name not in _PRIMITIVE_CODES:
            name = "platform" if code in (_GROUND, _PLATFORM) else "wall"
        x0, y0, x1, y1 = ix0 * cell, iy0 * cell, ix1 * cell, iy1 * cell
        box: dict[str, Any] = {
            "type": "box",
            "footprint": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
            "top": round(float(t), 6),
            "code": name,
        }
        if b > 0:
            box["bottom"] = round(float(b), 6)
        out.append(box)
    return out


def import_level(
    path: str | Path,
    out: str | Path,
    *,
    up: str = "y",
    scale: float = 1.0,
    codes: str | Path | None = None,
    params: ImportParams | None = None,
    name: str | None = None,
) -> ImportReport:
    """Import the mesh at ``path`` into the scene file ``out`` (written to a temporary name, checked by
    the sim's own loader and walk graph, then renamed). Returns the report."""
    from npc_sdk.io import atomic_write_text
    from npc_sdk.sim_reference.navgraph import check_scene_runs
    from npc_sdk.sim_reference.scene import parse_scene

    rules = load_code_rules(codes)
    mesh = read_level_mesh(path, up, scale)
    document, report = mesh_to_document(mesh, rules, params, name)
    scene = parse_scene(document, file=out)
    check_scene_runs(scene)
    atomic_write_text(Path(out), json.dumps(document, indent=1) + "\n")
    return report
