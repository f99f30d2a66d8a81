"""Level generators beyond the city: the kinds of level a game has, each a seeded scene document.

The city (``generator.city_document``) is streets, blocks and roofs. Games are also made of:

- ``rooms``: buildings with rooms on two floors: outer walls with 1.2-1.5 m doors, a 2 m corridor,
  rooms off it, an inner staircase with a landing up to an upper floor laid over the ground floor
  (a layered floor, walked over and under), rooms upstairs, balconies, and outside stairs;
- ``compound``: a walled compound: a perimeter wall with gates, a courtyard with small buildings, a
  rampart walk along the wall reached by stairs, a corner tower;
- ``terraces``: terraces and quays on a slope: platforms stepping up by 0.5-3 m, joined by stairs and
  ramps in places and ending in drops elsewhere, parapets, a quay with piers and gaps to jump;
- ``jumpstairs``: a square of platforms whose tops are reached only by stairs with 0.3 m risers on
  1 m treads, each riser a jump (``WalkGraph``'s ``jump_up``): the condition of the jump-stairs row.

Stairs vary as level designers build them: walkable risers of 0.15-0.25 m on 0.25-0.5 m treads, jump
risers of 0.3-0.5 m on 1 m treads (the controller's forward jump needs the run-up:
``navgraph.MIN_JUMP_TREAD``), ramps of 2-10 m. Object codes vary over shapes as hosts code them: a
floor may be ``building`` or ``platform``, a wall ``wall`` or ``building``, stairs ``stairs`` or
``platform`` (``CODE_CHOICES``). Everything comes from ``numpy.random.default_rng(seed)``: the same
seed, the same document. ``load_scene`` names them ``KIND:SEED`` (``rooms:3``), as ``city:SEED``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from npc_sdk.sim_reference.scene_doc import box as _box
from npc_sdk.sim_reference.scene_doc import document as _doc

__all__ = [
    "JUMP_RISERS",
    "JUMP_TREAD",
    "LEVEL_KINDS",
    "WALK_RISERS",
    "WALK_TREADS",
    "compound_document",
    "jumpstairs_document",
    "level_document",
    "rooms_document",
    "terraces_document",
]

WALK_RISERS = (0.15, 0.2, 0.25)
"""Risers (m) of the generators' walkable stairs: at most the controller's step, with its margin."""
WALK_TREADS = (0.25, 0.3, 0.4, 0.5)
"""Treads (m) of walkable stairs."""
JUMP_RISERS = (0.3, 0.4, 0.5)
"""Risers (m) of the generators' jump stairs: above a step, within the jump."""
JUMP_TREAD = 1.0
"""Tread (m) of every jump stair: the run-up a forward jump needs (``navgraph.MIN_JUMP_TREAD``)."""
STOREY = 3.0
"""Metres from one floor to the next in ``rooms``."""
SLAB = 0.3
"""Thickness (m) of an upper floor."""
WALL = 0.5
"""Thickness (m) of walls: one heightfield cell, so the sensor and the planner see them."""
DOOR_WIDTHS = (1.2, 1.3, 1.4, 1.5)
"""Widths (m) of doorways."""

CODE_CHOICES = {
    "floor": ("platform", "building"),
    "wall": ("wall", "wall", "building"),
    "stairs": ("stairs", "stairs", "platform"),
    "ramp": ("ramp", "ramp", "platform"),
    "roof": ("building", "platform"),
}
"""How hosts code each kind of shape, drawn per object: the policy must not tie a code to a shape."""


def _r(v: float) -> float:
    return round(float(v), 2)


def _grid(v: float) -> float:
    """``v`` on the heightfield's 0.5 m grid."""
    return round(float(v) * 2) / 2


