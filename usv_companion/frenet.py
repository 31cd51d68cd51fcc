"""Serret-Frenet path-following errors, eq. (3)-(4) of Liu et al. (2017), as restated in ERRATA.

    [x_e, y_e] = R(phi_sf)^T [x - x_p, y - y_p]       along-track, cross-track error   (3)
    phi_e      = psi + beta - phi_sf                   course error, wrapped            (3)

    x_e_dot   = K s_dot y_e - s_dot + U cos(phi_e)                                      (4)
    y_e_dot   = -K s_dot x_e + U sin(phi_e)                                             (4)
    phi_e_dot = r + beta_dot - K s_dot                                                  (4)

and the second derivatives of x_e and y_e, which the corrected yaw law (10) needs:

    x_e_ddot = K' s_dot^2 y_e + K s_ddot y_e + K s_dot y_e_dot - s_ddot
               + U_dot cos(phi_e) - U sin(phi_e) phi_e_dot
    y_e_ddot = -K' s_dot^2 x_e - K s_ddot x_e - K s_dot x_e_dot
               + U_dot sin(phi_e) + U cos(phi_e) phi_e_dot

computed in body components, which hold at any speed (U cos(phi_e) = u cos(chi) - v sin(chi)
with chi = psi - phi_sf, and its rate (u_dot - v chi_dot) cos(chi) - (v_dot + u chi_dot)
sin(chi), chi_dot = r - K s_dot; likewise for the sine)

with K' = dK/ds. Positive y_e is to the right of the path (east of a north-going path).

All functions take an ``ops`` namespace (:mod:`usv_companion.ops`) so that they run on floats
or element-wise on numpy arrays.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from .ops import ArrayOps, Ops, ScalarOps
from .paths import PathSample
from .records import new_record

__all__ = [
    "ArrayOps",
    "BodyMotion",
    "ErrorRates",
    "PathErrors",
    "ScalarOps",
    "error_accelerations",
    "error_rates",
    "serret_frenet_errors",
]


class PathErrors(NamedTuple):
    """The Serret-Frenet errors of eq. (3)."""

    x_e: Any  # along-track error (m)
    y_e: Any  # cross-track error (m), positive to the right of the path
    phi_e: Any  # course error (rad), wrapped to [-pi, pi)


class ErrorRates(NamedTuple):
    """Their time derivatives, eq. (4), and the rate of the heading relative to the path."""

    x_e_dot: Any  # m/s
    y_e_dot: Any  # m/s
    chi_dot: Any  # rad/s, d/dt (psi - phi_sf) = r - K s_dot


class BodyMotion(NamedTuple):
    """Body velocity over ground and its rate: what the kinematics of eq. (4) need."""

    u: Any  # m/s
    v: Any  # m/s
    u_dot: Any  # m/s^2
    v_dot: Any  # m/s^2


def serret_frenet_errors(
    x: Any, y: Any, psi: Any, beta: Any, geo: PathSample, ops: Ops = ScalarOps
) -> PathErrors:
    """Along-track x_e (m), cross-track y_e (m) and course error phi_e (rad), eq. (3)."""
    dx = x - geo.x
    dy = y - geo.y
    c = ops.cos(geo.phi)
    sn = ops.sin(geo.phi)
    return new_record(
        PathErrors, (c * dx + sn * dy, -sn * dx + c * dy, ops.wrap(psi + beta - geo.phi))
    )


def error_rates(
    e: PathErrors, beta: Any, m: BodyMotion, r: Any, K: Any, s_dot: Any, ops: Ops = ScalarOps
) -> ErrorRates:
    """(x_e_dot, y_e_dot, chi_dot) of eq. (4).

    U cos(phi_e) and U sin(phi_e) are written as the ground velocity's components along and
    across the path, u cos(chi) - v sin(chi) and u sin(chi) + v cos(chi) with
    chi = psi - phi_sf = phi_e - beta: the same for any U > 0, and exact and smooth at U = 0,
    where the drift angle is undefined.
    """
    chi = e.phi_e - beta
    c, sn = ops.cos(chi), ops.sin(chi)
    return new_record(
        ErrorRates,
        (
            K * s_dot * e.y_e - s_dot + m.u * c - m.v * sn,
            -K * s_dot * e.x_e + m.u * sn + m.v * c,
            r - K * s_dot,
        ),
    )


def error_accelerations(
    e: PathErrors,
    d: ErrorRates,
    beta: Any,
    m: BodyMotion,
    geo: PathSample,
    s_dot: Any,
    s_ddot: Any,
    ops: Ops = ScalarOps,
) -> tuple[Any, Any]:
    """(x_e_ddot, y_e_ddot): eq. (4) differentiated once more (see the module docstring)."""
    chi = e.phi_e - beta
    c, sn = ops.cos(chi), ops.sin(chi)
    K = geo.K
    k_sd2 = geo.dK * s_dot * s_dot + K * s_ddot  # d/dt (K s_dot)
    a = m.u_dot - m.v * d.chi_dot
    b = m.v_dot + m.u * d.chi_dot
    x_e_ddot = k_sd2 * e.y_e + K * s_dot * d.y_e_dot - s_ddot + a * c - b * sn
    y_e_ddot = -k_sd2 * e.x_e - K * s_dot * d.x_e_dot + a * sn + b * c
    return x_e_ddot, y_e_ddot
