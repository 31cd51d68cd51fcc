"""What usv-sitl streams, how often, and what each message says.

**Streams** (ArduPilot names, ``GCS_Common.cpp`` ``try_send_message``): HEARTBEAT 1 Hz, SYS_STATUS,
GPS_RAW_INT, MISSION_CURRENT, GLOBAL_POSITION_INT (``hdg`` and ground ``vx``/``vy``),
LOCAL_POSITION_NED, ATTITUDE, SERVO_OUTPUT_RAW, RC_CHANNELS, VFR_HUD; STATUSTEXT on events.
Each link keeps its own :class:`Schedule`.

**Rates**: MAV_CMD_SET_MESSAGE_INTERVAL as ``GCS_MAVLINK::set_message_interval`` (param3 != 0,
unknown message, interval < -1 -> DENIED; -1 stops; 0 restores the default; a rate above
0.8 x loop rate, i.e. ``interval_ms * 800 < loop_period_us``, is DENIED with the STATUSTEXT
"Requested rate for message ID %u too fast. Increase SCHED_LOOP_RATE" as
``cap_message_interval`` does), and REQUEST_DATA_STREAM with Rover's stream groups (no ACK
exists; a too-fast rate is capped to 0.8 x loop rate, as ``set_ap_message_interval`` does).

**On request** only (REQUEST_MESSAGE): AUTOPILOT_VERSION, HOME_POSITION, GPS_GLOBAL_ORIGIN.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl import autopilot as ap
from sitl.geodesy import NedToLatLon

if TYPE_CHECKING:
    from sitl.server.loop import Server
    from sitl.server.transport import Link

MSG = mavlink
UINT16_MAX = 65535

# ArduPilot firmware version reported in AUTOPILOT_VERSION: 4.7.0-dev (the MAV_GCS_SYSID era)
FLIGHT_SW_VERSION = (4 << 24) | (7 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_DEV
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)  # no MAV_PROTOCOL_CAPABILITY_FTP: MAVFTP is answered with NAK

# message ids the vehicle can stream, with their default intervals (s; 0 = off by default)
DEFAULT_INTERVALS_S: dict[int, float] = {
    MSG.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    MSG.MAVLINK_MSG_ID_SYS_STATUS: 0.5,
    MSG.MAVLINK_MSG_ID_GPS_RAW_INT: 0.2,
    MSG.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,
    MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.1,
    MSG.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    MSG.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 0.2,
    MSG.MAVLINK_MSG_ID_RC_CHANNELS: 0.2,
    MSG.MAVLINK_MSG_ID_VFR_HUD: 0.25,
}
# messages that exist only on request (REQUEST_MESSAGE)
ON_REQUEST = frozenset(
    {
        MSG.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
        MSG.MAVLINK_MSG_ID_HOME_POSITION,
        MSG.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
    }
)
# Rover's stream groups (Rover/GCS_MAVLink_Rover.cpp, all_stream_entries), as far as streamed here
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    MSG.MAV_DATA_STREAM_EXTENDED_STATUS: (
        MSG.MAVLINK_MSG_ID_SYS_STATUS,
        MSG.MAVLINK_MSG_ID_GPS_RAW_INT,
        MSG.MAVLINK_MSG_ID_MISSION_CURRENT,
    ),
    MSG.MAV_DATA_STREAM_POSITION: (
        MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    MSG.MAV_DATA_STREAM_RC_CHANNELS: (
        MSG.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
        MSG.MAVLINK_MSG_ID_RC_CHANNELS,
    ),
    MSG.MAV_DATA_STREAM_EXTRA1: (MSG.MAVLINK_MSG_ID_ATTITUDE,),
    MSG.MAV_DATA_STREAM_EXTRA2: (MSG.MAVLINK_MSG_ID_VFR_HUD,),
}


@dataclass
class Schedule:
    """One link's message intervals (s; 0 = off) and when each is next due (simulated s)."""

    intervals: dict[int, float] = field(default_factory=dict)
    next_due: dict[int, float] = field(default_factory=dict)

    @classmethod
    def default(cls) -> Schedule:
        schedule = cls()
        for msgid, interval in DEFAULT_INTERVALS_S.items():
            schedule.set_interval(msgid, interval, 0.0)
        return schedule

    def set_interval(self, msgid: int, interval_s: float, now: float) -> None:
        self.intervals[msgid] = interval_s
        if interval_s > 0:
            self.next_due[msgid] = now + interval_s
        else:
            self.next_due.pop(msgid, None)

    def take_due(self, now: float) -> list[int]:
        """The messages due at ``now``, each rescheduled to keep its average rate."""
        t = now + 1e-9
        due_ids = []
        for msgid, due in list(self.next_due.items()):
            if due > t:
                continue
            interval = self.intervals[msgid]
            # keep the average rate: next due one interval after the last due time
            nxt = due + interval
            if nxt <= t:
                nxt = t + interval
            self.next_due[msgid] = nxt
            due_ids.append(msgid)
        return due_ids


