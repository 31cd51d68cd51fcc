"""Tune the law's gains on the autopilot itself: each candidate flown on ArduPilot Rover SITL
(issue 13, goal 3b).

Why: gains tuned by ``usv-companion tune`` on the batch engine (even with latency, the EKF's
sway bias and its noise) won there by 15 % and lost on the SITL by a factor 2-3
(benchmarks/results/identify.md): the batch model does not hold what limits the steady RMS on
ArduPilot (the EKF's estimate, the loop's latency and scheduling, the RC PWM's quantisation and
dead zone). So the objective here is measured on the SITL::

    J(g) = median over n runs of RMS(y_e) over the steady window                       (S1)

with y_e from ArduPilot's own GLOBAL_POSITION_INT on the observer's link, the steady window of
``benchmarks/ardupilot.py`` (from max(20 s, acquisition + 10 s) to the end of the observation,
capped by ``--max-seconds``), the same figure the benchmark reports; a run that errors,
diverges or has no steady window counts ``FAILED_M``. The search is
:func:`usv_companion.tune.search` (Optuna TPE over the same :data:`~usv_companion.tune.SPACE`,
under the same :func:`~usv_companion.tune.constrain`, e.g. ki_r <= k2 k3 / 2), the defaults the
first trial, then any ``--enqueue`` candidates (e.g. the batch engine's best).

A candidate is a profile (the identified one with its ki_u, ki_r, ilos_kappa) and a mission (the
Case 2 line with its ``control:`` k1..k3 and ``guidance:`` l1..l4), written as files and flown
by ``benchmarks/ardupilot.py``'s :func:`run_case` (the daemon in manual-rc, each run in its own
network namespace), ``--jobs`` at a time.

Subcommands::

    # the spread and the sensitivity: named candidates, ABAB..., --repeat runs each
    .venv/bin/python benchmarks/tune_ardupilot.py compare --max-seconds 60 --repeat 3 \\
        --candidate 'stiff:k1=20,k2=40,k3=40' --json /tmp/probe.json
    # the search (every trial saved to --json as it ends)
    .venv/bin/python benchmarks/tune_ardupilot.py tune --trials 12 --runs-per-trial 2 \\
        --max-seconds 60 --json benchmarks/results/tune-ardupilot.json
    # the confirmation: fresh full-length runs, defaults against the search's best, alternating
    .venv/bin/python benchmarks/tune_ardupilot.py compare --repeat 4 \\
        --candidate 'tuned:@benchmarks/results/tune-ardupilot.json' --json ...

``compare`` always flies ``defaults`` (the base profile's and mission's gains) first in each
round. Cost: one run of the 60 s line is ~75 s of wall-clock (SITL start, EKF, engage, run);
``--jobs 2`` runs two at a time.

Needs ARDUPILOT_SITL (default ../shared/ardupilot when it exists) and ``unshare -n``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path as FsPath
from typing import Any

ROOT = FsPath(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tests.support.benchmarks import load_benchmark  # noqa: E402
from usv_companion import tune as tn  # noqa: E402
from usv_companion.commands.tune import tuned_profile_yaml  # noqa: E402
from usv_companion.mission.loader import load_mission  # noqa: E402
from usv_companion.vessel_io import load_vessel  # noqa: E402

ap = load_benchmark("ardupilot")

PROFILE = ROOT / "benchmarks" / "results" / "ardupilot-motorboat-identified.yaml"
MISSION = ROOT / "missions" / "paper-case2-line.yaml"
MISSION_NAME = "paper-case2-line"  # benchmarks/ardupilot.py's case the mission file stands in for
FRAME = "motorboat"
FAILED_M = 10.0  # (S1) value of a run that errored, diverged or has no steady window (m)
CONTROL = ("k1", "k2", "k3")  # the mission's control: block
GUIDANCE = ("l1", "l2", "l3", "l4")  # the mission's guidance: block


# --- candidates (files) ------------------------------------------------------------------------


def base_gains(profile: FsPath = PROFILE, mission: FsPath = MISSION) -> dict[str, float]:
    """The gains of :data:`usv_companion.tune.SPACE` as ``mission`` (k, l) and ``profile``
    (ki_u, ki_r, ilos_kappa) have them: the hand-set defaults."""
    m = load_mission(mission)
    return tn.default_gains(m.gains, m.guidance, load_vessel(str(profile)))


def mission_yaml(mission: FsPath, gains: Mapping[str, float], name: str) -> str:
    """``mission`` with ``gains``' k1..k3 in ``defaults.control`` and l1..l4 in
    ``defaults.guidance`` (the law kept), renamed ``name``."""
    import yaml

    data = yaml.safe_load(FsPath(mission).read_text(encoding="utf-8"))
    d = data.setdefault("defaults", {})
    d["control"] = {**d.get("control", {}), **{k: float(gains[k]) for k in CONTROL}}
    d["guidance"] = {**d.get("guidance", {}), **{k: float(gains[k]) for k in GUIDANCE}}
    data["name"] = name
    head = f"# {FsPath(mission).name} with gains chosen by benchmarks/tune_ardupilot.py\n"
    return head + yaml.safe_dump(data, sort_keys=False)


def write_candidate(
    gains: Mapping[str, float],
    out_dir: FsPath,
    name: str,
    profile: FsPath = PROFILE,
    mission: FsPath = MISSION,
    defaults: Mapping[str, float] | None = None,
) -> tuple[FsPath, FsPath]:
    """The profile (``profile`` with ``gains``' integral gains) and the mission (``mission``
    with the rest) of a candidate, as ``out_dir/NAME-profile.yaml`` and ``NAME-mission.yaml``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    p, m = out_dir / f"{name}-profile.yaml", out_dir / f"{name}-mission.yaml"
    g = {k: float(v) for k, v in gains.items()}
    p.write_text(
        tuned_profile_yaml(str(profile), g, dict(defaults or base_gains(profile, mission))),
        encoding="utf-8",
    )
    m.write_text(mission_yaml(mission, g, f"{MISSION_NAME}-{name}"), encoding="utf-8")
    return p, m


