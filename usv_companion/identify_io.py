"""Input and output of ``usv-companion identify``: logs in, profile YAML, report and plot out.

Logs:

* the run log CSV (:mod:`usv_companion.columns`): ``t, x, y, psi, u, v, r`` and the commands,
  as ``throttle, steering`` (normalised) when present, else ``tau_u, tau_r`` divided by the full
  scale of the profile the run used (allocation (A1));
* a MAVLink ``.tlog`` (pymavlink ``mavutil``): ATTITUDE (yaw, yaw rate), LOCAL_POSITION_NED or
  GLOBAL_POSITION_INT (velocity north/east), RC_CHANNELS_OVERRIDE ch1/ch3 (steering/throttle;
  0 and 65535 mean released, i.e. neutral) or else SERVO_OUTPUT_RAW servo1/servo3.

Both are resampled onto a uniform grid (linear interpolation; commands held, zero-order), and
the grid points farther than 1.5 median steps from any sample are marked as gaps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import allocation
from .errors import IdentifyError
from .identify import UNITS, FitResult, Record, simulate_whole
from .vessel import VesselModel

RC_RELEASED = (0, 65535)  # RC_CHANNELS_OVERRIDE: 0 and UINT16_MAX release the channel


def record_from_columns(
    cols: Mapping[str, np.ndarray], dt: float | None = None, source: str = "log"
) -> Record:
    """A :class:`Record` from named columns (t, u, v, r, throttle, steering; x, y, psi)."""
    for name in ("t", "u", "v", "r", "throttle", "steering"):
        if name not in cols:
            raise IdentifyError(f"{source}: no column {name!r}")
    t = np.asarray(cols["t"], dtype=float)
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t = t[keep]
    if len(t) < 20:
        raise IdentifyError(f"{source}: only {len(t)} samples")
    step = float(np.median(np.diff(t)))
    dt = dt or step
    grid = np.arange(t[0], t[-1] + 1e-9, dt)

    def col(name: str, hold: bool = False) -> np.ndarray:
        if name not in cols:
            return np.zeros_like(grid)
        vals = np.asarray(cols[name], dtype=float)[order][keep]
        if hold:
            # a sample at (almost) the grid time holds from it on: allow for rounding of t
            idx = np.searchsorted(t, grid + 1e-6 * dt, side="right") - 1
            idx = np.clip(idx, 0, len(t) - 1)
            return vals[idx]
        return np.interp(grid, t, vals)

    nearest = np.abs(t[np.clip(np.searchsorted(t, grid), 0, len(t) - 1)] - grid)
    before = np.abs(grid - t[np.clip(np.searchsorted(t, grid) - 1, 0, len(t) - 1)])
    valid = np.minimum(nearest, before) <= 1.5 * step
    data = {n: col(n) for n in ("u", "v", "r", "x", "y")}
    psi = np.unwrap(np.asarray(cols["psi"], dtype=float)[order][keep]) if "psi" in cols else None
    psi_g = np.interp(grid, t, psi) if psi is not None else np.zeros_like(grid)
    rec = Record(
        t=grid,
        u=data["u"],
        v=data["v"],
        r=data["r"],
        throttle=np.clip(col("throttle", hold=True), -1, 1),
        steering=np.clip(col("steering", hold=True), -1, 1),
        x=data["x"],
        y=data["y"],
        psi=psi_g,
        valid=valid,
    )
    for name in ("u", "v", "r", "throttle", "steering"):
        if not np.all(np.isfinite(getattr(rec, name))):
            raise IdentifyError(f"{source}: column {name!r} has non-finite values")
    return rec


def read_run_log(path: str, log_vessel: VesselModel | None = None) -> Record:
    """The run log CSV; tau columns are normalised with ``log_vessel`` when no commands are."""
    try:
        arr = np.genfromtxt(path, delimiter=",", names=True, dtype=float)
    except (OSError, ValueError) as exc:
        raise IdentifyError(f"{path}: cannot read the log: {exc}") from None
    if arr.dtype.names is None or arr.size < 2:
        raise IdentifyError(f"{path}: not a run log (no header, or fewer than 2 rows)")
    cols = {n: np.atleast_1d(arr[n]) for n in arr.dtype.names}
    if "throttle" not in cols or "steering" not in cols:
        if "tau_u" not in cols or "tau_r" not in cols:
            raise IdentifyError(f"{path}: the log has neither throttle/steering nor tau_u/tau_r")
        if log_vessel is None:
            raise IdentifyError(
                f"{path}: the log has tau but no commands: give --log-vessel, the profile the "
                "run used, to turn tau back into throttle and steering"
            )
        cols["throttle"] = cols["tau_u"] / log_vessel.full_scale_tau_u
        cols["steering"] = cols["tau_r"] / log_vessel.full_scale_tau_r
    return record_from_columns(cols, source=path)


def read_tlog(path: str, dt: float = 0.1) -> Record:
    """A MAVLink telemetry log (.tlog), resampled to ``dt``."""
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    att: list[tuple[float, float, float]] = []
    vel: list[tuple[float, float, float, float, float]] = []
    rc: list[tuple[float, float, float]] = []
    servo: list[tuple[float, float, float]] = []
    lat0 = lon0 = None
    types = [
        "ATTITUDE",
        "LOCAL_POSITION_NED",
        "GLOBAL_POSITION_INT",
        "RC_CHANNELS_OVERRIDE",
        "SERVO_OUTPUT_RAW",
    ]
    have_local = False
    while True:
        msg = mlog.recv_match(type=types)
        if msg is None:
            break
        ts = float(getattr(msg, "_timestamp", 0.0))
        kind = msg.get_type()
        if kind == "ATTITUDE":
            att.append((ts, msg.yaw, msg.yawspeed))
        elif kind == "LOCAL_POSITION_NED":
            if not have_local:
                vel.clear()
                have_local = True
            vel.append((ts, msg.x, msg.y, msg.vx, msg.vy))
        elif kind == "GLOBAL_POSITION_INT" and not have_local:
            if lat0 is None:
                lat0, lon0 = msg.lat, msg.lon
            north = (msg.lat - lat0) * 1e-7 * math.radians(1.0) * 6378137.0
            east = (
                (msg.lon - lon0)
                * 1e-7
                * math.radians(1.0)
                * 6378137.0
                * math.cos(math.radians(lat0 * 1e-7))
            )
            vel.append((ts, north, east, msg.vx / 100.0, msg.vy / 100.0))
        elif kind == "RC_CHANNELS_OVERRIDE":
            thr = 1500 if msg.chan3_raw in RC_RELEASED else msg.chan3_raw
            steer = 1500 if msg.chan1_raw in RC_RELEASED else msg.chan1_raw
            rc.append((ts, steer, thr))
        elif kind == "SERVO_OUTPUT_RAW":
            servo.append((ts, msg.servo1_raw, msg.servo3_raw))
    if not att or not vel:
        raise IdentifyError(f"{path}: needs ATTITUDE and LOCAL_POSITION_NED/GLOBAL_POSITION_INT")
    cmds = rc or servo
    if not cmds:
        raise IdentifyError(f"{path}: no RC_CHANNELS_OVERRIDE or SERVO_OUTPUT_RAW")
    a, w, c = np.array(att), np.array(vel), np.array(cmds)
    t0, t1 = max(a[0, 0], w[0, 0], c[0, 0]), min(a[-1, 0], w[-1, 0])
    grid = np.arange(t0, t1, dt)
    psi = np.interp(grid, a[:, 0], np.unwrap(a[:, 1]))
    r = np.interp(grid, a[:, 0], a[:, 2])
    vn, ve = np.interp(grid, w[:, 0], w[:, 3]), np.interp(grid, w[:, 0], w[:, 4])
    idx = np.clip(np.searchsorted(c[:, 0], grid + 1e-6 * dt, side="right") - 1, 0, len(c) - 1)
    steer = np.array([allocation.pwm_to_normalised(p) for p in c[idx, 1]])
    thr = np.array([allocation.pwm_to_normalised(p) for p in c[idx, 2]])
    cs, sn = np.cos(psi), np.sin(psi)
    cols = {
        "t": grid - grid[0],
        "psi": psi,
        "r": r,
        "u": vn * cs + ve * sn,
        "v": -vn * sn + ve * cs,
        "x": np.interp(grid, w[:, 0], w[:, 1]),
        "y": np.interp(grid, w[:, 0], w[:, 2]),
        "throttle": thr,
        "steering": steer,
    }
    return record_from_columns(cols, dt=dt, source=path)


def read_log(path: str, log_vessel: VesselModel | None = None) -> Record:
    """A run log CSV or a ``.tlog``, by the file's name."""
    if not Path(path).is_file():
        raise IdentifyError(f"{path}: no such file")
    if path.endswith(".tlog"):
        return read_tlog(path)
    return read_run_log(path, log_vessel)


