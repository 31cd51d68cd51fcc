"""Hull dynamics: the 3-DOF model of eq. (1)-(2) (Liu et al. 2017) and its RK4 integrator.

The one copy of the equations of motion: the SITL (:mod:`sitl.plant`), the daemon's state
prediction (:mod:`usv_companion.predict`) and the batch simulator (:mod:`usv_companion.batch`)
all integrate this module. Pure: math and numpy only, no I/O.

State, in local NED and the body frame: (x, y, psi, u_r, v_r, r), where (u_r, v_r) is the
velocity relative to the water. With a constant, irrotational ocean current V_c = (V_n, V_e)
(NED) the model is written in relative velocity (Fossen 2021, sec. 10.3, Property 10.1):

    eta_dot = R(psi) nu_r + [V_n, V_e, 0]^T                                    (1) + current
    M nu_r_dot + C(nu_r) nu_r + D nu_r = tau + tau_ext                          (2)

so a boat with no thrust drifts with the current. Without a current nu_r is the paper's nu.
The ground velocity in the body frame, which GPS would show, is nu = nu_r + R(psi)^T V_c.

Each state component may be a float or a numpy array (many boats at once): the same code
integrates one boat and a batch.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .vessel import VesselModel

State = tuple[Any, Any, Any, Any, Any, Any]
Disturbance = Callable[[float, State], tuple[Any, Any, Any]]  # (t, state) -> (X, Y, N) in body


def _cos(a: Any) -> Any:
    return np.cos(a) if isinstance(a, np.ndarray) else math.cos(a)


def _sin(a: Any) -> Any:
    return np.sin(a) if isinstance(a, np.ndarray) else math.sin(a)


def _amax(a: Any) -> float:
    """|a|, or its largest element for a batch (NaN if any is NaN)."""
    return float(np.max(np.abs(a))) if isinstance(a, np.ndarray) else abs(float(a))


def _rate_bound(hull: tuple[float, ...], au: float, av: float, ar: float) -> float:
    """(S1) of :meth:`Plant.rate_bound` from |u|, |v|, |r| (the one place it is written)."""
    m11, m22, m33, d11, d22, d33 = hull
    return max(
        d11 / m11 + m22 * (ar + av) / m11,
        d22 / m22 + m11 * (ar + au) / m22,
        d33 / m33 + abs(m11 - m22) * (au + av) / m33,
    )


RK4_STABLE_LH = 2.78 / 2.0  # |lambda| h allowed per RK4 step: the real-axis limit, margin 2 (-)
MAX_SUBSTEPS = 1000  # most RK4 sub-steps one internal step is split into (-)


def axpy(a: float, x: Sequence[Any], y: Sequence[Any]) -> tuple[Any, ...]:
    """x + a y, component-wise over state tuples."""
    return tuple([xi + a * yi for xi, yi in zip(x, y, strict=True)])  # a list: no generator


def rk4_step(
    f: Callable[[float, tuple[Any, ...]], tuple[Any, ...]],
    t: float,
    state: tuple[Any, ...],
    dt: float,
) -> tuple[Any, ...]:
    """One classic fourth-order Runge-Kutta step of state_dot = f(t, state).

    dt/2 and dt/6 taken once: this runs at every step of the continuous mode and of the
    batch's plant.
    """
    hh = 0.5 * dt
    th = t + hh
    k1 = f(t, state)
    k2 = f(th, axpy(hh, state, k1))
    k3 = f(th, axpy(hh, state, k2))
    k4 = f(t + dt, axpy(dt, state, k3))
    w = dt / 6.0
    return tuple(
        [
            s + w * (a + 2.0 * b + 2.0 * c + d)
            for s, a, b, c, d in zip(state, k1, k2, k3, k4, strict=True)
        ]
    )


@dataclass
class Plant:
    """The hull of one vessel profile, with an optional current and external forces.

    Parameters
    ----------
    vessel : the 3-DOF model (masses, damping).
    dt : fixed internal RK4 step (s); the default 0.01 s is 100 Hz.
    current_ned : constant current (V_n, V_e) in m/s.
    disturbance : extra body-frame forces (X, Y, N) as a function of (t, state), e.g. wind.
    """

    vessel: VesselModel
    dt: float = 0.01
    current_ned: tuple[float, float] = (0.0, 0.0)
    disturbance: Disturbance | None = None
    t: float = 0.0
    _hull: tuple[float, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and 0.0 < self.dt <= 0.1):
            raise ValueError(f"plant step must be in (0, 0.1] s, got {self.dt}")
        m = self.vessel
        self._hull = (m.m11, m.m22, m.m33, m.d11, m.d22, m.d33)

    def derivatives(self, t: float, state: State, tau_u: Any, tau_r: Any) -> State:
        """(x_dot, y_dot, psi_dot, u_r_dot, v_r_dot, r_dot) of eq. (1)-(2)."""
        _x, _y, psi, u, v, r = state
        m11, m22, m33, d11, d22, d33 = self._hull
        if isinstance(psi, np.ndarray):  # _cos, _sin inlined: a call less on every RK4 stage
            c, s = np.cos(psi), np.sin(psi)
        else:
            c, s = math.cos(psi), math.sin(psi)
        vn, ve = self.current_ned
        X = Y = N = 0.0
        if self.disturbance is not None:
            X, Y, N = self.disturbance(t, state)
        return (
            u * c - v * s + vn,
            u * s + v * c + ve,
            r,
            (m22 * v * r - d11 * u + tau_u + X) / m11,
            (-m11 * u * r - d22 * v + Y) / m22,
            ((m11 - m22) * u * v - d33 * r + tau_r + N) / m33,
        )

    def rate_bound(self, state: State) -> float:
        """Upper bound on |lambda| of the hull's Jacobian at ``state`` (1/s); batch: the largest.

        The kinematics (1) do not feed back into (2), so the eigenvalues are those of the
        velocity block of (2), d(u_dot, v_dot, r_dot)/d(u, v, r), bounded by its largest
        absolute row sum (the infinity norm)::

            L = max( d11/m11 + m22 (|r| + |v|)/m11,                             (S1)
                     d22/m22 + m11 (|r| + |u|)/m22,
                     d33/m33 + |m11 - m22| (|u| + |v|)/m33 )

        NaN when the state is not finite.
        """
        _x, _y, _psi, u, v, r = state
        if isinstance(u, float) and isinstance(v, float) and isinstance(r, float):
            return _rate_bound(self._hull, abs(u), abs(v), abs(r))  # one boat: no numpy
        return _rate_bound(self._hull, _amax(u), _amax(v), _amax(r))

    def step(self, state: State, tau_u: Any, tau_r: Any, duration: float) -> State:
        """Integrate ``duration`` seconds holding tau, in whole internal steps (ZOH input).

        ``duration`` is split into n = ceil(duration / dt) equal RK4 steps of h = duration / n.
        Before each of them the rate bound L of (S1) (:meth:`rate_bound`) is taken at the
        current state; when L h exceeds ``RK4_STABLE_LH`` = 2.78 / 2 (RK4's real-axis
        stability limit |lambda| h < 2.78 with a margin of 2, which also keeps inside the
        region off the axis, whose smallest radius in the left half-plane is 2.6) that step
        is split into k = ceil(L h / RK4_STABLE_LH) equal sub-steps (at most
        ``MAX_SUBSTEPS``). Otherwise the step is taken as is, so wherever the plain step is
        stable the result is bit-identical to fixed-step RK4.

        The stiff modes are the damping poles d_ii/m_ii and the Coriolis couplings (the
        yaw rate's effect through m22 v r / m11 and m11 u r / m22, and the Munk moment
        (m11 - m22) u v / m33) at the speeds full-scale thrust produces:

        * cybership2-paper: d_ii/m_ii = 1.05, 0.50, 0.18 1/s. Full throttle and full steering
          (1500 N, 400 N m) end in a spin at r = tau_r / d33 = 800 rad/s with u ~ 0: the u-v
          coupling has eigenvalues -0.77 +- 800 i, so |lambda| h = 8 at 0.01 s (unstable: the
          run of issue 11 item 6 blew up at 3.1 s). L = 1049 1/s there: h <= 1.3 ms, i.e.
          8 sub-steps per 0.01 s step. Full surge alone (u = 1500/27 = 55.6 m/s) gives
          L = 159 1/s: 2 sub-steps. At the paper's speeds (u ~ 1 m/s, |r| < 6 rad/s) L < 11
          1/s and L h < 0.11: never split.
        * otter: d_ii/m_ii = 0.91, 0.62, 1.0 1/s; full thrust and steering (239.4 N,
          73.6 N m) settle at (u, v, r) = (0.33, -0.61, 2.15): |lambda| = 2.5, L = 6.2 1/s,
          L h = 0.06 at 0.01 s: never split.
        """
        n = max(1, math.ceil(duration / self.dt - 1e-9))
        h = duration / n
        x, y, psi, u, v, r = state
        if (  # unrolled: a generator over the state costs as much as a tenth of the step
            self.disturbance is None
            and type(tau_u) is float
            and type(tau_r) is float
            and type(x) is float
            and type(y) is float
            and type(psi) is float
            and type(u) is float
            and type(v) is float
            and type(r) is float
        ):
            return self._step_floats(state, tau_u, tau_r, n, h)
        if (
            self.disturbance is None
            and all(isinstance(c, np.ndarray) for c in state)
            and len({c.shape for c in state}) == 1
            and np.ndim(x) == 1
        ):
            return self._step_stacked(state, tau_u, tau_r, n, h)

        def f(t: float, st: tuple[Any, ...]) -> tuple[Any, ...]:
            return self.derivatives(t, st, tau_u, tau_r)  # type: ignore[arg-type]

        for _ in range(n):
            lh = self.rate_bound(state) * h
            if lh > RK4_STABLE_LH and math.isfinite(lh):
                state = self._substeps(state, tau_u, tau_r, h, lh)
                continue
            state = rk4_step(f, self.t, state, h)  # type: ignore[assignment]
            self.t += h
        return state

    def _step_floats(self, state: State, tau_u: float, tau_r: float, n: int, h: float) -> State:
        """:meth:`step` for one boat on floats with no disturbance: the same arithmetic as
        :func:`rk4_step` on :meth:`derivatives` (same operations, same order, so the same bits),
        without the generic tuple machinery; about 3x faster (the daemon's prediction, the
        SITL and ``simulate`` run it at every step)."""
        m11, m22, m33, d11, d22, d33 = self._hull
        vn, ve = self.current_ned
        m12 = m11 - m22
        x, y, psi, u, v, r = state
        stable = RK4_STABLE_LH
        hull = self._hull
        for _ in range(n):
            lh = _rate_bound(hull, abs(u), abs(v), abs(r)) * h
            if lh > stable and math.isfinite(lh):  # the stiff case: the generic sub-steps
                x, y, psi, u, v, r = self._substeps((x, y, psi, u, v, r), tau_u, tau_r, h, lh)
                continue
            hh = 0.5 * h
            # k1 .. k4 of rk4_step, each the six rates of derivatives() (X = Y = N = 0)
            c, sn = math.cos(psi), math.sin(psi)
            a1 = u * c - v * sn + vn
            b1 = u * sn + v * c + ve
            p1 = r
            u1 = (m22 * v * r - d11 * u + tau_u + 0.0) / m11
            v1 = (-m11 * u * r - d22 * v + 0.0) / m22
            r1 = (m12 * u * v - d33 * r + tau_r + 0.0) / m33
            ps, us, vs, rs = psi + hh * p1, u + hh * u1, v + hh * v1, r + hh * r1
            c, sn = math.cos(ps), math.sin(ps)
            a2 = us * c - vs * sn + vn
            b2 = us * sn + vs * c + ve
            p2 = rs
            u2 = (m22 * vs * rs - d11 * us + tau_u + 0.0) / m11
            v2 = (-m11 * us * rs - d22 * vs + 0.0) / m22
            r2 = (m12 * us * vs - d33 * rs + tau_r + 0.0) / m33
            ps, us, vs, rs = psi + hh * p2, u + hh * u2, v + hh * v2, r + hh * r2
            c, sn = math.cos(ps), math.sin(ps)
            a3 = us * c - vs * sn + vn
            b3 = us * sn + vs * c + ve
            p3 = rs
            u3 = (m22 * vs * rs - d11 * us + tau_u + 0.0) / m11
            v3 = (-m11 * us * rs - d22 * vs + 0.0) / m22
            r3 = (m12 * us * vs - d33 * rs + tau_r + 0.0) / m33
            ps, us, vs, rs = psi + h * p3, u + h * u3, v + h * v3, r + h * r3
            c, sn = math.cos(ps), math.sin(ps)
            a4 = us * c - vs * sn + vn
            b4 = us * sn + vs * c + ve
            p4 = rs
            u4 = (m22 * vs * rs - d11 * us + tau_u + 0.0) / m11
            v4 = (-m11 * us * rs - d22 * vs + 0.0) / m22
            r4 = (m12 * us * vs - d33 * rs + tau_r + 0.0) / m33
            w = h / 6.0
            x = x + w * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            y = y + w * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            psi = psi + w * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
            u = u + w * (u1 + 2.0 * u2 + 2.0 * u3 + u4)
            v = v + w * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
            r = r + w * (r1 + 2.0 * r2 + 2.0 * r3 + r4)
            self.t += h
        return (x, y, psi, u, v, r)

    def _step_stacked(self, state: State, tau_u: Any, tau_r: Any, n: int, h: float) -> State:
        """:meth:`_step_floats` for a batch (every state component an array of one shape): the
        RK4 stages and the final sum of (psi, u, v, r) on one (4, n_boats) array, so that each
        takes one numpy call instead of four; the rates element by element as
        :meth:`derivatives` computes them (same operations, same order, so the same bits), the
        rate bound over the batch (:func:`_amax`, as :meth:`rate_bound`)."""
        m11, m22, m33, d11, d22, d33 = self._hull
        vn, ve = self.current_ned
        m12 = m11 - m22
        hull = self._hull
        stable = RK4_STABLE_LH
        x, y = state[0], state[1]
        Y = np.array(state[2:], dtype=float)  # rows psi, u, v, r
        k = [np.empty_like(Y) for _ in range(4)]  # the four stages' rates of (psi, u, v, r)
        hh, w = 0.5 * h, h / 6.0
        for _ in range(n):
            psi, u, v, r = Y
            lh = _rate_bound(hull, _amax(u), _amax(v), _amax(r)) * h
            if lh > stable and math.isfinite(lh):  # the stiff case: the generic sub-steps
                x, y, *rest = self._substeps((x, y, psi, u, v, r), tau_u, tau_r, h, lh)
                Y = np.array(rest, dtype=float)
                continue
            at = Y  # the stage's (psi, u, v, r)
            xy = []
            aheads: tuple[float | None, ...] = (hh, hh, h, None)  # to the next stage
            for ks, ahead in zip(k, aheads, strict=True):
                ps, us, vs, rs = at
                c, sn = np.cos(ps), np.sin(ps)
                xy.append((us * c - vs * sn + vn, us * sn + vs * c + ve))
                ks[0] = rs
                np.divide(m22 * vs * rs - d11 * us + tau_u + 0.0, m11, out=ks[1])
                np.divide(-m11 * us * rs - d22 * vs + 0.0, m22, out=ks[2])
                np.divide(m12 * us * vs - d33 * rs + tau_r + 0.0, m33, out=ks[3])
                if ahead is not None:
                    at = Y + ahead * ks
            (a1, b1), (a2, b2), (a3, b3), (a4, b4) = xy
            x = x + w * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            y = y + w * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            Y = Y + w * (k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3])
            self.t += h
        psi, u, v, r = Y
        return (x, y, psi, u, v, r)

    def _substeps(self, state: State, tau_u: float, tau_r: float, h: float, lh: float) -> State:
        """One internal step of ``h`` split into k RK4 sub-steps (see :meth:`step`)."""

        def f(t: float, st: tuple[Any, ...]) -> tuple[Any, ...]:
            return self.derivatives(t, st, tau_u, tau_r)  # type: ignore[arg-type]

        k = min(MAX_SUBSTEPS, math.ceil(lh / RK4_STABLE_LH))
        hk = h / k
        t_end = self.t + h
        for _ in range(k):
            state = rk4_step(f, self.t, state, hk)  # type: ignore[assignment]
            self.t += hk
        self.t = t_end
        return state

    def state_from_ground(self, x: Any, y: Any, psi: Any, u: Any, v: Any, r: Any) -> State:
        """The plant state of a boat whose body velocity over ground is (u, v): the current's
        body components are taken off, nu_r = nu - R(psi)^T V_c."""
        vn, ve = self.current_ned
        c, s = _cos(psi), _sin(psi)
        return (x, y, psi, u - (c * vn + s * ve), v - (-s * vn + c * ve), r)

    def ground_velocity_body(self, state: State) -> tuple[Any, Any]:
        """Body-frame velocity over ground (u, v) = nu_r + R(psi)^T V_c, as GPS sees it."""
        _, _, psi, u_r, v_r, _ = state
        vn, ve = self.current_ned
        if isinstance(psi, np.ndarray):  # _cos, _sin inlined (twice per control step)
            c, s = np.cos(psi), np.sin(psi)
        else:
            c, s = math.cos(psi), math.sin(psi)
        return u_r + c * vn + s * ve, v_r - s * vn + c * ve

    def ground_velocity_ned(self, state: State) -> tuple[Any, Any]:
        """Velocity over ground (north, east) in m/s."""
        _, _, psi, u_r, v_r, _ = state
        vn, ve = self.current_ned
        c, s = _cos(psi), _sin(psi)
        return u_r * c - v_r * s + vn, u_r * s + v_r * c + ve