class _Level:
    """A scene document in the making: primitives with drawn object codes, spawn regions."""

    def __init__(self, rng: np.random.Generator, name: str, size: float, height: float) -> None:
        self.rng = rng
        self.name, self.size, self.height = name, size, height
        self.objects: list[dict] = []
        self.spawns: list[dict] = []

    def code(self, shape: str) -> str:
        return str(self.rng.choice(CODE_CHOICES[shape]))

    def wall(self, x0, y0, x1, y1, top, bottom=0.0, shape="wall", kind="wall") -> None:
        if x1 - x0 < 1e-6 or y1 - y0 < 1e-6 or top - bottom < 1e-6:
            return
        code = self.code(shape)
        self.objects.append(_box(_r(x0), _r(y0), _r(x1), _r(y1), _r(top), _r(bottom), kind=kind, code=code))

    def slab(self, x0, y0, x1, y1, top, thickness=SLAB, shape="floor") -> None:
        if x1 - x0 < 1e-6 or y1 - y0 < 1e-6:
            return
        fp = [[_r(x0), _r(y0)], [_r(x1), _r(y0)], [_r(x1), _r(y1)], [_r(x0), _r(y1)]]
        self.objects.append(
            {
                "type": "slab",
                "footprint": fp,
                "top": _r(top),
                "thickness": _r(thickness),
                "code": self.code(shape),
            }
        )

    def block(self, x0, y0, x1, y1, top, shape="roof") -> None:
        """A solid from the ground to ``top`` (a terrace, a platform, a building)."""
        self.wall(x0, y0, x1, y1, top, shape=shape, kind="box")

    def stairs(self, x0, y0, x1, y1, bottom, top, up: str, riser: float, tread: float) -> tuple:
        """Stairs from ``bottom`` to ``top`` rising along ``up`` from the side of the rectangle where
        ``x0, y0`` (``+x``/``+y``) or ``x1, y1`` (``-x``/``-y``) lies; the rectangle's length along the
        rise is set by the steps: returns the rectangle used."""
        steps = max(1, round((top - bottom) / riser))
        length = steps * tread
        if up in ("+x", "-x"):  # the sides on the heightfield's 0.5 m grid: no cell half off the flight
            y0, y1 = _grid(y0), _grid(y1)
        else:
            x0, x1 = _grid(x0), _grid(x1)
        if up == "+x":
            x1 = x0 + length
        elif up == "-x":
            x0 = x1 - length
        elif up == "+y":
            y1 = y0 + length
        else:
            y0 = y1 - length
        self.objects.append(
            {
                "type": "stairs",
                "min": [_r(x0), _r(y0)],
                "max": [_r(x1), _r(y1)],
                "bottom": _r(bottom),
                "top": _r(top),
                "steps": int(steps),
                "up": up,
                "code": self.code("stairs"),
            }
        )
        return x0, y0, x1, y1

    def ramp(self, x0, y0, x1, y1, bottom, top, up: str) -> None:
        if up in ("+x", "-x"):
            y0, y1 = _grid(y0), _grid(y1)
        else:
            x0, x1 = _grid(x0), _grid(x1)
        self.objects.append(
            {
                "type": "ramp",
                "min": [_r(x0), _r(y0)],
                "max": [_r(x1), _r(y1)],
                "bottom": _r(bottom),
                "top": _r(top),
                "up": up,
                "code": self.code("ramp"),
            }
        )

    def spawn(self, x0, y0, x1, y1) -> None:
        if x1 - x0 >= 1.0 and y1 - y0 >= 1.0:
            self.spawns.append({"min": [_r(x0), _r(y0)], "max": [_r(x1), _r(y1)]})

    def walk_stairs(self) -> tuple[float, float]:
        """A walkable riser and tread."""
        return float(self.rng.choice(WALK_RISERS)), float(self.rng.choice(WALK_TREADS))

    def document(self, seed: int, description: str) -> dict:
        return _doc(self.name, self.size, self.height, seed, self.objects, self.spawns, description)


def _wall_with_doors(lv: _Level, a0, a1, fixed, axis: str, doors, top, bottom=0.0) -> None:
    """A wall along ``axis`` ("x": from x = a0 to a1 at y = fixed; "y": along y at x = fixed), ``WALL``
    thick on the high side of ``fixed``, with gaps ``doors`` [(start, width)] along it."""
    cuts = sorted((d0, d0 + w) for d0, w in doors)
    at = a0
    pieces = []
    for d0, d1 in cuts:
        pieces.append((at, d0))
        at = d1
    pieces.append((at, a1))
    for p0, p1 in pieces:
        if p1 - p0 < 0.1:
            continue
        if axis == "x":
            lv.wall(p0, fixed, p1, fixed + WALL, top, bottom)
        else:
            lv.wall(fixed, p0, fixed + WALL, p1, top, bottom)


