"""Routes as a real NavMesh gives them: Recast/Detour (recastnavigation 1.5), the library Unity,
Unreal and Godot 4 bake their NavMeshes with, through a small extern "C" shim (``npc_recast.cpp``) and
cffi.

:class:`RecastNavMesh` bakes the scene's triangles (:func:`~npc_sdk.sim_reference.mesh.scene_triangles`,
the same triangles a level export writes) at the character's size (radius, height, step), with the
off-mesh links a level designer would place: one up and one down each riser of jump stairs, on their
centre line, and a link every ``LINK_SPACING`` metres along each ledge the character can jump up,
drop from or jump across (the walk graph's jump, drop and gap links away from stairs). A path query
gives a :class:`~npc_sdk.runtime.route.Route`: Detour's straight path, its corners only (``walk``
links), and each off-mesh link with its kind, read from the polygon path (Detour's straight path
drops the flag of a link that starts where the previous one ended). Places where an NPC was blocked
are cut out of the NavMesh for the query (``BLOCKED_RADIUS`` about each), as a tile cache's obstacles
do: the tiles they touch are baked again with the discs marked unwalkable, queried, and put back;
with no way around them, the route runs through them after all.

The shim is compiled on first use into ``$NPC_SDK_CACHE/recast`` (``g++`` and Debian's
``librecast-dev``; ``make recast`` builds it ahead).
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from npc_sdk.errors import NpcSdkError
from npc_sdk.runtime.contract import BLOCKED_RADIUS, LINK_CODES
from npc_sdk.runtime.controller import ControllerParams
from npc_sdk.runtime.route import Route

__all__ = ["LINK_SPACING", "RecastConfig", "RecastNavMesh", "build_library", "designer_links", "library"]

SOURCE = Path(__file__).with_name("npc_recast.cpp")
HEADER = Path(__file__).with_name("npc_recast.h")
INCLUDE = Path("/usr/include/recastnavigation")
LINK_SPACING = 4.0
"""Metres between the off-mesh links placed along one ledge (jump up, drop, gap)."""
LINK_REACH = 0.35
"""Metres an off-mesh link's ends lie back from the ledge (onto the eroded NavMesh)."""


@dataclass(frozen=True)
class RecastConfig:
    """How the NavMesh is baked: Recast's own parameters, the character's size by default."""

    cell_size: float = 0.15
    """Voxel width (m): half the character's radius, so the erosion is the radius exactly."""
    cell_height: float = 0.05
    agent_height: float = 1.8
    agent_radius: float = 0.3
    agent_climb: float = 0.27
    """The highest step walked (m): the walk graph's (the controller's 0.3 m less its margin)."""
    max_slope_degrees: float = 45.0
    max_edge_length: float = 12.0
    max_simplification_error: float = 1.3
    min_region_size: float = 2.0
    """Cells across the smallest region kept: a 1 m tread of jump stairs, less its ledge and the
    erosion, is a strip of a few cells, which Recast's usual 8 would drop."""
    merge_region_size: float = 20.0
    tile_cells: int = 96
    filter_ledge_spans: bool = False
    """Recast's ledge filter (``rcFilterLedgeSpans``) also drops every span whose lower and higher
    neighbours differ by more than a climb: stairs of 0.19 m risers on 0.25 m treads, two risers in
    one 0.15 m cell's neighbourhood, vanish. Off: the erosion by the radius keeps off ledges anyway."""

    @classmethod
    def for_body(cls, params: ControllerParams, step: float) -> RecastConfig:
        return cls(agent_height=params.body_height, agent_radius=params.body_radius, agent_climb=step)


def library() -> Path:
    """The compiled shim, built once per source version into ``$NPC_SDK_CACHE/recast``."""
    from npc_sdk.sim_reference.world import cache_dir

    digest = hashlib.sha256(SOURCE.read_bytes() + HEADER.read_bytes()).hexdigest()[:16]
    path = cache_dir() / "recast" / f"libnpc_recast-{digest}.so"
    if not path.exists():
        build_library(path)
    return path