def parse_candidate(text: str, defaults: Mapping[str, float]) -> tuple[str, dict[str, float]]:
    """``NAME:k1=5,l1=20`` (the defaults with those gains changed), ``NAME:x0.5=k1,k2,k3``
    (those gains scaled from the defaults), ``NAME:@FILE.json`` (the best trial of a ``tune``
    run's JSON) or ``NAME:=PROFILE.yaml,MISSION.yaml`` (the gains of those files, flown as
    they are: :func:`candidate_files`)."""
    name, sep, spec = text.partition(":")
    if not sep or not name:
        raise ValueError(f"{text!r}: expected NAME:GAIN=VALUE,... or NAME:@FILE.json")
    g = dict(defaults)
    files = candidate_files(text)
    if files is not None:
        return name, base_gains(*files)
    if spec.startswith("@"):
        data = json.loads(FsPath(spec[1:]).read_text(encoding="utf-8"))
        g.update(data["best"]["gains"])
    elif spec.startswith("x"):
        factor, _, keys = spec[1:].partition("=")
        for k in keys.split(","):
            g[_known(k.strip())] = defaults[k.strip()] * float(factor)
    elif spec:
        for item in spec.split(","):
            k, _, v = item.partition("=")
            g[_known(k.strip())] = float(v)
    return name, tn.constrain(g)


def candidate_files(text: str) -> tuple[FsPath, FsPath] | None:
    """The (profile, mission) files of a ``NAME:=PROFILE.yaml,MISSION.yaml`` candidate; None
    for the other forms of :func:`parse_candidate`."""
    _, _, spec = text.partition(":")
    if not spec.startswith("="):
        return None
    profile, sep, mission = spec[1:].partition(",")
    if not sep:
        raise ValueError(f"{text!r}: expected NAME:=PROFILE.yaml,MISSION.yaml")
    return FsPath(profile).resolve(), FsPath(mission).resolve()


def _known(k: str) -> str:
    if k not in tn.SPACE:
        raise ValueError(f"unknown gain {k!r}: choose from {', '.join(tn.SPACE)}")
    return k


