"""Scene documents (``spec/scene.md``): strict loading into typed primitives.

A scene is JSON with metres and z up: a ground floor at z = 0, a list of solid primitives (slabs,
ramps, stairs, walls/boxes, buildings) and spawn regions. Every error is a
:class:`~npc_sdk.errors.SceneError` naming the file and the JSON path of the bad field.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from npc_sdk.errors import SceneError
from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME
from npc_sdk.sim_reference.scene_doc import FORMAT, VERSION
from npc_sdk.validation import FieldChecker, describe, read_json_document

__all__ = [
    "FORMAT",
    "VERSION",
    "Rect",
    "Scene",
    "Solid",
    "bundled_scene_path",
    "load_scene",
    "parse_scene",
]

DIRECTIONS = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}
BUNDLED = {"city": "city.json", "playground": "playground.json"}


@dataclass(frozen=True, slots=True)
class Rect:
    """An axis-aligned rectangle ``[x0, x1] x [y0, y1]``."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def polygon(self) -> tuple[tuple[float, float], ...]:
        return ((self.x0, self.y0), (self.x1, self.y0), (self.x1, self.y1), (self.x0, self.y1))

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)


@dataclass(frozen=True, slots=True)
class Solid:
    """A solid primitive after loading. Its top surface may slope (ramps) or step (stairs).

    ``kind`` is ``prism`` (footprint polygon from ``bottom`` to ``top``), ``ramp`` or ``stairs``
    (rectangle ``rect``, solid from ``bottom`` up to a surface rising from ``low`` to ``top``
    along ``up``, in ``steps`` treads for stairs).
    """

    kind: str
    code: int
    bottom: float
    top: float
    path: str
    """JSON path of the primitive it came from, for error messages."""
    polygon: tuple[tuple[float, float], ...]
    rect: Rect | None = None
    low: float = 0.0
    up: str = "+x"
    steps: int = 0

    def surface(self, x: float, y: float) -> float:
        """Height of the top surface at (x, y), which must lie inside the footprint."""
        if self.kind == "prism":
            return self.top
        r = self.rect
        assert r is not None
        ux, uy = DIRECTIONS[self.up]
        if ux:
            span = r.x1 - r.x0
            s = (x - r.x0) / span if ux > 0 else (r.x1 - x) / span
        else:
            span = r.y1 - r.y0
            s = (y - r.y0) / span if uy > 0 else (r.y1 - y) / span
        s = min(max(s, 0.0), 1.0)
        if self.kind == "ramp":
            return self.low + (self.top - self.low) * s
        k = min(int(s * self.steps), self.steps - 1)
        return self.low + (self.top - self.low) * (k + 1) / self.steps


@dataclass(frozen=True)
class Scene:
    """A validated scene."""

    name: str
    width: float
    depth: float
    height: float
    seed: int | None
    solids: tuple[Solid, ...]
    spawns: tuple[Rect, ...]
    document: Mapping[str, Any]
    source: str | None = None

    def to_json(self) -> str:
        return json.dumps(self.document, separators=(",", ":"))


