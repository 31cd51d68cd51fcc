"""Gain tuning for a vessel profile: Monte Carlo on the batch engine, driven by Optuna.

The gains searched are the backstepping k1, k2, k3 (eq. (9)-(10)), the improved look-ahead
l1..l4 (eq. (5), (6), (12)) and the integral gains of the profile, ki_u (surge) and ki_r
(course; docs/control.md, :class:`usv_companion.vessel.VesselModel`), and ilos_kappa, its
cross-track integral on the look-ahead law (:func:`usv_companion.guidance.with_integral`,
which the batch engine applies from the profile; its gate ilos_gate_m is held). ki_r is kept below
``KI_R_STABLE_FRACTION`` k2 k3: the course loop s^3 + k3 s^2 + k2 s + ki_r is stable only for
ki_r < k2 k3. Each candidate is flown from ``n_starts`` Monte Carlo starts at
once (:func:`usv_companion.batch.simulate_batch`, vectorised over boats) within the profile's
actuator limits, each start with its own pose, speed, current and sensor noise. The score of a
candidate::

    J = 1000 (1 - f_conv) + mean IAE(y_e) / T                                          (T1)

where f_conv is the fraction of starts that converge (|y_e| < 0.1 m from some time to the end,
``BatchResult.metrics`` settle_s) and IAE/T the mean absolute cross-track error (m) over the run:
convergence first, then accuracy. With ``latency_s`` the law sees each start's state that
old (rounded to control steps), noise added::

    y_meas(t) = y(t - latency_s) + n                                                  (T2)

the delay of telemetry and set-points a real autopilot link adds (on ArduPilot's SITL about
0.1-0.2 s): gains tuned on a delay-free model are stiffer than such a loop takes. With
``v_bias_m_s`` the law's sway velocity carries a constant bias::

    v_meas = v + b_v                                                                   (T3)

what ArduPilot's EKF reports on a hull without sideslip (-0.04..-0.1 m/s: its velocity and
heading disagree by 0.01-0.02 rad; usv_companion/vessel.py ``ARDUPILOT_MOTORBOAT``): a course
bias that only the integral action (ki_r, ilos_kappa) removes, so a Monte Carlo without it
tunes them to off. ``objective="steady"`` replaces the mean |y_e| of (T1) by the steady RMS of
y_e (last quarter of each run): J = 1000 (1 - f_conv) + mean steady RMS.

Optuna's TPE sampler (seeded) minimises J over log-uniform
ranges. The Monte Carlo draws are fixed for the whole search (common random numbers), so two
candidates are compared on the same starts.

**Adding a gain** (e.g. a cross-track integral of a look-ahead law in
:mod:`usv_companion.guidance`): one entry in :data:`SPACE` (its search range) and one
:data:`APPLIERS` function that puts its value into the :class:`LawSetup` a candidate flies
(``dataclasses.replace`` of the guidance law with the new field), and its default in
:func:`default_gains`. Sampling, the Monte Carlo, the score and the report go by :data:`SPACE`.

:func:`search` is the Optuna loop alone, with the objective plugged in (a function of the
constrained gains): :func:`tune` plugs in the batch engine's (T1);
``benchmarks/tune_ardupilot.py`` a steady RMS measured on ArduPilot's SITL, where the batch
objective did not transfer (docs/identify.md).

``evaluate`` is a plain function of picklable arguments, so a cluster (Dask) can run the
chunks of a Monte Carlo: ``map_chunks`` takes any ``map`` (builtin, ``Client.map`` + gather).

Pure: numpy (and optuna, imported when tuning), no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .backstepping import BacksteppingGains
from .batch import BatchConfig, InitialStates, simulate_batch
from .errors import ConfigError, MissingDependencyError
from .guidance import LookAhead
from .guidance.los import ImprovedLOS
from .paths import Path
from .vessel import VesselModel

# (low, high) of each gain, searched log-uniformly
SPACE: dict[str, tuple[float, float]] = {
    "k1": (0.05, 20.0),
    "k2": (0.05, 40.0),
    "k3": (0.05, 40.0),
    "l1": (1.0, 400.0),
    "l2": (0.05, 5.0),
    "l3": (0.2, 5.0),
    "l4": (0.5, 50.0),
    "ki_u": (1e-4, 10.0),  # 1/s^2; the low end is "off" (log-uniform cannot reach 0)
    "ki_r": (1e-4, 40.0),  # 1/s^3; and below KI_R_STABLE_FRACTION k2 k3 (constrained)
    "ilos_kappa": (1e-3, 5.0),  # -; the low end is "off"
}
INTEGRAL = ("ki_u", "ki_r", "ilos_kappa")  # the gains the vessel profile carries
KI_R_STABLE_FRACTION = 0.5  # ki_r at most this fraction of k2 k3 (stability bound ki_r < k2 k3)
CONVERGENCE_WEIGHT = 1000.0  # weight of a non-converged fraction in (T1) (m)


@dataclass(frozen=True)
class Scenario:
    """What each candidate flies: a path at one speed, and the Monte Carlo of its starts."""

    path: Path
    u_d: float  # desired speed (m/s)
    vessel: VesselModel
    duration_s: float
    starts: tuple[tuple[float, ...], ...]  # (x, y, psi, u, v, r) per start
    currents: tuple[tuple[float, float], ...]  # (V_n, V_e) per start (m/s)
    noise: tuple[float, float, float]  # std of position (m), velocity (m/s), heading (rad)
    seed: int = 0
    control_dt: float = 0.05
    latency_s: float = 0.0  # the law sees the state this old (telemetry and set-point delay)
    v_bias_m_s: float = 0.0  # constant bias of the sway velocity the law sees (T3) (m/s)
    objective: str = "iae"  # second term of (T1): "iae" (mean |y_e|) or "steady" (steady RMS)


def monte_carlo(
    path: Path,
    u_d: float,
    vessel: VesselModel,
    n: int,
    seed: int = 0,
    duration_s: float = 150.0,
    offset_m: float = 40.0,
    current_m_s: float = 0.1,
    noise: tuple[float, float, float] = (0.05, 0.02, 0.005),
    n_currents: int = 4,
    latency_s: float = 0.0,
    v_bias_m_s: float = 0.0,
    objective: str = "iae",
) -> Scenario:
    """``n`` starts near the path's start: lateral offset up to ``offset_m`` either side, along
    offset up to 10 m, heading within +-90 deg of the path, speed 0..u_d, a current of up to
    ``current_m_s`` in any direction: ``n_currents`` currents drawn, shared in turn by the
    starts (the batch engine takes one current per batch: each is one vectorised batch)."""
    rng = np.random.default_rng(seed)
    x0, y0 = (float(c) for c in path.point(0.0))
    chi = float(path.tangent(0.0))
    pool = []
    for _ in range(max(1, n_currents)):
        c, d = rng.uniform(0.0, current_m_s), rng.uniform(0.0, 2 * math.pi)
        pool.append((c * math.cos(d), c * math.sin(d)))
    starts, currents = [], []
    for k in range(n):
        lat = rng.uniform(-offset_m, offset_m)
        along = rng.uniform(0.0, 10.0)
        x = x0 + along * math.cos(chi) - lat * math.sin(chi)
        y = y0 + along * math.sin(chi) + lat * math.cos(chi)
        psi = chi + rng.uniform(-0.5 * math.pi, 0.5 * math.pi)
        starts.append((x, y, psi, rng.uniform(0.0, u_d), 0.0, 0.0))
        currents.append(pool[k % len(pool)])
    return Scenario(
        path,
        u_d,
        vessel,
        duration_s,
        tuple(starts),
        tuple(currents),
        noise,
        seed,
        latency_s=latency_s,
        v_bias_m_s=v_bias_m_s,
        objective=objective,
    )


@dataclass(frozen=True)
class LawSetup:
    """What one candidate flies: the vessel profile (with its integral gains), the
    backstepping gains and the look-ahead law."""

    vessel: VesselModel
    gains: BacksteppingGains
    guidance: LookAhead


def _apply_backstepping(law: LawSetup, g: Mapping[str, float]) -> LawSetup:
    return replace(law, gains=BacksteppingGains(g["k1"], g["k2"], g["k3"]))


def _apply_lookahead(law: LawSetup, g: Mapping[str, float]) -> LawSetup:
    return replace(law, guidance=ImprovedLOS(g["l1"], g["l2"], g["l3"], g["l4"]))


def _apply_integral(law: LawSetup, g: Mapping[str, float]) -> LawSetup:
    present = {k: g[k] for k in INTEGRAL if k in g}
    return replace(law, vessel=replace(law.vessel, **present)) if present else law


# How each gain of SPACE gets into what a candidate flies, in order (see "Adding a gain").
APPLIERS: list[Callable[[LawSetup, Mapping[str, float]], LawSetup]] = [
    _apply_backstepping,
    _apply_lookahead,
    _apply_integral,
]


def law_setup(vessel: VesselModel, gains: Mapping[str, float]) -> LawSetup:
    """The :class:`LawSetup` of ``gains`` (names of :data:`SPACE`) on ``vessel``."""
    law = LawSetup(vessel, BacksteppingGains(), ImprovedLOS())
    for apply in APPLIERS:
        law = apply(law, gains)
    return law


def constrain(gains: Mapping[str, float]) -> dict[str, float]:
    """``gains`` with an integral gain at the low end of its range off (0: the enqueued
    default of a profile without integral action is exactly that profile), and ki_r held
    below ``KI_R_STABLE_FRACTION`` k2 k3 (the course loop with integral action is stable only
    for ki_r < k2 k3)."""
    out = dict(gains)
    for k in INTEGRAL:
        if k in out and out[k] <= SPACE[k][0]:
            out[k] = 0.0
    if "ki_r" in out:
        out["ki_r"] = min(out["ki_r"], KI_R_STABLE_FRACTION * out["k2"] * out["k3"])
    return out


OBJECTIVES = ("iae", "steady")


def evaluate(scenario: Scenario, gains: dict[str, float], indices: Sequence[int]) -> np.ndarray:
    """Fly the starts ``indices`` with ``gains``: per start (converged 0/1, IAE/T in m), or
    (converged, steady RMS in m) when the scenario's objective is ``steady``."""
    out = fly(scenario, gains, indices)
    return out[:, [0, 2]] if scenario.objective == "steady" else out[:, :2]