# --- runs and their statistics (pure) ---------------------------------------------------------


def run_value(row: Mapping[str, Any]) -> float:
    """(S1)'s term of one run: its steady RMS of y_e (m), or ``FAILED_M`` when the run errored,
    diverged or has no steady window."""
    if row.get("status") != "ok" or row.get("diverged") or row.get("rms") is None:
        return FAILED_M
    return float(row["rms"])


@dataclass(frozen=True)
class Summary:
    """Median and spread of one candidate's runs (m)."""

    n: int
    median: float
    low: float  # the least
    high: float  # the largest
    values: tuple[float, ...]

    @property
    def spread(self) -> float:
        return self.high - self.low


def summarise(values: Sequence[float]) -> Summary:
    v = tuple(float(x) for x in values)
    if not v:
        return Summary(0, math.nan, math.nan, math.nan, ())
    return Summary(len(v), statistics.median(v), min(v), max(v), v)


@dataclass(frozen=True)
class Verdict:
    """Candidate against the defaults on fresh runs."""

    defaults: Summary
    candidate: Summary
    beats: bool  # the candidate's median below the defaults'
    separated: bool  # every run of the candidate below every run of the defaults

    @property
    def change(self) -> float:
        """Relative change of the median (negative: better)."""
        return self.candidate.median / self.defaults.median - 1.0


def verdict(defaults: Sequence[float], candidate: Sequence[float]) -> Verdict:
    a, b = summarise(defaults), summarise(candidate)
    return Verdict(a, b, bool(b.median < a.median), bool(b.n and a.n and b.high < a.low))


def interleaved(names: Sequence[str], repeat: int) -> list[tuple[str, int]]:
    """The run order of a comparison: every candidate once per round (ABAB...), ``repeat``
    rounds: (name, round) pairs. Two at a time (``--jobs 2``) with two candidates, A and B of
    a round share the machine's load; with three, the pairs that run together rotate (the
    defaults ran beside the tuned gains in 2 of 4 rounds of the committed confirmation)."""
    return [(n, k) for k in range(repeat) for n in names]


# --- flying candidates (I/O) -----------------------------------------------------------------


@dataclass(frozen=True)
class Flight:
    """What each run flies: the base files, the cap on the observation, the parallelism."""

    profile: FsPath = PROFILE
    mission: FsPath = MISSION
    max_s: float | None = 60.0  # cap each run at this long after ENGAGED (s); None: full line
    jobs: int = 2
    work: FsPath = FsPath(tempfile.gettempdir()) / "tune-ardupilot"


def fly(
    flight: Flight,
    runs: Sequence[tuple[str, dict[str, float]]],
    variants: Sequence[str] | None = None,
    files: Mapping[str, tuple[FsPath, FsPath]] | None = None,
) -> list[dict[str, Any]]:
    """Fly each (name, gains), ``flight.jobs`` at a time; one benchmark row per run, with its
    name and gains (in order of ``runs``). A name in ``files`` flies those (profile, mission)
    files as they are; the others, files written into ``flight.work``. ``variants`` names the
    runs' cases (benchmarks/ardupilot.py's ``--tag``; default NAME-INDEX)."""
    defaults = base_gains(flight.profile, flight.mission)
    settings = ap.Settings(max_s=flight.max_s)
    files = files or {}

    def one(i: int, name: str, gains: dict[str, float]) -> dict[str, Any]:
        variant = variants[i] if variants is not None else f"{name}-{i}"
        if name in files:
            p, m = files[name]
        else:
            p, m = write_candidate(
                gains, flight.work, variant, flight.profile, flight.mission, defaults
            )
        case = ap.Case(MISSION_NAME, FRAME, "manual-rc", vessel=str(p), mission_path=str(m),
                       variant=variant)  # fmt: skip
        row = ap.run_case(case, settings)
        row.pop("_track", None)
        return {"name": name, "gains": gains, "value": run_value(row), **row}

    with ThreadPoolExecutor(max_workers=flight.jobs) as pool:
        futures = [pool.submit(one, i, n, g) for i, (n, g) in enumerate(runs)]
        return [f.result() for f in futures]


