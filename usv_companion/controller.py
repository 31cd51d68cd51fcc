"""One control step: vessel state and path parameter in, set-point and diagnostics out.

The chain, in the order it is evaluated:

1. Serret-Frenet errors, eq. (3).
2. Surge law, eq. (9), which fixes u_dot = u_d_dot - k1 Theta1.
3. Drift angle and its derivatives.
4. LOS angle and the s_dot law, eq. (6), (12).
5. Error rates, eq. (4); phi_los_dot; s_ddot.
6. Error accelerations; phi_los_ddot; phi_sf_ddot = K' s_dot^2 + K s_ddot.
   A law with internal states z (ILOS, ALOS) replaces phi_los and its derivatives here by its
   own, which include the integrator dynamics, and returns z_dot.
7. Corrected yaw law, eq. (10) (ERRATA). For a heading reference, Theta2 = psi - phi_sf -
   phi_los: beta leaves the error and its derivatives leave the law (A = B = 0).
8. Actuator saturation, applied after the law and reported. For a ``rudder`` profile the yaw
   moment is also cut to what the rudder gives at this speed, c u^2 (allocation, R1).
9. Integral action (the profile's ki_u, ki_r > 0; docs/control.md): two more states after the
   guidance law's, z_u = int Theta1 dt and z_r = int Theta2 dt, enter (9) and (10) as
   -ki_u m11 z_u and -ki_r z_r in the acceleration; their rates stop while the actuator
   saturates in the direction the integral would push it (conditional integration) and at the
   clamps z_u_max_m, z_r_max_rad_s (anti-windup).

The law is written against :mod:`usv_companion.ops`, so :func:`control_law` also runs on numpy
arrays of boats (the batch simulator). :class:`Controller` keeps the path parameter s of one
boat between steps.

The law takes small immutable records (:mod:`usv_companion.records`): ``control_law(setup,
state, geo, ref)`` with the fixed :class:`LawSetup`, the :class:`VesselState`, the path sample
at s and the :class:`Reference` of this instant.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

from .backstepping import U_MIN, BacksteppingGains, DriftAngle, drift_angle, surge_law, yaw_law
from .current_observer import current_body
from .frenet import BodyMotion, error_accelerations, error_rates, serret_frenet_errors
from .guidance import (
    LookAhead,
    initial_guidance_state,
    los_acceleration,
    los_rates,
    los_terms,
    with_integral,
)
from .ops import Ops, ScalarOps
from .paths import Path, PathSample
from .records import LawOutput, LawSetup, Reference, VesselState, new_record
from .vessel import VesselModel

__all__ = [
    "ControlStep",
    "Controller",
    "LawOutput",
    "LawSetup",
    "Reference",
    "VesselState",
    "control_law",
    "initial_law_state",
    "reset_integrators",
    "saturate",
]


INTEGRAL_STATES: tuple[str, ...] = ("z_u", "z_r")  # m, rad s: int Theta1 dt, int Theta2 dt


def initial_law_state(vessel: VesselModel, guidance: LookAhead) -> tuple[float, ...]:
    """The law's internal states at the start: the guidance law's, then the integrators."""
    z = initial_guidance_state(guidance)
    return (*z, 0.0, 0.0) if vessel.integral else z


def reset_integrators(vessel: VesselModel, z: tuple[Any, ...]) -> tuple[Any, ...]:
    """``z`` with the integral states set to 0 (on engage and on takeover); with the profile's
    cross-track integral (``ilos_kappa`` > 0) the guidance states too."""
    if vessel.ilos_kappa > 0.0:
        return tuple(0.0 * zi for zi in z)
    if not vessel.integral:
        return z
    return (*z[: len(z) - len(INTEGRAL_STATES)], 0.0 * z[-2], 0.0 * z[-1])


def saturate(
    vessel: VesselModel, tau_u: Any, tau_r: Any, ops: Ops = ScalarOps, u: Any = None
) -> tuple[Any, Any]:
    """Clip the commands to the vessel's box limits (None means unbounded).

    A ``rudder`` profile with the surge speed ``u`` (m/s) also limits |tau_r| to c u^2 (c |u|^n
    with its ``rudder_speed_exponent`` n), the rudder's moment at full steer (R1 of
    :mod:`usv_companion.allocation`).
    """
    if vessel.propulsion == "rudder" and u is not None:
        lim = vessel.rudder_moment_full_steer(u)
        tau_r = ops.maximum(ops.minimum(tau_r, lim), -lim)
    if vessel.tau_u_max is not None:
        tau_u = ops.minimum(tau_u, vessel.tau_u_max)
    if vessel.tau_u_min is not None:
        tau_u = ops.maximum(tau_u, vessel.tau_u_min)
    if vessel.tau_r_max is not None:
        tau_r = ops.maximum(ops.minimum(tau_r, vessel.tau_r_max), -vessel.tau_r_max)
    return tau_u, tau_r


def control_law(
    setup: LawSetup,
    state: VesselState,
    geo: PathSample,
    ref: Reference,
    ops: Ops = ScalarOps,
) -> LawOutput:
    """Evaluate the improved-LOS backstepping controller once (see the module docstring).

    Parameters
    ----------
    setup : hull, gains, guidance law and options.
    state : pose and body velocities over ground.
    geo : the path at the current s.
    ref : u_d and its derivatives, the current estimate, the guidance law's state z (its
        initial state if empty); the output's ``z_dot`` is its rate, which the caller
        integrates along with s.

    Notes
    -----
    ``setup.saturation_aware``: the law takes u_dot = u_d_dot - k1 Theta1 for granted, which is
    false when tau_u saturates; beta_dot, beta_ddot, U_dot and s_ddot are then wrong, and on a
    boat with real limits the yaw law can lock into a spin (benchmarks/results/compare.md).
    With this option u_dot is the model's acceleration under the *applied* tau_u,
    u_dot = (m22 v r - d11 u + sat(tau_u)) / m11, and while saturated u_ddot = (m22 v_dot r -
    d11 u_dot) / m11 (tau_u held, r_dot term dropped). Unsaturated, both equal the nominal
    values, so the exact law and its self-check are unchanged.

    ``ref.current``: an estimate (V_n, V_e) of the ocean current (m/s, NED), e.g. from
    :class:`usv_companion.current_observer.CurrentObserver`. The model terms then use the
    velocity through the water (u, v are still over ground); see that module. ``None``: the
    paper's law, which takes the ground velocity for the water-relative one.
    """
    vessel, gains, guidance, saturation_aware = setup
    x, y, psi, u, v, r = state
    u_d, u_d_dot, u_d_ddot, current, z = ref
    integral = vessel.integral
    z_u = z_r = 0.0
    if integral:
        if not z:
            z = initial_law_state(vessel, guidance)
        z, (z_u, z_r) = z[:-2], z[-2:]
        # the clamps (anti-windup): the law never uses more than z_max, whatever the caller did
        z_u = ops.maximum(ops.minimum(z_u, vessel.z_u_max_m), -vessel.z_u_max_m)
        z_r = ops.maximum(ops.minimum(z_r, vessel.z_r_max_rad_s), -vessel.z_r_max_rad_s)
    # 2. surge law (9): u_dot = u_d_dot - k1 Theta1, so u_ddot = u_d_ddot - k1 Theta1_dot
    # current in body axes; the paper's law (None) takes the ground velocity as through the water
    u_c, v_c = (0.0, 0.0) if current is None else current_body(psi, current, ops)
    u_w, v_w = u - u_c, v - v_c  # velocity through the water
    tau_u_cmd, theta1 = surge_law(vessel, u, v, r, u_d, u_d_dot, gains.k1, u_c, v_c)
    u_dot = u_d_dot - gains.k1 * theta1
    u_ddot = u_d_ddot - gains.k1 * (u_dot - u_d_dot)
    if integral:  # (I1): u_dot = u_d_dot - k1 Theta1 - ki_u z_u, z_u_dot = Theta1
        tau_u_cmd = tau_u_cmd - vessel.ki_u * vessel.m11 * z_u
        u_dot = u_dot - vessel.ki_u * z_u
        u_ddot = u_d_ddot - gains.k1 * (u_dot - u_d_dot) - vessel.ki_u * theta1
    if saturation_aware and (vessel.tau_u_max is not None or vessel.tau_u_min is not None):
        tau_u_sat, _ = saturate(vessel, tau_u_cmd, 0.0 * tau_u_cmd, ops)
        u_w_dot = (vessel.m22 * v_w * r - vessel.d11 * u_w + tau_u_sat) / vessel.m11
        v_w_dot = -(vessel.m11 * u_w * r + vessel.d22 * v_w) / vessel.m22
        u_ddot_sat = (vessel.m22 * v_w_dot * r - vessel.d11 * u_w_dot) / vessel.m11 - r * r * u_c
        held = tau_u_sat != tau_u_cmd
        u_dot = ops.where(held, u_w_dot + r * v_c, u_dot)
        u_ddot = ops.where(held, u_ddot_sat, u_ddot)
    # 3. drift angle
    drift = drift_angle(vessel, u, v, r, u_dot, u_ddot, ops, u_c, v_c)
    U = drift.U
    moving = U > U_MIN
    # 1. errors (3)
    e = serret_frenet_errors(x, y, psi, drift.beta, geo, ops)
    x_e, y_e, phi_e = e
    # 4. guidance (6), (12)
    los = los_terms(guidance, x_e, y_e, ops)
    zero = 0.0 * U
    s_dot = ops.where(moving, U * los.h, zero)
    # 5. rates (4)
    motion = new_record(BodyMotion, (u, v, u_dot, drift.v_dot))
    d = error_rates(e, drift.beta, motion, r, geo.K, s_dot, ops)
    x_e_dot, y_e_dot, chi_dot = d
    phi_los_dot, h_dot, num1 = los_rates(guidance, los, y_e, x_e, x_e_dot, y_e_dot, ops)
    s_ddot = ops.where(moving, drift.U_dot * los.h + U * h_dot, zero)
    # 6. accelerations
    x_e_ddot, y_e_ddot = error_accelerations(e, d, drift.beta, motion, geo, s_dot, s_ddot, ops)
    phi_los_ddot = los_acceleration(los, y_e, x_e_dot, y_e_dot, x_e_ddot, y_e_ddot, num1)
    phi_sf_ddot = geo.dK * s_dot * s_dot + geo.K * s_ddot
    phi_los = los.phi_los
    z_dot: tuple[Any, ...] = ()
    if getattr(guidance, "n_states", 0):  # guidance_states(guidance), without the call
        g = guidance.guide(  # type: ignore[attr-defined]
            los,
            x_e_dot,
            x_e_ddot,
            y_e,
            y_e_dot,
            y_e_ddot,
            U,
            drift.U_dot,
            z or initial_guidance_state(guidance),
            ops,
        )
        phi_los, phi_los_dot, phi_los_ddot, z_dot = g
    # 7. yaw law (10, corrected), on the heading relative to the path chi = phi_e - beta plus
    # the blended drift angle w(U) beta (backstepping: the course above U_COURSE)
    chi = phi_e - drift.beta
    if getattr(guidance, "reference", "course") == "heading":
        theta2 = ops.wrap(chi - phi_los)
        theta3 = chi_dot - phi_los_dot
        # drift._replace(A=zero, B=zero), positional: _replace costs as much as the yaw law
        b = drift
        drift = new_record(
            DriftAngle, (b.beta, b.v_dot, b.U, b.U_dot, b.beta_s, b.beta_s_dot, zero, zero)
        )
    else:
        theta2 = ops.wrap(chi + drift.beta_s - phi_los)
        theta3 = chi_dot + drift.beta_s_dot - phi_los_dot
    tau_r_cmd, r_dot_cmd = yaw_law(
        vessel,
        u_w,
        v_w,
        r,
        theta2,
        theta3,
        drift,
        phi_sf_ddot,
        phi_los_ddot,
        gains.k2,
        gains.k3,
        ops,
        vessel.ki_r * z_r,
    )
    # 8. saturation
    tau_u, tau_r = saturate(vessel, tau_u_cmd, tau_r_cmd, ops, u_w)
    if integral:  # 9. integrator rates with conditional integration and clamps (anti-windup)
        z_dot = (
            *z_dot,
            _integrator_rate(theta1, tau_u_cmd - tau_u, z_u, vessel.z_u_max_m, ops),
            _integrator_rate(theta2, tau_r_cmd - tau_r, z_r, vessel.z_r_max_rad_s, ops),
        )
    # every field, in LawOutput's order: a keyword call costs twice as much (issue 10)
    return new_record(
        LawOutput,
        (
            tau_u,
            tau_r,
            tau_u_cmd,
            tau_r_cmd,
            s_dot,
            x_e,
            y_e,
            phi_e,
            phi_los,
            theta1,
            theta2,
            theta3,
            drift.beta,  # beta
            U,
            r_dot_cmd,
            z_dot,
            phi_los_dot,
            z_u,
            z_r,
        ),
    )


def _integrator_rate(error: Any, excess: Any, z: Any, z_max: float, ops: Ops) -> Any:
    """d/dt of an integral of ``error`` feeding back as -ki z, with anti-windup.

    Integrating ``error`` moves the command by -ki error dt, so it deepens the saturation when
    the command's excess over the limit (cmd - applied) and the error have opposite signs: the
    rate is then 0. It is 0 too at the clamp +-z_max when it would push further out.
    """
    zero = 0.0 * error
    deepens = excess * error < 0.0
    beyond = ((z >= z_max) & (error > 0.0)) | ((z <= -z_max) & (error < 0.0))
    return ops.where(deepens | beyond, zero, error)


class ControlStep(NamedTuple):
    """One step of :class:`Controller`: the law's output and the path parameter it used."""

    s: float  # path parameter at this step (m)
    law: LawOutput
    done: bool  # the end of an open path has been reached