def fly(scenario: Scenario, gains: Mapping[str, float], indices: Sequence[int]) -> np.ndarray:
    """Fly the starts ``indices`` with ``gains``: per start (converged 0/1, IAE/T in m,
    steady RMS of y_e over the last quarter of the run in m).

    The batch engine takes one current per batch, so the starts are grouped by current.
    Gains missing from ``gains`` are the defaults (the profile's integral gains).
    """
    law = law_setup(scenario.vessel, {**_vessel_integral(scenario.vessel), **gains})
    bg, la, vessel = law.gains, law.guidance, law.vessel
    out = np.zeros((len(indices), 3))
    sp, sv, sh = scenario.noise
    groups: dict[tuple[float, float], list[int]] = {}
    for j, i in enumerate(indices):
        groups.setdefault(scenario.currents[i], []).append(j)
    for current, js in groups.items():
        idx = [indices[j] for j in js]
        arr = np.array([scenario.starts[i] for i in idx], dtype=float).T
        init = InitialStates(*(a.copy() for a in arr))
        rng = np.random.default_rng(scenario.seed * 7919 + idx[0])

        delay = max(0, round(scenario.latency_s / scenario.control_dt))
        past: list[tuple[Any, ...]] = []

        def sensor(
            _t: float,
            st: tuple[Any, ...],
            rng: Any = rng,
            past: list[tuple[Any, ...]] = past,
            delay: int = delay,
        ) -> tuple[Any, ...]:
            # (T2): the state ``delay`` control steps old, with noise
            past.append(tuple(np.array(a, copy=True) for a in st))
            del past[: -(delay + 1)]
            x, y, psi, u, v, r = past[0]
            m = len(x)
            return (
                x + rng.normal(0, sp, m),
                y + rng.normal(0, sp, m),
                psi + rng.normal(0, sh, m),
                u + rng.normal(0, sv, m),
                v + scenario.v_bias_m_s + rng.normal(0, sv, m),  # (T3)
                r,
            )

        cfg = BatchConfig(
            duration=scenario.duration_s,
            control_dt=scenario.control_dt,
            plant_dt=min(0.05, scenario.control_dt),
            current_ned=current,
            log_every=5,
            log_columns=("x_e", "y_e", "tau_u", "tau_r"),
        )
        with np.errstate(all="ignore"):
            res = simulate_batch(
                scenario.path, scenario.u_d, vessel, la, bg, init, cfg, sensor=sensor
            )
            met = res.metrics()
        conv = np.isfinite(met["settle_s"]).astype(float)
        iae = met["iae_m_s"] / scenario.duration_s
        iae = np.where(np.isfinite(iae), iae, 1e6)
        steady = np.where(np.isfinite(met["steady_rms_m"]), met["steady_rms_m"], 1e6)
        for k, j in enumerate(js):
            out[j] = (conv[k], iae[k], steady[k])
    return out


