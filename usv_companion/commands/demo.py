"""``usv-companion demo [MISSION]``: the main job, end to end on this machine.

It starts ``usv-sitl`` (the boat) and ``usv-companion run`` (the daemon) as two processes
talking MAVLink over UDP on 127.0.0.1, exactly as on a boat with a MAVLink router, lets the
daemon engage (``--auto-engage``) and follow the mission in real time, shows progress, then
stops both and reports:

* the metrics of ``simulate --json`` (same keys), computed from the **SITL's telemetry**
  (a second ``--out`` of the SITL to this process), not from the daemon's belief: position,
  heading and velocity as the vehicle reported them, against the path at the daemon's path
  parameter s (from its run log, aligned on the wall clock). Each sample is timed by the
  vehicle's ``time_boot_ms`` (mapped to the wall clock by the smallest observed delay), not
  by its arrival, so a burst of late datagrams after a telemetry gap does not shift it;
* settle times by :func:`usv_companion.metrics.robust_settle_time`: an excursion out of the
  band shorter than 0.2 s does not count as unsettled;
* as a table with units and explanations (``--json``: one JSON object instead);
* the daemon's own exit report (loop rate, jitter, telemetry age, rejected messages);
* a plot (``--plot``, :func:`usv_companion.plot.plot_run`; ``--no-plot`` for none) and the run
  log (``--log``). Their folders and matplotlib are checked before anything starts.

The mission is a file or the name of a bundled mission (:mod:`usv_companion.bundled`).
Open paths run until the daemon reports the end of the mission (at most 120 s), closed ones
(the paper's circle) for one lap, at most 60 s; ``--duration`` sets the time instead.

Ctrl-C, SIGTERM and SIGHUP stop both children and remove the temporary folder; the demo then
prints an "interrupted" line and the metrics of what it followed so far, and exits with
128 + the signal number.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..bundled import resolve_mission
from ..columns import LOG_COLUMNS
from ..errors import StopSignal, UsvError
from ..frenet import serret_frenet_errors
from ..mavlink.setpoints import OUTPUT_MODES
from ..metrics import MAX_EXCURSION_S, robust_settle_time
from ..mission.loader import load_mission
from ..mission.model import Mission
from ..simulate import (
    SETTLE_U_M_S,
    SETTLE_X_E_M,
    SETTLE_Y_E_FINE_M,
    SETTLE_Y_E_M,
    SimConfig,
    SimResult,
)
from ..vessel_io import load_vessel, vessel_name_for
from .outputs import check_output_file, require_matplotlib

DEFAULT_MISSION = "paper-case1-circle"  # a bundled mission: works from any directory
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
START_TIMEOUT_S = 30.0
TELEMETRY_HZ = 25.0  # what the demo asks the SITL for on its own link
MAX_CLOSED_S = 60.0  # a closed path runs one lap, at most this long (s)
MAX_OPEN_S = 120.0  # an open path runs to its end, at most this long (s)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "demo",
        help="run usv-sitl and the daemon on loopback, follow a mission, report and plot",
        description="The main job: usv-sitl and usv-companion run on 127.0.0.1, the mission "
        "followed in real time, metrics from the SITL's telemetry, a plot. Open paths run to "
        f"their end (at most {MAX_OPEN_S:.0f} s), closed paths one lap (at most "
        f"{MAX_CLOSED_S:.0f} s).",
    )
    p.add_argument(
        "mission",
        nargs="?",
        default=DEFAULT_MISSION,
        help=f"mission YAML file, or the name of a bundled mission (default {DEFAULT_MISSION})",
    )
    p.add_argument("--vessel", help="vessel profile (default: the mission's)")
    p.add_argument(
        "--output",
        default="manual-rc",
        choices=OUTPUT_MODES,
        help="daemon output (default manual-rc)",
    )
    p.add_argument("--rate", type=float, default=50.0, help="daemon loop rate, Hz (default 50)")
    p.add_argument(
        "--duration",
        type=float,
        help="seconds to follow the path (default: open paths to their end, at most "
        f"{MAX_OPEN_S:.0f} s; closed paths one lap, at most {MAX_CLOSED_S:.0f} s)",
    )
    p.add_argument(
        "--plot", metavar="FILE.png", default="demo.png", help="plot file (default demo.png)"
    )
    p.add_argument("--no-plot", action="store_true", help="write no plot (needs no matplotlib)")
    p.add_argument("--log", metavar="FILE.csv", help="run log from the SITL's telemetry")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--sitl-arg", action="append", default=[], help="extra usv-sitl option")
    p.set_defaults(func=run)


# --------------------------------------------------------------------------- processes


@dataclass
class Proc:
    """A child process whose output lines are collected by a thread."""

    name: str
    popen: subprocess.Popen[str]
    lines: list[str] = field(default_factory=list)
    cond: threading.Condition = field(default_factory=threading.Condition)

    def _read(self, stream: Any) -> None:
        for raw in stream:
            with self.cond:
                self.lines.append(raw.rstrip("\n"))
                self.cond.notify_all()
        with self.cond:
            self.cond.notify_all()

    def wait_line(self, text: str, timeout: float, start: int = 0) -> str:
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                for line in self.lines[start:]:
                    if text in line:
                        return line
                left = deadline - time.monotonic()
                if left <= 0 or self.popen.poll() is not None:
                    tail = "\n".join(self.lines[-30:])
                    raise UsvError(f"{self.name} did not say {text!r}; its output:\n{tail}")
                self.cond.wait(min(left, 0.2))

    def has(self, text: str, start: int = 0) -> bool:
        with self.cond:
            return any(text in line for line in self.lines[start:])

    def stop(self, timeout: float = 5.0) -> int | None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout)
        return self.popen.returncode


@contextlib.contextmanager
def start(name: str, argv: list[str]) -> Iterator[Proc]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("NOTIFY_SOCKET", None)
    popen = subprocess.Popen(
        argv,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    proc = Proc(name, popen)
    reader = threading.Thread(target=proc._read, args=(popen.stdout,), daemon=True)
    reader.start()
    try:
        yield proc
    finally:
        proc.stop()
        reader.join(timeout=2.0)
        if popen.stdout is not None:
            popen.stdout.close()


# --------------------------------------------------------------------------- telemetry


@dataclass
class Samples:
    """The SITL's telemetry as this process received it (wall-clock arrival times)."""

    t: list[float] = field(default_factory=list)
    boot_s: list[float] = field(default_factory=list)  # the vehicle's time_boot_ms / 1000 (s)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    psi: list[float] = field(default_factory=list)
    r: list[float] = field(default_factory=list)
    vn: list[float] = field(default_factory=list)
    ve: list[float] = field(default_factory=list)


