"""System identification of the 3-DOF hull of eq. (2) and its actuators from a logged run.

The model fitted (Liu et al. 2017, eq. (2), with the damping optionally quadratic, Fossen 2021
sec. 6.4)::

    m11 u_dot = m22 v r - (d11 + d11q |u|) u + tau_u                             (I1)
    m22 v_dot = -m11 u r - (d22 + d22q |v|) v
    m33 r_dot = (m11 - m22) u v - (d33 + d33q |r|) r + tau_r

driven by the normalised commands c = (throttle, steering) in [-1, 1] (RC PWM 1500 +- 500)
through a first-order actuator lag and an actuator map::

    T_a a_dot = c - a          (discretised exactly for a held input, as sitl.environment)  (I2)

    skid:            left/right = ArduPilot skid mix of (throttle, steering) with
                     MOT_THST_ASYM = F_fwd / F_rev (usv_companion.allocation.skid_mix);
                     F = a F_fwd (a >= 0), a F_rev (a < 0) per thruster;
                     tau_u = F_l + F_r,  tau_r = (F_l - F_r) y                          (I3a)
    steer-throttle:  tau_u = a_thr F_fwd (a_thr >= 0), a_thr F_rev (a_thr < 0);
                     tau_r = K_r a_steer                                               (I3b)
    rudder:          tau_u as steer-throttle;  tau_r = c_r sign(u) |u|^n_r a_steer      (I3c)

(I3c) is a rudder in the propeller race: its lift grows with u^2 (n_r = 2, the default, held
unless the fit is asked to free it), is nil at rest, and the moment reverses astern. A boat
whose turn rate grows only as u (ArduPilot's SITL, which turns on a fixed circle: n_r = 1) is
fitted with n_r free in [1, 2] (``fit_exponent``) or fixed (``fixed={"n_r": 1}``; the profile
field is ``rudder_speed_exponent``). The skid lag acts on the motor outputs, as the SITL's
servos do.

**No sideslip.** A hull that does not slip sideways in turns (ArduPilot's SITL; a boat on a
keel) leaves a v in the log that the centripetal excitation u r does not explain: only the
estimator's noise and bias. :func:`sideslip_r2` measures how much of v the lagged u r
explains; below ``NO_SIDESLIP_R2`` the profile gets the soft sway of
:func:`no_sideslip_fields` (S1), so the law does not read a sway dynamics into that bias.

**Scale.** (I1)-(I3) are homogeneous: multiplying every mass, damping and thrust by the same
factor leaves the velocities unchanged, so a log determines the parameters only up to one
scale. One of them must be fixed from outside the log: the mass (weigh the boat; m11 is the
mass plus the surge added mass, about 5-10 % of it) or the bollard pull (a spring balance on
the mooring line). The steady state alone gives d11 / F_fwd (u_ss = F_fwd throttle / d11).

**Fit.** Short-horizon simulation error (multiple shooting): the log is cut into segments of
``horizon_s``; each is simulated from its measured (u, v, r) with the logged commands (the
actuator state is a function of the commands alone, so it is filtered over the whole log), and
``scipy.optimize.least_squares`` minimises the simulated-minus-measured velocities, each channel
divided by its standard deviation::

    J(theta) = sum_seg sum_k sum_{c in u,v,r} ((c_sim - c_meas) / sigma_c)^2           (I4)

over theta = log(parameters) (positive by construction). The covariance at the optimum is
``s^2 (J^T J)^-1`` with ``s^2 = RSS / (n - p)`` in log space; the 95 % interval of a parameter
p is ``p exp(+-1.96 sigma_log)``. Segments of the last ``holdout`` fraction of the log are not
fitted: their short-horizon RMS error is the held-out prediction error. Linear and quadratic
damping are both fitted and compared by held-out error and by AIC = n ln(RSS/n) + 2 p.

The velocities of the log are over ground: identify in calm water (no current).

Pure: numpy and scipy only, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import allocation
from .errors import IdentifyError, MissingDependencyError
from .vessel import VesselModel

KINDS: tuple[str, ...] = ("skid", "steer-throttle", "rudder")
DAMPINGS: tuple[str, ...] = ("linear", "quadratic")
HULL = ("m11", "m22", "m33", "d11", "d22", "d33")
QUADRATIC = ("d11q", "d22q", "d33q")
ACTUATOR: dict[str, tuple[str, ...]] = {
    "skid": ("F_fwd", "F_rev", "y"),
    "steer-throttle": ("F_fwd", "F_rev", "K_r"),
    "rudder": ("F_fwd", "F_rev", "c_r", "n_r"),
}
EXPONENT = "n_r"  # rudder speed exponent of (I3c)
ALIASES = {"rudder_speed_exponent": EXPONENT}  # profile field names accepted by ``fixed``
EXPONENT_BOUNDS = (1.0, 2.0)  # n_r searched in this range (the profile schema's) (-)
EXPONENT_DEFAULT = 2.0  # n_r held here unless fitted or fixed: a rudder's lift ~ u^2 (-)
LAG = "T_a"
UNITS = {
    "m11": "kg",
    "m22": "kg",
    "m33": "kg m^2",
    "d11": "N s/m",
    "d22": "N s/m",
    "d33": "N m s",
    "d11q": "N s^2/m^2",
    "d22q": "N s^2/m^2",
    "d33q": "N m s^2",
    "F_fwd": "N",
    "F_rev": "N",
    "y": "m",
    "K_r": "N m",
    "c_r": "N m (s/m)^n_r",
    "n_r": "-",
    "T_a": "s",
}
LAG_BOUNDS_S = (1e-3, 5.0)  # actuator lag searched in this range (s)
LAG_FLOOR_DT = 0.1  # and not below this fraction of the log's sample interval (-)
QUADRATIC_GAIN = 0.05  # held-out improvement a quadratic damping law must bring (-)
SMOOTH_WINDOW = 9  # samples of the local quadratic fit of the segments' initial states (-)
SEARCH_FACTOR = 30.0  # each parameter searched within start / 30 .. start * 30 (-)
WARM_HORIZON_S = 0.5  # horizon of the first, warm-start fit (s)
Z95 = 1.959964  # two-sided 95 % normal quantile


@dataclass(frozen=True)
class Record:
    """A run on a uniform time grid: what the identification reads.

    Attributes
    ----------
    t : time, s, uniform step.
    u, v, r : body velocity over ground (m/s, m/s) and yaw rate (rad/s).
    throttle, steering : commands sent, normalised to [-1, 1] (before any mixer).
    x, y, psi : pose (m, m, rad), for plots only.
    valid : False where the log had a gap (no segment spans one).
    """

    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    r: np.ndarray
    throttle: np.ndarray
    steering: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    valid: np.ndarray

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class Model:
    """Parameters of (I1)-(I3): ``params`` maps the names of :data:`UNITS` to values."""

    kind: str
    damping: str
    params: Mapping[str, float]
    asymmetry: float | None = None  # MOT_THST_ASYM of the skid mix; None: F_fwd / F_rev

    def names(self) -> tuple[str, ...]:
        return model_names(self.kind, self.damping)


def with_dead_zone(record: Record, dead_zone_us: float) -> Record:
    """The record's commands as the autopilot reads them through its RC dead zone (RCn_DZ,
    allocation (A3): ``RC_Channel::pwm_to_angle_dz_trim``): a command within ``dead_zone_us``
    of trim is 0, and the rest is rescaled to full scale. ArduPilot Rover's default is 30 us
    on the steering and throttle channels, 6 % of half range: left out, the fit would take a
    small throttle for a weak thruster."""
    if dead_zone_us <= 0.0:
        return record

    def through(c: np.ndarray) -> np.ndarray:
        pwm = [allocation.normalised_to_pwm(v) for v in c.tolist()]
        return np.array([allocation.pwm_to_normalised(p, dead_zone=dead_zone_us) for p in pwm])

    return replace(record, throttle=through(record.throttle), steering=through(record.steering))


def model_names(kind: str, damping: str) -> tuple[str, ...]:
    """The parameter names of a model kind, in fit order."""
    if kind not in KINDS:
        raise IdentifyError(f"propulsion must be one of {', '.join(KINDS)}, got {kind!r}")
    if damping not in DAMPINGS:
        raise IdentifyError(f"damping must be one of {', '.join(DAMPINGS)}, got {damping!r}")
    q = QUADRATIC if damping == "quadratic" else ()
    return (*HULL, *q, *ACTUATOR[kind], LAG)


# --- simulation of (I1)-(I3) --------------------------------------------------------------------


def lag_filter(command: np.ndarray, dt: float, lag_s: float) -> np.ndarray:
    """(I2) on a sampled command: a_k = a_{k-1} + (1 - exp(-dt/T)) (c_k - a_{k-1}), a_-1 = 0."""
    alpha = 1.0 - math.exp(-dt / lag_s) if lag_s > 0 else 1.0
    acc = 0.0
    beta = 1.0 - alpha
    # a plain loop: a first-order recursion has no vectorised numpy form without scipy.signal;
    # on Python floats into a list, made an array once (the same float64 values)
    vals = []
    for c in command.tolist():
        acc = beta * acc + alpha * c
        vals.append(acc)
    return np.array(vals, dtype=float)


_LAG_CACHE: dict[tuple[str, bytes, float, float], np.ndarray] = {}


def _lagged(command: np.ndarray, dt: float, lag_s: float) -> np.ndarray:
    """:func:`lag_filter`, the last few results kept: a fit's finite-difference Jacobian moves
    one parameter at a time, so most of its evaluations filter the same commands with the same
    lag. Keyed by the commands' bytes (an exact match); the result is read-only.
    """
    key = (command.dtype.str, command.tobytes(), float(dt), float(lag_s))
    hit = _LAG_CACHE.get(key)
    if hit is not None and hit.shape == command.shape:
        return hit
    out = lag_filter(command, dt, lag_s)
    out.setflags(write=False)
    if len(_LAG_CACHE) > 8:
        _LAG_CACHE.clear()
    _LAG_CACHE[key] = out
    return out


def _thrust(a: np.ndarray, f_fwd: float, f_rev: float) -> np.ndarray:
    return np.where(a >= 0.0, a * f_fwd, a * f_rev)


_MIX_CACHE: dict[tuple[int, int, float], tuple[np.ndarray, np.ndarray]] = {}


def _skid_outputs(thr: np.ndarray, steer: np.ndarray, asym: float) -> tuple[np.ndarray, np.ndarray]:
    """allocation.skid_mix over a log; the last few results kept (the fit asks many times)."""
    key = (hash(thr.tobytes()), hash(steer.tobytes()), float(asym))
    hit = _MIX_CACHE.get(key)
    if hit is not None:
        return hit
    left = np.empty_like(thr)
    right = np.empty_like(thr)
    for k, (a, b) in enumerate(zip(thr.tolist(), steer.tolist(), strict=True)):
        mix = allocation.skid_mix(a, b, asym)
        left[k], right[k] = mix.left, mix.right
    if len(_MIX_CACHE) > 8:
        _MIX_CACHE.clear()
    _MIX_CACHE[key] = (left, right)
    return left, right


def actuator_forces(
    model: Model, throttle: np.ndarray, steering: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(I2)-(I3) on the whole log: (tau_u, tau_r0, steer_u2) per sample.

    The yaw moment is ``tau_r0 + steer_u2 sign(u)|u|^n_r`` (the second term only for a
    rudder; steer_u2 is c_r a_steer).
    """
    p = model.params
    lag = p[LAG]
    thr = np.clip(throttle, -1.0, 1.0)
    steer = np.clip(steering, -1.0, 1.0)
    if model.kind == "skid":
        asym = model.asymmetry or max(1.0, p["F_fwd"] / p["F_rev"])
        left, right = _skid_outputs(thr, steer, asym)
        fl = _thrust(_lagged(left, dt, lag), p["F_fwd"], p["F_rev"])
        fr = _thrust(_lagged(right, dt, lag), p["F_fwd"], p["F_rev"])
        return fl + fr, (fl - fr) * p["y"], np.zeros_like(thr)
    tau_u = _thrust(_lagged(thr, dt, lag), p["F_fwd"], p["F_rev"])
    a_steer = _lagged(steer, dt, lag)
    if model.kind == "steer-throttle":
        return tau_u, p["K_r"] * a_steer, np.zeros_like(thr)
    return tau_u, np.zeros_like(thr), p["c_r"] * a_steer


