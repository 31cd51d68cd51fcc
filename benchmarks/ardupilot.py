"""The daemon, and ArduPilot's own AUTO, on the real autopilot: ArduPilot Rover 4.7 SITL (issue 12,
item 5).

Every case is one (mission, frame, output, environment):

* mission: a shipped ``missions/*.yaml``;
* frame: ``motorboat`` (rudder, profile ``ardupilot-motorboat``) or ``motorboat-skid`` (twin
  thrusters, SERVO1/3_FUNCTION 73/74, profile ``ardupilot-motorboat-skid``);
* output: the daemon's ``manual-rc`` or ``guided-rate``, or ``auto``: ArduPilot's own AUTO mode on
  the same mission, uploaded with ``usv-companion mission upload``;
* environment: ``calm`` (calm-boat.parm), ``wind`` (motorboat.parm after it: 3 m/s wind and
  waves) or ``current`` (PARAM_SET SIM_TIDE_SPEED 0.5, SIM_TIDE_DIR 90 before arming).

Each case runs ``ardurover`` in its own network namespace (tests/support/ardupilot.py), so cases
in parallel (``--jobs``) never collide. The errors are measured by an OBSERVER: the benchmark's
own link on SERIAL1 (tcp 5762, sysid 250), from ArduPilot's GLOBAL_POSITION_INT (position to
1e-7 deg, velocity over ground), projected onto the mission's path with the project's own path
code (``Path.project_near``, a tracking projection that follows s along the path, so a
figure-eight's crossing or the next line of a survey never captures it) and eq. (3) of
``usv_companion.frenet``. Where the start is ambiguous (no ``s0`` in the mission and the boat
as near to two branches, as at a figure-eight's crossing) one tracker per branch runs, and the
one with the least sum of y_e^2 is taken (:class:`MultiTracker`). Nothing is read from the
daemon's log but its ENGAGED line (time zero).

Per case (:func:`case_stats`):

* acquisition: the first time |y_e| < ``ACQUIRE_M`` with the course over ground within
  ``ACQUIRE_COURSE_DEG`` of the path's tangent;
* steady window: from max(``MIN_SETTLE_S`` after time zero, acquisition + ``SETTLE_S``) to the
  last sample ``END_MARGIN_M`` before the end of an open path (the stop), or to the end of the
  observation on a loop; corners are in it (following them is part of the job). RMS, mean and
  max |y_e| over it, and the mean speed over ground against the mean speed asked (the leg's
  speed at each sample's s);
* completed: s reached the end less ``END_TOL_M`` (WP_RADIUS of rover.parm) on an open path, or
  one full lap on a loop (the observation goes on to ``--laps`` laps);
* diverged: |y_e| > ``DIVERGED_M`` after acquisition, or, before it, more than ``DIVERGED_M``
  beyond the first sample's |y_e| (the case stops there);
* duration: time zero to completion (or to the end of the observation);
* truth: the same window's RMS and mean of y_e from the simulator's own position (SIMSTATE,
  ArduPilot's SITL truth), beside the EKF's: what the boat really did, and how far the
  estimate that both the daemon and AUTO steer by is from it.

Time zero is the daemon's ``-> ENGAGED`` line, or, for AUTO, the HEARTBEAT that shows AUTO and
armed. Speed in AUTO: WP_SPEED is set (PARAM_SET, confirmed) to the mission's first leg speed,
and the uploaded mission carries a DO_CHANGE_SPEED per leg; CRUISE_SPEED/CRUISE_THROTTLE are left
as rover.parm has them (5 m/s at 30 %): they are the throttle feed-forward's calibration, not a
target. The table gives the measured speed beside the asked one, so the match is on record.

Results: ``--out FILE.md`` and ``FILE.json`` beside it. Rows of earlier runs (other cases) are
kept from the JSON, each with the code revision it was run on, so one case can be rerun alone::

    .venv/bin/python benchmarks/ardupilot.py --mission paper-case2-line --frame motorboat \\
        --output manual-rc                     # one case, ~2.5 min
    .venv/bin/python benchmarks/ardupilot.py --jobs 3   # the whole matrix

A profile file in place of a frame's built-in profile (an identified or tuned one, issue 13),
and a mission file in place of a shipped mission (tuned gains are the mission's ``control:``
and ``guidance:``), make a variant of the cases: ``--tag`` names it (the id gets ``/TAG``, the
table's frame cell ``FRAME [TAG]``). Write those rows to their own file::

    .venv/bin/python benchmarks/ardupilot.py --mission paper-case2-line --output manual-rc \
        --vessel motorboat=benchmarks/results/ardupilot-motorboat-identified.yaml \
        --tag identified --out benchmarks/results/ardupilot-identified.md

Needs ARDUPILOT_SITL (default ../shared/ardupilot when it exists) and ``unshare -n``.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path as FsPath
from typing import Any

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
REPO = FsPath(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from usv_companion.frenet import serret_frenet_errors  # noqa: E402
from usv_companion.mission.geodesy import LocalFrame  # noqa: E402
from usv_companion.mission.loader import load_mission  # noqa: E402
from usv_companion.mission.model import Mission  # noqa: E402
from usv_companion.paths import Path  # noqa: E402

MISSIONS = (
    "paper-case2-line",
    "paper-case1-circle",
    "tight-corners",
    "figure-eight",
    "harbour-tour",
    "lawnmower-survey",
)
FRAMES = ("motorboat", "motorboat-skid")
OUTPUTS = ("manual-rc", "guided-rate", "auto")
ENVS = ("calm", "wind", "current")
PROFILE_FOR_FRAME = {
    "motorboat": "ardupilot-motorboat",
    "motorboat-skid": "ardupilot-motorboat-skid",
}
# the extra environments of issue 12's goals: the Case 2 line on the rudder frame
ENV_CASES = {
    "wind": ("paper-case2-line", "motorboat"),
    "current": ("paper-case2-line", "motorboat"),
}
TIDE_SPEED_M_S = 0.5  # SIM_TIDE_SPEED
TIDE_DIR_DEG = 90.0  # SIM_TIDE_DIR (ArduPilot SIM_Sailboat.cpp: the direction it comes from)

ACQUIRE_M = 1.0  # |y_e| below this ...
ACQUIRE_COURSE_DEG = 10.0  # ... and the course within this of the tangent: acquired
MIN_SETTLE_S = 20.0  # the window starts at least this long after time zero (s)
SETTLE_S = 10.0  # and this long after acquisition (s)
END_MARGIN_M = 10.0  # the window ends this far before the end of an open path (m)
END_TOL_M = 3.0  # completed within this of the end (m): WP_RADIUS in rover.parm
DIVERGED_M = 20.0  # |y_e| beyond this after acquisition: diverged (m)
LOCK_M = 10.0  # the tracking locks on when the boat is first this near the path (m)
TRACK_WINDOW_M = 15.0  # the tracking projection searches s_prev +- this (+ the distance moved)
PROGRESS_EVERY_S = 60.0  # a progress line per case this often (s)
STOPPED_M_S = 0.2  # slower than this over ground ...
STOPPED_FOR_S = 30.0  # ... for this long, after MIN_SETTLE_S: the boat has stopped (its end;
# a skid boat pivoting on the spot in AUTO is slow, 5 pi deg/s at full steer: SIM_Sailboat.cpp)
AUTO_MODE = 10  # Rover's custom_mode AUTO (Rover/mode.h)
OBS_RATE_HZ = 10.0  # GLOBAL_POSITION_INT on the observer's link
ENGAGE_TIMEOUT_S = 90.0


# --- measurement (pure) ------------------------------------------------------------------------


class PathTracker:
    """The arc length s of successive positions along ``path``, and the errors of eq. (3).

    Each position is projected with :meth:`Path.project_near` around the previous s, so the
    projection follows the boat along the path (it never jumps to another leg that passes
    nearby) and, on a closed path, s keeps counting laps (s > length on the second lap).
    """

    def __init__(self, path: Path, s_start: float = 0.0, window_m: float = TRACK_WINDOW_M):
        self.path = path
        self.s = float(s_start)
        self.window_m = window_m
        self._last: tuple[float, float] | None = None

    def update(self, x: float, y: float, course: float) -> tuple[float, float, float]:
        """(s, y_e, phi_e) of the position (x north, y east, m) with course over ground
        ``course`` (rad): y_e > 0 right of the path, phi_e the course error (eq. 3)."""
        moved = 0.0 if self._last is None else math.hypot(x - self._last[0], y - self._last[1])
        self._last = (x, y)
        self.s = self.path.project_near(x, y, self.s, self.window_m + 2.0 * moved)
        geo = self.path.eval(self.s)
        err = serret_frenet_errors(x, y, course, 0.0, geo)
        return self.s, float(err.y_e), float(err.phi_e)


def start_candidates(
    path: Path, x: float, y: float, s0: float | None = None, tie_m: float = 5.0
) -> list[float]:
    """Where along ``path`` a boat at (x, y) may be starting: ``[s0]`` when the mission gives
    s0, else every local minimum of the distance to the path within ``tie_m`` of the nearest
    (a figure-eight's crossing has two, one per branch; the daemon picks one by itself)."""
    if s0 is not None:
        return [float(s0)]
    n = int(min(max(path.length / 0.5, 64), 200_000)) + 1
    s = np.linspace(0.0, path.length, n, endpoint=not path.closed)  # closed: s = L is s = 0
    g = path.eval(s)
    d = np.hypot(g.x - x, g.y - y)
    if path.closed:
        prev, nxt = np.roll(d, 1), np.roll(d, -1)
    else:
        prev = np.concatenate([[np.inf], d[:-1]])
        nxt = np.concatenate([d[1:], [np.inf]])
    minima = np.nonzero((d <= prev) & (d <= nxt) & (d <= d.min() + tie_m))[0]
    found: list[float] = []

    def apart(a: float, b: float) -> float:
        gap = abs(a - b)
        return min(gap, path.length - gap) if path.closed else gap

    for i in minima:
        si = path.project_near(x, y, float(s[i]), 1.0)
        if path.closed:
            si %= path.length
        if all(apart(si, f) > 2.0 for f in found):
            found.append(si)
    return found or [path.project(x, y)]


class MultiTracker:
    """A :class:`PathTracker` per start candidate; the one whose sum of y_e^2 is the least so
    far is the boat's (the wrong branch of a crossing soon leaves the boat metres off)."""

    def __init__(self, path: Path, candidates: Sequence[float]):
        self.trackers = [PathTracker(path, s) for s in candidates]
        self.cost = np.zeros(len(self.trackers))

    def update(self, x: float, y: float, course: float) -> list[tuple[float, float, float]]:
        """(s, y_e, phi_e) of each hypothesis for this position (see PathTracker.update)."""
        out = [tr.update(x, y, course) for tr in self.trackers]
        self.cost += np.array([e[1] ** 2 for e in out])
        return out

    @property
    def best(self) -> int:
        return int(np.argmin(self.cost))


@dataclass
class Track:
    """What the observer saw, one row per GLOBAL_POSITION_INT after time zero."""

    t: list[float] = field(default_factory=list)  # s from time zero
    x: list[float] = field(default_factory=list)  # m north of the mission's origin
    y: list[float] = field(default_factory=list)  # m east
    s: list[float] = field(default_factory=list)  # m along the path (laps counted)
    y_e: list[float] = field(default_factory=list)  # m, cross-track error
    phi_e: list[float] = field(default_factory=list)  # rad, course error
    sog: list[float] = field(default_factory=list)  # m/s, speed over ground
    asked: list[float] = field(default_factory=list)  # m/s, the leg's speed at s
    y_e_true: list[float] = field(default_factory=list)  # m, the same from SIMSTATE (NaN: none)

    def add(self, t: float, x: float, y: float, s: float, y_e: float, phi_e: float,
            sog: float, asked: float, y_e_true: float = math.nan) -> None:  # fmt: skip
        for name, value in zip(
            ("t", "x", "y", "s", "y_e", "phi_e", "sog", "asked", "y_e_true"),
            (t, x, y, s, y_e, phi_e, sog, asked, y_e_true),
            strict=True,
        ):
            getattr(self, name).append(float(value))

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in asdict(self).items()}


