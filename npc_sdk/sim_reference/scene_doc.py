"""The scene document's format tag and version, and builders of its parts: the level generators
(``generator``, ``levels``) write documents with them and ``scene`` reads them, so neither imports the
other's module at load time."""

from __future__ import annotations

from typing import Any

FORMAT = "npc-sdk/scene"
VERSION = 1


def document(
    name: str, size: float, height: float, seed: int | None, objects: list, spawns: list, desc: str
) -> dict:
    """A scene document (``spec/scene.md``) of a square ``size`` x ``size`` x ``height`` m map."""
    meta: dict[str, Any] = {"name": name, "size": [size, size], "height": height}
    if seed is not None:
        meta["seed"] = seed
    return {
        "format": FORMAT,
        "version": VERSION,
        "description": desc,
        "metadata": meta,
        "ground": {"z": 0},
        "objects": objects,
        "spawns": spawns,
    }


def box(x0, y0, x1, y1, top, bottom=0.0, kind="box", code=None, ident=None) -> dict:
    """An axis-aligned box (``kind`` box, wall, building, platform, ...) from (x0, y0) to (x1, y1)."""
    d: dict[str, Any] = {"type": kind, "footprint": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]], "top": top}
    if bottom:
        d["bottom"] = bottom
    if code:
        d["code"] = code
    if ident:
        d["id"] = ident
    return d
