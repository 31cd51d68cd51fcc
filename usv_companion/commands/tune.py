"""``usv-companion tune PROFILE``: choose the law's gains for a vessel profile by Monte Carlo.

Method: :mod:`usv_companion.tune` (Optuna over k1, k2, k3, l1..l4 and the profile's integral
gains ki_u, ki_r, ilos_kappa; the batch engine flies each candidate from many starts).
``--cluster`` runs the Monte Carlo chunks on Dask. ``--out`` writes the profile with the tuned
integral gains (the
other gains belong in the mission's ``control:`` and ``guidance:`` blocks; the file's header
lists them).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..backstepping import BacksteppingGains
from ..errors import MissingDependencyError, UsvError
from ..guidance.los import ImprovedLOS
from ..paths import Line
from ..vessel import PROFILES
from ..vessel_io import load_vessel
from .outputs import check_output_file


def register(sub: Any) -> None:
    p = sub.add_parser(
        "tune",
        help="choose k1, k2, k3, l1..l4, ki_u, ki_r, ilos_kappa for a vessel profile by Monte "
        "Carlo (Optuna)",
        description="Search the backstepping and look-ahead gains that make the profile "
        "converge from every Monte Carlo start (pose, speed, current, sensor noise), within "
        "its actuator limits, on the batch engine.",
    )
    p.add_argument("profile", help="built-in profile name or vessel YAML file")
    p.add_argument(
        "--mission",
        help="mission whose path, speed and gains are used "
        "(default: a 566 m straight line at --speed, the paper's gains)",
    )
    p.add_argument("--speed", type=float, default=2.0, help="desired speed, m/s (default 2)")
    p.add_argument("--starts", type=int, default=16, help="Monte Carlo starts (default 16)")
    p.add_argument("--trials", type=int, default=30, help="Optuna trials (default 30)")
    p.add_argument("--duration", type=float, default=150.0, help="simulated time, s")
    p.add_argument(
        "--current",
        type=float,
        default=0.0,
        help="largest current of the Monte Carlo, m/s (default 0)",
    )
    p.add_argument(
        "--latency",
        type=float,
        default=0.0,
        metavar="S",
        help="the law sees the state this old, s (default 0): the delay of the autopilot "
        "link (ArduPilot's SITL: ~0.15)",
    )
    p.add_argument(
        "--noise",
        default="0.05,0.02,0.005",
        metavar="POS,VEL,HDG",
        help="sensor noise std of the Monte Carlo: position m, velocity m/s, heading rad "
        "(default 0.05,0.02,0.005; ArduPilot's EKF output is smoother)",
    )
    p.add_argument(
        "--v-bias",
        type=float,
        default=0.0,
        metavar="M_S",
        help="the law's sway velocity carries this bias, m/s (default 0; ArduPilot's EKF on a "
        "hull without sideslip: about -0.07): what the integral action is for",
    )
    p.add_argument(
        "--objective",
        choices=("iae", "steady"),
        default="iae",
        help="after convergence, minimise the mean |y_e| (iae, default) or the steady RMS of "
        "y_e over the last quarter of each run (steady)",
    )
    p.add_argument(
        "--no-integral",
        action="store_true",
        help="hold the profile's integral gains ki_u, ki_r, ilos_kappa (default: search them)",
    )
    p.add_argument(
        "--out",
        metavar="FILE.yaml",
        help="write the profile with the tuned ki_u, ki_r, ilos_kappa (header: the mission's "
        "gains)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the draws and the sampler")
    p.add_argument(
        "--cluster",
        nargs="?",
        const="local",
        metavar="ADDRESS",
        help="run the Monte Carlo on Dask: a scheduler address, or 'local' for a "
        "local cluster (needs usv-companion[cluster])",
    )
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run)


def dask_map(address: str) -> tuple[Any, Any]:
    """A ``map`` over a Dask cluster, and what to close after it."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise MissingDependencyError(
            "--cluster needs dask.distributed: pip install 'usv-companion[cluster]'"
        ) from None
    if address == "local":
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=False)
        client = Client(cluster)
    else:
        cluster, client = None, Client(address)

    def fmap(fn: Any, *iterables: Any) -> list[Any]:
        return client.gather(client.map(fn, *iterables, pure=False))

    def close() -> None:
        client.close()
        if cluster is not None:
            cluster.close()

    return fmap, close


