"""Control allocation: tau <-> normalised throttle/steering <-> RC PWM, as ArduPilot Rover sees it.

One module, used by both sides of the link, so the loop is consistent: the daemon turns its
(tau_u, tau_r) into PWM with these functions, and the SITL turns the PWM it receives back into
(tau_u, tau_r) with the same vessel profile.

Normalisation (the profile's full scale, ``usv_companion.vessel``)::

    throttle = tau_u / full_scale_tau_u            steering = tau_r / full_scale_tau_r     (A1)

both clipped to [-1, 1]. RC channels (ch1 steering, ch3 throttle) carry them as PWM::

    pwm = 1500 + 500 * value                                                               (A2)

and MANUAL_CONTROL carries them as +-1000 (``y`` steering, ``z`` throttle). Rover maps both
MANUAL_CONTROL axes with offset 1000 and scale 2000 (``Rover/GCS_MAVLink_Rover.cpp``
``handle_manual_control_axes``; ``GCS_Common.cpp`` ``manual_override``), so ``z`` is symmetric,
-1000 full astern, 0 neutral, +1000 full ahead: unlike Copter it is *not* 0..1000.

Going back, Rover reads a channel as ``RC_Channel::pwm_to_angle_dz_trim``: the PWM is clipped to
[RCn_MIN, RCn_MAX] and mapped linearly on each side of TRIM, outside the dead zone::

    value = (pwm - (trim + dz)) / (max - (trim + dz))     for pwm > trim + dz               (A3)
    value = (pwm - (trim - dz)) / ((trim - dz) - min)     for pwm < trim - dz
    value = 0                                             otherwise

Thrust from the normalised pair depends on the propulsion:

* ``abstract`` and ``steer-throttle``: ``tau = full_scale * value`` (A1 inverted).
* ``rudder``: one throttle, ``tau_u = thrust_fwd_max_n * throttle`` ahead and
  ``thrust_rev_max_n * throttle`` astern, and a rudder whose moment grows with the square of
  the surge speed (``usv_companion.vessel``, R1)::

        tau_r = c u |u| steer,   c = rudder_moment_coeff                                   (R1)

  The allocation inverts it, ``steer = tau_r / (c u_f |u_f|)``, saturated to [-1, 1], with
  ``u_f = sign(u) max(|u|, RUDDER_U_FLOOR_M_S)`` (sign(0) = +1) so the division is never by
  zero. Near rest the law's yaw moment is first cut to what the rudder can give, c u^2
  (:func:`usv_companion.controller.saturate`), so below the floor the steering is at most
  (u / floor)^2 of full: at rest the rudder stays centred (it could do nothing), and it moves
  out smoothly as the boat gathers way. Astern u |u| < 0 and the steering reverses, as the
  flow over the rudder does.
* ``skid``: ArduPilot's skid-steering mixer (``libraries/AR_Motors/AP_MotorsUGV.cpp``,
  ``output_skid_steering``), ported line by line in :func:`skid_mix`, gives each motor an output
  in [-1, 1]; a motor at +1 pushes ``thrust_fwd_max_n`` ahead and at -1 ``thrust_rev_max_n``
  astern. With the mixer's thrust asymmetry MOT_THST_ASYM set to fwd/rev (as the profile
  implies, :func:`thrust_asymmetry`) the mixed value x of each side maps to ``x *
  thrust_fwd_max_n`` for both signs, so::

        tau_u = F_left + F_right,   tau_r = (F_left - F_right) * thruster_y_m                (A4)

  equals ``full_scale * value`` wherever the mixer does not saturate (full_scale_tau_u =
  2 F_fwd, full_scale_tau_r = 2 F_fwd y). Positive steering (turn to starboard, r > 0 in NED)
  drives the left thruster harder: ``left = throttle + steering``.

Rover's default PILOT_STEER_TYPE (0) reverses the steering when the throttle is negative
(``Rover/mode.cpp`` ``get_pilot_input``). :func:`tau_to_rc` pre-compensates it, so a yaw moment
asked for while backing still has the sign that was asked for.

This module is pure: no I/O, no pymavlink.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .vessel import RUDDER_U_FLOOR_M_S, VesselModel

PWM_NEUTRAL = 1500  # us
PWM_HALF_RANGE = 500  # us, so normalised +-1 is 1000..2000 us
PWM_MIN = PWM_NEUTRAL - PWM_HALF_RANGE  # us
PWM_MAX = PWM_NEUTRAL + PWM_HALF_RANGE  # us
MANUAL_CONTROL_FULL = 1000  # MANUAL_CONTROL axis value at normalised 1.0
MANUAL_CONTROL_RELEASE = 32767  # INT16_MAX: "release this axis" (GCS_Common.cpp manual_override)
RC_CHANNEL_STEERING = 1  # RCMAP_ROLL default: ch1 steering
RC_CHANNEL_THROTTLE = 3  # RCMAP_THROTTLE default: ch3 throttle

PILOT_STEER_DEFAULT = 0  # reverse steering when backing up
PILOT_STEER_TWO_PADDLES = 1
PILOT_STEER_DIR_REVERSED_WHEN_REVERSING = 2
PILOT_STEER_DIR_UNCHANGED_WHEN_REVERSING = 3


class Normalised(NamedTuple):
    """Throttle and steering in [-1, 1], as Rover's motors library sees them (x100 and x4500)."""

    throttle: float
    steering: float
    saturated: bool = False  # True when (A1) had to clip


