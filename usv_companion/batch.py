"""Batch closed loop: many boats integrated at once, vectorised over runs (numpy arrays).

The equations are not copied: the law is :func:`usv_companion.controller.control_law` evaluated
with :class:`usv_companion.ops.ArrayOps`, the hull is :class:`usv_companion.dynamics.Plant` (whose
derivatives and RK4 step take tuples of arrays), and the path is evaluated on arrays of s. So a
batch of N boats computes, element by element, what :func:`usv_companion.simulate.simulate`
computes for each boat alone (``tests/test_batch.py`` checks agreement to 1e-9).

The two control modes of :mod:`usv_companion.simulate` are kept:

* ``zoh``: the law once per ``control_dt``, its output held over the RK4 steps of the plant
  (``plant_dt``); s and the guidance states z advance by s_dot dt and z_dot dt.
* ``continuous``: the law inside every RK4 stage, with s and z states of the integrator.

Options beyond the single-boat path, for the evaluation (``benchmarks/compare.py``):

* ``disturbance``: body-frame forces (X, Y, N) of (t, state), as ``Plant.disturbance`` (wind,
  waves: :mod:`sitl.environment`).
* ``sensor``: what the controller sees instead of the truth, (t, x, y, psi, u, v, r) ->
  the same tuple (noise). Metrics are always computed from the true state.
* ``observer``: a :class:`usv_companion.current_observer.CurrentObserver` whose estimate is
  handed to the law (``Reference.current`` of the law); its state is integrated like s.
* ``governor``: a :class:`usv_companion.speed_governor.SpeedGovernor` that scales u_d down
  while the yaw moment saturates (zoh mode only).

A batch of one boat given as floats (:meth:`InitialStates.single`) runs on Python floats with
:class:`usv_companion.ops.ScalarOps`: the same code, without numpy's per-call overhead.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .backstepping import BacksteppingGains
from .controller import (
    LawOutput,
    LawSetup,
    Reference,
    VesselState,
    control_law,
    initial_law_state,
)
from .current_observer import CurrentObserver
from .dynamics import Disturbance, Plant, rk4_step
from .frenet import serret_frenet_errors
from .guidance import LookAhead, with_integral
from .mission.model import SpeedProfile
from .ops import ArrayOps, Ops, ScalarOps
from .paths import Path
from .records import new_record
from .speed_governor import SpeedGovernor
from .vessel import VesselModel

Sensor = Callable[[float, tuple[Any, ...]], tuple[Any, ...]]
ControlMode = Literal["zoh", "continuous"]

SETTLE_Y_E_M = 0.1  # |y_e| bound of the settle time (m)

BASE_LOGGED: tuple[str, ...] = (
    "x",
    "y",
    "psi",
    "u",
    "v",
    "r",
    "s",
    "x_e",
    "y_e",
    "phi_e",
    "theta2",
    "tau_u",
    "tau_r",
    "tau_u_cmd",
    "tau_r_cmd",
    "s_dot",
    "u_d",
)
"""Columns logged by default; u, v are over ground, x_e, y_e, phi_e true errors."""

LOGGED: tuple[str, ...] = (*BASE_LOGGED, "phi_los", "theta1", "theta3", "beta")
"""Every column :attr:`BatchResult.columns` can hold (``BatchConfig.log_columns``)."""


@dataclass(frozen=True)
class BatchConfig:
    """How to run a batch (times in s, current in m/s NED)."""

    duration: float = 60.0
    control_dt: float = 0.02
    plant_dt: float = 0.01
    mode: ControlMode = "zoh"
    current_ned: tuple[float, float] = (0.0, 0.0)
    saturation_aware: bool = False  # see controller.control_law
    log_every: int = 1  # keep one control step in log_every (0: no log, throughput runs)
    log_columns: tuple[str, ...] = BASE_LOGGED  # which of LOGGED to keep (memory, Monte Carlo)
    end: str = "stop"  # a mission's end action: "loop" never marks a boat done
    stop_when_done: bool = False  # one boat: stop at the end of an open path or on non-finite


@dataclass(frozen=True)
class InitialStates:
    """Start states of the boats: pose, velocity over ground, and s(0) (None: projection)."""

    x: Any
    y: Any
    psi: Any
    u: Any
    v: Any
    r: Any
    s0: Any = None

    @classmethod
    def from_states(cls, states: Sequence[VesselState], s0: Any = None) -> InitialStates:
        """A batch from a list of states (s0 a float, an array, or None)."""
        cols = np.asarray([st.as_tuple() for st in states], dtype=float).T
        if s0 is not None:
            s0 = np.broadcast_to(np.asarray(s0, dtype=float), (len(states),)).copy()
        return cls(*cols, s0=s0)

    @classmethod
    def single(cls, state: VesselState, s0: float | None = None) -> InitialStates:
        """One boat on floats (ScalarOps)."""
        return cls(*(float(v) for v in state.as_tuple()), s0=None if s0 is None else float(s0))

    @property
    def scalar(self) -> bool:
        return not isinstance(self.x, np.ndarray)

    @property
    def n(self) -> int:
        return 1 if self.scalar else len(self.x)


@dataclass
class BatchResult:
    """Logged batch: ``t`` (n_log,), ``columns[name]`` (n_log, n_boats), per-boat totals."""

    t: np.ndarray
    columns: dict[str, np.ndarray]
    guidance_state: np.ndarray  # (n_log, n_boats, n_states)
    observer_state: np.ndarray  # (n_log, n_boats, 4): u_hat, v_hat, V_n_hat, V_e_hat; or 0 wide
    saturated_s: np.ndarray  # time with either command clipped (s), (n_boats,)
    done_t: np.ndarray  # time the end of an open path was reached (inf: never), (n_boats,)
    config: BatchConfig
    guidance: str
    steps: int  # control steps run
    n: int  # boats
    wall_s: float  # wall-clock time of the loop (s)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]

    @property
    def boat_steps_per_s(self) -> float:
        """Closed-loop boat-steps (one control step of one boat) per wall-clock second."""
        return self.steps * self.n / self.wall_s if self.wall_s > 0 else math.inf

    def metrics(self, settle_m: float = SETTLE_Y_E_M) -> dict[str, np.ndarray]:
        """Per-boat figures of merit (arrays of n_boats; NaN where undefined), up to done_t.

        settle_s       first time after which |y_e| < settle_m to the end (NaN: never)
        rms_after_m    RMS of y_e from settle_s on (NaN: never settled)
        overshoot_m    started off the path (|y_e(0)| >= settle_m): the largest excursion to
                       the other side, max(0, max(-sign(y_e(0)) y_e)); started on it: max |y_e|
        iae_m_s        integral of |y_e| dt
        effort_u_n2s   integral of tau_u^2 dt (applied force)
        effort_r_n2m2s integral of tau_r^2 dt (applied moment)
        tv_r_nm        total variation of tau_r, sum |tau_r[k+1] - tau_r[k]|
        saturated_s    time with tau_u or tau_r clipped
        x_e_rms_m      RMS of the along-track error x_e
        steady_rms_m   RMS of y_e over the last quarter of the run
        """
        t = self.t
        dt = self.config.control_dt * max(1, self.config.log_every)
        y_e = self.columns["y_e"]
        x_e = self.columns["x_e"]
        active = t[:, None] <= self.done_t[None, :]
        n_act = np.maximum(np.sum(active, axis=0), 1)
        ay = np.where(active, np.abs(y_e), 0.0)
        outside = (ay >= settle_m) & active
        rows = np.arange(len(t))[:, None]
        last_out = np.max(np.where(outside, rows, -1), axis=0)
        last_row = np.max(np.where(active, rows, 0), axis=0)
        never = last_out >= last_row
        settle_idx = np.minimum(last_out + 1, len(t) - 1)
        settle = np.where(never, np.nan, t[settle_idx])
        after = active & (rows >= settle_idx[None, :]) & ~never[None, :]
        n_after = np.sum(after, axis=0)
        rms_after = np.sqrt(
            np.sum(np.where(after, y_e * y_e, 0.0), axis=0) / np.maximum(n_after, 1)
        )
        rms_after = np.where(never, np.nan, rms_after)
        y0 = y_e[0]
        sign0 = np.sign(y0)
        past = np.max(np.where(active, -sign0[None, :] * y_e, -np.inf), axis=0)
        overshoot = np.where(np.abs(y0) >= settle_m, np.maximum(past, 0.0), np.max(ay, axis=0))
        tau_u = np.where(active, self.columns["tau_u"], 0.0)
        tau_r = self.columns["tau_r"]
        d_tau_r = np.where(active[1:], np.abs(np.diff(tau_r, axis=0)), 0.0)
        tail = active & (rows >= (0.75 * last_row)[None, :])
        return {
            "settle_s": settle,
            "rms_after_m": rms_after,
            "overshoot_m": overshoot,
            "iae_m_s": np.sum(ay, axis=0) * dt,
            "effort_u_n2s": np.sum(tau_u * tau_u, axis=0) * dt,
            "effort_r_n2m2s": np.sum(np.where(active, tau_r * tau_r, 0.0), axis=0) * dt,
            "tv_r_nm": np.sum(d_tau_r, axis=0),
            "saturated_s": self.saturated_s.copy(),
            "x_e_rms_m": np.sqrt(np.sum(np.where(active, x_e * x_e, 0.0), axis=0) / n_act),
            "steady_rms_m": np.sqrt(
                np.sum(np.where(tail, y_e * y_e, 0.0), axis=0) / np.maximum(np.sum(tail, 0), 1)
            ),
        }


def _speed_lookup(speeds: SpeedProfile | float, scalar: bool) -> Callable[[Any], Any]:
    """u_d(s): SpeedProfile.at on floats, its vectorised twin on arrays."""
    if not isinstance(speeds, SpeedProfile):
        value = float(speeds)
        return (lambda s: value) if scalar else (lambda s: np.full_like(s, value))
    if scalar:
        if len(speeds.speeds) == 1:  # one leg: .at always gives its speed
            only = speeds.speeds[0]
            return lambda s: only
        return speeds.at
    starts = np.asarray(speeds.starts, dtype=float)
    values = np.asarray(speeds.speeds, dtype=float)
    last = len(values) - 1

    def at(s: np.ndarray) -> np.ndarray:  # bisect_right(starts, s) - 1, clipped: as .at
        return values[np.clip(np.searchsorted(starts, s, side="right") - 1, 0, last)]

    return at


def simulate_batch(
    path: Path,
    speeds: SpeedProfile | float,
    vessel: VesselModel,
    guidance: LookAhead,
    gains: BacksteppingGains,
    initial: InitialStates,
    config: BatchConfig | None = None,
    disturbance: Disturbance | None = None,
    sensor: Sensor | None = None,
    progress: Callable[[float, float], None] | None = None,
    observer: CurrentObserver | None = None,
    governor: SpeedGovernor | None = None,
    plant_vessel: VesselModel | None = None,
) -> BatchResult:
    """Run the closed loop of every boat of ``initial`` at once and log it.

    See the module docstring. ``speeds`` is a mission's speed profile or a constant u_d (m/s).
    ``plant_vessel``: the hull that is simulated, when it is not the one the law assumes
    (``vessel``): model mismatch.
    """
    cfg = config or BatchConfig()
    scalar = initial.scalar
    ops: Ops = ScalarOps if scalar else ArrayOps
    if cfg.mode == "continuous" and sensor is not None:
        raise ValueError("sensor noise needs the zoh mode (one measurement per control step)")
    if cfg.mode == "continuous" and governor is not None:
        raise ValueError("the speed governor needs the zoh mode (it uses the last command)")
    n = initial.n
    speed_at = _speed_lookup(speeds, scalar)
    plant = Plant(
        plant_vessel or vessel,
        dt=cfg.plant_dt if cfg.mode == "zoh" else cfg.control_dt,
        current_ned=cfg.current_ned,
        disturbance=disturbance,
    )
    start = (initial.x, initial.y, initial.psi, initial.u, initial.v, initial.r)
    if initial.s0 is not None:
        s = initial.s0 if scalar else np.asarray(initial.s0, dtype=float).copy()
    elif scalar:
        s = path.project(initial.x, initial.y)
    else:
        s = np.array(
            [path.project(float(a), float(b)) for a, b in zip(initial.x, initial.y, strict=True)]
        )
    # the given velocity is over ground; the plant's is relative to the water (as simulate)
    state: tuple[Any, ...] = plant.state_from_ground(*start)
    guidance = with_integral(guidance, vessel.ilos_kappa, vessel.ilos_gate_m)  # the profile's
    z0 = initial_law_state(vessel, guidance)
    z: tuple[Any, ...] = tuple(zi + 0.0 * s for zi in z0) if not scalar else z0
    n_z = len(z)
    setup = LawSetup(vessel, gains, guidance, cfg.saturation_aware)
    u_g0, v_g0 = plant.ground_velocity_body(state)
    obs: tuple[Any, ...] = () if observer is None else observer.initial_state(u_g0, v_g0)
    n_o = len(obs)
    one = 1.0 if scalar else np.ones(n)
    gov_g, gov_target = one, one  # speed fraction and its target (governor)
    gov_rates: tuple[Any, Any] = (0.0 * one, 0.0 * one)

    def law_at(
        t_now: float,
        st: tuple[Any, ...],
        s_now: Any,
        z_now: tuple[Any, ...],
        o_now: tuple[Any, ...],
    ) -> tuple[LawOutput, tuple[Any, ...], Any, Any, Any]:
        """The law's output, the rates of the observer's state (() without one), and the true
        ground velocity (u, v) and u_d before the governor it used (for the log)."""
        u_g, v_g = plant.ground_velocity_body(st)  # what GPS sees
        meas: tuple[Any, ...] = (st[0], st[1], st[2], u_g, v_g, st[5])
        if sensor is not None:
            meas = sensor(t_now, meas)
        speed = speed_at(s_now)
        u_d, u_d_dot, u_d_ddot = speed, 0.0, 0.0
        if governor is not None:
            u_d, u_d_dot, u_d_ddot = gov_g * speed, gov_rates[0] * speed, gov_rates[1] * speed
        current = None if observer is None else (o_now[2], o_now[3])
        ref = new_record(Reference, (u_d, u_d_dot, u_d_ddot, current, z_now))
        # a sensor's tuple is checked by the plain call; the plant's has the six fields
        vs = VesselState(*meas) if sensor is not None else new_record(VesselState, meas)
        out = control_law(setup, vs, path.eval(s_now), ref, ops)
        if observer is None:
            return out, (), u_g, v_g, speed
        o_dot = observer.rates(vessel, meas[2], meas[3], meas[4], meas[5], out.tau_u, o_now, ops)
        return out, o_dot, u_g, v_g, speed

    n_steps = max(1, round(cfg.duration / cfg.control_dt))
    every = cfg.log_every
    n_log = n_steps // every + 1 if every > 0 else 0
    shape = (n_log,) if scalar else (n_log, n)
    unknown = set(cfg.log_columns) - set(LOGGED)
    if unknown:
        raise ValueError(f"unknown log columns {sorted(unknown)}; known: {', '.join(LOGGED)}")
    log = {name: np.empty(shape) for name in cfg.log_columns}
    # (index in LOGGED, column) of the kept columns, found once instead of at every logged row
    kept = [(k, log[name]) for k, name in enumerate(LOGGED) if name in log]
    z_log = np.empty((*shape, n_z))
    o_log = np.empty((*shape, n_o))
    t_log = np.empty(n_log)
    # one boat: the logged rows are gathered as tuples of floats and made arrays at the end
    # (np.array of the floats: the same float64 values as storing them one at a time)
    rows_log: list[tuple[Any, ...]] = []
    rows_z: list[tuple[Any, ...]] = []
    rows_o: list[tuple[Any, ...]] = []
    saturated = 0.0 if scalar else np.zeros(n)
    done_t = math.inf if scalar else np.full(n, math.inf)
    open_path = (not path.closed) and cfg.end != "loop"
    stop = scalar and cfg.stop_when_done
    report_every = max(1, n_steps // 50)
    dt = cfg.control_dt

    def f(tt: float, aug: tuple[Any, ...]) -> tuple[Any, ...]:
        """The augmented rates (plant, s, z, observer) of the continuous mode."""
        o, o_dot, _, _, _ = law_at(tt, aug[:6], aug[6], aug[7 : 7 + n_z], aug[7 + n_z :])
        return (
            *plant.derivatives(tt, aug[:6], o.tau_u, o.tau_r),  # type: ignore[arg-type]
            o.s_dot,
            *o.z_dot,
            *o_dot,
        )

    wall0 = time.perf_counter()
    t = 0.0
    row = 0
    for i in range(n_steps + 1):
        if governor is not None:
            gov_rates = governor.rates(gov_g, gov_target, ops)
        # u_g, v_g: plant.ground_velocity_body(state), u_d: speed_at(s), as the log needs them
        out, obs_dot, u_g, v_g, speed = law_at(t, state, s, z, obs)
        if every > 0 and i % every == 0:
            if sensor is None:
                x_e, y_e, phi_e = out.x_e, out.y_e, out.phi_e
            else:  # the law saw noisy data: the true errors from the true state
                geo = path.eval(s)
                beta = ops.atan2(v_g, u_g)
                x_e, y_e, phi_e = serret_frenet_errors(state[0], state[1], state[2], beta, geo, ops)
            values = (
                state[0],
                state[1],
                state[2],
                u_g,
                v_g,
                state[5],
                s,
                x_e,
                y_e,
                phi_e,
                out.theta2,
                out.tau_u,
                out.tau_r,
                out.tau_u_cmd,
                out.tau_r_cmd,
                out.s_dot,
                gov_g * speed,
                out.phi_los,
                out.theta1,
                out.theta3,
                out.beta,
            )
            if scalar:
                rows_log.append(values)
                rows_z.append(z)
                rows_o.append(obs)
            else:
                for k, column in kept:
                    column[row] = values[k]
                for j in range(n_z):
                    z_log[row, ..., j] = z[j]
                for j in range(n_o):
                    o_log[row, ..., j] = obs[j]
            t_log[row] = t
            row += 1
        if open_path:
            if scalar:
                if s >= path.length and done_t == math.inf:
                    done_t = t
            else:
                done_t = np.where((s >= path.length) & (done_t == math.inf), t, done_t)
        if progress is not None and i % report_every == 0:
            progress(t, cfg.duration)
        if i == n_steps or (stop and done_t != math.inf):
            break
        clipped = (out.tau_u != out.tau_u_cmd) | (out.tau_r != out.tau_r_cmd)
        saturated = saturated + dt * clipped
        if cfg.mode == "zoh":
            state = plant.step(state, out.tau_u, out.tau_r, dt)
            s = s + out.s_dot * dt
            if n_z:
                z = tuple([zi + dzi * dt for zi, dzi in zip(z, out.z_dot, strict=True)])
            if n_o:
                obs = tuple([oi + doi * dt for oi, doi in zip(obs, obs_dot, strict=True)])
            if governor is not None:
                gov_target = governor.target(vessel, out.tau_r_cmd, ops)
                gov_g = gov_g + gov_rates[0] * dt
        else:
            aug = rk4_step(f, t, (*state, s, *z, *obs), dt)
            state, s = aug[:6], aug[6]
            z, obs = aug[7 : 7 + n_z], aug[7 + n_z :]
            plant.t += dt
        t = (i + 1) * dt
        if stop and not all(map(math.isfinite, state)):
            break
    wall = time.perf_counter() - wall0
    if scalar and row:
        table = np.array(rows_log, dtype=float)  # (row, len(LOGGED))
        for k, column in kept:
            column[:row] = table[:, k]
        if n_z:
            z_log[:row] = np.array(rows_z, dtype=float)
        if n_o:
            o_log[:row] = np.array(rows_o, dtype=float)
    columns = {k: v[:row] for k, v in log.items()}
    z_arr = z_log[:row]
    o_arr = o_log[:row]
    if scalar:
        columns = {k: v[:, None] for k, v in columns.items()}
        z_arr = z_arr[:, None, :]
        o_arr = o_arr[:, None, :]
    return BatchResult(
        t=t_log[:row],
        columns=columns,
        guidance_state=z_arr,
        observer_state=o_arr,
        saturated_s=np.atleast_1d(np.asarray(saturated, dtype=float)),
        done_t=np.atleast_1d(np.asarray(done_t, dtype=float)),
        config=cfg,
        guidance=guidance.name,
        steps=i,
        n=n,
        wall_s=wall,
    )
