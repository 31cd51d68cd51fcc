"""``run --mission vehicle``: the daemon follows the mission stored on the autopilot."""

from __future__ import annotations

import pytest

from tests.support.companion import CASE2, initial_arg
from tests.support.daemon_proc import run_daemon
from tests.support.mavrelay import MavRelay
from tests.support.net import LOOPBACK, free_udp_port
from tests.support.sitl_proc import run_sitl
from usv_companion.mission.exchange import LinkOptions, upload_mission
from usv_companion.mission.items import mission_to_items
from usv_companion.mission.loader import load_mission

pytestmark = [pytest.mark.loopback, pytest.mark.slow]


def test_the_daemon_downloads_the_vehicles_mission_and_follows_it() -> None:
    m = load_mission(CASE2)
    plan = mission_to_items(m)
    origin = f"{m.origin[0]},{m.origin[1]}" if m.origin else "0,0"
    gcs_port = free_udp_port()  # the uploader's Link binds it (udpin)
    with (
        MavRelay() as relay,
        run_sitl("--origin", origin, *initial_arg(m), outs=[relay.sitl_port, gcs_port]),
    ):
        upload_mission(
            f"udpin:{LOOPBACK}:{gcs_port}",
            plan.items,
            LinkOptions(heartbeat_timeout_s=10.0, timeout_s=0.5),
        )
        with run_daemon(
            "--connect",
            f"udpout:127.0.0.1:{relay.daemon_port}",
            "--mission",
            "vehicle",
            "--vessel",
            "cybership2-paper",
            "--auto-engage",
        ) as daemon:
            daemon.wait_for_line("-> ENGAGED", 40.0)
            log = daemon.log()
            assert "downloading the vehicle's mission" in log
            assert "vehicle mission: 1 leg, " in log  # "1 legs" was issue 14, item 12
            t_eng = relay.wait_for(
                "to_vehicle", lambda msg: msg.get_type() == "RC_CHANNELS_OVERRIDE", 5.0
            ).t
            steer = relay.wait_for(
                "to_vehicle",
                lambda msg: msg.get_type() == "RC_CHANNELS_OVERRIDE" and msg.chan3_raw > 1600,
                3.0,
                after=t_eng,
            )
            assert steer.msg.chan3_raw > 1600  # accelerating to the mission's speed
            assert daemon.terminate() == 0
