"""Telemetry -> VehicleState, rejection of bad input, set-point encoding, prediction, endpoints.

Messages are built in memory with pymavlink and round-tripped through its packer and parser,
so they carry real headers (sysid, compid), exactly as they arrive from a link.
"""

from __future__ import annotations

import math

import pytest

from sitl.plant import Plant
from usv_companion import allocation
from usv_companion.controller import VesselState
from usv_companion.errors import LinkError
from usv_companion.mavlink.link import Endpoint, mavlink2, parse_endpoint
from usv_companion.mavlink.setpoints import (
    GUIDED_RATE_TYPE_MASK,
    SetpointEncoder,
    is_neutral,
)
from usv_companion.mavlink.telemetry import BootClock, Telemetry
from usv_companion.mission.geodesy import LocalFrame
from usv_companion.predict import InputHistory, predict, predict_kinematic, predict_model
from usv_companion.vessel import ARDUPILOT_MOTORBOAT, CYBERSHIP2_PAPER, OTTER

ORIGIN = (63.4389, 10.3990)
FRAME = LocalFrame(*ORIGIN)


class _Sink:
    buf = b""

    def write(self, b: bytes) -> None:
        self.buf = b


def wire(msg: mavlink2.MAVLink_message, sysid: int = 1, compid: int = 1) -> object:
    """``msg`` as a parser delivers it: packed by system (sysid, compid), then parsed."""
    sink = _Sink()
    mav = mavlink2.MAVLink(sink, sysid, compid)
    mav.send(msg)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    (out,) = parser.parse_buffer(sink.buf)
    return out


def heartbeat(mode: int = 0, armed: bool = True) -> mavlink2.MAVLink_message:
    base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_SURFACE_BOAT, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode, 4, 3
    )


def attitude(ms: int, yaw: float, r: float = 0.0) -> mavlink2.MAVLink_message:
    return mavlink2.MAVLink_attitude_message(ms, 0.0, 0.0, yaw, 0.0, 0.0, r)


def gpi(ms: int, x: float, y: float, vn: float, ve: float) -> mavlink2.MAVLink_message:
    lat, lon = FRAME.to_global(x, y)
    return mavlink2.MAVLink_global_position_int_message(
        ms, round(lat * 1e7), round(lon * 1e7), 0, 0, round(vn * 100), round(ve * 100), 0, 65535
    )


def lpn(ms: int, vn: float, ve: float) -> mavlink2.MAVLink_message:
    return mavlink2.MAVLink_local_position_ned_message(ms, 0.0, 0.0, 0.0, vn, ve, 0.0)


def feed(tel: Telemetry, msg: mavlink2.MAVLink_message, t: float, sysid: int = 1) -> str | None:
    m = wire(msg, sysid)
    if not tel.accept(m):
        return None
    return tel.update(m, t)


def identified() -> Telemetry:
    tel = Telemetry(origin=ORIGIN)
    assert feed(tel, heartbeat(), 0.0) == "status"
    return tel


# --------------------------------------------------------------------------- state


def test_body_velocity_comes_from_ground_velocity_so_beta_contains_the_crab() -> None:
    tel = identified()
    # heading north (psi = 0) but moving over ground 2 m/s north and 0.5 m/s east (a current
    # pushing east): the body-frame ground velocity has v = 0.5 m/s, beta = atan2(0.5, 2)
    feed(tel, attitude(1000, 0.0, 0.0), 10.0)
    assert feed(tel, gpi(1000, 30.0, -12.0, 2.0, 0.5), 10.0) == "state"
    st = tel.state
    assert st is not None
    assert st.state.x == pytest.approx(30.0, abs=0.02)
    assert st.state.y == pytest.approx(-12.0, abs=0.02)
    assert st.state.u == pytest.approx(2.0)
    assert st.state.v == pytest.approx(0.5)
    assert math.atan2(st.state.v, st.state.u) == pytest.approx(math.atan2(0.5, 2.0))


def test_body_velocity_rotates_with_heading() -> None:
    tel = identified()
    feed(tel, attitude(1000, math.radians(90), 0.1), 1.0)  # heading east
    feed(tel, lpn(1000, 0.3, 4.0), 1.0)  # float velocity preferred when it matches
    feed(tel, gpi(1000, 0.0, 0.0, 0.0, 0.0), 1.0)
    st = tel.state
    assert st is not None
    # (yaw travels as a float32: 1e-6 rad)
    assert st.state.u == pytest.approx(4.0, abs=1e-5)  # forward = east
    assert st.state.v == pytest.approx(-0.3, abs=1e-5)  # north is to port
    assert st.state.r == pytest.approx(0.1)
    assert st.state.psi == pytest.approx(math.radians(90))


