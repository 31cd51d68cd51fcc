"""What ArduPilot Rover (boat frame) does between the MAVLink messages and the motors.

Pure logic, driven by simulated time ``now`` (s): no sockets, no clocks. The server decodes
messages and calls the ``handle_*`` methods; every loop tick it calls :meth:`Autopilot.update`
with the measured navigation state and gets the motor outputs back.

Behaviour mirrored from ArduPilot (files are in the ArduPilot/ardupilot repository):

* Modes: Rover's custom mode numbers, taken from the dialect's ``ROVER_MODE`` enum (the one
  source of mode numbers in this project). The SITL implements MANUAL, HOLD and GUIDED; asking
  for another Rover mode fails as a mode change that the vehicle refuses (MAV_RESULT_FAILED,
  ``GCS_Common.cpp`` ``_set_mode_common``).
* Arming: ``MAV_CMD_COMPONENT_ARM_DISARM`` (``GCS_Common.cpp``
  ``handle_command_component_arm_disarm``); already armed/disarmed is ACCEPTED. Disarmed: the
  throttle outputs sit at trim, so no thrust (``AP_MotorsUGV.cpp`` ``output_regular`` /
  ``output_skid_steering``).
* RC_CHANNELS_OVERRIDE (``GCS_Common.cpp`` ``handle_rc_channels_override``): only from a GCS
  sysid (MAV_GCS_SYSID, or the range up to MAV_GCS_SYSID_HI, ``GCS.cpp``); channels 1-8:
  UINT16_MAX = ignore the field, 0 = release the channel (back to the radio, which in the SITL
  is trim); channels 9-16: 0 and UINT16_MAX = ignore, UINT16_MAX-1 = release. An override
  lapses after RC_OVERRIDE_TIME s (0 disables overrides, negative never lapses).
* MANUAL_CONTROL (``GCS_Common.cpp`` ``handle_manual_control``, ``Rover/GCS_MAVLink_Rover.cpp``
  ``handle_manual_control_axes``): same sysid rule, ``target`` must be this vehicle, ``y`` steers
  and ``z`` throttles, each mapped as ``min + (max - min) (v + 1000) / 2000`` into an override;
  INT16_MAX releases the axis.
* MANUAL mode: channels are read as Rover's integer ``control_in`` (steering +-4500, throttle
  +-100 %), and PILOT_STEER_TYPE 0 (default) reverses the steering when the throttle is negative
  (``Rover/mode.cpp`` ``get_pilot_input``).
* GUIDED (``Rover/GCS_MAVLink_Rover.cpp`` ``handle_set_position_target_local_ned``,
  ``handle_set_attitude_target``; ``Rover/mode_guided.cpp``): targets are turn rate + speed,
  heading + speed, or a location; speed and turn-rate targets lapse after GUID_TIMEOUT (3 s)
  with "target not received last 3.0 secs, stopping". The boat then stops (ArduPilot's boats
  loiter instead; this SITL stops, so the timeout is visible as a stop).
* HOLD: no thrust.

The inner loops imitate Rover's ``AR_AttitudeControl``: a speed controller (feed-forward from
CRUISE_SPEED / CRUISE_THROTTLE + PI, acceleration limited by ATC_ACCEL_MAX / ATC_DECEL_MAX) and a
turn-rate controller (FF + PI, limited by ATC_STR_RAT_MAX and ATC_STR_ACC_MAX), with a heading
P loop (ATC_STR_ANG_P) on top for heading targets. Their default gains are derived from the
vessel profile (the hull a real operator would have tuned them for); see :func:`default_params`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from usv_companion import allocation
from usv_companion.vessel import VesselModel

# --- mode numbers: one source, the dialect's ROVER_MODE enum --------------------------------------


def _rover_mode_names() -> dict[int, str]:
    """Rover's mode numbers and names, as ``pymavlink.mavutil.mode_mapping_rover`` gives them
    (tests/test_sitl_units.py checks they are equal). They are read from the dialect rather than
    from mavutil, whose import loads every dialect (about 0.1 s of CPU per usv-sitl start).
    mavutil spells mode 16 INITIALISING, and still names mode 2, LEARNING, which Rover
    dropped (``Rover/mode.h`` ``Mode::Number``) and the dialect no longer lists."""
    names = {
        num: entry.name.removeprefix("ROVER_MODE_")
        for num, entry in mavlink.enums["ROVER_MODE"].items()
        if not entry.name.endswith("_ENUM_END")
    }
    names[mavlink.ROVER_MODE_INITIALIZING] = "INITIALISING"
    names[2] = "LEARNING"
    return dict(sorted(names.items()))


MODE_NAMES: dict[int, str] = _rover_mode_names()
MODE_NUMBERS: dict[str, int] = {name: num for num, name in MODE_NAMES.items()}
MANUAL = MODE_NUMBERS["MANUAL"]
HOLD = MODE_NUMBERS["HOLD"]
GUIDED = MODE_NUMBERS["GUIDED"]
INITIALISING = MODE_NUMBERS["INITIALISING"]
SUPPORTED_MODES: frozenset[int] = frozenset({MANUAL, HOLD, GUIDED})

UINT16_MAX = 65535
SEVERITY_WARNING = 4  # MAV_SEVERITY_WARNING
SEVERITY_INFO = 6  # MAV_SEVERITY_INFO
# AR_ATTCONTROL_STEER_RATE_P, libraries/AR_Motors/AR_AttitudeControl.cpp: the floor of the
# derived turn-rate P gain (see default_params)
ARDUPILOT_STEER_RATE_P = 0.2

# --- parameters --------------------------------------------------------------------------------


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default, range, float or int, and whether PARAM_SET may change it."""

    name: str
    default: float
    low: float
    high: float
    is_int: bool = False
    read_only: bool = False
    doc: str = ""