def _door(lv: _Level, lo: float, hi: float) -> tuple[float, float]:
    """A doorway (start, width) in the wall between ``lo`` and ``hi``, 0.3 m in from each end, on the
    0.5 m grid; as wide as there is room for when the wall is short."""
    lo, hi = lo + 0.3, hi - 0.3
    w = min(float(lv.rng.choice(DOOR_WIDTHS)), max(hi - lo, 0.6))
    span = hi - lo - w
    start = lo + (math.floor(lv.rng.uniform(0, span) / 0.5) * 0.5 if span > 0 else 0.0)
    return start, w


# ---------------------------------------------------------------------------------------------------
# rooms: buildings with rooms on two floors
# ---------------------------------------------------------------------------------------------------


def _building(lv: _Level, bx0: float, by0: float, bx1: float, by1: float, room_west: float) -> None:
    """Two floors of rooms in the rectangle: a corridor along x, rooms on both sides, an inner
    staircase with a landing at the corridor's east end, rooms upstairs, a balcony, outside stairs."""
    rng = lv.rng
    top2 = STOREY + 2.5  # the upper storey's walls
    ix0, iy0, ix1, iy1 = bx0 + WALL, by0 + WALL, bx1 - WALL, by1 - WALL
    corridor = 2.0
    cy0 = iy0 + 0.5 * round(float(rng.uniform(4.0, (iy1 - iy0) - corridor - 4.5)) * 2)
    cy1 = cy0 + corridor
    # The stairwell: a strip south of the corridor's east end, open to the corridor: a 1.5 m entry,
    # flight 1 up to a landing, flight 2 on up to the upper floor, in one line rising west to east.
    riser, tread = lv.walk_stairs()
    mid = STOREY / 2
    entry, landing, well_w, arrival = 1.5, 1.5, 1.5, 2.0
    flight = round(mid / riser) * tread
    if ix1 - arrival - (entry + 2 * flight + landing) < ix0 + 6.0:  # a short building: steeper flights
        riser, tread = 0.25, 0.25
        flight = round(mid / riser) * tread
    well_x1 = ix1 - arrival  # flight 2 arrives on the upper floor along its rise
    well_x0 = well_x1 - (entry + 2 * flight + landing)
    wy0, wy1 = cy0 - well_w, cy0
    f1 = well_x0 + entry
    lv.stairs(f1, wy0, f1 + flight, wy1, 0.0, mid, "+x", riser, tread)
    lv.block(f1 + flight, wy0, f1 + flight + landing, wy1, mid, shape="floor")
    lv.stairs(f1 + flight + landing, wy0, well_x1, wy1, mid, STOREY, "+x", riser, tread)
    lv.wall(well_x0 - WALL, wy0, well_x0, wy1, STOREY - SLAB)  # the well's west end, below
    # The upper floor: slabs over the inside but the stairwell, east of which flight 2 arrives, and
    # railings round the well upstairs but where flight 2 arrives.
    lv.slab(ix0, iy0, ix1, wy0, STOREY)
    lv.slab(ix0, wy1, ix1, iy1, STOREY)
    lv.slab(ix0, wy0, well_x0, wy1, STOREY)
    lv.slab(well_x1, wy0, ix1, wy1, STOREY)
    lv.wall(well_x0, wy1, well_x1, wy1 + WALL, STOREY + 1.0, STOREY)
    lv.wall(well_x0 - WALL, wy0 - WALL, well_x1, wy0, STOREY + 1.0, STOREY)
    lv.wall(well_x0 - WALL, wy0, well_x0, wy1 + WALL, STOREY + 1.0, STOREY)  # and at its west end
    # Outside stairs up to the upper floor on the west side, some of them jump stairs: a door there.
    outside = None
    if rng.random() < 0.5:
        jump = rng.random() < 0.4
        r, t = (float(rng.choice(JUMP_RISERS)), JUMP_TREAD) if jump else lv.walk_stairs()
        length = round(STOREY / r) * t
        oy = iy1 - 2.5
        if length <= room_west - 2.0:
            lv.stairs(bx0 - length, oy - 0.25, bx0, oy + 1.75, 0.0, STOREY, "+x", r, t)
            outside = (oy, 1.5)
    # Outer walls, ground floor: doors on the south and the west (and the north, now and then).
    _wall_with_doors(lv, bx0, bx1, by0, "x", [_door(lv, ix0 + 1.0, well_x0 - 1.0)], STOREY)
    west = (cy0 + 0.25, float(rng.choice(DOOR_WIDTHS)))
    _wall_with_doors(lv, iy0, iy1, bx0, "y", [west], STOREY)
    _wall_with_doors(lv, iy0, iy1, bx1 - WALL, "y", [], STOREY)
    north = [_door(lv, ix0 + 1.0, ix1 - 2.0)] if rng.random() < 0.5 else []
    _wall_with_doors(lv, bx0, bx1, by1 - WALL, "x", north, STOREY)
    # Inner walls, ground floor: the corridor's sides, a door into each room, some between rooms.
    south_rooms = _split(lv, ix0, well_x0 - WALL, 4.0, 7.0)
    north_rooms = _split(lv, ix0, ix1, 4.0, 7.0)
    below = STOREY - SLAB
    _wall_with_doors(
        lv, ix0, well_x0 - WALL, cy0 - WALL, "x", [_door(lv, a, b) for a, b in south_rooms], below
    )
    _wall_with_doors(lv, ix0, ix1, cy1, "x", [_door(lv, a, b) for a, b in north_rooms], below)
    for rooms, ya, yb in ((south_rooms, iy0, cy0 - WALL), (north_rooms, cy1 + WALL, iy1)):
        for _, b in rooms[:-1]:
            doors = [_door(lv, ya, yb)] if rng.random() < 0.4 else []
            _wall_with_doors(lv, ya, yb, b, "y", doors, below)
    # Upstairs: the upper storey's outer walls, rooms north of an open hall, a balcony on the south.
    balcony = _door(lv, ix0 + 1.0, ix1 - 2.0) if rng.random() < 0.7 else None
    _wall_with_doors(lv, bx0, bx1, by0, "x", [balcony] if balcony else [], top2, STOREY)
    _wall_with_doors(lv, iy0, iy1, bx0, "y", [outside] if outside else [], top2, STOREY)
    _wall_with_doors(lv, iy0, iy1, bx1 - WALL, "y", [], top2, STOREY)
    _wall_with_doors(lv, bx0, bx1, by1 - WALL, "x", [], top2, STOREY)
    hall = cy1 + WALL
    up_rooms = _split(lv, ix0, ix1, 4.0, 8.0)
    _wall_with_doors(lv, ix0, ix1, hall, "x", [_door(lv, a, b) for a, b in up_rooms], top2, STOREY)
    for _, b in up_rooms[:-1]:
        _wall_with_doors(lv, hall + WALL, iy1, b, "y", [], top2, STOREY)
    if balcony is not None:
        depth = float(rng.choice([1.5, 2.0, 2.5]))
        x0, x1 = max(balcony[0] - 2.0, bx0), min(balcony[0] + balcony[1] + 2.0, bx1)
        lv.slab(x0, by0 - depth, x1, by0, STOREY)
        if rng.random() < 0.6:  # a parapet all round; else open at its front: a drop to the street
            lv.wall(x0, by0 - depth, x1, by0 - depth + WALL, STOREY + 1.0, STOREY)
        lv.wall(x0, by0 - depth, x0 + WALL, by0, STOREY + 1.0, STOREY)
        lv.wall(x1 - WALL, by0 - depth, x1, by0, STOREY + 1.0, STOREY)


