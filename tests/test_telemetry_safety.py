"""Issue 11, telemetry side: an age per input, a robust time base, limits from the profile, a
position gate, a reboot that forgets the vehicle, and the failsafe lead (items 1, 2, 3, 7, 9).

All on fake time: frames are packed and parsed by pymavlink, no sockets.
"""

from __future__ import annotations

import math

import pytest

from tests.telemetry_sim import (
    FRAME,
    LATENCY_S,
    ORIGIN,
    Receiver,
    Vehicle,
    first_fresh,
    pack,
    run_genuine,
)
from usv_companion.errors import VesselError
from usv_companion.mavlink.link import mavlink2
from usv_companion.mavlink.telemetry import Telemetry, plausible_limits
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER, vessel_from_mapping

TIMEOUT = 0.5  # the daemon's default --telemetry-timeout (s)


def started(vehicle: Vehicle | None = None, **kw: object) -> tuple[Receiver, Vehicle]:
    """A Telemetry that has heard 2 s of the genuine vehicle (t = -2 .. 0)."""
    v = vehicle or Vehicle()
    rx = Receiver(Telemetry(origin=ORIGIN, **kw))  # type: ignore[arg-type]
    rx.deliver(pack(v.message("HEARTBEAT", -2.01)), -2.01)
    run_genuine(rx, v, -2.0, 0.0)
    assert rx.tel.age(0.0) is not None and rx.tel.age(0.0) < 0.1
    return rx, v


# --------------------------------------------------------------------------- item 1


@pytest.mark.parametrize("lost", ["ATTITUDE", "GLOBAL_POSITION_INT"])
def test_losing_one_stream_stops_the_fused_state_and_names_the_stream(lost: str) -> None:
    rx, v = started()
    tel = rx.tel
    drop = frozenset({lost, "LOCAL_POSITION_NED"} if lost != "ATTITUDE" else {lost})
    run_genuine(rx, v, 0.0, 8.0, drop=drop)
    # the other streams kept coming for 8 s, yet the fused state was not refreshed beyond the
    # timeout: nothing dead-reckons the lost stream (today's main kept it 'fresh' for 8 s)
    age = tel.age(8.0)
    assert age is not None and age > 7.0
    stale = tel.stale_input(8.0, TIMEOUT)
    assert stale is not None and stale.startswith(lost), stale


def test_the_stale_input_is_named_within_the_timeout_of_its_last_sample() -> None:
    rx, v = started()
    tel = rx.tel
    run_genuine(rx, v, 0.0, 2.0, drop=frozenset({"ATTITUDE"}))
    last = max(t for t, k in v.schedule(-2.0, 0.0) if k == "ATTITUDE") + LATENCY_S
    # its sample time is no later than its arrival, so stale at (arrival + timeout) at latest
    assert tel.stale_input(last + TIMEOUT - 0.06, TIMEOUT) is None
    msg = tel.stale_input(last + TIMEOUT + 1e-6, TIMEOUT)
    assert msg is not None and msg.startswith("ATTITUDE ") and msg.endswith(" s old")
    pos_age = tel.input_ages(2.0)["GLOBAL_POSITION_INT"]
    assert pos_age is not None and 0.0 <= pos_age <= 0.06  # the other inputs are fresh


def test_an_input_never_received_is_stale() -> None:
    rx = Receiver(Telemetry(origin=ORIGIN))
    v = Vehicle()
    run_genuine(rx, v, -1.0, 0.0, drop=frozenset({"GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"}))
    assert rx.tel.stale_input(0.0, TIMEOUT) == "no GLOBAL_POSITION_INT"


# --------------------------------------------------------------------------- item 2


def _inject_attitude(rx: Receiver, v: Vehicle, t: float, shift_s: float) -> None:
    msg = v.message("ATTITUDE", t)
    msg.time_boot_ms = v.boot_ms(t) + round(1e3 * shift_s)
    rx.deliver(pack(msg), t + LATENCY_S)


@pytest.mark.parametrize("shift_s", [-6.0, +4.9, -60.0, +60.0, -0.7])
def test_one_datagram_stamped_off_the_time_base_is_rejected_and_moves_nothing(
    shift_s: float,
) -> None:
    rx, v = started()
    tel = rx.tel
    before = tel.clock.offset
    _inject_attitude(rx, v, 0.0, shift_s)
    assert tel.clock.offset == before
    assert tel.reboots == 0
    # the genuine stream goes on as if nothing happened: never older than two frame periods
    for k in range(1, 301):
        run_genuine(rx, v, (k - 1) * 0.02, k * 0.02)
        age = tel.age(k * 0.02)
        assert age is not None and age < 0.1, (k, age, dict(tel.rejected))
    assert sum(n for r, n in tel.rejected.items() if r.startswith("time jump")) <= 1
    assert sum(tel.rejected.values()) == 1, dict(tel.rejected)
    assert tel.clock.offset == pytest.approx(before, abs=1e-3)


