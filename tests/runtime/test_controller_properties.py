"""Hypothesis properties of the controller, whatever the host throws at it."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from npc_sdk.runtime import CharacterController

frames = st.lists(
    st.tuples(
        st.integers(-1, 5),  # command
        st.floats(-5.0, 40.0),  # support height the host reports
        st.floats(1e-4, 0.1),  # frame dt in (0, 0.1]
    ),
    min_size=1,
    max_size=300,
)


@given(frames=frames, yaw=st.floats(-10, 10))
def test_no_nan_never_below_support_forward_stays_unit(frames, yaw):
    ctl = CharacterController(yaw=yaw)
    for command, support, dt in frames:
        o = ctl.step(command, support, dt)
        values = (o.x, o.y, o.z, o.yaw, o.vx, o.vy, o.vz, o.yaw_rate, o.height, o.anim_time, o.blend_weight)
        assert all(math.isfinite(v) for v in values)
        assert o.z >= support
        fx, fy, fz = ctl.forward
        assert math.isclose(fx * fx + fy * fy + fz * fz, 1.0, rel_tol=1e-12)
        assert -math.pi < o.yaw <= math.pi
        assert 0 <= o.anim_state < len(ctl.player.graph.states)


@given(frames=frames)
def test_same_inputs_same_trajectory(frames):
    a, b = CharacterController(), CharacterController()
    for command, support, dt in frames:
        assert a.step(command, support, dt) == b.step(command, support, dt)