def _accel_stacked(
    rows: tuple[np.ndarray, ...],
    x: np.ndarray,
    tau_u: np.ndarray,
    tau_r0: np.ndarray,
    k_rud: np.ndarray,
    n_r: float,
) -> np.ndarray:
    """:func:`_accel` on the stacked state x = [u; v; r] (3, n_seg): the same operations on
    each element in the same order (so the same bits), in half as many numpy calls.

    ``rows`` = (coef, damp, quad, mass), columns (3, 1) of (m22, -m11, m11 - m22),
    (d11, d22, d33), (q11, q22, q33), (m11, m22, m33) from :func:`_stacked_hull`.
    """
    coef, damp, quad, mass = rows
    tau_r = tau_r0 + k_rud * rudder_speed_term(x[0], n_r)
    # m22 v r, -m11 u r, (m11 - m22) u v, each left to right as in _accel, less the damping
    num = coef * x[_FIRST] * x[_SECOND] - (damp + quad * np.abs(x)) * x
    num[0] += tau_u
    num[2] += tau_r
    return num / mass


_FIRST = np.array([1, 0, 0])  # v, u, u: first factors of the Coriolis terms of (I1)
_SECOND = np.array([2, 2, 1])  # r, r, v


def _stacked_hull(hull: tuple[float, ...]) -> tuple[np.ndarray, ...]:
    """The (3, 1) columns :func:`_accel_stacked` takes."""
    m11, m22, m33, d11, d22, d33, q11, q22, q33 = hull
    return (
        np.array([[m22], [-m11], [m11 - m22]]),
        np.array([[d11], [d22], [d33]]),
        np.array([[q11], [q22], [q33]]),
        np.array([[m11], [m22], [m33]]),
    )


