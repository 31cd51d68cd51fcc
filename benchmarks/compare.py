"""Compare guidance laws on the same plant: run the scenario matrix, write the table and plots.

    .venv/bin/python benchmarks/compare.py                  # every benchmarks/scenarios/*.yaml
    .venv/bin/python benchmarks/compare.py S1.yaml S2.yaml --out /tmp/res --jobs 2

Writes ``OUT/compare.md`` (one table per scenario: rows are metrics, columns are laws, the best
entry of each row in bold; Monte Carlo scenarios give the median and the worst run) and one
``OUT/<scenario>.png`` per scenario (trajectories over the path and the cross-track error).
Progress goes to stderr, one line per finished (scenario, law). Runs are deterministic.

Every law runs through the same backstepping inner loop (corrected eq. 10) and the same plant
(sitl.plant) via :func:`usv_companion.batch.simulate_batch`: a Monte Carlo scenario integrates
all its runs at once as numpy arrays, a single-run scenario runs on floats.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path as FsPath

import numpy as np

HERE = FsPath(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from scenario import EntryResult, Scenario, load_scenario, run_entry  # noqa: E402

DEFAULT_SCENARIOS = HERE / "scenarios"
DEFAULT_OUT = HERE / "results"

# (key of BatchResult.metrics, row label); every metric is "lower is better"
METRICS: tuple[tuple[str, str], ...] = (
    ("settle_s", "time to \\|y_e\\| < 0.1 m (s)"),
    ("rms_after_m", "y_e RMS after that (m)"),
    ("overshoot_m", "max overshoot past the path (m)"),
    ("iae_m_s", "IAE of y_e (m s)"),
    ("effort_u_n2s", "∫ tau_u² dt (N² s)"),
    ("effort_r_n2m2s", "∫ tau_r² dt (N² m² s)"),
    ("tv_r_nm", "total variation of tau_r (N m)"),
    ("saturated_s", "time saturated (s)"),
    ("x_e_rms_m", "along-track x_e RMS (m)"),
    ("steady_rms_m", "y_e RMS, last quarter of the run (m)"),
)
NEVER = "never"

READING_NOTES = """\
How to read the tables. Rows are metrics, columns are guidance laws; every law drives the same
backstepping inner loop (eq. 9 and the corrected eq. 10 of Liu et al. 2017) on the same 3-DOF
plant (`sitl/plant.py`, RK4 at 100 Hz, controller at 50 Hz with zero-order hold). All metrics are
computed from the true state at every control step, and lower is better; the best entry of each
row is in **bold**. y_e and x_e are the Serret-Frenet errors to the virtual target s (eq. 3).

* time to \\|y_e\\| < 0.1 m: the first time after which \\|y_e\\| stays below 0.1 m to the end;
  *never* if it is not below at the end.
* max overshoot past the path: for a start off the path, the largest excursion to the other side
  of the path; for a start on the path (lawnmower), the largest \\|y_e\\|.
* IAE = ∫\\|y_e\\| dt; control effort ∫tau_u² dt and ∫tau_r² dt of the applied (saturated)
  commands; total variation Σ\\|Δtau_r\\| (chattering); time saturated: either command clipped.
* Monte Carlo scenarios: *med* is the median over the runs, *worst* the largest value; a time
  that some runs never reach shows as *never (k/N)*.