def read_daemon_log(path: str) -> dict[str, np.ndarray]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if len(rows) < 3:
        raise UsvError("the daemon logged no control steps: did it engage?")
    header = rows[0]
    data = np.array([[float(v) for v in row] for row in rows[1:]], dtype=float)
    return {name: data[:, i] for i, name in enumerate(header)}


def truth_columns(
    mission: Mission, samples: Samples, daemon: dict[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """LOG_COLUMNS from the SITL's telemetry, with s and the commands from the daemon's log."""
    wall = daemon["wall_time"]
    t_start = float(wall[0])
    t = sample_times(np.asarray(samples.t), np.asarray(samples.boot_s))
    keep = (t >= wall[0]) & (t <= wall[-1])
    t = t[keep]
    x, y = np.asarray(samples.x)[keep], np.asarray(samples.y)[keep]
    psi, r = np.asarray(samples.psi)[keep], np.asarray(samples.r)[keep]
    vn, ve = np.asarray(samples.vn)[keep], np.asarray(samples.ve)[keep]
    c, sn = np.cos(psi), np.sin(psi)
    u, v = c * vn + sn * ve, -sn * vn + c * ve
    s = np.interp(t, wall, daemon["s"])
    beta = np.where(np.hypot(u, v) > 0.1, np.arctan2(v, u), 0.0)
    x_e = np.empty_like(t)
    y_e = np.empty_like(t)
    phi_e = np.empty_like(t)
    for i in range(len(t)):
        g = mission.path.eval(float(s[i]))
        x_e[i], y_e[i], phi_e[i] = serret_frenet_errors(x[i], y[i], psi[i], beta[i], g)
    cols: dict[str, np.ndarray] = {
        "t": t - t_start,
        "x": x,
        "y": y,
        "psi": psi,
        "u": u,
        "v": v,
        "r": r,
        "s": s,
        "x_e": x_e,
        "y_e": y_e,
        "phi_e": phi_e,
        "beta": beta,
    }
    for name in LOG_COLUMNS:  # what only the daemon knows: its commands and internal terms
        if name not in cols:
            cols[name] = np.interp(t, wall, daemon[name])
    return cols


def sample_times(arrival: np.ndarray, boot_s: np.ndarray) -> np.ndarray:
    """Wall-clock times of the samples from the vehicle's own clock (s).

    A datagram's arrival time carries the link's jitter: after a gap, late samples arrive in a
    burst and would be paired with a path parameter s that is too far along (x_e jumps by
    u times the delay). The vehicle's ``time_boot_ms`` has no such jitter; it is mapped onto
    the wall clock by the smallest observed delay, ``min(arrival - boot)``. When the two clocks
    do not run at the same rate (a SITL run faster than real time), the arrival times are kept.
    """
    if arrival.size < 2 or boot_s.size != arrival.size:
        return arrival
    span_wall = float(arrival[-1] - arrival[0])
    span_boot = float(boot_s[-1] - boot_s[0])
    if span_wall <= 0 or abs(span_boot / span_wall - 1.0) > 0.02 or np.any(np.diff(boot_s) < 0):
        return arrival
    return boot_s + float(np.min(arrival - boot_s))


def progress(t: float, total: float | None, y_e: float, u: float) -> None:
    if total:
        frac = min(1.0, t / total)
        text = f"[{'#' * int(30 * frac):<30}] {t:5.1f}/{total:.0f} s"
    else:
        text = f"{t:5.1f} s"
    line = f"demo {text}  |y_e| {abs(y_e):7.3f} m  u {u:5.2f} m/s"
    if sys.stderr.isatty():
        sys.stderr.write("\r" + line)
    else:
        sys.stderr.write(line + "\n")
    sys.stderr.flush()


# --------------------------------------------------------------------------- the run


@contextlib.contextmanager
def stop_signals() -> Iterator[None]:
    """Turn SIGINT, SIGTERM and SIGHUP into :class:`~usv_companion.errors.StopSignal`.

    So every ``with`` and ``finally`` of the run (which stop the children and remove the
    temporary folder) runs.

    A second signal while cleaning up is ignored: the clean-up is bounded (each child gets 5 s
    after SIGTERM, then SIGKILL).
    """
    previous = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}

    def handler(signum: int, frame: Any) -> None:
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        raise StopSignal(signum)

    for sig in STOP_SIGNALS:
        signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def check_outputs(args: argparse.Namespace) -> None:
    """Everything the run will write, and matplotlib, before anything starts."""
    if not args.no_plot:
        check_output_file(args.plot, "--plot")
        require_matplotlib()
    check_output_file(args.log, "--log")


def run(args: argparse.Namespace) -> int:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from ..mission.geodesy import LocalFrame

    check_outputs(args)
    mission_file = resolve_mission(args.mission)
    mission = load_mission(mission_file)
    vessel_name, warning = vessel_name_for(args.vessel, mission.vessel)
    if warning is not None:
        print(f"usv-companion: warning: {warning}", file=sys.stderr)
    vessel = load_vessel(vessel_name)
    origin = mission.origin or (0.0, 0.0)
    frame = LocalFrame(*origin)
    duration = args.duration
    if duration is None:
        lap = mission.path.length / max(mission.u_d, 0.1)
        duration = min(MAX_CLOSED_S, lap) if mission.path.closed else min(MAX_OPEN_S, lap + 10)
    samples = Samples()
    interrupted: StopSignal | None = None
    t_engaged: float | None = None
    with contextlib.ExitStack() as stack:
        stack.enter_context(stop_signals())
        tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="usv-demo-"))
        daemon_csv = str(Path(tmp) / "daemon.csv")
        report_file = str(Path(tmp) / "report.json")
        try:
            listener = _telemetry_listener(source_system=254)
            stack.callback(listener.close)
            gcs_port = int(listener.port.getsockname()[1])
            daemon_argv = [
                sys.executable,
                "-m",
                "usv_companion.cli",
                "run",
                "--connect",
                "udpin:127.0.0.1:0",
                "--mission",
                mission_file,
                "--vessel",
                vessel.name if args.vessel is None else args.vessel,
                "--output",
                args.output,
                "--rate",
                f"{args.rate:g}",
                "--auto-engage",
                "--log",
                daemon_csv,
                "--report-json",
                report_file,
            ]
            with start("usv-companion run", daemon_argv) as daemon:
                line = daemon.wait_line("link: local address", START_TIMEOUT_S)
                daemon_port = int(line.rsplit(":", 1)[1])
                st = mission.initial
                sitl_argv = [
                    sys.executable,
                    "-m",
                    "sitl.cli",
                    "--vessel",
                    vessel.name if args.vessel is None else args.vessel,
                    "--origin",
                    f"{origin[0]},{origin[1]}",
                    "--out",
                    f"udp:127.0.0.1:{daemon_port}",
                    "--out",
                    f"udp:127.0.0.1:{gcs_port}",
                    *args.sitl_arg,
                ]
                if st is not None:
                    sitl_argv.append(
                        f"--initial={st.x},{st.y},{math.degrees(st.psi)},{st.u},{st.v},"
                        f"{math.degrees(st.r)}"
                    )
                try:
                    with start("usv-sitl", sitl_argv) as sitl:
                        sitl.wait_line("usv-sitl ready", START_TIMEOUT_S)
                        vehicle = _wait_for_vehicle(listener, f"udpin:127.0.0.1:{gcs_port}", 10.0)
                        for msg_id in (
                            mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                            mavlink2.MAVLINK_MSG_ID_ATTITUDE,
                            mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                        ):
                            listener.mav.command_long_send(
                                vehicle.system,
                                vehicle.component,
                                mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                                0,
                                msg_id,
                                1e6 / TELEMETRY_HZ,
                                0,
                                0,
                                0,
                                0,
                                0,
                            )
                        print(f"demo: following {mission.name} on {vessel.name}", file=sys.stderr)
                        daemon.wait_line("-> ENGAGED", START_TIMEOUT_S)
                        t_engaged = time.time()
                        follow(listener, mission, frame, samples, daemon, t_engaged, duration)
                        daemon.stop()
                except StopSignal as exc:  # the children stop on the way out of the `with`s
                    interrupted = exc
                    daemon.stop()
                if sys.stderr.isatty():
                    sys.stderr.write("\n")
                for out in daemon.lines:
                    if out.startswith(("loop rate", "tick ", "telemetry ", "rejected", "exit:")):
                        print(f"daemon: {out}", file=sys.stderr)
        except StopSignal as exc:
            interrupted = exc
        if interrupted is not None:
            followed = 0.0 if t_engaged is None else time.time() - t_engaged
            print(
                f"demo: interrupted by {interrupted} after {followed:.1f} s of following; "
                "usv-sitl and the daemon are stopped",
                file=sys.stderr,
            )
            try:
                columns = truth_columns(mission, samples, read_daemon_log(daemon_csv))
            except (UsvError, OSError, ValueError, IndexError):
                print("demo: nothing was followed yet: no metrics", file=sys.stderr)
                return 128 + interrupted.signum
            if len(columns["t"]) < 2:
                print("demo: nothing was followed yet: no metrics", file=sys.stderr)
                return 128 + interrupted.signum
            print("demo: partial metrics, of what was followed so far:", file=sys.stderr)
        else:
            columns = truth_columns(mission, samples, read_daemon_log(daemon_csv))
    metrics = demo_metrics(columns, mission, vessel, args.rate)
    if args.json:
        print(json.dumps(metrics))
    else:
        print(format_table(metrics, args.output))
    if interrupted is not None:
        return 128 + interrupted.signum
    if args.log:
        _write_log(columns, args.log)
    if not args.no_plot and args.plot:
        from ..plot import plot_run

        plot_run(columns, mission.path, args.plot, title=f"{mission.name} over MAVLink, usv-sitl")
        print(f"demo: plot written to {args.plot}", file=sys.stderr)
    return 0


