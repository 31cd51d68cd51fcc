"""The daemon on fake time (tests/support/fake_rig.py): the start-up check of the profile's
propulsion against the vehicle's SERVOn_FUNCTION (issue 12, item 2), and the integral action
reset on takeover (item 3)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.companion import CASE2
from tests.support.fake_rig import FakeRig, run_fake
from usv_companion.daemon.session import (
    describe_servo_functions,
    propulsion_from_servo_functions,
)
from usv_companion.mavlink.link import mavlink2

RUDDER_OUTPUTS = {"SERVO1_FUNCTION": 26.0, "SERVO3_FUNCTION": 70.0}  # steering, throttle
SKID_OUTPUTS = {"SERVO1_FUNCTION": 73.0, "SERVO3_FUNCTION": 74.0}  # throttle left, right


def _mission(tmp_path: Path, vessel: str, speed: float = 1.0) -> Path:
    text = CASE2.read_text(encoding="utf-8")
    text = text.replace("vessel: cybership2-paper", f"vessel: {vessel}")
    text = text.replace("speed: 5.0", f"speed: {speed}")
    out = tmp_path / "line.yaml"
    out.write_text(text, encoding="utf-8")
    return out


def test_servo_functions_tell_the_propulsion_apart():
    assert propulsion_from_servo_functions({1: 26, 3: 70}) == "rudder"
    assert propulsion_from_servo_functions({1: 73, 3: 74, 2: 0}) == "skid"
    assert propulsion_from_servo_functions({1: 73, 3: 70}) is None  # half of each
    assert propulsion_from_servo_functions({1: 26, 3: 70, 5: 73, 6: 74}) is None  # both
    assert propulsion_from_servo_functions({}) is None
    assert describe_servo_functions({1: 73, 2: 0, 3: 74}) == (
        "SERVO1=73 (ThrottleLeft), SERVO3=74 (ThrottleRight)"
    )


@pytest.mark.loopback
def test_a_skid_profile_on_a_rudder_boat_is_refused_saying_what_each_has(tmp_path: Path):
    async def scenario(rig: FakeRig) -> None:
        rig.vehicle.params.update(RUDDER_OUTPUTS)  # before the daemon's first await
        _, line = await rig.wait_for_line("refusing to engage", 20.0)
        assert "SERVO1=26 (GroundSteering), SERVO3=70 (Throttle): a rudder boat" in line
        assert "profile 'otter' says propulsion skid (SERVOn_FUNCTION 73 + 74)" in line
        text = await rig.wait_for(
            lambda m: m.get_type() == "STATUSTEXT" and "refuses" in m.text,
            5.0,
            -1.0,
            "STATUSTEXT",
        )
        assert "vehicle rudder, profile skid" in text.msg.text
        await rig.run_until(rig.clock.now() + 10.0)  # longer than auto-engage keeps trying
        assert rig.vehicle.seen("RC_CHANNELS_OVERRIDE") == []
        assert "-> ENGAGED" not in rig.log()

    run_fake(_mission(tmp_path, "otter"), scenario, auto_engage=True)


@pytest.mark.loopback
def test_the_matching_profile_is_accepted_and_engages(tmp_path: Path):
    async def scenario(rig: FakeRig) -> None:
        rig.vehicle.params.update(SKID_OUTPUTS)
        await rig.wait_engaged()
        assert "the vehicle has skid (SERVO1=73 (ThrottleLeft)" in rig.log()
        assert "refusing" not in rig.log()

    run_fake(_mission(tmp_path, "otter"), scenario, auto_engage=True)


@pytest.mark.loopback
def test_the_integral_action_is_reset_on_takeover(tmp_path: Path):
    """The fake vehicle does not move (speed 0), so the surge integral of Theta1 = -u_d runs
    to its clamp while engaged; the operator's HOLD zeroes it at once."""
    vessel = tmp_path / "paper-integral.yaml"
    vessel.write_text("base: cybership2-paper\nname: paper-integral\nki_u: 4\nki_r: 4\n")
    mission = _mission(tmp_path, str(vessel))

    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 3.0)
        ctl = rig.daemon.controller
        assert ctl is not None
        z_u, _ = ctl.z[-2:]
        assert z_u < -0.5  # integrated Theta1 = 0 - u_d while the boat did not move
        mark = rig.line_count()
        rig.vehicle.set_mode(mavlink2.ROVER_MODE_HOLD)
        await rig.wait_for_line("-> READY", 3.0, start=mark)
        assert ctl.z[-2:] == (0.0, 0.0)
        await rig.run_until(rig.clock.now() + 1.0)
        assert ctl.z[-2:] == (0.0, 0.0)  # not stepped while not engaged

    run_fake(mission, scenario, auto_engage=True)
