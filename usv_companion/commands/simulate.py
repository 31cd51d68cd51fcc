"""``usv-companion simulate``: the closed loop in process, with no MAVLink."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..bundled import resolve_mission
from ..flows import current_ned, parse_speed_dir
from ..guidance import GUIDANCE_LAWS, make_guidance
from ..mission.loader import load_mission
from ..simulate import SimConfig, simulate, stderr_progress, write_csv
from ..vessel_io import load_vessel, vessel_name_for
from .outputs import check_output_file, require_matplotlib


def register(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="run a mission in process on the 3-DOF plant and report how well it followed",
        description="Run the closed loop (controller + RK4 plant) in process, with no MAVLink.",
    )
    p.add_argument("mission", help="mission YAML file, or the name of a bundled mission")
    p.add_argument("--vessel", help="built-in profile name or YAML file (default: the mission's)")
    p.add_argument(
        "--guidance", choices=GUIDANCE_LAWS, help="guidance law (default: the mission's)"
    )
    p.add_argument("--duration", type=float, default=60.0, help="simulated time, s (default 60)")
    p.add_argument("--control-dt", type=float, default=0.02, help="controller period, s")
    p.add_argument(
        "--control",
        choices=("zoh", "continuous"),
        default="zoh",
        help="zoh: digital controller holding its output (default); continuous: "
        "the law inside every RK4 stage, as the paper's analysis assumes",
    )
    p.add_argument(
        "--current",
        metavar="SPEED_M_S@DIR_DEG",
        help="a constant ocean current, flowing towards DIR_DEG (clockwise from north)",
    )
    p.add_argument(
        "--current-observer",
        action="store_true",
        help="estimate the current from the ground velocity and give the law the estimate "
        "(removes the steady cross-track offset a current causes)",
    )
    p.add_argument(
        "--speed-governor",
        action="store_true",
        help="slow down while the yaw moment saturates (zoh control only)",
    )
    p.add_argument("--log", metavar="FILE.csv", help="write the run log")
    p.add_argument("--plot", metavar="FILE.png", help="write the plot of the run")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_output_file(args.log, "--log")
    check_output_file(args.plot, "--plot")
    if args.plot:
        require_matplotlib()
    mission = load_mission(resolve_mission(args.mission))
    vessel_name, warning = vessel_name_for(args.vessel, mission.vessel)
    if warning is not None:
        print(f"usv-companion: warning: {warning}", file=sys.stderr)
    vessel = load_vessel(vessel_name)
    guidance = make_guidance(args.guidance, mission.guidance) if args.guidance else None
    if not (0 < args.duration <= 24 * 3600):
        print("usv-companion: error: --duration must be in (0, 86400] s", file=sys.stderr)
        return 2
    if not (1e-4 <= args.control_dt <= 1.0):
        print("usv-companion: error: --control-dt must be in [0.0001, 1] s", file=sys.stderr)
        return 2
    current = (0.0, 0.0)
    if args.current:
        try:
            speed, towards, extra = parse_speed_dir(args.current, "current")
        except ValueError as exc:
            print(f"usv-companion: error: {exc}", file=sys.stderr)
            return 2
        if extra or not (0.0 <= speed <= 5.0):
            print(
                "usv-companion: error: --current must be SPEED_M_S@DIR_DEG with a speed "
                f"in [0, 5] m/s, got {args.current!r}",
                file=sys.stderr,
            )
            return 2
        current = current_ned(speed, towards)
    if args.speed_governor and args.control != "zoh":
        print("usv-companion: error: --speed-governor needs --control zoh", file=sys.stderr)
        return 2
    cfg = SimConfig(
        duration=args.duration,
        control_dt=args.control_dt,
        mode=args.control,
        current_ned=current,
        current_observer=args.current_observer,
        speed_governor=args.speed_governor,
    )
    result = simulate(mission, vessel, guidance, cfg, progress=stderr_progress())
    metrics = result.metrics()
    metrics["current_ned_m_s"] = list(current)
    metrics["current_estimate_m_s"] = None
    if args.current_observer:
        last = result.extras["observer_state"][-1]
        metrics["current_estimate_m_s"] = [float(last[2]), float(last[3])]
    if args.log:
        write_csv(result, args.log)
    if args.plot:
        from ..plot import plot_run

        plot_run(
            result.columns,
            mission.path,
            args.plot,
            title=f"{mission.name}: {result.guidance.name}, {vessel.name}",
        )
    if args.json:
        print(json.dumps(metrics))
    else:
        final = metrics["final"]
        print(
            f"mission {mission.name} on {vessel.name} with {result.guidance.name}, "
            f"{args.control} control at {args.control_dt:g} s, {metrics['duration_s']:.1f} s"
        )
        print(
            f"  |y_e| < 0.1 m {_after(metrics['y_e_settle_s'])}, "
            f"< 0.01 m {_after(metrics['y_e_settle_fine_s'])}"
        )
        print(
            f"  |x_e| < 0.1 m {_after(metrics['x_e_settle_s'])}, "
            f"|u - u_d| < 0.05 m/s {_after(metrics['u_settle_s'])}"
        )
        print(
            f"  final x_e {final['x_e']:+.2e} m, y_e {final['y_e']:+.2e} m, "
            f"phi_e {final['phi_e']:+.2e} rad, u {final['u']:.3f} m/s"
        )
        print(
            f"  peak tau_u {metrics['peak_tau_u']:.1f} N, peak tau_r "
            f"{metrics['peak_tau_r']:.1f} N m, y_e RMS {metrics['y_e_rms_m']:.3f} m, "
            f"saturated {metrics['saturated_s']:.2f} s"
        )
        est = metrics["current_estimate_m_s"]
        if args.current or est is not None:
            line = f"  current ({current[0]:+.3f}, {current[1]:+.3f}) m/s N, E"
            if est is not None:
                line += f"; observer's estimate ({est[0]:+.3f}, {est[1]:+.3f}) m/s"
            print(line)
    return 0


def _after(t: float | None) -> str:
    """The settle time as "after 1.23 s", or "never" (the error never stayed in its band)."""
    return "never" if t is None else f"after {t:.2f} s"