# --- output -----------------------------------------------------------------------------------


def profile_yaml(fields: Mapping[str, Any], result: FitResult, notes: Sequence[str] = ()) -> str:
    """The vessel profile as YAML text, with the fit's statistics (and ``notes``) as
    comments."""
    import yaml

    head = [
        "# Vessel profile identified by usv-companion identify",
        f"# model: {result.model.kind}, {result.model.damping} damping"
        + (" (linearised at the log's speeds)" if result.model.damping == "quadratic" else ""),
        f"# held-out short-horizon RMS error ({result.horizon_s:.1f} s): "
        f"u {result.holdout_rms[0]:.4f} m/s, v {result.holdout_rms[1]:.4f} m/s, "
        f"r {result.holdout_rms[2]:.4f} rad/s",
        f"# actuator lag: {result.model.params['T_a']:.3f} s",
    ]
    for e in result.estimates:
        if e.name in ("d11q", "d22q", "d33q"):
            head.append(f"# {e.name} = {e.value:.4g} {UNITS[e.name]} (quadratic term)")
    head += [f"# {n}" for n in notes]
    clean = {k: (round(float(v), 6) if isinstance(v, float) else v) for k, v in fields.items()}
    clean["source"] = "usv-companion identify"
    return "\n".join(head) + "\n" + yaml.safe_dump(clean, sort_keys=False)