class RcPwm(NamedTuple):
    """The two RC channels that carry a normalised command, in microseconds."""

    steering_pwm: int  # ch1
    throttle_pwm: int  # ch3


class SkidOutputs(NamedTuple):
    """Left and right motor outputs of the skid mixer in [-1, 1] (after asymmetry correction)."""

    left: float
    right: float


class Tau(NamedTuple):
    """Surge force (N) and yaw moment (N m) in the body frame."""

    tau_u: float
    tau_r: float


def clip(value: float, low: float = -1.0, high: float = 1.0) -> float:
    """``value`` limited to [low, high]; NaN becomes 0 (never command thrust on garbage)."""
    if math.isnan(value):
        return 0.0
    return min(high, max(low, value))


# --- (A1) normalisation ------------------------------------------------------------------------


def rudder_dynamic_pressure(vessel: VesselModel, u: float, floor: bool = True) -> float:
    """c u |u| of (R1) (N m per unit steer), c sign(u) |u|^n for the profile's
    ``rudder_speed_exponent`` n; with ``floor``, |u| taken at least as the floor."""
    if floor:
        u = math.copysign(max(abs(u), RUDDER_U_FLOOR_M_S), u if u != 0.0 else 1.0)
    return math.copysign(vessel.rudder_moment_full_steer(u), u)


def normalise(vessel: VesselModel, tau_u: float, tau_r: float, u: float = 0.0) -> Normalised:
    """(A1): tau divided by the profile's full scale, clipped to [-1, 1].

    ``rudder``: the throttle is tau_u over the thrust ahead or astern, the steering inverts
    (R1) at the surge speed ``u`` (m/s) with its floor (module docstring).
    """
    if vessel.propulsion == "rudder":
        thr = tau_u / (vessel.thrust_fwd_max_n if tau_u >= 0 else vessel.thrust_rev_max_n)
        steer = tau_r / rudder_dynamic_pressure(vessel, u)
    else:
        thr = tau_u / vessel.full_scale_tau_u
        steer = tau_r / vessel.full_scale_tau_r
    thr_c, steer_c = clip(thr), clip(steer)
    return Normalised(thr_c, steer_c, thr_c != thr or steer_c != steer)  # saturated


def thrust_asymmetry(vessel: VesselModel) -> float:
    """MOT_THST_ASYM that linearises a skid boat's thrust: forward over reverse bollard pull.

    ArduPilot clamps it to at least 1 (``AP_MotorsUGV.cpp``: the mixer assumes forward thrust is
    the larger). Profiles that are not ``skid`` return 1.
    """
    if vessel.propulsion != "skid" or vessel.thrust_rev_max_n <= 0:
        return 1.0
    return max(1.0, vessel.thrust_fwd_max_n / vessel.thrust_rev_max_n)


