"""``usv-sitl``: a MAVLink boat over UDP that behaves like ArduPilot Rover in a boat frame.

    usv-sitl [--vessel NAME|FILE] [--mission FILE] [--origin LAT,LON] [--initial x,y,psi,u,v,r]
             [--out udp:127.0.0.1:14550 ...] [--speedup N] [--seed N]
             [--current SPEED_M_S@DIR_DEG] [--wind SPEED_M_S@DIR_DEG[,GUST_STD]]
             [--waves HS_M@DIR_DEG[,PERIOD_S]] [--noise POS_M[,VEL_M_S[,HDG_DEG]]]
             [--actuator LAG_S[,RATE_PER_S]] [--drop-rate P] [--latency-ms MS]
             [--duration S] [--loop-rate HZ] [--plant-rate HZ]

Prints one ``usv-sitl ready ...`` line on stdout when its sockets are open (tests wait for it),
STATUSTEXTs as they are sent, and a summary of rejected input on exit. Exits 0 on SIGINT,
SIGTERM or after ``--duration`` simulated seconds; 2 on a bad command line or vessel file.

``--initial`` takes psi in degrees and (u, v, r) as water-relative body velocities (m/s, m/s,
deg/s). ``--speedup 0`` runs as fast as possible.

``--mission FILE`` (YAML, QGC ``.plan`` or WPL) puts the boat where that mission expects it: the
origin is the mission's, and the boat starts in the mission's ``start.state``, or else at the
start of the path heading along it. ``--origin`` and ``--initial`` given as well win.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

from sitl import environment as env
from sitl.autopilot import Autopilot, ParamSpec, ParamStore, default_params
from sitl.plant import Plant
from sitl.server import Server, SimConfig, parse_out, print_ready
from usv_companion import vessel_io
from usv_companion.errors import UsvError
from usv_companion.mavlink.signing import Signer, load_key
from usv_companion.vessel import VesselModel

DEFAULT_VESSEL = "cybership2-paper"
DEFAULT_ORIGIN = "-35.363262,149.165237"  # ArduPilot SITL's default home, CMAC (Canberra)
DEFAULT_INITIAL = "0,0,0,0,0,0"


def load_vessel(text: str) -> VesselModel:
    """A built-in profile name, or a YAML file of VesselModel fields (optional ``base``).

    Parsing lives in :mod:`usv_companion.vessel_io`, so errors read ``FILE:LINE:COL: message``
    exactly as they do for the daemon.
    """
    return vessel_io.load_vessel(text)


def _floats(text: str, n: int, what: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(f"--{what}: expected {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"--{what}: expected {n} finite numbers, got {text!r}")
    return vals


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with each option's default, except where there is none to show."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        default = action.default
        if default is None or default is False or default == [] or default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="usv-sitl",
        description="A MAVLink boat over UDP that behaves like ArduPilot Rover (boat frame).",
        formatter_class=_DefaultsFormatter,
    )
    p.add_argument("--vessel", default=DEFAULT_VESSEL, help="profile name or YAML file")
    p.add_argument(
        "--mission",
        metavar="FILE",
        help="start at this mission's origin and start (YAML, .plan or WPL)",
    )
    p.add_argument(
        "--origin",
        help=f"LAT,LON of local (0, 0) (default: the --mission's origin, else {DEFAULT_ORIGIN})",
    )
    p.add_argument(
        "--initial",
        help=f"x,y,psi_deg,u,v,r_deg_s (default: the --mission's start, else {DEFAULT_INITIAL})",
    )
    p.add_argument(
        "--out", action="append", default=[], help="udp:HOST:PORT to stream to (repeatable)"
    )
    p.add_argument("--speedup", type=float, default=1.0, help="N x real time; 0 = max")
    p.add_argument("--seed", type=int, default=0, help="seed of the random disturbances")
    p.add_argument("--current", help="SPEED_M_S@DIR_DEG (direction it flows towards)")
    p.add_argument("--wind", help="SPEED_M_S@DIR_DEG[,GUST_STD] (direction it comes from)")
    p.add_argument("--waves", help="HS_M@DIR_DEG[,PERIOD_S] (direction they come from)")
    p.add_argument("--noise", help="POS_M[,VEL_M_S[,HDG_DEG]] standard deviations")
    p.add_argument("--actuator", help="LAG_S[,RATE_PER_S] first-order lag and rate limit")
    p.add_argument("--drop-rate", type=float, default=0.0, help="datagram loss probability")
    p.add_argument("--latency-ms", type=float, default=0.0, help="one-way link latency")
    p.add_argument("--duration", type=float, help="stop after S simulated seconds")
    p.add_argument("--loop-rate", type=float, default=50.0, help="SCHED_LOOP_RATE (Hz)")
    p.add_argument("--plant-rate", type=float, default=100.0, help="RK4 rate, >= 100 Hz")
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing key (32 bytes, hex or base64): sign, and drop unsigned input",
    )
    return p


def mission_placement(file: str | None) -> tuple[str, str]:
    """(--origin, --initial) texts that put the boat where mission ``file`` expects it.

    The mission's origin (a local-frame mission has none: the default origin); its
    ``start.state``, or else the path's start heading along the path, at rest.
    """
    if file is None:
        return DEFAULT_ORIGIN, DEFAULT_INITIAL
    from usv_companion.mission.formats import load_any_mission

    mission, _ = load_any_mission(file)
    origin = DEFAULT_ORIGIN
    if mission.origin is not None:
        origin = f"{mission.origin[0]!r},{mission.origin[1]!r}"
    st = mission.initial
    if st is not None:
        initial = (st.x, st.y, math.degrees(st.psi), st.u, st.v, math.degrees(st.r))
    else:
        p0 = mission.path.eval(0.0 if mission.s0 is None else mission.s0)
        initial = (float(p0.x), float(p0.y), math.degrees(float(p0.phi)), 0.0, 0.0, 0.0)
    return origin, ",".join(repr(float(v)) for v in initial)


def build_server(args: argparse.Namespace) -> Server:
    """Everything from the parsed command line; raises ValueError / UsvError on bad input."""
    vessel = load_vessel(args.vessel)
    if not args.out:
        raise ValueError("at least one --out udp:HOST:PORT is needed")
    outs = [parse_out(o) for o in args.out]
    origin_text, initial_text = mission_placement(args.mission)
    origin_text = args.origin or origin_text
    lat0, lon0 = _floats(origin_text, 2, "origin")
    if not (-90 <= lat0 <= 90 and -180 <= lon0 <= 180):
        raise ValueError(f"--origin: latitude/longitude out of range: {origin_text!r}")
    x, y, psi_deg, u, v, r_deg = _floats(args.initial or initial_text, 6, "initial")
    if not (math.isfinite(args.speedup) and args.speedup >= 0):
        raise ValueError("--speedup must be >= 0")
    if not (math.isfinite(args.loop_rate) and 1 <= args.loop_rate <= 1000):
        raise ValueError("--loop-rate must be in [1, 1000] Hz")
    if not (math.isfinite(args.plant_rate) and 100 <= args.plant_rate <= 100_000):
        raise ValueError("--plant-rate must be at least 100 Hz")
    if not 0 <= args.drop_rate < 1:
        raise ValueError("--drop-rate must be in [0, 1)")
    if not (math.isfinite(args.latency_ms) and 0 <= args.latency_ms <= 10_000):
        raise ValueError("--latency-ms must be in [0, 10000]")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError("--duration must be > 0")

    current = (0.0, 0.0)
    cur_speed, cur_dir = 0.0, 0.0
    if args.current:
        cur_speed, cur_dir, _ = env.parse_speed_dir(args.current, "current")
        current = env.current_ned(cur_speed, cur_dir)
    forces = []
    if args.wind:
        w_speed, w_dir, extra = env.parse_speed_dir(args.wind, "wind")
        gust = extra[0] if extra else 0.0
        forces.append(env.Wind(vessel, w_speed, w_dir, gust, current, args.seed).force)
    if args.waves:
        hs, wave_dir, extra = env.parse_speed_dir(args.waves, "waves")
        period = extra[0] if extra else 4.0
        if period <= 0:
            raise ValueError("--waves: period must be > 0")
        forces.append(env.Waves(vessel, hs, wave_dir, period, args.seed).force)
    noise = env.SensorNoise(env.NoiseSpec.parse(args.noise), args.seed) if args.noise else None
    actuator = env.ActuatorSpec.parse(args.actuator) if args.actuator else env.ActuatorSpec()

    plant = Plant(
        vessel, dt=1.0 / args.plant_rate, current_ned=current, disturbance=env.combine(*forces)
    )
    state = (x, y, math.radians(psi_deg), u, v, math.radians(r_deg))
    world = env.World(vessel, plant, state, actuator=actuator, noise=noise)

    params = ParamStore()
    for spec in default_params(vessel):
        params.add(spec)
    sim_specs = [
        ParamSpec("SCHED_LOOP_RATE", args.loop_rate, 1, 1000, is_int=True, read_only=True),
        ParamSpec("SIM_SPEEDUP", args.speedup, 0, 1e6, read_only=True),
        ParamSpec("SIM_SEED", args.seed, -1e9, 1e9, is_int=True, read_only=True),
        ParamSpec("SIM_PLANT_RATE", args.plant_rate, 100, 1e5, read_only=True),
        ParamSpec("SIM_DROP_RATE", args.drop_rate, 0, 0.999),
        ParamSpec("SIM_LATENCY_MS", args.latency_ms, 0, 10_000),
        ParamSpec("SIM_CURRENT_SPD", cur_speed, 0, 20, read_only=True),
        ParamSpec("SIM_CURRENT_DIR", math.degrees(cur_dir), -360, 360, read_only=True),
    ]
    for spec in sim_specs:
        params.add(spec)
    autopilot = Autopilot(vessel, params)
    config = SimConfig(
        outs=outs,
        origin=(lat0, lon0),
        speedup=args.speedup,
        loop_rate_hz=args.loop_rate,
        duration_s=args.duration,
        seed=args.seed,
        drop_rate=args.drop_rate,
        latency_s=args.latency_ms / 1000.0,
        signer=Signer(load_key(args.signing_key)) if args.signing_key else None,
    )
    server = Server(config, world, autopilot, params)
    # link impairments can be changed at run time
    params.on_change("SIM_DROP_RATE", lambda v: setattr(server.config, "drop_rate", v))
    params.on_change("SIM_LATENCY_MS", lambda v: setattr(server.config, "latency_s", v / 1e3))
    return server


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        server = build_server(args)
    except (ValueError, UsvError, OSError) as exc:
        print(f"usv-sitl: error: {exc}", file=sys.stderr)
        return 2
    server.install_signal_handlers()
    print_ready(server)
    try:
        reason = server.run()
    finally:
        server.close()
    print(
        f"usv-sitl: stopped ({reason}) at t={server.t:.3f} s after {server.tick_count} ticks; "
        f"bad input: {server.summary()}",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