def build_library(path: str | Path) -> Path:
    """Compile ``npc_recast.cpp`` against the system's Recast/Detour into ``path`` (atomically)."""
    path = Path(path)
    compiler = shutil.which(os.environ.get("CXX", "g++"))
    if compiler is None:
        raise NpcSdkError("the recast route source needs a C++ compiler (g++): apt install g++")
    if not (INCLUDE / "DetourNavMeshQuery.h").exists():
        raise NpcSdkError(
            f"the recast route source needs Recast/Detour's headers in {INCLUDE}: "
            "apt install librecast-dev (Debian), or build with --route-source sdk"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    cmd = [compiler, "-O2", "-std=c++11", "-shared", "-fPIC", f"-I{INCLUDE}", f"-I{SOURCE.parent}",
           "-o", str(tmp), str(SOURCE), "-lRecast", "-lDetour"]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise NpcSdkError(f"building the Recast shim failed ({' '.join(cmd)}):\n{run.stderr[-2000:]}")
    tmp.replace(path)
    return path


_FFI = None
_LIB = None


def _lib():
    global _FFI, _LIB
    if _LIB is None:
        import re

        import cffi

        ffi = cffi.FFI()
        text = re.sub(r"/\*.*?\*/", "", HEADER.read_text(), flags=re.S)
        lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
        defines = re.findall(r"#define (NPC_RECAST_\w+) (\d+)", text)
        ffi.cdef("\n".join(f"#define {n} {v}" for n, v in defines) + "\n" + "\n".join(lines))
        _LIB = ffi.dlopen(str(library()))
        _FFI = ffi
    return _FFI, _LIB


def _to_recast(p) -> np.ndarray:
    """SDK (x, y, z up) to Recast's (x, y up, z): a rotation, (x, z, -y)."""
    p = np.asarray(p, np.float64)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1).astype(np.float32)


