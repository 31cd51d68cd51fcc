"""The fit on a log flown live on ArduPilot's SITL motorboat (tests/fixtures/identify/
ardupilot-motorboat-live.csv: ``identify --live --throttle 0.4 --steering 0.4``, 170 s, the run
recorded in benchmarks/results/identify.md). No ArduPilot needed: this is the fit alone.

The SITL's rudder sets the yaw rate at once and its steering has no lag, so a free actuator lag
runs to zero. Before the lag had a floor at a tenth of the sample interval, that fit wandered a
flat valley for 1400 evaluations (6 minutes); the regression's quadratic start held the surge
fit far from the physics (top speed 17 m/s instead of 10).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from usv_companion import identify as idf
from usv_companion.identify_io import read_log
from usv_companion.vessel import ARDUPILOT_MOTORBOAT

LOG = Path(__file__).parent / "fixtures" / "identify" / "ardupilot-motorboat-live.csv"
# the SITL (README of ../shared/ardupilot): m u_dot = 0.1 (pwm - 1500) - 0.5 u|u|
TOP_SPEED_M_S = math.sqrt(0.1 * 500.0 / 0.5)
NO_SIDESLIP_NO_YAW_INERTIA = {
    "m11": 1.0,
    "m22": 2.0,
    "d22": 100.0,
    "d22q": 0.001,
    "m33": 0.05,
    "d33": 1.0,
    "d33q": 0.001,
}


def test_a_lag_free_actuator_fit_stops_at_the_lag_floor_and_finds_the_physics() -> None:
    rec = idf.with_dead_zone(read_log(str(LOG)), 30.0)  # RC1_DZ, RC3_DZ of ArduPilot Rover
    t0 = time.perf_counter()
    res = idf.fit(rec, ARDUPILOT_MOTORBOAT, "rudder", "quadratic", fixed=NO_SIDESLIP_NO_YAW_INERTIA)
    wall = time.perf_counter() - t0
    lag = next(e for e in res.estimates if e.name == "T_a")
    print(f"\n{wall:.1f} s, {res.nfev} evaluations, T_a {lag.value:.4f} s, {res.holdout_rms}")
    assert lag.at_bound and lag.value == pytest.approx(idf.LAG_FLOOR_DT * rec.dt)
    assert math.isnan(lag.low)  # no interval for a parameter on its bound
    assert res.nfev < 200
    p = res.model.params
    top = (-p["d11"] + math.sqrt(p["d11"] ** 2 + 4 * p["d11q"] * p["F_fwd"])) / (2 * p["d11q"])
    assert abs(top / TOP_SPEED_M_S - 1.0) < 0.1, top
    assert res.holdout_rms[0] < 0.3 and res.holdout_rms[2] < 0.35


def test_a_non_physical_regression_start_of_the_rudder_falls_back_to_the_prior() -> None:
    # 85 s log where the regression's yaw row gives c_r <= 0: before, the fit started at
    # 1e-6 and its search box held c_r there (turn rate 0.01 rad/s for the SITL's 2.6)
    rec = idf.with_dead_zone(read_log(str(LOG.with_name("ardupilot-motorboat-short-live.csv"))), 30)
    start = idf.equation_error_start(
        rec, ARDUPILOT_MOTORBOAT, "rudder", "linear", NO_SIDESLIP_NO_YAW_INERTIA, None
    )
    # the prior's rudder gain per unit of yaw inertia, carried to the fixed m33
    prior_gain = ARDUPILOT_MOTORBOAT.rudder_moment_coeff / ARDUPILOT_MOTORBOAT.m33
    assert start["c_r"] == pytest.approx(prior_gain * NO_SIDESLIP_NO_YAW_INERTIA["m33"], rel=1e-6)
    res = idf.fit(rec, ARDUPILOT_MOTORBOAT, "rudder", "quadratic", fixed=NO_SIDESLIP_NO_YAW_INERTIA)
    p = res.model.params
    u = 4.5  # m/s; the SITL turns at 2 u sin(17.5 deg) / (1.8 m sin 35 deg) at half rudder
    munk = (p["m22"] - p["m11"]) * p["m11"] * u * u / p["d22"]
    r_fit = p["c_r"] * u * u * 0.5 / (p["d33"] - munk)
    r_sitl = 2 * u * math.sin(math.radians(17.5)) / (1.8 * math.sin(math.radians(35.0)))
    assert 0.6 * r_sitl < r_fit < 1.4 * r_sitl, (r_fit, r_sitl)