class ParamError(ValueError):
    """A PARAM_SET that cannot be applied; the message names the parameter."""


@dataclass
class ParamStore:
    """Named parameters in registration order, with change callbacks.

    Names follow ArduPilot's (at most 16 characters). Values are floats; integer parameters are
    rounded on set.
    """

    _specs: dict[str, ParamSpec] = field(default_factory=dict)
    _values: dict[str, float] = field(default_factory=dict)
    _callbacks: dict[str, Callable[[float], None]] = field(default_factory=dict)

    def add(self, spec: ParamSpec, on_change: Callable[[float], None] | None = None) -> None:
        if len(spec.name) > 16:
            raise ValueError(f"parameter name {spec.name!r} is longer than 16 characters")
        self._specs[spec.name] = spec
        self._values[spec.name] = float(spec.default)
        if on_change is not None:
            self._callbacks[spec.name] = on_change

    def on_change(self, name: str, callback: Callable[[float], None]) -> None:
        """Call ``callback(value)`` after every successful set of ``name``."""
        self._callbacks[name] = callback

    def __contains__(self, name: str) -> bool:
        return name in self._specs

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def names(self) -> list[str]:
        return list(self._specs)

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def index(self, name: str) -> int:
        return list(self._specs).index(name)

    def set(self, name: str, value: float, *, force: bool = False) -> float:
        """Set a value, checking read-only, finiteness and range; returns the stored value."""
        if name not in self._specs:
            raise ParamError(f"unknown parameter {name!r}")
        spec = self._specs[name]
        if spec.read_only and not force:
            raise ParamError(f"parameter {name} is read-only")
        if not math.isfinite(value):
            raise ParamError(f"parameter {name}: value {value!r} is not finite")
        if spec.is_int:
            value = float(round(value))
        if not spec.low <= value <= spec.high:
            raise ParamError(
                f"parameter {name}: {value:g} is outside [{spec.low:g}, {spec.high:g}]"
            )
        self._values[name] = value
        callback = self._callbacks.get(name)
        if callback is not None:
            callback(value)
        return value