def _accel(
    hull: tuple[float, ...],
    u: np.ndarray,
    v: np.ndarray,
    r: np.ndarray,
    tau_u: np.ndarray,
    tau_r0: np.ndarray,
    k_rud: np.ndarray,
    n_r: float = EXPONENT_DEFAULT,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(I1): body accelerations, vectorised over segments."""
    m11, m22, m33, d11, d22, d33, q11, q22, q33 = hull
    tau_r = tau_r0 + k_rud * rudder_speed_term(u, n_r)
    return (
        (m22 * v * r - (d11 + q11 * np.abs(u)) * u + tau_u) / m11,
        (-m11 * u * r - (d22 + q22 * np.abs(v)) * v) / m22,
        ((m11 - m22) * u * v - (d33 + q33 * np.abs(r)) * r + tau_r) / m33,
    )


def rudder_speed_term(u: np.ndarray, n_r: float) -> np.ndarray:
    """sign(u) |u|^n_r of (I3c) (u |u| exactly for n_r = 2)."""
    if n_r == 2.0:
        return u * np.abs(u)
    return np.sign(u) * np.abs(u) ** n_r


def _hull(model: Model) -> tuple[float, ...]:
    p = model.params
    return tuple(p[n] for n in HULL) + tuple(p.get(n, 0.0) for n in QUADRATIC)


_SMOOTH_CACHE: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def initial_states(record: Record) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The velocities segments start from: the log smoothed by a local quadratic fit.

    A segment that starts from a noisy sample carries that noise through its whole horizon and
    biases the fit (errors in variables). A Savitzky-Golay filter (``SMOOTH_WINDOW`` samples,
    degree 2) lowers the noise by about sqrt(window) and is exact on any quadratic in time.
    """
    # keyed by content, not id(): a record freed and another allocated may share an id
    key = hash((record.u.tobytes(), record.v.tobytes(), record.r.tobytes()))
    hit = _SMOOTH_CACHE.get(key)
    if hit is not None:
        return hit
    from scipy.signal import savgol_filter

    win = min(SMOOTH_WINDOW, len(record) - (1 - len(record) % 2))
    out = tuple(
        savgol_filter(c, win, 2, mode="interp") if win >= 5 else c.copy()
        for c in (record.u, record.v, record.r)
    )
    if len(_SMOOTH_CACHE) > 8:
        _SMOOTH_CACHE.clear()
    _SMOOTH_CACHE[key] = out  # type: ignore[assignment]
    return out  # type: ignore[return-value]


RK4_STABLE_H_LAMBDA = 2.0  # RK4 is stable for h lambda < 2.78 on a real pole; a margin (-)
MAX_SUBSTEPS = 16  # a bound on the RK4 steps per sample (-)


def stable_substeps(hull: tuple[float, ...], record: Record) -> int:
    """RK4 steps per sample that keep the fastest pole of (I1) stable.

    A boat with (almost) no yaw inertia, such as ArduPilot's SITL (yaw rate set by the rudder
    at once), fits to m33/d33 of a few hundredths of a second: at 2 steps per 0.1 s sample,
    h / T > 2.78 and RK4 diverges (NaN predictions, a stuck fit). The poles of the damping
    are -(d_ii + 2 d_iiq |nu_i|max) / m_ii (the quadratic term's slope at the log's largest
    speed).
    """
    m11, m22, m33, d11, d22, d33, q11, q22, q33 = hull
    lam = max(
        (d11 + 2.0 * q11 * float(np.max(np.abs(record.u)))) / m11,
        (d22 + 2.0 * q22 * float(np.max(np.abs(record.v)))) / m22,
        (d33 + 2.0 * q33 * float(np.max(np.abs(record.r)))) / m33,
    )
    if not math.isfinite(lam):
        return MAX_SUBSTEPS
    return int(min(MAX_SUBSTEPS, max(1, math.ceil(record.dt * lam / RK4_STABLE_H_LAMBDA))))


def simulate_segments(
    model: Model,
    record: Record,
    starts: np.ndarray,
    horizon: int,
    forces: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    substeps: int = 2,
) -> np.ndarray:
    """Simulate (I1) over ``horizon`` samples from each measured start: shape (3, n_seg, horizon).

    Entry [:, i, k] is the prediction of (u, v, r) at sample ``starts[i] + k + 1``, the commands
    held (zero-order hold) over each sample interval, RK4 with ``substeps`` steps per sample.
    """
    tau_u, tau_r0, k_rud = forces or actuator_forces(
        model, record.throttle, record.steering, record.dt
    )
    hull = _hull(model)
    n_r = float(model.params.get(EXPONENT, EXPONENT_DEFAULT))
    u0, v0, r0 = initial_states(record)
    x = np.stack([u0[starts], v0[starts], r0[starts]]).astype(float)  # (u, v, r) x segments
    out = np.empty((3, len(starts), horizon))
    substeps = max(substeps, stable_substeps(hull, record))
    h = record.dt / substeps
    hh, w = 0.5 * h, h / 6.0
    rows = _stacked_hull(hull)
    # RK4 of (I1) on the stacked state: :func:`_accel`'s arithmetic element by element
    for k in range(horizon):
        idx = starts + k
        tu, tr, kr = tau_u[idx], tau_r0[idx], k_rud[idx]
        for _ in range(substeps):
            a1 = _accel_stacked(rows, x, tu, tr, kr, n_r)
            a2 = _accel_stacked(rows, x + hh * a1, tu, tr, kr, n_r)
            a3 = _accel_stacked(rows, x + hh * a2, tu, tr, kr, n_r)
            a4 = _accel_stacked(rows, x + h * a3, tu, tr, kr, n_r)
            x = x + w * (a1 + 2 * a2 + 2 * a3 + a4)
        out[:, :, k] = x
    return out


def simulate_whole(model: Model, record: Record) -> np.ndarray:
    """(I1) from the first sample over the whole log (one shooting): shape (3, n)."""
    pred = simulate_segments(model, record, np.array([0]), len(record) - 1)[:, 0, :]
    first = np.array([[record.u[0]], [record.v[0]], [record.r[0]]])
    return np.concatenate([first, pred], axis=1)


# --- segments and residuals -------------------------------------------------------------------


def segment_starts(record: Record, horizon: int, lo: int, hi: int) -> np.ndarray:
    """Starts of non-overlapping segments of ``horizon`` samples inside [lo, hi), no gaps."""
    starts = []
    for s in range(lo, hi - horizon, horizon):
        if bool(np.all(record.valid[s : s + horizon + 1])):
            starts.append(s)
    return np.array(starts, dtype=int)


def _measured(record: Record, starts: np.ndarray, horizon: int) -> np.ndarray:
    idx = starts[:, None] + np.arange(1, horizon + 1)[None, :]
    return np.stack([record.u[idx], record.v[idx], record.r[idx]])


def channel_scales(record: Record) -> np.ndarray:
    """sigma_c of (I4): each channel's standard deviation, floored so none is zero."""
    return np.array([max(float(np.std(c)), 1e-3) for c in (record.u, record.v, record.r)])


# --- the fit --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter: value and 95 % interval (NaN bounds when not determined)."""

    name: str
    value: float
    low: float
    high: float
    fixed: bool = False
    at_bound: bool = False  # the fit stopped on the edge of its search range: no interval

    @property
    def half_width_pct(self) -> float:
        return 100.0 * 0.5 * (self.high - self.low) / self.value if self.value else math.nan


@dataclass(frozen=True)
class FitResult:
    """A fitted model with its statistics."""

    model: Model
    estimates: tuple[Estimate, ...]
    train_rms: tuple[float, float, float]  # u, v, r short-horizon RMS error on fitted segments
    holdout_rms: tuple[float, float, float]  # the same on the held-out segments
    aic: float
    n_residuals: int
    n_free: int
    horizon_s: float
    holdout: float
    cost: float
    nfev: int
    holdout_rms_scaled: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    alternatives: tuple[FitResult, ...] = field(default=())

    def holdout_score(self) -> float:
        """Held-out RMS error, each channel divided by its scale in the log, summed (-)."""
        return float(sum(self.holdout_rms_scaled))


def _rms(err: np.ndarray) -> tuple[float, float, float]:
    return tuple(float(np.sqrt(np.mean(err[c] ** 2))) for c in range(3))  # type: ignore[return-value]


def initial_params(prior: VesselModel, kind: str, damping: str) -> dict[str, float]:
    """A starting point from a prior profile (the quadratic terms start small)."""
    p: dict[str, float] = {n: float(getattr(prior, n)) for n in HULL}
    if damping == "quadratic":
        p.update(d11q=0.1 * prior.d11, d22q=0.1 * prior.d22, d33q=0.1 * prior.d33)
    if prior.propulsion == "skid" and prior.thrust_fwd_max_n > 0:
        f_fwd, f_rev = prior.thrust_fwd_max_n, prior.thrust_rev_max_n or prior.thrust_fwd_max_n
        y = prior.thruster_y_m or 0.4
    else:
        f_fwd = prior.full_scale_tau_u / (2.0 if kind == "skid" else 1.0)
        f_rev = (-prior.tau_u_min if prior.tau_u_min else prior.full_scale_tau_u) / (
            2.0 if kind == "skid" else 1.0
        )
        y = prior.full_scale_tau_r / prior.full_scale_tau_u
    if kind == "skid":
        p.update(F_fwd=f_fwd, F_rev=f_rev, y=y)
    else:
        tot_fwd = 2.0 * f_fwd if prior.propulsion == "skid" else f_fwd
        tot_rev = 2.0 * f_rev if prior.propulsion == "skid" else f_rev
        p.update(F_fwd=tot_fwd, F_rev=tot_rev)
        if kind == "steer-throttle":
            p["K_r"] = prior.full_scale_tau_r
        else:
            p["c_r"] = prior.full_scale_tau_r / max(prior.max_speed_m_s or 2.0, 0.5) ** 2
            p[EXPONENT] = EXPONENT_DEFAULT
    p[LAG] = 0.1
    return p


def equation_error_start(
    record: Record,
    prior: VesselModel,
    kind: str,
    damping: str,
    fixed: Mapping[str, float],
    asymmetry: float | None,
    fit_exponent: bool = False,
) -> dict[str, float]:
    """A starting point by linear regression of (I1) divided by the masses (equation error).

    With the velocities smoothed and differentiated (Savitzky-Golay), each row of (I1) is
    linear in the ratios (m22/m11, d11/m11, F/m11, ...) for a given lag: those are fitted by
    ``numpy.linalg.lstsq`` for a few lags, the lag with the least residual kept, and the
    ratios turned into parameters with the fixed scale (a rudder with ``fit_exponent``: each
    lag with n_r = 1, 1.5 and 2 of (I3c)). Where a ratio does not determine a
    parameter (m33 when m11 ~ m22: only y/m33 and d33/m33 are seen) the prior's ratio is used.
    """
    from scipy.signal import savgol_filter

    dt = record.dt
    win = min(SMOOTH_WINDOW, len(record) - (1 - len(record) % 2))
    u, v, r = initial_states(record)
    du, dv, dr = (
        savgol_filter(c, win, 2, deriv=1, delta=dt, mode="interp")
        for c in (record.u, record.v, record.r)
    )
    ok = record.valid
    best: tuple[float, dict[str, float]] | None = None
    if kind == "rudder" and fit_exponent and EXPONENT not in fixed:
        exponents: tuple[float, ...] = (1.0, 1.5, 2.0)  # a free n_r: the best of three
    else:
        exponents = (float(fixed.get(EXPONENT, EXPONENT_DEFAULT)),)
    for lag, n_r in (
        (lag, n) for lag in (0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.8, 1.2) for n in exponents
    ):
        # regressors of the actuators: forward and astern parts, moment parts
        if kind == "skid":
            asym = asymmetry or (
                prior.thrust_fwd_max_n / prior.thrust_rev_max_n
                if prior.propulsion == "skid" and prior.thrust_rev_max_n > 0
                else 2.0
            )
            left, right = _skid_outputs(
                np.clip(record.throttle, -1, 1), np.clip(record.steering, -1, 1), asym
            )
            al, ar = lag_filter(left, dt, lag), lag_filter(right, dt, lag)
            xp = np.clip(al, 0, None) + np.clip(ar, 0, None)
            xn = np.clip(al, None, 0) + np.clip(ar, None, 0)
            mp = np.clip(al, 0, None) - np.clip(ar, 0, None)
            mn = np.clip(al, None, 0) - np.clip(ar, None, 0)
            yaw_act = [mp, mn]
        else:
            at = lag_filter(np.clip(record.throttle, -1, 1), dt, lag)
            a_s = lag_filter(np.clip(record.steering, -1, 1), dt, lag)
            xp, xn = np.clip(at, 0, None), np.clip(at, None, 0)
            yaw_act = [a_s] if kind == "steer-throttle" else [a_s * rudder_speed_term(u, n_r)]
        quad = damping == "quadratic"
        cols_u = [v * r, -u, xp, xn] + ([-u * np.abs(u)] if quad else [])
        cols_v = [-u * r, -v] + ([-v * np.abs(v)] if quad else [])
        cols_r = [u * v, -r, *yaw_act] + ([-r * np.abs(r)] if quad else [])
        sols = []
        rss = 0.0
        for cols, y in ((cols_u, du), (cols_v, dv), (cols_r, dr)):
            a = np.column_stack(cols)[ok]
            coef, *_ = np.linalg.lstsq(a, y[ok], rcond=None)
            res = y[ok] - a @ coef
            rss += float(res @ res) / max(float(np.var(y[ok])), 1e-12)
            sols.append(coef)
        if best is None or rss < best[0]:
            cu, cv, cr = sols
            m11 = 1.0
            m22 = cu[0] if cu[0] > 1.05 else prior.m22 / prior.m11
            if 1.0 / max(cv[0], 1e-9) > 0.5 and abs(1.0 / max(cv[0], 1e-9) - m22) < 0.5 * m22:
                m22 = 0.5 * (m22 + 1.0 / cv[0])  # both rows see m22/m11: average them
            e1 = cr[0]
            m33 = (m11 - m22) / e1 if e1 < 0 else prior.m33 / prior.m11
            if not 0.05 * prior.m33 / prior.m11 < m33 < 20 * prior.m33 / prior.m11:
                m33 = prior.m33 / prior.m11
            p = {
                "m11": m11,
                "m22": m22,
                "m33": m33,
                "d11": max(cu[1], 1e-3),
                "d22": max(cv[1] * m22, 1e-3),
                "d33": max(cr[1] * m33, 1e-3),
                "F_fwd": max(cu[2], 1e-3),
                "F_rev": max(cu[3], 1e-3),
                LAG: lag,
            }
            if quad:
                p.update(
                    d11q=max(cu[4], 1e-4 * p["d11"]),
                    d22q=max(cv[2] * m22, 1e-4 * p["d22"]),
                    d33q=max(cr[-1] * m33, 1e-4 * p["d33"]),
                )
            # a yaw actuator coefficient the regression gets <= 0 (not physical: the yaw rows of
            # a boat without yaw inertia are impulses at each steering step) is started from
            # the prior's, relative to m33 (else the search box around 1e-6 holds it at 0)
            prior_yaw = _prior_yaw_gain(prior, kind) * m33 / (prior.m33 / prior.m11)
            if kind == "skid":
                # tau_r = y (F_fwd mp + F_rev mn): each coefficient is y F / m33; a lever arm
                # in metres falls back to the prior's as it is
                p["y"] = cr[2] * m33 / p["F_fwd"] if cr[2] > 0 else _prior_yaw_gain(prior, kind)
            elif kind == "steer-throttle":
                p["K_r"] = cr[2] * m33 if cr[2] > 0 else prior_yaw
            else:
                p["c_r"] = cr[2] * m33 if cr[2] > 0 else prior_yaw
                p[EXPONENT] = n_r
            best = (rss, p)
    assert best is not None
    p = best[1]
    # the scale: the first fixed parameter that scales
    unscaled = ("y", LAG, EXPONENT)  # a lever arm, a time, an exponent: not mass-like
    for name, value in fixed.items():
        if name in p and name not in unscaled and p[name] > 0:
            k = value / p[name]
            for n in p:
                if n not in unscaled:
                    p[n] *= k
            break
    # a row of (I1) determines its terms only relative to its inertia (or its damping): when
    # that one is fixed from outside, the row's other terms follow it, so the start keeps the
    # regression's time constant and actuator gain (a fixed m33 beside the regression's own
    # m33 would otherwise divide the rudder's effect by their ratio: ArduPilot's SITL, where
    # the yaw rate has no inertia and m33 is fixed, started c_r 100 times too small)
    rows = (
        (("m33", "d33"), ("m33", "d33", "d33q", "c_r", "K_r", "y")),
        (("m22", "d22"), ("m22", "d22", "d22q")),
    )
    for anchors, members in rows:
        anchor = next((a for a in anchors if a in fixed and p.get(a, 0.0) > 0.0), None)
        if anchor is None:
            continue
        k = fixed[anchor] / p[anchor]
        for n in members:
            if n in p and n not in fixed:
                p[n] *= k
    p.update(fixed)
    return p


def _prior_yaw_gain(prior: VesselModel, kind: str) -> float:
    """The prior's yaw actuator coefficient of ``kind`` per kg of m11 (for skid the lever
    arm y, in m, as it is)."""
    if kind == "rudder" and prior.propulsion == "rudder" and prior.rudder_moment_coeff > 0:
        return prior.rudder_moment_coeff / prior.m11
    start = initial_params(prior, kind, "linear")
    name = {"skid": "y", "steer-throttle": "K_r", "rudder": "c_r"}[kind]
    return start[name] / (1.0 if name == "y" else prior.m11)


def fit(
    record: Record,
    prior: VesselModel,
    kind: str,
    damping: str = "linear",
    fixed: Mapping[str, float] | None = None,
    horizon_s: float = 3.0,
    holdout: float = 0.3,
    asymmetry: float | None = None,
    start: Mapping[str, float] | None = None,
    *,
    linear: FitResult | None = None,
    both_starts: bool = True,
    fit_exponent: bool = False,
) -> FitResult:
    """Fit (I1)-(I3) to ``record`` by (I4); see the module docstring.

    Parameters
    ----------
    record : the log on a uniform grid.
    prior : profile that gives the starting point.
    kind : ``skid``, ``steer-throttle`` or ``rudder``.
    damping : ``linear`` or ``quadratic``.
    fixed : parameters held at a given value; at least one of the scale (m11, F_fwd, ...).
    horizon_s : segment length of the multiple shooting (s).
    holdout : fraction of the log, at its end, kept out of the fit.
    asymmetry : MOT_THST_ASYM of a skid boat's mixer; None: F_fwd / F_rev of the model.
    start : starting values overriding those derived from ``prior``.
    linear : for quadratic damping without ``start``, the linear fit of the same log (fitted
        here when None): quadratic damping is fitted from two starts, the regression's and the
        linear fit's damping split between the two terms (:func:`quadratic_start`), and the
        one that predicts the held-out part better is kept (the lower cost without one). The
        regression alone confuses u with u|u| when the log is mostly ahead (collinear
        columns), and the search box around a poor start can hold the fit there (ArduPilot's
        SITL motorboat); the split alone lands elsewhere on other logs (tests/test_identify.py,
        the quadratic rudder boat).
    both_starts : False: the regression's start only (how the two starts are fitted).
    fit_exponent : rudder only: fit the speed exponent n_r of (I3c) in [1, 2] (default: held
        at 2, or at ``fixed["n_r"]``; ``fixed`` also takes it as ``rudder_speed_exponent``).

    Raises
    ------
    IdentifyError
        When nothing fixes the scale, the log is too short, or the fit is not physical.
    MissingDependencyError
        When scipy is not installed (``pip install usv-companion[identify]``).
    """
    try:
        from scipy.optimize import least_squares
    except ImportError:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            "identify needs scipy: pip install 'usv-companion[identify]'"
        ) from None
    names = model_names(kind, damping)
    fixed = {ALIASES.get(k, k): v for k, v in (fixed or {}).items()}
    if kind == "rudder" and not fit_exponent:
        fixed.setdefault(EXPONENT, EXPONENT_DEFAULT)
    unknown = sorted(set(fixed) - set(names))
    if unknown:
        raise IdentifyError(
            f"cannot fix {unknown[0]!r}: the {kind} model's parameters are {', '.join(names)}"
        )
    scale_names = {"m11", "m22", "m33", "d11", "d22", "d33", "F_fwd", "F_rev", "K_r", "c_r"}
    if not scale_names & set(fixed):
        raise IdentifyError(
            "a log fixes the model only up to one scale: give the mass (--fix m11=KG, the "
            "mass plus ~5-10 % surge added mass) or the bollard pull (--fix F_fwd=N)"
        )
    if start is None and damping == "quadratic" and both_starts:
        args = (record, prior, kind, damping, fixed, horizon_s, holdout, asymmetry)
        fe = {"fit_exponent": fit_exponent}
        if linear is None:
            lin_names = set(model_names(kind, "linear"))
            lin_fixed = {k: v for k, v in fixed.items() if k in lin_names}
            linear = fit(
                record, prior, kind, "linear", lin_fixed, horizon_s, holdout, asymmetry, **fe
            )
        from_regression = fit(*args, both_starts=False, **fe)
        from_linear = fit(*args, quadratic_start(linear.model, record), **fe)
        return min(from_regression, from_linear, key=_selection_key)
    free0 = [n for n in names if n not in fixed]
    if start is None:
        try:
            p0 = equation_error_start(
                record, prior, kind, damping, fixed, asymmetry, fit_exponent and EXPONENT in free0
            )
        except (np.linalg.LinAlgError, ValueError, ZeroDivisionError):
            p0 = initial_params(prior, kind, damping)
    else:
        p0 = initial_params(prior, kind, damping)
        p0.update(start)
    p0.update(fixed)
    free = [n for n in names if n not in fixed]
    horizon = max(2, round(horizon_s / record.dt))
    n = len(record)
    split = round(n * (1.0 - holdout))
    train = segment_starts(record, horizon, 0, split)
    test = segment_starts(record, horizon, split, n)
    if len(train) < 4:
        raise IdentifyError(
            f"log too short: {len(train)} segments of {horizon_s} s to fit (need >= 4)"
        )
    meas_train = _measured(record, train, horizon)
    scales = channel_scales(record)

    def model_of(theta: np.ndarray) -> Model:
        params = dict(p0)
        params.update({nm: float(math.exp(th)) for nm, th in zip(free, theta, strict=True)})
        return Model(kind, damping, params, asymmetry)

    def residuals(theta: np.ndarray) -> np.ndarray:
        mdl = model_of(theta)
        with np.errstate(all="ignore"):
            pred = simulate_segments(mdl, record, train, horizon)
        res = (pred - meas_train) / scales[:, None, None]
        res = np.nan_to_num(res, nan=1e3, posinf=1e3, neginf=-1e3)
        return np.clip(res, -1e3, 1e3).ravel()

    theta0 = np.array([math.log(p0[nm]) for nm in free])
    # a box of SEARCH_FACTOR either side of the start keeps the trust region off overflow
    lo = theta0 - math.log(SEARCH_FACTOR)
    hi = theta0 + math.log(SEARCH_FACTOR)
    if LAG in free:
        j = free.index(LAG)
        # below a tenth of the sample interval a lag is invisible in the log (1 - exp(-10) of
        # each command step arrives within the sample): a lower bound there, not at 1 ms,
        # lets the fit of a lag-free actuator stop on the bound instead of wandering a flat
        # valley to max_nfev (ArduPilot's steering: 1400 evaluations, 6 min, before)
        lo[j] = max(lo[j], math.log(max(LAG_BOUNDS_S[0], LAG_FLOOR_DT * record.dt)))
        hi[j] = min(hi[j], math.log(LAG_BOUNDS_S[1]))
        theta0[j] = min(max(theta0[j], lo[j] + 1e-6), hi[j] - 1e-6)
    if EXPONENT in free:  # the schema's range, not a box about the start
        j = free.index(EXPONENT)
        lo[j], hi[j] = (math.log(b) for b in EXPONENT_BOUNDS)
        theta0[j] = min(max(theta0[j], lo[j] + 1e-6), hi[j] - 1e-6)
    if horizon_s > 2.0 * WARM_HORIZON_S:
        # a short horizon first: its cost is nearly quadratic in theta far from the optimum
        # (errors have no time to grow), so the long horizon starts in its basin
        warm = fit(
            record, prior, kind, damping, fixed, WARM_HORIZON_S, holdout, asymmetry, p0,
            fit_exponent=fit_exponent,
        )  # fmt: skip
        theta0 = np.array([math.log(warm.model.params[nm]) for nm in free])
        theta0 = np.clip(theta0, lo + 1e-9, hi - 1e-9)
    sol = least_squares(
        residuals,
        theta0,
        bounds=(lo, hi),
        x_scale=1.0,
        method="trf",
        max_nfev=200 * (len(free) + 1),
    )
    model = model_of(sol.x)
    res = sol.fun
    n_res, n_free = res.size, len(free)
    rss = float(res @ res)
    s2 = rss / max(1, n_res - n_free)
    jac = sol.jac
    # a parameter the log does not move (a zero Jacobian column: a lag far below the sample
    # interval, a term pinned at the box) has no interval; the others are inverted without it
    norms = np.linalg.norm(jac, axis=0)
    seen = norms > 1e-9 * max(float(np.max(norms)), 1e-300)
    sig = np.full(n_free, np.nan)
    try:
        js = jac[:, seen]
        cov = s2 * np.linalg.inv(js.T @ js)
        sig[seen] = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        pass
    estimates = []
    for nm in names:
        val = model.params[nm]
        if nm in fixed:
            estimates.append(Estimate(nm, val, val, val, fixed=True))
            continue
        j = free.index(nm)
        if sol.active_mask[j] != 0:  # on a bound (a lag below the floor): not determined
            estimates.append(Estimate(nm, val, math.nan, math.nan, at_bound=True))
            continue
        w = min(Z95 * float(sig[j]), 700.0)  # NaN stays NaN; inf stays finite
        estimates.append(Estimate(nm, val, val * math.exp(-w), val * math.exp(w)))
    with np.errstate(all="ignore"):
        pred_train = simulate_segments(model, record, train, horizon)
        train_rms = _rms(pred_train - meas_train)
        if len(test):
            pred_test = simulate_segments(model, record, test, horizon)
            holdout_rms = _rms(pred_test - _measured(record, test, horizon))
        else:
            holdout_rms = (math.nan, math.nan, math.nan)
    aic = n_res * math.log(max(rss, 1e-300) / n_res) + 2.0 * n_free
    return FitResult(
        model=model,
        estimates=tuple(estimates),
        train_rms=train_rms,
        holdout_rms=holdout_rms,
        aic=aic,
        n_residuals=n_res,
        n_free=n_free,
        horizon_s=horizon * record.dt,
        holdout=holdout,
        cost=float(sol.cost),
        nfev=int(sol.nfev),
        holdout_rms_scaled=tuple(float(e / s) for e, s in zip(holdout_rms, scales, strict=True)),  # type: ignore[arg-type]
    )