def _brief(row: Mapping[str, Any]) -> dict[str, Any]:
    keys = ("name", "value", "status", "rms", "mean", "max_abs", "rms_true", "mean_true",
            "sog_mean", "ended", "window", "error", "load_avg_start", "load_avg_end", "wall_s",
            "started_utc", "revision")  # fmt: skip
    return {k: row.get(k) for k in keys}


def _save(path: FsPath | None, data: Mapping[str, Any]) -> None:
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)


def _log(text: str) -> None:
    print(f"[{time.strftime('%H:%M:%S', time.gmtime())}] {text}", file=sys.stderr, flush=True)


def _gains_text(g: Mapping[str, float]) -> str:
    return " ".join(f"{k} {g[k]:.4g}" for k in tn.SPACE if k in g)


def local_space(defaults: Mapping[str, float], factor: float) -> dict[str, tuple[float, float]]:
    """The search range of each gain: ``defaults`` divided and multiplied by ``factor``, within
    :data:`usv_companion.tune.SPACE` (a gain that is off by default: its SPACE range).

    A dozen trials of a run that costs a minute cannot search SPACE (four decades per gain,
    ten gains, and TPE's first ten trials are random: far from a law that works on the SITL,
    where k1..k3 doubled already gives five times the defaults' steady RMS); around the
    defaults they refine a law that already works."""
    out = {}
    for k, (lo, hi) in tn.SPACE.items():
        d = float(defaults[k])
        out[k] = (max(lo, d / factor), min(hi, d * factor)) if d > lo else (lo, hi)
    return out


def sitl_search(
    evaluate: Callable[[dict[str, float]], list[float]],
    defaults: Mapping[str, float],
    n_trials: int,
    seed: int = 0,
    enqueue: Sequence[Mapping[str, float]] = (),
    hold: Sequence[str] = (),
    on_trial: Callable[[dict[str, Any]], None] | None = None,
    around: float | None = None,
    n_startup_trials: int = 10,
) -> tuple[dict[str, float], list[dict[str, Any]]]:
    """Minimise (S1) with :func:`usv_companion.tune.search`: ``evaluate(gains)`` flies the
    runs of one candidate and returns their values; the trial's score is their median.
    With ``around``, the search is within :func:`local_space` of the defaults.
    Returns the best gains and one record per trial (gains, values, median), each passed to
    ``on_trial`` as it ends."""
    trials: list[dict[str, Any]] = []

    def objective(g: dict[str, float]) -> float:
        t0 = time.monotonic()
        values = [float(v) for v in evaluate(g)]
        rec = {"trial": len(trials), "gains": g, "values": values,
               "median": statistics.median(values), "wall_s": time.monotonic() - t0}  # fmt: skip
        trials.append(rec)
        if on_trial is not None:
            on_trial(rec)
        return rec["median"]

    space = tn.SPACE if around is None else local_space(defaults, around)
    best, _study = tn.search(
        objective, defaults, n_trials, seed, hold=hold, enqueue=enqueue, space=space,
        n_startup_trials=n_startup_trials,
    )  # fmt: skip
    return best, trials