def default_params(vessel: VesselModel) -> list[ParamSpec]:
    """The autopilot's parameters, with gains derived from the hull.

    Speed loop: feed-forward ``throttle = speed / CRUISE_SPEED * CRUISE_THROTTLE/100`` is exact
    for the linear damping when CRUISE_SPEED is the steady speed at CRUISE_THROTTLE (50 %):
    ``CRUISE_SPEED = 0.5 full_scale_tau_u / d11``. P places the closed-loop pole at 2 rad/s
    (``m11 * 2 / full_scale_tau_u``), I = P / 2 (1/s). Turn-rate loop: FF = d33 /
    full_scale_tau_r per rad/s (exact in steady turns), P places the pole at 4 rad/s
    (``m33 * 4 / full_scale_tau_r``) but is never below ArduPilot's own default
    ``AR_ATTCONTROL_STEER_RATE_P`` = 0.2 (``libraries/AR_Motors/AR_AttitudeControl.cpp``), I = P.

    Why the floor: the pole placement sees the yaw equation alone (m33 r' = tau_r - d33 r) and
    ignores the Munk moment (m11 - m22) u v of eq. (2). With the sway it drives (steady
    v = -m11 u r / d22) the yaw damping is d33 - (m22 - m11) m11 u^2 / d22, negative at speed
    for any hull with m22 > m11. CyberShip II's m33 = 2.8 kg m^2 gives P = 0.028 (11 N m per
    rad/s): at 2 m/s the hull's -48 N m s overpowers it, the rate loop loses the boat and it
    spins at ~2.8 rad/s whatever r_d is (issue 14 item 4: guided-rate on Case 2 circled near
    its start). 0.2 (80 N m per rad/s) holds it up to the paper's 5 m/s, with the integrator.
    """
    cruise_speed = 0.5 * vessel.full_scale_tau_u / vessel.d11
    speed_p = vessel.m11 * 2.0 / vessel.full_scale_tau_u
    rate_p = max(vessel.m33 * 4.0 / vessel.full_scale_tau_r, ARDUPILOT_STEER_RATE_P)
    rate_ff = vessel.d33 / vessel.full_scale_tau_r
    asym = allocation.thrust_asymmetry(vessel)
    servo1, servo3 = (73, 74) if vessel.propulsion == "skid" else (26, 70)
    return [
        ParamSpec("FRAME_CLASS", 2, 0, 3, is_int=True, read_only=True, doc="2 = boat"),
        ParamSpec("MAV_SYSID", 1, 1, 255, is_int=True, read_only=True, doc="this vehicle"),
        ParamSpec("MAV_GCS_SYSID", 255, 1, 255, is_int=True, doc="accepted GCS sysid"),
        ParamSpec("MAV_GCS_SYSID_HI", 0, 0, 255, is_int=True, doc="GCS sysid range top"),
        ParamSpec("RC_OVERRIDE_TIME", 3.0, -1.0, 120.0, doc="override timeout (s)"),
        ParamSpec("WP_SPEED", 2.0, 0.0, 100.0, doc="default speed (m/s)"),
        ParamSpec("WP_RADIUS", 2.0, 0.0, 1000.0, doc="waypoint radius (m)"),
        ParamSpec("GUID_TIMEOUT", 3.0, 0.1, 60.0, doc="guided target timeout (s)"),
        ParamSpec("PILOT_STEER_TYPE", 0, 0, 3, is_int=True, doc="0 reverses when backing"),
        ParamSpec("RC1_MIN", 1000, 800, 2200, is_int=True),
        ParamSpec("RC1_TRIM", 1500, 800, 2200, is_int=True),
        ParamSpec("RC1_MAX", 2000, 800, 2200, is_int=True),
        ParamSpec("RC1_DZ", 0, 0, 200, is_int=True),
        ParamSpec("RC3_MIN", 1000, 800, 2200, is_int=True),
        ParamSpec("RC3_TRIM", 1500, 800, 2200, is_int=True),
        ParamSpec("RC3_MAX", 2000, 800, 2200, is_int=True),
        ParamSpec("RC3_DZ", 0, 0, 200, is_int=True),
        # the outputs' functions as ArduPilot's (SRV_Channel.h): skid 73/74, else 26/70
        ParamSpec("SERVO1_FUNCTION", servo1, 0, 200, is_int=True, doc="26 steer, 73 left"),
        ParamSpec("SERVO3_FUNCTION", servo3, 0, 200, is_int=True, doc="70 throttle, 74 right"),
        *(
            ParamSpec(f"SERVO{ch}_FUNCTION", 0, 0, 200, is_int=True, doc="0 = disabled")
            for ch in (2, *range(4, 17))
        ),
        ParamSpec("MOT_THST_ASYM", asym, 1.0, 10.0, doc="skid thrust asymmetry"),
        ParamSpec("MOT_STR_THR_MIX", 0.5, 0.2, 1.0, doc="skid steering priority"),
        ParamSpec("CRUISE_SPEED", cruise_speed, 0.01, 1000.0, doc="m/s at CRUISE_THROTTLE"),
        ParamSpec("CRUISE_THROTTLE", 50.0, 1.0, 100.0, doc="%"),
        ParamSpec("ATC_SPEED_P", speed_p, 0.0, 100.0),
        ParamSpec("ATC_SPEED_I", speed_p * 0.5, 0.0, 100.0),
        ParamSpec("ATC_ACCEL_MAX", 1.0, 0.0, 100.0, doc="m/s^2, 0 = no limit"),
        ParamSpec("ATC_DECEL_MAX", 1.0, 0.0, 100.0, doc="m/s^2, 0 = ATC_ACCEL_MAX"),
        ParamSpec("ATC_STR_RAT_P", rate_p, 0.0, 100.0),
        ParamSpec("ATC_STR_RAT_I", rate_p, 0.0, 100.0),
        ParamSpec("ATC_STR_RAT_FF", rate_ff, 0.0, 100.0),
        ParamSpec("ATC_STR_RAT_MAX", 120.0, 0.0, 1000.0, doc="deg/s, 0 = no limit"),
        ParamSpec("ATC_STR_ACC_MAX", 0.0, 0.0, 10000.0, doc="deg/s^2, 0 = no limit"),
        ParamSpec("ATC_STR_ANG_P", 2.0, 0.0, 100.0, doc="heading error to rate (1/s)"),
    ]


