"""Rudder propulsion (issue 12, item 2): the allocation of tau_r through (R1), nil at rest and
reversed astern; the profile schema; the ArduPilot motorboat profile against SIM_Sailboat's
turning circle; the mission's speeds against the boat's profile (item 4)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from usv_companion import allocation
from usv_companion.controller import saturate
from usv_companion.errors import VesselError
from usv_companion.mavlink.setpoints import SetpointEncoder
from usv_companion.vessel import (
    ARDUPILOT_MOTORBOAT,
    CYBERSHIP2_PAPER,
    OTTER,
    RUDDER_U_FLOOR_M_S,
    mission_fit,
    top_speed_m_s,
    vessel_from_mapping,
)
from usv_companion.vessel_io import load_vessel

# (R1) with the u|u| of a real rudder: the ArduPilot motorboat's hull with the rudder it had
# before its profile took the SIM's linear turn rate (rudder_speed_exponent = 1)
BOAT = dataclasses.replace(
    ARDUPILOT_MOTORBOAT,
    name="u2-rudder",
    rudder_speed_exponent=2.0,
    rudder_moment_coeff=222.22,
    full_scale_tau_r=222.22 * 25.0,
)
C = BOAT.rudder_moment_coeff


def test_rudder_steering_inverts_the_moment_at_speed():
    n = allocation.normalise(BOAT, 12.5, 0.3 * C * 25.0, u=5.0)
    assert n.steering == pytest.approx(0.3)
    assert n.throttle == pytest.approx(0.25)
    back = allocation.denormalise(BOAT, n.throttle, n.steering, u=5.0)
    assert back.tau_r == pytest.approx(0.3 * C * 25.0)
    assert back.tau_u == pytest.approx(12.5)


def test_the_rudder_has_no_moment_at_rest_and_reverses_astern():
    assert allocation.denormalise(BOAT, 0.0, 1.0, u=0.0).tau_r == 0.0
    ahead = allocation.denormalise(BOAT, 0.1, 0.5, u=2.0).tau_r
    astern = allocation.denormalise(BOAT, -0.1, 0.5, u=-2.0).tau_r
    assert ahead > 0 and astern == pytest.approx(-ahead)
    # the allocation asks the opposite steer astern for the same moment
    assert allocation.normalise(BOAT, -1.0, 0.1, u=-2.0).steering == pytest.approx(
        -allocation.normalise(BOAT, 1.0, 0.1, u=2.0).steering
    )


def test_near_rest_the_division_has_a_floor_and_the_law_asks_only_what_the_rudder_gives():
    # moments in units of c (the profile's yaw scale is free: 0.045 c and 22.5 c were 0.01 and
    # 5 N m with c = 0.2222 before the yaw axis was rescaled)
    small, large = 0.045 * C, 22.5 * C
    # at rest: divided by c floor^2, never by 0
    n = allocation.normalise(BOAT, 0.0, small, u=0.0)
    assert math.isfinite(n.steering)
    assert n.steering == pytest.approx(small / (C * RUDDER_U_FLOOR_M_S**2))
    # the law's moment is cut to c u^2 first: at rest nothing, so the rudder stays centred
    _, tau_r = saturate(BOAT, 0.0, large, u=0.0)
    assert tau_r == 0.0
    u = 0.2
    _, tau_r = saturate(BOAT, 0.0, large, u=u)
    assert tau_r == pytest.approx(C * u * u)
    steer = allocation.normalise(BOAT, 0.0, tau_r, u=u).steering
    assert steer == pytest.approx((u / RUDDER_U_FLOOR_M_S) ** 2)  # partial, growing smoothly


def test_the_set_point_encoder_uses_the_speed_for_the_rudder():
    enc = SetpointEncoder("manual-rc", BOAT, 1, 1)
    tau_r = 0.4 * C  # N m: steer 0.4 at 1 m/s, 0.025 at 4 m/s
    slow = enc.command(10.0, tau_r, 5.0, 0.0, 0, u=1.0)
    fast = enc.command(10.0, tau_r, 5.0, 0.0, 0, u=4.0)
    assert slow.msg.chan1_raw - 1500 > fast.msg.chan1_raw - 1500 > 0  # less rudder when fast
    assert slow.msg.chan1_raw == 1500 + 200
    # what the vehicle makes of it: 1512 us, read by Rover as 108/4500 of full steer
    assert fast.msg.chan1_raw == 1512
    assert fast.tau_r == pytest.approx(C * 16.0 * 108 / 4500)


def test_the_motorboat_profile_matches_sim_sailboat_at_5_m_s():
    """SIM_Sailboat: r = 2 u sin(35 steer deg) / (1.8 sin 35 deg); surge 50 thr = 0.5 u^2."""
    boat = ARDUPILOT_MOTORBOAT
    c, n = boat.rudder_moment_coeff, boat.rudder_speed_exponent
    u, steer = 5.0, 1.0
    r_sim = 2.0 * u / 1.8
    r_model = c * u**n * steer / boat.d33  # steady state of m33 r_dot = -d33 r + tau_r
    assert r_model == pytest.approx(r_sim, rel=0.04)  # k = 1.15 1/m: between full and small
    assert boat.d11 * u == pytest.approx(0.5 * u * u)  # the drag at the design speed
    assert boat.integral
    # the SIM turns on a fixed circle, so its r grows as u: so does the model's, at any speed
    for u in (1.0, 2.5):
        small = 0.1
        r_sim = 2.0 * u * math.sin(math.radians(35 * small)) / (1.8 * math.sin(math.radians(35)))
        tau_r = allocation.denormalise(boat, 0.0, small, u=u).tau_r
        assert tau_r / boat.d33 == pytest.approx(r_sim, rel=0.03)


def test_profile_schema_for_rudder(tmp_path: Path):
    f = tmp_path / "boat.yaml"
    f.write_text(
        "name: my-rudder-boat\nm11: 100\nm22: 150\nm33: 40\nd11: 50\nd22: 200\nd33: 80\n"
        "propulsion: rudder\nthrust_fwd_max_n: 200\nthrust_rev_max_n: 80\n"
        "rudder_moment_coeff: 12.5\nactuator_lag_s: 0.2\ntau_u_max: 200\ntau_u_min: -80\n"
    )
    v = load_vessel(str(f))
    assert (v.propulsion, v.rudder_moment_coeff, v.actuator_lag_s) == ("rudder", 12.5, 0.2)
    with pytest.raises(VesselError, match="rudder_moment_coeff"):
        vessel_from_mapping({"base": "otter", "propulsion": "rudder"})
    with pytest.raises(VesselError, match="ki_u"):
        vessel_from_mapping({"base": "otter", "ki_u": -1})


def test_a_mission_must_fit_the_boats_profile():
    assert top_speed_m_s(OTTER) == pytest.approx(239.4 / 77.55)
    refusal, warning = mission_fit(OTTER, "cybership2-paper", (5.0,))
    assert refusal is not None and "asks for 5 m/s" in refusal and "'otter' tops out" in refusal
    assert warning is not None and "written for vessel 'cybership2-paper'" in warning
    assert mission_fit(OTTER, "otter", (1.0, 2.0)) == (None, None)
    assert mission_fit(CYBERSHIP2_PAPER, None, (5.0,)) == (None, None)
    refusal, _ = mission_fit(BOAT, None, (9.9,))
    assert refusal is not None