def completion_target(length: float, closed: bool, s_lock: float = 0.0) -> float:
    """s at which the case counts as completed (m): the end less END_TOL_M, or one lap from
    ``s_lock``, where the tracking locked on."""
    return s_lock + length if closed else length - END_TOL_M


def case_stats(track: Track, length: float, closed: bool) -> dict[str, Any]:
    """The per-case figures of the module docstring from an observed track.

    Returns a dict with ``completed``, ``diverged``, ``t_acquired``, ``window`` (t and s bounds,
    samples, how chosen), ``rms``, ``mean``, ``max_abs`` (steady window, m), ``max_abs_all``
    (after acquisition), ``sog_mean``, ``asked_mean``, ``progress_m_s`` (ds/dt over the
    window), ``duration_s``, ``s_end`` (the last s) and ``length``. Values that cannot be had
    (no window) are None.
    """
    a = track.arrays()
    t, s, y_e, phi_e = a["t"], a["s"], a["y_e"], a["phi_e"]
    out: dict[str, Any] = {
        "length": float(length),
        "samples": int(t.size),
        "s_end": float(s[-1]) if t.size and np.isfinite(s[-1]) else None,
    }
    finite = np.nonzero(np.isfinite(s))[0]
    s_lock = float(s[finite[0]]) if finite.size else math.nan
    out["s_lock"] = s_lock if finite.size else None
    target = completion_target(length, closed, s_lock) if finite.size else math.inf
    done = np.nonzero(s >= target)[0] if t.size else np.array([], dtype=int)
    out["completed"] = bool(done.size)
    out["duration_s"] = float(t[done[0]] if done.size else (t[-1] if t.size else 0.0))
    ok = (np.abs(y_e) < ACQUIRE_M) & (np.abs(phi_e) < math.radians(ACQUIRE_COURSE_DEG))
    acq = np.nonzero(ok)[0]
    if not acq.size:
        out.update(
            diverged=bool(t.size == 0 or np.max(np.abs(y_e)) > DIVERGED_M + abs(y_e[0])),
            t_acquired=None,
            window=None, rms=None, mean=None, max_abs=None, max_abs_all=None, sog_mean=None,
            asked_mean=None, progress_m_s=None,
        )  # fmt: skip
        return out
    i_acq = int(acq[0])
    out["t_acquired"] = float(t[i_acq])
    after = np.abs(y_e[i_acq:])
    out["max_abs_all"] = float(after.max())
    out["diverged"] = bool(after.max() > DIVERGED_M)
    t0 = max(MIN_SETTLE_S, float(t[i_acq]) + SETTLE_S)
    sel = t >= t0
    if not closed:
        sel &= s <= length - END_MARGIN_M
    idx = np.nonzero(sel)[0]
    if idx.size < 10:
        out.update(
            window=None, rms=None, mean=None, max_abs=None, sog_mean=None, asked_mean=None,
            progress_m_s=None,
        )  # fmt: skip
        return out
    w = y_e[idx]
    out["window"] = {
        "t0": float(t[idx[0]]),
        "t1": float(t[idx[-1]]),
        "s0": float(s[idx[0]]),
        "s1": float(s[idx[-1]]),
        "samples": int(idx.size),
        "rule": (
            f"from max({MIN_SETTLE_S:g} s, acquisition + {SETTLE_S:g} s) to "
            + ("the end of the observation" if closed else f"{END_MARGIN_M:g} m before the end")
        ),
    }
    out["rms"] = float(np.sqrt(np.mean(w**2)))
    out["mean"] = float(np.mean(w))
    out["max_abs"] = float(np.max(np.abs(w)))
    true = a["y_e_true"][idx] if a["y_e_true"].size == t.size else np.array([])
    true = true[np.isfinite(true)]
    out["rms_true"] = float(np.sqrt(np.mean(true**2))) if true.size >= 10 else None
    out["mean_true"] = float(np.mean(true)) if true.size >= 10 else None
    out["sog_mean"] = float(np.mean(a["sog"][idx]))
    out["asked_mean"] = float(np.mean(a["asked"][idx]))
    dt = float(t[idx[-1]] - t[idx[0]])
    out["progress_m_s"] = float((s[idx[-1]] - s[idx[0]]) / dt) if dt > 0 else None
    return out