# --- navigation input and outputs --------------------------------------------------------------


@dataclass(frozen=True)
class NavInput:
    """What the autopilot's estimator knows (already with sensor noise)."""

    north: float  # m
    east: float  # m
    psi: float  # rad
    r: float  # rad/s
    forward_speed: float  # ground velocity along the heading (m/s)


@dataclass(frozen=True)
class MotorOutputs:
    """What the motors library sends: servo 1 and 3 as normalised [-1, 1] (0 = trim).

    Regular (abstract, steer-throttle) frames: servo1 steering, servo3 throttle. Skid frames:
    servo1 left throttle (SERVO1_FUNCTION 73), servo3 right throttle (74).
    """

    servo1: float
    servo3: float
    throttle: float  # what the motors library was asked for, [-1, 1]
    steering: float  # [-1, 1]


@dataclass
class _PI:
    """Proportional-integral with feed-forward and clamped integrator (anti-windup)."""

    integrator: float = 0.0

    def run(self, error: float, ff: float, p: float, i: float, dt: float, limit: float) -> float:
        out = ff + p * error + self.integrator
        # integrate only when not pushing further into saturation
        if not ((out >= limit and error > 0) or (out <= -limit and error < 0)):
            self.integrator += i * error * dt
            self.integrator = max(-limit, min(limit, self.integrator))
        return max(-limit, min(limit, ff + p * error + self.integrator))

    def reset(self) -> None:
        self.integrator = 0.0


@functools.cache
def _rc_names(ch: int) -> tuple[str, str, str, str]:
    """The names of channel ``ch``'s RCn_MIN, RCn_TRIM, RCn_MAX and RCn_DZ (made once)."""
    return f"RC{ch}_MIN", f"RC{ch}_TRIM", f"RC{ch}_MAX", f"RC{ch}_DZ"


@dataclass
class _Override:
    value: int = 0  # 0 = no override
    time: float = -math.inf


