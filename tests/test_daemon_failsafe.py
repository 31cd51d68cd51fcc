"""The daemon's safety behaviour: link loss, operator takeover, SIGTERM, a mismatched
MAV_GCS_SYSID, the end of a hold mission.

The timing logic runs in process on fake time against an in-memory vehicle that speaks real
MAVLink bytes (:mod:`tests.support.fake_rig`); every assertion is about messages that reached
the vehicle. SIGTERM is about the process, so that one runs ``usv-companion run`` against
usv-sitl on 127.0.0.1, read at the relay between them.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from tests.support.companion import CASE2, companion_rig
from tests.support.fake_rig import FakeRig, run_fake
from usv_companion.mavlink.link import mavlink2
from usv_companion.mavlink.setpoints import is_neutral


def is_override(m: object) -> bool:
    return m.get_type() == "RC_CHANNELS_OVERRIDE"  # type: ignore[attr-defined]


def is_release(m: object) -> bool:
    return is_override(m) and m.chan1_raw == 0 and m.chan3_raw == 0  # type: ignore[attr-defined]


def is_steering(m: object) -> bool:
    return is_override(m) and not is_release(m) and not is_neutral(m)  # type: ignore[arg-type]


def is_heartbeat(m: object) -> bool:
    return m.get_type() == "HEARTBEAT"  # type: ignore[attr-defined]


def test_link_loss_gives_a_neutral_set_point_within_half_a_second_then_resumes() -> None:
    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 2.0)
        vehicle = rig.vehicle
        mark = rig.line_count()
        t_cut = rig.clock.now()
        last_telemetry = max(s.t for s in vehicle.sent)
        vehicle.cut = True
        neutral = await rig.wait_for(
            lambda m: is_override(m) and is_neutral(m), 2.0, t_cut, "neutral set-point"
        )
        assert neutral.t - t_cut <= 0.5
        t_fs, line = await rig.wait_for_line("-> FAILSAFE: telemetry timeout", 2.0, start=mark)
        assert "s old)" in line  # names the stale input
        # on time: the last tick before the newest sample gets older than --telemetry-timeout,
        # so that the neutral set-point goes out within it (issue 11, item 9)
        assert 0.3 - 0.02 - 1e-9 < t_fs - last_telemetry <= 0.3 + 1e-9
        assert neutral.t == pytest.approx(t_fs, abs=1e-9)
        # no link at all: it stops sending set-points (the vehicle's own timeout takes over),
        # while its heartbeat goes on
        t_lost, _ = await rig.wait_for_line("-> WAITING_LINK", 3.0, start=mark)
        assert 1.5 < t_lost - last_telemetry <= 1.5 + 0.02 + 1e-9
        hb = await rig.wait_for(is_heartbeat, 3.0, t_lost + 0.1, "heartbeat")
        assert vehicle.seen("RC_CHANNELS_OVERRIDE", after=t_lost + 0.05) == []
        assert hb.msg.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
        assert hb.msg.get_srcComponent() == mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER
        # link back: it engages again without a restart and steers
        mark = rig.line_count()
        t_back = rig.clock.now()
        vehicle.cut = False
        await rig.wait_for_line("-> ENGAGED", 5.0, start=mark)
        await rig.wait_for(is_steering, 2.0, t_back, "steering set-point")
        assert not rig.task.done()

    run_fake(CASE2, scenario, auto_engage=True, telemetry_timeout=0.3, link_timeout=1.5)


def test_switching_the_vehicle_to_hold_disengages_and_the_overrides_stop() -> None:
    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 2.0)
        vehicle = rig.vehicle
        mark = rig.line_count()
        # the operator, as a second ground station, switches the boat to HOLD
        t_ack = rig.clock.now()
        result = vehicle.operator_command(
            mavlink2.MAVLink_command_long_message(
                1,
                1,
                mavlink2.MAV_CMD_DO_SET_MODE,
                0,
                mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                mavlink2.ROVER_MODE_HOLD,
                0,
                0,
                0,
                0,
                0,
            )
        )
        assert result == mavlink2.MAV_RESULT_ACCEPTED
        t_dis, line = await rig.wait_for_line("-> READY", 3.0, start=mark)
        assert "operator took over (mode HOLD)" in line
        assert t_dis - t_ack < 1.5  # the next heartbeat tells it, within a period
        hb_hold = [
            s
            for s in vehicle.sent
            if s.t >= t_ack
            and is_heartbeat(s.msg)
            and s.msg.custom_mode == mavlink2.ROVER_MODE_HOLD
        ]
        assert hb_hold and t_dis - hb_hold[0].t <= 0.02 + 1e-9  # the tick after that heartbeat
        # the sticks are handed back at once, then nothing more is sent
        release = await rig.wait_for(is_release, 1.0, t_dis - 0.05, "release")
        assert release.t - t_dis <= 0.02 + 1e-9
        await rig.wait_for(is_heartbeat, 3.0, release.t + 1.0, "heartbeat")
        assert vehicle.seen("RC_CHANNELS_OVERRIDE", after=release.t + 0.001) == []
        # and the daemon tells the operator
        text = await rig.wait_for(
            lambda m: m.get_type() == "STATUSTEXT" and "READY" in m.text,
            1.0,
            t_dis - 0.05,
            "STATUSTEXT",
        )
        assert "took over" in text.msg.text
        # and it does not take the boat back on its own (auto-engage stops after a takeover)
        await rig.run_until(rig.clock.now() + 5.0)
        assert vehicle.mode == mavlink2.ROVER_MODE_HOLD
        assert "READY -> ENGAGED" not in rig.log().split(line)[1]

    run_fake(CASE2, scenario, auto_engage=True)


@pytest.mark.loopback
@pytest.mark.slow
def test_sigterm_sends_a_neutral_set_point_and_exits_cleanly_within_a_second() -> None:
    with companion_rig(CASE2, "--auto-engage") as rig:
        t0 = rig.wait_engaged()
        rig.wait_until(t0 + 2.5)
        t_sig = time.monotonic()
        code = rig.daemon.terminate(timeout=5.0)
        elapsed = time.monotonic() - t_sig
        assert code == 0
        assert elapsed < 1.0
        overrides = rig.relay.messages("to_vehicle", "RC_CHANNELS_OVERRIDE", after=t0)
        assert len(overrides) > 50
        assert is_neutral(overrides[-1].msg)
        assert is_steering(overrides[-5].msg) or any(is_steering(s.msg) for s in overrides[-20:])
        # while engaged it graphs its errors for the ground station at 5-10 Hz
        nvf = rig.relay.messages("to_vehicle", "NAMED_VALUE_FLOAT", after=t0 + 0.5)
        # and once a second its state and the leg's quality so far (issue 14 item 17)
        assert {s.msg.name for s in nvf} == {
            "xte", "ate", "hdg_e", "usv_state", "leg", "leg_rms", "leg_max"
        }  # fmt: skip
        xte = [s.t for s in nvf if s.msg.name == "xte"]
        rate = (len(xte) - 1) / (xte[-1] - xte[0])
        assert 5.0 <= rate <= 10.5
        report = rig.daemon.stdout()
        for item in ("loop rate:", "tick jitter: p50", "telemetry age: p50", "rejected messages:"):
            assert item in report
        assert "exit: signal SIGTERM" in report


def test_a_mismatched_mav_gcs_sysid_is_refused_with_a_clear_message() -> None:
    async def scenario(rig: FakeRig) -> None:
        vehicle = rig.vehicle
        _, line = await rig.wait_for_line("refusing to engage", 20.0)
        assert "MAV_GCS_SYSID is 255 but this daemon's sysid is 42" in line
        assert "Set MAV_GCS_SYSID=42 on the vehicle, or run with --sysid 255" in line
        await rig.wait_for(
            lambda m: m.get_type() == "STATUSTEXT" and "refuses" in m.text,
            5.0,
            -1.0,
            "STATUSTEXT",
        )
        # it does not arm the boat or steer it, and stays READY (for longer than auto-engage
        # would keep trying)
        t_line = rig.clock.now()
        await rig.wait_for(is_heartbeat, 3.0, t_line + 1.0, "heartbeat")
        await rig.run_until(t_line + 15.0)
        assert vehicle.seen("RC_CHANNELS_OVERRIDE") == []
        arm = [
            s
            for s in vehicle.seen("COMMAND_LONG")
            if s.msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
        ]
        assert arm == []
        assert "-> ENGAGED" not in rig.log()
        assert not vehicle.armed
        assert rig.daemon.state.value == "READY"

    run_fake(CASE2, scenario, auto_engage=True, sysid=42)


HOLD_AT_END = """\
usv_mission: 1
name: short-line-hold
frame: local
origin: {lat: 63.4389, lon: 10.3990}
vessel: cybership2-paper
defaults:
  speed: 4.0
  guidance: {law: improved-los, l1: 10, l2: 0.5, l3: 1, l4: 20}
  control: {k1: 10, k2: 20, k3: 20}
  end: hold