# --- cases ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    mission: str  # stem of missions/NAME.yaml
    frame: str
    output: str  # manual-rc, guided-rate or auto
    env: str = "calm"
    vessel: str | None = None  # a profile file in place of PROFILE_FOR_FRAME's (--vessel)
    mission_path: str | None = None  # a mission file in place of missions/NAME.yaml
    variant: str = ""  # names the two above (--tag); part of the id

    @property
    def id(self) -> str:
        base = f"{self.mission}/{self.frame}/{self.output}/{self.env}"
        return f"{base}/{self.variant}" if self.variant else base

    @property
    def profile(self) -> str | None:
        if self.output == "auto":
            return None
        return self.vessel or PROFILE_FOR_FRAME[self.frame]

    @property
    def mission_file(self) -> FsPath:
        if self.mission_path:
            return FsPath(self.mission_path).resolve()
        return REPO / "missions" / f"{self.mission}.yaml"


def all_cases() -> list[Case]:
    """The matrix: every mission x frame x output in calm water, plus the extra environments
    (wind, current) on the Case 2 line, rudder frame, every output."""
    cases = [Case(m, f, o) for m in MISSIONS for f in FRAMES for o in OUTPUTS]
    for env, (m, f) in ENV_CASES.items():
        cases += [Case(m, f, o, env) for o in OUTPUTS]
    return cases


def select_cases(
    cases: Sequence[Case],
    missions: Sequence[str] | None = None,
    frames: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
    envs: Sequence[str] | None = None,
) -> list[Case]:
    """The cases whose fields are in each given filter (None: any)."""
    return [
        c
        for c in cases
        if (not missions or c.mission in missions)
        and (not frames or c.frame in frames)
        and (not outputs or c.output in outputs)
        and (not envs or c.env in envs)
    ]


def nominal_duration_s(mission: Mission, laps: float) -> float:
    """Time to run the mission at its legs' speeds (s); a loop ``laps`` times."""
    one = sum(leg.length / leg.speed for leg in mission.legs)
    return one * (laps if mission.path.closed else 1.0)


def default_timeout_s(mission: Mission, laps: float) -> float:
    """Per-case observation timeout: 1.5 x the nominal duration + 60 s."""
    return 1.5 * nominal_duration_s(mission, laps) + 60.0


# --- running a case (I/O) ---------------------------------------------------------------------


class Stopped(Exception):
    """The run was interrupted (Ctrl-C, SIGTERM)."""


STOP = threading.Event()
_print_lock = threading.Lock()


def progress(case: Case, text: str) -> None:
    with _print_lock:
        stamp = datetime.now(UTC).strftime("%H:%M:%S")
        print(f"[{stamp}] {case.id}: {text}", file=sys.stderr, flush=True)


def git_revision() -> str:
    """HEAD's short hash, with ``+dirty`` when tracked files differ from it."""
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short=10", "HEAD"], cwd=REPO, capture_output=True,
            text=True, timeout=10, check=True,
        ).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
            capture_output=True, text=True, timeout=10,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


def _command(link: Any, cmd: int, *params: float) -> None:
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    link.mav.command_long_send(link.target_system, link.target_component, cmd, 0, *p)