GUIDED_STOP = "stop"
GUIDED_TURN_RATE = "turn_rate_and_speed"
GUIDED_HEADING = "heading_and_speed"
GUIDED_LOCATION = "location"


@dataclass
class Autopilot:
    """Modes, arming, pilot inputs and GUIDED loops of one Rover boat.

    ``events`` collects (severity, text) STATUSTEXTs for the server to send.
    """

    vessel: VesselModel
    params: ParamStore
    sysid: int = 1
    mode: int = MANUAL
    armed: bool = False
    events: list[tuple[int, str]] = field(default_factory=list)
    _overrides: dict[int, _Override] = field(default_factory=dict)
    _guided: str = GUIDED_STOP
    _target_speed: float = 0.0
    _target_rate: float = 0.0
    _target_yaw: float = 0.0
    _target_ne: tuple[float, float] = (0.0, 0.0)
    _target_time: float = -math.inf
    _have_target: bool = False
    _speed_cmd: float = 0.0  # acceleration-limited speed set-point (m/s)
    _rate_cmd: float = 0.0  # acceleration-limited turn-rate set-point (rad/s)
    _speed_pi: _PI = field(default_factory=_PI)
    _rate_pi: _PI = field(default_factory=_PI)
    last: MotorOutputs = field(default_factory=lambda: MotorOutputs(0.0, 0.0, 0.0, 0.0))

    # --- identity, modes, arming ---------------------------------------------------------------

    def is_gcs(self, sysid: int) -> bool:
        """``GCS::sysid_is_gcs``: MAV_GCS_SYSID, or the range up to MAV_GCS_SYSID_HI."""
        low = int(self.params["MAV_GCS_SYSID"])
        high = int(self.params["MAV_GCS_SYSID_HI"])
        if high < low:
            return sysid == low
        return low <= sysid <= high

    def set_mode(self, mode: int, now: float) -> bool:
        """Change mode; False (refused) for modes this SITL does not fly or that Rover lacks."""
        if mode not in SUPPORTED_MODES:
            name = MODE_NAMES.get(mode, str(mode))
            self.events.append((SEVERITY_WARNING, f"Mode change to {name} not supported"))
            return False
        if mode != self.mode:
            self.mode = mode
            self._reset_loops()
            if mode == GUIDED:
                self._guided = GUIDED_STOP
                self._have_target = False
        return True

    def arm(self, now: float) -> bool:
        if not self.armed:
            self.armed = True
            self._reset_loops()
            self.events.append((SEVERITY_INFO, "Throttle armed"))
        return True

    def disarm(self, now: float) -> bool:
        if self.armed:
            self.armed = False
            self.events.append((SEVERITY_INFO, "Throttle disarmed"))
        return True

    def _reset_loops(self) -> None:
        self._speed_pi.reset()
        self._rate_pi.reset()
        self._speed_cmd = 0.0
        self._rate_cmd = 0.0

    # --- pilot inputs --------------------------------------------------------------------------

    def handle_rc_override(self, sysid: int, channels: list[int], now: float) -> bool:
        """RC_CHANNELS_OVERRIDE, ch1..16 (``channels[0]`` is ch1). False if not from a GCS."""
        if not self.is_gcs(sysid):
            return False
        for i, value in enumerate(channels[:16]):
            ch = i + 1
            if ch <= 8:
                if value == UINT16_MAX:
                    continue
                self._set_override(ch, value, now)
            else:
                if value in (0, UINT16_MAX):
                    continue
                self._set_override(ch, 0 if value == UINT16_MAX - 1 else value, now)
        return True

    def handle_manual_control(self, sysid: int, target: int, y: int, z: int, now: float) -> bool:
        """MANUAL_CONTROL: y steering, z throttle. False if not from a GCS or not aimed at us."""
        if not self.is_gcs(sysid) or target != self.sysid:
            return False
        for ch, axis in ((allocation.RC_CHANNEL_STEERING, y), (allocation.RC_CHANNEL_THROTTLE, z)):
            lo, hi = self.params[f"RC{ch}_MIN"], self.params[f"RC{ch}_MAX"]
            self._set_override(ch, allocation.manual_control_to_pwm(axis, lo, hi), now)
        return True

    def _set_override(self, ch: int, value: int, now: float) -> None:
        if self.params["RC_OVERRIDE_TIME"] == 0:
            return  # overrides disabled (RC_Channels::gcs_overrides_enabled)
        ov = self._overrides.get(ch)
        if ov is None:  # (not setdefault: that would build an _Override every call)
            ov = self._overrides[ch] = _Override()
        ov.value = int(value)
        ov.time = now

    def channel_pwm(self, ch: int, now: float) -> int:
        """radio_in of a channel: the live override, else trim (the SITL has no RC receiver)."""
        ov = self._overrides.get(ch)
        timeout = self.params["RC_OVERRIDE_TIME"]
        trim_name = _rc_names(ch)[1]
        trim = int(self.params[trim_name]) if trim_name in self.params else 1500
        if ov is None or ov.value == 0 or timeout == 0:
            return trim
        if timeout > 0 and now - ov.time >= timeout:
            return trim
        return ov.value

    def _control_in(self, ch: int, high_in: int, now: float) -> int:
        p = self.params
        rc_min, rc_trim, rc_max, rc_dz = _rc_names(ch)
        return allocation.rover_control_in(
            self.channel_pwm(ch, now),
            high_in,
            int(p[rc_min]),
            int(p[rc_trim]),
            int(p[rc_max]),
            int(p[rc_dz]),
        )

    # --- GUIDED targets --------------------------------------------------------------------------

    def in_guided(self) -> bool:
        return self.mode == GUIDED

    def guided_turn_rate_and_speed(self, rate: float, speed: float, now: float) -> None:
        """``ModeGuided::set_desired_turn_rate_and_speed`` (rad/s, m/s)."""
        self._guided = GUIDED_TURN_RATE
        self._target_rate, self._target_speed = rate, speed
        self._target_time, self._have_target = now, True

    def guided_heading_and_speed(self, yaw: float, speed: float, now: float) -> None:
        """``ModeGuided::set_desired_heading_and_speed`` (rad, m/s)."""
        self._guided = GUIDED_HEADING
        self._target_yaw, self._target_speed = yaw, speed
        self._target_time, self._have_target = now, True

    def guided_location(self, north: float, east: float, now: float) -> None:
        """``ModeGuided::set_desired_location`` in the local frame (m); speed WP_SPEED."""
        self._guided = GUIDED_LOCATION
        self._target_ne = (north, east)
        self._have_target = True

    @property
    def guided_submode(self) -> str:
        return self._guided

    # --- the loop --------------------------------------------------------------------------------

    def update(self, now: float, dt: float, nav: NavInput) -> MotorOutputs:
        """One autopilot tick: mode logic, inner loops, motor mixing."""
        throttle, steering = 0.0, 0.0
        if self.mode == MANUAL:
            throttle, steering = self._manual(now)
        elif self.mode == GUIDED:
            throttle, steering = self._guided_update(now, dt, nav)
        # HOLD (and anything else): no thrust
        self.last = self._motors(throttle, steering)
        return self.last

    def _manual(self, now: float) -> tuple[float, float]:
        thr_in = self._control_in(allocation.RC_CHANNEL_THROTTLE, 100, now)
        str_in = self._control_in(allocation.RC_CHANNEL_STEERING, 4500, now)
        sign = allocation.pilot_steering_sign(thr_in, int(self.params["PILOT_STEER_TYPE"]))
        return thr_in / 100.0, sign * str_in / 4500.0

    def _guided_update(self, now: float, dt: float, nav: NavInput) -> tuple[float, float]:
        timeout = self.params["GUID_TIMEOUT"]
        if (
            self._have_target
            and self._guided in (GUIDED_TURN_RATE, GUIDED_HEADING)
            and now - self._target_time > timeout
        ):
            self.events.append(
                (SEVERITY_WARNING, f"target not received last {timeout:.1f} secs, stopping")
            )
            self._have_target = False
            self._guided = GUIDED_STOP
        if self._guided == GUIDED_TURN_RATE:
            return self._speed_loop(self._target_speed, nav, dt), self._rate_loop(
                self._target_rate, nav, dt
            )
        if self._guided == GUIDED_HEADING:
            return self._speed_loop(self._target_speed, nav, dt), self._heading_loop(
                self._target_yaw, nav, dt
            )
        if self._guided == GUIDED_LOCATION:
            dn, de = self._target_ne[0] - nav.north, self._target_ne[1] - nav.east
            dist = math.hypot(dn, de)
            if dist <= max(self.params["WP_RADIUS"], 0.1):
                self._guided = GUIDED_STOP
            else:
                # slow down on approach: v^2 = 2 a d, within WP_SPEED
                decel = self.params["ATC_DECEL_MAX"] or self.params["ATC_ACCEL_MAX"] or 1.0
                speed = min(self.params["WP_SPEED"], math.sqrt(2.0 * decel * dist))
                return self._speed_loop(speed, nav, dt), self._heading_loop(
                    math.atan2(de, dn), nav, dt
                )
        return self._stop(nav, dt)

    def _stop(self, nav: NavInput, dt: float) -> tuple[float, float]:
        """``stop_vehicle``: brake with the speed controller, then zero output."""
        if abs(nav.forward_speed) < 0.1 and abs(self._speed_cmd) < 0.1:
            self._reset_loops()
            return 0.0, 0.0
        return self._speed_loop(0.0, nav, dt), 0.0

    def _speed_loop(self, target: float, nav: NavInput, dt: float) -> float:
        p = self.params
        accel = p["ATC_ACCEL_MAX"]
        decel = p["ATC_DECEL_MAX"] or accel
        delta = target - self._speed_cmd
        speeding_up = abs(target) > abs(self._speed_cmd) and target * self._speed_cmd >= 0
        limit = accel if speeding_up else decel
        if limit > 0:
            delta = max(-limit * dt, min(limit * dt, delta))
        self._speed_cmd += delta
        ff = self._speed_cmd / p["CRUISE_SPEED"] * p["CRUISE_THROTTLE"] / 100.0
        error = self._speed_cmd - nav.forward_speed
        return self._speed_pi.run(error, ff, p["ATC_SPEED_P"], p["ATC_SPEED_I"], dt, 1.0)

    def _rate_loop(self, target: float, nav: NavInput, dt: float) -> float:
        p = self.params
        rate_max = math.radians(p["ATC_STR_RAT_MAX"])
        if rate_max > 0:
            target = max(-rate_max, min(rate_max, target))
        acc_max = math.radians(p["ATC_STR_ACC_MAX"])
        delta = target - self._rate_cmd
        if acc_max > 0:
            delta = max(-acc_max * dt, min(acc_max * dt, delta))
        self._rate_cmd += delta
        error = self._rate_cmd - nav.r
        ff = p["ATC_STR_RAT_FF"] * self._rate_cmd
        return self._rate_pi.run(error, ff, p["ATC_STR_RAT_P"], p["ATC_STR_RAT_I"], dt, 1.0)

    def _heading_loop(self, yaw: float, nav: NavInput, dt: float) -> float:
        err = (yaw - nav.psi + math.pi) % (2.0 * math.pi) - math.pi
        return self._rate_loop(self.params["ATC_STR_ANG_P"] * err, nav, dt)

    def _motors(self, throttle: float, steering: float) -> MotorOutputs:
        """``AP_MotorsUGV::output``: regular or skid outputs; disarmed throttle at trim."""
        throttle = allocation.clip(throttle)
        steering = allocation.clip(steering)
        if self.vessel.propulsion == "skid":
            if not self.armed:
                return MotorOutputs(0.0, 0.0, 0.0, 0.0)
            mix = allocation.skid_mix(
                throttle, steering, self.params["MOT_THST_ASYM"], self.params["MOT_STR_THR_MIX"]
            )
            return MotorOutputs(mix.left, mix.right, throttle, steering)
        # regular: steering always moves, throttle only when armed
        return MotorOutputs(steering, throttle if self.armed else 0.0, throttle, steering)
