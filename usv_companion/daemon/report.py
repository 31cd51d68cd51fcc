"""The exit report: what one run of the daemon measured, as a dict (``--report-json``) and as
lines of text (the log and stdout)."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..clock import Histogram

if TYPE_CHECKING:
    from .service import Daemon


@dataclass
class RunStats:
    """What the daemon measured, for the exit report."""

    telemetry_age: Histogram = field(default_factory=Histogram)  # s, at each tick
    send_latency: Histogram = field(default_factory=Histogram)  # tick start -> written (s)
    setpoints: int = 0
    neutral_setpoints: int = 0
    transitions: Counter[str] = field(default_factory=Counter)
    rx_dropped: int = 0
    faults: Counter[str] = field(default_factory=Counter)  # ticks that failed safe, by reason


def report(d: Daemon) -> dict[str, Any]:
    """The exit report of a daemon, as plain values (JSON-ready)."""
    st = d.ticker.stats
    rejected = Counter(d.telemetry.rejected)
    if d.link is not None:
        for key in ("truncated frame", "parser error"):
            if d.link.stats[key]:
                rejected[key] += d.link.stats[key]
    if d.stats.rx_dropped:
        rejected["receive queue full"] += d.stats.rx_dropped
    return {
        "stop_reason": d.stop_reason,
        "exit_code": d.exit_code,
        "final_state": d.state.value,
        "ticks": st.ticks,
        "loop_rate_hz": st.rate_hz,
        "target_rate_hz": d.cfg.rate,
        "skipped_ticks": st.skipped,
        "late_ticks": st.late,
        "tick_jitter_s": st.jitter.summary(),
        "tick_work_s": st.work.summary(),
        "send_latency_s": d.stats.send_latency.summary(),
        "telemetry_age_s": d.stats.telemetry_age.summary(),
        "setpoints": d.stats.setpoints,
        "neutral_setpoints": d.stats.neutral_setpoints,
        "transitions": dict(d.stats.transitions),
        "faults": dict(d.stats.faults),
        "streams_granted": dict(d.session.rates_asked),
        "telemetry_rates_hz": dict(d.session.rates_received),
        "rejected": dict(rejected),
        "rejected_total": sum(rejected.values()),
        "received": dict(d.telemetry.received),
        "link": dict(d.link.stats) if d.link is not None else {},
        "csv_rows": d.csv.rows if d.csv is not None else 0,
        "csv_dropped": d.csv.dropped if d.csv is not None else 0,
        "tlog": d.tlog.path if d.tlog is not None else None,
        "tlog_frames": d.tlog.frames if d.tlog is not None else 0,
        "tlog_dropped": d.tlog.dropped if d.tlog is not None else 0,
        "legs": [leg.as_dict() for leg in d.legs.done] if d.legs is not None else [],
        "current_estimate_m_s": (
            [float(v) for v in d.observer_state[2:]] if d.observer_state else None
        ),
    }


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{1e3 * v:.3f} ms"


def format_report(r: dict[str, Any]) -> list[str]:
    """The exit report as lines of text."""
    rate = r["loop_rate_hz"]
    jit, age, lat = r["tick_jitter_s"], r["telemetry_age_s"], r["send_latency_s"]
    rej = r["rejected"]
    lines = [
        f"exit: {r['stop_reason']} (state {r['final_state']})",
        f"loop rate: {rate:.2f} Hz (target {r['target_rate_hz']:g} Hz), {r['ticks']} ticks, "
        f"{r['skipped_ticks']} skipped, {r['late_ticks']} late"
        if rate is not None
        else f"loop rate: - ({r['ticks']} ticks)",
        f"tick jitter: p50 {_ms(jit['p50'])}, p99 {_ms(jit['p99'])}, max {_ms(jit['max'])}",
        f"tick to set-point sent: p50 {_ms(lat['p50'])}, p99 {_ms(lat['p99'])}",
        f"telemetry age: p50 {_ms(age['p50'])}, p99 {_ms(age['p99'])}",
        "telemetry rates: "
        + (", ".join(f"{k} {v:.1f} Hz" for k, v in r["telemetry_rates_hz"].items()) or "-"),
        f"rejected messages: {r['rejected_total']}"
        + (
            " ("
            + ", ".join(f"{k} {v}" for k, v in sorted(rej.items(), key=lambda kv: -kv[1]))
            + ")"
            if rej
            else ""
        ),
        f"set-points sent: {r['setpoints']} ({r['neutral_setpoints']} neutral)",
    ]
    if r.get("faults"):
        lines.append(
            "faults (neutral sent): " + ", ".join(f"{k} x{v}" for k, v in r["faults"].items())
        )
    if r.get("csv_dropped"):
        lines.append(f"run log: {r['csv_rows']} rows, {r['csv_dropped']} dropped (disk too slow)")
    if r.get("tlog"):
        lines.append(
            f"tlog: {r['tlog']} ({r['tlog_frames']} frames"
            + (f", {r['tlog_dropped']} dropped" if r.get("tlog_dropped") else "")
            + ")"
        )
    legs = r.get("legs") or []
    if legs:
        lines.append("legs (|y_e|):  leg  label                 RMS m   max m  settled s  time s")
        for g in legs:
            ts = "never" if g["settle_s"] is None else f"{g['settle_s']:.1f}"
            lines.append(
                f"               {g['leg']:>3}  {str(g['label'])[:20]:<20} {g['rms_y_e_m']:7.3f} "
                f"{g['max_y_e_m']:7.3f} {ts:>10} {g['duration_s']:7.1f}"
                + ("" if g["complete"] else "  (stopped on it)")
            )
    est = r.get("current_estimate_m_s")
    if est is not None:
        speed = math.hypot(est[0], est[1])
        towards = math.degrees(math.atan2(est[1], est[0])) % 360.0
        lines.append(
            f"current estimate: {speed:.3f} m/s towards {towards:.0f} deg "
            f"(N {est[0]:+.3f}, E {est[1]:+.3f} m/s)"
        )
    return lines
