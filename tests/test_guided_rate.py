"""The guided-rate reference (usv_companion.guidance.guided_rate): eq. (7) solved for r."""

from __future__ import annotations

import math

import pytest

from usv_companion.guidance.guided_rate import (
    clamp_rate,
    guided_heading_gain,
    guided_rate_reference,
)
from usv_companion.paths import PathSample
from usv_companion.records import LawOutput, VesselState
from usv_companion.vessel import CYBERSHIP2_PAPER as V


def _law(s_dot: float, theta2: float, phi_los_dot: float) -> LawOutput:
    zero = 0.0
    return LawOutput(
        *(zero,) * 4, s_dot, *(zero,) * 5, theta2, *(zero,) * 4, phi_los_dot=phi_los_dot
    )


def test_reference_makes_the_course_error_decay_at_k_g() -> None:
    """With r = r_d, Theta2_dot = r + beta_dot(r) - K s_dot - phi_los_dot equals -k_g Theta2,
    beta_dot from the sway equation of eq. (2) with the speed held."""
    u, v, K, s_dot, theta2, pld, k_g = 2.0, 0.3, 0.02, 1.9, 0.4, -0.05, 1.06
    state = VesselState(0.0, 0.0, 0.0, u, v, 0.0)
    geo = PathSample(0.0, 0.0, 0.0, K, 0.0)
    r = guided_rate_reference(_law(s_dot, theta2, pld), geo, k_g, state, V)
    v_dot = (-V.m11 * u * r - V.d22 * v) / V.m22
    beta_dot = u * v_dot / (u * u + v * v)  # u_dot = 0
    assert r + beta_dot - K * s_dot - pld == pytest.approx(-k_g * theta2, rel=1e-12)


def test_below_u_min_the_drift_angle_is_left_out() -> None:
    state = VesselState(0.0, 0.0, 0.0, 0.05, 0.0, 0.0)
    geo = PathSample(0.0, 0.0, 0.0, 0.1, 0.0)
    r = guided_rate_reference(_law(0.0, 0.5, 0.0), geo, 2.0, state, V)
    assert r == pytest.approx(-1.0)


def test_heading_gain_is_the_slow_root() -> None:
    k = guided_heading_gain(20.0, 20.0)
    assert k * k - 20.0 * k + 20.0 == pytest.approx(0.0, abs=1e-9)
    assert k == pytest.approx(10.0 - math.sqrt(80.0))
    assert guided_heading_gain(25.0, 4.0) == pytest.approx(2.0)


def test_clamp_keeps_nan_for_the_caller_to_refuse() -> None:
    """min(r_max, max(-r_max, nan)) is -r_max in CPython: a full-rate turn from a NaN."""
    assert min(1.0, max(-1.0, math.nan)) == -1.0
    assert math.isnan(clamp_rate(math.nan, 1.0))
    assert clamp_rate(5.0, 1.0) == 1.0
    assert clamp_rate(-5.0, 1.0) == -1.0
    assert clamp_rate(0.25, 1.0) == 0.25