Laws: `improved-los` (Liu et al. 2017, eq. 5, 6, 12 with lambda_3 in eq. 12, see
docs/control.md, "Corrections to the printed paper"), `classic-los` (constant
Delta = Delta(0) of the improved law), `ilos` (Børhaug et al. 2008) and `alos` (Fossen 2023,
with a projection |beta_hat| <= 30 deg) as heading references with the same constant Delta,
`improved-ilos` (the ILOS integral inside the improved look-ahead, course reference). Options:
`+observer` (the current observer of `usv_companion/current_observer.py`: the law gets the
velocity through the water for its model terms), `+governor` (`usv_companion/speed_governor.py`:
u_d scaled down while the yaw moment saturates), `+sat-aware` (`control_law(saturation_aware=
True)`: u_dot from the applied surge force), `l4=20` (the paper's along-track gain instead of
the Otter scenarios' 5). ILOS kappa = 0.5 and ALOS gamma = kappa / Delta(0)^2 (the same
linearised poles) unless a scenario says otherwise; see `usv_companion/guidance/baselines.py`.
"""


def fmt(v: float) -> str:
    if v is None or not math.isfinite(v):
        return NEVER
    a = abs(v)
    if a != 0 and (a >= 1e5 or a < 1e-3):
        return f"{v:.2e}"
    return f"{v:.3g}"


def _cells(values: Sequence[np.ndarray], key: str, monte_carlo: bool) -> list[list[str]]:
    """Rows of cells (one row, or median and worst) for one metric over the entries."""
    rows: list[tuple[list[float], list[str]]] = []
    if not monte_carlo:
        nums = [float(v[0]) for v in values]
        rows.append((nums, [fmt(x) for x in nums]))
    else:
        med_n, med_s, worst_n, worst_s = [], [], [], []
        for v in values:
            n = len(v)
            finite = np.isfinite(v)
            k_never = int(n - np.sum(finite))
            filled = np.where(finite, v, np.inf)
            med = float(np.median(filled))
            med_n.append(med)
            med_s.append(fmt(med))
            worst = float(np.max(filled))
            worst_n.append(worst)
            worst_s.append(f"{NEVER} ({k_never}/{n})" if k_never else fmt(worst))
        rows.append((med_n, med_s))
        rows.append((worst_n, worst_s))
    out: list[list[str]] = []
    for nums, text in rows:
        finite = [x for x in nums if math.isfinite(x)]
        best = min(finite) if finite else None
        cells = []
        for x, s in zip(nums, text, strict=True):
            is_best = best is not None and math.isfinite(x) and x <= best + 1e-12 * abs(best)
            cells.append(f"**{s}**" if is_best else s)
        out.append(cells)
    return out


def table(sc: Scenario, results: dict[str, EntryResult]) -> str:
    labels = [e.label for e in sc.laws]
    mc = sc.monte_carlo is not None
    head = "| metric | " + " | ".join(f"`{lab}`" for lab in labels) + " |"
    sep = "|---|" + "---:|" * len(labels)
    lines = [head, sep]
    for key, name in METRICS:
        values = [results[lab].metrics[key] for lab in labels]
        rows = _cells(values, key, mc)
        suffixes = ["med", "worst"] if mc else [""]
        for suffix, cells in zip(suffixes, rows, strict=True):
            title = f"{name}, {suffix}" if suffix else name
            lines.append(f"| {title} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(sc: Scenario, results: dict[str, EntryResult], out_png: FsPath) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(17, 5.2), constrained_layout=True)
    ax_xy, ax_ye, ax_log = axes
    path_pts = sc.mission.path.sample()
    ax_xy.plot(path_pts[:, 1], path_pts[:, 0], color="0.6", lw=3, label="path")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    mc = sc.monte_carlo is not None
    for i, e in enumerate(sc.laws):
        r = results[e.label]
        c = colors[i % len(colors)]
        n_runs = r.x.shape[1]
        for j in range(n_runs):
            ax_xy.plot(
                r.y[:, j],
                r.x[:, j],
                color=c,
                lw=0.8 if mc else 1.4,
                alpha=0.6 if mc else 0.9,
                label=e.label if j == 0 else None,
            )
        if mc:
            ax_ye.plot(r.t, r.y_e_median, color=c, lw=1.4, label=f"{e.label} median")
            ax_log.semilogy(r.t, np.maximum(r.y_e_max, 1e-6), color=c, lw=1.2, label=e.label)
        else:
            ax_ye.plot(r.t, r.y_e[:, 0], color=c, lw=1.3, label=e.label)
            ax_log.semilogy(r.t, np.maximum(np.abs(r.y_e[:, 0]), 1e-6), color=c, lw=1.2)
    xs = np.concatenate([results[e.label].y.ravel() for e in sc.laws])
    ys = np.concatenate([results[e.label].x.ravel() for e in sc.laws])
    pad = 0.08 * max(np.ptp(xs), np.ptp(ys), 10.0)
    ax_xy.set_xlim(xs.min() - pad, xs.max() + pad)  # the boats' extent, not the whole path
    ax_xy.set_ylim(ys.min() - pad, ys.max() + pad)
    ax_xy.set_xlabel("east (m)")
    ax_xy.set_ylabel("north (m)")
    ax_xy.set_aspect("equal", adjustable="box")
    ax_xy.legend(fontsize=7, loc="best")
    ax_xy.set_title("trajectories" + (f" (first {r.x.shape[1]} runs)" if mc else ""))
    ax_ye.set_xlabel("t (s)")
    ax_ye.set_ylabel("median |y_e| (m)" if mc else "y_e (m)")
    ax_ye.axhline(0.0, color="0.5", lw=0.6)
    ax_ye.legend(fontsize=7)
    ax_ye.set_title("cross-track error")
    ax_log.set_xlabel("t (s)")
    ax_log.set_ylabel("worst |y_e| over runs (m)" if mc else "|y_e| (m)")
    ax_log.axhline(0.1, color="0.5", lw=0.6, ls="--")
    ax_log.set_ylim(1e-6, None)
    if mc:
        ax_log.legend(fontsize=7)
    ax_log.set_title("|y_e|, log scale (dashed: 0.1 m)")
    fig.suptitle(f"{sc.name}: {sc.title}", fontsize=11)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)


def _job(file: str, index: int) -> EntryResult:
    sc = load_scenario(file)
    return run_entry(sc, sc.laws[index])


def _cost(sc: Scenario) -> float:
    steps = sc.duration / sc.control_dt
    return steps * (1.0 if sc.monte_carlo is None else 5.0 + sc.monte_carlo.runs / 40.0)


def describe(sc: Scenario) -> str:
    m = sc.mission
    g = m.guidance
    gains = m.gains
    look = ", ".join(f"{k}={getattr(g, k):g}" for k in ("l1", "l2", "l3", "l4") if hasattr(g, k))
    lines = [
        f"## {sc.name}: {sc.title}",
        "",
        sc.about,
        "",
        f"Mission `{FsPath(m.source or '').name}`, vessel `{sc.vessel.name}`, "
        f"u_d = {m.u_d:g} m/s, {sc.duration:g} s simulated; gains k1 = {gains.k1:g}, "
        f"k2 = {gains.k2:g}, k3 = {gains.k3:g}; improved look-ahead {look}.",
    ]
    if sc.conditions:
        lines.append("Conditions: " + "; ".join(sc.conditions) + ".")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenarios", nargs="*", help="scenario files (default: all in scenarios/)")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output directory")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    args = ap.parse_args(argv)
    files = [FsPath(f) for f in args.scenarios] or sorted(DEFAULT_SCENARIOS.glob("*.yaml"))
    if not files:
        print("compare: no scenario files", file=sys.stderr)
        return 2
    scenarios = [load_scenario(f) for f in files]  # all errors before any work
    out = FsPath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        (sc, str(f), i) for sc, f in zip(scenarios, files, strict=True) for i in range(len(sc.laws))
    ]
    jobs.sort(key=lambda j: -_cost(j[0]))
    results: dict[str, dict[str, EntryResult]] = {sc.name: {} for sc in scenarios}
    t0 = time.perf_counter()
    print(
        f"compare: {len(jobs)} runs over {len(scenarios)} scenarios, {args.jobs} workers",
        file=sys.stderr,
    )
    done = 0
    if args.jobs <= 1:
        for sc, f, i in jobs:
            r = _job(f, i)
            results[sc.name][r.label] = r
            done += 1
            _progress(done, len(jobs), t0, r)
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            futures = [pool.submit(_job, f, i) for _, f, i in jobs]
            for fut in as_completed(futures):
                r = fut.result()
                results[r.scenario][r.label] = r
                done += 1
                _progress(done, len(jobs), t0, r)
    wall = time.perf_counter() - t0
    parts = [
        "# Guidance laws compared on the same plant",
        "",
        f"Generated by `benchmarks/compare.py` from {len(scenarios)} scenario files in "
        f"`benchmarks/scenarios/` ({len(jobs)} runs, {wall:.0f} s wall time on "
        f"{args.jobs} worker processes). Regenerate with "
        "`.venv/bin/python benchmarks/compare.py`.",
        "",
        READING_NOTES,
    ]
    for sc in scenarios:
        parts += ["", describe(sc), "", table(sc, results[sc.name]), ""]
        if not args.no_plots:
            png = out / f"{sc.name}.png"
            plot(sc, results[sc.name], png)
            parts.append(f"![{sc.name}]({png.name})")
    (out / "compare.md").write_text("\n".join(parts) + "\n", encoding="utf-8")
    print(f"compare: wrote {out / 'compare.md'} in {wall:.1f} s", file=sys.stderr)
    return 0


def _progress(done: int, total: int, t0: float, r: EntryResult) -> None:
    runs = f"{r.runs} runs" if r.runs > 1 else "1 run"
    print(
        f"[{done:3d}/{total}] {time.perf_counter() - t0:6.1f} s  {r.scenario} / {r.label} "
        f"({runs}, {r.wall_s:.1f} s)",
        file=sys.stderr,
        flush=True,
    )


if __name__ == "__main__":
    sys.exit(main())
