"""The level-2 character controller, in numbers."""

from __future__ import annotations

import math

import pytest

from npc_sdk.errors import ConfigError, InputError
from npc_sdk.runtime import CharacterController, ControllerParams
from npc_sdk.runtime.timeline import simulate_schedule

P = ControllerParams()
H = P.tick


def run(ctl: CharacterController, command: int, seconds: float, support: float = 0.0, dt: float = H):
    outs = []
    for _ in range(round(seconds / dt)):
        outs.append(ctl.step(command, support, dt))
    return outs


@pytest.mark.parametrize(
    ("command", "vx", "vy", "yaw_rate"),
    [
        (0, 1.4, 0.0, 0.0),
        (1, -0.7, 0.0, 0.0),
        (2, 0.0, 0.0, 2.0),
        (3, 0.0, 0.0, -2.0),
        (-1, 0.0, 0.0, 0.0),
    ],
)
def test_command_velocity_and_yaw_rate(command, vx, vy, yaw_rate):
    ctl = CharacterController()
    o = run(ctl, command, 0.5)[-1]
    assert o.accepted_command == command
    assert o.vx == pytest.approx(vx, abs=1e-12) if yaw_rate == 0 else o.vx == pytest.approx(0.0, abs=1e-12)
    assert o.vy == pytest.approx(vy, abs=1e-12)
    assert o.yaw_rate == pytest.approx(yaw_rate)
    assert o.grounded and o.z == 0.0
    if yaw_rate:
        # 30 ticks at 2 rad/s = 1 rad (the transition tick already turns).
        assert o.yaw == pytest.approx(math.copysign(1.0, yaw_rate), abs=1e-9)
    else:
        assert o.x == pytest.approx(vx * 0.5, abs=1e-9)


def test_eq1_forward_follows_the_forward_vector():
    ctl = CharacterController(yaw=math.pi / 2)
    o = run(ctl, 0, 1.0)[-1]
    assert o.vx == pytest.approx(0.0, abs=1e-12) and o.vy == pytest.approx(1.4)
    assert (o.x, o.y) == (pytest.approx(0.0, abs=1e-9), pytest.approx(1.4))
    walk = ControllerParams(walk_speed=2.0)
    o = run(CharacterController(walk), 1, 1.0)[-1]
    assert o.vx == pytest.approx(-1.0)  # b = 0.5 of walk_speed


def test_jump_height_and_air_time_match_ballistics():
    ctl = CharacterController()
    outs = run(ctl, 4, 2.0)
    t_impulse = next(o.time for o in outs if "jump_impulse" in o.events)
    assert t_impulse == pytest.approx(0.2, abs=1e-9)  # 0.8 of the 0.25 s take-off clip
    airborne = [o for o in outs if not o.grounded]
    t_land = next(o.time for o in outs if o.time > t_impulse and o.grounded)
    v0 = math.sqrt(2 * P.gravity * P.jump_height)
    assert v0 == pytest.approx(3.431, abs=1e-3)
    assert t_land - t_impulse == pytest.approx(2 * v0 / P.gravity, abs=H)  # 0.70 s
    apex = max(o.z for o in airborne)
    assert apex == pytest.approx(P.jump_height, abs=0.5 * P.gravity * H * H)
    assert all(o.vx == 0.0 and o.vy == 0.0 for o in airborne)
    # The whole jump goes take-off -> air -> fall -> land -> idle, then the held jump repeats.
    seq = [o.anim_state_name for o in outs]
    assert list(dict.fromkeys(seq)) == ["jump_takeoff", "jump_air", "fall", "land", "idle"]


def test_jump_forward_distance():
    ctl = CharacterController()
    outs = run(ctl, 5, 1.2)
    i_imp = next(i for i, o in enumerate(outs) if "jump_impulse" in o.events)
    assert outs[i_imp].time == pytest.approx(0.15, abs=1e-9)
    i_land = next(i for i in range(i_imp, len(outs)) if outs[i].grounded)
    vz0 = math.sqrt(2 * P.gravity * P.jump_forward_height)
    flight = 2 * vz0 / P.gravity
    assert outs[i_land].time - outs[i_imp].time == pytest.approx(flight, abs=H)
    # Distance: take-off tick moves too, so compare to speed * (ticks flown).
    flown = outs[i_land].x - outs[i_imp - 1].x
    assert flown == pytest.approx(P.jump_forward_speed * flight, abs=P.jump_forward_speed * H)
    assert 1.7 < flown < 1.95
    assert outs[i_land].vx == 0.0  # landing stops the body


def test_commands_in_a_locked_state_are_ignored():
    ctl = CharacterController()
    run(ctl, 4, 0.1)
    yaw0 = ctl.yaw
    outs = run(ctl, 2, 0.8)  # turn left while the jump plays: take-off, flight, fall, landing
    locked = [o for o in outs if o.anim_state_name in ("jump_takeoff", "jump_air", "fall", "land")]
    assert len(locked) >= 40
    assert all(o.accepted_command == 4 for o in locked)
    assert all(o.yaw == yaw0 and o.yaw_rate == 0.0 for o in locked)
    outs = run(ctl, 2, 0.5)
    assert outs[-1].accepted_command == 2 and outs[-1].yaw != yaw0


def test_no_locomotion_while_landing():
    ctl = CharacterController()
    run(ctl, 4, 0.95)
    assert ctl.player.state_name == "land"
    o = ctl.step(0, 0.0, H)
    assert o.accepted_command == 4 and o.vx == 0.0