def demo_metrics(
    columns: dict[str, np.ndarray], mission: Mission, vessel: Any, rate_hz: float
) -> dict[str, Any]:
    """The keys of ``simulate --json``, with the settle times of
    :func:`usv_companion.metrics.robust_settle_time` (measured telemetry has stray samples)."""
    result = SimResult(
        columns,
        mission,
        vessel,
        mission.guidance,
        SimConfig(duration=float(columns["t"][-1]), control_dt=1.0 / rate_hz, mode="zoh"),
        saturated_time_s=_saturated_s(columns),
    )
    metrics = result.metrics()
    t = columns["t"]
    y_settle = robust_settle_time(t, columns["y_e"], SETTLE_Y_E_M)
    metrics["y_e_settle_s"] = y_settle
    metrics["y_e_settle_fine_s"] = robust_settle_time(t, columns["y_e"], SETTLE_Y_E_FINE_M)
    metrics["x_e_settle_s"] = robust_settle_time(t, columns["x_e"], SETTLE_X_E_M)
    metrics["u_settle_s"] = robust_settle_time(t, columns["u"] - columns["u_d"], SETTLE_U_M_S)
    after = t >= y_settle if y_settle is not None else np.zeros_like(t, dtype=bool)
    metrics["y_e_rms_after_settle_m"] = (
        float(np.sqrt(np.mean(columns["y_e"][after] ** 2))) if np.any(after) else None
    )
    return metrics


