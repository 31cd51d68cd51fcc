"""3-DOF surface-vessel model of Liu et al. (2017), eq. (1)-(2), and named vessel profiles.

    eta_dot = R(psi) nu                                                       (1)
    M nu_dot + C(nu) nu + D nu = tau,  tau = [tau_u, 0, tau_r]                (2)

    m11 u_dot = m22 v r - d11 u + tau_u
    m22 v_dot = -m11 u r - d22 v
    m33 r_dot = (m11 - m22) u v - d33 r + tau_r

x is north, y is east, psi is yaw clockwise from north (NED): the equations hold unchanged.

This module is pure: no I/O. Profiles are read from YAML by :mod:`usv_companion.vessel_io`.

References
----------
Liu T., Dong Z., Du H., Song L., Mao Y. (2017). Path following control of the underactuated USV
based on the improved line-of-sight guidance algorithm. Polish Maritime Research 24(1), 3-11.

Fossen T. I. (2021). Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., Wiley.
Otter USV model: cybergalactic/PythonVehicleSimulator, ``vehicles/otter.py``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, Literal

from .errors import VesselError

Propulsion = Literal["abstract", "skid", "rudder", "steer-throttle"]
PROPULSIONS: tuple[str, ...] = ("abstract", "skid", "rudder", "steer-throttle")
RUDDER_U_FLOOR_M_S = 0.5  # least |u| the rudder allocation divides by (m/s), see allocation


@dataclass(frozen=True)
class VesselModel:
    """Diagonal 3-DOF model (eq. 2) plus actuator limits and full-scale ranges.

    Attributes
    ----------
    m11, m22, m33 : inertia including added mass, kg, kg, kg m^2.
    d11, d22, d33 : linear damping, N s/m, N s/m, N m s.
    tau_u_max, tau_u_min : surge force limits, N (``None``: unbounded, as in the paper).
    tau_r_max : yaw-moment limit, symmetric, N m (``None``: unbounded).
    full_scale_tau_u, full_scale_tau_r : force and moment that a normalised command of 1.0
        stands for (throttle and steering, RC PWM 1500 +- 500). Must cover the limits.
    propulsion : ``abstract`` (tau commanded directly), ``skid`` (twin thrusters mixed as
        ArduPilot's skid steering), ``rudder`` (one throttle and a rudder) or
        ``steer-throttle`` (vectored thrust: tau = full scale x command, as ``abstract``).
    rudder_moment_coeff : for ``rudder``, the yaw moment per (m/s)^2 at full steering,
        N m s^2/m^2::

            tau_r = rudder_moment_coeff * u |u| * steer,   steer in [-1, 1]             (R1)

        The rudder's lift grows with the square of the flow over it, so its moment is nil at
        rest; astern (u < 0) the flow over the rudder reverses and so does the moment: the same
        steer turns the boat the other way. (R1) ignores the propeller wash over the rudder.
    rudder_speed_exponent : n of the generalised (R1), tau_r = c sign(u) |u|^n steer (2: the
        rudder's lift, the default; 1: a boat whose turn rate grows only linearly with speed,
        as ArduPilot's SIM_Sailboat turns on a fixed turning circle). Then c is N m (s/m)^n.
    actuator_lag_s : optional first-order lag of the actuators (s), ``None``: not known.
    ki_u : integral gain on the surge speed, 1/s^2 (0: off, the paper's law). With it the surge
        error obeys Theta1_ddot + k1 Theta1_dot + ki_u Theta1 = 0 on an exact model
        (docs/control.md).
    ki_r : integral gain on the course error Theta2, 1/s^3 (0: off). Closed loop
        s^3 + k3 s^2 + k2 s + ki_r: stable for ki_r < k2 k3.
    z_u_max_m, z_r_max_rad_s : anti-windup clamps of the integrals of Theta1 (m) and of
        Theta2 (rad s).
    ilos_kappa : gain kappa (-) of an integral of the cross-track error in the guidance
        (integral LOS on the mission's look-ahead, :func:`usv_companion.guidance.with_integral`;
        docs/control.md): phi_los = -atan((y_e + kappa y_int) / Delta). 0: off, the paper's
        guidance. It removes a steady cross-track offset that a biased course (a heading or
        velocity bias of the autopilot's estimate, a crab the model does not predict) leaves
        when Theta2 is held at 0.
    ilos_gate_m : band (m) of conditional integration of that integral: its rate is scaled by
        g^2 / (g^2 + y_e^2), so an approach from far off does not wind it up.
    thruster_y_m : lateral lever arm of each thruster for ``skid``, m.
    thrust_fwd_max_n, thrust_rev_max_n : bollard thrust of one thruster ahead / astern, N.
    length_m : overall length, m (for plots and sanity checks).
    max_speed_m_s, max_yaw_rate_rad_s : optional explicit plausibility limits of telemetry
        (speed over ground, m/s; |yaw rate|, rad/s). ``None``: derived from the model by
        :func:`usv_companion.mavlink.telemetry.plausible_limits`.
    """

    name: str
    m11: float  # surge inertia incl. added mass (kg)
    m22: float  # sway inertia incl. added mass (kg)
    m33: float  # yaw inertia incl. added mass (kg m^2)
    d11: float  # surge linear damping (N s/m)
    d22: float  # sway linear damping (N s/m)
    d33: float  # yaw linear damping (N m s)
    tau_u_max: float | None = None  # max surge force (N)
    tau_u_min: float | None = None  # min (astern) surge force (N), <= 0
    tau_r_max: float | None = None  # max |yaw moment| (N m)
    full_scale_tau_u: float = 1.0  # surge force at throttle 1.0 (N)
    full_scale_tau_r: float = 1.0  # yaw moment at steering 1.0 (N m)
    propulsion: Propulsion = "abstract"
    thruster_y_m: float = 0.0  # lever arm of each thruster (m)
    thrust_fwd_max_n: float = 0.0  # one thruster, ahead (N)
    thrust_rev_max_n: float = 0.0  # one thruster, astern (N)
    length_m: float = 1.0  # overall length (m)
    max_speed_m_s: float | None = None  # fastest plausible speed over ground (m/s)
    max_yaw_rate_rad_s: float | None = None  # fastest plausible |yaw rate| (rad/s)
    rudder_moment_coeff: float = 0.0  # yaw moment per (m/s)^2 at full steer (N m s^2/m^2)
    rudder_speed_exponent: float = 2.0  # n: the rudder's moment grows as |u|^n (-)
    actuator_lag_s: float | None = None  # actuator time constant (s)
    ki_u: float = 0.0  # integral gain on Theta1 (1/s^2), 0: the paper's law
    ki_r: float = 0.0  # integral gain on Theta2 (1/s^3), 0: the paper's law
    z_u_max_m: float = 5.0  # clamp of the integral of Theta1 (m)
    z_r_max_rad_s: float = 2.0  # clamp of the integral of Theta2 (rad s)
    ilos_kappa: float = 0.0  # integral-LOS gain on y_e (-), 0: the paper's guidance
    ilos_gate_m: float = 1.0  # conditional-integration band of the integral LOS (m)
    source: str = ""  # citation of the parameters

    def __post_init__(self) -> None:
        validate_vessel(self)

    @property
    def integral(self) -> bool:
        """True when the law has integral action (ki_u or ki_r positive)."""
        return self.ki_u > 0.0 or self.ki_r > 0.0

    def rudder_moment_full_steer(self, u: Any) -> Any:
        """The rudder's |tau_r| at full steer at the surge speed ``u`` (N m): c |u|^n of (R1)
        in :mod:`usv_companion.allocation`, n the ``rudder_speed_exponent``; ``u`` may be an
        array. Nil at rest; astern the magnitude is the same and the moment's sign reverses
        (the caller's sign(u))."""
        n = self.rudder_speed_exponent
        if n == 2.0:
            return self.rudder_moment_coeff * u * u
        return self.rudder_moment_coeff * abs(u) ** n

    @property
    def approximate(self) -> bool:
        """True when the profile declares its model approximate: it carries integral action
        (ki_u, ki_r or ilos_kappa positive), which is there to take up the model's mismatch.
        The daemon then uses the model in the law only: it predicts the state to the control
        instant kinematically (:mod:`usv_companion.predict`) and keeps the current observer
        off (it would learn the mismatch as a current)."""
        return self.integral or self.ilos_kappa > 0.0

    @property
    def saturates(self) -> bool:
        """True when the profile has actuator limits."""
        return any(v is not None for v in (self.tau_u_max, self.tau_u_min, self.tau_r_max))

    def accelerations(
        self, u: float, v: float, r: float, tau_u: float, tau_r: float
    ) -> tuple[float, float, float]:
        """Body accelerations (u_dot, v_dot, r_dot) of eq. (2)."""
        u_dot = (self.m22 * v * r - self.d11 * u + tau_u) / self.m11
        v_dot = (-self.m11 * u * r - self.d22 * v) / self.m22
        r_dot = ((self.m11 - self.m22) * u * v - self.d33 * r + tau_r) / self.m33
        return u_dot, v_dot, r_dot


def validate_vessel(vessel: VesselModel) -> None:
    """Reject non-physical profiles with a message that names the field.

    Raises
    ------
    VesselError
        For non-finite or non-positive masses and damping, ``m22 <= m11`` (the corrected yaw
        law (10) divides by ``1 - m11/m22``, see ERRATA), inconsistent limits or full scales.
    """
    where = f"vessel {vessel.name!r}"
    for name in ("m11", "m22", "m33", "d11", "d22", "d33"):
        value = getattr(vessel, name)
        if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
            raise VesselError(f"{where}: field {name!r} must be a positive number, got {value!r}")
    if vessel.m22 <= vessel.m11:
        raise VesselError(
            f"{where}: field 'm22' ({vessel.m22}) must exceed 'm11' ({vessel.m11}); the yaw law "
            "needs 1 - m11/m22 > 0, which holds for displacement hulls"
        )
    for name in ("tau_u_max", "tau_r_max", "max_speed_m_s", "max_yaw_rate_rad_s"):
        value = getattr(vessel, name)
        if value is not None and (not math.isfinite(value) or value <= 0):
            raise VesselError(f"{where}: field {name!r} must be positive or absent, got {value!r}")
    if vessel.tau_u_min is not None and (
        not math.isfinite(vessel.tau_u_min) or vessel.tau_u_min > 0
    ):
        raise VesselError(
            f"{where}: field 'tau_u_min' must be <= 0 (astern thrust), got {vessel.tau_u_min!r}"
        )
    for name in ("full_scale_tau_u", "full_scale_tau_r", "length_m"):
        value = getattr(vessel, name)
        if not math.isfinite(value) or value <= 0:
            raise VesselError(f"{where}: field {name!r} must be positive, got {value!r}")
    if vessel.propulsion not in PROPULSIONS:
        raise VesselError(
            f"{where}: field 'propulsion' must be one of {', '.join(PROPULSIONS)}, "
            f"got {vessel.propulsion!r}"
        )
    for name in ("ki_u", "ki_r"):
        value = getattr(vessel, name)
        if not math.isfinite(value) or value < 0:
            raise VesselError(f"{where}: field {name!r} must be >= 0, got {value!r}")
    if not math.isfinite(vessel.ilos_kappa) or vessel.ilos_kappa < 0:
        raise VesselError(f"{where}: field 'ilos_kappa' must be >= 0, got {vessel.ilos_kappa!r}")
    for name in ("z_u_max_m", "z_r_max_rad_s", "ilos_gate_m"):
        value = getattr(vessel, name)
        if not math.isfinite(value) or value <= 0:
            raise VesselError(f"{where}: field {name!r} must be positive, got {value!r}")
    if vessel.actuator_lag_s is not None and (
        not math.isfinite(vessel.actuator_lag_s) or vessel.actuator_lag_s < 0
    ):
        raise VesselError(f"{where}: field 'actuator_lag_s' must be >= 0 or absent")
    if not (
        math.isfinite(vessel.rudder_speed_exponent) and 1.0 <= vessel.rudder_speed_exponent <= 2.0
    ):
        raise VesselError(
            f"{where}: field 'rudder_speed_exponent' must be in [1, 2], "
            f"got {vessel.rudder_speed_exponent!r}"
        )
    if vessel.propulsion == "rudder":
        for name in ("rudder_moment_coeff", "thrust_fwd_max_n", "thrust_rev_max_n"):
            value = getattr(vessel, name)
            if not math.isfinite(value) or value <= 0:
                raise VesselError(
                    f"{where}: field {name!r} must be positive for rudder propulsion, got {value!r}"
                )
    if vessel.propulsion == "skid":
        for name in ("thruster_y_m", "thrust_fwd_max_n", "thrust_rev_max_n"):
            value = getattr(vessel, name)
            if not math.isfinite(value) or value <= 0:
                raise VesselError(
                    f"{where}: field {name!r} must be positive for skid propulsion, got {value!r}"
                )


# --- Named profiles ---------------------------------------------------------------------------

CYBERSHIP2_PAPER = VesselModel(
    name="cybership2-paper",
    m11=25.8,  # kg
    m22=33.8,  # kg
    m33=2.8,  # kg m^2
    d11=27.0,  # N s/m
    d22=17.0,  # N s/m
    d33=0.5,  # N m s
    # Unbounded actuators, as in the paper. Full scale for normalised commands (RC PWM): the
    # paper's peaks are 1174.5 N and about 230 N m, so 1500 N and 400 N m never saturate.
    full_scale_tau_u=1500.0,  # N
    full_scale_tau_r=400.0,  # N m
    propulsion="abstract",
    length_m=1.255,  # CyberShip II (m)
    source="Liu et al. (2017), Simulation experiments section (simplified CyberShip II)",
)

# Maritime Robotics Otter USV, reduced to the diagonal 3-DOF model of eq. (2) from Fossen's
# Python Vehicle Simulator (vehicles/otter.py; Fossen 2021, ch. 6):
#   m = 55 kg hull + 25 kg payload; Xudot = -0.1 m, Yvdot = -1.5 m, Nrdot = -1.7 Iz
#   m11 = 80 + 5.5 = 85.5 kg, m22 = 80 + 82.5 = 162.5 kg
#   Iz (about CO, incl. payload and CG offset) = 16.3 kg m^2, Nrdot = -25.1: m33 = 41.4 kg m^2
#   (the same 41.4 that otter.py's heading autopilot uses)
#   d11 = 24.4 g / Umax, Umax = 6 kn = 3.086 m/s: 77.55 N s/m
#   d33 = m33 / T_yaw, T_yaw = 1 s: 41.4 N m s
#   d22: otter.py has Yv = 0 and cross-flow drag only; 100 N s/m is the cross-flow drag
#   0.5 rho Cd T L |v| linearised at |v| = 0.5 m/s (T = 0.195 m, L = 2 m, Cd ~ 1).
# Propellers: bollard pull 0.5 * 24.4 g = 119.7 N ahead and 0.5 * 13.6 g = 66.7 N astern each,
# lever arm y_pont = 0.395 m. Box limits: tau_u in [-133.4, 239.4] N; |tau_r| <= (119.7 + 66.7)
# * 0.395 = 73.6 N m. The twin-thruster coupling is applied by ArduPilot-style skid mixing in
# the allocation and the SITL.
OTTER = VesselModel(
    name="otter",
    m11=85.5,  # kg
    m22=162.5,  # kg
    m33=41.4,  # kg m^2
    d11=77.55,  # N s/m
    d22=100.0,  # N s/m
    d33=41.4,  # N m s
    tau_u_max=239.4,  # N, 2 x 119.7
    tau_u_min=-133.4,  # N, 2 x 66.7
    tau_r_max=73.6,  # N m
    full_scale_tau_u=239.4,  # N, both thrusters full ahead
    full_scale_tau_r=2
    * 119.7
    * 0.395,  # N m, 94.563 (skid mix: left = thr + str, right = thr - str)
    propulsion="skid",
    thruster_y_m=0.395,  # m
    thrust_fwd_max_n=119.7,  # N
    thrust_rev_max_n=66.7,  # N
    length_m=2.0,  # m
    source=(
        "Fossen (2021) Handbook, ch. 6; cybergalactic/PythonVehicleSimulator vehicles/otter.py "
        "(Maritime Robotics Otter), reduced to 3-DOF as commented in usv_companion/vessel.py"
    ),
)

# ArduPilot's SITL motorboat (libraries/SITL/SIM_Sailboat.cpp, frame "motorboat"), as a
# rudder profile. Its physics:
#   surge  m u_dot = 50 thr - 0.5 u|u|,  thr = (pwm - 1500)/500 in [-1, 1]
#          (throttle_force = throttle_out * 50; hull_drag = 0.5 u^2, signed), i.e.
#          0.1 (pwm - 1500) - 0.5 u|u|
#   yaw    r = 2 u / D(steer), D = 1.8 sin(35 deg) / sin(steer 35 deg) (turning circle, m):
#          r = (2 / 1.8) u sin(35 steer deg) / sin(35 deg); no yaw inertia, no sideslip (the
#          velocity through the water stays along the heading).
# Assumptions, to put it into the diagonal model of eq. (2):
#   m11 = m = 1 kg: Sailboat sets no mass of its own (the Aircraft base's); not identified.
#   d11: the quadratic drag linearised as a secant at the design speed u0 = 5 m/s,
#        d11 = 0.5 u0 = 2.5 N s/m (tau_u = 12.5 N = 25 % throttle holds 5 m/s). Off u0 the
#        integral action (ki_u) takes up the difference.
#   yaw:  m33 r_dot = -d33 r + tau_r with the rudder's moment linear in the speed
#        (rudder_speed_exponent n = 1): tau_r = c u steer, steady r = c u steer / d33. That is
#        the SIM's r = k u steer at every speed for c / d33 = k = 1.15 1/m (1.18 for small
#        steer, 1.11 at full). With the u|u| of a real rudder (n = 2) the model could match it
#        at one speed only: measured on tight-corners at 1 m/s (manual-rc) y_e RMS 0.109 m,
#        max 0.29 m with n = 2 matched at 5 m/s, 0.035 m, max 0.13 m with n = 1. The scale of
#        the yaw axis is free (the allocation divides by c): d33 = 1000 N m s, so c = 1150
#        N m s/m; m33 = d33 T with T = 0.05 s (no yaw inertia in the SIM: about the
#        autopilot's and the telemetry's lag; with k3 = 20 the law's step is then dead-beat
#        on the model, tau_r / d33 = r + 0.05 r_dot_cmd). The large scale makes the Munk
#        moment (m11 - m22) u v, which a hull without sideslip does not have, negligible
#        against d33 r: a reported v of -0.05 m/s gives 0.002 rad/s.
#   sway: no sideslip in the SIM, yet ArduPilot reports v ~ -0.04..-0.1 m/s on a straight
#        line (its velocity and heading estimates disagree by ~0.01-0.02 rad). The sway model
#        must not act on it: m22 = 10 m11 makes the skid term -(m11/m22) u r small (the
#        velocity follows the heading, as in the SIM) and d22 = 1 N s/m (d22/m22 = 0.1 1/s)
#        keeps the predicted v_dot, hence beta_dot, below 0.001 rad/s for that v.
#        Measured (manual-rc, Case 2 line): the previous stiff sway model (m22 = 2, d22 = 100,
#        d33 = 1) predicted beta_dot = 0.5 rad/s from the reported v: y_e RMS 0.087-0.43 m
#        manual-rc, mean 2.0 m off in guided-rate (docs/control.md, "On ArduPilot").
#   cross track: the course the law is fed (EKF velocity) is off the true track by the same
#        0.01-0.02 rad; the profile's integral LOS (ilos_kappa) takes it up.
# Integral action is on (ki_u, ki_r, ilos_kappa): the model is known to be wrong away from u0.
ARDUPILOT_MOTORBOAT = VesselModel(
    name="ardupilot-motorboat",
    m11=1.0,  # kg (assumed, see above)
    m22=10.0,  # kg
    m33=50.0,  # kg m^2, d33 x 0.05 s
    d11=2.5,  # N s/m, secant of 0.5 u|u| at 5 m/s
    d22=1.0,  # N s/m
    d33=1000.0,  # N m s (a scale, see above)
    tau_u_max=50.0,  # N, full throttle ahead
    tau_u_min=-50.0,  # N, full astern
    full_scale_tau_u=50.0,  # N
    full_scale_tau_r=1150.0 * 5.0,  # N m, full steer at 5 m/s
    propulsion="rudder",
    thrust_fwd_max_n=50.0,  # N
    thrust_rev_max_n=50.0,  # N
    rudder_moment_coeff=1150.0,  # N m s/m (n = 1)
    rudder_speed_exponent=1.0,  # the SIM turns on a fixed circle: r grows as u
    length_m=1.0,  # m
    max_speed_m_s=10.5,  # top speed sqrt(50 / 0.5) = 10 m/s
    ki_u=4.0,  # 1/s^2: slow surge root ~ ki_u / k1 = 0.4 1/s
    ki_r=4.0,  # 1/s^3: slow course root ~ ki_r / k2 = 0.2 1/s
    ilos_kappa=0.5,  # -: at 5 m/s poles -0.18, -1.4 1/s (Delta(0) = sqrt(10) m)
    ilos_gate_m=1.0,  # m
    source=(
        "ArduPilot libraries/SITL/SIM_Sailboat.cpp (motorboat frame), reduced to eq. (2) with "
        "a rudder as commented in usv_companion/vessel.py"
    ),
)

# ArduPilot's SITL twin-thruster boat (SIM_Sailboat.cpp, frame "motorboat-skid", with
# rover-skid.parm: SERVO1/SERVO3_FUNCTION = 73/74 ThrottleLeft/Right), as a skid profile. The
# SIM takes steering = left - right and throttle_force = 50 (left + right) / 2, and turns as the
# rudder boat does, r = 2 u / D(steering): the yaw rate grows with the speed (only at exactly
# u = 0 does it turn, at 5 pi steering deg/s). Through ArduPilot's skid mixer (left = thr +
# steer, right = thr - steer) the SIM's steering is 2 steer, so r ~ 2 k u steer with
# k = 1.11-1.18 1/m.
#   thrusters: each pushes 25 N at +-1 (50 N for both: the SIM's full throttle), either way.
#   yaw:  m33 r_dot = -d33 r + tau_r, tau_r = 2 F y steer: steady r = 2 F y steer / d33. A skid
#        allocation cannot follow the SIM's r ~ u, so the model matches it at u0 = 1.5 m/s:
#        d33 = F y / (k u0) with k = 1.15 1/m; the yaw gain is then u / u0 of the model's
#        (0.67-3.3 over the shipped missions' 1-5 m/s). With m33 = 0.05 d33 and k3 = 20 the
#        law's yaw step is dead-beat on the model (tau_r / d33 = r + 0.05 r_dot_cmd), so that
#        gain error only scales the heading loop (rate 0.67-3.3 1/s), it does not destabilise
#        it; ki_r takes up the steady part. Measured on tight-corners at 1 m/s (manual-rc):
#        u0 = 2.5 m/s gave y_e RMS 0.29 m (max 0.69), u0 = 1.5 m/s 0.092 m (max 0.23).
#   The lever arm y is a scale, as d33 for the rudder profile: y = 50 m makes the Munk moment
#        of a reported v = -0.05 m/s negligible (0.005 rad/s).
#   surge and sway as the rudder profile (same hull in the SIM).
ARDUPILOT_MOTORBOAT_SKID = VesselModel(
    name="ardupilot-motorboat-skid",
    m11=1.0,  # kg (assumed)
    m22=10.0,  # kg
    m33=0.05 * 25.0 * 50.0 / (1.15 * 1.5),  # kg m^2, d33 x 0.05 s
    d11=2.5,  # N s/m, secant of 0.5 u|u| at 5 m/s
    d22=1.0,  # N s/m
    d33=25.0 * 50.0 / (1.15 * 1.5),  # N m s, 724.6: F y / (k u0)
    tau_u_max=50.0,  # N, 2 x 25
    tau_u_min=-50.0,  # N
    tau_r_max=2.0 * 25.0 * 50.0,  # N m, (F_fwd + F_rev) y
    full_scale_tau_u=50.0,  # N, both thrusters full ahead
    full_scale_tau_r=2.0 * 25.0 * 50.0,  # N m, 2 F y (skid mix: left = thr + str)
    propulsion="skid",
    thruster_y_m=50.0,  # m (a scale, see above)
    thrust_fwd_max_n=25.0,  # N
    thrust_rev_max_n=25.0,  # N
    length_m=1.0,  # m
    max_speed_m_s=10.5,  # top speed sqrt(50 / 0.5) = 10 m/s
    max_yaw_rate_rad_s=12.0,  # rad/s: 2 u / 0.9 m at full steer and 5 m/s is 11
    ki_u=4.0,  # 1/s^2
    ki_r=4.0,  # 1/s^3
    ilos_kappa=0.5,  # -
    ilos_gate_m=1.0,  # m
    source=(
        "ArduPilot libraries/SITL/SIM_Sailboat.cpp (motorboat-skid frame, rover-skid.parm), "
        "reduced to eq. (2) with twin thrusters as commented in usv_companion/vessel.py"
    ),
)

PROFILES: dict[str, VesselModel] = {
    v.name: v for v in (CYBERSHIP2_PAPER, OTTER, ARDUPILOT_MOTORBOAT, ARDUPILOT_MOTORBOAT_SKID)
}

_FIELD_NAMES = tuple(f.name for f in fields(VesselModel))
_OPTIONAL = (
    "tau_u_max",
    "tau_u_min",
    "tau_r_max",
    "max_speed_m_s",
    "max_yaw_rate_rad_s",
    "actuator_lag_s",
)


def vessel_from_mapping(data: Mapping[str, Any], name: str = "custom") -> VesselModel:
    """Build a profile from a plain mapping (already parsed), checking every field.

    Unknown keys are rejected. A key ``base`` names a built-in profile whose values the others
    override.
    """
    data = dict(data)
    base_name = data.pop("base", None)
    unknown = sorted(set(data) - set(_FIELD_NAMES))
    if unknown:
        raise VesselError(
            f"vessel {name!r}: unknown field {unknown[0]!r}; known fields: "
            + ", ".join(n for n in _FIELD_NAMES if n != "source")
        )
    for key, value in data.items():
        if key in ("name", "propulsion", "source"):
            if not isinstance(value, str):
                raise VesselError(f"vessel {name!r}: field {key!r} must be a string")
            continue
        if value is None and key in _OPTIONAL:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise VesselError(f"vessel {name!r}: field {key!r} must be a number, got {value!r}")
        data[key] = float(value)
    data.setdefault("name", name)
    if base_name is not None:
        if base_name not in PROFILES:
            raise VesselError(f"vessel {name!r}: unknown base profile {base_name!r}")
        return replace(PROFILES[base_name], **data)
    missing = [k for k in ("m11", "m22", "m33", "d11", "d22", "d33") if k not in data]
    if missing:
        raise VesselError(f"vessel {name!r}: missing field {missing[0]!r}")
    return VesselModel(**data)


def top_speed_m_s(vessel: VesselModel) -> float:
    """The fastest steady surge speed the profile claims (m/s).

    The steady state of eq. (2) under full thrust ahead, ``tau_u_max / d11`` (the full scale
    without a limit), and no more than ``max_speed_m_s`` when the profile sets it.
    """
    thrust = vessel.tau_u_max if vessel.tau_u_max is not None else vessel.full_scale_tau_u
    speed = thrust / vessel.d11
    if vessel.max_speed_m_s is not None:
        speed = min(speed, vessel.max_speed_m_s)
    return speed


SPEED_MARGIN = 0.9  # a mission may ask for at most this share of the top speed (control margin)


def mission_fit(
    vessel: VesselModel, mission_vessel: str | None, speeds: tuple[float, ...]
) -> tuple[str | None, str | None]:
    """Does a mission written for ``mission_vessel`` fit the boat whose profile is ``vessel``?

    The mission's ``vessel:`` is only a default: the boat's own profile (the daemon's config,
    ``--vessel``) wins. Returns (refusal, warning): a refusal when a leg asks for more than
    ``SPEED_MARGIN`` of :func:`top_speed_m_s` (the law would saturate the thrust for the whole
    leg, with nothing left to steer or to reject a disturbance); a warning when the mission
    names another vessel (its gains and look-ahead were tuned for that hull).
    """
    refusal = warning = None
    top = top_speed_m_s(vessel)
    fastest = max(speeds) if speeds else 0.0
    if fastest > SPEED_MARGIN * top:
        refusal = (
            f"the mission asks for {fastest:g} m/s, but the boat's profile {vessel.name!r} tops "
            f"out at {top:.2f} m/s (at most {SPEED_MARGIN:.0%} of it, {SPEED_MARGIN * top:.2f} "
            "m/s, leaves thrust to steer); lower the mission's speeds or check --vessel"
        )
    if mission_vessel is not None and mission_vessel != vessel.name:
        warning = (
            f"the mission was written for vessel {mission_vessel!r} but this boat's profile is "
            f"{vessel.name!r}: its gains and look-ahead may not suit this hull"
        )
    return refusal, warning


def get_profile(name: str) -> VesselModel:
    """A built-in profile by name."""
    try:
        return PROFILES[name]
    except KeyError:
        raise VesselError(
            f"unknown vessel {name!r}; built-in profiles: {', '.join(sorted(PROFILES))}, "
            "or give a YAML file"
        ) from None
