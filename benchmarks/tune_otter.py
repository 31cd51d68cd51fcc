"""Tune the improved LOS + backstepping gains for the Otter (issue 13 goal 3); prints markdown.

Case 2 of the paper on the Otter (benchmarks/scenarios/missions/otter-paper-gains-case2.yaml,
u_d = 2 m/s), Monte Carlo of 16 starts (+-40 m lateral, heading +-90 deg, speed 0..u_d) with
sensor noise; the paper's gains as the default. Run: .venv/bin/python benchmarks/tune_otter.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from usv_companion import tune as tn  # noqa: E402
from usv_companion.mission.loader import load_mission  # noqa: E402
from usv_companion.vessel import OTTER  # noqa: E402

if __name__ == "__main__":
    m = load_mission(str(ROOT / "benchmarks/scenarios/missions/otter-paper-gains-case2.yaml"))
    sc = tn.monte_carlo(m.path, m.u_d, OTTER, 16, seed=1, current_m_s=0.0, n_currents=1)
    t0 = time.perf_counter()
    res = tn.tune(sc, tn.default_gains(m.gains, m.guidance), n_trials=int(sys.argv[1]), seed=0)
    wall = time.perf_counter() - t0
    # a second, unseen Monte Carlo (other seed) checks the chosen gains
    check = tn.monte_carlo(m.path, m.u_d, OTTER, 16, seed=2, current_m_s=0.0, n_currents=1)
    ch = tn.map_chunks(check, res.gains, 1)
    chd = tn.map_chunks(check, res.defaults, 1)
    print(
        "| gains | k1 | k2 | k3 | l1 | l2 | l3 | l4 | ki_u | ki_r | converged (tuning MC) "
        "| mean |y_e| (m) | converged (unseen MC) | mean |y_e| unseen (m) |"
    )
    print("|---|" + "---:|" * 13)
    for label, g, c, i, c2, i2 in (
        (
            "paper (default)",
            res.defaults,
            res.converged_default,
            res.iae_default,
            chd[:, 0].mean(),
            chd[:, 1].mean(),
        ),
        ("tuned", res.gains, res.converged, res.iae, ch[:, 0].mean(), ch[:, 1].mean()),
    ):
        vals = " | ".join(f"{g[k]:.3g}" for k in tn.SPACE)
        print(f"| {label} | {vals} | {100 * c:.0f} % | {i:.3f} | {100 * c2:.0f} % | {i2:.3f} |")
    print(
        f"\nsteady RMS y_e (last quarter, tuning MC): default {res.steady_rms_default:.4f} m, "
        f"tuned {res.steady_rms:.4f} m"
    )
    print(f"\n{res.trials} trials, {wall:.0f} s wall-clock")