def _split(lv: _Level, a0: float, a1: float, lo: float, hi: float) -> list[tuple[float, float]]:
    """Cut [a0, a1] into rooms lo-hi m long (on the 0.5 m grid), WALL apart: (start, end) each; a
    remainder shorter than 3 m joins the room before it."""
    out, at = [], a0
    while a1 - at > hi + WALL:
        length = round(float(lv.rng.uniform(lo, hi)) * 2) / 2
        out.append((at, at + length))
        at += length + WALL
    if out and a1 - at < 3.0:
        out[-1] = (out[-1][0], a1)
    else:
        out.append((at, a1))
    return out


def rooms_document(seed: int = 0, size: float = 72.0) -> dict:
    """Buildings with rooms on two floors, streets between them (see the module docstring)."""
    rng = np.random.default_rng(seed)
    lv = _Level(rng, f"rooms-seed{seed}", size, 12.0)
    margin, gap = 8.0, 8.0
    for row in range(2):  # two rows of buildings, 20-26 m by 13-17 m, streets between
        y0 = margin + 2.0 + row * (size - 2 * margin) / 2
        depth = round(float(rng.uniform(13.0, 17.0)) * 2) / 2
        x, room = margin + 2.0, margin + 2.0
        while True:
            w = round(float(rng.uniform(20.0, 26.0)) * 2) / 2
            if x + w > size - 2.0:
                break
            _building(lv, x, y0, x + w, y0 + depth, room)
            x, room = x + w + gap, gap
        lv.spawn(1.0, y0 - 5.5, size - 1.0, y0 - 3.0)
    lv.spawn(1.0, size - 5.0, size - 1.0, size - 1.0)
    description = (
        "Buildings with rooms on two floors: doors of 1.2-1.5 m, a corridor, "
        "an inner staircase with a landing, rooms upstairs, balconies, outside stairs."
    )
    return lv.document(seed, description)