def test_samples_are_timed_by_time_boot_ms_and_carried_to_the_newest() -> None:
    tel = identified()
    # attitude at boot 1000 ms arrives after 1 ms, position at 1020 ms after 5 ms
    feed(tel, attitude(1000, 0.0, 0.5), 100.001)
    feed(tel, gpi(1020, 10.0, 0.0, 3.0, 0.0), 100.025)
    st = tel.state
    assert st is not None
    assert st.time_boot_ms == 1020
    # the mapping takes the fastest delivery (1 ms) as the reference: the position sample is
    # placed 4 ms before its arrival
    assert st.t == pytest.approx(100.021, abs=1e-9)
    assert st.state.psi == pytest.approx(0.5 * 0.020, abs=1e-6)  # heading carried 20 ms by r
    assert st.state.x == pytest.approx(10.0, abs=0.02)
    assert tel.age(100.030) == pytest.approx(0.009, abs=1e-9)


def test_boot_clock_takes_the_fastest_delivery_and_follows_a_window() -> None:
    bc = BootClock(window_s=1.0)
    assert bc.observe(0, 10.030) == pytest.approx(10.030)
    assert bc.observe(100, 10.105) == pytest.approx(10.105)  # faster: offset 10.005
    assert bc.to_local(0) == pytest.approx(10.005)
    assert bc.observe(200, 10.240) == pytest.approx(10.205)  # slower sample: mapping kept
    # after the window, the old fast sample is forgotten
    assert bc.observe(2000, 12.020) == pytest.approx(12.020)


@pytest.mark.parametrize(
    ("msg", "reason"),
    [
        (attitude(2000, math.nan), "non-finite ATTITUDE"),
        (attitude(2000, 0.0, math.inf), "non-finite ATTITUDE"),
        (attitude(2000, 0.0, 40.0), "absurd ATTITUDE"),
        (lpn(2000, math.nan, 0.0), "non-finite LOCAL_POSITION_NED"),
        (lpn(2000, 90.0, 0.0), "absurd LOCAL_POSITION_NED"),
        (
            mavlink2.MAVLink_global_position_int_message(2000, 0, 0, 0, 0, 0, 0, 0, 0),
            "no position GLOBAL_POSITION_INT",
        ),
        (
            mavlink2.MAVLink_global_position_int_message(2000, 1_000_000_000, 0, 0, 0, 0, 0, 0, 0),
            "absurd GLOBAL_POSITION_INT",
        ),
        (gpi(2000, 0.0, 0.0, 31.0, 0.0), "absurd GLOBAL_POSITION_INT"),
        (gpi(2000, 150_000.0, 0.0, 0.0, 0.0), "absurd GLOBAL_POSITION_INT"),
        (attitude(500, 0.3), "out of order ATTITUDE"),
        (attitude(60_000, 0.3), "time jump ATTITUDE"),
    ],
)
def test_bad_values_are_rejected_counted_and_the_last_good_state_kept(
    msg: mavlink2.MAVLink_message, reason: str
) -> None:
    tel = identified()
    feed(tel, attitude(1000, 0.2, 0.0), 5.0)
    feed(tel, gpi(1000, 1.0, 2.0, 1.0, 0.0), 5.0)
    good = tel.state
    assert good is not None
    assert feed(tel, msg, 6.0) is None
    assert tel.rejected[reason] == 1, dict(tel.rejected)
    assert tel.state == good


def test_messages_from_other_systems_are_rejected_and_cannot_move_the_boat() -> None:
    tel = identified()
    feed(tel, attitude(1000, 0.0), 1.0)
    feed(tel, gpi(1000, 5.0, 5.0, 1.0, 0.0), 1.0)
    good = tel.state
    for _ in range(3):
        assert feed(tel, gpi(1100, 500.0, 500.0, 9.0, 0.0), 1.1, sysid=42) is None
    assert feed(tel, heartbeat(mode=4, armed=False), 1.1, sysid=42) is None
    assert tel.rejected["foreign sysid"] == 4
    assert tel.state == good
    assert tel.status is not None and tel.status.armed and tel.status.custom_mode == 0


def test_the_vehicle_is_the_first_autopilot_heard_not_a_ground_station() -> None:
    tel = Telemetry(origin=ORIGIN)
    gcs = mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )
    assert feed(tel, gcs, 0.0, sysid=255) is None
    assert feed(tel, attitude(10, 0.0), 0.0, sysid=1) is None
    assert tel.rejected["before vehicle heartbeat"] == 2
    assert feed(tel, heartbeat(mode=15), 0.1, sysid=7) == "status"
    assert tel.target_system == 7 and tel.target_component == 1
    assert tel.status is not None and tel.status.custom_mode == 15