def _g(value: float | None, fmt: str = ".2f") -> str:
    return "never" if value is None else format(value, fmt)


def format_table(m: dict[str, Any], output: str) -> str:
    """The demo's summary: one figure a line, with its unit, then what the figures mean."""
    final = m["final"]
    rows: list[tuple[str, str, str]] = [
        (f"cross-track |y_e| < {SETTLE_Y_E_M:g} m from", _g(m["y_e_settle_s"]), "s"),
        (f"cross-track |y_e| < {SETTLE_Y_E_FINE_M:g} m from", _g(m["y_e_settle_fine_s"]), "s"),
        (f"along-track |x_e| < {SETTLE_X_E_M:g} m from", _g(m["x_e_settle_s"]), "s"),
        (f"speed |u - u_d| < {SETTLE_U_M_S:g} m/s from", _g(m["u_settle_s"]), "s"),
        ("RMS y_e, whole run", _g(m["y_e_rms_m"], ".3f"), "m"),
        ("RMS y_e, once settled (0.1 m)", _g(m["y_e_rms_after_settle_m"], ".4f"), "m"),
        ("final along-track error x_e", f"{final['x_e']:+.4f}", "m"),
        ("final cross-track error y_e", f"{final['y_e']:+.4f}", "m"),
        ("final course error phi_e", f"{math.degrees(final['phi_e']):+.3f}", "deg"),
        ("final surge speed u", f"{final['u']:.3f}", "m/s"),
        ("peak surge force |tau_u|", f"{m['peak_tau_u']:.1f}", "N"),
        ("peak yaw moment |tau_r|", f"{m['peak_tau_r']:.1f}", "N m"),
        ("time at an actuator limit", f"{m['saturated_s']:.2f}", "s"),
    ]
    width = max(len(r[0]) for r in rows)
    lines = [
        f"{m['mission']} on {m['vessel']}: {m['guidance']} guidance, output {output}, "
        f"{m['duration_s']:.1f} s followed (metrics from the SITL's telemetry)",
        "",
    ]
    lines += [f"  {name:<{width}}  {value:>9}  {unit}" for name, value, unit in rows]
    notes = (
        "x_e, y_e: position error along and across the path at the daemon's path parameter s "
        "(eq. 3); phi_e: course (heading + drift angle) minus the path's direction. A settle "
        "time is the first time after which the error stays inside the band, ignoring "
        f"excursions shorter than {MAX_EXCURSION_S:g} s (a late telemetry sample); 'never': "
        "outside the band at the end. Over MAVLink, Rover's MANUAL mode takes the throttle in "
        "whole percent (truncated), so the boat holds u a few cm/s below u_d and a steady y_e "
        "of 1-2 cm can remain, as the law assumes the force it asked for; simulate (no MAVLink) "
        "converges to 0. --json prints the same figures as JSON."
    )
    lines += ["", *textwrap.wrap(notes, width=96)]
    return "\n".join(lines)