# ---------------------------------------------------------------------------------------------------
# compound: a walled compound with a courtyard
# ---------------------------------------------------------------------------------------------------


def compound_document(seed: int = 0, size: float = 72.0) -> dict:
    """A walled compound: gates, a courtyard with small buildings, a rampart walk, a corner tower."""
    rng = np.random.default_rng(seed)
    lv = _Level(rng, f"compound-seed{seed}", size, 12.0)
    m = 8.0
    x0, y0, x1, y1 = m, m, size - m, size - m
    h = float(rng.choice([2.5, 3.0, 3.5]))
    thick = 1.0
    # Perimeter wall with 1-2 gates per side (not all sides).
    sides = [
        ("x", x0, x1, y0),
        ("x", x0, x1, y1 - thick),
        ("y", y0 + thick, y1 - thick, x0),
        ("y", y0 + thick, y1 - thick, x1 - thick),
    ]
    gated = rng.permutation(4)[: int(rng.integers(2, 4))]  # fmt: skip
    for k, (axis, a0, a1, fixed) in enumerate(sides):
        doors: list = []
        if k in gated:
            for _ in range(int(rng.integers(1, 3))):
                w = float(rng.choice([1.2, 1.5, 2.0]))
                start = round(float(rng.uniform(a0 + 6, a1 - 6 - w)) * 2) / 2
                if all(abs(start - d) > 4 for d, _ in doors):
                    doors.append((start, w))
        cuts = sorted(doors)
        at = a0
        for d0, w in [*cuts, (a1, 0.0)]:
            if d0 - at > 0.1:
                if axis == "x":
                    lv.wall(at, fixed, d0, fixed + thick, h)
                else:
                    lv.wall(fixed, at, fixed + thick, d0, h)
            at = d0 + w
    # A rampart walk on the inside of the north wall, at the wall's height, with stairs up to it.
    ry = y1 - thick - 2.0
    rx0, rx1 = x0 + thick + 4.0, x1 - thick - 4.0
    lv.slab(rx0, ry, rx1, y1 - thick, h, thickness=0.4)
    jump = rng.random() < 0.3
    r, t = (float(rng.choice(JUMP_RISERS)), JUMP_TREAD) if jump else lv.walk_stairs()
    sx = round(float(rng.uniform(rx0 + 2, rx1 - 8)) * 2) / 2
    lv.stairs(sx, ry - 0.01 - round(h / r) * t, sx + 2.5, ry, 0.0, h, "+y", r, t)
    # A corner tower in the south-east, stairs up to its top.
    tw = 6.0
    tx0, ty0 = x1 - thick - tw, y0 + thick
    th = float(rng.choice([4.0, 5.0]))
    lv.block(tx0, ty0, tx0 + tw, ty0 + tw, th, shape="roof")
    r, t = lv.walk_stairs()
    steps = round(th / r)
    lv.stairs(tx0 - 0.01 - steps * t, ty0 + 1.0, tx0 - 0.01, ty0 + 2.5, 0.0, th, "+x", r, t)
    # Small buildings in the courtyard, with a ramp or stairs to their roofs; a well; stalls.
    placed: list[tuple[float, float, float, float]] = [(tx0 - 12, ty0, x1, ty0 + tw + 2)]
    for _ in range(12):
        if len(placed) >= 5:
            break
        w, d = float(rng.uniform(5, 9)), float(rng.uniform(4, 7))
        bx = float(rng.uniform(x0 + 4, x1 - 4 - w))
        by = float(rng.uniform(y0 + 4, ry - 6 - d))
        box = (bx - 4, by - 4, bx + w + 4, by + d + 4)
        if any(not (box[2] < p[0] or box[0] > p[2] or box[3] < p[1] or box[1] > p[3]) for p in placed):
            continue
        placed.append(box)
        bh = float(rng.choice([1.5, 2.0, 2.5, 3.0]))
        lv.block(bx, by, bx + w, by + d, bh, shape="roof")
        if rng.random() < 0.5:
            length = min(bh / 0.3, 8.0)
            lv.ramp(bx - length, by + 0.5, bx, by + 2.0, 0.0, bh, "+x")
        else:
            jump = rng.random() < 0.4
            r, t = (float(rng.choice(JUMP_RISERS)), JUMP_TREAD) if jump else lv.walk_stairs()
            steps = round(bh / r)
            lv.stairs(bx + 0.5, by - steps * t, bx + 3.0, by, 0.0, bh, "+y", r, t)
    for _ in range(int(rng.integers(2, 5))):  # market stalls: low boxes
        sx, sy = float(rng.uniform(x0 + 3, x1 - 6)), float(rng.uniform(y0 + 3, ry - 4))
        if any(p[0] - 1 < sx < p[2] + 1 and p[1] - 1 < sy < p[3] + 1 for p in placed):
            continue
        lv.wall(sx, sy, sx + float(rng.uniform(1.5, 3.0)), sy + 1.0, float(rng.uniform(0.8, 1.2)), kind="box")
    lv.spawn(1.0, 1.0, size - 1.0, m - 1.5)
    lv.spawn(1.0, size - m + 1.5, size - 1.0, size - 1.0)
    lv.spawn(x0 + 3, y0 + 3, x0 + 12, y0 + 12)
    description = (
        "A walled compound: gates, a courtyard with small buildings and stalls, "
        "a rampart walk along the north wall, a corner tower."
    )
    return lv.document(seed, description)


