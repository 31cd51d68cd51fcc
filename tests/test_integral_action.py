"""Integral action on surge and course (issue 12, item 3): a hull whose model is wrong by
+-30 % in every m_ii and d_ii is left with no steady speed or cross-track error, the paper's
law (integrators off) keeps its steady errors, the integrators do not wind up under saturation,
and the paper's cases are unchanged with the paper's profile."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.support.companion import CASE2
from usv_companion.backstepping import BacksteppingGains
from usv_companion.batch import BatchConfig, InitialStates, simulate_batch
from usv_companion.controller import (
    Controller,
    Reference,
    VesselState,
    control_law,
    initial_law_state,
)
from usv_companion.mission.loader import load_mission
from usv_companion.paths import Line
from usv_companion.records import LawSetup
from usv_companion.simulate import default_initial, simulate
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER, VesselModel

CASE1 = "missions/paper-case1-circle.yaml"
DURATION_S = 80.0
TAIL_S = 20.0  # the steady window: the last 20 s


def scaled(v: VesselModel, f: float) -> VesselModel:
    """Every inertia and damping of ``v`` times ``f``: the hull the law does not know."""
    return dataclasses.replace(
        v, m11=v.m11 * f, m22=v.m22 * f, m33=v.m33 * f, d11=v.d11 * f, d22=v.d22 * f, d33=v.d33 * f
    )


def steady_errors(mission_file: str, law: VesselModel, plant: VesselModel) -> tuple[float, float]:
    """(mean speed error, mean cross-track error) over the last TAIL_S of the run (m/s, m)."""
    m = load_mission(mission_file)
    res = simulate_batch(
        m.path,
        m.speeds,
        law,
        m.guidance,
        m.gains,
        InitialStates.single(default_initial(m), m.s0),
        BatchConfig(duration=DURATION_S, end="loop", log_columns=("y_e", "u", "u_d")),
        plant_vessel=plant,
    )
    tail = res.t > DURATION_S - TAIL_S
    du = res["u"][tail, 0] - res["u_d"][tail, 0]
    return float(np.mean(du)), float(np.mean(res["y_e"][tail, 0]))


PAPER_ON = dataclasses.replace(CYBERSHIP2_PAPER, ki_u=4.0, ki_r=4.0)


@pytest.mark.parametrize("factor", [0.7, 1.3])
def test_a_30_percent_model_error_leaves_no_steady_error_with_integral_action(factor: float):
    plant = scaled(CYBERSHIP2_PAPER, factor)
    du_off, ye_off = steady_errors(CASE1, CYBERSHIP2_PAPER, plant)
    du_on, ye_on = steady_errors(CASE1, PAPER_ON, plant)
    # without: the proportional offset tau_u ~ d11 u + m11 k1 (u_d - u) (measured 0.15 m/s)
    # and a cross-track bias on the circle (0.05 m)
    assert abs(du_off) > 0.1
    assert abs(ye_off) > 0.03
    assert abs(du_on) < 1e-4
    assert abs(ye_on) < 1e-4
    # the line: the speed error too (the line needs no steady yaw moment)
    du_off, _ = steady_errors(CASE2, CYBERSHIP2_PAPER, plant)
    du_on, ye_on = steady_errors(CASE2, PAPER_ON, plant)
    assert abs(du_off) > 0.1 and abs(du_on) < 1e-4 and abs(ye_on) < 1e-4


def test_the_paper_cases_are_unchanged_with_the_papers_profile():
    """Integrators off on cybership2-paper: the settle times of `simulate` (11.42 s, 4.18 s)."""
    assert not CYBERSHIP2_PAPER.integral
    for file, settle in ((CASE1, 11.42), (CASE2, 4.18)):
        res = simulate(load_mission(file), CYBERSHIP2_PAPER)
        t, ye = res.columns["t"], res.columns["y_e"]
        outside = np.nonzero(np.abs(ye) >= 0.1)[0]
        assert t[outside[-1] + 1] == pytest.approx(settle, abs=0.3)


def _law(vessel: VesselModel, state: VesselState, z: tuple[float, ...], u_d: float):
    path = Line((0.0, 0.0), (100.0, 0.0))
    from usv_companion.guidance import ImprovedLOS

    guidance = ImprovedLOS()
    setup = LawSetup(vessel, BacksteppingGains(), guidance)
    return control_law(setup, state, path.eval(10.0), Reference(u_d, z=z))


def test_the_surge_integral_stops_while_the_thrust_saturates_the_wrong_way():
    otter = dataclasses.replace(OTTER, ki_u=1.0, ki_r=1.0)
    slow = VesselState(10.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    # far too slow: tau_u saturates at its maximum; integrating Theta1 < 0 would push it
    # further: the rate is 0
    out = _law(otter, slow, (0.0, 0.0), 3.0)
    assert out.tau_u == otter.tau_u_max and out.tau_u_cmd > out.tau_u
    assert out.z_dot[-2] == 0.0
    # too fast while saturated high (a wound-up integral): integrating unwinds it, allowed
    fast = VesselState(10.0, 0.0, 0.0, 3.5, 0.0, 0.0)
    out = _law(otter, fast, (-5.0, 0.0), 3.0)
    assert out.tau_u == otter.tau_u_max
    assert out.z_dot[-2] == pytest.approx(0.5)
    # not saturated: it integrates Theta1
    near = VesselState(10.0, 0.0, 0.0, 0.9, 0.0, 0.0)
    out = _law(otter, near, (0.0, 0.0), 1.0)
    assert out.tau_u == out.tau_u_cmd
    assert out.z_dot[-2] == pytest.approx(-0.1)
    # the clamp: the law uses at most z_u_max_m, and does not integrate past it
    out = _law(otter, near, (-50.0, 0.0), 1.0)
    assert out.z_u == -otter.z_u_max_m and out.z_dot[-2] == 0.0


def test_no_windup_while_the_speed_asked_for_is_out_of_reach():
    """u_d above the Otter's top speed for 40 s: the surge integral stays at 0 (without the
    anti-windup it would run to its clamp, 5 m); then at a reachable speed the boat settles on
    it as fast as with the integral reset."""
    otter = dataclasses.replace(OTTER, ki_u=1.0, ki_r=1.0)
    path = Line((0.0, 0.0), (2000.0, 0.0))
    from usv_companion.guidance import ImprovedLOS

    ctl = Controller(otter, path, ImprovedLOS(), BacksteppingGains(1.0, 2.25, 3.0), 4.0, 0.0)
    from usv_companion.dynamics import Plant

    plant = Plant(otter, dt=0.01)
    state = plant.state_from_ground(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    dt = 0.05
    for _ in range(int(40.0 / dt)):
        step = ctl.step(VesselState(*state), dt)
        state = plant.step(state, step.law.tau_u, step.law.tau_r, dt)
    assert step.law.saturated_u
    assert abs(ctl.z[-2]) < 0.05
    ctl.speed_at = lambda s: 2.0
    speeds = []
    for _ in range(int(30.0 / dt)):
        step = ctl.step(VesselState(*state), dt)
        state = plant.step(state, step.law.tau_u, step.law.tau_r, dt)
        speeds.append(state[3])
    assert max(speeds[int(10.0 / dt) :]) < 2.05  # no overshoot from a wound-up integral
    assert speeds[-1] == pytest.approx(2.0, abs=1e-3)


def test_integrators_are_states_after_the_guidance_and_reset_alone():
    from usv_companion.guidance.baselines import IntegralLOS

    ilos = IntegralLOS()
    assert initial_law_state(CYBERSHIP2_PAPER, ilos) == ilos.initial_state()
    assert initial_law_state(PAPER_ON, ilos) == (*ilos.initial_state(), 0.0, 0.0)
    ctl = Controller(PAPER_ON, Line((0.0, 0.0), (100.0, 0.0)), ilos, BacksteppingGains(), 2.0)
    ctl.z = (0.3, -1.0, 2.0)
    ctl.reset_integrators()
    assert ctl.z == (0.3, 0.0, 0.0)
