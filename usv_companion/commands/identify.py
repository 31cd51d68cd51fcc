"""``usv-companion identify LOG``: fit the hull model of eq. (2) and the actuators to a logged run,
and write the result as a vessel profile (``--vessel FILE`` of run, simulate and usv-sitl).

The method is in :mod:`usv_companion.identify`; reading and writing in
:mod:`usv_companion.identify_io`. docs/identify.md walks a boat owner through it.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from ..errors import IdentifyError
from ..identify import (
    DAMPINGS,
    KINDS,
    NO_SIDESLIP_R2,
    SWAYS,
    identify,
    profile_fields,
    sideslip_r2,
    with_dead_zone,
)
from ..identify_io import plot_fit, profile_yaml, read_log, report_text
from ..vessel_io import load_vessel
from .outputs import check_output_file, require_matplotlib


def register(sub: Any) -> None:
    p = sub.add_parser(
        "identify",
        help="fit the boat's model (masses, damping, thrust, lag) to a log; write a profile",
        description="Fit the 3-DOF model of eq. (2), the actuator map and a first-order lag to "
        "a run log CSV or a MAVLink .tlog by short-horizon simulation error, and write the "
        "result as a vessel profile YAML.",
    )
    p.add_argument(
        "log",
        nargs="?",
        help="run log CSV (t, x, y, psi, u, v, r, throttle/steering or tau) or a MAVLink .tlog; "
        "with --live, where the flown programme is logged (default identify-live.csv)",
    )
    live = p.add_argument_group(
        "live", "fly the programme in MANUAL by RC override first (docs/identify.md, Live)"
    )
    live.add_argument("--live", action="store_true", help="fly the programme, log it, fit it")
    live.add_argument("--connect", metavar="URL", help="the vehicle (udpin:HOST:PORT, tcp:, ...)")
    live.add_argument(
        "--radius", type=float, default=100.0, help="abort beyond this from the start, m (100)"
    )
    live.add_argument(
        "--max-speed", type=float, default=3.0, help="abort above this speed, m/s (default 3)"
    )
    live.add_argument(
        "--scale", type=float, default=1.0, help="multiply every manoeuvre's duration (1: 170 s)"
    )
    live.add_argument(
        "--throttle",
        type=float,
        default=1.0,
        help="multiply every throttle of the programme, (0, 1] (default 1: steps up to full)",
    )
    live.add_argument(
        "--steering",
        type=float,
        default=1.0,
        help="multiply every steering amplitude, (0, 1] (default 1), for a boat that turns "
        "tightly at full rudder",
    )
    live.add_argument(
        "--home-radius",
        type=float,
        help="turn for home beyond this from the start, m (default 60 %% of --radius)",
    )
    live.add_argument("--rate", type=float, default=10.0, help="override rate, Hz (default 10)")
    live.add_argument(
        "--sysid", type=int, default=255, help="our sysid; must be MAV_GCS_SYSID (default 255)"
    )
    live.add_argument(
        "--arm", action="store_true", help="ask for MANUAL and arm (else the operator does)"
    )
    live.add_argument(
        "--telemetry-timeout", type=float, default=1.0, help="abort on older inputs, s (1)"
    )
    live.add_argument("--tlog", metavar="FILE.tlog", help="record the link (both directions)")
    p.add_argument(
        "--propulsion",
        choices=KINDS,
        default="skid",
        help="actuator model: skid (twin thrusters), steer-throttle (moment "
        "proportional to steering), rudder (moment ~ u|u| steering); default skid",
    )
    p.add_argument(
        "--prior",
        default="otter",
        help="profile the fit starts from, and gives length (default otter)",
    )
    p.add_argument(
        "--log-vessel",
        help="profile the logged run used, to turn its tau columns back into "
        "throttle and steering (default: the prior)",
    )
    p.add_argument(
        "--fix",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="hold a parameter (m11, F_fwd, ...); one must fix the scale, e.g. "
        "--fix m11=90 (mass plus surge added mass, kg) or --fix F_fwd=120 (N); n_r=1 holds "
        "a rudder's speed exponent",
    )
    p.add_argument(
        "--thrust-asym",
        type=float,
        help="skid: the autopilot's MOT_THST_ASYM (default: fitted as F_fwd/F_rev)",
    )
    p.add_argument(
        "--damping",
        choices=("auto", *DAMPINGS),
        default="auto",
        help="auto: fit both, keep quadratic only where it predicts better",
    )
    p.add_argument(
        "--dead-zone",
        type=float,
        default=0.0,
        metavar="US",
        help="the autopilot's RC dead zone on steering and throttle (RC1_DZ, RC3_DZ), us: "
        "the logged commands are read through it (default 0; ArduPilot Rover's is 30)",
    )
    p.add_argument(
        "--fit-exponent",
        action="store_true",
        help="rudder: fit the speed exponent n_r of the rudder moment, tau_r ~ sign(u)|u|^n_r, "
        "in [1, 2] (default: held at 2, or --fix n_r=N; profile field rudder_speed_exponent)",
    )
    p.add_argument(
        "--sway",
        choices=SWAYS,
        default="auto",
        help="sway model written: fitted, soft (a hull without sideslip: m22 = 10 m11, "
        "d22 = 0.1 m22, the yaw row scaled), or auto: soft when the log's v is not explained "
        f"by u r (R^2 < {NO_SIDESLIP_R2:g}); default auto",
    )
    p.add_argument(
        "--integral-from",
        metavar="PROFILE",
        help="carry the integral action (ki_u, ki_r, ilos_kappa, ilos_gate_m) of this profile "
        "into the written one (default: the prior's, when it has any)",
    )
    p.add_argument("--horizon", type=float, default=3.0, help="segment length, s (default 3)")
    p.add_argument(
        "--holdout",
        type=float,
        default=0.3,
        help="fraction at the end of the log kept out of the fit (default 0.3)",
    )
    p.add_argument("--name", help="profile name (default: the output file's stem)")
    p.add_argument("--out", metavar="FILE.yaml", help="write the vessel profile")
    p.add_argument("--plot", metavar="FILE.png", help="plot measured against predicted u, v, r")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run)


def parse_fix(items: list[str]) -> dict[str, float]:
    """``NAME=VALUE`` pairs to a mapping (positive, finite values)."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            val = float(value)
        except ValueError:
            val = math.nan
        if not sep or not name or not math.isfinite(val) or val <= 0:
            raise IdentifyError(f"--fix {item!r}: expected NAME=VALUE with a positive value")
        out[name.strip()] = val
    return out