# --- CLI ----------------------------------------------------------------------------------------


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", type=FsPath, default=PROFILE, help="base vessel profile")
    p.add_argument("--mission", type=FsPath, default=MISSION, help="base mission (the line)")
    p.add_argument("--max-seconds", type=float, default=None, metavar="S",
                   help="cap each run at S s after ENGAGED (default: the full line)")  # fmt: skip
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2)")
    p.add_argument("--json", type=FsPath, help="results (rewritten as each run/trial ends)")
    p.add_argument("--work", type=FsPath, default=Flight.work, help="candidate files go here")


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("compare", help="fly named candidates against the defaults, ABAB...")
    _common(c)
    c.add_argument(
        "--candidate",
        action="append",
        default=[],
        metavar="NAME:SPEC",
        help="NAME:k1=5,l1=20 | NAME:x0.5=k1,k2,k3 | NAME:@TUNE.json | "
        "NAME:=PROFILE.yaml,MISSION.yaml (repeatable)",
    )
    c.add_argument("--repeat", type=int, default=3, help="runs of each candidate (default 3)")
    c.add_argument(
        "--results",
        type=FsPath,
        metavar="FILE.md",
        help="also merge the runs into benchmarks/ardupilot.py's results FILE.md (and .json)",
    )
    c.add_argument("--tag", default="", help="prefix of the runs' variant names (--results)")
    t = sub.add_parser("tune", help="Optuna search with (S1) measured on the SITL")
    _common(t)
    t.add_argument("--trials", type=int, default=12, help="Optuna trials (default 12)")
    t.add_argument("--runs-per-trial", type=int, default=2, help="SITL runs per trial (2)")
    t.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    t.add_argument(
        "--enqueue",
        action="append",
        default=[],
        metavar="NAME:SPEC",
        help="a candidate tried right after the defaults (as --candidate)",
    )
    t.add_argument(
        "--around",
        type=float,
        default=3.0,
        metavar="F",
        help="search each gain within the default /F .. xF (default 3; 0: all of tune's SPACE)",
    )
    t.add_argument(
        "--startup",
        type=int,
        default=5,
        metavar="N",
        help="trials (the defaults and --enqueue among them) before TPE models (default 5)",
    )
    t.add_argument("--no-integral", action="store_true",
                   help="hold ki_u, ki_r, ilos_kappa at the profile's")  # fmt: skip
    t.add_argument("--write-profile", type=FsPath, help="the best candidate's profile here")
    t.add_argument("--write-mission", type=FsPath, help="the best candidate's mission here")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error("--jobs must be at least 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    ap._default_sitl()
    ap.REVISION = ap.git_revision()
    flight = Flight(args.profile, args.mission, args.max_seconds, args.jobs, args.work)
    defaults = base_gains(args.profile, args.mission)
    meta = {"benchmark": "benchmarks/tune_ardupilot.py", "argv": sys.argv[1:],
            "revision": ap.REVISION, "defaults": defaults, "max_s": args.max_seconds}  # fmt: skip
    with ap._interruptible():
        if args.command == "compare":
            return _compare(args, flight, defaults, meta)
        return _tune(args, flight, defaults, meta)


def _compare(args: argparse.Namespace, flight: Flight, defaults: dict[str, float],
             meta: dict[str, Any]) -> int:  # fmt: skip
    cands = dict([("defaults", dict(defaults))] + [parse_candidate(c, defaults)
                                                    for c in args.candidate])  # fmt: skip
    files = {"defaults": (flight.profile.resolve(), flight.mission.resolve())}
    for c in args.candidate:
        f = candidate_files(c)
        if f is not None:
            files[c.partition(":")[0]] = f
    order = interleaved(list(cands), args.repeat)
    rows: list[dict[str, Any]] = []
    full: list[dict[str, Any]] = []
    # a round at a time (jobs runs in flight), so an interrupted comparison keeps its rounds
    step = max(1, flight.jobs)
    for i in range(0, len(order), step):
        chunk = order[i : i + step]
        batch = [(n, cands[n]) for n, _ in chunk]
        variants = [f"{args.tag}{n}-run{k + 1}" for n, k in chunk]
        for r in fly(flight, batch, variants, files):
            rows.append(_brief(r))
            full.append(r)
            _log(f"{r['name']}: {r['value']:.4f} m ({r.get('ended') or r.get('error')})")
        _save(args.json, {**meta, "candidates": cands, "runs": rows})
        if args.results is not None:
            ap.write_results(args.results, full)
    print("| candidate | n | median steady RMS (m) | min .. max (m) | truth RMS median (m) | "
          "vs defaults |")  # fmt: skip
    print("|---|---:|---:|---|---:|---|")
    base = [r["value"] for r in rows if r["name"] == "defaults"]
    summaries = {}
    for n in cands:
        vals = [r["value"] for r in rows if r["name"] == n]
        truth = [r["rms_true"] for r in rows if r["name"] == n and r.get("rms_true") is not None]
        s, v = summarise(vals), verdict(base, vals)
        summaries[n] = {**asdict(s), "truth_median": statistics.median(truth) if truth else None,
                        "beats": v.beats, "separated": v.separated}  # fmt: skip
        vs = "" if n == "defaults" else (
            f"{v.change:+.0%}, {'beats' if v.beats else 'does not beat'}"
            f"{' (ranges apart)' if v.separated else ' (ranges overlap)'}"
        )  # fmt: skip
        tm = f"{statistics.median(truth):.4f}" if truth else "-"
        print(f"| {n} | {s.n} | {s.median:.4f} | {s.low:.4f} .. {s.high:.4f} | {tm} | {vs} |")
    _save(args.json, {**meta, "candidates": cands, "runs": rows, "summary": summaries})
    return 130 if ap.STOP.is_set() else 0


def _tune(args: argparse.Namespace, flight: Flight, defaults: dict[str, float],
          meta: dict[str, Any]) -> int:  # fmt: skip
    enqueue = [parse_candidate(c, defaults)[1] for c in args.enqueue]
    records: list[dict[str, Any]] = []
    t0 = time.monotonic()

    def evaluate(g: dict[str, float]) -> list[float]:
        if ap.STOP.is_set():
            raise ap.Stopped
        rows = fly(flight, [(f"t{len(records)}", g)] * args.runs_per_trial)
        evaluate.rows = [_brief(r) for r in rows]  # type: ignore[attr-defined]
        return [r["value"] for r in rows]

    def on_trial(rec: dict[str, Any]) -> None:
        rec["runs"] = evaluate.rows  # type: ignore[attr-defined]
        records.append(rec)
        best = min(records, key=lambda r: r["median"])
        _log(f"trial {rec['trial']}: median {rec['median']:.4f} m of "
             f"{', '.join(f'{v:.4f}' for v in rec['values'])} | best {best['median']:.4f} m "
             f"(trial {best['trial']}) | {_gains_text(rec['gains'])}")  # fmt: skip
        _save(args.json, {**meta, "trials": records, "best": best,
                          "wall_s": time.monotonic() - t0})  # fmt: skip

    try:
        best, _ = sitl_search(
            evaluate, defaults, args.trials, args.seed, enqueue,
            hold=tn.INTEGRAL if args.no_integral else (), on_trial=on_trial,
            around=args.around or None, n_startup_trials=args.startup,
        )  # fmt: skip
    except ap.Stopped:
        _log("interrupted: the trials so far are in the JSON")
        return 130
    rec = min(records, key=lambda r: r["median"])
    print("| trial | median steady RMS (m) | runs (m) | " + " | ".join(tn.SPACE) + " |")
    print("|---:|---:|---|" + "---:|" * len(tn.SPACE))
    for r in records:
        vals = ", ".join(f"{v:.4f}" for v in r["values"])
        gs = " | ".join(f"{r['gains'][k]:.4g}" for k in tn.SPACE)
        print(f"| {r['trial']} | {r['median']:.4f} | {vals} | {gs} |")
    print(f"\nbest: trial {rec['trial']}, {_gains_text(best)}; "
          f"{len(records)} trials, {time.monotonic() - t0:.0f} s wall-clock")  # fmt: skip
    if args.write_profile or args.write_mission:
        p, m = write_candidate(best, flight.work, "best", args.profile, args.mission, defaults)
        if args.write_profile:
            text = p.read_text(encoding="utf-8").replace(
                "# Tuned by usv-companion tune;",
                f"# Tuned on ArduPilot SITL by benchmarks/tune_ardupilot.py (trial {rec['trial']}, "
                f"median steady RMS {rec['median']:.4f} m);",
                1,
            )
            name = args.write_profile.stem
            text = "\n".join(
                f"name: {name}" if ln.startswith("name: ") else ln for ln in text.splitlines()
            )
            args.write_profile.write_text(text + "\n", encoding="utf-8")
        if args.write_mission:
            args.write_mission.write_text(m.read_text(encoding="utf-8"), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