def skid_mix(
    throttle: float,
    steering: float,
    asymmetry: float = 1.0,
    steering_throttle_mix: float = 0.5,
) -> SkidOutputs:
    """ArduPilot's skid-steering mixer, ``AP_MotorsUGV::output_skid_steering`` (armed case).

    Parameters
    ----------
    throttle, steering : normalised commands (Rover's throttle/100 and steering/4500).
    asymmetry : MOT_THST_ASYM, forward over reverse thrust (>= 1).
    steering_throttle_mix : MOT_STR_THR_MIX in [0, 1]; >= 0.5 favours steering on saturation.

    Returns
    -------
    SkidOutputs
        Motor outputs in [-1, 1] after the asymmetry correction (negative outputs scaled up by
        ``asymmetry``), what ``output_throttle`` receives divided by 100.
    """
    steering_scaled = clip(steering)  # steering is constrained to +-4500 before the mixer
    throttle_scaled = 0.0 if math.isnan(throttle) else throttle
    thrust_asym = max(asymmetry, 1.0)
    lower_throttle_limit = -1.0 / thrust_asym
    # maximum steering is half way between the upper and lower limits
    best_steering_throttle = (1.0 + lower_throttle_limit) * 0.5
    if throttle_scaled < best_steering_throttle:
        steering_range = max(throttle_scaled, 0.0) - lower_throttle_limit
    else:
        steering_range = 1.0 - best_steering_throttle
    steering_scaled = clip(steering_scaled, -steering_range, steering_range)
    throttle_scaled = clip(throttle_scaled, lower_throttle_limit, 1.0)

    max_output = throttle_scaled + abs(steering_scaled)
    min_output = throttle_scaled - abs(steering_scaled)
    saturation_value = max(max_output, min_output / lower_throttle_limit)
    if saturation_value > 1.0:
        str_thr_mix = clip(steering_throttle_mix, 0.0, 1.0)
        fair_scaler = 1.0 / saturation_value
        if str_thr_mix >= 0.5:
            # prioritise steering over throttle
            steering_scaled *= _linear_interpolate(fair_scaler, 1.0, str_thr_mix, 0.5, 1.0)
            if throttle_scaled >= best_steering_throttle:
                throttle_scaled = 1.0 - abs(steering_scaled)
            else:
                throttle_scaled = abs(steering_scaled) + lower_throttle_limit
        else:
            # prioritise throttle over steering
            throttle_scaled *= _linear_interpolate(fair_scaler, 1.0, 0.5 - str_thr_mix, 0.0, 0.5)
            steering_sign = 1.0 if steering_scaled > 0 else -1.0
            if throttle_scaled >= best_steering_throttle:
                steering_scaled = (1.0 - throttle_scaled) * steering_sign
            else:
                steering_scaled = (throttle_scaled - lower_throttle_limit) * steering_sign

    motor_left = throttle_scaled + steering_scaled
    motor_right = throttle_scaled - steering_scaled
    if motor_right < 0:
        motor_right *= thrust_asym
    if motor_left < 0:
        motor_left *= thrust_asym
    return SkidOutputs(clip(motor_left), clip(motor_right))


def _linear_interpolate(
    low_output: float, high_output: float, x: float, x_low: float, x_high: float
) -> float:
    """AP_Math ``linear_interpolate``: output between two points, clamped at the ends."""
    if x <= x_low:
        return low_output
    if x >= x_high:
        return high_output
    p = (x - x_low) / (x_high - x_low)
    return low_output + p * (high_output - low_output)


def thruster_force(vessel: VesselModel, output: float) -> float:
    """Thrust of one skid thruster (N) for a motor output in [-1, 1]."""
    out = clip(output)
    return out * (vessel.thrust_fwd_max_n if out >= 0 else vessel.thrust_rev_max_n)


def skid_tau(vessel: VesselModel, outputs: SkidOutputs) -> Tau:
    """(A4): body force and moment of the two thrusters."""
    f_left = thruster_force(vessel, outputs.left)
    f_right = thruster_force(vessel, outputs.right)
    return Tau(f_left + f_right, (f_left - f_right) * vessel.thruster_y_m)