class _SceneParser:
    def __init__(self, c: FieldChecker, width: float, depth: float, height: float) -> None:
        self.c, self.width, self.depth, self.height = c, width, depth, height

    def point(self, value: Any, path: str) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2:
            raise self.c.fail(path, f"is {describe(value)}", "a point [x, y]")
        x = self.c.number(value[0], f"{path}[0]", 0.0, self.width)
        y = self.c.number(value[1], f"{path}[1]", 0.0, self.depth)
        return x, y

    def z(self, value: Any, path: str) -> float:
        return self.c.number(value, path, 0.0, self.height)

    def rect(self, d: Mapping, path: str) -> Rect:
        x0, y0 = self.point(d["min"], f"{path}.min")
        x1, y1 = self.point(d["max"], f"{path}.max")
        if x1 - x0 <= 1e-6 or y1 - y0 <= 1e-6:
            raise self.c.fail(
                f"{path}.max",
                f"[{x1:g}, {y1:g}] is not above and right of min [{x0:g}, {y0:g}]",
                "max > min on both axes (a rectangle of positive area)",
            )
        return Rect(x0, y0, x1, y1)

    def polygon(self, value: Any, path: str) -> tuple[tuple[float, float], ...]:
        if not isinstance(value, list) or len(value) < 3:
            raise self.c.fail(
                path,
                "has fewer than 3 points" if isinstance(value, list) else f"is {describe(value)}",
                "a polygon of at least 3 [x, y] points",
            )
        pts = tuple(self.point(p, f"{path}[{i}]") for i, p in enumerate(value))
        n = len(pts)
        for i in range(n):
            if math.dist(pts[i], pts[(i + 1) % n]) < 1e-9:
                raise self.c.fail(f"{path}[{(i + 1) % n}]", "repeats the previous point", "distinct points")
        for i in range(n):
            for j in range(i + 2, n):
                if i == 0 and j == n - 1:
                    continue
                if _segments_cross(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]):
                    raise self.c.fail(
                        path, f"edges {i} and {j} cross (self-intersecting)", "a simple polygon"
                    )
        area = 0.5 * sum(pts[i][0] * pts[i - 1][1] - pts[i - 1][0] * pts[i][1] for i in range(len(pts)))
        if abs(area) < 1e-6:
            raise self.c.fail(path, "is degenerate (zero area)", "a polygon of positive area")
        return pts

    def code(self, d: Mapping, path: str, default: str) -> int:
        name = d.get("code", default)
        if not isinstance(name, str) or name not in OBJECT_CODE_BY_NAME or name in ("none", "ground", "goal"):
            kinds = "one of wall, building, ramp, stairs, platform, obstacle"
            raise self.c.fail(f"{path}.code", f"is {describe(name)}", kinds)
        return OBJECT_CODE_BY_NAME[name]

    def up(self, d: Mapping, path: str) -> str:
        if not isinstance(d["up"], str) or d["up"] not in DIRECTIONS:
            raise self.c.fail(f"{path}.up", f"is {describe(d['up'])}", '"+x", "-x", "+y" or "-y"')
        return d["up"]

    def top_above(self, bottom: float, top: float, path: str) -> None:
        if top <= bottom:
            raise self.c.fail(path, f"is {top:g}, not above the bottom {bottom:g}", "top > bottom")

    def solid(self, raw: Any, path: str) -> list[Solid]:
        c = self.c
        if not isinstance(raw, Mapping) or "type" not in raw:
            raise c.fail(
                path,
                f"is {describe(raw)} without a type" if isinstance(raw, Mapping) else f"is {describe(raw)}",
                "an object with a type: slab, ramp, stairs, wall, box, building",
            )
        t = raw["type"]
        common = ("type", "id", "code")
        if "id" in raw:
            c.string(raw["id"], f"{path}.id")
        if t == "slab":
            d = c.obj(raw, path, ("footprint", "top", "thickness"), common)
            top = self.z(d["top"], f"{path}.top")
            thick = c.number(d["thickness"], f"{path}.thickness", 0.0)
            if thick <= 0 or thick > top:
                raise c.fail(f"{path}.thickness", f"is {thick:g}", f"a number in (0, top = {top:g}]")
            return [
                Solid(
                    "prism",
                    self.code(d, path, "platform"),
                    top - thick,
                    top,
                    path,
                    self.polygon(d["footprint"], f"{path}.footprint"),
                )
            ]
        if t in ("wall", "box"):
            d = c.obj(raw, path, ("footprint", "top"), (*common, "bottom"))
            bottom = self.z(d.get("bottom", 0.0), f"{path}.bottom")
            top = self.z(d["top"], f"{path}.top")
            self.top_above(bottom, top, f"{path}.top")
            return [
                Solid(
                    "prism",
                    self.code(d, path, "wall"),
                    bottom,
                    top,
                    path,
                    self.polygon(d["footprint"], f"{path}.footprint"),
                )
            ]
        if t in ("ramp", "stairs"):
            extra = ("steps",) if t == "stairs" else ()
            d = c.obj(raw, path, ("min", "max", "bottom", "top", "up", *extra), common)
            return [self.incline(d, path, t)]
        if t == "building":
            d = c.obj(raw, path, ("min", "max", "height"), (*common, "access"))
            r = self.rect(d, path)
            h = self.z(d["height"], f"{path}.height")
            if h <= 0:
                raise c.fail(f"{path}.height", f"is {h:g}", "a height > 0")
            out = [Solid("prism", self.code(d, path, "building"), 0.0, h, path, r.polygon, rect=r)]
            access = d.get("access", [])
            if not isinstance(access, list):
                raise c.fail(f"{path}.access", f"is {describe(access)}", "an array of ramps and stairs")
            for i, a in enumerate(access):
                ap = f"{path}.access[{i}]"
                out.append(self.access(a, ap, r, h))
            return out
        raise c.fail(f"{path}.type", f"is {describe(t)}", "slab, ramp, stairs, wall, box or building")

    def incline(self, d: Mapping, path: str, kind: str) -> Solid:
        r = self.rect(d, path)
        low = self.z(d["bottom"], f"{path}.bottom")
        top = self.z(d["top"], f"{path}.top")
        self.top_above(low, top, f"{path}.top")
        steps = self.c.integer(d["steps"], f"{path}.steps", 1, 1000) if kind == "stairs" else 0
        return Solid(
            kind,
            self.code(d, path, kind),
            0.0,
            top,
            path,
            r.polygon,
            rect=r,
            low=low,
            up=self.up(d, path),
            steps=steps,
        )

    def access(self, raw: Any, path: str, b: Rect, h: float) -> Solid:
        """A ramp or stairs outside side ``side`` of building ``b``, rising from the ground to its roof."""
        c = self.c
        d = c.obj(raw, path, ("type", "side", "offset", "width", "length"), ("steps", "code"))
        if not isinstance(d["type"], str) or d["type"] not in ("ramp", "stairs"):
            raise c.fail(f"{path}.type", f"is {describe(d['type'])}", '"ramp" or "stairs"')
        side = d["side"]
        if not isinstance(side, str) or side not in DIRECTIONS:
            raise c.fail(f"{path}.side", f"is {describe(side)}", '"+x", "-x", "+y" or "-y"')
        off = c.number(d["offset"], f"{path}.offset", 0.0)
        w = c.number(d["width"], f"{path}.width", 0.0)
        length = c.number(d["length"], f"{path}.length", 0.0)
        if w <= 0 or length <= 0:
            raise c.fail(f"{path}.width" if w <= 0 else f"{path}.length", "is 0", "a length > 0")
        sx, sy = DIRECTIONS[side]
        along = (b.x1 - b.x0) if sx == 0 else (b.y1 - b.y0)
        if off + w > along + 1e-9:
            raise c.fail(
                f"{path}.offset",
                f"{off:g} + width {w:g} runs past the side ({along:g} m)",
                "offset + width <= the side's length",
            )
        if sx > 0:
            x0, x1, y0, y1 = b.x1, b.x1 + length, b.y0 + off, b.y0 + off + w
        elif sx < 0:
            x0, x1, y0, y1 = b.x0 - length, b.x0, b.y0 + off, b.y0 + off + w
        elif sy > 0:
            x0, x1, y0, y1 = b.x0 + off, b.x0 + off + w, b.y1, b.y1 + length
        else:
            x0, x1, y0, y1 = b.x0 + off, b.x0 + off + w, b.y0 - length, b.y0
        if x0 < 0 or y0 < 0 or x1 > self.width or y1 > self.depth:
            raise c.fail(
                path,
                f"reaches outside the scene ({x0:g}..{x1:g}, {y0:g}..{y1:g})",
                f"inside [0, {self.width:g}] x [0, {self.depth:g}]",
            )
        up = {"+x": "-x", "-x": "+x", "+y": "-y", "-y": "+y"}[side]  # rises towards the building
        steps = c.integer(d["steps"], f"{path}.steps", 1, 1000) if d["type"] == "stairs" else 0
        r = Rect(x0, y0, x1, y1)
        code = self.code(d, path, d["type"])
        return Solid(d["type"], code, 0.0, h, path, r.polygon, rect=r, low=0.0, up=up, steps=steps)


