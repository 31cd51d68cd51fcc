"""Guards of the law against singular and non-finite values (backstepping.py, ops.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_companion.backstepping import U_COURSE, U_MIN, BacksteppingGains, course_weight
from usv_companion.controller import LawSetup, Reference, VesselState, control_law, saturate
from usv_companion.guidance import ImprovedLOS
from usv_companion.ops import ArrayOps, ScalarOps
from usv_companion.paths import PathSample
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER

ON_LINE = PathSample(0.0, 0.0, 0.0, 0.0, 0.0)
PAPER = LawSetup(CYBERSHIP2_PAPER, BacksteppingGains(), ImprovedLOS())
OTTER_PAPER_GAINS = LawSetup(OTTER, BacksteppingGains(10.0, 20.0, 20.0), ImprovedLOS())


def test_at_rest_in_the_water_with_the_current_along_the_heading_the_law_is_finite() -> None:
    """1 + B = 0 there (turning does not change the course at that instant): it used to raise
    ZeroDivisionError."""
    at_rest_in_water = VesselState(0.0, 0.0, 0.0, 0.3, 0.0, 0.0)
    out = control_law(PAPER, at_rest_in_water, ON_LINE, Reference(5.0, current=(0.3, 0.0)))
    assert all(math.isfinite(getattr(out, k)) for k in ("tau_u", "tau_r", "r_dot_cmd", "s_dot"))


def _r_dot_cmd_over_speed(v: float, psi: float) -> np.ndarray:
    speeds = np.linspace(0.0, 1.0, 2001)
    return np.array(
        [
            control_law(
                OTTER_PAPER_GAINS, VesselState(0.0, 1.0, psi, u, v, 0.0), ON_LINE, Reference(1.0)
            ).r_dot_cmd
            for u in speeds
        ]
    )


@pytest.mark.parametrize(("v", "psi"), [(0.05, 0.0), (-0.05, 0.3), (0.0, -0.3), (0.1, 0.3)])
def test_through_the_low_speed_band_the_yaw_command_is_continuous_and_bounded(
    v: float, psi: float
) -> None:
    """On the Otter with the paper's gains the unblended law asked for 1e4 rad/s^2 at
    U = 0.11 m/s with 0.05 m/s of sway, and jumped at U_MIN."""
    cmd = _r_dot_cmd_over_speed(v, psi)
    assert np.all(np.isfinite(cmd))
    assert np.max(np.abs(cmd)) < 250.0
    # 0.5 mm/s apart, neighbouring commands differ by little: no step anywhere
    assert np.max(np.abs(np.diff(cmd))) < 2.0


def test_the_blend_weight_is_smooth_and_leaves_the_paper_regime_alone() -> None:
    assert course_weight(U_MIN) == 0.0
    assert course_weight(0.0) == 0.0
    assert course_weight(U_COURSE) == 1.0
    assert course_weight(5.0) == 1.0
    h = 1e-6
    for U in (U_MIN, U_COURSE):  # C1 at both ends: slopes from either side agree (zero)
        left = (course_weight(U) - course_weight(U - h)) / h
        right = (course_weight(U + h) - course_weight(U)) / h
        assert abs(left) < 1e-4 and abs(right) < 1e-4
    w = course_weight(np.linspace(0.0, 1.0, 101), ArrayOps)
    assert np.all(np.diff(w) >= 0.0)


def test_nan_is_never_turned_into_a_limit() -> None:
    """min(limit, max(-limit, nan)) is a full command in CPython; the law's ops propagate NaN
    as numpy does, so the caller sees it and fails safe."""
    tau_u, tau_r = saturate(OTTER, math.nan, math.nan)
    assert math.isnan(tau_u) and math.isnan(tau_r)
    assert math.isnan(ScalarOps.maximum(math.nan, 1.0))
    assert math.isnan(ScalarOps.minimum(math.nan, 1.0))
    out = control_law(
        OTTER_PAPER_GAINS, VesselState(0.0, 1.0, math.nan, 1.0, 0.0, 0.0), ON_LINE, Reference(1.0)
    )
    assert math.isnan(out.tau_r)