# ---------------------------------------------------------------------------------------------------
# terraces: terraces and quays on a slope, with drops
# ---------------------------------------------------------------------------------------------------


def terraces_document(seed: int = 0, size: float = 72.0) -> dict:
    """Terraces stepping up a slope (drops at their edges, stairs and ramps between), and a quay."""
    rng = np.random.default_rng(seed)
    lv = _Level(rng, f"terraces-seed{seed}", size, 14.0)
    # Bands along y, each a terrace higher than the one before by 0.5-3 m.
    y = 10.0
    level = 0.0
    bands = []
    while y < size - 22.0:
        depth = round(float(rng.uniform(7.0, 11.0)) * 2) / 2
        rise = float(rng.choice([0.5, 1.0, 1.5, 2.0, 2.5, 3.0]))
        level = min(level + rise, 10.0)
        bands.append((y, y + depth, level, rise))
        y += depth
    for i, (b0, b1, z, rise) in enumerate(bands):
        lv.block(4.0, b0, size - 16.0, b1, z, shape="roof")
        below = bands[i - 1][2] if i else 0.0
        # Ways up from the band below: 1-2 of stairs or a ramp against the front edge.
        for _ in range(int(rng.integers(1, 3))):
            x = round(float(rng.uniform(6.0, size - 26.0)) * 2) / 2
            if rise <= 0.5 and rng.random() < 0.5:  # a ledge to jump up, nothing built
                continue
            if rng.random() < 0.35 and rise <= 2.0:
                length = rise / 0.25
                lv.ramp(x, b0 - length, x + 2.0, b0, below, z, "+y")
            else:
                jump = rng.random() < 0.35
                r, t = (float(rng.choice(JUMP_RISERS)), JUMP_TREAD) if jump else lv.walk_stairs()
                steps = max(1, round(rise / r))
                lv.stairs(x, b0 - steps * t, x + 2.5, b0, below, z, "+y", r, t)
        # Parapets along parts of the front edge (elsewhere it is a drop).
        for _ in range(int(rng.integers(0, 3))):
            x = float(rng.uniform(5.0, size - 24.0))
            lv.wall(x, b0, x + float(rng.uniform(3, 7)), b0 + 0.5, z + 1.0, z, kind="wall")
        # A house on the terrace now and then.
        if rng.random() < 0.5:
            hx = float(rng.uniform(6.0, size - 30.0))
            lv.block(
                hx, b0 + 2.0, hx + 6.0, min(b1 - 1.0, b0 + 7.0), z + float(rng.choice([2.5, 3.0])), "roof"
            )
    # The quay: a long platform along the east side at 2-3 m, with piers and gaps to jump.
    qz = float(rng.choice([2.0, 2.5, 3.0]))
    qx0, qx1 = size - 12.0, size - 6.0
    yq = 6.0
    while yq < size - 10:
        length = float(rng.uniform(6.0, 12.0))
        lv.block(qx0, yq, qx1, min(yq + length, size - 4), qz, shape="roof")
        if rng.random() < 0.5:  # a pier west towards the terraces, a slab over the ground
            lv.slab(qx0 - 3.0, yq + 1.0, qx0, yq + 3.0, qz, thickness=0.4)
        yq += length + float(rng.choice([1.0, 1.0, 1.5, 4.0]))  # gaps of 1-1.5 m are jumped
    r, t = lv.walk_stairs()
    steps = round(qz / r)
    lv.stairs(qx1, 8.0, qx1 + min(steps * t, 5.0), 10.0, 0.0, qz, "-x", qz / steps, min(t, 5.0 / steps))
    lv.spawn(2.0, 1.0, size - 14.0, 8.5)
    description = (
        "Terraces stepping up a slope, stairs and ramps between them and drops "
        "at their edges, parapets, houses, a quay with piers and gaps to jump."
    )
    return lv.document(seed, description)