def test_a_flood_of_future_stamps_is_recovered_from_within_one_second() -> None:
    rx, v = started()
    tel = rx.tel
    # 1 s of every frame stamped 4.9 s in the future: consistent, so it may become the time
    # base (the fail-safe direction: genuine data looks old) ...
    for t, kind in v.schedule(0.0, 1.0):
        msg = v.message(kind, t)
        if kind != "HEARTBEAT":
            msg.time_boot_ms = v.boot_ms(t) + 4900
        rx.deliver(pack(msg), t + LATENCY_S)
    # ... but when the genuine stream resumes, it is fresh again within 1 s
    back = first_fresh(rx, v, 1.0, 3.0)
    assert back is not None and back - 1.0 <= 1.0, back
    assert tel.reboots == 0


def test_a_replay_of_old_frames_is_not_a_reboot() -> None:
    rx, v = started()
    tel = rx.tel
    for t, kind in v.schedule(0.0, 1.0):  # the frames of 6 s ago, again, instead of new ones
        rx.deliver(pack(v.message(kind, t - 6.0)), t + LATENCY_S)
    assert tel.reboots == 0
    assert tel.stale_input(1.0, TIMEOUT) is not None  # the replay is not fresh data
    back = first_fresh(rx, v, 1.0, 3.0)
    assert back is not None and back - 1.0 <= 0.2


# --------------------------------------------------------------------------- item 7


def test_a_reboot_needs_several_frames_and_forgets_mode_and_armed_state() -> None:
    rx, _v = started()
    tel = rx.tel
    assert tel.status is not None and tel.status.armed and tel.status.custom_mode == 0
    # the vehicle restarts at t = 1 s: disarmed, in HOLD, its clock from zero
    new = Vehicle(boot_at=1.0, armed=False, mode=4)
    frames = [(t, k) for t, k in new.schedule(1.1, 3.0) if k != "HEARTBEAT"]
    for n, (t, kind) in enumerate(frames[:4]):
        rx.deliver(pack(new.message(kind, t)), t + LATENCY_S)
        assert tel.reboots == 0, n  # one frame (or four) is not evidence of a reboot
    t, kind = frames[4]
    rx.deliver(pack(new.message(kind, t)), t + LATENCY_S)
    assert tel.reboots == 1
    assert rx.kinds[-1] == "reboot"
    assert tel.status is None  # neither armed nor MANUAL until a fresh heartbeat
    assert tel.state is None
    run_genuine(rx, new, t + 1e-3, 1.6)  # the new vehicle's first heartbeat at 1.5 s
    assert tel.status is not None and not tel.status.armed and tel.status.custom_mode == 4
    assert tel.stale_input(1.6, TIMEOUT) is None
    assert tel.reboots == 1


def test_an_old_style_reboot_frame_alone_no_longer_keeps_the_old_status() -> None:
    # today's main takes one backstep > 5 s for a reboot but keeps armed + MANUAL; now a reboot
    # forgets them, and one frame is not enough for a reboot
    rx, _v = started()
    new = Vehicle(boot_at=0.5, armed=False, mode=4)
    run_genuine(rx, new, 0.6, 1.2, drop=frozenset({"HEARTBEAT"}))
    assert rx.tel.reboots == 1
    assert rx.tel.status is None


# --------------------------------------------------------------------------- item 3


def test_limits_come_from_the_profile() -> None:
    cs2 = plausible_limits(CYBERSHIP2_PAPER)
    assert cs2.max_yaw_rate_rad_s == pytest.approx(1.5 * 400.0 / 0.5)
    assert cs2.max_speed_m_s == pytest.approx(1.5 * 1500.0 / 27.0 + 2.0)
    otter = plausible_limits(OTTER)
    assert otter.max_yaw_rate_rad_s == pytest.approx(1.5 * OTTER.full_scale_tau_r / 41.4)
    assert 2.51 < otter.max_yaw_rate_rad_s < 6.0  # above the 2.51 rad/s of a full-lock turn
    assert otter.max_speed_m_s == pytest.approx(1.5 * 239.4 / 77.55 + 2.0)
    fixed = vessel_from_mapping(
        {"base": "otter", "max_speed_m_s": 4.0, "max_yaw_rate_rad_s": 1.0}, "x"
    )
    assert plausible_limits(fixed).max_speed_m_s == 4.0
    assert plausible_limits(fixed).max_yaw_rate_rad_s == 1.0
    with pytest.raises(VesselError, match="max_yaw_rate_rad_s"):
        vessel_from_mapping({"base": "otter", "max_yaw_rate_rad_s": -1.0}, "x")


