"""What a ground station or the companion tells usv-sitl to do: commands, modes, pilot inputs,
GUIDED targets.

**Commands** (COMMAND_LONG and COMMAND_INT, answered with COMMAND_ACK to the sender):
COMPONENT_ARM_DISARM, DO_SET_MODE (custom mode flag required), SET_MESSAGE_INTERVAL,
GET_MESSAGE_INTERVAL, REQUEST_MESSAGE (AUTOPILOT_VERSION, HOME_POSITION, and any streamed
message; otherwise FAILED), GET_HOME_POSITION, REQUEST_AUTOPILOT_CAPABILITIES,
DO_SET_MISSION_CURRENT, DO_CHANGE_SPEED, DO_REPOSITION (COMMAND_INT only, as in ArduPilot). All
else: UNSUPPORTED.

**Modes**: SET_MODE with the custom mode flag.

**Pilot inputs**: RC_CHANNELS_OVERRIDE and MANUAL_CONTROL, from the GCS sysid only (the rules
live in :class:`~sitl.autopilot.Autopilot`).

**GUIDED targets** (``Rover/GCS_MAVLink_Rover.cpp``, ``Rover/mode_guided.cpp``):
SET_POSITION_TARGET_LOCAL_NED and SET_ATTITUDE_TARGET, in GUIDED only.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import pymap3d
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl import autopilot as ap
from sitl.server.streams import UINT16_MAX

if TYPE_CHECKING:
    from sitl.server.loop import Server
    from sitl.server.transport import Link

MSG = mavlink

# SET_POSITION_TARGET type_mask groups (ArduPilot MAVLINK_SET_POS_TYPE_MASK_*)
POS_IGNORE = 0b111
VEL_IGNORE = 0b111 << 3
ACC_IGNORE = 0b111 << 6
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11
ATT_YAW_RATE_IGNORE = 1 << 2  # MAVLINK_SET_ATT_TYPE_MASK_YAW_RATE_IGNORE
ATT_THROTTLE_IGNORE = 1 << 6  # MAVLINK_SET_ATT_TYPE_MASK_THROTTLE_IGNORE
# RC_CHANNELS_OVERRIDE chan1_raw..chan16_raw in one C call (50 Hz from a manual-rc daemon)
_CHANNELS_1_16 = operator.attrgetter(*(f"chan{i}_raw" for i in range(1, 17)))


class Commands:
    """The handlers of everything that changes what the vehicle does."""

    def __init__(self, vehicle: Server) -> None:
        self.vehicle = vehicle

    def handlers(self) -> dict[str, Callable[[Link, Any], None]]:
        return {
            "COMMAND_LONG": self.on_command,
            "COMMAND_INT": self.on_command,
            "SET_MODE": self.on_set_mode,
            "RC_CHANNELS_OVERRIDE": self.on_rc_override,
            "MANUAL_CONTROL": self.on_manual_control,
            "SET_POSITION_TARGET_LOCAL_NED": self.on_position_target_local,
            "SET_ATTITUDE_TARGET": self.on_attitude_target,
        }

    # --- COMMAND_LONG / COMMAND_INT ------------------------------------------------------------

    def on_command(self, link: Link, msg: Any) -> None:
        is_int = msg.get_type() == "COMMAND_INT"
        result, followups = self.command(msg, is_int)
        self.vehicle.send(
            link,
            mavlink.MAVLink_command_ack_message(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            ),
        )
        for followup in followups:
            self.vehicle.send(link, followup)

    def command(self, msg: Any, is_int: bool) -> tuple[int, list[Any]]:
        """(MAV_RESULT, messages to send after the ACK) for one COMMAND_LONG/COMMAND_INT."""
        v = self.vehicle
        cmd = int(msg.command)
        p1, p2, p3 = float(msg.param1), float(msg.param2), float(msg.param3)
        a = v.autopilot
        if cmd == MSG.MAV_CMD_COMPONENT_ARM_DISARM:
            if p1 == 1.0:
                return (MSG.MAV_RESULT_ACCEPTED if a.arm(v.t) else MSG.MAV_RESULT_FAILED), []
            if p1 == 0.0:
                return (MSG.MAV_RESULT_ACCEPTED if a.disarm(v.t) else MSG.MAV_RESULT_FAILED), []
            v.count("COMMAND: COMPONENT_ARM_DISARM param1 not 0 or 1")
            return MSG.MAV_RESULT_UNSUPPORTED, []
        if cmd == MSG.MAV_CMD_DO_SET_MODE:
            if not math.isfinite(p1) or not math.isfinite(p2) or p2 < 0:
                v.count("COMMAND: DO_SET_MODE bad parameters")
                return MSG.MAV_RESULT_DENIED, []
            if int(p1) & MSG.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                ok = a.set_mode(int(p2), v.t)
                return (MSG.MAV_RESULT_ACCEPTED if ok else MSG.MAV_RESULT_FAILED), []
            return MSG.MAV_RESULT_DENIED, []
        if cmd == MSG.MAV_CMD_SET_MESSAGE_INTERVAL:
            if p3 != 0.0:
                return MSG.MAV_RESULT_DENIED, []
            return v.streams.set_message_interval(p1, p2), []
        if cmd == MSG.MAV_CMD_GET_MESSAGE_INTERVAL:
            return v.streams.get_message_interval(p1)
        if cmd == MSG.MAV_CMD_REQUEST_MESSAGE:
            if not math.isfinite(p1):
                return MSG.MAV_RESULT_FAILED, []
            built = v.streams.build(int(p1))
            if built is None:
                return MSG.MAV_RESULT_FAILED, []
            return MSG.MAV_RESULT_ACCEPTED, [built]
        if cmd == MSG.MAV_CMD_GET_HOME_POSITION:
            return MSG.MAV_RESULT_ACCEPTED, [
                v.streams.build(MSG.MAVLINK_MSG_ID_HOME_POSITION),
                v.streams.build(MSG.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN),
            ]
        if cmd == MSG.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            if p1 != 1.0:
                return MSG.MAV_RESULT_FAILED, []
            return MSG.MAV_RESULT_ACCEPTED, [v.streams.build(MSG.MAVLINK_MSG_ID_AUTOPILOT_VERSION)]
        if cmd == MSG.MAV_CMD_DO_SET_MISSION_CURRENT:
            if not math.isfinite(p1) or not v.mission.set_current(int(p1)):
                return MSG.MAV_RESULT_DENIED, []
            return MSG.MAV_RESULT_ACCEPTED, [v.mission.current_message()]
        if cmd == MSG.MAV_CMD_DO_CHANGE_SPEED:
            # Rover: only the WP sub-mode of GUIDED takes a new speed (mode_guided.cpp)
            if not math.isfinite(p2) or p2 < 0:
                return MSG.MAV_RESULT_DENIED, []
            if a.in_guided() and a.guided_submode == ap.GUIDED_LOCATION:
                v.params.set("WP_SPEED", min(p2, 100.0))
                return MSG.MAV_RESULT_ACCEPTED, []
            return MSG.MAV_RESULT_FAILED, []
        if cmd == MSG.MAV_CMD_DO_REPOSITION:
            if not is_int:
                # COMMAND_LONG carries no frame for a location (try_command_long_as_command_int)
                return MSG.MAV_RESULT_UNSUPPORTED, []
            return self._reposition(msg, p1, p2), []
        return MSG.MAV_RESULT_UNSUPPORTED, []

    def _reposition(self, msg: Any, p1: float, p2: float) -> int:
        v = self.vehicle
        change_mode = int(p2) & MSG.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE if math.isfinite(p2) else 0
        a = v.autopilot
        if not a.in_guided() and not change_mode:
            return MSG.MAV_RESULT_DENIED
        lat, lon = msg.x * 1e-7, msg.y * 1e-7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180) or (msg.x == 0 and msg.y == 0):
            v.count("COMMAND_INT: DO_REPOSITION location out of range")
            return MSG.MAV_RESULT_DENIED
        if not a.in_guided() and not a.set_mode(ap.GUIDED, v.t):
            return MSG.MAV_RESULT_FAILED
        if math.isfinite(p1) and p1 > 0:
            v.params.set("WP_SPEED", min(p1, 100.0))
        lat0, lon0 = v.config.origin
        n, e, _ = pymap3d.geodetic2ned(lat, lon, 0.0, lat0, lon0, 0.0)
        a.guided_location(float(n), float(e), v.t)
        return MSG.MAV_RESULT_ACCEPTED

    # --- modes and pilot inputs ----------------------------------------------------------------

    def on_set_mode(self, link: Link, msg: Any) -> None:
        v = self.vehicle
        if msg.base_mode & MSG.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if not v.autopilot.set_mode(int(msg.custom_mode), v.t):
                v.count(f"SET_MODE: mode {msg.custom_mode} refused")
        else:
            v.count("SET_MODE: custom mode flag not set")

    def on_rc_override(self, link: Link, msg: Any) -> None:
        v = self.vehicle
        chans = [int(value) for value in _CHANNELS_1_16(msg)]
        if not v.autopilot.handle_rc_override(msg.get_srcSystem(), chans, v.t):
            v.count(f"RC_CHANNELS_OVERRIDE: sysid {msg.get_srcSystem()} is not MAV_GCS_SYSID")
            return
        for ch in (1, 3):
            value = chans[ch - 1]
            if value not in (0, UINT16_MAX) and not 800 <= value <= 2200:
                v.count("RC_CHANNELS_OVERRIDE: PWM out of range (clipped to RCn_MIN/MAX)")
                break

    def on_manual_control(self, link: Link, msg: Any) -> None:
        v = self.vehicle
        y, z = int(msg.y), int(msg.z)
        for axis in (y, z):
            if axis != 32767 and not -1000 <= axis <= 1000:
                v.count("MANUAL_CONTROL: axis outside +-1000")
                return
        if not v.autopilot.handle_manual_control(msg.get_srcSystem(), msg.target, y, z, v.t):
            v.count("MANUAL_CONTROL: not from MAV_GCS_SYSID or not for this vehicle")

    # --- GUIDED targets ------------------------------------------------------------------------

    def on_position_target_local(self, link: Link, msg: Any) -> None:
        """``GCS_MAVLINK_Rover::handle_set_position_target_local_ned``."""
        v = self.vehicle
        a = v.autopilot
        if not a.in_guided():
            v.count("SET_POSITION_TARGET_LOCAL_NED: not in GUIDED")
            return
        frame = msg.coordinate_frame
        if frame not in (
            MSG.MAV_FRAME_LOCAL_NED,
            MSG.MAV_FRAME_LOCAL_OFFSET_NED,
            MSG.MAV_FRAME_BODY_NED,
            MSG.MAV_FRAME_BODY_OFFSET_NED,
        ):
            v.count(f"SET_POSITION_TARGET_LOCAL_NED: frame {frame} unsupported")
            return
        values = (msg.x, msg.y, msg.vx, msg.vy, msg.yaw, msg.yaw_rate)
        mask = msg.type_mask
        pos_ignore = bool(mask & POS_IGNORE)
        vel_ignore = bool(mask & VEL_IGNORE)
        acc_ignore = bool(mask & ACC_IGNORE)
        yaw_ignore = bool(mask & YAW_IGNORE)
        rate_ignore = bool(mask & YAW_RATE_IGNORE)
        used = (
            ([] if pos_ignore else [0, 1])
            + ([] if vel_ignore else [2, 3])
            + ([] if yaw_ignore else [4])
            + ([] if rate_ignore else [5])
        )
        if any(not math.isfinite(values[i]) for i in used):
            v.count("SET_POSITION_TARGET_LOCAL_NED: non-finite value")
            return
        m = v.meas
        body = frame in (MSG.MAV_FRAME_BODY_NED, MSG.MAV_FRAME_BODY_OFFSET_NED)
        speed_max = v.params["WP_SPEED"]
        target_speed = 0.0
        target_yaw = 0.0
        if not vel_ignore:
            target_speed = min(math.hypot(msg.vx, msg.vy), speed_max)
            target_yaw = math.atan2(msg.vy, msg.vx) + (m.psi if body else 0.0)
        if not yaw_ignore:
            target_yaw = msg.yaw + (m.psi if body else 0.0)
        target_rate = 0.0 if rate_ignore else float(msg.yaw_rate)
        speed_dir = (
            -1.0 if (not vel_ignore and (not yaw_ignore or not rate_ignore) and msg.vx < 0) else 1.0
        )
        if not acc_ignore:
            v.statustext(
                MSG.MAV_SEVERITY_INFO,
                "Ignoring SET_POSITION_TARGET_LOCAL_NED; set ACC_IGNORE in mask",
            )
            v.count("SET_POSITION_TARGET_LOCAL_NED: acceleration not ignored")
            return
        if not pos_ignore:
            if body:
                c, s = math.cos(m.psi), math.sin(m.psi)
                n = m.north + msg.x * c - msg.y * s
                e = m.east + msg.x * s + msg.y * c
            elif frame == MSG.MAV_FRAME_LOCAL_OFFSET_NED:
                n, e = m.north + msg.x, m.east + msg.y
            else:
                n, e = msg.x, msg.y
            a.guided_location(n, e, v.t)
            return
        if not vel_ignore and yaw_ignore and rate_ignore:
            a.guided_heading_and_speed(target_yaw, speed_dir * target_speed, v.t)
        elif not vel_ignore and yaw_ignore and not rate_ignore:
            a.guided_turn_rate_and_speed(target_rate, speed_dir * target_speed, v.t)
        elif not vel_ignore and not yaw_ignore and rate_ignore:
            a.guided_heading_and_speed(target_yaw, speed_dir * target_speed, v.t)
        elif vel_ignore and not yaw_ignore and rate_ignore:
            a.guided_heading_and_speed(target_yaw, 0.0, v.t)
        elif vel_ignore and yaw_ignore and not rate_ignore:
            a.guided_turn_rate_and_speed(target_rate, 0.0, v.t)
        else:
            v.count("SET_POSITION_TARGET_LOCAL_NED: no usable combination in type_mask")

    def on_attitude_target(self, link: Link, msg: Any) -> None:
        """``GCS_MAVLINK_Rover::handle_set_attitude_target``: thrust x WP_SPEED, yaw rate."""
        v = self.vehicle
        a = v.autopilot
        if not a.in_guided():
            v.count("SET_ATTITUDE_TARGET: not in GUIDED")
            return
        if msg.type_mask & ATT_THROTTLE_IGNORE:
            v.count("SET_ATTITUDE_TARGET: thrust ignored")
            return
        if not math.isfinite(msg.thrust):
            v.count("SET_ATTITUDE_TARGET: non-finite thrust")
            return
        speed = v.params["WP_SPEED"] * max(-1.0, min(1.0, float(msg.thrust)))
        if msg.type_mask & ATT_YAW_RATE_IGNORE:
            w, x, y, z = (float(q) for q in msg.q)
            if not all(math.isfinite(q) for q in (w, x, y, z)):
                v.count("SET_ATTITUDE_TARGET: non-finite quaternion")
                return
            yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            a.guided_heading_and_speed(yaw, speed, v.t)
        else:
            if not math.isfinite(msg.body_yaw_rate):
                v.count("SET_ATTITUDE_TARGET: non-finite body_yaw_rate")
                return
            a.guided_turn_rate_and_speed(float(msg.body_yaw_rate), speed, v.t)