def tuned_profile_yaml(profile: str, gains: dict[str, float], defaults: dict[str, float]) -> str:
    """The profile ``profile`` (a built-in name or a YAML file) with the tuned ki_u, ki_r; the
    other gains, for the mission's ``control:`` and ``guidance:`` blocks, in the header."""
    import yaml

    from ..tune import INTEGRAL

    if profile in PROFILES and not Path(profile).is_file():
        data: dict[str, Any] = {"base": profile, "name": f"{profile}-tuned"}
    else:
        data = dict(yaml.safe_load(Path(profile).read_text()) or {})
        data["name"] = f"{data.get('name', Path(profile).stem)}-tuned"
    for k in INTEGRAL:
        if k in gains:
            data[k] = round(float(gains[k]), 6)
    head = ["# Tuned by usv-companion tune; put these into the mission:"]
    head.append(
        "#   control:  {" + ", ".join(f"{k}: {gains[k]:.4g}" for k in ("k1", "k2", "k3")) + "}"
    )
    head.append(
        "#   guidance: {"
        + ", ".join(f"{k}: {gains[k]:.4g}" for k in ("l1", "l2", "l3", "l4"))
        + "}"
    )
    head.append("# defaults were: " + ", ".join(f"{k} {v:.4g}" for k, v in defaults.items()))
    return "\n".join(head) + "\n" + yaml.safe_dump(data, sort_keys=False)


def run(args: argparse.Namespace) -> int:
    from .. import tune as tn

    check_output_file(args.out, "--out")
    vessel = load_vessel(args.profile)
    if args.starts < 1 or args.trials < 1:
        raise UsvError("--starts and --trials must be at least 1")
    if not 0.0 <= args.latency < 5.0:
        raise UsvError(f"--latency must be in [0, 5) s, got {args.latency:g}")
    if args.mission:
        from ..bundled import resolve_mission
        from ..mission.loader import load_mission

        m = load_mission(resolve_mission(args.mission))
        path, u_d = m.path, m.u_d
        if not isinstance(m.guidance, ImprovedLOS):
            raise UsvError(f"tune searches the improved LOS; the mission uses {m.guidance.name}")
        law_gains, lookahead = m.gains, m.guidance
    else:
        path, u_d = Line((0.0, 0.0), (400.0, 400.0)), args.speed
        law_gains, lookahead = BacksteppingGains(), ImprovedLOS()
    try:
        noise = tuple(float(x) for x in args.noise.split(","))
    except ValueError:
        noise = ()
    if len(noise) != 3 or not all(x >= 0.0 for x in noise):
        raise UsvError(f"--noise must be POS,VEL,HDG, three numbers >= 0, got {args.noise!r}")
    defaults = tn.default_gains(law_gains, lookahead, vessel)
    sc = tn.monte_carlo(
        path,
        u_d,
        vessel,
        args.starts,
        seed=args.seed,
        duration_s=args.duration,
        current_m_s=args.current,
        latency_s=args.latency,
        noise=noise,  # type: ignore[arg-type]
        v_bias_m_s=args.v_bias,
        objective=args.objective,
    )
    fmap, close, chunks = tn.serial_map, None, 1
    if args.cluster:
        fmap, close = dask_map(args.cluster)
        chunks = max(2, min(args.starts, 8))
    try:
        res = tn.tune(
            sc,
            defaults,
            n_trials=args.trials,
            seed=args.seed,
            n_chunks=chunks,
            map_fn=fmap,
            hold=tn.INTEGRAL if args.no_integral else (),
        )
    finally:
        if close is not None:
            close()
    if args.out:
        Path(args.out).write_text(tuned_profile_yaml(args.profile, res.gains, res.defaults))
    if args.json:
        print(json.dumps(res.__dict__))
        return 0
    print(f"{'gain':<5} {'default':>10} {'tuned':>10}")
    for k in tn.SPACE:
        if k in res.gains:
            print(f"{k:<5} {res.defaults[k]:10.4g} {res.gains[k]:10.4g}")
    print(
        f"converged: default {100 * res.converged_default:.0f} %, tuned "
        f"{100 * res.converged:.0f} % of {args.starts} starts"
    )
    print(
        f"mean |y_e|: default {res.iae_default:.3f} m, tuned {res.iae:.3f} m ({res.trials} trials)"
    )
    print(
        f"steady RMS y_e (last quarter): default {res.steady_rms_default:.4f} m, tuned "
        f"{res.steady_rms:.4f} m"
    )
    if args.out:
        print(f"profile written to {args.out}")
    return 0
