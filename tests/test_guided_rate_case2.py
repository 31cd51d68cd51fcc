"""Issue 14 item 4: guided-rate on Case 2 converges.

Two causes, both fixed: the SITL's turn-rate P gain derived from CyberShip II's tiny m33 was too
weak against the hull's Munk moment (the boat spun at ~2.8 rad/s whatever r_d was), and Rover
caps a SET_POSITION_TARGET speed at WP_SPEED (2 m/s by default), so the daemon raises it.

The closed loop below is the daemon's guided-rate tick (Controller, guided_rate_reference,
clamp_rate) driving the SITL's Autopilot and World, stepped in process at 50 Hz.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sitl import environment as env
from sitl.autopilot import GUIDED, Autopilot, NavInput, ParamStore, default_params
from sitl.plant import Plant
from tests.support.companion import companion_rig
from tests.support.fake_rig import FakeRig, run_fake
from usv_companion.controller import Controller
from usv_companion.guidance.guided_rate import (
    clamp_rate,
    guided_heading_gain,
    guided_rate_reference,
)
from usv_companion.mission.loader import load_mission
from usv_companion.records import VesselState
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER

CASE2 = Path(__file__).resolve().parents[1] / "missions" / "paper-case2-line.yaml"
SETTLE_S = 20.0  # after this, |y_e| must stay within Y_E_BOUND_M
Y_E_BOUND_M = 0.5
DT = 0.02  # the daemon's 50 Hz


def _closed_loop(wp_speed: float, duration_s: float = 60.0) -> list[tuple[float, float, float]]:
    """(t, y_e, u) of Case 2 in guided-rate, the vehicle's WP_SPEED set to ``wp_speed``."""
    m = load_mission(CASE2)
    vessel = CYBERSHIP2_PAPER
    params = ParamStore()
    for spec in default_params(vessel):
        params.add(spec)
    params.set("WP_SPEED", wp_speed)
    ap = Autopilot(vessel, params)
    assert ap.arm(0.0) and ap.set_mode(GUIDED, 0.0)
    plant = Plant(vessel, dt=0.01, current_ned=(0.0, 0.0), disturbance=env.combine())
    s0 = m.initial
    assert s0 is not None
    world = env.World(vessel, plant, (s0.x, s0.y, s0.psi, s0.u, s0.v, s0.r))
    ctl = Controller(vessel, m.path, m.guidance, m.gains, m.speeds.at, m.s0)
    k_g = guided_heading_gain(m.gains.k2, m.gains.k3)
    out: list[tuple[float, float, float]] = []
    for k in range(int(duration_s / DT)):
        t = k * DT
        vs = VesselState(*world.state)
        step = ctl.step(vs, DT)
        r_d = clamp_rate(guided_rate_reference(step.law, m.path.eval(step.s), k_g, vs, vessel), 1.0)
        # the cap of sitl/server/commands.py on_position_target (Rover's WP_SPEED clamp)
        ap.guided_turn_rate_and_speed(r_d, min(m.speeds.at(step.s), params["WP_SPEED"]), t)
        me = world.measure()
        mo = ap.update(t, DT, NavInput(me.north, me.east, me.psi, me.r, me.forward_speed))
        world.step(mo.servo1, mo.servo3, True, DT)
        out.append((t, float(step.law.y_e), vs.u))
    return out


def test_case2_guided_rate_converges_at_the_asked_speed() -> None:
    """WP_SPEED raised to the mission's 5 m/s (what the daemon does): |y_e| < 0.5 m after 20 s
    and u within 0.2 m/s of 5 (before: y_e 6.8 m at the end, circling near the start)."""
    run = _closed_loop(5.0)
    late = [(y, u) for t, y, u in run if t >= SETTLE_S]
    assert max(abs(y) for y, _ in late) < Y_E_BOUND_M
    assert min(u for _, u in late) > 4.8


