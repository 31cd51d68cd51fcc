"""Robust settle times and the demo's sample timing (issue 14, item 3). Pure math, no I/O."""

from __future__ import annotations

import numpy as np
import pytest

from usv_companion.commands.demo import format_table, sample_times
from usv_companion.metrics import robust_settle_time
from usv_companion.simulate import settle_time

T = np.arange(0.0, 60.0, 0.04)  # 25 Hz telemetry (s)


def decaying() -> np.ndarray:
    return 2.0 * np.exp(-T / 2.0)  # below 0.1 after 2 ln 20 = 5.99 s


def test_without_excursions_it_equals_the_strict_settle_time() -> None:
    err = decaying()
    assert robust_settle_time(T, err, 0.1) == settle_time(T, err, 0.1)
    assert robust_settle_time(T, err, 0.1) == pytest.approx(6.0, abs=0.05)


def test_one_spike_after_settling_does_not_unsettle() -> None:
    err = decaying()
    err[T.searchsorted(41.9)] = 0.13  # one late sample, as after a 91 ms telemetry gap
    assert settle_time(T, err, 0.1) == pytest.approx(41.94, abs=0.05)  # the strict figure
    assert robust_settle_time(T, err, 0.1) == pytest.approx(6.0, abs=0.05)


def test_an_excursion_longer_than_the_limit_counts() -> None:
    err = decaying()
    err[(T >= 30.0) & (T < 30.5)] = 0.3  # half a second out of the band: a real departure
    assert robust_settle_time(T, err, 0.1, max_excursion_s=0.2) == pytest.approx(30.52, abs=0.01)
    assert robust_settle_time(T, err, 0.1, max_excursion_s=1.0) == pytest.approx(6.0, abs=0.05)


def test_outside_the_band_at_the_end_is_never_settled() -> None:
    err = decaying()
    err[-1] = 0.5
    assert robust_settle_time(T, err, 0.1) is None


def test_a_start_outside_the_band_always_counts_however_short() -> None:
    err = np.zeros_like(T)
    err[0] = 1.0
    assert robust_settle_time(T, err, 0.1) == pytest.approx(T[1])


def test_samples_are_timed_by_the_vehicle_clock_not_by_their_arrival() -> None:
    boot = np.arange(100.0, 110.0, 0.04)
    arrival = boot + 5000.0 + 0.004  # 4 ms of link delay
    arrival[100:103] = arrival[103]  # a burst: three samples held back by a gap
    t = sample_times(arrival, boot)
    assert np.max(np.abs(t - (boot + 5000.004))) < 1e-9


def test_sample_times_keep_the_arrival_when_the_clocks_run_at_different_rates() -> None:
    boot = np.arange(0.0, 10.0, 0.04)
    arrival = 1000.0 + boot / 4.0  # a SITL at 4x real time
    assert np.array_equal(sample_times(arrival, boot), arrival)


def test_the_table_has_units_and_says_what_never_means() -> None:
    metrics = {
        "mission": "m", "vessel": "v", "guidance": "improved-los", "duration_s": 60.0,
        "y_e_settle_s": 11.1, "y_e_settle_fine_s": None, "x_e_settle_s": 6.5, "u_settle_s": 0.4,
        "y_e_rms_m": 13.3, "y_e_rms_after_settle_m": 0.02,
        "final": {"x_e": 0.001, "y_e": -0.018, "phi_e": -0.0025, "u": 4.96},
        "peak_tau_u": 1275.7, "peak_tau_r": 190.8, "saturated_s": 0.0,
    }  # fmt: skip
    text = format_table(metrics, "manual-rc")
    assert "{" not in text  # not JSON
    lines = text.splitlines()
    row = next(line for line in lines if "|y_e| < 0.01 m" in line)
    assert "never" in row
    assert any("final cross-track error y_e" in line and line.endswith(" m") for line in lines)
    assert any("peak yaw moment" in line and line.endswith("N m") for line in lines)
    assert "'never': outside the band at the end" in " ".join(lines)
