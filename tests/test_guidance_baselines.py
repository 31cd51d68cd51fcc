"""ILOS and ALOS (usv_companion.guidance.baselines) through the corrected backstepping law, the
current-aware law (usv_companion.current_observer) and the speed governor.

The strongest check is the ERRATA self-check, run for every law: with the law inside every RK4
stage (continuous control, 1 ms) Theta2 obeys Theta2'' = -k2 Theta2 - k3 Theta2' to 1e-4.
It holds only if phi_los_dot and phi_los_ddot include the integrator / adaptation dynamics
exactly, because the law's state moves during the run.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from sitl.plant import Plant, rk4_step
from tests.core_support import paper_case
from tests.test_control_selfcheck import check_error_dynamics
from usv_companion.backstepping import BacksteppingGains
from usv_companion.batch import BatchConfig, InitialStates, simulate_batch
from usv_companion.controller import Controller, LawSetup, Reference, VesselState, control_law
from usv_companion.current_observer import CurrentObserver
from usv_companion.errors import UsvError
from usv_companion.guidance import (
    GUIDANCE_LAWS,
    ClassicLOS,
    ImprovedLOS,
    initial_guidance_state,
    make_guidance,
)
from usv_companion.guidance.baselines import (
    BASELINE_LAWS,
    AdaptiveLOS,
    IntegralLOS,
    make_baseline,
)
from usv_companion.mission.model import SpeedProfile
from usv_companion.paths import Line
from usv_companion.simulate import SimConfig, simulate
from usv_companion.speed_governor import SpeedGovernor
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER

TOL = 1e-4
LINE = Line((0.0, 0.0), (600.0, 600.0))  # the paper's Case 2 line, longer
OTTER_GAINS = BacksteppingGains(1.0, 2.25, 3.0)
OTTER_LAW = ImprovedLOS(l1=25.0, l2=0.5, l3=1.0, l4=5.0)
# the Otter's hull without actuator limits: saturation would break the exact error dynamics
OTTER_IDEAL = dataclasses.replace(OTTER, tau_u_max=None, tau_u_min=None, tau_r_max=None)


@pytest.mark.parametrize("law", GUIDANCE_LAWS)
def test_every_law_follows_designed_error_dynamics(law: str) -> None:
    mission = paper_case(2)
    cfg = SimConfig(mode="continuous", control_dt=0.001, duration=8.0)
    result = simulate(mission, CYBERSHIP2_PAPER, law, config=cfg)
    g = mission.gains
    e1, e2 = check_error_dynamics(result, g.k1, g.k2, g.k3)
    assert e1 < TOL
    assert e2 < TOL
    assert abs(result["theta2"][0]) > 0.05  # the check starts away from zero
    z = result.extras["guidance_state"]
    if law in BASELINE_LAWS:  # ...and the law's state really moves during it
        assert float(np.ptp(z[:, 0])) > 1e-3


def continuous_run(
    vessel: Any,
    law: Any,
    gains: BacksteppingGains,
    start: VesselState,
    s0: float,
    current: tuple[float, float],
    law_current: tuple[float, float] | None,
    duration: float,
    dt: float = 0.001,
) -> dict[str, np.ndarray]:
    """The law inside every RK4 stage with s and z as states, in a constant current; the law is
    told ``law_current`` (None: the paper's law, which knows nothing of it)."""
    plant = Plant(vessel, dt=dt, current_ned=current)
    ug, vg = plant.ground_velocity_body(start.as_tuple())
    st = (start.x, start.y, start.psi, 2 * start.u - ug, 2 * start.v - vg, start.r)
    z = initial_guidance_state(law)
    n_z = len(z)

    def out_at(aug: tuple[float, ...]) -> Any:
        u, v = plant.ground_velocity_body(aug[:6])
        state = VesselState(aug[0], aug[1], aug[2], u, v, aug[5])
        ref = Reference(2.0, current=law_current, z=tuple(aug[7:]))
        return control_law(LawSetup(vessel, gains, law), state, LINE.eval(aug[6]), ref)

    def f(t: float, aug: tuple[float, ...]) -> tuple[float, ...]:
        o = out_at(aug)
        return (*plant.derivatives(t, aug[:6], o.tau_u, o.tau_r), o.s_dot, *o.z_dot)

    aug: tuple[float, ...] = (*st, s0, *z)
    rows = []
    n = round(duration / dt)
    for i in range(n + 1):
        o = out_at(aug)
        rows.append((i * dt, o.theta1, o.theta2, o.theta3, o.y_e, o.beta, *aug[7 : 7 + n_z]))
        aug = rk4_step(f, i * dt, aug, dt)
    arr = np.asarray(rows)
    return {"t": arr[:, 0], "theta1": arr[:, 1], "theta2": arr[:, 2], "theta3": arr[:, 3],
            "y_e": arr[:, 4], "beta": arr[:, 5], "z": arr[:, 6:]}  # fmt: skip


@pytest.mark.parametrize("law_name", ["improved-los", "ilos", "alos"])
def test_current_aware_law_is_exact_in_a_known_current(law_name: str) -> None:
    """Told the current, the law keeps the designed error dynamics in it; not told, it does
    not (the ground velocity is fed to a water-relative model): the reason for the observer."""
    law = make_guidance(law_name, OTTER_LAW)
    start = VesselState(20.0, 40.0, 0.3, 1.0, 0.0, 0.0)
    current = (0.1, -0.25)
    told = continuous_run(OTTER_IDEAL, law, OTTER_GAINS, start, 30.0, current, current, 4.0)
    e1, e2 = check_error_dynamics(told, 1.0, 2.25, 3.0)
    assert e1 < TOL
    assert e2 < TOL
    blind = continuous_run(OTTER_IDEAL, law, OTTER_GAINS, start, 30.0, current, None, 4.0)
    assert check_error_dynamics(blind, 1.0, 2.25, 3.0)[1] > 1e-3


def line_run(law: Any, current: tuple[float, float], duration: float, **kw: Any) -> Any:
    start = VesselState(40.0, 30.0, 0.5, 0.5, 0.0, 0.0)
    return simulate_batch(
        LINE,
        2.0,
        OTTER,
        law,
        OTTER_GAINS,
        InitialStates.single(start, 30.0),
        BatchConfig(duration=duration, current_ned=current),
        **kw,
    )


def test_integral_action_removes_the_steady_offset_that_improved_los_keeps_in_a_current() -> None:
    current = (0.0, 0.3)  # across the 45 degree line
    plain = line_run(OTTER_LAW, current, 200.0)
    assert abs(plain["y_e"][-1, 0]) > 0.3  # the paper's law holds an offset
    for name in ("ilos", "improved-ilos"):
        r = line_run(make_guidance(name, OTTER_LAW), current, 200.0)
        assert abs(r["y_e"][-1, 0]) < 1e-3, name
        assert abs(r.guidance_state[-1, 0, 0]) > 0.05  # the integral carries the correction


def test_observer_learns_the_current_and_the_law_then_holds_the_line() -> None:
    current = (0.12, 0.26)
    r = line_run(OTTER_LAW, current, 120.0, observer=CurrentObserver())
    v_hat = r.observer_state[-1, 0, 2:]
    assert np.allclose(v_hat, current, atol=1e-4)
    assert abs(r["y_e"][-1, 0]) < 1e-4


def test_alos_estimate_converges_to_the_crab_angle_when_the_inner_loop_is_exact() -> None:
    """With the current-aware (exact) inner loop, ALOS holds the line by beta_hat = the crab
    angle beta = atan2(v, u) of the ground velocity (Fossen 2023): heading psi = phi_p - beta."""
    law = make_baseline("alos", OTTER_LAW, gamma=0.05)
    current = (-0.2, 0.2)
    start = VesselState(10.0, 0.0, 0.785, 2.0, 0.0, 0.0)
    run = continuous_run(
        OTTER_IDEAL, law, OTTER_GAINS, start, 10.0, current, current, 90.0, dt=0.01
    )
    beta_hat = run["z"][-1, 0]
    assert abs(run["y_e"][-1]) < 1e-4
    assert 0.05 < abs(beta_hat) < math.radians(30)  # a real crab angle, inside the bound
    assert beta_hat == pytest.approx(run["beta"][-1], abs=1e-4)


def test_alos_projection_keeps_beta_hat_within_its_bound() -> None:
    law = make_baseline("alos", OTTER_LAW, gamma=0.2)  # winds up hard from 40 m off
    start = VesselState(0.0, 60.0, 0.0, 0.5, 0.0, 0.0)
    r = simulate_batch(
        LINE, 2.0, OTTER, law, OTTER_GAINS, InitialStates.single(start, 0.0),
        BatchConfig(duration=60.0),
    )  # fmt: skip
    beta_hat = r.guidance_state[:, 0, 0]
    bound = math.radians(30.0)
    assert np.max(np.abs(beta_hat)) <= bound + 0.2 * 0.02 * 5  # one Euler step past, at most
    assert np.max(np.abs(beta_hat)) > 0.9 * bound  # it did reach the bound
    unbounded = dataclasses.replace(law, beta_max=math.inf)
    r2 = simulate_batch(
        LINE, 2.0, OTTER, unbounded, OTTER_GAINS, InitialStates.single(start, 0.0),
        BatchConfig(duration=60.0),
    )  # fmt: skip
    assert np.max(np.abs(r2.guidance_state[:, 0, 0])) > 2 * bound


def test_every_registered_law_is_built_by_name_and_runs_in_simulate() -> None:
    mission = paper_case(2)
    for name in GUIDANCE_LAWS:
        law = make_guidance(name, mission.guidance)
        assert law.name == name
        result = simulate(mission, CYBERSHIP2_PAPER, name, config=SimConfig(duration=1.0))
        assert result.guidance.name == name
        assert np.all(np.isfinite(result["tau_r"]))
    with pytest.raises(UsvError, match="unknown guidance law 'pid'"):
        make_guidance("pid", mission.guidance)


def test_baselines_share_the_look_ahead_of_the_mission_law() -> None:
    improved = ImprovedLOS(l1=16.0, l2=0.5, l3=2.0, l4=6.0)
    ilos = make_guidance("ilos", improved)
    assert isinstance(ilos, IntegralLOS) and isinstance(ilos.base, ClassicLOS)
    assert ilos.base.delta == pytest.approx(2.0) and ilos.k_x == pytest.approx(3.0)
    assert ilos.reference == "heading"
    alos = make_guidance("improved-alos", improved)
    assert isinstance(alos, AdaptiveLOS) and alos.base == improved
    assert alos.reference == "course"
    assert alos.gamma == pytest.approx(0.5 / 2.0**2)  # gamma = kappa / Delta(0)^2


def test_controller_keeps_and_advances_the_law_state() -> None:
    mission = paper_case(2)
    law = make_guidance("ilos", mission.guidance)
    ctrl = Controller(CYBERSHIP2_PAPER, mission.path, law, mission.gains, 5.0, s0=0.0)
    assert ctrl.z == (0.0,)
    state = VesselState(20.0, 40.0, 0.0, 0.5, 0.0, 0.0)
    step = ctrl.step(state, 0.02)
    assert step.s == 0.0 and len(step.law.z_dot) == 1
    assert ctrl.z[0] == pytest.approx(step.law.z_dot[0] * 0.02)
    assert ctrl.z[0] != 0.0
    plain = Controller(CYBERSHIP2_PAPER, mission.path, mission.guidance, mission.gains, 5.0)
    assert plain.z == () and plain.step(state, 0.02).law.z_dot == ()


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: IntegralLOS(kappa=0.0), "kappa must be positive"),
        (lambda: AdaptiveLOS(gamma=-1.0), "gamma must be positive"),
        (lambda: AdaptiveLOS(beta_max=0.0), "beta_max must be positive"),
        (lambda: IntegralLOS(reference="bearing"), "reference must be one of course, heading"),
        (lambda: IntegralLOS(gate_m=-2.0), "gate_m must be a positive distance"),
        (lambda: make_baseline("slos"), "unknown baseline guidance law 'slos'"),
        (lambda: CurrentObserver(l2=0.0), "l2 must be positive"),
        (lambda: SpeedGovernor(g_min=1.5), "g_min must be in"),
    ],
)
def test_bad_parameters_are_rejected_with_their_name(build: Any, match: str) -> None:
    with pytest.raises(UsvError, match=match):
        build()