def test_bad_data_is_counted_by_reason() -> None:
    tel = identified()
    sink = _Sink()
    mavlink2.MAVLink(sink, 1, 1).send(attitude(10, 0.0))
    corrupt = bytearray(sink.buf)
    corrupt[-1] ^= 0xFF  # break the CRC
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    msgs = parser.parse_buffer(bytes(corrupt) + b"\x01\x02\x03garbage")
    assert msgs is not None
    for m in msgs:
        assert not tel.accept(m)
    assert tel.rejected["bad CRC"] == 1
    assert tel.rejected["bad prefix"] >= 1


def test_home_position_sets_the_origin_when_the_mission_has_none() -> None:
    tel = Telemetry(origin=None)
    feed(tel, heartbeat(), 0.0)
    feed(tel, attitude(1000, 0.0), 0.0)
    assert feed(tel, gpi(1000, 0.0, 0.0, 0.0, 0.0), 0.0) is None
    assert tel.rejected["no origin yet"] == 1
    lat, lon = FRAME.to_global(-100.0, 50.0)  # home 100 m south, 50 m east of ORIGIN
    home = mavlink2.MAVLink_home_position_message(
        round(lat * 1e7), round(lon * 1e7), 0, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0.0, 0.0, 0.0
    )
    assert feed(tel, home, 0.1) == "home"
    feed(tel, gpi(1100, 0.0, 0.0, 0.0, 0.0), 0.1)  # the boat at ORIGIN
    st = tel.state
    assert st is not None
    assert st.state.x == pytest.approx(100.0, abs=0.05)
    assert st.state.y == pytest.approx(-50.0, abs=0.05)


# --------------------------------------------------------------------------- set-points


def test_manual_rc_sets_ch1_steering_ch3_throttle_and_leaves_the_rest_alone() -> None:
    enc = SetpointEncoder("manual-rc", CYBERSHIP2_PAPER, 1, 1)
    sp = enc.command(750.0, -100.0, 5.0, 0.0, 0)
    m = wire(sp.msg, 255, 191)
    assert m.get_type() == "RC_CHANNELS_OVERRIDE"
    # full scale 1500 N and 400 N m: 750 N -> +0.5 -> 1750 us, -100 N m -> -0.25 -> 1375 us
    assert (m.chan1_raw, m.chan3_raw) == (1375, 1750)
    assert all(getattr(m, f"chan{i}_raw") == 65535 for i in (2, 4, 5, 6, 7, 8))
    assert all(getattr(m, f"chan{i}_raw") == 0 for i in range(9, 19))
    # the thrust the SITL will apply, from the same allocation
    assert sp.tau_u == pytest.approx(750.0)
    assert sp.tau_r == pytest.approx(-100.0)
    # Rover reads the throttle in whole percent: 140 N (9.33 %) is applied as 135 N (9 %)
    assert enc.command(140.0, 0.0, 5.0, 0.0, 0).tau_u == pytest.approx(135.0)
    assert is_neutral(wire(enc.neutral(0).msg))
    rel = wire(enc.release())
    assert (rel.chan1_raw, rel.chan3_raw) == (0, 0)


def test_paper_cases_never_saturate_the_chosen_full_scale() -> None:
    # peaks of the paper's cases: 1174.5 N and about 242 N m (simulate metrics)
    n = allocation.normalise(CYBERSHIP2_PAPER, 1174.5, 242.4)
    assert not n.saturated


def test_manual_control_carries_steering_in_y_and_throttle_in_z() -> None:
    enc = SetpointEncoder("manual-control", CYBERSHIP2_PAPER, 1, 1)
    m = wire(enc.command(-300.0, 200.0, 5.0, 0.0, 0).msg)
    assert m.get_type() == "MANUAL_CONTROL"
    # throttle -0.2 -> z = -200; steering +0.5, reversed by Rover when backing -> sent as -500
    assert (m.y, m.z) == (-500, -200)
    assert m.target == 1


def test_guided_rate_sends_a_body_frame_speed_and_yaw_rate_target() -> None:
    enc = SetpointEncoder("guided-rate", OTTER, 1, 1)
    sp = enc.command(100.0, 5.0, 1.5, -0.2, 12345)
    m = wire(sp.msg)
    assert m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert m.coordinate_frame == mavlink2.MAV_FRAME_BODY_NED
    assert m.type_mask == GUIDED_RATE_TYPE_MASK
    # Rover drops targets that do not ignore acceleration; position and yaw are ignored too
    for bit in ("X", "Y", "Z", "AX", "AY", "AZ", "YAW"):
        assert m.type_mask & getattr(mavlink2, f"POSITION_TARGET_TYPEMASK_{bit}_IGNORE")
    for bit in ("VX", "VY", "VZ", "YAW_RATE"):
        assert not m.type_mask & getattr(mavlink2, f"POSITION_TARGET_TYPEMASK_{bit}_IGNORE")
    assert (m.vx, m.vy, m.yaw_rate) == (pytest.approx(1.5), 0.0, pytest.approx(-0.2))
    assert m.time_boot_ms == 12345
    assert sp.tau_u is None  # the autopilot's loops decide the thrust
    assert is_neutral(wire(enc.neutral(0).msg))


