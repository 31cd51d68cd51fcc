"""``identify --live`` on the real autopilot: ArduPilot Rover SITL, motorboat frame (rudder), a
half-length programme (85 s), in its own network namespace (tests/support/ardupilot.py).
Skipped, with the reason, when ARDUPILOT_SITL is not set or ``unshare -n`` is not permitted.

The fitted profile must load, stay within the radius, and agree with what the SITL's physics
determines whatever the mass (README of ../shared/ardupilot, libraries/SITL in ArduPilot):

    m u_dot = 0.1 (pwm - 1500) - 0.5 u |u|

so at full throttle (pwm 2000) the thrust is 0.1 x 500 = 50 N for a drag of 0.5 u|u|: a top
speed of sqrt(50 / 0.5) = 10 m/s whatever the mass. The fitted surge law
F_fwd = d11 u + d11q u^2 must give that top speed (its scale, m11, is fixed from outside).
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.support.ardupilot import PORT_SERIAL0, ArduPilotSitl, ardupilot_sitl
from tests.support.daemon_proc import REPO_ROOT
from usv_companion.vessel_io import load_vessel

__all__ = ["ardupilot_sitl"]  # the fixture, imported for pytest

pytestmark = [pytest.mark.ardupilot, pytest.mark.slow]

FULL_THRUST_N = 0.1 * 500.0  # README: 0.1 (pwm - 1500) at pwm 2000, for the SITL's mass
DRAG_COEFF = 0.5  # README: 0.5 u|u|, same mass
TOP_SPEED_M_S = math.sqrt(FULL_THRUST_N / DRAG_COEFF)  # 10 m/s, independent of the mass
RADIUS_M = 100.0
MAX_SPEED_M_S = 7.0
RC_DEAD_ZONE_US = 30.0  # RC1_DZ, RC3_DZ: ArduPilot Rover's default (rover.parm leaves it)
LIMIT_S = 300.0  # the flight (85 s) and the fit, on a loaded 2-core machine


@pytest.mark.parametrize("ardupilot_sitl", ["motorboat"], indirect=True)
def test_live_identification_on_the_ardupilot_motorboat(
    ardupilot_sitl: ArduPilotSitl, tmp_path: Path
) -> None:
    out = tmp_path / "motorboat.yaml"
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), PYTHONUNBUFFERED="1")
    argv = [
        sys.executable,
        "-m",
        "usv_companion.cli",
        "identify",
        str(tmp_path / "live.csv"),
        "--live",
        "--connect",
        f"tcp:127.0.0.1:{PORT_SERIAL0}",
        "--arm",
        "--scale",
        "0.5",
        "--throttle",
        "0.4",
        "--steering",
        "0.4",
        "--radius",
        str(RADIUS_M),
        "--max-speed",
        str(MAX_SPEED_M_S),
        "--propulsion",
        "rudder",
        "--prior",
        "ardupilot-motorboat",
        "--damping",
        "quadratic",
        "--dead-zone",
        str(RC_DEAD_ZONE_US),
        "--fix",
        "m11=1",
        # no sideslip in the SITL: the sway is held stiff (v stays below 1 % of u r)
        "--fix",
        "m22=2",
        "--fix",
        "d22=100",
        "--fix",
        "d22q=0.001",
        # no yaw inertia either (the rudder sets the yaw rate at once): m33/d33 held at 0.05 s,
        # the autopilot's loop and telemetry lag, and d33 = 1 sets the yaw scale (with no
        # sideslip the Munk moment vanishes and the log sees c_r / d33 only), as the hand-made
        # profile ardupilot-motorboat does (usv_companion/vessel.py)
        "--fix",
        "m33=0.05",
        "--fix",
        "d33=1",
        "--fix",
        "d33q=0.001",
        "--out",
        str(out),
        "--json",
    ]
    t0 = time.monotonic()
    proc = ardupilot_sitl.popen(
        argv,
        cwd=str(REPO_ROOT),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        text, _ = proc.communicate(timeout=LIMIT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        text, _ = proc.communicate(timeout=10)
        raise AssertionError("identify --live did not finish:\n" + text) from None
    print(f"\n{text}\n(wall {time.monotonic() - t0:.0f} s)")
    assert proc.returncode == 0, text
    assert "programme complete" in text
    with open(tmp_path / "live.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[-1]["t"]) > 80.0
    far = max(math.hypot(float(r["x"]), float(r["y"])) for r in rows)
    fastest = max(math.hypot(float(r["u"]), float(r["v"])) for r in rows)
    assert 20.0 < far <= RADIUS_M and fastest <= MAX_SPEED_M_S
    vessel = load_vessel(str(out))  # the profile loads: run, simulate and usv-sitl take it
    assert vessel.propulsion == "rudder" and vessel.rudder_moment_coeff > 0
    fit = json.loads(text.strip().splitlines()[-1])
    p = {k: v["value"] for k, v in fit["parameters"].items()}
    assert p["F_fwd"] == pytest.approx(vessel.thrust_fwd_max_n)
    # top speed of the fitted surge law: d11q u^2 + d11 u = F_fwd
    top = (-p["d11"] + math.sqrt(p["d11"] ** 2 + 4 * p["d11q"] * p["F_fwd"])) / (2 * p["d11q"])
    print(f"fitted top speed {top:.2f} m/s (physics: {TOP_SPEED_M_S:g}); {p}")
    assert 0.75 * TOP_SPEED_M_S < top < 1.25 * TOP_SPEED_M_S
    # the yaw: at the log's cruise speed the model's steady turn rate is the SITL's
    # 2 u sin(35 s deg) / (1.8 sin 35 deg) (turning circle of 1.8 m at full rudder) to within
    # 40 % at half rudder (the model's rudder moment grows with u^2, the SITL's rate with u:
    # a secant). The model's, from (I1) with v_dot = r_dot = 0: v = -m11 u r / d22 and
    # r (d33 - (m22 - m11) m11 u^2 / d22) = c_r u^2 s (the Munk moment of the sway)
    u = 4.5  # m/s, the zig-zags' and circles' speed at --throttle 0.4
    munk = (p["m22"] - p["m11"]) * p["m11"] * u * u / p["d22"]
    r_fit = p["c_r"] * u * u * 0.5 / (p["d33"] - munk)
    r_sitl = 2 * u * math.sin(math.radians(17.5)) / (1.8 * math.sin(math.radians(35.0)))
    print(f"steady turn rate at 4.5 m/s, half rudder: fit {r_fit:.2f}, SITL {r_sitl:.2f} rad/s")
    assert 0.6 * r_sitl < r_fit < 1.4 * r_sitl  # measured 0.73, 0.87 of it
    assert vessel.actuator_lag_s is not None and vessel.actuator_lag_s < 0.5
    held = fit["holdout_rms"]
    assert held["u"] < 0.5 and held["r"] < 0.5, held