def test_step_up_within_step_height_and_fall_off_an_edge():
    ctl = CharacterController()
    o = run(ctl, 0, 0.1, support=0.0)[-1]
    o = ctl.step(0, 0.25, H)  # a 0.25 m step
    assert o.grounded and o.z == 0.25
    # Walk off a 2 m edge: support drops from 2.25 to 0.25.
    ctl.reset(z=2.25)
    run(ctl, 0, 0.2, support=2.25)
    outs = run(ctl, 0, 1.5, support=0.25)
    assert not outs[0].grounded
    t_land = next(o.time for o in outs if o.grounded)
    assert t_land - outs[0].time == pytest.approx(math.sqrt(2 * 2.0 / P.gravity), abs=2 * H)
    # The graph sees the lost ground on the tick after it happens.
    states = list(dict.fromkeys(o.anim_state_name for o in outs))
    assert states == ["walk", "fall", "land", "idle"]
    assert all(o.z >= 0.25 for o in outs)
    # While falling the planar velocity is the walking velocity it left the edge with.
    assert outs[5].vx == pytest.approx(1.4)


def test_walking_down_stairs_stays_grounded():
    ctl = CharacterController(z=1.0)
    heights = [1.0 - 0.2 * k for k in range(6)]
    for z in heights:
        for o in run(ctl, 0, 0.2, support=z):
            assert o.grounded
    assert ctl.z == pytest.approx(0.0)


def test_sync_planar_feeds_back_a_blocked_jump():
    ctl = CharacterController()
    run(ctl, 5, 0.2)  # just after the take-off impulse
    assert not ctl.grounded and ctl.vx == pytest.approx(3.0)
    ctl.sync_planar(ctl.x, ctl.y, 0.0, 0.0)  # the host's wall stopped it
    o = ctl.step(5, 0.0, H)
    assert o.vx == 0.0 and o.x == ctl.x


def test_frame_rate_independence():
    schedule = [0, 2, 0, 4, 0, 5, 3, 0]
    a = simulate_schedule(schedule, hold=0.5, dt=1 / 30, tail=1.5)
    b = simulate_schedule(schedule, hold=0.5, dt=1 / 144, tail=1.5)
    ra, rb = a.rows[-1], b.rows[-1]
    assert ra.time == pytest.approx(rb.time, abs=1e-9)
    # Documented tolerance: within one tick of motion at the fastest speed, per command switch.
    tol = len(schedule) * P.jump_forward_speed * P.tick
    assert math.hypot(ra.x - rb.x, ra.y - rb.y) < tol
    assert ra.z == rb.z == 0.0
    assert abs(ra.yaw - rb.yaw) < len(schedule) * P.turn_rate * P.tick
    # The same jumps happened, each within one host frame of the other.
    ta, tb = a.event_times("jump_impulse"), b.event_times("jump_impulse")
    assert len(ta) == len(tb) == 2
    assert all(abs(x - y) <= 1 / 30 + 1e-9 for x, y in zip(ta, tb, strict=True))
    visited = {s.state for s in a.segments()}
    assert visited >= {"walk", "turn_left", "jump_takeoff", "fall", "land", "jump_forward_air"}
    assert visited == {s.state for s in b.segments()}


def test_accumulator_runs_whole_ticks():
    ctl = CharacterController()
    assert ctl.step(0, 0.0, H / 2).ticks == 0
    assert ctl.step(0, 0.0, H / 2).ticks == 1
    assert ctl.step(0, 0.0, 1 / 30).ticks == 2
    assert ctl.time == pytest.approx(3 * H)


@pytest.mark.parametrize("command", [6, -2, 1.5, True, "0", None])
def test_bad_command(command):
    with pytest.raises(InputError, match="command"):
        CharacterController().step(command, 0.0, H)


@pytest.mark.parametrize(
    ("support", "dt"), [(math.nan, H), (math.inf, H), (0.0, 0.0), (0.0, -1.0), (0.0, math.nan), (0.0, 2.0)]
)
def test_bad_support_or_dt(support, dt):
    with pytest.raises(InputError):
        CharacterController().step(0, support, dt)


def test_numpy_integer_commands_are_accepted():
    np = pytest.importorskip("numpy")
    assert CharacterController().step(np.int64(0), 0.0, H).accepted_command == 0


def test_params_validation():
    with pytest.raises(ConfigError, match=r"\$\.walk_speed: is -1"):
        ControllerParams(walk_speed=-1)
    with pytest.raises(ConfigError, match=r"\$\.tick: is nan"):
        ControllerParams(tick=math.nan)
    with pytest.raises(ConfigError, match=r"\$\.eye_height"):
        ControllerParams(eye_height=2.0)
    with pytest.raises(ConfigError, match=r"params\.json: \$\.run_speed: unknown parameter"):
        ControllerParams.from_dict({"run_speed": 3.0}, file="params.json")
    with pytest.raises(ConfigError, match=r"params\.json: \$\.gravity: is 0"):
        ControllerParams.from_dict({"gravity": 0.0}, file="params.json")
    p = ControllerParams.from_dict({"jump_height": 0.8})
    assert p.jump_speed == pytest.approx(math.sqrt(2 * 9.81 * 0.8))
    assert ControllerParams.from_dict(p.to_dict()) == p


def test_a_timeline_of_too_many_frames_is_refused_not_run():
    """`anim simulate --dt 1e-7 --hold 600` would step 6e9 frames: refused with the count instead."""
    from npc_sdk.errors import InputError

    with pytest.raises(InputError, match=r"6,000,000,000 frames, more than 1,000,000"):
        simulate_schedule([0], hold=600, dt=1e-7)
    with pytest.raises(InputError, match="tail is -1"):
        simulate_schedule([0], hold=0.5, dt=0.02, tail=-1)
    assert len(simulate_schedule([0], hold=0.5, dt=0.02).rows) == 25
