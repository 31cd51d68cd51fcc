"""Both paper cases converge by 60 s (default digital controller at 50 Hz), and the Lyapunov
functions of the paper's proof decrease as it claims."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from tests.core_support import paper_case
from usv_companion.simulate import SimConfig, simulate
from usv_companion.vessel import CYBERSHIP2_PAPER


@pytest.mark.parametrize("case", [1, 2])
def test_paper_case_converges_by_60_s(case: int) -> None:
    result = simulate(paper_case(case), CYBERSHIP2_PAPER, config=SimConfig(duration=60.0))
    final = result.metrics()["final"]
    assert result["t"][-1] == pytest.approx(60.0)
    assert abs(final["x_e"]) < 1e-3
    assert abs(final["y_e"]) < 1e-3
    assert abs(final["phi_e"]) < 1e-3
    assert abs(final["u"] - 5.0) < 1e-3
    # ...and it really started far away
    assert abs(result["y_e"][0]) > 10.0 or abs(result["x_e"][0]) > 10.0


CONTINUOUS_1MS = SimConfig(mode="continuous", control_dt=0.001, duration=20.0)


@pytest.fixture(scope="module")
def continuous_run() -> Callable[[int], Any]:
    """The 20 s continuous-control run at 1 ms of a paper case, computed once for the module:
    the V1 test takes its first 10 s, which are a 10 s run sample for sample (a run does not
    depend on its duration, test_a_shorter_run_is_the_start_of_a_longer_one)."""
    return functools.cache(
        lambda case: simulate(paper_case(case), CYBERSHIP2_PAPER, config=CONTINUOUS_1MS)
    )


def test_a_shorter_run_is_the_start_of_a_longer_one() -> None:
    short, long = (
        simulate(paper_case(2), CYBERSHIP2_PAPER, config=SimConfig(d, 0.001, "continuous"))
        for d in (0.5, 1.0)
    )
    n = len(short["t"])
    assert n == 501 and len(long["t"]) == 1001
    for key in ("t", "theta1", "theta2", "theta3", "x_e", "y_e"):
        assert np.array_equal(short[key], long[key][:n]), key


@pytest.mark.parametrize("case", [1, 2])
def test_lyapunov_v1_never_increases(case: int, continuous_run: Callable[[int], Any]) -> None:
    """V1 = Theta1^2/2 + k2 Theta2^2/2 + Theta3^2/2, eq. (14), with V1_dot = -k1 Theta1^2 -
    k3 Theta3^2 <= 0, eq. (15). Continuous control, 1 ms, the first 10 s: increases only at
    rounding level."""
    r = continuous_run(case)
    n = int(np.searchsorted(r["t"], 10.0, side="right"))
    assert n == 10_001 and r["t"][n - 1] == pytest.approx(10.0)
    theta1, theta2, theta3 = (r[k][:n] for k in ("theta1", "theta2", "theta3"))
    v1 = 0.5 * theta1**2 + 0.5 * 20.0 * theta2**2 + 0.5 * theta3**2
    rises = np.diff(v1)
    assert np.max(rises) < 1e-9 * max(1.0, float(v1[0]))
    assert v1[-1] < 1e-6 * v1[0]


@pytest.mark.parametrize("case", [1, 2])
def test_lyapunov_v2_never_increases_once_theta2_converged(
    case: int, continuous_run: Callable[[int], Any]
) -> None:
    """V2 = (x_e^2 + y_e^2)/2, eq. (19): V2_dot <= 0 (eq. 20) holds once Theta2 = 0."""
    r = continuous_run(case)
    assert r["t"][-1] == pytest.approx(20.0)
    v2 = 0.5 * (r["x_e"] ** 2 + r["y_e"] ** 2)
    converged = np.flatnonzero(np.abs(r["theta2"]) < 1e-6)
    assert converged.size > 0
    k = int(converged[0])
    tail = v2[k:]
    assert tail.size > 1000
    assert np.max(np.diff(tail)) <= 1e-12 * max(1.0, float(tail[0]))
    assert tail[-1] < tail[0]