def fly(args: argparse.Namespace) -> str:
    """``--live``: fly the programme (:mod:`.identify_live`); the run log's path."""
    from .identify_live import LiveOptions, fly_live

    if not args.connect:
        raise IdentifyError("--live needs --connect URL")
    for name in ("radius", "max_speed", "scale", "rate", "telemetry_timeout"):
        if not getattr(args, name) > 0:
            raise IdentifyError(f"--{name.replace('_', '-')} must be positive")
    for name in ("throttle", "steering"):
        if not 0.0 < getattr(args, name) <= 1.0:
            raise IdentifyError(f"--{name} must be in (0, 1], got {getattr(args, name):g}")
    if args.home_radius is not None and not 0.0 < args.home_radius <= args.radius:
        raise IdentifyError(f"--home-radius must be in (0, --radius], got {args.home_radius:g}")
    log_path = args.log or "identify-live.csv"
    check_output_file(log_path, "LOG")
    opts = LiveOptions(
        url=args.connect,
        radius_m=args.radius,
        max_speed_m_s=args.max_speed,
        scale=args.scale,
        rate_hz=args.rate,
        sysid=args.sysid,
        arm=args.arm,
        telemetry_timeout_s=args.telemetry_timeout,
        tlog=args.tlog,
        throttle=args.throttle,
        steering=args.steering,
        home_radius_m=args.home_radius,
    )
    fly_live(opts, log_path, lambda text: print(text, flush=True))
    return log_path


def run(args: argparse.Namespace) -> int:
    check_output_file(args.out, "--out")
    check_output_file(args.plot, "--plot")
    if args.plot:
        require_matplotlib("--plot")
    if not 0.0 <= args.holdout < 0.9:
        raise IdentifyError(f"--holdout must be in [0, 0.9), got {args.holdout}")
    if not args.horizon > 0:
        raise IdentifyError(f"--horizon must be positive, got {args.horizon}")
    prior = load_vessel(args.prior)
    if args.live:
        args.log = fly(args)
    elif args.log is None:
        raise IdentifyError("give a LOG to fit, or --live --connect URL to fly one")
    log_vessel = load_vessel(args.log_vessel) if args.log_vessel else prior
    if not 0.0 <= args.dead_zone < 500.0:
        raise IdentifyError(f"--dead-zone must be in [0, 500) us, got {args.dead_zone:g}")
    record = with_dead_zone(read_log(args.log, log_vessel), args.dead_zone)
    dampings = DAMPINGS if args.damping == "auto" else (args.damping,)
    result = identify(
        record,
        prior,
        args.propulsion,
        dampings,
        fixed=parse_fix(args.fix),
        horizon_s=args.horizon,
        holdout=args.holdout,
        asymmetry=args.thrust_asym,
        fit_exponent=args.fit_exponent,
    )
    name = args.name or (Path(args.out).stem if args.out else "identified")
    integral_from = load_vessel(args.integral_from) if args.integral_from else prior
    r2 = sideslip_r2(record)
    fields = profile_fields(
        result.model, record, prior, name, sway=args.sway, integral_from=integral_from
    )
    notes = [f"sideslip R^2 (v explained by lagged u r): {r2:.2f}, sway written: " + (
        "soft (no sideslip)" if fields["m22"] != result.model.params["m22"] else "fitted"
    )]  # fmt: skip
    if "ki_u" in fields:
        notes.append(f"integral action from {integral_from.name} (not identified: tune sets it)")
    if args.out:
        Path(args.out).write_text(profile_yaml(fields, result, notes))
    if args.plot:
        plot_fit(result, record, args.plot)
    if args.json:
        print(
            json.dumps(
                {
                    "model": result.model.kind,
                    "damping": result.model.damping,
                    "parameters": {
                        e.name: {
                            "value": e.value,
                            "low": e.low,
                            "high": e.high,
                            "fixed": e.fixed,
                            "at_bound": e.at_bound,
                        }
                        for e in result.estimates
                    },
                    "train_rms": dict(zip("uvr", result.train_rms, strict=True)),
                    "holdout_rms": dict(zip("uvr", result.holdout_rms, strict=True)),
                    "aic": {f.model.damping: f.aic for f in (result, *result.alternatives)},
                    "profile": fields,
                    "sideslip_r2": r2,
                },
                allow_nan=True,
            )
        )
    else:
        print(report_text(result))
        print("\n".join(notes))
        if args.out:
            print(f"profile written to {args.out}")
    return 0
