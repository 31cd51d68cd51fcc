"""``usv-companion replay LOG.tlog``: a recorded telemetry log through telemetry -> law.

    usv-companion replay LOG.tlog --mission FILE [--vessel NAME|FILE] [--out FILE.csv]
                         [--output MODE] [--rate HZ] [--no-predict] [--compare]
                         [--tolerance PCT]

The vehicle's messages in the log (ours, or one a GCS recorded) go, in order and with their
recorded times, through the daemon's own :class:`usv_companion.mavlink.telemetry.Telemetry`,
prediction (:func:`usv_companion.predict.predict`), :class:`usv_companion.controller.Controller`
and :class:`usv_companion.mavlink.setpoints.SetpointEncoder`, as the daemon's tick does
(:mod:`usv_companion.daemon.service`). The set-points it would have sent are written as a CSV
with the run-log columns (:mod:`usv_companion.columns`) and summarised with the cross-track
metrics (RMS, max, settle time of |y_e|).

Control instants: when the log holds the daemon's own set-points (RC_CHANNELS_OVERRIDE,
MANUAL_CONTROL or SET_POSITION_TARGET_LOCAL_NED from another system than the vehicle), the law
is evaluated at each of them, from the first that is not neutral (the engagement) on; neutral
ones (FAILSAFE, DONE) are skipped. A tick the daemon skipped is seen as a longer gap and s is
carried over it as the daemon does. Without recorded set-points (a GCS's log), the law runs at
``--rate`` from the first complete state to the end of the log.

``--compare`` (regression check between versions): each replayed set-point is compared with the
recorded one at the same instant (the tick's stamp in the log), field by field (RC: ch1/ch3
PWM; MANUAL_CONTROL: y/z; guided: vx and yaw_rate). The difference is reported as max and RMS,
in the field's unit and in percent of its half range (500 us of PWM, 1000 axis units, the
mission's top speed, the ``guided_max_yaw_rate`` of 1 rad/s). The exit code is 1 when any
field's RMS difference exceeds ``--tolerance`` (default 2.5 %) or its max exceeds
``--max-tolerance`` (default 30 %), 0 otherwise, 2 on an unreadable log or mission.

Why those: the daemon's .tlog stamps each received frame with the receive time its message was
handled with and each set-point with its tick's start, the control instant the law predicted
to (:mod:`usv_companion.mavlink.link`, Recording), in the order they crossed the link. So the
same version replaying its own log sees the ages the daemon saw and agrees to the microsecond
of PWM (measured on Case 2, manual-rc, 6 s after engagement, with three busy loops on the 2
cores: max 0 us in every run). Before, frames were stamped when written to the log, 0.3-3.8 ms
off the instants the daemon used; in the first 0.8 s after engagement (r up to 5 rad/s, where
the paper's gains make tau_r steepest) that gave an RMS of up to 1.3 % and a max of 18.6 %
under load. A changed law shows far above that: k1 = 3 instead of 10 gives an RMS of 5.9 %
(ch3) on the same log. The tolerances stay wide for a GCS's log, whose stamps are its own
receive times. A log of another version replays with that version's stamps.
Not replayed: takeovers and re-engagement, the current observer.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from ..columns import DAEMON_COLUMNS, LOG_COLUMNS
from ..controller import Controller
from ..errors import UsvError
from ..guidance.guided_rate import clamp_rate, guided_heading_gain, guided_rate_reference
from ..mavlink.setpoints import OUTPUT_MODES, SetpointEncoder
from ..mavlink.telemetry import Telemetry
from ..metrics import rms, robust_settle_time
from ..mission.loader import load_mission
from ..mission.model import Mission
from ..predict import InputHistory, predict
from ..vessel import VesselModel
from ..vessel_io import load_vessel, vessel_name_for

SETPOINT_TYPES: dict[str, str] = {
    "RC_CHANNELS_OVERRIDE": "manual-rc",
    "MANUAL_CONTROL": "manual-control",
    "SET_POSITION_TARGET_LOCAL_NED": "guided-rate",
}
# compared fields per output: (field, unit, half range or None for "from the mission/config")
FIELDS: dict[str, tuple[tuple[str, str, float | None], ...]] = {
    "manual-rc": (("chan1_raw", "us", 500.0), ("chan3_raw", "us", 500.0)),
    "manual-control": (("y", "", 1000.0), ("z", "", 1000.0)),
    "guided-rate": (("vx", "m/s", None), ("yaw_rate", "rad/s", 1.0)),
}
DEFAULT_TOLERANCE_PCT = 2.5  # RMS, % of half range
DEFAULT_MAX_TOLERANCE_PCT = 30.0  # max, % of half range
DEFAULT_RATE_HZ = 50.0
SETTLE_BOUND_M = 0.1  # |y_e| band of the settle time (m), as the demo's


@dataclass
class ReplayResult:
    output: str
    rows: list[tuple[float, ...]] = field(default_factory=list)
    diffs: dict[str, list[float]] = field(default_factory=dict)  # field -> replayed - recorded
    recorded_setpoints: int = 0
    vehicle_messages: int = 0


def register(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="feed a recorded .tlog through telemetry and the law; compare set-points",
        description="Replay a .tlog (ours or a GCS's) through the daemon's telemetry, "
        "prediction and control law; write the set-points it would have sent and the "
        "cross-track metrics. --compare checks them against the set-points in the log.",
    )
    p.add_argument("tlog", metavar="LOG.tlog", help="telemetry log")
    p.add_argument("--mission", required=True, metavar="FILE", help="the mission followed")
    p.add_argument("--vessel", metavar="NAME|FILE", help="vessel profile (default: mission's)")
    p.add_argument("--out", metavar="FILE.csv", help="replayed set-points, run-log columns")
    p.add_argument(
        "--output",
        choices=OUTPUT_MODES,
        help="set-point type (default: the one recorded in the log, else manual-rc)",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=DEFAULT_RATE_HZ,
        metavar="HZ",
        help="control rate (default 50): the step of s, and the tick without recorded ones",
    )
    p.add_argument("--no-predict", action="store_true", help="as run --no-predict")
    p.add_argument("--compare", action="store_true", help="diff against the set-points in the log")
    p.add_argument(
        "--tolerance",
        type=float,
        default=DEFAULT_TOLERANCE_PCT,
        metavar="PCT",
        help="largest accepted RMS difference, %% of each field's half range (default 2.5)",
    )
    p.add_argument(
        "--max-tolerance",
        type=float,
        default=DEFAULT_MAX_TOLERANCE_PCT,
        metavar="PCT",
        help="largest accepted single difference, %% of half range (default 30)",
    )
    p.add_argument("--sysid", type=int, help="the vehicle's sysid (default: first autopilot)")
    p.set_defaults(func=main)


def read_tlog(path: str) -> list[Any]:
    """Every message of a .tlog, with ``_timestamp`` (s since the epoch), in order."""
    if not os.path.isfile(path):
        raise UsvError(f"no such tlog: {path}")
    # imported here, not with the module: mavutil imports every dialect, and the command line
    # imports this module for the parser of every sub-command
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(path, dialect="ardupilotmega", robust_parsing=True)
    out = []
    try:
        while True:
            m = conn.recv_match()
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                out.append(m)
    finally:
        conn.close()
    return out


def _is_neutral(output: str, msg: Any) -> bool:
    if output == "manual-rc":
        return msg.chan1_raw == 1500 and msg.chan3_raw == 1500
    if output == "manual-control":
        return msg.y == 0 and msg.z == 0
    return msg.vx == 0.0 and msg.yaw_rate == 0.0


def replay(
    messages: list[Any],
    mission: Mission,
    vessel: VesselModel,
    output: str | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    use_predict: bool = True,
    target_sysid: int | None = None,
    max_yaw_rate: float = 1.0,
) -> ReplayResult:
    """Replay ``messages`` (see the module docstring); pure apart from the law's arithmetic."""
    tel = Telemetry(target_system=target_sysid, vessel=vessel)
    if mission.origin is not None:
        tel.set_origin(mission.origin[0], mission.origin[1], "mission")
    recorded = [m for m in messages if m.get_type() in SETPOINT_TYPES]
    if output is None:
        output = SETPOINT_TYPES[recorded[0].get_type()] if recorded else "manual-rc"
    res = ReplayResult(output)
    period = 1.0 / rate_hz
    enc: SetpointEncoder | None = None
    ctl: Controller | None = None
    inputs = InputHistory()
    k_g = guided_heading_gain(mission.gains.k2, mission.gains.k3)
    t_first: float | None = None
    t_last: float | None = None
    last_s_dot = 0.0
    ticks_from_log = any(SETPOINT_TYPES[m.get_type()] == output for m in recorded)
    next_tick: float | None = None

    def tick(now: float, recorded_msg: Any | None) -> None:
        nonlocal ctl, t_first, t_last, last_s_dot, enc
        vs = tel.state
        if vs is None or tel.target_system is None:
            return
        if enc is None:
            enc = SetpointEncoder(output, vessel, tel.target_system, tel.target_component or 1)
        if ctl is None:
            ctl = Controller(
                vessel, mission.path, mission.guidance, mission.gains, mission.speeds.at,
                mission.s0,
            )  # fmt: skip
            t_first = now
        elif t_last is not None and ctl.s is not None:
            skipped = max(0, round((now - t_last) / period) - 1)
            ctl.s += last_s_dot * skipped * period
        t_last = now
        knows_tau = enc.spec.knows_tau
        x = (
            predict(vs.state, vs.t, now, vessel, inputs if knows_tau else None)
            if use_predict
            else vs.state
        )
        step = ctl.step(x, period)
        law = step.law
        last_s_dot = float(law.s_dot)
        u_d = mission.speeds.at(step.s)
        r_d = 0.0
        if not knows_tau:
            r_ref = guided_rate_reference(law, mission.path.eval(step.s), k_g, x, vessel)
            r_d = clamp_rate(r_ref, max_yaw_rate)
        sp = enc.command(float(law.tau_u), float(law.tau_r), u_d, r_d, 0)
        if sp.tau_u is not None and sp.tau_r is not None:
            inputs.record(now, sp.tau_u, sp.tau_r)
        assert t_first is not None
        res.rows.append(
            (
                now - t_first, *x.as_tuple(), step.s, law.x_e, law.y_e, law.phi_e, law.phi_los,
                law.theta1, law.theta2, law.theta3, law.tau_u, law.tau_r, law.tau_u_cmd,
                law.tau_r_cmd, law.s_dot, law.beta, u_d, now, now - vs.t,
            )
        )  # fmt: skip
        if recorded_msg is not None:
            for name, _, _ in FIELDS[output]:
                got = float(getattr(sp.msg, name))
                res.diffs.setdefault(name, []).append(got - float(getattr(recorded_msg, name)))

    for m in messages:
        t = float(getattr(m, "_timestamp", 0.0))
        mtype = m.get_type()
        vehicle_sysid = tel.target_system
        if vehicle_sysid is not None and m.get_srcSystem() != vehicle_sysid:
            if mtype in SETPOINT_TYPES and SETPOINT_TYPES[mtype] == output:
                res.recorded_setpoints += 1
                if _is_neutral(output, m):
                    continue
                tick(t, m)
            continue
        if not ticks_from_log and tel.state is not None:
            if next_tick is None:
                next_tick = t
            while next_tick <= t:
                tick(next_tick, None)
                next_tick += period
        if not tel.accept(m):
            continue
        res.vehicle_messages += 1
        tel.update(m, t)
    return res


