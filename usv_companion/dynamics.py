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


def axpy(a: float, x: Sequence[Any], y: Sequence[Any]) -> tuple[Any, ...]:
    """x + a y, component-wise over state tuples."""
    return tuple(xi + a * yi for xi, yi in zip(x, y, strict=True))


def rk4_step(
    f: Callable[[float, tuple[Any, ...]], tuple[Any, ...]],
    t: float,
    state: tuple[Any, ...],
    dt: float,
) -> tuple[Any, ...]:
    """One classic fourth-order Runge-Kutta step of state_dot = f(t, state)."""
    k1 = f(t, state)
    k2 = f(t + 0.5 * dt, axpy(0.5 * dt, state, k1))
    k3 = f(t + 0.5 * dt, axpy(0.5 * dt, state, k2))
    k4 = f(t + dt, axpy(dt, state, k3))
    return tuple(
        s + (dt / 6.0) * (a + 2.0 * b + 2.0 * c + d)
        for s, a, b, c, d in zip(state, k1, k2, k3, k4, strict=True)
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
        c, s = _cos(psi), _sin(psi)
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

    def step(self, state: State, tau_u: Any, tau_r: Any, duration: float) -> State:
        """Integrate ``duration`` seconds holding tau, in whole internal steps (ZOH input).

        ``duration`` is split into ceil(duration / dt) equal RK4 steps.
        """
        n = max(1, math.ceil(duration / self.dt - 1e-9))
        h = duration / n

        def f(t: float, st: tuple[Any, ...]) -> tuple[Any, ...]:
            return self.derivatives(t, st, tau_u, tau_r)  # type: ignore[arg-type]

        for _ in range(n):
            state = rk4_step(f, self.t, state, h)  # type: ignore[assignment]
            self.t += h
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
        c, s = _cos(psi), _sin(psi)
        return u_r + c * vn + s * ve, v_r - s * vn + c * ve

    def ground_velocity_ned(self, state: State) -> tuple[Any, Any]:
        """Velocity over ground (north, east) in m/s."""
        _, _, psi, u_r, v_r, _ = state
        vn, ve = self.current_ned
        c, s = _cos(psi), _sin(psi)
        return u_r * c - v_r * s + vn, u_r * s + v_r * c + ve