def identify(
    record: Record,
    prior: VesselModel,
    kind: str,
    dampings: Sequence[str] = DAMPINGS,
    **kwargs: Any,
) -> FitResult:
    """Fit each damping law in ``dampings`` and keep the simplest that predicts as well.

    A later (richer) law replaces the kept one only when it lowers the held-out error by more
    than ``QUADRATIC_GAIN`` (5 %) and lowers the AIC too; with no held-out part, AIC alone. The
    others are kept in ``alternatives`` for the report.
    """
    fits: list[FitResult] = []
    for d in dampings:
        done = [f for f in fits if f.model.damping == "linear"]
        extra = {"linear": done[0]} if d == "quadratic" and done else {}
        fits.append(fit(record, prior, kind, d, **kwargs, **extra))
    best = fits[0]
    for f in fits[1:]:  # in order of complexity: a richer law must earn its parameters
        s_new, s_best = f.holdout_score(), best.holdout_score()
        if math.isfinite(s_new) and math.isfinite(s_best):
            better = s_new < (1.0 - QUADRATIC_GAIN) * s_best and f.aic < best.aic
        else:
            better = f.aic < best.aic
        if better:
            best = f
    return replace(best, alternatives=tuple(f for f in fits if f is not best))


def _selection_key(f: FitResult) -> tuple[float, float]:
    """Order of two fits of one model: held-out score, then cost (NaN scores last)."""
    score = f.holdout_score()
    return (score if math.isfinite(score) else math.inf, f.cost)


