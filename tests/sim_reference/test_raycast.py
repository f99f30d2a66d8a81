"""The visual sensor: the numba DDA agrees with brute-force marching, and the frustum is as specified."""

from __future__ import annotations

import math

import numpy as np
import pytest

from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME as CODE
from npc_sdk.sim_reference.raycast import RaySensor, camera_directions, cast_image_reference
from npc_sdk.sim_reference.scene import load_scene
from npc_sdk.sim_reference.world import World


@pytest.fixture(scope="module")
def world() -> World:
    return World.from_scene(load_scene("playground"), cache=False)


def test_camera_frustum():
    d = camera_directions()
    assert d.shape == (30, 30, 3)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0)
    # Symmetric 90 degrees: the outermost pixel centres are 29/30 of 45 degrees off axis.
    half = math.atan(29 / 30)
    assert math.atan2(d[15, 0, 1], d[15, 0, 0]) == pytest.approx(half)  # col 0 looks left (+left)
    assert math.atan2(d[0, 15, 2], d[0, 15, 0]) == pytest.approx(half)  # row 0 looks up
    assert d[15, 29, 1] < 0 and d[29, 15, 2] < 0


def test_dda_agrees_with_brute_force_on_random_poses(world):
    rng = np.random.default_rng(1234)
    sensor = RaySensor(world.heightfield)
    total = mismatched = 0
    seen = set()
    for _ in range(8):
        eye = (rng.uniform(1, 39), rng.uniform(1, 39), rng.uniform(0.3, 6.0))
        yaw = rng.uniform(-math.pi, math.pi)
        goal = (eye[0] + rng.uniform(-4, 4), eye[1] + rng.uniform(-4, 4), 0.0, 0.5, 1.0)
        boxes = np.array([[eye[0] + 2, eye[1] - 1, 0.0, eye[0] + 3, eye[1] + 1, 1.5]])
        fast = sensor.cast(eye, yaw, goal, boxes).copy()
        slow = cast_image_reference(world.heightfield, eye, yaw, goal, boxes, step=0.01)
        total += fast.size
        mismatched += int((fast != slow).sum())
        seen |= set(np.unique(fast).tolist())
    # Disagreement only where a ray grazes an edge within the 1 cm marching step.
    assert mismatched / total < 0.002, f"{mismatched} of {total} pixels differ"
    assert {CODE["none"], CODE["ground"], CODE["wall"], CODE["goal"], CODE["obstacle"]} <= seen


def test_goal_straight_ahead_fills_the_centre(world):
    s = RaySensor(world.heightfield)
    eye = (3.0, 3.0, 1.6)
    img = s.cast(eye, 0.0, goal=(6.0, 3.0, 0.0, 0.5, 2.0))
    # The cylinder spans atan(0.5 / 2.5) = 11.3 degrees each side: pixels whose ray hits it by geometry.
    cols = [q for q in range(30) if img[15, q] == CODE["goal"]]
    assert cols and cols == list(range(cols[0], cols[-1] + 1))
    assert 14 in cols and 15 in cols
    width = math.degrees(2 * math.atan(0.5 / 2.5))
    assert abs(len(cols) - width / 3.0) <= 2  # 3 degrees a pixel
    # Distance along the centre-right pixel's ray to the cylinder, solved by hand: |o + t d - c| = r.
    d = camera_directions()[15, 15]
    px, dx, dy = 3.0 - 6.0, d[0], d[1]
    a, b, c = dx * dx + dy * dy, px * dx, px * px - 0.25
    assert s.distances[15, 15] == pytest.approx((-b - math.sqrt(b * b - a * c)) / a, rel=1e-9)


def test_sky_ground_and_range(world):
    s = RaySensor(world.heightfield, max_range=5.0)
    img = s.cast((2.0, 4.0, 1.6), math.pi)  # looking at -x from x = 2: the scene's edge is empty space
    assert (img[:15] == CODE["none"]).all()
    # Rays below the horizon hit the ground within 5 m where 1.6 / tan(angle) <= 5.
    d = camera_directions()
    reach = 1.6 / -d[15:, 15, 2] * 1.0
    expected = np.where(reach <= 5.0, CODE["ground"], CODE["none"])
    assert (img[15:, 15] == expected).all()


def test_layered_walkway_seen_from_below(world):
    s = RaySensor(world.heightfield)
    img = s.cast((8.0, 17.0, 1.6), math.pi / 2)  # walkway at y 20..22, 3.7..4.0 m, ahead and above
    assert CODE["platform"] in img[:15]
    assert CODE["platform"] not in img[15:]


def test_obstacle_box_is_analytic(world):
    s = RaySensor(world.heightfield)
    boxes = np.array([[4.0, 2.5, 0.0, 4.5, 3.5, 2.0]])
    img = s.cast((3.0, 3.0, 1.6), 0.0, obstacles=boxes)
    assert img[15, 15] == CODE["obstacle"]
    assert s.distances[15, 15] == pytest.approx(1.0 / float(camera_directions()[15, 15, 0]), rel=1e-6)