def _segments_cross(a, b, c, d) -> bool:
    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    return o1 * o2 < 0 and o3 * o4 < 0


MAX_SIZE = 1000.0
"""A scene is at most this many metres wide and deep (a 0.5 m heightfield of 2,000 x 2,000 cells, about
1 GB with its layers; the paper's map is 400 m)."""
MAX_HEIGHT = 200.0
"""...and at most this tall (m)."""
MAX_SOLIDS = 50_000
"""...and holds at most this many solids (the 400 m city holds 356)."""


def parse_scene(document: Any, *, file: str | Path | None = None) -> Scene:
    """Validate a parsed scene document. Raises :class:`SceneError` naming the file and JSON path."""
    c = FieldChecker(SceneError, None if file is None else str(file))
    d = c.obj(
        document, "$", ("format", "version", "metadata", "ground", "objects"), ("spawns", "description")
    )
    if d["format"] != FORMAT:
        raise c.fail("$.format", f"is {describe(d['format'])}", f'"{FORMAT}"')
    if isinstance(d["version"], bool) or d["version"] != VERSION:
        raise c.fail("$.version", f"is {describe(d['version'])}", str(VERSION))
    m = c.obj(d["metadata"], "$.metadata", ("name", "size", "height"), ("seed", "description", "source"))
    name = c.string(m["name"], "$.metadata.name")
    if "description" in m:
        c.string(m["description"], "$.metadata.description")
    if "source" in m:
        _check_source(c, m["source"])
    size = m["size"]
    if not isinstance(size, list) or len(size) != 2:
        raise c.fail("$.metadata.size", f"is {describe(size)}", "[width, depth] in metres")
    width = c.number(size[0], "$.metadata.size[0]", 1.0, MAX_SIZE)
    depth = c.number(size[1], "$.metadata.size[1]", 1.0, MAX_SIZE)
    height = c.number(m["height"], "$.metadata.height", 1.0, MAX_HEIGHT)
    seed = c.integer(m["seed"], "$.metadata.seed", 0, 2**63 - 1) if "seed" in m else None
    g = c.obj(d["ground"], "$.ground", ("z",))
    if c.number(g["z"], "$.ground.z") != 0.0:
        raise c.fail("$.ground.z", f"is {g['z']}", "0: the ground floor is z = 0 (h_t is measured from it)")
    p = _SceneParser(c, width, depth, height)
    objects = d["objects"]
    if not isinstance(objects, list):
        raise c.fail("$.objects", f"is {describe(objects)}", "an array of primitives")
    solids: list[Solid] = []
    for i, raw in enumerate(objects):
        solids.extend(p.solid(raw, f"$.objects[{i}]"))
        if len(solids) > MAX_SOLIDS:
            raise c.fail(f"$.objects[{i}]", f"makes more than {MAX_SOLIDS} solids", f"at most {MAX_SOLIDS}")
    spawns_raw = d.get("spawns", [{"min": [0, 0], "max": [width, depth]}])
    if not isinstance(spawns_raw, list) or not spawns_raw:
        raise c.fail("$.spawns", f"is {describe(spawns_raw)}", "a non-empty array of {min, max} regions")
    spawns = tuple(
        p.rect(c.obj(s, f"$.spawns[{i}]", ("min", "max")), f"$.spawns[{i}]") for i, s in enumerate(spawns_raw)
    )
    return Scene(name, width, depth, height, seed, tuple(solids), spawns, document, c.file)


