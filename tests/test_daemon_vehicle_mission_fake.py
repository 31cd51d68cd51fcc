"""``run --mission vehicle`` on fake time: the service downloads the autopilot's mission over its
own link (the SITL's mission server inside :class:`tests.support.fake_vehicle.FakeVehicle`),
then engages and follows it; a vehicle that never answers stops the service with the reason."""

from __future__ import annotations

import pytest

from tests.support.companion import CASE2
from tests.support.fake_rig import FakeRig, run_fake
from usv_companion.mission.loader import load_mission


def test_the_service_downloads_the_vehicles_mission_over_its_own_link_then_follows_it() -> None:
    async def scenario(rig: FakeRig) -> None:
        assert rig.daemon.mission is None
        t_dl, line = await rig.wait_for_line("vehicle mission:", 10.0)
        assert "vehicle mission: 1 leg, " in line  # "1 legs" was issue 14, item 12
        assert "downloading the vehicle's mission" in rig.log()
        # the protocol ran on the daemon's link, from the daemon's own system id
        requests = rig.vehicle.seen("MISSION_REQUEST_LIST")
        assert requests and all(s.msg.get_srcSystem() == 255 for s in requests)
        assert rig.vehicle.seen("MISSION_ACK")
        mission = rig.daemon.mission
        assert mission is not None and mission.origin == pytest.approx(load_mission(CASE2).origin)
        assert mission.path.length == pytest.approx(load_mission(CASE2).path.length, rel=1e-3)
        # the mission comes before the GCS sysid check and before READY=1
        t_check, _ = await rig.wait_for_line("MAV_GCS_SYSID is 255", 5.0)
        assert t_check >= t_dl
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 1.0)
        steering = [
            s for s in rig.vehicle.seen("RC_CHANNELS_OVERRIDE", after=t0) if s.msg.chan3_raw > 1600
        ]
        assert steering  # accelerating to the mission's speed

    run_fake(CASE2, scenario, from_vehicle=True, auto_engage=True)


def test_a_vehicle_that_never_answers_the_mission_download_stops_the_service() -> None:
    async def scenario(rig: FakeRig) -> None:
        rig.vehicle.answer_missions = False
        await rig.within(60.0, rig.task.done, "the service to stop")
        assert rig.task.result() == 2  # a named error, as every command exits with one
        assert "ProtocolError" in rig.daemon.stop_reason
        assert "Traceback" not in rig.log()
        assert rig.vehicle.seen("RC_CHANNELS_OVERRIDE") == []
        assert not rig.vehicle.armed

    run_fake(CASE2, scenario, from_vehicle=True, auto_engage=True)
