"""The yaw-rate reference for an autopilot that closes its own speed and turn-rate loops.

In Rover's GUIDED mode (``set_desired_turn_rate_and_speed``) the vehicle takes u_d and a yaw-rate
reference r_d, and its own loops make the thrust and moment. r_d is then the virtual control of
the first step of the backstepping design (Liu et al. 2017, eq. 7): the yaw rate that makes the
course error Theta2 = psi + beta - phi_sf - phi_los decay at the rate k_g,

    Theta2_dot = r + beta_dot - K s_dot - phi_los_dot = -k_g Theta2                      (7)

beta_dot comes from the sway equation of eq. (2) with the speed held (u_dot = 0), which is
linear in r:

    beta_dot = beta_dot_0 + c r,   beta_dot_0 = -(d22/m22) u v / U^2,
                                   c = -(m11/m22) u^2 / U^2            (> -1, as m22 > m11)

so that

    r_d = (K s_dot + phi_los_dot - k_g Theta2 - beta_dot_0) / (1 + c)

Below U_MIN the drift angle is undefined and beta_dot is taken as 0 (c = beta_dot_0 = 0).
phi_los_dot is the control law's own (eq. 4-6 in closed form; for a stateful law, ILOS or ALOS,
it includes the integrator or adaptation). k_g is by default the slow root of s^2 + k3 s + k2,
the dominant pole the full law (10) gives the course error: 1.06 1/s for the paper's k2 = k3 = 20.

Pure: no I/O.
"""

from __future__ import annotations

import math

from ..backstepping import U_MIN
from ..paths import PathSample
from ..records import LawOutput, VesselState
from ..vessel import VesselModel

__all__ = ["clamp_rate", "guided_heading_gain", "guided_rate_reference"]


def guided_rate_reference(
    law: LawOutput,
    geo: PathSample,
    k_g: float,
    state: VesselState,
    vessel: VesselModel,
) -> float:
    """r_d (rad/s) that makes the course error decay at k_g: eq. (7) solved for r.

    See the module docstring for the derivation.
    """
    u, v = state.u, state.v
    U2 = u * u + v * v
    beta_dot_0, c = 0.0, 0.0
    if U2 > U_MIN * U_MIN:
        beta_dot_0 = -u * (vessel.d22 / vessel.m22) * v / U2
        c = -(vessel.m11 / vessel.m22) * u * u / U2  # > -1 because m22 > m11
    return float((geo.K * law.s_dot + law.phi_los_dot - k_g * law.theta2 - beta_dot_0) / (1.0 + c))


def guided_heading_gain(k2: float, k3: float) -> float:
    """The slow root of s^2 + k3 s + k2 (1/s): the course error's dominant pole under (10)."""
    disc = k3 * k3 - 4.0 * k2
    if disc < 0:
        return 0.5 * k3  # complex pair: their real part
    return 0.5 * (k3 - math.sqrt(disc))


def clamp_rate(r_ref: float, r_max: float) -> float:
    """r_ref limited to [-r_max, r_max]; NaN stays NaN (``min``/``max`` would turn it into a
    full-rate turn), so the caller can refuse it."""
    if math.isnan(r_ref):
        return r_ref
    return min(r_max, max(-r_max, r_ref))