def quadratic_start(linear: Model, record: Record) -> dict[str, float]:
    """A start for quadratic damping from a linear fit: each linear coefficient d split in
    half, d/2 + (d/2 / |nu|_ref) |nu|, so the damping at the log's typical speed (as in
    :func:`linearised_damping`) is unchanged."""
    p = dict(linear.params)
    ahead = record.u[record.u > 0.1]
    refs = {
        "1": float(np.mean(ahead)) if len(ahead) else float(np.sqrt(np.mean(record.u**2))),
        "2": float(np.sqrt(np.mean(record.v**2))),
        "3": float(np.sqrt(np.mean(record.r**2))),
    }
    for i, ref in refs.items():
        d = p[f"d{i}{i}"]
        p[f"d{i}{i}"] = 0.5 * d
        p[f"d{i}{i}q"] = 0.5 * d / max(ref, 1e-3)
    return p


# --- the result as a vessel profile -------------------------------------------------------------


def linearised_damping(model: Model, record: Record) -> tuple[float, float, float]:
    """Linear damping equivalent to (I1) at the log's typical speeds.

    ``d_ii + d_iiq |nu_i|`` at the RMS of that velocity component over the log (for u, the
    mean speed when moving ahead), the slope of the secant through zero: the law's model (2) is
    linear.
    """
    p = model.params
    if model.damping == "linear":
        return p["d11"], p["d22"], p["d33"]
    ahead = record.u[record.u > 0.1]
    u_ref = float(np.mean(ahead)) if len(ahead) else float(np.sqrt(np.mean(record.u**2)))
    v_ref = float(np.sqrt(np.mean(record.v**2)))
    r_ref = float(np.sqrt(np.mean(record.r**2)))
    return (
        p["d11"] + p["d11q"] * u_ref,
        p["d22"] + p["d22q"] * v_ref,
        p["d33"] + p["d33q"] * r_ref,
    )