def denormalise(
    vessel: VesselModel,
    throttle: float,
    steering: float,
    asymmetry: float | None = None,
    steering_throttle_mix: float = 0.5,
    u: float = 0.0,
) -> Tau:
    """The thrust the vessel produces for a normalised command (the inverse of :func:`normalise`).

    ``abstract`` / ``steer-throttle``: tau = full_scale * value. ``skid``: mixer (A4), with
    ``asymmetry`` defaulting to :func:`thrust_asymmetry`. ``rudder``: (R1) at the surge speed
    ``u`` (m/s), without the floor: no moment at rest.
    """
    thr, steer = clip(throttle), clip(steering)
    if vessel.propulsion == "rudder":
        f = vessel.thrust_fwd_max_n if thr >= 0 else vessel.thrust_rev_max_n
        return Tau(f * thr, rudder_dynamic_pressure(vessel, u, floor=False) * steer)
    if vessel.propulsion == "skid":
        asym = thrust_asymmetry(vessel) if asymmetry is None else asymmetry
        return skid_tau(vessel, skid_mix(thr, steer, asym, steering_throttle_mix))
    return Tau(vessel.full_scale_tau_u * thr, vessel.full_scale_tau_r * steer)


# --- (A2), (A3) RC PWM -------------------------------------------------------------------------


def normalised_to_pwm(value: float, dead_zone: float = 0.0) -> int:
    """(A2): 1500 + 500 value, rounded to whole microseconds, within 1000..2000.

    With the channel's dead zone dz (RCn_DZ, us; Rover's default is 30 on ch1 and ch3) a
    non-zero value is moved out of it, the inverse of (A3)::

        pwm = 1500 + sign(value) (dz + (500 - dz) |value|)                                 (A2')

    so that Rover reads back ``value`` instead of 0 for |value| < dz/500 and (|value| 500 - dz)
    / (500 - dz) above it (measured on ArduPilot's motorboat: a 30 us dead zone swallowed
    every steering command below 6 % of full, and the yaw loop limit-cycled through it).
    """
    v = clip(value)
    if dead_zone > 0.0 and v != 0.0:
        mag = dead_zone + (PWM_HALF_RANGE - dead_zone) * abs(v)
        return round(PWM_NEUTRAL + math.copysign(mag, v))
    return round(PWM_NEUTRAL + PWM_HALF_RANGE * v)


def pwm_to_normalised(
    pwm: float,
    radio_min: float = PWM_MIN,
    radio_trim: float = PWM_NEUTRAL,
    radio_max: float = PWM_MAX,
    dead_zone: float = 0.0,
) -> float:
    """(A3): ``RC_Channel::pwm_to_angle_dz_trim`` divided by its full scale, in [-1, 1].

    The SITL's defaults (1000/1500/2000, dead zone 0) make it the exact inverse of
    :func:`normalised_to_pwm` up to 1 us quantisation.
    """
    r_in = clip(pwm, radio_min, radio_max)
    trim_high = radio_trim + dead_zone
    trim_low = radio_trim - dead_zone
    if r_in > trim_high and radio_max != trim_high:
        return clip((r_in - trim_high) / (radio_max - trim_high))
    if r_in < trim_low and trim_low != radio_min:
        return clip((r_in - trim_low) / (trim_low - radio_min))
    return 0.0


ROVER_STEERING_HIGH_IN = 4500  # channel_steer->set_angle(SERVO_MAX): control_in in +-4500
ROVER_THROTTLE_HIGH_IN = 100  # channel_throttle->set_angle(100): control_in in whole percent


def rover_control_in(
    pwm: float,
    high_in: int,
    radio_min: int = PWM_MIN,
    radio_trim: int = PWM_NEUTRAL,
    radio_max: int = PWM_MAX,
    dead_zone: int = 0,
) -> int:
    """``RC_Channel::pwm_to_angle_dz_trim`` in its integer arithmetic (C truncation toward 0).

    Rover's MANUAL mode steers with this integer: steering in 1/4500, throttle in whole
    percent, so one throttle step is 1 % of full scale (5 us).
    """
    r_in = int(clip(int(pwm), radio_min, radio_max))
    trim_high = radio_trim + dead_zone
    trim_low = radio_trim - dead_zone
    if r_in > trim_high and radio_max != trim_high:
        return _c_div(high_in * (r_in - trim_high), radio_max - trim_high)
    if r_in < trim_low and trim_low != radio_min:
        return _c_div(high_in * (r_in - trim_low), trim_low - radio_min)
    return 0


