"""Set-points as MAVLink messages, one encoder per output mode.

=================  ==============================  ===========  ==================================
output             message                         Rover mode   carries
=================  ==============================  ===========  ==================================
``manual-rc``      RC_CHANNELS_OVERRIDE ch1, ch3   MANUAL (0)   tau -> steering/throttle PWM
``manual-control`` MANUAL_CONTROL y, z             MANUAL (0)   tau -> steering/throttle +-1000
``guided-rate``    SET_POSITION_TARGET_LOCAL_NED   GUIDED (15)  u_d (vx) and r_d (yaw_rate),
                   in MAV_FRAME_BODY_NED                        body frame
=================  ==============================  ===========  ==================================

tau is turned into PWM or axis values by :mod:`usv_companion.allocation` (the same functions
the SITL uses to turn them back), and the thrust the vehicle will actually produce, after
clipping and quantisation, is returned with each message so the prediction uses what was sent.

ArduPilot's rules, cited where they are used:

* RC_CHANNELS_OVERRIDE and MANUAL_CONTROL are taken only from a GCS sysid (MAV_GCS_SYSID,
  ``libraries/GCS_MAVLink/GCS_Common.cpp`` ``handle_rc_channels_override``). For channels 1-8
  UINT16_MAX means "leave alone" and 0 means "release to the RC radio" (``set_override(i, 0)``);
  for 9-18 both 0 and UINT16_MAX mean "leave alone".
* Rover reads MANUAL_CONTROL ``y`` as steering and ``z`` as throttle, both +-1000
  (``Rover/GCS_MAVLink_Rover.cpp`` ``handle_manual_control_axes``); INT16_MAX releases an axis.
* SET_POSITION_TARGET_LOCAL_NED in GUIDED with position, acceleration and yaw ignored and
  velocity and yaw rate given calls ``set_desired_turn_rate_and_speed`` with the speed
  ``|(vx, vy)|`` signed by vx and the turn rate ``yaw_rate`` (``Rover/GCS_MAVLink_Rover.cpp``
  ``handle_set_position_target_local_ned``). Acceleration must be flagged ignored or Rover
  drops the message.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from .. import allocation
from ..vessel import VesselModel
from .link import MAVMessage, mavlink2

UINT16_MAX = 65535
INT16_MAX = 32767
OUTPUT_MODES: tuple[str, ...] = ("manual-rc", "manual-control", "guided-rate")

# Velocity + yaw rate only (Rover: set_desired_turn_rate_and_speed).
GUIDED_RATE_TYPE_MASK = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
)


@dataclass(frozen=True)
class OutputSpec:
    """What an output mode needs from the vehicle."""

    name: str
    mode: int  # Rover custom mode number the vehicle must be in
    mode_name: str
    needs_gcs_sysid: bool  # ArduPilot takes it only from MAV_GCS_SYSID
    knows_tau: bool  # the daemon knows the thrust it commands (for the model prediction)


OUTPUTS: dict[str, OutputSpec] = {
    "manual-rc": OutputSpec("manual-rc", mavlink2.ROVER_MODE_MANUAL, "MANUAL", True, True),
    "manual-control": OutputSpec(
        "manual-control", mavlink2.ROVER_MODE_MANUAL, "MANUAL", True, True
    ),
    "guided-rate": OutputSpec("guided-rate", mavlink2.ROVER_MODE_GUIDED, "GUIDED", False, False),
}

ROVER_MODE_NAMES: dict[int, str] = {
    mavlink2.ROVER_MODE_MANUAL: "MANUAL",
    mavlink2.ROVER_MODE_ACRO: "ACRO",
    mavlink2.ROVER_MODE_STEERING: "STEERING",
    mavlink2.ROVER_MODE_HOLD: "HOLD",
    mavlink2.ROVER_MODE_LOITER: "LOITER",
    mavlink2.ROVER_MODE_FOLLOW: "FOLLOW",
    mavlink2.ROVER_MODE_SIMPLE: "SIMPLE",
    mavlink2.ROVER_MODE_DOCK: "DOCK",
    mavlink2.ROVER_MODE_CIRCLE: "CIRCLE",
    mavlink2.ROVER_MODE_AUTO: "AUTO",
    mavlink2.ROVER_MODE_RTL: "RTL",
    mavlink2.ROVER_MODE_SMART_RTL: "SMART_RTL",
    mavlink2.ROVER_MODE_GUIDED: "GUIDED",
    mavlink2.ROVER_MODE_INITIALIZING: "INITIALISING",
}


def mode_name(custom_mode: int) -> str:
    return ROVER_MODE_NAMES.get(custom_mode, f"mode {custom_mode}")


class Setpoint(NamedTuple):
    """A message to send and the thrust it will produce (None when the autopilot decides)."""

    msg: MAVMessage
    tau_u: float | None  # N
    tau_r: float | None  # N m
    neutral: bool = False


def rc_override(
    target_system: int, target_component: int, steering_pwm: int, throttle_pwm: int
) -> MAVMessage:
    """RC_CHANNELS_OVERRIDE with ch1 and ch3 set and every other channel left alone."""
    chans = [UINT16_MAX] * 8
    chans[allocation.RC_CHANNEL_STEERING - 1] = int(steering_pwm)
    chans[allocation.RC_CHANNEL_THROTTLE - 1] = int(throttle_pwm)
    return mavlink2.MAVLink_rc_channels_override_message(target_system, target_component, *chans)


def rc_release(target_system: int, target_component: int) -> MAVMessage:
    """Give ch1 and ch3 back to the RC radio at once (0 = release, GCS_Common.cpp)."""
    return rc_override(target_system, target_component, 0, 0)


def manual_control(target_system: int, steering: int, throttle: int) -> MAVMessage:
    """MANUAL_CONTROL with y (steering) and z (throttle); x and r are unused by Rover."""
    return mavlink2.MAVLink_manual_control_message(
        target_system, INT16_MAX, int(steering), int(throttle), INT16_MAX, 0
    )


def body_rate_target(
    target_system: int, target_component: int, time_boot_ms: int, u_d: float, r_d: float
) -> MAVMessage:
    """SET_POSITION_TARGET_LOCAL_NED, MAV_FRAME_BODY_NED: forward speed u_d and yaw rate r_d."""
    return mavlink2.MAVLink_set_position_target_local_ned_message(
        int(time_boot_ms) & 0xFFFFFFFF,
        target_system,
        target_component,
        mavlink2.MAV_FRAME_BODY_NED,
        GUIDED_RATE_TYPE_MASK,
        0.0,
        0.0,
        0.0,
        float(u_d),
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        float(r_d),
    )


class SetpointEncoder:
    """Encodes the controller's output for one output mode and one vehicle."""

    def __init__(
        self,
        output: str,
        vessel: VesselModel,
        target_system: int,
        target_component: int,
        pilot_steer_type: int = allocation.PILOT_STEER_DEFAULT,
    ) -> None:
        if output not in OUTPUTS:
            raise ValueError(f"unknown output {output!r}; known: {', '.join(OUTPUT_MODES)}")
        self.spec = OUTPUTS[output]
        self.vessel = vessel
        self.target_system = target_system
        self.target_component = target_component
        self.pilot_steer_type = pilot_steer_type
        # RC1_DZ, RC3_DZ of the vehicle (us), read at start-up: non-zero commands are moved out
        # of them (allocation, A2'); (0, 0) until known
        self.dead_zones: tuple[int, int] = (0, 0)

    def command(
        self,
        tau_u: float,
        tau_r: float,
        u_d: float,
        r_d: float,
        time_boot_ms: int,
        u: float = 0.0,
    ) -> Setpoint:
        """The set-point for a control step: tau for the manual outputs, (u_d, r_d) for guided.

        ``u``: the surge speed (m/s) the rudder allocation needs (``allocation``, R1).
        """
        name = self.spec.name
        if name == "manual-rc":
            pwm = allocation.tau_to_rc(
                self.vessel, tau_u, tau_r, self.pilot_steer_type, u, self.dead_zones
            )
            applied = self._rover_manual_tau(pwm.steering_pwm, pwm.throttle_pwm, u)
            msg = rc_override(
                self.target_system, self.target_component, pwm.steering_pwm, pwm.throttle_pwm
            )
            return Setpoint(msg, applied.tau_u, applied.tau_r)
        if name == "manual-control":
            pwm = allocation.tau_to_rc(
                self.vessel, tau_u, tau_r, self.pilot_steer_type, u, self.dead_zones
            )
            steer = allocation.normalised_to_manual_control(
                allocation.pwm_to_normalised(pwm.steering_pwm)
            )
            thr = allocation.normalised_to_manual_control(
                allocation.pwm_to_normalised(pwm.throttle_pwm)
            )
            applied = self._rover_manual_tau(
                allocation.manual_control_to_pwm(steer), allocation.manual_control_to_pwm(thr), u
            )
            return Setpoint(manual_control(self.target_system, steer, thr), *applied_pair(applied))
        return Setpoint(
            body_rate_target(self.target_system, self.target_component, time_boot_ms, u_d, r_d),
            None,
            None,
        )

    def _rover_manual_tau(
        self, steering_pwm: int, throttle_pwm: int, u: float = 0.0
    ) -> allocation.Tau:
        """The thrust Rover's MANUAL mode makes of two channels: it reads them as integers,
        throttle in whole percent and steering in 1/4500 (``RC_Channel::pwm_to_angle_dz_trim``),
        flips the steering when backing (PILOT_STEER_TYPE 0), then mixes."""
        dz_steer, dz_thr = self.dead_zones
        thr_in = allocation.rover_control_in(
            throttle_pwm, allocation.ROVER_THROTTLE_HIGH_IN, dead_zone=dz_thr
        )
        str_in = allocation.rover_control_in(
            steering_pwm, allocation.ROVER_STEERING_HIGH_IN, dead_zone=dz_steer
        )
        sign = allocation.pilot_steering_sign(thr_in, self.pilot_steer_type)
        return allocation.denormalise(
            self.vessel,
            thr_in / allocation.ROVER_THROTTLE_HIGH_IN,
            sign * str_in / allocation.ROVER_STEERING_HIGH_IN,
            u=u,
        )

    def neutral(self, time_boot_ms: int) -> Setpoint:
        """No thrust: PWM 1500 on both channels, axes 0, or zero speed and turn rate."""
        name = self.spec.name
        if name == "manual-rc":
            n = allocation.PWM_NEUTRAL
            msg = rc_override(self.target_system, self.target_component, n, n)
            return Setpoint(msg, 0.0, 0.0, neutral=True)
        if name == "manual-control":
            return Setpoint(manual_control(self.target_system, 0, 0), 0.0, 0.0, neutral=True)
        msg = body_rate_target(self.target_system, self.target_component, time_boot_ms, 0.0, 0.0)
        return Setpoint(msg, None, None, neutral=True)

    def release(self) -> MAVMessage | None:
        """A message that hands the controls back to the operator at once (None if not needed).

        Without it the vehicle would keep the last override for RC_OVERRIDE_TIME.
        """
        name = self.spec.name
        if name == "manual-rc":
            return rc_release(self.target_system, self.target_component)
        if name == "manual-control":
            return manual_control(self.target_system, INT16_MAX, INT16_MAX)
        return None


def applied_pair(tau: allocation.Tau) -> tuple[float, float]:
    return tau.tau_u, tau.tau_r


def is_neutral(msg: MAVMessage, tol_pwm: int = 0) -> bool:
    """True when a set-point message commands no thrust (used by tests and the log)."""
    mtype = msg.get_type()
    if mtype == "RC_CHANNELS_OVERRIDE":
        n = allocation.PWM_NEUTRAL
        return abs(msg.chan1_raw - n) <= tol_pwm and abs(msg.chan3_raw - n) <= tol_pwm
    if mtype == "MANUAL_CONTROL":
        return msg.y == 0 and msg.z == 0
    if mtype == "SET_POSITION_TARGET_LOCAL_NED":
        return msg.vx == 0.0 and msg.yaw_rate == 0.0
    return False