@dataclass(frozen=True)
class _Heard:
    system: int
    component: int


def _telemetry_listener(source_system: int) -> Any:
    """A blocking pymavlink socket on 127.0.0.1 (port 0) that watches the SITL's telemetry.

    The demo is an observer beside the daemon, not a ground station: it never runs the mission
    protocol (that is :mod:`usv_companion.mission.exchange`, on the daemon's asyncio link)."""
    from pymavlink import mavutil

    return mavutil.mavlink_connection(
        "udpin:127.0.0.1:0",
        source_system=source_system,
        source_component=190,
        dialect="ardupilotmega",
        autoreconnect=False,
    )


def _wait_for_vehicle(conn: Any, label: str, timeout_s: float) -> _Heard:
    """The first autopilot HEARTBEAT on ``conn`` within ``timeout_s``; ProtocolError if none."""
    from ..errors import ProtocolError
    from ..mission.exchange import is_vehicle_heartbeat

    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=min(0.25, left))
        if msg is not None and is_vehicle_heartbeat(msg):
            return _Heard(msg.get_srcSystem(), msg.get_srcComponent())
    raise ProtocolError(f"timeout: no HEARTBEAT from a vehicle on {label} within {timeout_s:g} s")


def follow(
    conn: Any,
    mission: Mission,
    frame: Any,
    samples: Samples,
    daemon: Proc,
    t_engaged: float,
    duration: float | None,
) -> None:
    """Collect the SITL's telemetry until the duration is over or the mission is done."""
    last_att: tuple[float, float] | None = None
    last_vel: tuple[float, float] | None = None
    next_progress = 0.0
    mark = len(daemon.lines)
    while True:
        elapsed = time.time() - t_engaged
        if duration is not None and elapsed >= duration:
            return
        if daemon.has("-> DONE", mark) or daemon.popen.poll() is not None:
            return
        msg = conn.recv_match(
            type=["GLOBAL_POSITION_INT", "ATTITUDE", "LOCAL_POSITION_NED"],
            blocking=True,
            timeout=0.2,
        )
        if msg is None or msg.get_srcSystem() != 1:
            continue
        mtype = msg.get_type()
        if mtype == "ATTITUDE":
            last_att = (float(msg.yaw), float(msg.yawspeed))
        elif mtype == "LOCAL_POSITION_NED":
            last_vel = (float(msg.vx), float(msg.vy))
        elif last_att is not None:
            x, y = frame.to_local(msg.lat * 1e-7, msg.lon * 1e-7)
            vn, ve = last_vel if last_vel is not None else (msg.vx * 0.01, msg.vy * 0.01)
            samples.t.append(time.time())
            samples.boot_s.append(msg.time_boot_ms * 1e-3)
            samples.x.append(float(x))
            samples.y.append(float(y))
            samples.psi.append(last_att[0])
            samples.r.append(last_att[1])
            samples.vn.append(vn)
            samples.ve.append(ve)
            if elapsed >= next_progress:
                next_progress = elapsed + 2.0
                speed = math.hypot(vn, ve)
                progress(elapsed, duration, cross_track(mission, float(x), float(y)), speed)


def cross_track(mission: Mission, x: float, y: float) -> float:
    """Distance from (x, y) to the path at the projection (m): the progress line's |y_e|."""
    g = mission.path.eval(mission.path.project(x, y))
    return -math.sin(g.phi) * (x - g.x) + math.cos(g.phi) * (y - g.y)


def _saturated_s(columns: dict[str, np.ndarray]) -> float:
    t = columns["t"]
    sat = (columns["tau_u"] != columns["tau_u_cmd"]) | (columns["tau_r"] != columns["tau_r_cmd"])
    dt = np.diff(t, append=t[-1])
    return float(np.sum(dt[sat]))


def _write_log(columns: dict[str, np.ndarray], path: str) -> None:
    arr = np.column_stack([columns[c] for c in LOG_COLUMNS])
    np.savetxt(path, arr, delimiter=",", header=",".join(LOG_COLUMNS), comments="", fmt="%.9g")