legs:
  - line: {from: [0, 0], to: [40, 0]}
start:
  state: {x: 0, y: -2, psi_deg: 0, u: 0.5, v: 0, r: 0}
  s0: 0
"""


def test_at_the_end_of_a_hold_mission_the_vehicle_is_put_in_hold(tmp_path: Path) -> None:
    mission = tmp_path / "short-line-hold.yaml"
    mission.write_text(HOLD_AT_END, encoding="utf-8")

    async def scenario(rig: FakeRig) -> None:
        vehicle = rig.vehicle
        await rig.wait_engaged()
        t_done, line = await rig.wait_for_line("-> DONE", 30.0)
        assert "end of mission" in line
        hold = await rig.wait_for(
            lambda m: (
                m.get_type() == "COMMAND_LONG"
                and m.command == mavlink2.MAV_CMD_DO_SET_MODE
                and int(m.param2) == mavlink2.ROVER_MODE_HOLD
            ),
            3.0,
            t_done - 0.05,
            "DO_SET_MODE HOLD",
        )
        hb = await rig.wait_for(
            lambda m: is_heartbeat(m) and m.custom_mode == mavlink2.ROVER_MODE_HOLD,
            3.0,
            hold.t,
            "HOLD heartbeat",
            sent=True,
        )
        # no more steering after the end; DONE stays DONE when the mode changes
        await rig.wait_for(is_heartbeat, 3.0, hb.t + 0.5, "heartbeat")
        assert not [
            s for s in vehicle.seen("RC_CHANNELS_OVERRIDE", after=hb.t) if is_steering(s.msg)
        ]
        assert "DONE -> " not in rig.log()
        assert rig.daemon.state.value == "DONE"

    # the boat runs the 40 m line at the mission's 4 m/s (the fake vehicle moves kinematically)
    run_fake(mission, scenario, vehicle_speed_m_s=4.0, auto_engage=True)


def test_a_non_finite_law_output_sends_neutral_and_fails_safe_with_the_reason() -> None:
    """Fault injection around the real controller: for 0.1 s its output carries a NaN tau_r.
    Not one NaN set-point is sent: the same tick sends neutral and enters FAILSAFE naming the
    field; s and z keep their last good values; after FAULT_HOLD_S it steers again."""
    from usv_companion.daemon.service import FAULT_HOLD_S

    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 1.0)
        ctl = rig.daemon.controller
        assert ctl is not None
        real_step = ctl.step
        t_bad = rig.clock.now()
        s_good = ctl.s

        def poisoned(state, dt):  # type: ignore[no-untyped-def]
            out = real_step(state, dt)
            if rig.clock.now() < t_bad + 0.1:
                return out._replace(law=out.law._replace(tau_r=float("nan")))
            return out

        ctl.step = poisoned  # type: ignore[method-assign]
        mark = rig.line_count()
        reason = "-> FAILSAFE: non-finite tau_r from the law"
        t_fs, _ = await rig.wait_for_line(reason, 1.0, start=mark)
        assert t_fs - t_bad <= 0.02 + 1e-9  # the first poisoned tick
        neutral = await rig.wait_for(
            lambda m: is_override(m) and is_neutral(m), 0.1, t_bad, "neutral set-point"
        )
        assert neutral.t == pytest.approx(t_fs, abs=1e-9)
        assert ctl.s is not None and math.isfinite(ctl.s) and ctl.s >= s_good
        for seen in rig.vehicle.seen("RC_CHANNELS_OVERRIDE", after=t_bad):
            assert all(0 <= getattr(seen.msg, f"chan{i}_raw") <= 2200 for i in (1, 3))
        t_back, _ = await rig.wait_for_line("-> ENGAGED", FAULT_HOLD_S + 0.5, start=mark)
        assert t_back - t_fs >= FAULT_HOLD_S - 1e-9
        await rig.wait_for(is_steering, 1.0, t_back, "steering set-point")
        assert rig.daemon.stats.faults == {"non-finite tau_r from the law": 1}

    run_fake(CASE2, scenario, auto_engage=True, telemetry_timeout=0.3)


@pytest.mark.parametrize(
    ("lost", "named"),
    [
        ({"ATTITUDE"}, "ATTITUDE"),
        ({"GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"}, "GLOBAL_POSITION_INT"),
    ],
)
def test_losing_one_stream_sends_neutral_within_the_timeout_naming_it(
    lost: set[str], named: str
) -> None:
    """Every input the law uses has its own age: losing only attitude, or only position, is a
    telemetry timeout (it used to be dead-reckoned without limit: 399 steering set-points in
    8 s and a spinning boat). Steering resumes within 1 s of the stream coming back."""

    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 1.0)
        vehicle = rig.vehicle
        mark = rig.line_count()
        t_cut = rig.clock.now()
        last = max(s.t for s in vehicle.sent if s.msg.get_type() in lost)
        vehicle.drop_types = set(lost)
        t_fs, line = await rig.wait_for_line("-> FAILSAFE: telemetry timeout", 1.0, start=mark)
        assert named in line
        assert t_fs - last <= 0.3 + 1e-9
        neutral = await rig.wait_for(
            lambda m: is_override(m) and is_neutral(m), 0.5, t_cut, "neutral set-point"
        )
        assert neutral.t - last <= 0.3 + 1e-9
        await rig.run_until(t_cut + 3.0)
        # nothing but neutral while the stream is gone
        sent = vehicle.seen("RC_CHANNELS_OVERRIDE", after=t_fs)
        assert [s for s in sent if is_steering(s.msg)] == []
        t_back = rig.clock.now()
        vehicle.drop_types = set()
        t_eng, _ = await rig.wait_for_line("-> ENGAGED: telemetry back", 1.0, start=mark)
        assert t_eng - t_back <= 1.0
        await rig.wait_for(is_steering, 1.0, t_back, "steering set-point")

    run_fake(CASE2, scenario, auto_engage=True, telemetry_timeout=0.3)


def test_after_a_vehicle_reboot_nothing_steers_on_the_old_heartbeat() -> None:
    """The rebooted vehicle streams again at once but is disarmed in HOLD, and its next
    heartbeat is up to a second away: the daemon forgets mode and arming when it sees the new
    time base, so no steering set-point goes to the new vehicle (68 went before)."""

    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 1.3)  # between two heartbeats
        mark = rig.line_count()
        t_reboot = rig.clock.now()
        rig.vehicle.reboot(keep_streams=True)
        t_seen, _ = await rig.wait_for_line("vehicle rebooted", 0.5, start=mark)
        await rig.run_until(t_reboot + 2.5)
        steering = [
            s
            for s in rig.vehicle.seen("RC_CHANNELS_OVERRIDE", after=t_seen + 0.02)
            if is_steering(s.msg)
        ]
        assert steering == []
        assert rig.daemon.state.value in ("READY", "WAITING_LINK")
        assert t_seen - t_reboot <= 0.25
        assert rig.vehicle.seen("STATUSTEXT", after=t_reboot)

    run_fake(CASE2, scenario, auto_engage=True, telemetry_timeout=0.3)
