"""Backstepping surge and yaw laws of Liu et al. (2017), eq. (7)-(10), with the ERRATA fix.

    Theta1 = u - u_d                                                                   (7)
    Theta2 = phi_e - phi_los              (wrapped to [-pi, pi))                       (7)
    Theta3 = Theta2_dot = r + beta_dot - K s_dot - phi_los_dot                         (7)

    tau_u = -m22 v r + d11 u + m11 u_d_dot - k1 m11 Theta1                             (9)

so that u_dot = u_d_dot - k1 Theta1 exactly. The corrected yaw law (10, ERRATA) makes
Theta2_ddot = -k2 Theta2 - k3 Theta3, where Theta2_ddot = r_dot + beta_ddot - phi_sf_ddot -
phi_los_ddot. beta_ddot = A + B r_dot depends on r_dot through v_ddot, with
B = -(m11/m22) u^2 / U^2, so the yaw acceleration is solved for first:

    r_dot_cmd = (-k2 Theta2 - k3 Theta3 - A + phi_sf_ddot + phi_los_ddot) / (1 + B)
    tau_r     = m33 r_dot_cmd - (m11 - m22) u v + d33 r                       (10, corrected)

1 + B >= 1 - m11/m22 > 0 in still water because the vessel model requires m22 > m11. With a
current estimate B can reach -1 (a boat at rest in the water, the current along its heading:
turning then does not change the course at that instant); the divisor is therefore never taken
below ``DIVISOR_FLOOR`` = 0.1 of the still-water bound 1 - m11/m22: the yaw command is at most
ten times as sensitive as the worst case in still water, and the law is unchanged wherever
1 + B is above that floor (a current along the heading legitimately takes it below the
still-water bound: the Otter at u = 1 m/s in a 0.27 m/s current has 1 + B = 0.38 < 0.47).

Low speed
---------
Below ``U_MIN`` the drift angle is undefined, and just above it the exact law is ill-conditioned:
beta_dot and beta_ddot grow as 1/U^2 with the surge acceleration (on the Otter with the paper's
gains, |r_dot_cmd| reached 1e4 rad/s^2 at U = 0.11 m/s with v = 0.05 m/s). The law therefore
steers the *blended* course psi + w(U) beta, with w a C2 smootherstep from 0 at ``U_MIN`` to
1 at ``U_COURSE``: the heading below ``U_MIN``, the paper's course above ``U_COURSE``. In the
band w is treated as quasi-static: the law uses (w beta)_dot ~ w beta_dot and
(w beta)_ddot ~ w beta_ddot = w A + w B r_dot. The exact derivatives would add w' U_dot beta and
w'' U_dot^2 beta terms, which a hull accelerating through the band at k1 (u_d - u) turns into
yaw commands of hundreds of rad/s^2; the quasi-static form keeps the command a continuous,
bounded function of the state (on the Otter with the paper's gains, |r_dot_cmd| <= 120 rad/s^2
for |v| <= 0.05 m/s through the band, against 1e4 for the unblended law), at the price of
course-error dynamics that are exact only outside the band. Above ``U_COURSE`` (w = 1) it is the
paper's law; the paper's cases start at U = 0.5 m/s and never fall below it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .errors import UsvError
from .ops import Ops, ScalarOps
from .records import new_record
from .vessel import VesselModel

U_MIN = 0.1  # speed below which beta and s_dot are held at 0 and the heading is steered (m/s)
U_COURSE = 0.5  # speed from which the course psi + beta is steered, as in the paper (m/s)
DIVISOR_FLOOR = 0.1  # least 1 + B of the yaw law, as a share of its still-water bound 1 - m11/m22


@dataclass(frozen=True)
class BacksteppingGains:
    """Gains of eq. (9)-(10): k1 (1/s), k2 (1/s^2), k3 (1/s); the paper uses 10, 20, 20."""

    k1: float = 10.0
    k2: float = 20.0
    k3: float = 20.0

    def __post_init__(self) -> None:
        for key in ("k1", "k2", "k3"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and value > 0 and value < 1e6):
                raise UsvError(f"backstepping gain {key} must be positive, got {value!r}")


def surge_law(
    vessel: VesselModel,
    u: Any,
    v: Any,
    r: Any,
    u_d: Any,
    u_d_dot: Any,
    k1: float,
    u_c: Any = 0.0,
    v_c: Any = 0.0,
) -> tuple[Any, Any]:
    """(tau_u, Theta1) of eq. (9).

    With a current whose body components are (u_c, v_c) the hull model holds for the velocity
    through the water (u - u_c, v - v_c) (Fossen 2021, Property 10.1), and (9) becomes
    tau_u = -m22 v_r r + d11 u_r + m11 (u_d_dot - k1 Theta1 - r v_c), which still gives
    u_dot = u_d_dot - k1 Theta1 on the ground surge speed. At (0, 0) it is the paper's law.
    """
    theta1 = u - u_d
    u_r = u - u_c
    v_r = v - v_c
    tau_u = (
        -vessel.m22 * v_r * r + vessel.d11 * u_r + vessel.m11 * (u_d_dot - k1 * theta1 - r * v_c)
    )
    return tau_u, theta1


class DriftAngle(NamedTuple):
    """beta = atan2(v, u) with the blended steering term w(U) beta (module docstring)."""

    beta: Any  # rad, the drift angle (0 below U_MIN): course = psi + beta
    v_dot: Any  # m/s^2, sway acceleration over ground (eq. 2 in the water, plus the current)
    U: Any  # m/s
    U_dot: Any  # m/s^2
    beta_s: Any  # rad, w(U) beta: what the law adds to the heading to make its course
    beta_s_dot: Any  # rad/s, w beta_dot (w quasi-static)
    A: Any  # rad/s^2, w beta_ddot at r_dot = 0
    B: Any  # -, coefficient of r_dot in w beta_ddot


def course_weight(U: Any, ops: Ops = ScalarOps) -> Any:
    """w(U): C2 smootherstep, 0 up to U_MIN, 1 from U_COURSE, 6p^5 - 15p^4 + 10p^3 between."""
    p = ops.minimum(ops.maximum((U - U_MIN) / (U_COURSE - U_MIN), 0.0), 1.0)
    return p * p * p * (10.0 - 15.0 * p + 6.0 * p * p)


def drift_angle(
    vessel: VesselModel,
    u: Any,
    v: Any,
    r: Any,
    u_dot: Any,
    u_ddot: Any,
    ops: Ops = ScalarOps,
    u_c: Any = 0.0,
    v_c: Any = 0.0,
) -> DriftAngle:
    """Drift angle beta = atan2(v, u) of the ground velocity, its derivatives, and the blend.

    From eq. (2) written for the velocity through the water (u_r, v_r) = (u - u_c, v - v_c), a
    constant NED current having body components with u_c_dot = r v_c, v_c_dot = -r u_c:

        v_dot  = (-m11 u_r r - d22 v_r) / m22 - r u_c
        v_ddot = (-m11 u_r_dot r - d22 v_r_dot) / m22 - r^2 v_c + Bv r_dot,
                 Bv = -(m11/m22) u_r - u_c
        beta_dot  = (u v_dot - v u_dot) / U^2
        beta_ddot = (u v_ddot - v u_ddot) / U^2 - 2 beta_dot (u u_dot + v v_dot) / U^2
                  = A_b + B_b r_dot,   B_b = u Bv / U^2
        U_dot  = (u u_dot + v v_dot) / U

    In still water (u_c = v_c = 0) B_b = -(m11/m22) u^2 / U^2, as in ERRATA. The blended
    steering term w(U) beta and its A, B are in the module docstring.
    """
    a = vessel.m11 / vessel.m22
    b = vessel.d22 / vessel.m22
    u_r = u - u_c
    v_r = v - v_c
    U2 = u * u + v * v
    U = ops.sqrt(U2)
    moving = U > U_MIN
    safe_U2 = ops.maximum(U2, U_MIN * U_MIN)
    safe_U = ops.sqrt(safe_U2)
    v_dot = -a * u_r * r - b * v_r - r * u_c
    u_r_dot = u_dot - r * v_c
    v_r_dot = v_dot + r * u_c
    v_ddot0 = -a * u_r_dot * r - b * v_r_dot - r * r * v_c  # v_ddot at r_dot = 0
    Bv = -a * u_r - u_c
    beta_dot = (u * v_dot - v * u_dot) / safe_U2
    uu_dot = u * u_dot + v * v_dot  # U U_dot, in A_b and U_dot
    A_b = (u * v_ddot0 - v * u_ddot) / safe_U2 - 2.0 * beta_dot * uu_dot / safe_U2
    B_b = u * Bv / safe_U2
    U_dot = uu_dot / safe_U
    zero = 0.0 * U
    beta = ops.where(moving, ops.atan2(v, u), zero)
    # the paper's regime (U >= U_COURSE) needs no blend: w = 1 without the polynomial; for a
    # batch only where the polynomial's p is exactly 1 for every boat (then it gives 1.0 too)
    if ops is ScalarOps:
        w = 1.0 if U >= U_COURSE else course_weight(U, ops)
    else:
        w = 1.0 if bool(np.all((U - U_MIN) / (U_COURSE - U_MIN) >= 1.0)) else course_weight(U, ops)
    # positional (beta, v_dot, U, U_dot, beta_s, beta_s_dot, A, B): cheaper than keywords
    return new_record(DriftAngle, (beta, v_dot, U, U_dot, w * beta, w * beta_dot, w * A_b, w * B_b))


def yaw_law(
    vessel: VesselModel,
    u: Any,
    v: Any,
    r: Any,
    theta2: Any,
    theta3: Any,
    drift: DriftAngle,
    phi_sf_ddot: Any,
    phi_los_ddot: Any,
    k2: float,
    k3: float,
    ops: Ops = ScalarOps,
    integral: Any = 0.0,
) -> tuple[Any, Any]:
    """(tau_r, r_dot_cmd) of the corrected eq. (10).

    The divisor 1 + B is kept at or above ``DIVISOR_FLOOR`` (1 - m11/m22) (module docstring).
    ``integral``: ki_r z_r, the integral action on Theta2 (rad/s^2), subtracted from the
    numerator (docs/control.md, eq. I2); 0 is the paper's law.
    """
    den = ops.maximum(1.0 + drift.B, DIVISOR_FLOOR * (1.0 - vessel.m11 / vessel.m22))
    num = -k2 * theta2 - k3 * theta3 - integral - drift.A + phi_sf_ddot + phi_los_ddot
    r_dot_cmd = num / den
    tau_r = vessel.m33 * r_dot_cmd - (vessel.m11 - vessel.m22) * u * v + vessel.d33 * r
    return tau_r, r_dot_cmd