def report_text(result: FitResult) -> str:
    """A table of parameters with 95 % intervals, and the prediction errors."""
    lines = [
        f"model: {result.model.kind}, {result.model.damping} damping; "
        f"{result.n_free} free parameters, {result.n_residuals} residuals, "
        f"{result.nfev} evaluations",
        f"{'parameter':<10} {'value':>12} {'95% low':>12} {'95% high':>12}  unit",
    ]
    for e in result.estimates:
        mark = "  (fixed)" if e.fixed else "  (at the edge of its range)" if e.at_bound else ""
        lines.append(
            f"{e.name:<10} {e.value:12.5g} {e.low:12.5g} {e.high:12.5g}  {UNITS[e.name]}{mark}"
        )
    lines.append(
        f"short-horizon ({result.horizon_s:.1f} s) RMS error, fitted part: "
        + ", ".join(f"{c} {v:.4f}" for c, v in zip("uvr", result.train_rms, strict=True))
    )
    lines.append(
        f"held-out (last {100 * result.holdout:.0f} %): "
        + ", ".join(f"{c} {v:.4f}" for c, v in zip("uvr", result.holdout_rms, strict=True))
        + "  (m/s, m/s, rad/s)"
    )
    for alt in (result, *result.alternatives):
        lines.append(
            f"  {alt.model.damping:<9} damping: AIC {alt.aic:.1f}, held-out score "
            f"{alt.holdout_score():.4f}"
        )
    lines.append(
        f"chosen: {result.model.damping} damping (the simplest law within 5 % of the best "
        "held-out error and AIC)"
    )
    return "\n".join(lines)


def plot_fit(result: FitResult, record: Record, path: str) -> None:
    """Measured against predicted u, v, r (one shooting over the whole log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pred = simulate_whole(result.model, record)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    split = record.t[0] + (1.0 - result.holdout) * (record.t[-1] - record.t[0])
    for ax, meas, p, label in zip(
        axes,
        (record.u, record.v, record.r),
        pred,
        ("u (m/s)", "v (m/s)", "r (rad/s)"),
        strict=True,
    ):
        ax.plot(record.t, meas, "k-", lw=1.0, label="measured")
        ax.plot(record.t, p, "r--", lw=1.0, label="predicted")
        ax.axvspan(split, record.t[-1], color="0.9", label="held out")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"identified {result.model.kind}, {result.model.damping} damping")
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
