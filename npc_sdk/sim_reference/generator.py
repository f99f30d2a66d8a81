"""Scene generators: the small playground used by tests and the procedural city of Fig. 8.

The city is a grid of blocks separated by streets, with open squares (the paper's "wide open
space"), buildings and towers up to the scene height, ramps and stairs to low roofs and platforms
(some stairs with risers a jump is needed for), walls, low obstacles, and elevated walkways over the
streets (layered floors). Everything comes from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from npc_sdk.sim_reference.scene_doc import box as _box
from npc_sdk.sim_reference.scene_doc import document as _doc

__all__ = ["city_document", "playground_document"]


def playground_document() -> dict:
    """A 40 x 40 x 10 m test scene with one of each feature, at known places (see ``spec/scene.md``)."""
    objects = [
        _box(10, 2, 10.3, 12, 3.0, kind="wall", ident="wall"),  # a wall along y at x = 10
        _box(14, 2, 16, 4, 0.25, ident="low-step"),  # climbable without a jump (0.25 <= 0.3)
        _box(14, 6, 16, 8, 0.5, ident="high-ledge"),  # needs a jump (0.5 > 0.3)
        {"type": "ramp", "id": "ramp", "min": [20, 2], "max": [28, 5], "bottom": 0, "top": 2.0, "up": "+x"},
        {
            "type": "slab",
            "id": "deck",
            "footprint": [[28, 2], [34, 2], [34, 8], [28, 8]],
            "top": 2.0,
            "thickness": 0.3,
        },
        {
            "type": "stairs",
            "id": "stairs",
            "min": [20, 10],
            "max": [25, 12],
            "bottom": 0,
            "top": 1.25,
            "steps": 5,
            "up": "+x",
        },
        {
            "type": "stairs",
            "id": "tall-stairs",
            "min": [20, 14],
            "max": [24, 16],
            "bottom": 0,
            "top": 2.0,
            "steps": 4,
            "up": "+x",
        },
        {
            "type": "slab",
            "id": "walkway",
            "footprint": [[4, 20], [36, 20], [36, 22], [4, 22]],
            "top": 4.0,
            "thickness": 0.3,
        },
        {
            "type": "building",
            "id": "tower",
            "min": [26, 26],
            "max": [34, 34],
            "height": 3.0,
            "access": [
                {"type": "stairs", "side": "-x", "offset": 1.0, "width": 2.0, "length": 6.0, "steps": 12}
            ],
        },
        {"type": "building", "id": "block", "min": [6, 28], "max": [14, 36], "height": 8.0},
    ]
    spawns = [{"min": [2, 2], "max": [8, 8]}, {"min": [2, 24], "max": [20, 26]}]
    return _doc(
        "playground",
        40.0,
        10.0,
        None,
        objects,
        spawns,
        "Test scene: a wall, a low step, a high ledge, a ramp to a deck, walkable and tall stairs, "
        "a walkway over the floor, a low tower with stairs and a tall building.",
    )


def city_document(size: float = 400.0, height: float = 35.0, seed: int = 7) -> dict:
    """A procedural city of ``size`` x ``size`` x ``height`` m in the spirit of the paper's Fig. 8."""
    rng = np.random.default_rng(seed)
    objects: list[dict] = []
    spawns: list[dict] = []
    r = lambda v: round(float(v), 2)  # noqa: E731
    block, street = 40.0, 12.0
    pitch = block + street
    n = int((size - street) // pitch)
    margin = (size - n * pitch - street) / 2 + street
    squares = {(int(rng.integers(n)), int(rng.integers(n))) for _ in range(max(1, n * n // 8))}
    for bi in range(n):
        for bj in range(n):
            x0 = margin + bi * pitch
            y0 = margin + bj * pitch
            x1, y1 = x0 + block, y0 + block
            if (bi, bj) in squares:
                _square(rng, objects, spawns, x0, y0, x1, y1, r)
                continue
            _city_block(rng, objects, x0, y0, x1, y1, height, r)
    # Streets: spawn regions, low obstacles and walls along them, walkways across them.
    for k in range(n + 1):
        s0 = margin - street + k * pitch
        spawns.append({"min": [r(s0 + 1), r(margin)], "max": [r(s0 + street - 1), r(size - margin)]})
        for _ in range(int(rng.integers(2, 6))):
            y = rng.uniform(margin + 2, size - margin - 4)
            x = rng.uniform(s0 + 2, s0 + street - 3)
            w, d = rng.uniform(0.6, 1.5), rng.uniform(0.6, 1.5)
            objects.append(_box(r(x), r(y), r(x + w), r(y + d), r(rng.uniform(0.4, 1.2)), code="wall"))
    for bi in range(n):
        for bj in range(n + 1):
            if (
                rng.random() < 0.25
            ):  # an elevated walkway across the street between two blocks (layered floor)
                x0 = margin + bi * pitch + rng.uniform(8, block - 14)
                y0 = margin - street + bj * pitch
                top = r(rng.choice([4.0, 5.0, 6.0]))
                steps = int(round(top / 0.25))  # walkable 0.25 m risers on 0.5 m treads
                if y0 - 4 - 0.5 * steps < 1 or y0 + street + 4 > size - 1:
                    continue
                objects.append(
                    {
                        "type": "slab",
                        "footprint": [
                            [r(x0), r(y0 - 4)],
                            [r(x0 + 4), r(y0 - 4)],
                            [r(x0 + 4), r(y0 + street + 4)],
                            [r(x0), r(y0 + street + 4)],
                        ],
                        "top": top,
                        "thickness": 0.4,
                    }
                )
                objects.append(
                    {
                        "type": "stairs",
                        "min": [r(x0), r(y0 - 4 - 0.5 * steps)],
                        "max": [r(x0 + 4), r(y0 - 4)],
                        "bottom": 0,
                        "top": top,
                        "steps": steps,
                        "up": "+y",
                    }
                )
    return _doc(
        f"city-{int(size)}x{int(size)}x{int(height)}-seed{seed}",
        size,
        height,
        seed,
        objects,
        spawns,
        "Procedural city: blocks of buildings and towers, streets with obstacles, open squares, ramps and "
        "stairs to roofs and platforms, walkways over streets.",
    )


def _square(rng, objects, spawns, x0, y0, x1, y1, r) -> None:
    """An open square: a few low walls and a raised platform with two ramps, otherwise empty."""
    spawns.append({"min": [r(x0 + 2), r(y0 + 2)], "max": [r(x1 - 2), r(y1 - 2)]})
    cx, cy = rng.uniform(x0 + 10, x1 - 18), rng.uniform(y0 + 10, y1 - 18)
    top = r(rng.uniform(1.0, 2.0))
    objects.append(
        {
            "type": "slab",
            "footprint": [[r(cx), r(cy)], [r(cx + 8), r(cy)], [r(cx + 8), r(cy + 8)], [r(cx), r(cy + 8)]],
            "top": top,
            "thickness": top,
        }
    )
    objects.append(
        {
            "type": "ramp",
            "min": [r(cx - 6), r(cy + 2)],
            "max": [r(cx), r(cy + 5)],
            "bottom": 0,
            "top": top,
            "up": "+x",
        }
    )
    objects.append(
        {
            "type": "ramp",
            "min": [r(cx + 8), r(cy + 3)],
            "max": [r(cx + 14), r(cy + 6)],
            "bottom": 0,
            "top": top,
            "up": "-x",
        }
    )
    for _ in range(int(rng.integers(1, 4))):
        wx, wy = rng.uniform(x0 + 2, x1 - 10), rng.uniform(y0 + 2, y1 - 3)
        objects.append(
            _box(r(wx), r(wy), r(wx + rng.uniform(3, 8)), r(wy + 0.4), r(rng.uniform(1.0, 2.5)), kind="wall")
        )


def _city_block(rng, objects, x0, y0, x1, y1, height, r) -> None:
    """A city block: 1-2 buildings; low ones get a ramp or stairs on each side, some stairs need jumps."""
    split = int(rng.integers(1, 3))
    cells = (
        [(x0, y0, x1, y1)]
        if split == 1
        else [(x0, y0, x0 + 19, y1), (x0 + 21, y0, x1, y1)]
        if rng.random() < 0.5
        else [(x0, y0, x1, y0 + 19), (x0, y0 + 21, x1, y1)]
    )
    for a0, b0, a1, b1 in cells:
        tower = rng.random() < 0.25
        inset = 7.0
        bx0, by0, bx1, by1 = a0 + inset, b0 + inset, a1 - inset, b1 - inset
        if bx1 - bx0 < 4 or by1 - by0 < 4:
            continue
        if tower:
            h = r(rng.uniform(15, height))
            objects.append(
                {"type": "building", "min": [r(bx0), r(by0)], "max": [r(bx1), r(by1)], "height": h}
            )
            continue
        h = r(rng.choice([1.5, 2.0, 2.5, 3.0]))
        accesses = [_access(rng, side, h, bx0, by0, bx1, by1, inset, r) for side in ("-x", "+x", "-y", "+y")]
        objects.append(
            {
                "type": "building",
                "min": [r(bx0), r(by0)],
                "max": [r(bx1), r(by1)],
                "height": h,
                "access": accesses,
            }
        )


def _access(rng, side, h, bx0, by0, bx1, by1, inset, r) -> dict[str, Any]:
    """A ramp or stairs up to a low roof on one side of a building, at a random place along it."""
    kind = "ramp" if rng.random() < 0.5 else "stairs"
    along = (bx1 - bx0) if side in ("-y", "+y") else (by1 - by0)
    width = min(3.0, along - 1)
    access: dict[str, Any] = {
        "type": kind,
        "side": side,
        "offset": r(rng.uniform(0, along - width)),
        "width": r(width),
    }
    if kind == "ramp":
        access["length"] = r(min(h / 0.3, inset - 0.5))
    else:
        # Risers of 0.25 m walk, on 0.5 m treads; risers of 0.5 m need a jump (the paper's "jumping
        # stairs"), on 1 m treads: a take-off touching the next riser loses its forward speed, so the
        # body (0.6 m across) needs room on the tread to jump from.
        riser = 0.25 if rng.random() < 0.6 else 0.5
        steps = max(1, int(round(h / riser)))
        access["steps"] = steps
        access["length"] = r(min(steps * (0.5 if riser == 0.25 else 1.0), inset - 0.5))
    return access