def test_case2_guided_rate_converges_when_wp_speed_stays_low() -> None:
    """A vehicle that refuses the new WP_SPEED still converges, at its 2 m/s cap."""
    run = _closed_loop(2.0)
    late = [(y, u) for t, y, u in run if t >= SETTLE_S]
    assert max(abs(y) for y, _ in late) < Y_E_BOUND_M
    assert max(u for _, u in late) < 2.1


def test_turn_rate_gain_has_ardupilots_default_as_floor() -> None:
    """CyberShip II's pole-placement P (0.028) is raised to AR_ATTCONTROL_STEER_RATE_P = 0.2;
    the Otter's own (1.75) is kept."""
    cs2 = {p.name: p.default for p in default_params(CYBERSHIP2_PAPER)}
    otter = {p.name: p.default for p in default_params(OTTER)}
    assert cs2["ATC_STR_RAT_P"] == pytest.approx(0.2)
    assert cs2["ATC_STR_RAT_I"] == pytest.approx(0.2)
    assert otter["ATC_STR_RAT_P"] == pytest.approx(OTTER.m33 * 4.0 / OTTER.full_scale_tau_r)
    assert math.isfinite(otter["ATC_STR_RAT_FF"])


def test_daemon_raises_wp_speed_in_guided_rate() -> None:
    """The session sees WP_SPEED 2 m/s below the mission's 5 m/s and sets it (PARAM_SET)."""

    async def scenario(rig: FakeRig) -> None:
        rig.vehicle.params["WP_SPEED"] = 2.0
        await rig.wait_for_line("WP_SPEED was 2.00 m/s", 20.0)
        assert rig.vehicle.params["WP_SPEED"] == pytest.approx(5.0)
        sets = rig.vehicle.seen("PARAM_SET")
        assert sets and all(str(s.msg.param_id).rstrip("\x00") == "WP_SPEED" for s in sets)

    run_fake(CASE2, scenario, output="guided-rate")


def test_daemon_leaves_wp_speed_alone_in_manual_rc() -> None:
    async def scenario(rig: FakeRig) -> None:
        rig.vehicle.params["WP_SPEED"] = 2.0
        await rig.wait_for_line("stream ", 20.0)
        await rig.run_until(rig.clock.now() + 3.0)
        assert rig.vehicle.seen("PARAM_SET") == []
        assert rig.vehicle.params["WP_SPEED"] == 2.0

    run_fake(CASE2, scenario, output="manual-rc")


@pytest.mark.loopback
@pytest.mark.slow
def test_daemon_in_guided_rate_converges_on_case2_against_usv_sitl() -> None:
    """The real thing: usv-companion run --output guided-rate against usv-sitl on 127.0.0.1.

    From the SITL's own telemetry (the relay's copy): |y_e| < 0.5 m from 20 s after the first
    set-point, the ground speed near the asked 5 m/s (WP_SPEED raised by the daemon), and the
    boat far along the line instead of circling near its start.
    """
    with companion_rig(CASE2, "--auto-engage", "--output", "guided-rate") as rig:
        t0 = rig.wait_engaged()
        rig.wait_until(t0 + SETTLE_S + 5.0)
        rig.daemon.wait_for_line("WP_SPEED was 2.00 m/s", timeout=5.0)
        truth = rig.truth(after=t0)
        gpi = rig.relay.messages("from_vehicle", "GLOBAL_POSITION_INT", after=t0 + SETTLE_S)
        assert rig.daemon.terminate() == 0
    late = truth.t - t0 >= SETTLE_S
    assert late.sum() > 50
    assert float(np.abs(truth.y_e[late]).max()) < Y_E_BOUND_M
    speeds = [math.hypot(s.msg.vx, s.msg.vy) / 100.0 for s in gpi]
    assert min(speeds) > 4.5
    assert math.hypot(truth.x[-1], truth.y[-1]) > 100.0  # went down the line