# --------------------------------------------------------------------------- prediction


def test_model_prediction_matches_the_plant_under_the_recorded_inputs() -> None:
    v = CYBERSHIP2_PAPER
    plant = Plant(v, dt=0.001)
    st0 = (3.0, -2.0, 0.4, 2.0, 0.1, 0.05)
    hist = InputHistory()
    hist.record(10.0, 300.0, 20.0)
    hist.record(10.02, 500.0, -40.0)
    mid = plant.step(st0, 300.0, 20.0, 0.015)  # 10.005 -> 10.02 under the first input
    end = plant.step(mid, 500.0, -40.0, 0.025)  # 10.02 -> 10.045 under the second
    got = predict(VesselState(*st0), 10.005, 10.045, v, hist)
    for a, b in zip(got.as_tuple(), end, strict=True):
        assert a == pytest.approx(b, abs=1e-7)


def test_an_approximate_profile_is_predicted_kinematically_even_with_its_inputs() -> None:
    # ArduPilot's motorboat at 1 m/s: the profile's d11 (the secant at 5 m/s) against the
    # 0.8 N the daemon sent would predict -1.7 m/s^2, a u read 0.07 m/s low 40 ms later
    v = ARDUPILOT_MOTORBOAT
    assert v.approximate and not CYBERSHIP2_PAPER.approximate
    hist = InputHistory()
    hist.record(10.0, 0.8, 0.0)
    st = VesselState(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    got = predict(st, 10.005, 10.045, v, hist)
    assert got == predict_kinematic(st, 10.045 - 10.005)
    bare = predict_model(st, v, hist.segments(10.005, 10.045))
    assert bare.u < 0.95  # what the law would have been fed


def test_without_inputs_the_pose_turns_at_constant_rate_exactly() -> None:
    st = VesselState(0.0, 0.0, 0.0, 2.0, 0.5, 0.2)
    dt = 1.0
    got = predict(st, 0.0, dt)
    # integrate the kinematics finely for reference
    x = y = psi = 0.0
    n = 100_000
    h = dt / n
    for i in range(n):
        p = (i + 0.5) * h * 0.2
        x += (2.0 * math.cos(p) - 0.5 * math.sin(p)) * h
        y += (2.0 * math.sin(p) + 0.5 * math.cos(p)) * h
        psi = (i + 1) * h * 0.2
    assert (got.x, got.y, got.psi) == pytest.approx((x, y, psi), abs=1e-6)
    straight = predict_kinematic(VesselState(0.0, 0.0, math.pi / 2, 1.0, 0.0, 0.0), 2.0)
    assert (straight.x, straight.y) == pytest.approx((0.0, 2.0), abs=1e-12)


def test_prediction_is_capped_and_does_not_run_backwards() -> None:
    st = VesselState(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    assert predict(st, 5.0, 4.0) == st
    assert predict(st, 0.0, 100.0).x == pytest.approx(1.0)  # capped at 1 s


# --------------------------------------------------------------------------- endpoints


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("udpin:127.0.0.1:14550", Endpoint("udpin", host="127.0.0.1", port=14550)),
        ("udp:0.0.0.0:14551", Endpoint("udpin", host="0.0.0.0", port=14551)),
        ("udpin::14550", Endpoint("udpin", host="0.0.0.0", port=14550)),
        ("udpout:10.0.0.2:14550", Endpoint("udpout", host="10.0.0.2", port=14550)),
        ("tcp:127.0.0.1:5760", Endpoint("tcp", host="127.0.0.1", port=5760)),
        ("tcpin:0.0.0.0:5760", Endpoint("tcpin", host="0.0.0.0", port=5760)),
        ("/dev/ttyACM0,921600", Endpoint("serial", device="/dev/ttyACM0", baud=921600)),
        ("/dev/ttyAMA0:57600", Endpoint("serial", device="/dev/ttyAMA0", baud=57600)),
        (
            "/dev/serial/by-id/usb-AP-if00",
            Endpoint("serial", device="/dev/serial/by-id/usb-AP-if00"),
        ),
    ],
)
def test_connection_strings_follow_pymavlink(url: str, expected: Endpoint) -> None:
    got = parse_endpoint(url)
    if expected.kind == "serial" and expected.baud == 0:
        expected = Endpoint("serial", device=expected.device, baud=115200)
    assert got == expected


@pytest.mark.parametrize("url", ["udpout::14550", "tcp:host", "bogus", "udpin:1.2.3.4:99999"])
def test_bad_connection_strings_say_which_forms_work(url: str) -> None:
    with pytest.raises(LinkError, match="connection string"):
        parse_endpoint(url)