def metrics(res: ReplayResult) -> dict[str, float | None]:
    """Cross-track metrics of a replay: RMS and max |y_e| (m), settle time (s)."""
    if not res.rows:
        return {"rms_y_e_m": None, "max_y_e_m": None, "y_e_settle_s": None}
    i_ye = LOG_COLUMNS.index("y_e")
    t = np.array([r[0] for r in res.rows])
    ye = np.array([r[i_ye] for r in res.rows])
    return {
        "rms_y_e_m": rms(ye),
        "max_y_e_m": float(np.max(np.abs(ye))),
        "y_e_settle_s": robust_settle_time(t, ye, SETTLE_BOUND_M),
    }


def compare(res: ReplayResult, mission: Mission, max_yaw_rate: float = 1.0) -> list[dict]:  # type: ignore[type-arg]
    """Per field: max and RMS of replayed - recorded, in its unit and % of its half range."""
    out = []
    for name, unit, half in FIELDS[res.output]:
        d = np.abs(np.array(res.diffs.get(name, []), dtype=float))
        if half is None:
            half = max(mission.speeds.speeds)
        if name == "yaw_rate":
            half = max_yaw_rate
        mx = float(d.max()) if d.size else math.nan
        out.append(
            {
                "field": name,
                "unit": unit,
                "samples": int(d.size),
                "max": mx,
                "rms": rms(d),
                "max_pct": 100.0 * mx / half,
                "rms_pct": 100.0 * rms(d) / half,
            }
        )
    return out


