"""``usv-companion tune PROFILE``: choose the law's gains for a vessel profile by Monte Carlo.

Method: :mod:`usv_companion.tune` (Optuna over k1, k2, k3, l1..l4; the batch engine flies each
candidate from many starts). ``--cluster`` runs the Monte Carlo chunks on Dask.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from ..backstepping import BacksteppingGains
from ..errors import MissingDependencyError, UsvError
from ..guidance.los import ImprovedLOS
from ..paths import Line
from ..vessel_io import load_vessel


def register(sub: Any) -> None:
    p = sub.add_parser(
        "tune",
        help="choose k1, k2, k3 and l1..l4 for a vessel profile by Monte Carlo (Optuna)",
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
        help="largest current of the Monte Carlo, m/s (default 0: the law has no "
        "integral action, so a current leaves a steady offset)",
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


def run(args: argparse.Namespace) -> int:
    from .. import tune as tn

    vessel = load_vessel(args.profile)
    if args.starts < 1 or args.trials < 1:
        raise UsvError("--starts and --trials must be at least 1")
    if args.mission:
        from ..bundled import resolve_mission
        from ..mission.loader import load_mission

        m = load_mission(resolve_mission(args.mission))
        path, u_d = m.path, m.u_d
        if not isinstance(m.guidance, ImprovedLOS):
            raise UsvError(f"tune searches the improved LOS; the mission uses {m.guidance.name}")
        defaults = tn.default_gains(m.gains, m.guidance)
    else:
        path, u_d = Line((0.0, 0.0), (400.0, 400.0)), args.speed
        defaults = tn.default_gains(BacksteppingGains(), ImprovedLOS())
    sc = tn.monte_carlo(
        path,
        u_d,
        vessel,
        args.starts,
        seed=args.seed,
        duration_s=args.duration,
        current_m_s=args.current,
    )
    fmap, close, chunks = tn.serial_map, None, 1
    if args.cluster:
        fmap, close = dask_map(args.cluster)
        chunks = max(2, min(args.starts, 8))
    try:
        res = tn.tune(
            sc, defaults, n_trials=args.trials, seed=args.seed, n_chunks=chunks, map_fn=fmap
        )
    finally:
        if close is not None:
            close()
    if args.json:
        print(json.dumps(res.__dict__))
        return 0
    print(f"{'gain':<5} {'default':>10} {'tuned':>10}")
    for k in tn.SPACE:
        print(f"{k:<5} {res.defaults[k]:10.4g} {res.gains[k]:10.4g}")
    print(
        f"converged: default {100 * res.converged_default:.0f} %, tuned "
        f"{100 * res.converged:.0f} % of {args.starts} starts"
    )
    print(
        f"mean |y_e|: default {res.iae_default:.3f} m, tuned {res.iae:.3f} m ({res.trials} trials)"
    )
    return 0