def profile_fields(
    model: Model,
    record: Record,
    prior: VesselModel,
    name: str,
    *,
    sway: str = "auto",
    integral_from: VesselModel | None = None,
) -> dict[str, Any]:
    """The vessel-profile fields (:class:`usv_companion.vessel.VesselModel`) of a fitted model.

    ``skid`` and ``steer-throttle`` give those propulsion kinds; ``rudder`` adds
    :func:`rudder_profile_fields` (``propulsion: rudder``).

    sway : ``fitted`` (the fit's m22, d22), ``soft`` (:func:`no_sideslip_fields`, (S1)) or
        ``auto``: soft when :func:`sideslip_r2` of the log is below ``NO_SIDESLIP_R2``.
    integral_from : a profile whose integral action (:func:`integral_fields`) the written
        profile carries; None: none (the paper's law until ``tune`` sets it).
    """
    if sway not in SWAYS:
        raise IdentifyError(f"sway must be one of {', '.join(SWAYS)}, got {sway!r}")
    p = model.params
    d11, d22, d33 = linearised_damping(model, record)
    out: dict[str, Any] = {
        "name": name,
        "m11": p["m11"],
        "m22": p["m22"],
        "m33": p["m33"],
        "d11": d11,
        "d22": d22,
        "d33": d33,
        "length_m": prior.length_m,
    }
    if model.kind == "skid":
        out.update(
            propulsion="skid",
            thruster_y_m=p["y"],
            thrust_fwd_max_n=p["F_fwd"],
            thrust_rev_max_n=p["F_rev"],
            full_scale_tau_u=2.0 * p["F_fwd"],
            full_scale_tau_r=2.0 * p["F_fwd"] * p["y"],
            tau_u_max=2.0 * p["F_fwd"],
            tau_u_min=-2.0 * p["F_rev"],
            tau_r_max=(p["F_fwd"] + p["F_rev"]) * p["y"],
        )
    elif model.kind == "steer-throttle":
        out.update(
            propulsion="steer-throttle",
            full_scale_tau_u=p["F_fwd"],
            tau_u_max=p["F_fwd"],
            tau_u_min=-p["F_rev"],
            full_scale_tau_r=p["K_r"],
            tau_r_max=p["K_r"],
        )
    else:
        out.update(rudder_profile_fields(model))
    if sway == "soft" or (sway == "auto" and sideslip_r2(record) < NO_SIDESLIP_R2):
        out = no_sideslip_fields(out, record)
    if integral_from is not None:
        out.update(integral_fields(integral_from))
    return out


