"""Fit the two logs flown live on ArduPilot's SITL (tests/fixtures/identify/) and print the
tables of benchmarks/results/identify.md. Run: .venv/bin/python benchmarks/identify_ardupilot.py

The options are those of docs/identify.md ("On ArduPilot Rover"): the RC dead zone of 30 us,
quadratic damping, m11 = 1 (the scale), the sway held stiff and the yaw time constant held at
0.05 s (the SITL has neither sideslip nor yaw inertia).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from usv_companion import identify as idf  # noqa: E402
from usv_companion.identify_io import read_log  # noqa: E402
from usv_companion.vessel import ARDUPILOT_MOTORBOAT, OTTER  # noqa: E402

FIXED = {"m11": 1.0, "m22": 2.0, "d22": 100.0, "d22q": 0.001, "m33": 0.05, "d33": 1.0}
FIXED["d33q"] = 0.001
TOP_SPEED_M_S = math.sqrt(0.1 * 500.0 / 0.5)  # README: m u_dot = 0.1 (pwm - 1500) - 0.5 u|u|
CASES = (
    ("motorboat (rudder)", "ardupilot-motorboat-live.csv", "rudder", ARDUPILOT_MOTORBOAT, None),
    ("motorboat-skid", "ardupilot-skid-live.csv", "skid", OTTER, 1.0),
)


def main() -> None:
    for title, log, kind, prior, asym in CASES:
        rec = idf.with_dead_zone(read_log(str(ROOT / "tests/fixtures/identify" / log)), 30.0)
        t0 = time.perf_counter()
        res = idf.fit(rec, prior, kind, "quadratic", fixed=FIXED, asymmetry=asym)
        wall = time.perf_counter() - t0
        p = res.model.params
        total = p["F_fwd"] * (2.0 if kind == "skid" else 1.0)
        top = (-p["d11"] + math.sqrt(p["d11"] ** 2 + 4 * p["d11q"] * total)) / (2 * p["d11q"])
        print(f"\n### {title}: {wall:.0f} s, {res.nfev} evaluations")
        print("| parameter | value | 95 % interval | unit |\n|---|---:|---|---|")
        for e in res.estimates:
            if e.fixed:
                continue
            ci = "at the floor" if e.at_bound else f"{e.low:.4g} .. {e.high:.4g}"
            print(f"| {e.name} | {e.value:.4g} | {ci} | {idf.UNITS[e.name]} |")
        print(
            "held-out RMS u/v/r: "
            + " / ".join(f"{x:.3f}" for x in res.holdout_rms)
            + "; fitted part: "
            + " / ".join(f"{x:.3f}" for x in res.train_rms)
        )
        print(f"top speed of the fitted surge law: {top:.2f} m/s (SITL: {TOP_SPEED_M_S:g})")


if __name__ == "__main__":
    main()