def test_the_paper_hull_turning_at_5_3_rad_s_is_not_rejected() -> None:
    rx, v = started(Vehicle(yaw_rate=5.3, speed_m_s=2.0), vessel=CYBERSHIP2_PAPER)
    run_genuine(rx, v, 0.0, 1.0)
    assert not rx.tel.rejected, dict(rx.tel.rejected)
    assert rx.tel.stale_input(1.0, TIMEOUT) is None
    st = rx.tel.state
    assert st is not None and st.state.r == pytest.approx(5.3)


def test_a_rejected_attitude_makes_attitude_stale_it_is_not_dead_reckoned() -> None:
    rx, v = started(vessel=OTTER)
    fast = Vehicle(yaw_rate=40.0)  # beyond the Otter's limit: every ATTITUDE rejected
    for t, kind in v.schedule(0.0, 1.0):
        src = fast if kind == "ATTITUDE" else v
        msg = src.message(kind, t)
        msg.time_boot_ms = v.boot_ms(t)
        rx.deliver(pack(msg), t + LATENCY_S)
    assert rx.tel.rejected["absurd ATTITUDE"] == 20
    stale = rx.tel.stale_input(1.0, TIMEOUT)
    assert stale is not None and stale.startswith("ATTITUDE")
    assert rx.tel.age(1.0) is not None and rx.tel.age(1.0) > TIMEOUT


def _jump(v: Vehicle, t: float, dx: float) -> mavlink2.MAVLink_message:
    msg = v.message("GLOBAL_POSITION_INT", t)
    x, y, *_ = v.pose(t)

    lat, lon = FRAME.to_global(x + dx, y)
    msg.lat, msg.lon = round(lat * 1e7), round(lon * 1e7)
    return msg


def test_a_sudden_1_km_jump_is_rejected() -> None:
    rx, v = started(vessel=OTTER)
    tel = rx.tel
    rx.deliver(pack(_jump(v, 0.01, 1000.0)), 0.01 + LATENCY_S)
    assert tel.rejected["position jump GLOBAL_POSITION_INT"] == 1
    st = tel.state
    assert st is not None and abs(st.state.x - v.pose(0.01)[0]) < 1.0
    run_genuine(rx, v, 0.02, 0.5)
    assert tel.stale_input(0.5, TIMEOUT) is None


def test_a_boat_that_really_moved_during_an_outage_is_reacquired() -> None:
    rx, v = started(vessel=OTTER)
    tel = rx.tel
    limits = plausible_limits(OTTER)
    # 20 s without any position; meanwhile the boat was towed 100 m (within what 20 s of the
    # fastest plausible speed explains: 10 m + 8.13 m/s * 20 s)
    for t, kind in v.schedule(20.0, 20.5):
        msg = _jump(v, t, 100.0) if kind == "GLOBAL_POSITION_INT" else v.message(kind, t)
        rx.deliver(pack(msg), t + LATENCY_S)
    assert limits.position_gate_m + (limits.max_speed_m_s + 1.5) * 20.0 > 100.0
    assert tel.rejected["position jump GLOBAL_POSITION_INT"] == 0
    assert tel.stale_input(20.5, TIMEOUT) is None
    st = tel.state
    assert st is not None and st.state.x == pytest.approx(v.pose(20.5)[0] + 100.0, abs=1.0)


# --------------------------------------------------------------------------- item 9


def test_the_lead_declares_stale_one_tick_early_so_neutral_goes_out_within_the_timeout() -> None:
    rx, _v = started()
    tel = rx.tel
    ages = tel.input_ages(0.0)
    oldest = max(a for a in ages.values() if a is not None)
    period = 0.02  # the daemon's 50 Hz tick
    # at a tick where the oldest input is 0.49 s old it is not yet stale, but it will be at the
    # next tick (0.51 s): with lead = period the daemon fails safe now, within the timeout
    now = 0.49 - oldest
    assert tel.stale_input(now, TIMEOUT) is None
    assert tel.stale_input(now, TIMEOUT, lead=period) is not None
    assert math.isclose(tel.input_ages(now)["ATTITUDE"] or 0.0, 0.49, abs_tol=0.05)
