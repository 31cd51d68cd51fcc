"""``usv-companion demo [MISSION]``: the main job, end to end on this machine.

It starts ``usv-sitl`` (the boat) and ``usv-companion run`` (the daemon) as two processes
talking MAVLink over UDP on 127.0.0.1, exactly as on a boat with a MAVLink router, lets the
daemon engage (``--auto-engage``) and follow the mission in real time, shows progress, then
stops both and reports:

* the metrics of ``simulate --json`` (same keys), computed from the **SITL's telemetry**
  (a second ``--out`` of the SITL to this process), not from the daemon's belief: position,
  heading and velocity as the vehicle reported them, against the path at the daemon's path
  parameter s (from its run log, aligned on the wall clock);
* the daemon's own exit report (loop rate, jitter, telemetry age, rejected messages);
* a plot (``--plot``, :func:`usv_companion.plot.plot_run`) and the run log (``--log``).

Open paths run until the daemon reports the end of the mission (at most 120 s), closed ones
(the paper's circle) for one lap, at most 60 s; ``--duration`` sets the time instead.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..columns import LOG_COLUMNS
from ..errors import UsvError
from ..frenet import serret_frenet_errors
from ..mission.loader import load_mission
from ..mission.model import Mission
from ..simulate import SimConfig, SimResult
from ..vessel_io import load_vessel

DEFAULT_MISSION = "missions/paper-case1-circle.yaml"
START_TIMEOUT_S = 30.0
TELEMETRY_HZ = 25.0  # what the demo asks the SITL for on its own link
MAX_CLOSED_S = 60.0  # a closed path runs one lap, at most this long (s)
MAX_OPEN_S = 120.0  # an open path runs to its end, at most this long (s)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "demo",
        help="run usv-sitl and the daemon on loopback, follow a mission, report and plot",
        description="The main job: usv-sitl and usv-companion run on 127.0.0.1, the mission "
        "followed in real time, metrics from the SITL's telemetry, a plot.",
    )
    p.add_argument("mission", nargs="?", default=DEFAULT_MISSION, help="mission YAML file")
    p.add_argument("--vessel", help="vessel profile (default: the mission's)")
    p.add_argument("--output", default="manual-rc", help="daemon output (default manual-rc)")
    p.add_argument("--rate", type=float, default=50.0, help="daemon loop rate, Hz (50)")
    p.add_argument("--duration", type=float, help="seconds to follow the path (see above)")
    p.add_argument("--plot", metavar="FILE.png", default="demo.png", help="plot (demo.png)")
    p.add_argument("--log", metavar="FILE.csv", help="run log from the SITL's telemetry")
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
    t = np.asarray(samples.t)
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


def run(args: argparse.Namespace) -> int:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from ..mission.geodesy import LocalFrame

    mission = load_mission(args.mission)
    vessel = load_vessel(args.vessel or mission.vessel or "cybership2-paper")
    origin = mission.origin or (0.0, 0.0)
    frame = LocalFrame(*origin)
    duration = args.duration
    if duration is None:
        lap = mission.path.length / max(mission.u_d, 0.1)
        duration = min(MAX_CLOSED_S, lap) if mission.path.closed else min(MAX_OPEN_S, lap + 10)
    tmp = tempfile.TemporaryDirectory(prefix="usv-demo-")
    daemon_csv = str(Path(tmp.name) / "daemon.csv")
    report_file = str(Path(tmp.name) / "report.json")
    listener = _telemetry_listener(source_system=254)
    gcs_port = int(listener.port.getsockname()[1])
    samples = Samples()
    try:
        daemon_argv = [
            sys.executable,
            "-m",
            "usv_companion.cli",
            "run",
            "--connect",
            "udpin:127.0.0.1:0",
            "--mission",
            args.mission,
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
                if sys.stderr.isatty():
                    sys.stderr.write("\n")
            for out in daemon.lines:
                if out.startswith(("loop rate", "tick ", "telemetry ", "rejected", "exit:")):
                    print(f"daemon: {out}", file=sys.stderr)
        columns = truth_columns(mission, samples, read_daemon_log(daemon_csv))
    finally:
        listener.close()
    result = SimResult(
        columns,
        mission,
        vessel,
        mission.guidance,
        SimConfig(duration=float(columns["t"][-1]), control_dt=1.0 / args.rate, mode="zoh"),
        saturated_time_s=_saturated_s(columns),
    )
    metrics = result.metrics()
    print(json.dumps(metrics))
    if args.log:
        _write_log(columns, args.log)
    if args.plot:
        from ..plot import plot_run

        plot_run(columns, mission.path, args.plot, title=f"{mission.name} over MAVLink, usv-sitl")
        print(f"demo: plot written to {args.plot}", file=sys.stderr)
    tmp.cleanup()
    return 0


@dataclasses.dataclass(frozen=True)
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