class Controller:
    """The controller of one boat on one path: keeps s and advances it by s_dot.

    A stateful guidance law's internal state is kept in ``z`` and advanced by z_dot dt in
    :meth:`step`, like s.

    Parameters
    ----------
    u_d : desired speed (m/s), constant or a function of s (one speed per mission leg).
    s0 : start value of s (m). ``None`` starts at the boat's projection onto the path, taken at
        the first step.
    """

    def __init__(
        self,
        vessel: VesselModel,
        path: Path,
        guidance: LookAhead,
        gains: BacksteppingGains,
        u_d: float | Callable[[float], float],
        s0: float | None = None,
    ) -> None:
        if not callable(u_d):
            if not (math.isfinite(u_d) and 0.0 < u_d < 50.0):
                raise ValueError(f"desired speed u_d must be in (0, 50) m/s, got {u_d!r}")
            speed = float(u_d)
            u_d = lambda s: speed  # noqa: E731
        guidance = with_integral(guidance, vessel.ilos_kappa, vessel.ilos_gate_m)  # the profile's
        self.vessel = vessel
        self.path = path
        self.guidance = guidance
        self.gains = gains
        self.setup = LawSetup(vessel, gains, guidance)
        self.speed_at: Callable[[float], float] = u_d
        self.s: float | None = s0
        self.z: tuple[float, ...] = initial_law_state(vessel, guidance)
        # an estimate (V_n, V_e) of the current (m/s) for control_law's ``current``; None: none
        self.current: tuple[float, float] | None = None

    def reset_integrators(self) -> None:
        """Zero the integral action (on engage and on takeover); the guidance state is kept."""
        self.z = reset_integrators(self.vessel, self.z)

    def evaluate(self, state: VesselState, s: float | None = None) -> LawOutput:
        """The law at the current (or given) s, without advancing s."""
        if s is None:
            if self.s is None:
                self.s = self.path.project(state.x, state.y)
            s = self.s
        ref = Reference(self.speed_at(s), 0.0, 0.0, self.current, self.z)  # u_d, its rates 0
        return control_law(self.setup, state, self.path.eval(s), ref)

    def step(self, state: VesselState, dt: float) -> ControlStep:
        """Evaluate the law, then advance s by s_dot dt (held over the period, as ZOH)."""
        law = self.evaluate(state)
        s = self.s
        assert s is not None
        done = (not self.path.closed) and s >= self.path.length
        self.s = s + law.s_dot * dt
        if law.z_dot:
            self.z = tuple(zi + dzi * dt for zi, dzi in zip(self.z, law.z_dot, strict=True))
        return ControlStep(s, law, done)