def rudder_profile_fields(model: Model) -> dict[str, Any]:
    """The keys of the ``propulsion: rudder`` profile schema (issue 12), for a rudder fit.

    ``rudder_moment_coeff`` is N m per (m/s)^n at full steering (tau_r = coeff sign(u)|u|^n
    steer, n = ``rudder_speed_exponent``, the fitted or held n_r),
    ``thrust_fwd_max_n`` / ``thrust_rev_max_n`` the thrust at full throttle ahead / astern and
    ``actuator_lag_s`` the first-order lag (I2): the schema of :mod:`usv_companion.vessel`.
    """
    p = model.params
    return {
        "propulsion": "rudder",
        "rudder_moment_coeff": p["c_r"],
        "rudder_speed_exponent": p.get(EXPONENT, EXPONENT_DEFAULT),
        "thrust_fwd_max_n": p["F_fwd"],
        "thrust_rev_max_n": p["F_rev"],
        "full_scale_tau_u": p["F_fwd"],
        "tau_u_max": p["F_fwd"],
        "tau_u_min": -p["F_rev"],
        "actuator_lag_s": p[LAG],
    }


NO_SIDESLIP_R2 = 0.5  # below this share of v explained by the lagged u r: no sideslip (-)
SIDESLIP_LAGS_S = (0.0, 0.3, 1.0, 2.0, 4.0, 8.0)  # sway time constants tried (s)
SOFT_SWAY_MASS = 10.0  # m22 / m11 of the soft sway (S1) (-)
SOFT_SWAY_RATE = 0.1  # d22 / m22 of the soft sway (S1) (1/s)
MUNK_SHARE = 0.01  # the yaw row is scaled until the Munk moment is this share of d33 r (-)
INTEGRAL_FIELDS = ("ki_u", "ki_r", "ilos_kappa", "ilos_gate_m")
SWAYS = ("auto", "fitted", "soft")