def _vessel_integral(vessel: VesselModel) -> dict[str, float]:
    return {k: float(getattr(vessel, k)) for k in INTEGRAL}


def score(per_start: np.ndarray) -> float:
    """(T1) from :func:`evaluate`'s rows."""
    return float(CONVERGENCE_WEIGHT * (1.0 - per_start[:, 0].mean()) + per_start[:, 1].mean())


MapFn = Callable[[Callable[..., Any], Sequence[Any], Sequence[Any], Sequence[Any]], list[Any]]


def serial_map(fn: Callable[..., Any], *iterables: Sequence[Any]) -> list[Any]:
    return list(map(fn, *iterables))


def map_chunks(
    scenario: Scenario,
    gains: dict[str, float],
    n_chunks: int,
    map_fn: Any = serial_map,
    fn: Callable[..., np.ndarray] = evaluate,
) -> np.ndarray:
    """``fn`` (:func:`evaluate`, or :func:`fly`) over the Monte Carlo cut into ``n_chunks``,
    through ``map_fn``."""
    n = len(scenario.starts)
    chunks = [list(c) for c in np.array_split(np.arange(n), max(1, min(n_chunks, n))) if len(c)]
    parts = map_fn(fn, [scenario] * len(chunks), [gains] * len(chunks), chunks)
    return np.concatenate(list(parts), axis=0)