def _check_source(c: FieldChecker, value: Any) -> None:
    """``metadata.source``: where an imported scene came from (``npc-sdk scene import``)."""
    src = c.obj(value, "$.metadata.source", ("file", "sha256", "import", "codes"))
    for key in ("file", "sha256", "codes"):
        c.string(src[key], f"$.metadata.source.{key}")
    params = src["import"]
    if not isinstance(params, Mapping):
        raise c.fail("$.metadata.source.import", f"is {describe(params)}", "the import's parameters")
    for key, v in params.items():
        if not (isinstance(v, str) or (isinstance(v, (int, float)) and not isinstance(v, bool))):
            raise c.fail(f"$.metadata.source.import.{key}", f"is {describe(v)}", "a number or a string")


GENERATED = re.compile(r"(city|rooms|compound|terraces|jumpstairs):(\d{1,9})")
"""``KIND:SEED``: a generated scene built in memory: ``city:SEED``, the default-sized city that
``npc-sdk scene generate --seed SEED`` writes, or one of ``sim_reference.levels.LEVEL_KINDS``."""


def load_scene(path: str | Path) -> Scene:
    """Read and validate the scene at ``path``; or a bundled scene by name (``city``, ``playground``);
    or ``city:SEED``, the 400 x 400 x 35 m city the generator makes from SEED (the bundled ``city`` is
    ``city:7``), or ``rooms:SEED``, ``compound:SEED``, ``terraces:SEED``, ``jumpstairs:SEED`` (the level
    generators of ``sim_reference.levels``), built in memory so that a config names a family of
    scenes without their files."""
    name = str(path)
    generated = GENERATED.fullmatch(name)
    if generated:
        kind, seed = generated.group(1), int(generated.group(2))
        if kind == "city":
            from npc_sdk.sim_reference.generator import city_document

            return parse_scene(city_document(seed=seed), file=name)
        from npc_sdk.sim_reference.levels import level_document

        return parse_scene(level_document(kind, seed), file=name)
    p = bundled_scene_path(name) if name in BUNDLED else Path(path)
    return parse_scene(read_json_document(p, SceneError), file=p)


def bundled_scene_path(name: str) -> Path:
    """Path of a scene shipped with npc-sdk: ``city`` (the default, 400 x 400 x 35 m) or ``playground``."""
    if name not in BUNDLED:
        raise SceneError(f"no bundled scene {name!r}", path="$", expected="one of " + ", ".join(BUNDLED))
    return Path(str(resources.files("npc_sdk.sim_reference").joinpath("scenes", BUNDLED[name])))