def _c_div(a: int, b: int) -> int:
    """Integer division truncating toward zero, as C does."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def normalised_to_manual_control(value: float) -> int:
    """Normalised [-1, 1] to a MANUAL_CONTROL axis (+-1000)."""
    return round(MANUAL_CONTROL_FULL * clip(value))


def manual_control_to_pwm(axis: int, radio_min: float = PWM_MIN, radio_max: float = PWM_MAX) -> int:
    """``GCS_MAVLINK::manual_override`` with Rover's offset 1000 and scale 2000.

    Returns 0 (release the channel) for INT16_MAX. Integer arithmetic as in the C++ (truncation
    toward zero of the product over 2000).
    """
    if axis == MANUAL_CONTROL_RELEASE:
        return 0
    span = int(radio_max) - int(radio_min)
    return int(radio_min) + int(span * (int(axis) + 1000) / 2000)


def pilot_steering_sign(throttle: float, pilot_steer_type: int = PILOT_STEER_DEFAULT) -> float:
    """-1 when Rover flips the pilot's steering because the throttle is negative, else +1."""
    reverses = pilot_steer_type in (PILOT_STEER_DEFAULT, PILOT_STEER_DIR_REVERSED_WHEN_REVERSING)
    return -1.0 if (reverses and throttle < 0) else 1.0


# --- whole chains ------------------------------------------------------------------------------


def tau_to_rc(
    vessel: VesselModel,
    tau_u: float,
    tau_r: float,
    pilot_steer_type: int = PILOT_STEER_DEFAULT,
    u: float = 0.0,
    dead_zones: tuple[int, int] = (0, 0),
) -> RcPwm:
    """tau -> RC ch1/ch3 PWM through (A1), (A2'), pre-compensating Rover's steering reversal.

    ``u``: the surge speed (m/s), for the rudder allocation (R1). ``dead_zones``: RC1_DZ and
    RC3_DZ of the vehicle (us), moved out of by (A2').
    """
    dz_steer, dz_thr = dead_zones
    n = normalise(vessel, tau_u, tau_r, u)
    throttle_pwm = normalised_to_pwm(n.throttle, dz_thr)
    # Rover decides on the integer throttle it reads back, so decide on the same number
    thr_in = rover_control_in(throttle_pwm, ROVER_THROTTLE_HIGH_IN, dead_zone=dz_thr)
    steer = n.steering * pilot_steering_sign(thr_in, pilot_steer_type)
    return RcPwm(normalised_to_pwm(steer, dz_steer), throttle_pwm)


def rc_to_tau(
    vessel: VesselModel,
    steering_pwm: float,
    throttle_pwm: float,
    pilot_steer_type: int = PILOT_STEER_DEFAULT,
    asymmetry: float | None = None,
    u: float = 0.0,
) -> Tau:
    """RC ch1/ch3 PWM -> tau, the way the SITL's MANUAL mode does it (without integer steps).

    The SITL additionally rounds the channel values to Rover's integer ``control_in`` (steering
    in 1/4500, throttle in whole percent); this function keeps the continuous value.
    """
    thr = pwm_to_normalised(throttle_pwm)
    thr_in = rover_control_in(throttle_pwm, ROVER_THROTTLE_HIGH_IN)  # what Rover decides on
    steer = pwm_to_normalised(steering_pwm) * pilot_steering_sign(thr_in, pilot_steer_type)
    return denormalise(vessel, thr, steer, asymmetry, u=u)


def pwm_quantum_tau(vessel: VesselModel) -> Tau:
    """The tau that one microsecond of PWM stands for: the round-trip resolution of tau_to_rc."""
    return Tau(vessel.full_scale_tau_u / PWM_HALF_RANGE, vessel.full_scale_tau_r / PWM_HALF_RANGE)