def _from_recast(p) -> np.ndarray:
    p = np.asarray(p, np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


class RecastNavMesh:
    """A scene's NavMesh baked by Recast, with off-mesh links; :meth:`route` queries it."""

    def __init__(self, scene, graph, config: RecastConfig | None = None) -> None:
        from npc_sdk.sim_reference.mesh import scene_triangles

        self.scene = scene
        self.graph = graph
        self.config = config or RecastConfig(
            agent_height=graph.body_height, agent_radius=graph.body_radius, agent_climb=graph.step_height
        )
        ffi, lib = _lib()
        verts, tris, _ = scene_triangles(scene)
        rverts = np.ascontiguousarray(_to_recast(verts).reshape(-1))
        rtris = np.ascontiguousarray(tris.reshape(-1), np.int32)
        self.links = designer_links(scene, graph)
        n = len(self.links)
        starts = _to_recast(np.array([a for a, _, _ in self.links], np.float64).reshape(-1, 3))
        ends = _to_recast(np.array([b for _, b, _ in self.links], np.float64).reshape(-1, 3))
        link_verts = np.ascontiguousarray(np.concatenate([starts, ends], axis=1).reshape(-1))
        self._keep = [
            link_verts,
            np.full(n, 0.45, np.float32),
            np.zeros(n, np.uint8),  # one way: each direction is its own link, with its own kind
            np.ones(n, np.uint8),
            np.ones(n, np.uint16),
            np.array([k for _, _, k in self.links], np.uint32),
        ]
        links = ffi.new("npc_recast_links *")
        links.verts = ffi.from_buffer("float[]", self._keep[0]) if n else ffi.NULL
        links.radii = ffi.from_buffer("float[]", self._keep[1]) if n else ffi.NULL
        links.dirs = ffi.from_buffer("unsigned char[]", self._keep[2]) if n else ffi.NULL
        links.areas = ffi.from_buffer("unsigned char[]", self._keep[3]) if n else ffi.NULL
        links.flags = ffi.from_buffer("unsigned short[]", self._keep[4]) if n else ffi.NULL
        links.ids = ffi.from_buffer("unsigned int[]", self._keep[5]) if n else ffi.NULL
        links.count = n
        c = ffi.new("npc_recast_config *")
        for name, value in self.config.__dict__.items():
            setattr(c, name, int(value) if isinstance(value, bool) else value)
        out = ffi.new("npc_navmesh **")
        err = ffi.new("char[512]")
        rc = lib.npc_recast_build(
            ffi.from_buffer("float[]", rverts), len(verts), ffi.from_buffer("int[]", rtris), len(tris),
            c, links, out, err, 512,
        )  # fmt: skip
        if rc != 0:
            raise NpcSdkError(
                f"{scene.source or scene.name}: Recast could not bake a NavMesh: {ffi.string(err).decode()}"
            )
        self._mesh = ffi.gc(out[0], lib.npc_recast_free)
        self.polygons = int(lib.npc_recast_polygons(self._mesh))

    def polygons_xyz(self) -> list[np.ndarray]:
        """The NavMesh's polygons (not its links), each an (n, 3) array of SDK coordinates."""
        ffi, lib = _lib()
        cap = max(self.polygons, 1)
        verts = ffi.new(f"float[{18 * cap}]")
        counts = ffi.new(f"int[{cap}]")
        n = lib.npc_recast_dump(self._mesh, verts, counts, cap)
        flat = np.frombuffer(ffi.buffer(verts, 72 * cap), np.float32).reshape(cap, 6, 3)
        return [_from_recast(flat[i, : counts[i]]) for i in range(n)]

    def route(
        self,
        start: tuple[float, float, float],
        goal: tuple[float, float, float],
        avoid: tuple[tuple[float, float, float], ...] = (),
    ) -> Route | None:
        """Detour's path from ``start`` to ``goal`` as a route (corners, and off-mesh links with their
        kinds), around the ``avoid`` places (cut out of the NavMesh for this query) when another way
        exists; None when there is no path."""
        ffi, lib = _lib()
        cap = 4096
        pts = ffi.new(f"float[{3 * cap}]")
        kinds = ffi.new(f"int[{cap}]")
        count = ffi.new("int *")
        err = ffi.new("char[256]")
        a = ffi.new("float[3]", _to_recast(start).tolist())
        b = ffi.new("float[3]", _to_recast(goal).tolist())
        ext = ffi.new("float[3]", [1.0, 1.0, 1.0])
        av = np.array([[*_to_recast(p).tolist(), BLOCKED_RADIUS] for p in avoid], np.float32).reshape(-1)
        avp = ffi.from_buffer("float[]", av) if len(av) else ffi.NULL
        rc = lib.npc_recast_path(self._mesh, a, b, ext, avp, len(avoid), pts, kinds, cap, count, err, 256)
        if rc == lib.NPC_RECAST_NO_PATH and avoid:  # no way around: through the blocked places after all
            return self.route(start, goal)
        if rc == lib.NPC_RECAST_NO_PATH:
            return None
        if rc != 0:
            raise NpcSdkError(f"Detour path query failed: {ffi.string(err).decode()}")
        n = count[0]
        got = _from_recast(np.frombuffer(ffi.buffer(pts, 12 * n), np.float32).reshape(n, 3))
        codes = list(np.frombuffer(ffi.buffer(kinds, 4 * n), np.int32))
        got[0] = start
        if math.dist(got[-1][:2], goal[:2]) < 1.0:
            got[-1] = goal
        else:
            got = np.vstack([got, [goal]])
            codes.append(LINK_CODES["walk"])
        if len(got) < 2:
            got = np.vstack([got, [goal]])
            codes.append(LINK_CODES["walk"])
        return Route(got, codes)


def designer_links(scene, graph) -> list[tuple[tuple[float, float, float], tuple[float, float, float], int]]:
    """Off-mesh links as a level designer places them: ``(start, end, kind)`` in SDK coordinates."""
    from npc_sdk.sim_reference.scene import DIRECTIONS

    links = []
    step = graph.step_height
    for s in scene.solids:  # jump stairs: up and down each riser, on the centre line
        if s.kind != "stairs" or s.rect is None or s.steps < 1:
            continue
        riser = (s.top - s.low) / s.steps
        if riser <= step + 1e-6:
            continue
        r = s.rect
        ux, uy = DIRECTIONS[s.up]
        along = (r.x1 - r.x0) if ux else (r.y1 - r.y0)
        tread = along / s.steps
        cx, cy = (r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2
        start_u = (r.x0 if ux > 0 else r.x1) if ux else (r.y0 if uy > 0 else r.y1)
        sign = ux or uy
        for k in range(s.steps):
            u = start_u + sign * k * tread  # riser k
            lo = s.low + riser * k
            hi = s.low + riser * (k + 1)
            before, after = u - sign * tread / 2, u + sign * tread / 2
            if k == 0:
                before = u - sign * 0.6
            a = (before, cy, lo) if ux else (cx, before, lo)
            b = (after, cy, hi) if ux else (cx, after, hi)
            links.append((a, b, LINK_CODES["jump_up"]))
            links.append((b, a, LINK_CODES["drop"]))
    links.extend(_ledge_links(graph))
    return links


def _ledge_links(graph) -> list:
    """A link every ``LINK_SPACING`` metres along each ledge of the walk graph: its jump, drop and gap
    edges that are not on stairs (those have their own)."""
    from npc_sdk.sim_reference.navgraph import action_edges

    u, v = action_edges(graph)
    standing = _standing(graph)
    keep = standing[u] & standing[v]
    u, v = u[keep], v[keep]
    if len(u) == 0:
        return []
    cell = graph.world.heightfield.cell
    pu = np.array([graph.position(int(n)) for n in u])
    pv = np.array([graph.position(int(n)) for n in v])
    span = np.hypot(pv[:, 0] - pu[:, 0], pv[:, 1] - pu[:, 1])
    dz = pv[:, 2] - pu[:, 2]
    kind = np.where(span > 1.5 * cell, LINK_CODES["gap_jump"],
                    np.where(dz > 0, LINK_CODES["jump_up"], LINK_CODES["drop"]))  # fmt: skip
    kept: list = []
    taken: dict[int, list[np.ndarray]] = {}
    order = np.lexsort((pu[:, 1], pu[:, 0]))
    for i in order:
        k = int(kind[i])
        near = taken.setdefault(k, [])
        here = pu[i]
        if any(
            abs(p[2] - here[2]) < 0.5 and math.hypot(p[0] - here[0], p[1] - here[1]) < LINK_SPACING
            for p in near
        ):
            continue
        near.append(here)
        d = (pv[i, :2] - pu[i, :2]) / max(span[i], 1e-9)
        a = (float(pu[i, 0] - d[0] * LINK_REACH), float(pu[i, 1] - d[1] * LINK_REACH), float(pu[i, 2]))
        b = (float(pv[i, 0] + d[0] * LINK_REACH), float(pv[i, 1] + d[1] * LINK_REACH), float(pv[i, 2]))
        kept.append((a, b, k))
    return kept


def _standing(graph) -> np.ndarray:
    """Flat node mask: nodes with at least three of their four neighbours within a step of them (a
    ledge's edge, not a wall's top)."""
    h = graph.heights
    levels, ny, nx = h.shape
    pad = np.full((levels, ny + 2, nx + 2), np.nan, np.float32)
    pad[:, 1:-1, 1:-1] = h
    count = np.zeros(h.shape, np.int8)
    with np.errstate(invalid="ignore"):
        for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            nb = pad[:, 1 + dy : ny + 1 + dy, 1 + dx : nx + 1 + dx]
            near = np.zeros(h.shape, bool)
            for lv in range(levels):
                near |= np.abs(nb[lv][None] - h) <= graph.step_height
            count += near
    return ((count >= 3) & ~np.isnan(h)).reshape(-1)
