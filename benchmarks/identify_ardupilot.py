"""Fit the two logs flown live on ArduPilot's SITL (tests/fixtures/identify/) and print the
tables of benchmarks/results/identify.md. Run: .venv/bin/python benchmarks/identify_ardupilot.py

The options are those of docs/identify.md ("On ArduPilot Rover"): the RC dead zone of 30 us,
quadratic damping, m11 = 1 (the scale), the sway held stiff and the yaw time constant held at
0.05 s (the SITL has neither sideslip nor yaw inertia). The rudder's speed exponent n_r is
fitted (``--fit-exponent``) and printed, but this programme turns only at 4.3-4.8 m/s, which
does not determine it: the profile is written with n_r = 1 (``--fix n_r=1``: the SIM turns on
a fixed circle, r = 2 u / D, as a boat owner sees by timing one circle at two speeds). Writes
the profiles benchmarks/results/ardupilot-motorboat-identified.yaml and
ardupilot-skid-identified.yaml as ``identify --out`` does: the soft sway of a hull without
sideslip (the log's v is not explained by u r: ``sideslip_r2``) and the integral action of the
hand-made profile of the same frame (not identified).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from usv_companion import identify as idf  # noqa: E402
from usv_companion.identify_io import profile_yaml, read_log  # noqa: E402
from usv_companion.vessel import (  # noqa: E402
    ARDUPILOT_MOTORBOAT,
    ARDUPILOT_MOTORBOAT_SKID,
    OTTER,
)

FIXED = {"m11": 1.0, "m22": 2.0, "d22": 100.0, "d22q": 0.001, "m33": 0.05, "d33": 1.0}
FIXED["d33q"] = 0.001
TOP_SPEED_M_S = math.sqrt(0.1 * 500.0 / 0.5)  # README: m u_dot = 0.1 (pwm - 1500) - 0.5 u|u|
CASES = (  # title, log, kind, prior, MOT_THST_ASYM, integral action from, profile written
    ("motorboat (rudder)", "ardupilot-motorboat-live.csv", "rudder", ARDUPILOT_MOTORBOAT, None,
     ARDUPILOT_MOTORBOAT, "ardupilot-motorboat-identified"),
    ("motorboat-skid", "ardupilot-skid-live.csv", "skid", OTTER, 1.0, ARDUPILOT_MOTORBOAT_SKID,
     "ardupilot-skid-identified"),
)  # fmt: skip


def main() -> None:
    for title, log, kind, prior, asym, integral, name in CASES:
        rec = idf.with_dead_zone(read_log(str(ROOT / "tests/fixtures/identify" / log)), 30.0)
        t0 = time.perf_counter()
        res = idf.fit(rec, prior, kind, "quadratic", fixed=FIXED, asymmetry=asym, fit_exponent=True)
        wall = time.perf_counter() - t0
        if kind == "rudder":
            e = next(e for e in res.estimates if e.name == "n_r")
            print(f"\n{title}: n_r free: {e.value:.3f} ({e.low:.3g} .. {e.high:.3g}), "
                  f"held-out score {res.holdout_score():.4f}, cost {res.cost:.1f}")  # fmt: skip
            for n in (2.0, 1.5, 1.0):
                t0 = time.perf_counter()
                res = idf.fit(rec, prior, kind, "quadratic", fixed={**FIXED, "n_r": n})
                wall = time.perf_counter() - t0
                print(f"n_r = {n:g}: held-out score {res.holdout_score():.4f}, cost {res.cost:.1f}")
            # the last, n_r = 1 (the SIM's fixed turning circle), is written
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
        r2 = idf.sideslip_r2(rec)
        fields = idf.profile_fields(res.model, rec, prior, name, integral_from=integral)
        notes = [
            f"sideslip R^2 (v explained by lagged u r): {r2:.2f}, sway written: soft (no sideslip)"
            if r2 < idf.NO_SIDESLIP_R2
            else f"sideslip R^2 {r2:.2f}: sway fitted",
            f"integral action from {integral.name} (not identified: tune sets it)",
            "fitted by benchmarks/identify_ardupilot.py from tests/fixtures/identify/" + log,
        ]
        out = ROOT / "benchmarks" / "results" / f"{name}.yaml"
        out.write_text(profile_yaml(fields, res, notes))
        print(f"sideslip R^2 {r2:.2f}; written {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
