"""The observation builder: field values in numbers, VAR1 layout, frame stacking and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from npc_sdk.errors import InputError
from npc_sdk.runtime.contract import linear_fields
from npc_sdk.runtime.observation import (
    CODE_VALUES,
    BatchFrameStack,
    FrameStack,
    linear_frame,
    linear_frames,
    visual_frame,
)


def _offsets(animation_status=True):
    out, i = {}, 0
    for f in linear_fields(animation_status):
        out[f.name] = slice(i, i + f.size)
        i += f.size
    return out


def test_linear_frame_values():
    f = linear_frame((1.0, 2.0, 0.5), (4.0, 6.0, 0.5), math.pi / 2, True, 0.5, True, False, 3, 0.25)
    o = _offsets()
    assert f.dtype == np.float32 and f.shape == (19,)
    assert f[o["goal_direction"]] == pytest.approx([0.6, 0.8, 0.0])
    assert f[o["goal_distance"]] == pytest.approx([5.0 / 30.0])
    assert f[o["forward"]] == pytest.approx([0.0, 1.0, 0.0], abs=1e-7)
    assert f[o["goal_alignment"]] == pytest.approx([0.8])
    assert f[o["grounded"]] == 1.0 and f[o["height"]] == pytest.approx([0.5 / 35.0])
    assert (f[o["touch_wall"]], f[o["touch_goal"]]) == (1.0, 0.0)
    assert list(f[o["previous_command"]]) == [0, 0, 0, 1, 0, 0]
    assert f[o["reward"]] == pytest.approx([0.25])


def test_clipping_start_and_var1():
    f = linear_frame((0, 0, 0), (90, 0, 0), 0.0, False, 50.0, False, False, None, 105.0)
    o = _offsets()
    assert f[o["goal_distance"]] == 1.0 and f[o["height"]] == 1.0 and f[o["reward"]] == 1.0
    assert not f[o["previous_command"]].any()
    v = linear_frame((0, 0, 0), (0, 0, 0), 0.0, True, 0.0, False, True, 5, -3.0, animation_status=False)
    o1 = _offsets(False)
    assert v.shape == (17,)
    assert not v[o1["goal_direction"]].any()  # standing on the goal
    assert v[o1["touch_goal"]] == 1.0 and v[o1["previous_command"]][5] == 1.0 and v[o1["reward"]] == -1.0


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(position=(math.nan, 0, 0)),
        dict(goal=(0, math.inf, 0)),
        dict(yaw=math.nan),
        dict(reward=math.nan),
        dict(previous_command=6),
    ],
)
def test_bad_linear_inputs(kwargs):
    args = dict(
        position=(0, 0, 0),
        goal=(1, 0, 0),
        yaw=0.0,
        grounded=True,
        height=0.0,
        touch_wall=False,
        touch_goal=False,
        previous_command=None,
        reward=0.0,
    )
    args.update(kwargs)
    with pytest.raises(InputError):
        linear_frame(**args)


def test_visual_frame_and_errors():
    codes = np.arange(900).reshape(30, 30) % 9
    v = visual_frame(codes.astype(np.uint8))
    assert v.dtype == np.float32 and v[0, 8] == 1.0 and v[0, 4] == 0.5
    assert np.array_equal(v, CODE_VALUES[codes])
    with pytest.raises(InputError, match="shape"):
        visual_frame(np.zeros((30, 29), np.uint8))
    with pytest.raises(InputError, match="dtype"):
        visual_frame(np.zeros((30, 30), np.float32))
    with pytest.raises(InputError, match="outside"):
        visual_frame(np.full((30, 30), 9, np.uint8))


def test_frame_stack_pads_with_the_first_frame_and_keeps_oldest_first():
    s = FrameStack(4)
    frames = [(np.full((30, 30), k, np.float32), np.full(19, k, np.float32)) for k in range(6)]
    s.reset(*frames[0])
    obs = s.observation()
    assert obs["visual"].shape == (4, 30, 30) and obs["linear"].shape == (76,)
    assert (obs["visual"] == 0).all()
    for k in (1, 2):
        s.push(*frames[k])
    obs = s.observation()
    assert [obs["visual"][i, 0, 0] for i in range(4)] == [0, 0, 1, 2]
    assert list(obs["linear"].reshape(4, 19)[:, 0]) == [0, 0, 1, 2]
    obs["visual"][:] = 99  # a copy: the stack is unchanged
    assert s.visual.max() == 2
    assert FrameStack(8, animation_status=False).observation()["linear"].shape == (8 * 17,)


@pytest.mark.parametrize("rows", [slice(0, 3), slice(None, 3), np.array([0, 2])])
def test_batch_frame_stack_shifts_only_its_rows(rows):
    """Leading rows (a decision's slice(0, n)) and any other rows shift alike; the rest keep theirs."""
    s = BatchFrameStack(3, capacity=5)
    for r in range(5):
        s.reset(r, np.full((30, 30), 10 * r, np.float32), np.full(19, 10 * r, np.float32))
    picked = np.arange(5)[rows]
    for k in (1, 2):
        s.push(
            rows,
            np.stack([np.full((30, 30), 10 * r + k, np.float32) for r in picked]),
            np.stack([np.full(19, 10 * r + k, np.float32) for r in picked]),
        )
    for r in range(5):
        want = [10 * r, 10 * r + 1, 10 * r + 2] if r in picked else [10 * r] * 3
        assert [s.visual[r, t, 0, 0] for t in range(3)] == want
        assert [s.linear[r, t, 5] for t in range(3)] == want
        assert (s.visual[r] == np.array(want, np.float32)[:, None, None]).all()


@pytest.mark.parametrize("animation_status", [True, False])
def test_linear_frames_equal_linear_frame_bit_for_bit(animation_status):
    rng = np.random.default_rng(11)
    n = 300
    pos = rng.uniform(-50, 50, (n, 3))
    goals = pos + rng.normal(0, 10, (n, 3))
    goals[:5] = pos[:5]  # at the goal: zero direction
    pos[5:10, 2] = [-1.0, 0.0, 12.0, 35.0, 80.0]  # heights clipped to [0, 1] after scaling
    yaw = rng.uniform(-4, 4, n)
    grounded, wall, goal_hit = (rng.random(n) < 0.5 for _ in range(3))
    prev = rng.integers(-1, 6, n)
    reward = rng.normal(0, 2, n)
    batch = linear_frames(
        pos, goals, yaw, grounded, wall, goal_hit, prev, reward, animation_status=animation_status
    )
    rows = np.stack(
        [
            linear_frame(
                pos[i], goals[i], yaw[i], grounded[i], pos[i, 2], wall[i], goal_hit[i],
                None if prev[i] < 0 else int(prev[i]), reward[i], animation_status=animation_status,
            )
            for i in range(n)
        ]
    )  # fmt: skip
    assert batch.dtype == np.float32 and np.array_equal(batch.view(np.uint32), rows.view(np.uint32))


def test_linear_frames_refuse_bad_input():
    ok = dict(yaw=np.zeros(2), grounded=[1, 1], touch_wall=[0, 0], touch_goal=[0, 0],
              previous_command=np.array([-1, 2]), reward=np.zeros(2))  # fmt: skip
    pos = np.zeros((2, 3))
    bad = pos.copy()
    bad[1, 0] = np.nan
    with pytest.raises(InputError, match="agent row 1 is not finite"):
        linear_frames(bad, pos + 1, **ok)
    with pytest.raises(InputError, match="expected"):
        linear_frames(pos[:, :2], pos, **ok)
    with pytest.raises(InputError, match="previous commands"):
        linear_frames(pos, pos + 1, **{**ok, "previous_command": np.array([0, 6])})