def _engage_auto(link: Any, timeout: float = 20.0) -> None:
    """Mode AUTO and armed, asked from the observer's link (DO_SET_MODE, COMPONENT_ARM_DISARM)
    and confirmed by the vehicle's HEARTBEAT."""
    from pymavlink import mavutil

    from tests.support.ardupilot import wait_message

    ml = mavutil.mavlink
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        _command(link, ml.MAV_CMD_DO_SET_MODE, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AUTO_MODE)
        _command(link, ml.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        hb = wait_message(
            link, "HEARTBEAT", 1.0,
            lambda m: m.get_srcComponent() == 1 and m.type != ml.MAV_TYPE_GCS,
        )  # fmt: skip
        if (
            hb is not None
            and hb.custom_mode == AUTO_MODE
            and hb.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED
        ):
            return
    raise RuntimeError(f"the vehicle did not report AUTO and armed within {timeout:g} s")


def _upload(sitl: Any, mission_file: FsPath) -> str:
    """``usv-companion mission upload`` in the SITL's namespace; its output."""
    from tests.support.ardupilot import PORT_SERIAL0

    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = sitl.popen(
        [sys.executable, "-m", "usv_companion.cli", "mission", "upload", str(mission_file),
         "--connect", f"tcp:127.0.0.1:{PORT_SERIAL0}"],
        cwd=str(REPO), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    out, err = proc.communicate(timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"mission upload failed ({proc.returncode}): {err.strip()[-500:]}")
    return (out + err).strip()


def observe(
    link: Any,
    mission: Mission,
    t_zero: float,
    laps: float,
    limit_s: float,
    case: Case,
    alive: Callable[[], bool],
) -> tuple[Track, str]:
    """GLOBAL_POSITION_INT on the observer's link, tracked along the mission's path, until s
    reaches the end (less END_TOL_M; a loop: ``laps`` laps from where the tracking locked on),
    the boat diverges, ``alive()`` fails or ``limit_s`` after time zero.

    The tracking locks on when the boat is first within LOCK_M of the path (a boat at a
    circle's centre is as near to every point of it); before that, s is NaN and y_e the
    distance to the nearest point of the path, signed as eq. (3) there.

    Times are the vehicle's time_boot_ms, anchored at the first sample's arrival (wall).
    Returns the track and why it ended.
    """
    from tests.support.ardupilot import wait_message

    frame = LocalFrame(*(mission.origin or (0.0, 0.0)))
    path = mission.path
    tracker: MultiTracker | None = None
    locks: list[float] = []
    stop_at_s = math.inf
    speeds = mission.speeds
    tracks = [Track()]
    track = tracks[0]
    boot0: float | None = None
    t_base = 0.0
    acquired = False
    moving_at = 0.0  # the last time the boat was faster than STOPPED_M_S
    true_xy: tuple[Any, Any] | None = None  # the last SIMSTATE position (x, y)
    next_progress = PROGRESS_EVERY_S
    while True:
        if STOP.is_set():
            raise Stopped
        if not alive():
            return track, "the daemon exited"
        msg = wait_message(link, ["GLOBAL_POSITION_INT", "SIMSTATE"], 1.0)
        if msg is not None and msg.get_type() == "SIMSTATE":
            true_xy = frame.to_local(msg.lat * 1e-7, msg.lng * 1e-7)
            continue
        if msg is None:
            if track.t and time.monotonic() - t_zero > limit_s:
                return track, "time limit"
            continue
        if boot0 is None:
            boot0 = msg.time_boot_ms * 1e-3
            t_base = time.monotonic() - t_zero
        t = t_base + (msg.time_boot_ms * 1e-3 - boot0)
        x, y = frame.to_local(msg.lat * 1e-7, msg.lon * 1e-7)
        vn, ve = msg.vx * 1e-2, msg.vy * 1e-2
        if tracker is None:
            s_near = path.project(float(x), float(y))
            err = serret_frenet_errors(x, y, math.atan2(ve, vn), 0.0, path.eval(s_near))
            near = path.eval(s_near)
            if math.hypot(x - near.x, y - near.y) > LOCK_M:
                track.add(t, x, y, math.nan, err.y_e, err.phi_e, math.hypot(vn, ve),
                          speeds.at(s_near), math.nan)  # fmt: skip
                s, y_e = math.nan, float(err.y_e)
                if abs(y_e) > DIVERGED_M + abs(track.y_e[0]):
                    return track, f"diverged: y_e {y_e:+.1f} m at t {t:.0f} s"
                if t > limit_s:
                    return track, "time limit"
                continue
            tracker = MultiTracker(path, start_candidates(path, float(x), float(y)))
            tracks = [copy.deepcopy(track) for _ in tracker.trackers]
            locks = [tr.s for tr in tracker.trackers]
        for tr, (s, y_e, phi_e) in zip(
            tracks, tracker.update(float(x), float(y), math.atan2(ve, vn)), strict=True
        ):
            s_in = s % path.length if path.closed else s
            y_e_true = math.nan
            if true_xy is not None:  # the simulator's truth, about the same s
                xt, yt = float(true_xy[0]), float(true_xy[1])
                st = path.project_near(xt, yt, s, 5.0)
                y_e_true = float(serret_frenet_errors(xt, yt, 0.0, 0.0, path.eval(st)).y_e)
            tr.add(t, x, y, s, y_e, phi_e, math.hypot(vn, ve), speeds.at(s_in), y_e_true)
        track = tracks[tracker.best]
        s, y_e, phi_e = track.s[-1], track.y_e[-1], track.phi_e[-1]
        if path.closed:
            stop_at_s = locks[tracker.best] + laps * path.length
        else:
            stop_at_s = path.length - END_TOL_M
        if abs(y_e) < ACQUIRE_M and abs(phi_e) < math.radians(ACQUIRE_COURSE_DEG):
            acquired = True
        if abs(y_e) > (DIVERGED_M if acquired else DIVERGED_M + abs(track.y_e[0])):
            return track, f"diverged: y_e {y_e:+.1f} m at t {t:.0f} s"
        if s >= stop_at_s:
            return track, "reached the end"
        if math.hypot(vn, ve) >= STOPPED_M_S or t < MIN_SETTLE_S:
            moving_at = t
        elif t - moving_at > STOPPED_FOR_S:
            return track, f"stopped at s {s:.0f} m"
        if t > limit_s:
            return track, "time limit"
        if t >= next_progress:
            next_progress += PROGRESS_EVERY_S
            progress(case, f"t {t:4.0f} s, s {s:6.1f} / {stop_at_s:.0f} m, y_e {y_e:+.2f} m")


@dataclass(frozen=True)
class Settings:
    laps: float = 1.5  # laps observed on a loop mission
    timeout_s: float | None = None  # per-case observation timeout; None: default_timeout_s
    max_s: float | None = None  # cap on the observation (s after time zero); None: none
    logs: FsPath | None = None  # keep the daemon's CSV run logs here


def run_case(case: Case, settings: Settings) -> dict[str, Any]:
    """One case, start to finish: a dict for the JSON (figures of :func:`case_stats`, the case,
    how it ended). Every process it starts is stopped before it returns."""
    import pytest
    from pymavlink import mavutil

    from tests.support.ardupilot import PORT_SERIAL0, request_interval, set_param, start_ardupilot

    mission = load_mission(case.mission_file)
    row: dict[str, Any] = {
        "id": case.id, **asdict(case), "revision": REVISION,
        # repo-relative where inside it, so a row reads the same from any checkout
        "vessel": case.vessel and _rel(FsPath(case.vessel).resolve()),
        "mission_path": case.mission_path and _rel(FsPath(case.mission_path).resolve()),
        "profile": case.profile and _rel(FsPath(case.profile).resolve())
        if case.vessel else case.profile,
        "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "speed_asked": mission.u_d,
        "load_avg_start": round(os.getloadavg()[0], 2),  # the machine is shared: for context
    }  # fmt: skip
    limit = settings.timeout_s or default_timeout_s(mission, settings.laps)
    capped = settings.max_s is not None and settings.max_s < limit
    if capped:
        limit = float(settings.max_s)  # type: ignore[arg-type]
    row["limit_s"] = limit
    row["capped"] = capped
    extra = ("motorboat.parm",) if case.env == "wind" else ()
    progress(case, f"starting ({'capped at ' if capped else 'timeout '}{limit:.0f} s)")
    t_start = time.monotonic()
    daemon = None
    try:
        with start_ardupilot(case.frame, extra_defaults=extra) as sitl:
            if STOP.is_set():
                raise Stopped
            obs = sitl.link
            request_interval(obs, mavutil.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, OBS_RATE_HZ)
            request_interval(obs, mavutil.mavlink.MAVLINK_MSG_ID_SIMSTATE, OBS_RATE_HZ)
            if case.env == "current":
                set_param(obs, "SIM_TIDE_SPEED", TIDE_SPEED_M_S)
                set_param(obs, "SIM_TIDE_DIR", TIDE_DIR_DEG)
            if case.output == "auto":
                row["upload"] = _upload(sitl, case.mission_file).splitlines()[-1:]
                row["wp_speed"] = set_param(obs, "WP_SPEED", mission.u_d)
                _engage_auto(obs)
                t_zero = time.monotonic()

                def alive() -> bool:
                    return sitl.proc.poll() is None
            else:
                args = [
                    "--connect", f"tcp:127.0.0.1:{PORT_SERIAL0}", "--mission",
                    str(case.mission_file), "--vessel", str(case.profile), "--output",
                    case.output, "--auto-engage", "--no-tlog",
                ]  # fmt: skip
                if settings.logs is not None:
                    settings.logs.mkdir(parents=True, exist_ok=True)
                    name = case.id.replace("/", "_")
                    args += ["--log", str(settings.logs.resolve() / f"{name}.csv")]
                daemon = sitl.run_daemon(*args)
                deadline = time.monotonic() + ENGAGE_TIMEOUT_S
                while True:  # wait for ENGAGED, interruptibly
                    if STOP.is_set():
                        raise Stopped
                    try:
                        t_zero, _ = daemon.wait_for_line("-> ENGAGED", timeout=1.0)
                        break
                    except AssertionError:
                        if daemon.proc.poll() is not None or time.monotonic() > deadline:
                            raise RuntimeError(
                                "the daemon did not engage: "
                                + " | ".join(daemon.log().splitlines()[-6:])
                            ) from None
                d = daemon

                def alive() -> bool:
                    return d.proc.poll() is None and sitl.proc.poll() is None

            row["engage_s"] = t_zero - t_start
            progress(case, f"engaged {t_zero - t_start:.1f} s after start")
            track, why = observe(obs, mission, t_zero, settings.laps, limit, case, alive)
            row["ended"] = why
            if STOP.is_set():  # Ctrl-C reaches the daemon too: its exit is no result
                raise Stopped
            if daemon is not None:
                row["daemon_alive_at_end"] = daemon.proc.poll() is None
                if daemon.proc.poll() is None:
                    row["daemon_exit"] = daemon.terminate(timeout=10)
                else:
                    row["daemon_exit"] = daemon.proc.returncode
                    row["daemon_log_tail"] = daemon.log().splitlines()[-8:]
        row["status"] = "ok"
        row.update(case_stats(track, mission.path.length, mission.path.closed))
        row["_track"] = track  # for --tracks and --plot; not in the JSON
    except Stopped:
        row["status"] = "interrupted"
    except pytest.skip.Exception as exc:  # sitl_paths: no ARDUPILOT_SITL, no unshare -n
        row["status"] = "error"
        row["error"] = f"ArduPilot SITL unavailable: {exc}"
    except Exception as exc:  # a case's failure is its row, not the end of the run
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc().splitlines()[-6:]
    row["wall_s"] = time.monotonic() - t_start
    row["load_avg_end"] = round(os.getloadavg()[0], 2)
    progress(case, summary_line(row))
    return row


def summary_line(row: dict[str, Any]) -> str:
    if row.get("status") != "ok":
        return f"{row.get('status')}: {row.get('error', '')}"
    parts = [
        "completed" if row["completed"] else "NOT completed",
        "DIVERGED" if row["diverged"] else "",
        f"RMS {row['rms']:.3f} m, mean {row['mean']:+.3f} m, max {row['max_abs']:.2f} m"
        if row.get("rms") is not None
        else "no steady window",
        f"speed {row['sog_mean']:.2f} ({row['asked_mean']:.2f})"
        if row.get("sog_mean") is not None
        else "",
        f"{row['duration_s']:.0f} s ({row.get('ended')})",
    ]
    return "; ".join(p for p in parts if p)


# --- results ----------------------------------------------------------------------------------


def _order(row: dict[str, Any]) -> tuple[int, int, int, int]:
    def index(seq: Sequence[str], v: str) -> int:
        return seq.index(v) if v in seq else len(seq)

    return (
        index(MISSIONS, row["mission"]),
        index(ENVS, row["env"]),
        index(FRAMES, row["frame"]),
        index(OUTPUTS, row["output"]),
    )


def _f(v: Any, fmt: str) -> str:
    return "" if v is None else format(v, fmt)


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The results table (and how it was measured) as markdown."""
    revs = sorted({r.get("revision", "?") for r in rows})
    plain = [r for r in rows if not r.get("variant")]
    lines = [
        "# The daemon and ArduPilot AUTO on ArduPilot Rover 4.7 SITL",
        "",
        "Written by `benchmarks/ardupilot.py` (its docstring has the method); the numbers come "
        "from ArduPilot's own GLOBAL_POSITION_INT on a second port (SERIAL1, tcp 5762), "
        "projected onto the mission's path with `Path.project_near` and eq. (3), not from the "
        "daemon. ardurover: V4.7.0-dev at ArduPilot commit 2598e9d (../shared/ardupilot).",
        "",
        f"Code revision(s): {', '.join(f'`{r}`' for r in revs)} (per row in the JSON beside "
        "this file).",
        "",
        "- **Frames and profiles**: `motorboat` (rudder; SERVO1/3_FUNCTION 26/70) with "
        "`ardupilot-motorboat`; `motorboat-skid` (rover-skid.parm; 73/74) with "
        "`ardupilot-motorboat-skid`. `auto` is ArduPilot's AUTO on the same mission, uploaded "
        "with `usv-companion mission upload`.",
        f"- **Environments**: calm (calm-boat.parm); wind (motorboat.parm after it: 3 m/s wind "
        f"and waves); current (PARAM_SET SIM_TIDE_SPEED {TIDE_SPEED_M_S:g}, SIM_TIDE_DIR "
        f"{TIDE_DIR_DEG:g} before arming).",
        "- **Time zero**: the daemon's `-> ENGAGED`, or the HEARTBEAT showing AUTO and armed.",
        f"- **Steady window**: from max({MIN_SETTLE_S:g} s, acquisition + {SETTLE_S:g} s) to "
        f"{END_MARGIN_M:g} m before the end of an open path, or to the end of the observation "
        f"on a loop ({ACQUIRE_M:g} m and {ACQUIRE_COURSE_DEG:g} deg of course: acquired). "
        "Corners are inside it.",
        f"- **Completed**: s within {END_TOL_M:g} m of the end, or one full lap of a loop; "
        "loops are observed for `--laps` laps. **Diverged**: |y_e| > "
        f"{DIVERGED_M:g} m after acquisition, or before it {DIVERGED_M:g} m more than at "
        "time zero (the case stops there).",
        "- **Speed**: mean speed over ground in the window (mean asked in brackets: the "
        "leg's speed). AUTO's speed was matched by setting WP_SPEED to the mission's first "
        "leg speed (PARAM_SET, confirmed); the uploaded mission also has a DO_CHANGE_SPEED per "
        "leg. CRUISE_SPEED/CRUISE_THROTTLE stay at rover.parm's 5 m/s at 30 % (the throttle "
        "feed-forward's calibration, not a target).",
        "- **One run per row**, on a shared machine (the JSON has the load average at each "
        "case's start and end): the daemon's loop is sensitive to scheduling, and reruns of a "
        "case can differ by more than the goals; rerun one with the filters, e.g. `--mission "
        "paper-case2-line --frame motorboat --output manual-rc --env wind`.",
        "- **Truth**: the same window's y_e from SIMSTATE (the simulator's own position, "
        "not the EKF's that the daemon and AUTO steer by).",
        "- **Duration**: time zero to completion, or to the end of the observation (a capped "
        "case says so in 'ended').",
        *variants_markdown(rows),
        "",
        *table_markdown(rows),
        "",
        *goals_markdown(plain),
    ]
    return "\n".join(lines) + "\n"


def variants_markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    """A line per variant (``--tag``): the profile and mission files its rows flew."""
    seen: dict[str, tuple[set[str], set[str]]] = {}
    for r in rows:
        if r.get("variant"):
            prof, miss = seen.setdefault(r["variant"], (set(), set()))
            prof.add(_rel(r.get("profile")))
            if r.get("mission_path"):
                miss.add(_rel(r["mission_path"]))
    if not seen:
        return []
    out = ["- **Variants** (`--tag`; the issue-12 goals below count only the plain rows):"]
    for tag, (prof, miss) in sorted(seen.items()):
        line = f"  - `{tag}`: profile {', '.join(f'`{p}`' for p in sorted(prof))}"
        if miss:
            line += f"; mission {', '.join(f'`{m}`' for m in sorted(miss))}"
        out.append(line)
    return out


def _rel(path: Any) -> str:
    """``path`` relative to the repository when inside it (the table is read from it)."""
    text = str(path)
    with contextlib.suppress(ValueError):
        return str(FsPath(text).relative_to(REPO))
    return text


def table_markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The per-case table."""
    lines = [
        "| mission | env | frame | output | completed | diverged | steady RMS y_e (m) | "
        "mean y_e (m) | max abs y_e (m) | truth RMS / mean (m) | speed (asked) m/s | "
        "duration (s) | window | ended |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=_order):
        frame = f"{r['frame']} [{r['variant']}]" if r.get("variant") else r["frame"]
        head = f"| {r['mission']} | {r['env']} | {frame} | {r['output']} |"
        if r.get("status") != "ok":
            error = str(r.get("error", "")).replace("|", "\\|").replace("\n", " ")
            lines.append(f"{head} {r.get('status')}: {error} |" + " |" * 9)
            continue
        w = r.get("window")
        window = f"{w['t0']:.0f}-{w['t1']:.0f} s, s {w['s0']:.0f}-{w['s1']:.0f} m" if w else "none"
        completed = (
            "yes" if r["completed"] else f"no (s {_f(r['s_end'], '.0f') or '-'}/{r['length']:.0f})"
        )
        speed = (
            f"{r['sog_mean']:.2f} ({r['asked_mean']:.2f})" if r.get("sog_mean") is not None else ""
        )
        truth = (
            f"{r['rms_true']:.3f} / {r['mean_true']:+.3f}" if r.get("rms_true") is not None else ""
        )
        ended = str(r.get("ended", "")).replace("|", "\\|")  # a table cell
        if r.get("capped") and ended == "time limit":
            ended = f"capped at {r['limit_s']:.0f} s"
        lines.append(
            f"{head} {completed} | {'**yes**' if r['diverged'] else 'no'} | "
            f"{_f(r.get('rms'), '.3f')} | {_f(r.get('mean'), '+.3f')} | "
            f"{_f(r.get('max_abs'), '.2f')} | {truth} | {speed} | {r['duration_s']:.0f} | "
            f"{window} | "
            f"{ended} |"
        )
    return lines


DAEMON_OUTPUTS = ("manual-rc", "guided-rate")


def goals(rows: Sequence[dict[str, Any]]) -> list[tuple[str, str, str, bool | None]]:
    """Issue 12's goals against the rows: (goal, case, figure, met); met None: not run."""
    ok = {r["id"]: r for r in rows if r.get("status") == "ok"}
    out: list[tuple[str, str, str, bool | None]] = []

    def get(case: Case) -> dict[str, Any] | None:
        return ok.get(case.id)

    for r in sorted(rows, key=_order):
        if r["env"] != "calm" or r["output"] not in DAEMON_OUTPUTS:
            continue
        good = r.get("status") == "ok" and r["completed"] and not r["diverged"]
        fig = (
            f"{'completed' if r.get('completed') else 'NOT completed'}, "
            f"{'DIVERGED' if r.get('diverged') else 'not diverged'}"
            if r.get("status") == "ok"
            else str(r.get("status"))
        )
        out.append(("completes, never diverges", r["id"], fig, good))

    def metric(goal: str, case: Case, key: str, limit: float, absolute: bool = False) -> None:
        r = get(case)
        if r is None or r.get(key) is None:
            out.append((goal, case.id, "not run" if r is None else "no steady window", None))
            return
        v = abs(r[key]) if absolute else r[key]
        out.append((goal, case.id, f"{r[key]:+.3f} m" if key == "mean" else f"{v:.3f} m",
                    v <= limit))  # fmt: skip

    for o in DAEMON_OUTPUTS:
        c = Case("paper-case2-line", "motorboat", o)
        metric("line 5 m/s, calm: RMS <= 0.05 m", c, "rms", 0.05)
        metric("line 5 m/s, calm: abs(mean) <= 0.02 m", c, "mean", 0.02, absolute=True)
        r = get(c)
        if r is not None and r.get("sog_mean") is not None:
            err = r["sog_mean"] / r["asked_mean"] - 1.0
            out.append(("line 5 m/s, calm: speed within 2 %", c.id,
                        f"{r['sog_mean']:.3f} m/s ({err:+.1%})", abs(err) <= 0.02))  # fmt: skip
        else:
            out.append(("line 5 m/s, calm: speed within 2 %", c.id, "not run", None))
    for o in DAEMON_OUTPUTS:
        c = Case("paper-case2-line", "motorboat", o, "wind")
        metric("line, 3 m/s wind and waves: RMS <= 0.10 m", c, "rms", 0.10)
    for f in FRAMES:
        for o in DAEMON_OUTPUTS:
            c = Case("paper-case1-circle", f, o)
            metric("circle R 50 m: abs(mean) <= 0.05 m", c, "mean", 0.05, absolute=True)
    for o in DAEMON_OUTPUTS:
        c = Case("paper-case2-line", "motorboat", o, "current")
        metric("line in a 0.5 m/s current: abs(mean) <= 0.1 m", c, "mean", 0.1, absolute=True)
    for r in sorted(rows, key=_order):
        if r["output"] not in DAEMON_OUTPUTS:
            continue
        auto = get(Case(r["mission"], r["frame"], "auto", r["env"]))
        mine = ok.get(r["id"])
        goal = "lower steady RMS than ArduPilot AUTO"
        if mine is None or auto is None or mine.get("rms") is None or auto.get("rms") is None:
            out.append((goal, r["id"], "not run or no steady window", None))
            continue
        note = "" if auto["completed"] else f" (AUTO {auto.get('ended')}: not comparable)"
        out.append((goal, r["id"], f"{mine['rms']:.3f} vs AUTO {auto['rms']:.3f} m{note}",
                    None if note else mine["rms"] < auto["rms"]))  # fmt: skip
    return out


def goals_markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    if not rows:  # a file of variants only: their goals are the variant's own
        return []
    g = goals(rows)
    met = sum(1 for *_, m in g if m)
    lines = [
        "## Issue 12's goals",
        "",
        f"{met} of {len(g)} met ({sum(1 for *_, m in g if m is None)} not measured).",
        "",
        "| goal | case | figure | met |",
        "|---|---|---|---|",
    ]
    for goal, case, fig, m in g:
        lines.append(
            f"| {goal} | {case} | {fig} | {'-' if m is None else ('yes' if m else '**no**')} |"
        )
    return lines


def merge_rows(old: Sequence[dict[str, Any]], new: Sequence[dict[str, Any]]) -> list[dict]:
    """Earlier rows, each replaced by a new row of the same case id; new ids appended."""
    by_id = {r["id"]: r for r in old}
    for r in new:
        by_id[r["id"]] = r
    return list(by_id.values())


def write_results(out: FsPath, rows: Sequence[dict[str, Any]], merge: bool = True) -> list[dict]:
    """``out`` (markdown) and ``out.json``, merged with the rows already in the JSON."""
    js = out.with_suffix(".json")
    old: list[dict[str, Any]] = []
    if merge and js.is_file():
        with contextlib.suppress(ValueError, KeyError):
            old = json.loads(js.read_text(encoding="utf-8"))["cases"]
    keep = [
        {k: v for k, v in r.items() if not k.startswith("_")}
        for r in rows
        if r.get("status") != "interrupted"
    ]
    merged = sorted(merge_rows(old, keep), key=_order)
    out.parent.mkdir(parents=True, exist_ok=True)
    js.write_text(
        json.dumps({"benchmark": "benchmarks/ardupilot.py", "cases": merged}, indent=1) + "\n",
        encoding="utf-8",
    )
    out.write_text(markdown(merged), encoding="utf-8")
    return merged


def write_track_csv(path: FsPath, track: Track) -> None:
    """The observed track, one row per GLOBAL_POSITION_INT (t from time zero, SI units)."""
    a = track.arrays()
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = list(a)
    np.savetxt(path, np.column_stack([a[c] for c in cols]), delimiter=",", fmt="%.4f",
               header=",".join(cols), comments="")  # fmt: skip


def plot_case(path: FsPath, row: dict[str, Any]) -> None:
    """Path and track (east right, north up) and y_e over time with the steady window."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mission = load_mission(REPO / "missions" / f"{row['mission']}.yaml")
    a = row["_track"].arrays()
    pts = mission.path.sample()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax1.plot(pts[:, 1], pts[:, 0], "k--", lw=0.8, label="path")
    ax1.plot(a["y"], a["x"], "C0", lw=1.0, label="boat (GLOBAL_POSITION_INT)")
    ax1.set_aspect("equal")
    ax1.set_xlabel("east (m)")
    ax1.set_ylabel("north (m)")
    ax1.legend(fontsize=8)
    ax2.plot(a["t"], a["y_e"], "C0", lw=0.8)
    w = row.get("window")
    if w:
        ax2.axvspan(w["t0"], w["t1"], color="C2", alpha=0.15, label="steady window")
        lim = max(1.0, 3.0 * float(row["max_abs"]))
        ax2.set_ylim(-lim, lim)
        ax2.legend(fontsize=8)
    ax2.set_xlabel("t from engage (s)")
    ax2.set_ylabel("y_e (m)")
    rms = "" if row.get("rms") is None else f": RMS {row['rms']:.3f} m, mean {row['mean']:+.3f} m"
    fig.suptitle(f"{row['id']}{rms}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


# --- CLI ----------------------------------------------------------------------------------------


REVISION = "unknown"


def _csv(kind: Sequence[str]) -> Callable[[str], list[str]]:
    def parse(text: str) -> list[str]:
        items = [t.strip() for t in text.split(",") if t.strip()]
        for t in items:
            if t not in kind:
                raise argparse.ArgumentTypeError(f"{t!r}: choose from {', '.join(kind)}")
        return items

    return parse


DEFAULT_OUT = REPO / "benchmarks" / "results" / "ardupilot.md"


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        description="The daemon (manual-rc, guided-rate) and ArduPilot AUTO on ArduPilot Rover "
        "SITL, every shipped mission on both boat frames; errors from an observer on SERIAL1.",
    )
    p.add_argument("--mission", type=_csv(MISSIONS), help="missions (comma list; default all)")
    p.add_argument("--frame", type=_csv(FRAMES), help="frames (comma list; default both)")
    p.add_argument("--output", type=_csv(OUTPUTS), help="outputs (comma list; default all)")
    p.add_argument("--env", type=_csv(ENVS), help="environments (comma list; default all)")
    p.add_argument("--jobs", type=int, default=3, help="cases in parallel (default 3)")
    p.add_argument(
        "--out", type=FsPath, default=DEFAULT_OUT,
        help="markdown results (and .json beside it); rows of other cases already in the "
        "JSON are kept (default benchmarks/results/ardupilot.md)",
    )  # fmt: skip
    p.add_argument("--no-merge", action="store_true", help="drop the rows already in the JSON")
    p.add_argument(
        "--timeout", type=float, metavar="S",
        help="per-case observation timeout (default 1.5 x the nominal duration + 60 s)",
    )  # fmt: skip
    p.add_argument(
        "--max-seconds", type=float, metavar="S",
        help="cap each case's observation at S s after time zero (a capped case is marked)",
    )  # fmt: skip
    p.add_argument("--laps", type=float, default=1.5, help="laps observed on a loop mission (1.5)")
    p.add_argument("--logs", type=FsPath, metavar="DIR", help="keep the daemon's CSV run logs")
    p.add_argument(
        "--tracks", type=FsPath, metavar="DIR", help="write each case's observed track (CSV)"
    )
    p.add_argument(
        "--plot", type=FsPath, metavar="DIR",
        help="a figure per case (PNG: path and track, y_e over time; needs matplotlib)",
    )  # fmt: skip
    p.add_argument(
        "--vessel", action="append", default=[], metavar="FRAME=PROFILE.yaml",
        help="fly FRAME with this profile file instead of its built-in one (repeatable); "
        "needs --tag and an --out of its own",
    )  # fmt: skip
    p.add_argument(
        "--mission-file", action="append", default=[], metavar="MISSION=FILE.yaml",
        help="fly MISSION from this file (e.g. with tuned gains) instead of missions/; "
        "needs --tag",
    )  # fmt: skip
    p.add_argument("--tag", default="", help="name of the --vessel/--mission-file variant")
    p.add_argument("--list", action="store_true", help="list the selected cases and exit")
    p.add_argument(
        "--render", action="store_true", help="only rewrite --out from the JSON beside it"
    )
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error("--jobs must be at least 1")
    args.vessel = _pairs(p, args.vessel, FRAMES, "--vessel")
    args.mission_file = _pairs(p, args.mission_file, MISSIONS, "--mission-file")
    if (args.vessel or args.mission_file) and not args.tag:
        p.error("--vessel and --mission-file need --tag (the variant's name in the ids)")
    if (args.vessel or args.mission_file) and args.out.resolve() == DEFAULT_OUT:
        p.error(f"--vessel/--mission-file rows go to an --out of their own, not {DEFAULT_OUT.name}")
    return args


def _pairs(
    p: argparse.ArgumentParser, items: Sequence[str], keys: Sequence[str], flag: str
) -> dict[str, str]:
    """``KEY=FILE`` items to a mapping; the key one of ``keys``, the file existing."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in keys:
            p.error(f"{flag} {item!r}: expected KEY=FILE with KEY one of {', '.join(keys)}")
        if not FsPath(value).is_file():
            p.error(f"{flag} {item!r}: no such file {value!r}")
        out[key] = str(FsPath(value).resolve())
    return out


def with_variant(
    cases: Sequence[Case], vessels: dict[str, str], missions: dict[str, str], tag: str
) -> list[Case]:
    """``cases`` flown with the profile files of ``vessels`` (by frame) and the mission files
    of ``missions`` (by mission), as the variant ``tag``; the cases no file applies to are
    dropped (they would repeat the plain rows)."""
    from dataclasses import replace

    out = []
    for c in cases:
        v, m = vessels.get(c.frame), missions.get(c.mission)
        if tag and v is None and m is None:
            continue
        out.append(replace(c, vessel=v, mission_path=m, variant=tag))
    return out


def _default_sitl() -> None:
    if "ARDUPILOT_SITL" not in os.environ:
        shared = REPO.parent / "shared" / "ardupilot"
        if (shared / "ardurover").is_file():
            os.environ["ARDUPILOT_SITL"] = str(shared)


@contextlib.contextmanager
def _interruptible() -> Iterator[None]:
    """SIGTERM as Ctrl-C: set STOP, so every case stops its processes and returns."""

    def on_term(signum: int, frame: Any) -> None:
        STOP.set()

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def main(argv: Sequence[str] | None = None) -> int:
    global REVISION
    args = parse_args(argv)
    cases = select_cases(all_cases(), args.mission, args.frame, args.output, args.env)
    if args.tag:
        cases = with_variant(cases, args.vessel, args.mission_file, args.tag)
    if not cases:
        print("no case matches the filters", file=sys.stderr)
        return 2
    if args.list:
        for c in cases:
            print(c.id)
        return 0
    if args.render:
        rows = json.loads(args.out.with_suffix(".json").read_text(encoding="utf-8"))["cases"]
        args.out.write_text(markdown(rows), encoding="utf-8")
        print(f"written: {args.out}", file=sys.stderr)
        return 0
    _default_sitl()
    REVISION = git_revision()
    settings = Settings(
        laps=args.laps, timeout_s=args.timeout, max_s=args.max_seconds, logs=args.logs
    )
    print(
        f"{len(cases)} case(s), {args.jobs} at a time, revision {REVISION}",
        file=sys.stderr, flush=True,
    )  # fmt: skip
    rows: list[dict[str, Any]] = []
    with _interruptible(), ThreadPoolExecutor(max_workers=args.jobs) as pool:
        # longest first, so the matrix ends soon after its longest case (LPT scheduling)
        nominal = {c: nominal_duration_s(load_mission(c.mission_file), args.laps) for c in cases}
        ordered = sorted(cases, key=lambda c: -nominal[c])
        futures = [pool.submit(run_case, c, settings) for c in ordered]
        try:
            for fut in as_completed(futures):
                rows.append(fut.result())
        except KeyboardInterrupt:
            STOP.set()
            print("interrupted: stopping every case", file=sys.stderr, flush=True)
            for fut in futures:
                fut.cancel()
            for fut in futures:
                if not fut.cancelled():
                    with contextlib.suppress(Exception):
                        rows.append(fut.result())
    for r in rows:
        if "_track" not in r:
            continue
        name = r["id"].replace("/", "_")
        if args.tracks is not None:
            write_track_csv(args.tracks / f"{name}.csv", r["_track"])
        if args.plot is not None:
            plot_case(args.plot / f"{name}.png", r)
    merged = write_results(args.out, rows, merge=not args.no_merge)
    ran = {r["id"] for r in rows}
    print("\n".join(table_markdown([r for r in merged if r["id"] in ran])))
    print(f"written: {args.out} and {args.out.with_suffix('.json')}", file=sys.stderr)
    return 130 if STOP.is_set() else 0


if __name__ == "__main__":
    sys.exit(main())
