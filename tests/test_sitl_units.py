"""The SITL's layers in-process (no sockets): autopilot rules and loops, environment effects."""

from __future__ import annotations

import math
import random

import pytest

from sitl import environment as env
from sitl.autopilot import (
    GUIDED,
    HOLD,
    MANUAL,
    MODE_NAMES,
    MODE_NUMBERS,
    Autopilot,
    NavInput,
    ParamStore,
    default_params,
)
from sitl.plant import Plant
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER


def make_autopilot(vessel=OTTER) -> Autopilot:
    params = ParamStore()
    for spec in default_params(vessel):
        params.add(spec)
    return Autopilot(vessel, params)


def nav(meas: env.Measurement) -> NavInput:
    return NavInput(meas.north, meas.east, meas.psi, meas.r, meas.forward_speed)


def closed_loop(ap: Autopilot, world: env.World, seconds: float, each=None) -> None:
    dt = 0.02
    for _ in range(round(seconds / dt)):
        t = world.t  # simulated time carries on across calls
        if each is not None:
            each(t)
        out = ap.update(t, dt, nav(world.measure()))
        world.step(out.servo1, out.servo3, ap.armed, dt)


def otter_world() -> env.World:
    return env.World(OTTER, Plant(OTTER, dt=0.01), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


# --- autopilot rules ---------------------------------------------------------------------------


def test_override_semantics_follow_rc_override_time() -> None:
    ap = make_autopilot(CYBERSHIP2_PAPER)
    ap.arm(0.0)
    assert ap.handle_rc_override(255, [1600, 0, 1700] + [0] * 13, 0.0)
    assert ap.channel_pwm(3, 2.9) == 1700
    assert ap.channel_pwm(3, 3.0) == 1500  # lapsed after RC_OVERRIDE_TIME
    ap.params.set("RC_OVERRIDE_TIME", -1.0)  # negative: never lapses
    assert ap.channel_pwm(3, 1e6) == 1700
    ap.params.set("RC_OVERRIDE_TIME", 0.0)  # zero: overrides disabled
    assert ap.channel_pwm(3, 1.0) == 1500
    ap.params.set("RC_OVERRIDE_TIME", 3.0)
    assert not ap.handle_rc_override(254, [1900] * 16, 5.0)  # not the GCS


def test_gcs_sysid_range_with_mav_gcs_sysid_hi() -> None:
    ap = make_autopilot()
    assert ap.is_gcs(255) and not ap.is_gcs(250)
    ap.params.set("MAV_GCS_SYSID", 240)
    ap.params.set("MAV_GCS_SYSID_HI", 250)
    assert ap.is_gcs(240) and ap.is_gcs(250) and not ap.is_gcs(255)


def test_high_channels_ignore_zero_and_release_on_uint16_max_minus_one() -> None:
    ap = make_autopilot()
    chans = [65535] * 8 + [1700] + [0] * 7
    ap.handle_rc_override(255, chans, 0.0)
    assert ap._overrides[9].value == 1700
    ap.handle_rc_override(255, [65535] * 8 + [0] + [0] * 7, 0.1)
    assert ap._overrides[9].value == 1700  # 0 ignored on ch9+
    ap.handle_rc_override(255, [65535] * 8 + [65534] + [0] * 7, 0.2)
    assert ap._overrides[9].value == 0  # released


def test_manual_mode_reverses_steering_when_backing_up_by_default() -> None:
    ap = make_autopilot(CYBERSHIP2_PAPER)
    ap.arm(0.0)
    ap.handle_rc_override(255, [1750, 0, 1250] + [0] * 13, 0.0)
    out = ap.update(0.0, 0.02, NavInput(0, 0, 0, 0, 0))
    assert (out.throttle, out.steering) == (-0.5, -0.5)
    ap.params.set("PILOT_STEER_TYPE", 3)  # direction unchanged when backing up
    out = ap.update(0.02, 0.02, NavInput(0, 0, 0, 0, 0))
    assert out.steering == 0.5


def test_hold_and_disarmed_mean_no_thrust() -> None:
    ap = make_autopilot()
    ap.handle_rc_override(255, [1900, 0, 1900] + [0] * 13, 0.0)
    out = ap.update(0.0, 0.02, NavInput(0, 0, 0, 0, 0))
    assert (out.servo1, out.servo3) == (0.0, 0.0)  # skid, disarmed
    ap.arm(0.0)
    assert ap.set_mode(HOLD, 0.0)
    out = ap.update(0.02, 0.02, NavInput(0, 0, 0, 0, 0))
    assert (out.servo1, out.servo3) == (0.0, 0.0)
    assert not ap.set_mode(10, 0.0)  # AUTO is refused
    assert ap.events[-1] == (4, "Mode change to AUTO not supported")


def test_guided_speed_and_turn_rate_loops_track_their_set_points_on_the_hull() -> None:
    ap, world = make_autopilot(), otter_world()
    ap.arm(0.0)
    ap.set_mode(GUIDED, 0.0)

    def target(t: float) -> None:
        ap.guided_turn_rate_and_speed(0.2, 1.2, t)

    closed_loop(ap, world, 20.0, target)
    m = world.measure()
    assert m.forward_speed == pytest.approx(1.2, abs=0.05)
    assert m.r == pytest.approx(0.2, abs=0.01)


def test_guided_target_times_out_after_guid_timeout_and_the_boat_stops() -> None:
    ap, world = make_autopilot(), otter_world()
    ap.arm(0.0)
    ap.set_mode(GUIDED, 0.0)
    ap.guided_turn_rate_and_speed(0.0, 1.0, 0.0)
    closed_loop(ap, world, 2.9)
    assert ap.guided_submode == "turn_rate_and_speed"
    assert world.measure().forward_speed > 0.5
    closed_loop(ap, world, 0.2)
    assert ap.events[-1] == (4, "target not received last 3.0 secs, stopping")
    closed_loop(ap, world, 15.0)
    assert abs(world.measure().forward_speed) < 0.1
    assert ap.last.servo1 == ap.last.servo3 == 0.0


def test_guided_location_target_is_reached_and_held() -> None:
    ap, world = make_autopilot(), otter_world()
    ap.arm(0.0)
    ap.set_mode(GUIDED, 0.0)
    ap.guided_location(20.0, 10.0, 0.0)
    closed_loop(ap, world, 60.0)
    m = world.measure()
    assert math.hypot(m.north - 20.0, m.east - 10.0) < ap.params["WP_RADIUS"] + 1.0
    assert ap.guided_submode == "stop"


def test_mode_numbers_come_from_pymavlink() -> None:
    from pymavlink import mavutil

    assert (MANUAL, HOLD, GUIDED) == (0, 4, 15)
    assert mavutil.mode_mapping_rover[GUIDED] == "GUIDED"
    assert mavutil.mode_mapping_rover == MODE_NAMES
    assert {name: num for num, name in mavutil.mode_mapping_rover.items()} == MODE_NUMBERS


# --- environment -------------------------------------------------------------------------------


def test_actuator_lag_and_rate_limit() -> None:
    lag = env.Actuator(env.ActuatorSpec(lag_s=0.5))
    for _ in range(25):  # 0.5 s in 20 ms steps
        lag.step(1.0, 0.02)
    assert lag.value == pytest.approx(1 - math.exp(-1), rel=1e-9)
    rate = env.Actuator(env.ActuatorSpec(rate_per_s=2.0))
    assert rate.step(1.0, 0.1) == pytest.approx(0.2)
    assert rate.step(5.0, 1.0) == 1.0  # saturated


def test_wind_pushes_downwind_and_turns_with_the_hull() -> None:
    wind = env.Wind(OTTER, 10.0, 0.0, 0.0, (0.0, 0.0), seed=0)  # from the north
    x, y, _ = wind.force(0.0, (0, 0, 0.0, 0, 0, 0))  # heading north: head wind
    assert x < 0 and abs(y) < 1e-9
    x, y, _ = wind.force(0.0, (0, 0, math.pi / 2, 0, 0, 0))  # heading east: wind on port
    assert abs(x) < 1e-6 and y > 0
    still = env.Wind(OTTER, 0.0, 0.0, 0.0, (0.0, 0.0), seed=0)
    assert still.force(1.0, (0, 0, 0, 0, 0, 0)) == (0.0, 0.0, 0.0)


def test_gusts_are_seeded_and_have_the_requested_spread() -> None:
    a = env.GaussMarkov(2.0, 5.0, 0.1, random.Random(1))
    b = env.GaussMarkov(2.0, 5.0, 0.1, random.Random(1))
    ts = [0.05 * k for k in range(40_000)]
    va = [a.value(t) for t in ts]
    assert va == [b.value(t) for t in ts]
    mean = sum(va) / len(va)
    std = math.sqrt(sum((v - mean) ** 2 for v in va) / len(va))
    assert std == pytest.approx(2.0, rel=0.25)


def test_waves_give_drift_along_their_direction_and_oscillation() -> None:
    waves = env.Waves(OTTER, 0.5, math.pi, 3.0, seed=2)  # from the south: push north
    xs = [waves.force(0.01 * k, (0, 0, 0.0, 0, 0, 0))[0] for k in range(3000)]
    assert sum(xs) / len(xs) > 0  # mean drift towards the north
    assert max(xs) - min(xs) > 0.5 * abs(sum(xs) / len(xs))  # and it oscillates


def test_sensor_noise_is_seeded_and_parsed() -> None:
    spec = env.NoiseSpec.parse("0.5,0.1,2")
    assert spec.hdg_rad == pytest.approx(math.radians(2))
    a, b = env.SensorNoise(spec, 9), env.SensorNoise(spec, 9)
    assert [a.sample() for _ in range(5)] == [b.sample() for _ in range(5)]
    with pytest.raises(ValueError, match="--noise"):
        env.NoiseSpec.parse("a,b")
    with pytest.raises(ValueError, match="--current"):
        env.parse_speed_dir("-1@20", "current")


def test_disarmed_world_produces_no_thrust_and_saturates_to_profile_limits() -> None:
    world = otter_world()
    world.step(1.0, 1.0, False, 0.02)
    assert world.tau == (0.0, 0.0)
    world.step(1.0, 1.0, True, 0.02)
    assert world.tau[0] == pytest.approx(2 * OTTER.thrust_fwd_max_n)
    assert world.tau[0] <= OTTER.tau_u_max