class Streams:
    """The vehicle's telemetry: per-link schedules, their rate requests, STATUSTEXT, builders."""

    def __init__(self, vehicle: Server) -> None:
        self.vehicle = vehicle
        self.schedules: dict[Link, Schedule] = {link: Schedule.default() for link in vehicle.links}
        self._pending_text: list[tuple[int, str]] = []
        self._text_id = 0
        self._geo_cache: tuple[tuple[float, float] | None, tuple[int, int]] = (None, (0, 0))
        self._to_latlon = NedToLatLon(*vehicle.config.origin)

    def handlers(self) -> dict[str, Callable[[Link, Any], None]]:
        return {"REQUEST_DATA_STREAM": self.on_request_data_stream}

    # --- every tick ----------------------------------------------------------------------------

    def send_due(self, link: Link) -> None:
        """Send on ``link`` every stream that is due now."""
        v = self.vehicle
        for msgid in self.schedules[link].take_due(v.t):
            try:
                msg = self.build(msgid)
                if msg is not None:
                    v.send(link, msg)
            except Exception as exc:  # a message that cannot be built must not stop the boat
                v.count(f"internal: building message {msgid}: {type(exc).__name__}: {exc}")

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for every link (sent at the end of the tick)."""
        self._pending_text.append((severity, text))

    def flush_statustext(self) -> None:
        while self._pending_text:
            severity, text = self._pending_text.pop(0)
            data = text.encode("ascii", "replace")
            # GCS::send_textv: texts longer than 50 characters go out in chunks sharing an id
            chunks = [data[i : i + 50] for i in range(0, max(len(data), 1), 50)]
            text_id = 0
            if len(data) > 50:
                self._text_id = (self._text_id % 65535) + 1
                text_id = self._text_id
            for seq, chunk in enumerate(chunks[:4]):
                self.vehicle.broadcast(
                    lambda s=severity, c=chunk, i=text_id, q=seq: (
                        mavlink.MAVLink_statustext_message(s, c, i, q)
                    )
                )
            self.vehicle.log(f"usv-sitl: STATUSTEXT {text}")

    # --- rate requests -------------------------------------------------------------------------

    def set_message_interval(self, msgid_f: float, interval_us_f: float) -> int:
        """``GCS_MAVLINK::set_message_interval`` for every link (the SITL has one vehicle)."""
        v = self.vehicle
        if not (math.isfinite(msgid_f) and math.isfinite(interval_us_f)):
            v.count("COMMAND: SET_MESSAGE_INTERVAL non-finite parameters")
            return MSG.MAV_RESULT_DENIED
        msgid, interval_us = int(msgid_f), int(interval_us_f)
        if msgid not in DEFAULT_INTERVALS_S:
            return MSG.MAV_RESULT_DENIED  # no ap_message for this mavlink id
        if interval_us == 0:
            interval_ms = int(DEFAULT_INTERVALS_S[msgid] * 1000)
        elif interval_us == -1:
            interval_ms = 0
        elif interval_us < 0:
            return MSG.MAV_RESULT_DENIED
        elif interval_us < 1000:
            interval_ms = 1
        elif interval_us > 60_000_000:
            interval_ms = 60_000
        else:
            interval_ms = interval_us // 1000
        loop_period_us = 1e6 / v.config.loop_rate_hz
        if interval_ms != 0 and interval_ms * 800 < loop_period_us:
            v.statustext(
                6, f"Requested rate for message ID {msgid} too fast. Increase SCHED_LOOP_RATE"
            )
            return MSG.MAV_RESULT_DENIED
        for schedule in self.schedules.values():
            schedule.set_interval(msgid, interval_ms / 1000.0, v.t)
        return MSG.MAV_RESULT_ACCEPTED

    def get_message_interval(self, msgid_f: float) -> tuple[int, list[Any]]:
        if not math.isfinite(msgid_f) or int(msgid_f) not in DEFAULT_INTERVALS_S:
            msgid = int(msgid_f) if math.isfinite(msgid_f) and 0 <= msgid_f < 65536 else 0
            return MSG.MAV_RESULT_FAILED, [mavlink.MAVLink_message_interval_message(msgid, 0)]
        msgid = int(msgid_f)
        first = next(iter(self.schedules.values()), None)  # every link has the same intervals
        interval = first.intervals.get(msgid, 0.0) if first is not None else 0.0
        value = round(interval * 1e6) if interval > 0 else -1
        return MSG.MAV_RESULT_ACCEPTED, [mavlink.MAVLink_message_interval_message(msgid, value)]

    def on_request_data_stream(self, link: Link, msg: Any) -> None:
        """``GCS_MAVLINK::handle_request_data_stream``: start_stop 0 stops, 1 sets the rate."""
        v = self.vehicle
        if msg.start_stop == 0:
            freq = 0
        elif msg.start_stop == 1:
            freq = int(msg.req_message_rate)
        else:
            v.count("REQUEST_DATA_STREAM: start_stop not 0 or 1")
            return
        if msg.req_stream_id == MSG.MAV_DATA_STREAM_ALL:
            ids = [i for group in STREAM_GROUPS.values() for i in group]
        elif msg.req_stream_id in STREAM_GROUPS:
            ids = list(STREAM_GROUPS[msg.req_stream_id])
        else:
            return  # a stream Rover has but this SITL does not stream
        interval_ms = 0 if freq <= 0 else min(60_000, 1000 // freq)
        loop_period_us = 1e6 / v.config.loop_rate_hz
        if interval_ms != 0 and interval_ms * 800 < loop_period_us:
            interval_ms = int(loop_period_us / 800.0)  # set_ap_message_interval caps, no ACK
        schedule = self.schedules[link]
        for msgid in ids:
            schedule.set_interval(msgid, interval_ms / 1000.0, v.t)

    # --- message builders ----------------------------------------------------------------------

    def _time_boot_ms(self) -> int:
        return round(self.vehicle.t * 1000.0) & 0xFFFFFFFF

    def _latlon_e7(self, north: float, east: float) -> tuple[int, int]:
        """Local NED -> (lat, lon) in degE7 (pymap3d, :mod:`sitl.geodesy`), once per position.

        The position is the tick's measurement: the messages of a tick (GLOBAL_POSITION_INT,
        GPS_RAW_INT) share one conversion.
        """
        key = (north, east)
        if self._geo_cache[0] != key:
            self._geo_cache = (key, self._to_latlon.e7(north, east))
        return self._geo_cache[1]

    def build(self, msgid: int) -> Any | None:
        """The message ``msgid`` with the current state, or None if it is not one we send."""
        v = self.vehicle
        m = v.meas
        a = v.autopilot
        if msgid == MSG.MAVLINK_MSG_ID_HEARTBEAT:
            base = MSG.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            if a.mode == ap.MANUAL:
                base |= MSG.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            if a.mode == ap.GUIDED:
                base |= MSG.MAV_MODE_FLAG_GUIDED_ENABLED
            if a.armed:
                base |= MSG.MAV_MODE_FLAG_SAFETY_ARMED
            status = MSG.MAV_STATE_STANDBY if a.mode == ap.HOLD else MSG.MAV_STATE_ACTIVE
            return mavlink.MAVLink_heartbeat_message(
                MSG.MAV_TYPE_SURFACE_BOAT, MSG.MAV_AUTOPILOT_ARDUPILOTMEGA, base, a.mode, status, 3
            )
        if msgid == MSG.MAVLINK_MSG_ID_SYS_STATUS:
            sensors = (
                MSG.MAV_SYS_STATUS_SENSOR_3D_GYRO
                | MSG.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | MSG.MAV_SYS_STATUS_SENSOR_3D_MAG
                | MSG.MAV_SYS_STATUS_SENSOR_GPS
                | MSG.MAV_SYS_STATUS_AHRS
            )
            # no fence: GCS::update_sensor_status_flags still reports GEOFENCE healthy
            health = sensors | MSG.MAV_SYS_STATUS_GEOFENCE
            mission_rejected = sum(v.mission.rejected.values())
            return mavlink.MAVLink_sys_status_message(
                sensors, sensors, health, 0, 12600, -1, -1, 0,
                min(v.parse_errors, UINT16_MAX),
                min(v.wrong_target, UINT16_MAX),
                min(v.rejected + mission_rejected, UINT16_MAX),
                0, 0, 0, 0, 0,
            )  # fmt: skip
        if msgid == MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon = self._latlon_e7(m.north, m.east)
            return mavlink.MAVLink_global_position_int_message(
                self._time_boot_ms(), lat, lon, 0, 0,
                _i16(m.vn * 100.0), _i16(m.ve * 100.0), 0, _hdg_cdeg(m.psi),
            )  # fmt: skip
        if msgid == MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return mavlink.MAVLink_local_position_ned_message(
                self._time_boot_ms(), m.north, m.east, 0.0, m.vn, m.ve, 0.0
            )
        if msgid == MSG.MAVLINK_MSG_ID_ATTITUDE:
            return mavlink.MAVLink_attitude_message(
                self._time_boot_ms(), 0.0, 0.0, m.psi, 0.0, 0.0, m.r
            )
        if msgid == MSG.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon = self._latlon_e7(m.north, m.east)
            speed = m.ground_speed
            cog = _hdg_cdeg(math.atan2(m.ve, m.vn)) if speed > 0.05 else UINT16_MAX
            return mavlink.MAVLink_gps_raw_int_message(
                int(v.t * 1e6), MSG.GPS_FIX_TYPE_3D_FIX, lat, lon, 0, 121, 200,
                min(round(speed * 100.0), UINT16_MAX - 1), cog, 10,
            )  # fmt: skip
        if msgid == MSG.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
            out = a.last
            s1 = _servo_pwm(out.servo1)
            s3 = _servo_pwm(out.servo3)
            return mavlink.MAVLink_servo_output_raw_message(
                int(v.t * 1e6) & 0xFFFFFFFF, 0, s1, 0, s3, 0, 0, 0, 0, 0,
                0, 0, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip
        if msgid == MSG.MAVLINK_MSG_ID_RC_CHANNELS:
            chans = [a.channel_pwm(ch, v.t) if ch in (1, 3) else 0 for ch in range(1, 19)]
            return mavlink.MAVLink_rc_channels_message(self._time_boot_ms(), 16, *chans, 255)
        if msgid == MSG.MAVLINK_MSG_ID_VFR_HUD:
            heading = _hdg_cdeg(m.psi) // 100
            return mavlink.MAVLink_vfr_hud_message(
                m.ground_speed, m.ground_speed, heading, abs(round(a.last.throttle * 100)), 0.0, 0.0
            )
        if msgid == MSG.MAVLINK_MSG_ID_MISSION_CURRENT:
            return v.mission.current_message()
        if msgid == MSG.MAVLINK_MSG_ID_HOME_POSITION:
            lat0, lon0 = v.config.origin
            return mavlink.MAVLink_home_position_message(
                round(lat0 * 1e7), round(lon0 * 1e7), 0, 0.0, 0.0, 0.0,
                [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(v.t * 1e6),
            )  # fmt: skip
        if msgid == MSG.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            lat0, lon0 = v.config.origin
            return mavlink.MAVLink_gps_global_origin_message(
                round(lat0 * 1e7), round(lon0 * 1e7), 0, int(v.t * 1e6)
            )
        if msgid == MSG.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mavlink.MAVLink_autopilot_version_message(
                CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0,
                list(b"usvsitl\0"), [0] * 8, [0] * 8, 0, 0, 0x5553560000000001, [0] * 18,
            )  # fmt: skip
        return None


def _i16(value: float) -> int:
    if not math.isfinite(value):
        return 0
    return max(-32768, min(32767, round(value)))


def _hdg_cdeg(psi: float) -> int:
    """Heading in centidegrees, 0..35999 (ArduPilot ``yaw_sensor``)."""
    return round(math.degrees(psi) * 100.0) % 36000


def _servo_pwm(value: float) -> int:
    return round(1500 + 500 * max(-1.0, min(1.0, value)))
