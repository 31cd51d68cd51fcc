"""Identification figures for benchmarks/results/identify.md (issue 13).

The Otter perturbed by +-30 % (tests/support/ident_world.py) flies the identification programme
in the SITL's world at three sensor-noise levels; the fit's parameters are compared with the
truth and its profile flies a 60 s 20/20 zig-zag beside the truth. A rudder boat with quadratic
damping shows the damping-law choice. Run: .venv/bin/python benchmarks/identify.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sitl import environment as env  # noqa: E402
from tests.support.ident_world import (  # noqa: E402
    RUDDER_TRUTH,
    fly,
    fly_rudder,
    make_world,
    perturbed_otter,
    programme,
    zigzag_track,
)
from usv_companion import identify as idf  # noqa: E402
from usv_companion.allocation import thrust_asymmetry  # noqa: E402
from usv_companion.identify_io import plot_fit, record_from_columns, report_text  # noqa: E402
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER  # noqa: E402

OUT = ROOT / "benchmarks" / "results"
LAG = 0.3


def otter(vel: float, hdg: float, plot: str | None) -> str:
    truth = perturbed_otter()
    asym = thrust_asymmetry(truth)
    noise = env.NoiseSpec(0.1, vel, hdg) if vel > 0 else None
    rec = record_from_columns(fly(make_world(truth, LAG, noise, seed=7), programme()))
    t0 = time.perf_counter()
    res = idf.identify(rec, OTTER, "skid", fixed={"m11": truth.m11}, asymmetry=asym)
    wall = time.perf_counter() - t0
    p = res.model.params
    ref = {
        "m22": truth.m22,
        "m33": truth.m33,
        "d11": truth.d11,
        "d22": truth.d22,
        "d33": truth.d33,
        "F_fwd": truth.thrust_fwd_max_n,
        "F_rev": truth.thrust_rev_max_n,
        "y": truth.thruster_y_m,
        "T_a": LAG,
    }
    v = idf.vessel_of(idf.profile_fields(res.model, rec, OTTER, "ident"))
    a = zigzag_track(truth, LAG, 60.0, asym)
    b = zigzag_track(v, p["T_a"], 60.0, asym)
    dev = float(np.max(np.hypot(*(a - b).T)))
    if plot:
        plot_fit(res, rec, str(OUT / plot))
    errs = " | ".join(f"{100 * (p[k] / t - 1):+.1f}" for k, t in ref.items())
    ho = res.holdout_rms
    print(report_text(res), file=sys.stderr)
    return (
        f"| {vel} m/s, {hdg} rad | {res.model.damping} | {errs} | "
        f"{ho[0]:.4f} / {ho[1]:.4f} / {ho[2]:.4f} | {dev:.2f} | {wall:.0f} s |"
    )


def rudder() -> str:
    rec = record_from_columns(fly_rudder())
    res = idf.identify(rec, CYBERSHIP2_PAPER, "rudder", fixed={"m11": RUDDER_TRUTH["m11"]})
    plot_fit(res, rec, str(OUT / "identify-rudder.png"))
    print(report_text(res), file=sys.stderr)
    p = res.model.params
    rows = [
        f"| {k} | {t:g} | {p[k]:.4g} | {100 * (p[k] / t - 1):+.1f} % |"
        for k, t in RUDDER_TRUTH.items()
        if k in p and k != "m11"
    ]
    alts = "; ".join(
        f"{f.model.damping}: AIC {f.aic:.0f}, held-out score {f.holdout_score():.3f}"
        for f in (res, *res.alternatives)
    )
    return "\n".join(rows) + f"\n\nchosen: {res.model.damping} ({alts})"


if __name__ == "__main__":
    head = (
        "| noise (vel, hdg) | damping | m22 | m33 | d11 | d22 | d33 | F_fwd | F_rev | y | "
        "T_a | held-out RMS u/v/r | zig-zag max dev (m) | fit time |"
    )
    print(head)
    print("|" + "---|" * 14)
    print(otter(0.0, 0.0, None))
    print(otter(0.01, 0.002, "identify-otter.png"))
    print(otter(0.02, 0.005, None))
    print()
    print("| parameter | truth | fitted | error |\n|---|---|---|---|")
    print(rudder())