def sideslip_r2(record: Record) -> float:
    """The share of the log's sway velocity that the centripetal excitation explains (-).

    A hull that slips sideways in turns obeys the sway row of (I1): v is u r through a first
    order lag of time constant m22 / d22, ``v ~ -(m11/d22) lag(u r)``. The best R^2 of a least
    squares fit of v on ``lag(u r)`` (and a constant: an estimator's bias) over the lags
    ``SIDESLIP_LAGS_S``. Measured: 0.98-1.00 on the Otter and the quadratic rudder boat of the
    tests, 0.17-0.24 on the three logs flown on ArduPilot's SITL, which has no sideslip (its
    reported v, -0.04..-0.1 m/s, is the EKF's velocity and heading disagreeing).
    """
    ok = record.valid
    ur = record.u * record.r
    v = record.v[ok]
    var = float(np.var(v))
    if var <= 1e-12:
        return 0.0
    best = 0.0
    for lag in SIDESLIP_LAGS_S:
        x = lag_filter(ur, record.dt, lag) if lag > 0 else ur
        a = np.column_stack([x[ok], np.ones(int(ok.sum()))])
        coef, *_ = np.linalg.lstsq(a, v, rcond=None)
        res = v - a @ coef
        best = max(best, 1.0 - float(np.var(res)) / var)
    return best


def no_sideslip_fields(fields: Mapping[str, Any], record: Record) -> dict[str, Any]:
    """The profile ``fields`` with the soft sway of a hull that does not slip sideways (S1).

    ::

        m22 = SOFT_SWAY_MASS m11,   d22 = SOFT_SWAY_RATE m22                             (S1)
        yaw row (m33, d33, the rudder coefficient or lever arm, the yaw limits) times K,
        K = max(1, (m22 - m11) v_rms u_rms / (MUNK_SHARE d33 r_rms))

    The law of eq. (9)-(10) predicts the drift angle from the model's sway row: a stiff sway
    (what the fit holds for such a log) turns the estimator's bias of v into a predicted
    beta_dot, hence a course bias and a steady cross-track offset; with (S1) the predicted
    v_dot of that v stays below 1e-3 rad/s of beta_dot and the skid term -(m11/m22) u r is
    small (the velocity follows the heading). The Munk moment (m11 - m22) u v of that v is
    then made negligible by scaling the yaw row, whose scale the log does not fix when v does
    not move (only its ratios reach the law: the allocation divides tau_r by the same
    coefficient). The same model as the hand-made ``ardupilot-motorboat`` profile
    (usv_companion/vessel.py), derived here from the log.
    """
    out = dict(fields)
    m11 = float(out["m11"])
    m22 = SOFT_SWAY_MASS * m11
    out["m22"], out["d22"] = m22, SOFT_SWAY_RATE * m22
    ok = record.valid
    rms = [float(np.sqrt(np.mean(c[ok] ** 2))) for c in (record.u, record.v, record.r)]
    need = (m22 - m11) * rms[1] * rms[0] / (MUNK_SHARE * max(rms[2], 1e-6))
    k = max(1.0, need / float(out["d33"]))
    for name in ("m33", "d33", "rudder_moment_coeff", "thruster_y_m"):
        if name in out:
            out[name] = float(out[name]) * k
    for name in ("full_scale_tau_r", "tau_r_max"):
        if name in out and out.get("propulsion") == "skid":
            out[name] = float(out[name]) * k
    return out


def integral_fields(source: VesselModel) -> dict[str, float]:
    """The integral action of ``source`` (ki_u, ki_r, ilos_kappa, ilos_gate_m), {} if it has
    none: not identified (a log of open-loop manoeuvres says nothing of them), carried from a
    profile whose law is known to work (the prior) until ``tune`` sets them."""
    if not (source.integral or source.ilos_kappa > 0.0):
        return {}
    return {k: float(getattr(source, k)) for k in INTEGRAL_FIELDS}


def vessel_of(fields: Mapping[str, Any]) -> VesselModel:
    """A :class:`VesselModel` from :func:`profile_fields` (skid and steer-throttle only)."""
    known = {k: v for k, v in fields.items() if k in VesselModel.__dataclass_fields__}
    return VesselModel(**known)
