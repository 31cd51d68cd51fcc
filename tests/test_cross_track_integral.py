"""The vessel profile's cross-track integral (integral LOS on the mission's look-ahead, issue 12):
a constant course bias leaves a steady cross-track offset with the paper's guidance and none
with the integral; the integral is off (the paper's law) on the paper's and the Otter's
profiles; it is reset with the other integrators on engage and takeover; the RC dead zone is
moved out of; the ArduPilot motorboat profile does not turn a reported sway into a yaw bias."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from tests.support.companion import CASE2
from tests.support.fake_rig import FakeRig, run_fake
from usv_companion import allocation
from usv_companion.backstepping import BacksteppingGains
from usv_companion.batch import BatchConfig, InitialStates, simulate_batch
from usv_companion.controller import Controller, VesselState
from usv_companion.guidance import ImprovedLOS, IntegralLOS, with_integral
from usv_companion.mavlink.link import mavlink2
from usv_companion.mavlink.setpoints import SetpointEncoder
from usv_companion.mission.loader import load_mission
from usv_companion.paths import Line
from usv_companion.simulate import default_initial
from usv_companion.vessel import ARDUPILOT_MOTORBOAT, CYBERSHIP2_PAPER, OTTER, VesselModel

BIAS_RAD = 0.02  # course bias of the measurement (rad): heading and velocity turned together
DURATION_S = 80.0
TAIL_S = 20.0
PAPER_ILOS = dataclasses.replace(CYBERSHIP2_PAPER, ilos_kappa=0.5)


def biased(t: float, meas: tuple) -> tuple:
    """The autopilot's estimate turned by BIAS_RAD: heading, and with it the velocity's
    direction (body u, v unchanged), so the course it reports is off by the bias."""
    x, y, psi, u, v, r = meas
    return (x, y, psi + BIAS_RAD, u, v, r)


def steady_y_e(law: VesselModel, sensor=biased) -> float:
    """Mean true cross-track error over the last TAIL_S of Case 2 (m)."""
    m = load_mission(CASE2)
    res = simulate_batch(
        m.path,
        m.speeds,
        law,
        m.guidance,
        m.gains,
        InitialStates.single(default_initial(m), m.s0),
        BatchConfig(duration=DURATION_S, log_columns=("y_e",)),
        sensor=sensor,
        plant_vessel=CYBERSHIP2_PAPER,
    )
    tail = res.t > DURATION_S - TAIL_S
    return float(np.mean(res["y_e"][tail, 0]))


def test_a_course_bias_leaves_an_offset_without_the_integral_and_none_with_it():
    off = steady_y_e(CYBERSHIP2_PAPER)
    on = steady_y_e(PAPER_ILOS)
    # the paper's guidance settles on the biased course: at least y_e = -Delta(0) tan(bias)
    # (0.063 m) from Theta2 = 0, and more from the rate y_e_dot = U sin(bias) the law infers
    # (it enters phi_los_dot, so Theta3, and Theta2 = -(k3/k2) Theta3): measured -0.163 m
    delta0 = math.sqrt(10.0)
    assert off < -delta0 * math.tan(BIAS_RAD)
    assert abs(on) < 1e-3
    # and without a bias the integral changes nothing at steady state
    assert abs(steady_y_e(PAPER_ILOS, sensor=None)) < 1e-4


def test_the_integral_is_off_on_the_papers_and_the_otters_profiles():
    law = ImprovedLOS()
    for vessel in (CYBERSHIP2_PAPER, OTTER):
        assert vessel.ilos_kappa == 0.0
        assert with_integral(law, vessel.ilos_kappa, vessel.ilos_gate_m) is law
    wrapped = with_integral(law, 0.5, 5.0)
    assert isinstance(wrapped, IntegralLOS) and wrapped.base is law
    assert (wrapped.reference, wrapped.kappa, wrapped.gate_m) == ("course", 0.5, 5.0)
    assert wrapped.name == "improved-los+ilos"
    # a law with its own integral is left alone
    assert with_integral(wrapped, 0.5, 5.0) is wrapped


def test_the_controller_carries_the_profiles_integral_and_resets_it_with_the_others():
    vessel = dataclasses.replace(ARDUPILOT_MOTORBOAT, ilos_kappa=0.5)
    ctl = Controller(
        vessel, Line((0.0, 0.0), (100.0, 0.0)), ImprovedLOS(), BacksteppingGains(), 2.0
    )
    assert ctl.guidance.name == "improved-los+ilos"
    assert len(ctl.z) == 3  # y_int, then z_u, z_r
    state = VesselState(0.0, 2.0, 0.0, 2.0, 0.0, 0.0)  # 2 m to starboard of the line
    for _ in range(50):
        ctl.step(state, 0.02)
    assert ctl.z[0] > 0.05  # the cross-track integral moved
    ctl.reset_integrators()
    assert ctl.z == (0.0, 0.0, 0.0)


def _mission(tmp_path: Path) -> Path:
    out = tmp_path / "line.yaml"
    out.write_text(CASE2.read_text(encoding="utf-8").replace("speed: 5.0", "speed: 1.0"))
    return out


@pytest.mark.loopback
def test_the_cross_track_integral_is_reset_on_takeover(tmp_path: Path):
    """The fake vehicle sits still 14 m off the line, so the integral grows (slowly, gated)
    while engaged; the operator's HOLD zeroes it, and it is not stepped until the next
    engagement."""
    vessel = tmp_path / "paper-ilos.yaml"
    vessel.write_text("base: cybership2-paper\nname: paper-ilos\nilos_kappa: 0.5\n")

    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 3.0)
        ctl = rig.daemon.controller
        assert ctl is not None and ctl.guidance.name == "improved-los+ilos"
        assert ctl.z[0] > 1e-3  # 0 until stepped; slow here, 14 m outside the 1 m gate
        mark = rig.line_count()
        rig.vehicle.set_mode(mavlink2.ROVER_MODE_HOLD)
        await rig.wait_for_line("-> READY", 3.0, start=mark)
        assert ctl.z == (0.0,)
        await rig.run_until(rig.clock.now() + 1.0)
        assert ctl.z == (0.0,)

    run_fake(_mission(tmp_path), scenario, auto_engage=True, vessel=str(vessel))


# --- the RC dead zone (allocation, A2') --------------------------------------------------------


@pytest.mark.parametrize("value", [0.004, 0.02, 0.05, 0.2, -0.01, -0.3, 1.0])
def test_commands_are_moved_out_of_the_rc_dead_zone(value: float):
    dz = 30
    pwm = allocation.normalised_to_pwm(value, dz)
    read = allocation.rover_control_in(pwm, allocation.ROVER_STEERING_HIGH_IN, dead_zone=dz)
    # what Rover reads back is the value, to one microsecond of (500 - dz)
    assert read / allocation.ROVER_STEERING_HIGH_IN == pytest.approx(value, abs=1.0 / (500 - dz))
    # without the compensation anything below dz / 500 = 6 % is lost
    plain = allocation.rover_control_in(
        allocation.normalised_to_pwm(value), allocation.ROVER_STEERING_HIGH_IN, dead_zone=dz
    )
    if abs(value) < dz / 500:
        assert plain == 0
    assert allocation.normalised_to_pwm(0.0, dz) == 1500


def test_the_encoder_reports_what_rover_makes_of_the_compensated_channels():
    enc = SetpointEncoder("manual-rc", ARDUPILOT_MOTORBOAT, 1, 1)
    c, n = ARDUPILOT_MOTORBOAT.rudder_moment_coeff, ARDUPILOT_MOTORBOAT.rudder_speed_exponent
    tau_r = 0.03 * c * 5.0**n  # 3 % steer at 5 m/s
    enc.dead_zones = (30, 30)
    sp = enc.command(12.5, tau_r, 5.0, 0.0, 0, u=5.0)
    assert sp.msg.chan1_raw == 1530 + round(0.03 * 470)
    assert sp.tau_r == pytest.approx(tau_r, rel=0.05)
    assert sp.tau_u == pytest.approx(12.5, rel=0.05)
    enc.dead_zones = (0, 0)
    assert enc.command(12.5, tau_r, 5.0, 0.0, 0, u=5.0).msg.chan1_raw == 1515


# --- the ArduPilot motorboat profile -----------------------------------------------------------


def test_the_motorboat_profile_turns_a_reported_sway_into_no_yaw_bias():
    """SIM_Sailboat has no sideslip, but ArduPilot reports v ~ -0.05 m/s on a straight line
    (its velocity and heading estimates disagree by ~0.01 rad). The profile's sway model must
    not turn that into a drift-angle rate or a Munk moment the law acts on (the previous
    profile, m22 = 2, d22 = 100, d33 = 1, predicted beta_dot = 0.5 rad/s and a yaw-rate bias of
    0.25 rad/s from it, and left y_e 2 m off in guided-rate)."""
    b = ARDUPILOT_MOTORBOAT
    u, v, r = 5.0, -0.05, 0.0
    _, v_dot, _ = b.accelerations(u, v, r, 0.0, 0.0)
    assert abs(v_dot / u) < 0.01  # beta_dot the model predicts (rad/s)
    munk_rate = abs((b.m11 - b.m22) * u * v) / b.d33  # steady yaw-rate bias (rad/s)
    assert munk_rate < 0.005
    assert b.ilos_kappa > 0.0 and b.integral


@pytest.mark.parametrize(
    ("mission", "paper_settle_s"),
    [("missions/paper-case1-circle.yaml", 11.42), (str(CASE2), 4.18)],
)
def test_with_the_integral_the_papers_cases_settle_within_0_3_s(mission: str, paper_settle_s):
    """What the cross-track integral costs on the paper's cases (docs/control.md): the 0.1 m
    settle time of ``simulate`` (exact model, zoh 50 Hz) moves by less than 0.3 s with
    kappa = 0.5 and the default 1 m gate (measured 11.16 s and 3.92 s)."""
    from usv_companion.simulate import SimConfig, simulate

    m = load_mission(mission)
    res = simulate(m, PAPER_ILOS, config=SimConfig(duration=40.0))
    settle = res.metrics()["y_e_settle_s"]
    assert settle is not None and abs(settle - paper_settle_s) <= 0.3


def test_the_rudder_speed_exponent_is_checked_and_shapes_the_moment():
    from usv_companion.errors import VesselError
    from usv_companion.vessel import vessel_from_mapping

    with pytest.raises(VesselError, match="rudder_speed_exponent"):
        vessel_from_mapping({"base": "ardupilot-motorboat", "rudder_speed_exponent": 3})
    b = ARDUPILOT_MOTORBOAT
    assert b.rudder_speed_exponent == 1.0
    # linear in u above the floor, nil at rest, reversed astern
    m1 = allocation.denormalise(b, 0.0, 0.5, u=1.0).tau_r
    assert allocation.denormalise(b, 0.0, 0.5, u=4.0).tau_r == pytest.approx(4.0 * m1)
    assert allocation.denormalise(b, 0.0, 0.5, u=0.0).tau_r == 0.0
    assert allocation.denormalise(b, 0.0, 0.5, u=-1.0).tau_r == pytest.approx(-m1)
    # the law's moment is cut to c |u|^n: what the rudder gives at this speed
    from usv_companion.controller import saturate

    _, tau_r = saturate(b, 0.0, 1e9, u=2.0)
    assert tau_r == pytest.approx(b.rudder_moment_coeff * 2.0)


@pytest.mark.loopback
def test_the_current_observer_stays_off_on_a_profile_with_integral_action(tmp_path: Path):
    """issue 12: on ArduPilot's motorboat the observer reported 3.0 m/s for a 0.4 m/s tide (it
    learns model mismatch as a current). A profile with integral action says its model is not
    exact: the observer stays off, and the log says why."""

    async def scenario(rig: FakeRig) -> None:
        await rig.wait_engaged()
        assert rig.daemon.observer is None
        assert "current observer stays off: profile 'ardupilot-motorboat'" in rig.log()

    run_fake(
        _mission(tmp_path),
        scenario,
        auto_engage=True,
        vessel="ardupilot-motorboat",
        current_observer=True,
    )

    async def exact(rig: FakeRig) -> None:  # the paper's profile (no integrals) keeps it
        await rig.wait_engaged()
        assert rig.daemon.observer is not None
        assert "current observer stays off" not in rig.log()

    run_fake(_mission(tmp_path), exact, auto_engage=True, current_observer=True)


def test_the_skid_profile_fits_the_skid_frame_and_sim_sailboats_turn_at_its_design_speed():
    """motorboat-skid (rover-skid.parm: SERVO1/3 = 73/74) with ArduPilot's skid mixer: the SIM
    turns at r = 2 u sin(35 s deg) / (1.8 sin 35 deg) with s = left - right = 2 steer."""
    from usv_companion.vessel import ARDUPILOT_MOTORBOAT_SKID as skid

    assert skid.propulsion == "skid" and skid.ilos_kappa > 0.0 and skid.integral
    u0, steer = 1.5, 0.1  # the design speed (m/s), a small steer
    tau = allocation.denormalise(skid, 0.25, steer)  # unsaturated mix
    r_model = tau.tau_r / skid.d33
    s = 2.0 * steer
    r_sim = 2.0 * u0 * math.sin(math.radians(35 * s)) / (1.8 * math.sin(math.radians(35)))
    assert r_model == pytest.approx(r_sim, rel=0.03)
    assert tau.tau_u == pytest.approx(0.25 * 50.0)  # SIM: 50 (left + right) / 2
    assert abs((skid.m11 - skid.m22) * 5.0 * 0.05) / skid.d33 < 0.005  # Munk of v = -0.05