def _write_csv(path: str, rows: list[tuple[float, ...]]) -> None:
    try:
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow((*LOG_COLUMNS, *DAEMON_COLUMNS))
            for r in rows:
                w.writerow([*(f"{v:.9g}" for v in r[:-2]), f"{r[-2]:.6f}", f"{r[-1]:.6f}"])
    except OSError as exc:
        raise UsvError(f"cannot write {path}: {exc.strerror}") from None


def main(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission)
    vessel_name, warning = vessel_name_for(args.vessel, mission.vessel)
    if warning is not None:
        print(f"usv-companion: warning: {warning}", file=sys.stderr)
    vessel = load_vessel(vessel_name)
    if args.out:
        d = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(d):
            raise UsvError(f"--out: no such folder {d}")
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise UsvError("--rate must be > 0")
    messages = read_tlog(args.tlog)
    res = replay(
        messages,
        mission,
        vessel,
        output=args.output,
        rate_hz=args.rate,
        use_predict=not args.no_predict,
        target_sysid=args.sysid,
    )
    if args.out:
        _write_csv(args.out, res.rows)
    m = metrics(res)
    print(f"replay: {args.tlog}: {len(messages)} messages, {res.vehicle_messages} from the vehicle")
    print(
        f"output {res.output}: {len(res.rows)} set-points replayed "
        f"({res.recorded_setpoints} recorded in the log)"
    )
    if m["rms_y_e_m"] is None:
        print("cross-track: - (no complete state in the log)")
    else:
        settle = m["y_e_settle_s"]
        print(
            f"cross-track |y_e|: RMS {m['rms_y_e_m']:.3f} m, max {m['max_y_e_m']:.3f} m, "
            f"settled (< {SETTLE_BOUND_M:g} m) "
            + (f"from {settle:.1f} s" if settle is not None else "never")
        )
    if not args.compare:
        return 0
    if not res.diffs:
        print("compare: the log holds no recorded set-points of this output")
        return 1
    worst_rms = worst_max = 0.0
    for c in compare(res, mission):
        unit = f" {c['unit']}" if c["unit"] else ""
        print(
            f"compare {c['field']}: max {c['max']:.4g}{unit} ({c['max_pct']:.2f} %), "
            f"RMS {c['rms']:.4g}{unit} ({c['rms_pct']:.2f} %), {c['samples']} samples"
        )
        worst_rms = max(worst_rms, c["rms_pct"])
        worst_max = max(worst_max, c["max_pct"])
    ok = worst_rms <= args.tolerance and worst_max <= args.max_tolerance
    print(
        f"compare: {'PASS' if ok else 'FAIL'}: RMS {worst_rms:.2f} % (tolerance "
        f"{args.tolerance:g} %), max {worst_max:.2f} % (tolerance {args.max_tolerance:g} %) "
        "of half range"
    )
    return 0 if ok else 1