def test_options_change_nothing_where_they_have_nothing_to_do() -> None:
    """Without saturation the governor and saturation-aware law are the nominal law; without
    a current the observer's estimate stays (numerically) zero."""
    mission = paper_case(2)
    speeds = SpeedProfile.from_legs(mission.legs)
    start = InitialStates.single(mission.initial, 0.0)
    base = simulate_batch(
        mission.path, speeds, CYBERSHIP2_PAPER, mission.guidance, mission.gains, start,
        BatchConfig(duration=10.0),
    )  # fmt: skip
    for kw in ({"governor": SpeedGovernor()},):
        other = simulate_batch(
            mission.path, speeds, CYBERSHIP2_PAPER, mission.guidance, mission.gains, start,
            BatchConfig(duration=10.0, saturation_aware=True), **kw,
        )  # fmt: skip
        assert np.array_equal(other["y_e"], base["y_e"])
        assert np.array_equal(other["tau_r"], base["tau_r"])
    otter = simulate_batch(
        LINE, 2.0, OTTER, OTTER_LAW, OTTER_GAINS,
        InitialStates.single(VesselState(40.0, 30.0, 0.5, 1.5, 0.0, 0.0), 30.0),
        BatchConfig(duration=30.0), observer=CurrentObserver(),
    )  # fmt: skip
    assert np.max(np.abs(otter.observer_state[:, 0, 2:])) < 0.01


def test_governor_slows_the_boat_while_the_yaw_moment_saturates_and_avoids_the_spin() -> None:
    """The paper's gains on the Otter (k1 = 10, k2 = k3 = 20): the nominal law saturates for
    the whole run and never reaches the line; with the governor it does."""
    law = ImprovedLOS()
    gains = BacksteppingGains()
    start = InitialStates.single(VesselState(20.0, 40.0, 0.0, 0.5, 0.0, 0.0), 0.0)
    cfg = BatchConfig(duration=80.0)
    plain = simulate_batch(LINE, 2.0, OTTER, law, gains, start, cfg)
    governed = simulate_batch(LINE, 2.0, OTTER, law, gains, start, cfg, governor=SpeedGovernor())
    assert plain.saturated_s[0] > 70.0
    assert abs(plain["y_e"][-1, 0]) > 1.0
    assert governed.saturated_s[0] < 5.0
    assert abs(governed["y_e"][-1, 0]) < 1e-3
    u_d = governed["u_d"][:, 0]
    assert u_d.min() < 1.5 and u_d[-1] == pytest.approx(2.0)  # it slowed, then recovered
