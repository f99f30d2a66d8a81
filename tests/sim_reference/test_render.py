"""The top-down pictures: a legend of what they show, a height colour bar with its unit."""

from __future__ import annotations

import pytest

from npc_sdk.sim_reference.generator import playground_document
from npc_sdk.sim_reference.render import _legend_handles, _outlined, _top_surface, render_trips
from npc_sdk.sim_reference.scene import parse_scene
from npc_sdk.sim_reference.world import Obstacle, build_heightfield


@pytest.fixture(scope="module")
def playground():
    scene = parse_scene(playground_document())
    return scene, build_heightfield(scene)


def _walk(grounded):
    return [(float(i), 5.0, 0.0, 0, g) for i, g in enumerate(grounded)]


def _labels(trips, hf):
    return [h.get_label() for h in _legend_handles(trips, _outlined(_top_surface(hf)[1]))]


def test_the_legend_lists_a_jump_and_props_only_when_they_happened(playground):
    _, hf = playground
    walk = {"points": _walk([1, 1, 1, 1]), "goal": (4.0, 5.0, 0.0)}
    labels = _labels([walk], hf)
    assert "walking" in labels and "start" in labels and "goal" in labels
    assert "jump / fall" not in labels and "obstacle / prop" not in labels
    assert not any(label.startswith("route") for label in labels)
    jump = {**walk, "points": _walk([1, 1, 0, 0, 1]), "route": [(0, 5, 0), (4, 5, 0)]}
    jump["obstacles"] = [Obstacle(2.0, 6.0, 2.5, 6.5, 0.0, 1.0)]
    labels = _labels([walk, jump], hf)
    assert {"jump / fall", "obstacle / prop", "route (baked before the props)"} <= set(labels)
    assert "route planned again (off_route or blocked)" not in labels
    replanned = {**jump, "replanned": [[(2, 5, 0), (4, 5, 0)]]}
    assert "route planned again (off_route or blocked)" in _labels([walk, replanned], hf)


def test_the_outlines_in_the_legend_are_the_kinds_on_the_map(playground):
    _, hf = playground
    trips = [{"points": _walk([1, 1]), "goal": (1.0, 5.0, 0.0)}]
    assert {"wall outline", "ramp outline", "stairs outline"} <= set(_labels(trips, hf))
    doc = playground_document()
    doc["objects"] = [
        o for o in doc["objects"] if o["type"] == "wall"
    ]  # no ramps, stairs or buildings' stairs
    flat = parse_scene(doc)
    labels = _labels(trips, build_heightfield(flat))
    assert "wall outline" in labels and "ramp outline" not in labels and "stairs outline" not in labels


def test_the_trip_panels_carry_a_height_colour_bar_in_metres(playground, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    scene, hf = playground
    trip = {
        "points": _walk([1, 1, 1]),
        "goal": (2.0, 5.0, 0.0),
        "name": "NPC 0",
        "success": True,
        "seconds": 2.0,
    }
    seen = []
    real_close = plt.close
    plt.close = lambda fig: (seen.append(fig), real_close(fig))
    try:
        out = render_trips(scene, hf, tmp_path / "trips.png", [trip, trip])
    finally:
        plt.close = real_close
    assert out.stat().st_size > 10_000
    labels = [ax.get_ylabel() for ax in seen[0].axes]
    assert "top surface height (m, power scale 0.45)" in labels