@dataclass(frozen=True)
class TuneResult:
    """Chosen gains against the defaults, on the same Monte Carlo."""

    gains: dict[str, float]
    defaults: dict[str, float]
    converged: float  # fraction of starts that converge with the chosen gains
    converged_default: float
    iae: float  # mean IAE / T (m)
    iae_default: float
    trials: int
    steady_rms: float = math.nan  # mean over starts of the steady RMS of y_e (m), chosen gains
    steady_rms_default: float = math.nan  # the same with the defaults


def default_gains(
    gains: BacksteppingGains, lookahead: ImprovedLOS, vessel: VesselModel | None = None
) -> dict[str, float]:
    """The gains of :data:`SPACE` as a mission (and, for ki_u and ki_r, a profile) has them;
    without ``vessel`` the integral gains are left out (:func:`tune` takes the scenario's)."""
    out = {
        "k1": gains.k1,
        "k2": gains.k2,
        "k3": gains.k3,
        "l1": lookahead.l1,
        "l2": lookahead.l2,
        "l3": lookahead.l3,
        "l4": lookahead.l4,
    }
    if vessel is not None:
        out.update(_vessel_integral(vessel))
    return out


def search(
    objective: Callable[[dict[str, float]], float],
    defaults: Mapping[str, float],
    n_trials: int = 40,
    seed: int = 0,
    hold: Sequence[str] = (),
    enqueue: Sequence[Mapping[str, float]] = (),
    progress: Callable[[int, float], None] | None = None,
    space: Mapping[str, tuple[float, float]] = SPACE,
    n_startup_trials: int = 10,
) -> tuple[dict[str, float], Any]:
    """Minimise ``objective`` (a function of the constrained gains) over every gain of
    ``space`` but ``hold`` with Optuna's TPE (seeded): the search of :func:`tune`, with the
    objective plugged in (the batch engine's (T1) there; a run on the autopilot itself in
    ``benchmarks/tune_ardupilot.py``).

    ``defaults`` (every gain of ``space``) is the first trial, then each of ``enqueue`` (e.g.
    another search's best), clipped into the ranges (an integral gain of 0, off, is its low
    end). Each candidate passes :func:`constrain` before ``objective`` sees it. TPE samples at
    random until ``n_startup_trials`` trials (the enqueued ones among them) have ended
    (Optuna's default 10; fewer for an objective that costs minutes).

    Returns the best trial's constrained gains and the Optuna study (its trials, in order).
    """
    try:
        import optuna
    except ImportError:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            "tune needs optuna: pip install 'usv-companion[tune]'"
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    unknown = sorted((set(defaults) | set(hold)) - set(space))
    if unknown:
        raise ConfigError(f"no search range for gain {unknown[0]!r} (add it to SPACE)")
    missing = sorted(set(space) - set(defaults))
    if missing:
        raise ConfigError(f"no default for gain {missing[0]!r} (add it to default_gains)")
    names = [k for k in space if k not in hold]
    held = {k: float(defaults[k]) for k in space if k in hold}

    def trial_objective(trial: Any) -> float:
        g = {k: trial.suggest_float(k, *space[k], log=True) for k in names}
        j = float(objective(constrain({**held, **g})))
        if progress is not None:
            progress(trial.number, j)
        return j

    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=n_startup_trials)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    for extra in (defaults, *enqueue):
        start = {**defaults, **extra}
        study.enqueue_trial({k: min(max(start[k], space[k][0]), space[k][1]) for k in names})
    study.optimize(trial_objective, n_trials=n_trials)
    return constrain({**held, **study.best_params}), study