# ---------------------------------------------------------------------------------------------------
# jumpstairs: platforms reached only by 0.3 m jump stairs
# ---------------------------------------------------------------------------------------------------


def jumpstairs_document(seed: int = 0, size: float = 72.0, riser: float = 0.3) -> dict:
    """A square of platforms 1.2-3 m high whose tops are reached only by stairs with ``riser`` m
    risers (a jump each) on 1 m treads."""
    rng = np.random.default_rng(seed)
    lv = _Level(rng, f"jumpstairs-seed{seed}", size, 8.0)
    placed: list[tuple[float, float, float, float]] = []
    for _ in range(60):
        if len(placed) >= 8:
            break
        w, d = float(rng.uniform(5, 10)), float(rng.uniform(5, 10))
        z = round(round(float(rng.uniform(1.2, 3.0)) / riser) * riser, 4)
        steps = round(z / riser)
        run = steps * JUMP_TREAD
        x = float(rng.uniform(4.0 + run, size - 4.0 - w))
        y = float(rng.uniform(4.0, size - 4.0 - d))
        box = (x - run - 3.0, y - 3.0, x + w + 3.0, y + d + 3.0)
        if any(not (box[2] < p[0] or box[0] > p[2] or box[3] < p[1] or box[1] > p[3]) for p in placed):
            continue
        placed.append(box)
        lv.block(x, y, x + w, y + d, z, shape="roof")
        sy = _grid(float(rng.uniform(y, y + d - 3.0)))
        lv.objects.append(
            {
                "type": "stairs",
                "min": [_r(x - run), _r(sy)],
                "max": [_r(x), _r(sy + 3.0)],
                "bottom": 0,
                "top": _r(z),
                "steps": int(steps),
                "up": "+x",
                "code": lv.code("stairs"),
            }
        )
    lv.spawn(1.0, 1.0, size - 1.0, size - 1.0)
    return lv.document(seed, f"Platforms reached only by jump stairs: {riser:g} m risers on 1 m treads.")


LEVEL_KINDS: dict[str, Callable[..., dict[str, Any]]] = {
    "rooms": rooms_document,
    "compound": compound_document,
    "terraces": terraces_document,
    "jumpstairs": jumpstairs_document,
}
"""The level generators by the name ``load_scene`` knows them by (``KIND:SEED``)."""


def level_document(kind: str, seed: int) -> dict[str, Any]:
    """The ``kind`` level generated from ``seed`` (see :data:`LEVEL_KINDS`)."""
    return LEVEL_KINDS[kind](seed)
