"""Start-up with the vehicle on fake time: request retries, auto-engage, a vehicle reboot, and
the rates report (in process, against :class:`tests.support.fake_vehicle.FakeVehicle`)."""

from __future__ import annotations

import itertools

import pytest

from tests.support.companion import CASE2
from tests.support.fake_rig import FakeRig, run_fake
from usv_companion.daemon import REQUEST_TIMEOUT_S
from usv_companion.mavlink.link import mavlink2


def commands(rig: FakeRig, command: int, after: float = -1.0) -> list[float]:
    return [s.t for s in rig.vehicle.seen("COMMAND_LONG", after) if s.msg.command == command]


def test_an_unanswered_arm_command_is_retried_every_half_second_until_acknowledged() -> None:
    arm = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM

    async def scenario(rig: FakeRig) -> None:
        rig.vehicle.ignore_commands[arm] = 3  # the first three never get an answer
        await rig.wait_engaged()
        times = commands(rig, arm)
        assert len(times) == 4
        gaps = [b - a for a, b in itertools.pairwise(times)]
        assert gaps == pytest.approx([REQUEST_TIMEOUT_S] * 3, abs=1e-9)
        # the retries carry the attempt number in `confirmation`
        sent = [s.msg for s in rig.vehicle.seen("COMMAND_LONG") if s.msg.command == arm]
        assert [m.confirmation for m in sent] == [0, 1, 2, 3]
        assert rig.vehicle.armed

    run_fake(CASE2, scenario, auto_engage=True)


def test_auto_engage_gives_up_after_its_attempts_when_arming_is_never_answered() -> None:
    arm = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM

    async def scenario(rig: FakeRig) -> None:
        rig.vehicle.ignore_commands[arm] = 10_000
        _, line = await rig.wait_for_line("auto-engage: gave up", 60.0)
        assert "after 8 attempts" in line
        # 8 attempts of 4 tries each, then nothing more
        assert len(commands(rig, arm)) == 8 * 4
        await rig.run_until(rig.clock.now() + 5.0)
        assert len(commands(rig, arm)) == 8 * 4
        assert rig.daemon.state.value == "READY"
        assert rig.vehicle.seen("RC_CHANNELS_OVERRIDE") == []

    run_fake(CASE2, scenario, auto_engage=True)


def test_after_a_vehicle_reboot_the_streams_are_requested_again_and_telemetry_is_taken() -> None:
    interval = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL

    async def scenario(rig: FakeRig) -> None:
        vehicle = rig.vehicle
        await rig.wait_engaged()
        # long enough that its boot clock going back to zero is a reboot, not a reordering
        await rig.run_until(rig.clock.now() + 8.0)
        first = len(commands(rig, interval))
        assert first == 3
        # the autopilot restarts: silent for longer than the link timeout, then back with
        # time_boot_ms from zero, disarmed, and no streams
        mark = rig.line_count()
        vehicle.cut = True
        await rig.wait_for_line("-> WAITING_LINK", 3.0, start=mark)
        vehicle.reboot()
        t_back = rig.clock.now()
        vehicle.cut = False
        await rig.wait_for_line("-> READY: vehicle heard", 3.0, start=mark)
        await rig.wait_for_line("vehicle back: requesting its streams again", 3.0, start=mark)
        await rig.within(3.0, lambda: len(commands(rig, interval, t_back)) == 3, "stream requests")
        # telemetry stamped from the new boot is accepted: the state is fresh again
        await rig.within(
            3.0,
            lambda: (age := rig.daemon.telemetry.age(rig.clock.now())) is not None and age < 0.05,
            f"fresh telemetry after the reboot ({rig.daemon.telemetry.rejected})",
        )
        assert rig.daemon.telemetry.reboots == 1
        # disarmed by the reboot: no steering, and no re-arming (auto-engage engages once)
        assert rig.daemon.state.value == "READY"
        assert not vehicle.armed
        t_ready = rig.clock.now()
        await rig.run_until(t_ready + 2.0)
        assert rig.vehicle.seen("RC_CHANNELS_OVERRIDE", after=t_ready + 0.05) == []

    run_fake(CASE2, scenario, auto_engage=True, telemetry_timeout=0.3, link_timeout=1.5)


def test_the_rates_report_counts_what_arrived_in_its_window() -> None:
    async def scenario(rig: FakeRig) -> None:
        await rig.wait_for_line("telemetry rates received", 10.0)
        rates = rig.daemon.report()["telemetry_rates_hz"]
        assert rates == pytest.approx(
            {"ATTITUDE": 50.0, "GLOBAL_POSITION_INT": 50.0, "LOCAL_POSITION_NED": 50.0}, abs=0.6
        )
        assert rig.daemon.report()["streams_granted"] == {
            "ATTITUDE": "50 Hz",
            "GLOBAL_POSITION_INT": "50 Hz",
            "LOCAL_POSITION_NED": "50 Hz",
        }

    run_fake(CASE2, scenario)