def tune(
    scenario: Scenario,
    defaults: dict[str, float],
    n_trials: int = 40,
    seed: int = 0,
    n_chunks: int = 1,
    map_fn: Any = serial_map,
    progress: Callable[[int, float], None] | None = None,
    hold: Sequence[str] = (),
) -> TuneResult:
    """Minimise (T1) over every gain of :data:`SPACE` but ``hold`` with Optuna's TPE, starting
    from ``defaults`` (:func:`search` with the batch engine's objective).

    A gain missing from ``defaults`` defaults to the scenario's profile (ki_u, ki_r); the
    gains in ``hold`` stay at their defaults (e.g. ``INTEGRAL``: the profile's integral gains).
    """
    defaults = {**_vessel_integral(scenario.vessel), **defaults}

    def objective(g: dict[str, float]) -> float:
        return score(map_chunks(scenario, g, n_chunks, map_fn))

    best, study = search(objective, defaults, n_trials, seed, hold=hold, progress=progress)
    chosen = map_chunks(scenario, best, n_chunks, map_fn, fn=fly)
    base = map_chunks(scenario, dict(defaults), n_chunks, map_fn, fn=fly)
    return TuneResult(
        gains=best,
        defaults=dict(defaults),
        converged=float(chosen[:, 0].mean()),
        converged_default=float(base[:, 0].mean()),
        iae=float(chosen[:, 1].mean()),
        iae_default=float(base[:, 1].mean()),
        trials=len(study.trials),
        steady_rms=float(chosen[:, 2].mean()),
        steady_rms_default=float(base[:, 2].mean()),
    )
