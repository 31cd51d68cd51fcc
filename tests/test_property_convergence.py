"""Property tests over random initial states and paths: never NaN, and the errors converge."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.core_support import mission_on
from usv_companion.backstepping import BacksteppingGains
from usv_companion.controller import VesselState
from usv_companion.guidance import ImprovedLOS
from usv_companion.paths import Line, circle, polyline
from usv_companion.simulate import SimConfig, simulate
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER


@st.composite
def starts(draw: st.DrawFn) -> VesselState:
    """Boats under way: u in [1, 3] m/s with a drift angle |beta| <= 0.29 rad.

    Slow boats with sway are outside this set on purpose: there beta_dot = -v u_dot / U^2, and on
    the paper's unbounded hull (u_dot = k1 (u_d - u), up to 45 m/s^2) beta turns by a radian
    within one 20 ms period, which a 50 Hz zero-order hold cannot follow (found by this test at
    u = 0.3 m/s, v = -0.12 m/s); see test_slow_start_with_sway_needs_a_faster_controller.
    """
    u = draw(st.floats(1.0, 3.0))
    return VesselState(
        x=draw(st.floats(-60, 60)),
        y=draw(st.floats(-60, 60)),
        psi=draw(st.floats(-math.pi, math.pi)),
        u=u,
        v=draw(st.floats(-0.3, 0.3)) * u,
        r=draw(st.floats(-0.3, 0.3)),
    )


@st.composite
def paths(draw: st.DrawFn):
    kind = draw(st.sampled_from(["line", "circle", "polyline"]))
    if kind == "line":
        a = draw(st.floats(-math.pi, math.pi))
        return Line(
            (-100 * math.cos(a), -100 * math.sin(a)), (700 * math.cos(a), 700 * math.sin(a))
        )
    if kind == "circle":
        return circle((0.0, 0.0), draw(st.floats(30.0, 120.0)), clockwise=draw(st.booleans()))
    turns = draw(st.lists(st.floats(-1.2, 1.2), min_size=2, max_size=3))
    pts, h, p = [(-80.0, 0.0)], 0.0, np.array([-80.0, 0.0])
    for turn in [0.0, *turns]:
        h += turn
        p = p + 250.0 * np.array([math.cos(h), math.sin(h)])
        pts.append((float(p[0]), float(p[1])))
    return polyline(pts, corner_radius=draw(st.floats(15.0, 40.0)))


@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(path=paths(), start=starts(), speed=st.floats(1.0, 5.0))
def test_random_starts_converge_without_nan(path, start: VesselState, speed: float) -> None:
    mission = mission_on(path, start, speed=speed, s0=None)
    # Time to get there at the mission speed, with margin: far starts at low speed take long.
    g = path.eval(path.project(start.x, start.y))
    duration = 60.0 + 4.0 * math.hypot(g.x - start.x, g.y - start.y) / speed
    r = simulate(mission, CYBERSHIP2_PAPER, config=SimConfig(duration=duration))
    for key in ("x", "y", "u", "tau_u", "tau_r", "y_e", "x_e"):
        assert np.all(np.isfinite(r[key])), key
    # Still on the path (not run off its end) and converged.
    assert abs(r["y_e"][-1]) < 0.05
    assert abs(r["x_e"][-1]) < 0.05
    assert abs(r["u"][-1] - speed) < 0.01


@pytest.mark.parametrize("v0", [0.15625, 0.3, -0.3])
def test_slow_start_with_sway_converges_at_50_hz_with_the_low_speed_blend(v0: float) -> None:
    """From rest with sway the paper's unbounded hull used to diverge under a 50 Hz zero-order
    hold (beta turned ~1 rad per period while u_dot = 45 m/s^2) and converge only at 200 Hz.
    With the course blended in from the heading between U_MIN and U_COURSE (backstepping.py)
    it converges at both rates."""
    path = Line((-100.0, 0.0), (700.0, 0.0))
    start = VesselState(0.0, 0.0, 0.0, 0.0, v0, 0.0)
    mission = mission_on(path, start, speed=4.0, s0=None)
    for dt in (0.005, 0.02):
        run = simulate(mission, CYBERSHIP2_PAPER, config=SimConfig(duration=30.0, control_dt=dt))
        assert np.all(np.isfinite(run["y_e"])), dt
        assert abs(run["y_e"][-1]) < 1e-6, dt


@settings(max_examples=10, deadline=None, derandomize=True)
@given(v0=st.floats(-0.3, 0.3), psi=st.floats(-math.pi, math.pi))
def test_a_real_hull_starting_from_rest_with_sway_converges_at_50_hz(v0: float, psi: float) -> None:
    """The limit above is the paper's unbounded hull: the Otter (thrust-limited, u_dot <= 2.8
    m/s^2) with gains for its size starts from rest with any heading and sway, and converges."""
    path = Line((-100.0, 0.0), (700.0, 0.0))
    mission = dataclasses.replace(
        mission_on(path, VesselState(0.0, 10.0, psi, 0.0, v0, 0.0), speed=1.5, s0=None),
        gains=BacksteppingGains(1.0, 2.25, 3.0),
        guidance=ImprovedLOS(25.0, 0.5, 1.0, 5.0),
    )
    r = simulate(mission, OTTER, config=SimConfig(duration=120.0))
    assert np.all(np.isfinite(r["y_e"]))
    assert abs(r["y_e"][-1]) < 1e-3
