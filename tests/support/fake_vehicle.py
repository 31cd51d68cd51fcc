"""An in-memory vehicle for daemon tests on fake time: real MAVLink bytes, no sockets, no sleeps.

    clock = FakeClock()
    vehicle = FakeVehicle(clock, origin=(63.4389, 10.3990))
    daemon = Daemon(settings, mission, vessel, clock=clock, link_factory=vehicle.link_factory)
    ...
    await clock.advance(5.0)          # five seconds of the service, in milliseconds of real time

:class:`MemoryLink` stands where :class:`usv_companion.mavlink.link.Link` stands: what the daemon
sends is framed by pymavlink into bytes and parsed again by the vehicle, and the other way round,
so CRCs, lengths and the dialect are the real ones. Delivery is one event-loop pass later (as a
datagram would be), stamped with the fake clock. ``vehicle.cut = True`` drops everything both
ways (a radio link lost). ``vehicle.inject(data)`` puts raw bytes on the daemon's receive path as
if they came over the same link (a hostile or broken sender between the genuine frames), and
``vehicle.tamper`` rewrites each genuine frame on its way out (fuzz tests).

:class:`FakeVehicle` is a small sans-IO autopilot after ArduPilot Rover's MAVLink side
(``libraries/GCS_MAVLink/GCS_Common.cpp``): HEARTBEAT at 1 Hz with the mode and the armed flag;
ATTITUDE, GLOBAL_POSITION_INT and LOCAL_POSITION_NED at the intervals MAV_CMD_SET_MESSAGE_INTERVAL
asks for; COMMAND_ACK for DO_SET_MODE, COMPONENT_ARM_DISARM, SET_MESSAGE_INTERVAL and
REQUEST_MESSAGE (HOME_POSITION); PARAM_VALUE for the parameters it has; the mission protocol
through the SITL's own sans-IO :class:`sitl.mission_server.MissionServer`. The boat moves
kinematically at a constant ``speed_m_s`` along its heading (what the daemon commands is recorded,
not obeyed: these tests are about timing and engagement, not about the plant).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sitl.mission_server import MissionItem as StoredItem
from sitl.mission_server import MissionServer
from usv_companion.clock import FakeClock, wait_for
from usv_companion.mavlink.link import Endpoint, MAVMessage, mavlink2
from usv_companion.mission.geodesy import LocalFrame
from usv_companion.mission.items import MissionItem
from usv_companion.mission.protocol import item_message

VEHICLE_SYSID = 1
VEHICLE_COMPID = 1
HEARTBEAT_PERIOD_S = 1.0


class _Capture:
    """A file-like sink for pymavlink's ``send``: keeps the last frame written."""

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = data


def _parser() -> Any:
    p = mavlink2.MAVLink(None)
    p.robust_parsing = True
    return p


@dataclass(frozen=True)
class Seen:
    """One message as the vehicle received it: fake-clock time, message."""

    t: float
    msg: MAVMessage


class MemoryLink:
    """A Link-like transport between the daemon and a :class:`FakeVehicle` (see the module
    docstring). Has what the daemon uses of :class:`usv_companion.mavlink.link.Link`."""

    def __init__(
        self,
        vehicle: FakeVehicle,
        endpoint: Endpoint,
        sysid: int,
        compid: int,
        on_message: Callable[[MAVMessage, float], None],
        clock: FakeClock,
    ) -> None:
        self.vehicle = vehicle
        self.endpoint = endpoint
        self.on_message = on_message
        self.clock = clock
        self._out = _Capture()
        self._mav = mavlink2.MAVLink(self._out, sysid, compid)
        self._in = _parser()
        self.stats: Counter[str] = Counter()
        self.last_send_time: float | None = None
        self.local_address: tuple[str, int] | None = None
        self.target_system: int | None = None
        self._closed = asyncio.Event()
        self._loop: asyncio.AbstractEventLoop | None = None

    # what Link has
    async def open(self) -> None:
        self._loop = asyncio.get_running_loop()
        self.vehicle.attach(self)

    async def run(self) -> None:
        await self._closed.wait()

    def close(self) -> None:
        self._closed.set()
        self.vehicle.detach(self)

    def add_mavlink_setup(self, setup: Callable[[Any, bool], None]) -> None:
        setup(self._mav, True)
        setup(self._in, False)

    def mavlink_objects(self) -> list[Any]:
        return [self._mav, self._in]

    def send(self, msg: MAVMessage, at: float | None = None) -> bool:
        """As :meth:`Link.send` (``at`` is the recorder's time; nothing records here)."""
        self._mav.send(msg)
        data = self._out.data
        self.stats["sent"] += 1
        self.last_send_time = self.clock.now()
        if self._loop is not None:  # recorded even when cut, like a relay in front of it
            self._loop.call_soon(self.vehicle.receive, data)
        return True

    def send_all(self, msgs: list[MAVMessage]) -> bool:
        """As :meth:`Link.send_all`, in order; here each frame is its own delivery."""
        return all([self.send(m) for m in msgs])

    # from the vehicle
    def deliver(self, data: bytes) -> None:
        if self._closed.is_set():
            return
        t = self.clock.now()
        for msg in self._in.parse_buffer(data) or []:
            self.stats["received"] += 1
            self.on_message(msg, t)


class FakeVehicle:
    """A sans-IO Rover-like autopilot on a :class:`FakeClock` (see the module docstring).

    Parameters
    ----------
    clock : the fake clock both sides run on.
    origin : (lat, lon) deg of the local frame the pose is given in (the mission's origin).
    x, y, psi, speed_m_s : the initial pose (m, m, rad) and the constant speed (m/s).
    """

    def __init__(
        self,
        clock: FakeClock,
        origin: tuple[float, float],
        x: float = 0.0,
        y: float = 0.0,
        psi: float = 0.0,
        speed_m_s: float = 0.0,
    ) -> None:
        self.clock = clock
        self.frame = LocalFrame(*origin)
        self.x, self.y, self.psi, self.speed = x, y, psi, speed_m_s
        self.mode = mavlink2.ROVER_MODE_HOLD
        self.armed = False
        # ArduPilot Rover's defaults: SERVO1 ground steering, SERVO3 throttle (a rudder boat);
        # a test of a skid boat sets 73/74 (libraries/SRV_Channel/SRV_Channel.h)
        self.params: dict[str, float] = {
            "MAV_GCS_SYSID": 255.0,
            "MAV_GCS_SYSID_HI": 0.0,
            "SERVO1_FUNCTION": 26.0,
            "SERVO3_FUNCTION": 70.0,
        }
        self.intervals_s: dict[int, float] = {}  # message id -> period (s)
        self.cut = False  # drop everything both ways
        self.drop_types: set[str] = set()  # message types the vehicle's link loses (one stream)
        # what goes on the wire in place of each genuine frame (msg, bytes) -> datagrams; the
        # frame counts as sent (``sent``) only when its own bytes are among them
        self.tamper: Callable[[MAVMessage, bytes], list[bytes]] | None = None
        self.injected: list[tuple[float, bytes]] = []  # raw datagrams put on the link by a test
        self.ignore_commands: dict[int, int] = {}  # command id -> how many to leave unanswered
        self.missions = MissionServer(round(origin[0] * 1e7), round(origin[1] * 1e7))
        self.answer_missions = True  # False: the mission protocol goes unanswered
        self.received: list[Seen] = []  # what reached the vehicle's antenna (even when cut)
        self.sent: list[Seen] = []  # what the vehicle sent (and the link did not drop)
        self._kick = asyncio.Event()  # the stream schedule changed
        self._out = _Capture()
        self._mav = mavlink2.MAVLink(self._out, VEHICLE_SYSID, VEHICLE_COMPID)
        self._in = _parser()
        self._links: list[MemoryLink] = []
        self._t_boot = clock.now()
        self._t_pose = clock.now()
        self._task: asyncio.Task[None] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    # ------------------------------------------------------------------ wiring

    def link_factory(
        self,
        endpoint: Endpoint,
        sysid: int,
        compid: int,
        on_message: Callable[[MAVMessage, float], None],
        clock: Any,
    ) -> MemoryLink:
        """What :class:`usv_companion.daemon.Daemon` takes as ``link_factory``."""
        return MemoryLink(self, endpoint, sysid, compid, on_message, clock)

    def attach(self, link: MemoryLink) -> None:
        self._links.append(link)
        self._loop = asyncio.get_running_loop()
        if self._task is None:
            self._task = self._loop.create_task(self._streams(), name="fake-vehicle")

    def detach(self, link: MemoryLink) -> None:
        if link in self._links:
            self._links.remove(link)
        if not self._links and self._task is not None:
            self._task.cancel()
            self._task = None

    # ------------------------------------------------------------------ what the test does

    def set_mode(self, mode: int) -> None:
        """The operator (or the RC transmitter) changes the mode."""
        self.mode = mode

    def reboot(self, keep_streams: bool = False) -> None:
        """The autopilot restarts: boot time from zero, disarmed, streams back to none (or,
        with ``keep_streams``, back to the rates it had, as saved SRx rates would give)."""
        self._t_boot = self.clock.now()
        self.armed = False
        self.mode = mavlink2.ROVER_MODE_HOLD
        if not keep_streams:
            self.intervals_s.clear()

    def seen(self, mtype: str, after: float = -math.inf) -> list[Seen]:
        """Messages of one type the vehicle received after fake time ``after``."""
        return [s for s in self.received if s.t > after and s.msg.get_type() == mtype]

    def store_mission(self, items: list[MissionItem]) -> None:
        """Put a mission on the vehicle as an upload would (seq 0, home, is not kept)."""
        self.missions.items = [
            StoredItem.from_msg(item_message(it, VEHICLE_SYSID, VEHICLE_COMPID))
            for it in items
            if it.seq > 0
        ]

    def operator_command(self, msg: MAVMessage) -> int | None:
        """A second ground station's COMMAND_LONG; the MAV_RESULT the vehicle answers."""
        return self._handle(msg)

    # ------------------------------------------------------------------ the autopilot

    def boot_ms(self) -> int:
        return round(1e3 * (self.clock.now() - self._t_boot)) & 0xFFFFFFFF

    def inject(self, data: bytes) -> None:
        """Deliver raw bytes to the daemon as one datagram from the vehicle's link (dropped when
        the link is cut). Not recorded in ``sent``: only genuine frames are."""
        if self.cut or self._loop is None:
            return
        self.injected.append((self.clock.now(), data))
        for link in self._links:
            self._loop.call_soon(link.deliver, data)

    def send(self, msg: MAVMessage) -> None:
        if self.cut or self._loop is None or msg.get_type() in self.drop_types:
            return
        self._mav.send(msg)
        data = self._out.data
        wire = [data] if self.tamper is None else self.tamper(msg, data)
        if any(chunk is data for chunk in wire):
            self.sent.append(Seen(self.clock.now(), msg))
        for chunk in wire:
            for link in self._links:
                self._loop.call_soon(link.deliver, chunk)

    def receive(self, data: bytes) -> None:
        for msg in self._in.parse_buffer(data) or []:
            self.received.append(Seen(self.clock.now(), msg))
            if not self.cut:
                self._handle(msg)

    def _ack(self, command: int, result: int = mavlink2.MAV_RESULT_ACCEPTED) -> int:
        self.send(mavlink2.MAVLink_command_ack_message(command, result))
        return result

    def _handle(self, msg: MAVMessage) -> int | None:
        """Answer one message; for a COMMAND_LONG, the MAV_RESULT of its COMMAND_ACK."""
        mtype = msg.get_type()
        if mtype.startswith("MISSION_"):
            if self.answer_missions:
                self.missions.handle(msg, self.send, self.clock.now())
            return None
        if mtype == "PARAM_REQUEST_READ":
            name = str(msg.param_id).rstrip("\x00")
            if name in self.params:
                self.send(
                    mavlink2.MAVLink_param_value_message(
                        name.encode("ascii"),
                        self.params[name],
                        mavlink2.MAV_PARAM_TYPE_REAL32,
                        len(self.params),
                        list(self.params).index(name),
                    )
                )
        elif mtype == "PARAM_SET":  # answered with the value in force, as ArduPilot does
            name = str(msg.param_id).rstrip("\x00")
            if name in self.params:
                self.params[name] = float(msg.param_value)
                self.send(
                    mavlink2.MAVLink_param_value_message(
                        name.encode("ascii"),
                        self.params[name],
                        mavlink2.MAV_PARAM_TYPE_REAL32,
                        len(self.params),
                        list(self.params).index(name),
                    )
                )
        elif mtype == "COMMAND_LONG":
            cmd = int(msg.command)
            if self.ignore_commands.get(cmd, 0) > 0:  # lost on the way, or the vehicle is busy
                self.ignore_commands[cmd] -= 1
                return None
            if cmd == mavlink2.MAV_CMD_DO_SET_MODE:
                self.mode = int(msg.param2)
                return self._ack(cmd)
            if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = msg.param1 == 1.0
                return self._ack(cmd)
            if cmd == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
                msg_id, interval_us = int(msg.param1), float(msg.param2)
                if interval_us > 0:
                    self.intervals_s[msg_id] = interval_us * 1e-6
                else:
                    self.intervals_s.pop(msg_id, None)
                self._kick.set()
                return self._ack(cmd)
            if cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE:
                result = self._ack(cmd)
                if int(msg.param1) == mavlink2.MAVLINK_MSG_ID_HOME_POSITION:
                    self.send(self._home())
                return result
            return self._ack(cmd, mavlink2.MAV_RESULT_UNSUPPORTED)
        return None

    def _advance_pose(self) -> None:
        now = self.clock.now()
        dt = now - self._t_pose
        self._t_pose = now
        self.x += self.speed * math.cos(self.psi) * dt
        self.y += self.speed * math.sin(self.psi) * dt

    def _heartbeat(self) -> MAVMessage:
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        return mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_SURFACE_BOAT,
            mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base,
            self.mode,
            mavlink2.MAV_STATE_ACTIVE if self.armed else mavlink2.MAV_STATE_STANDBY,
            3,
        )

    def _home(self) -> MAVMessage:
        lat, lon = self.frame.lat0_deg, self.frame.lon0_deg
        return mavlink2.MAVLink_home_position_message(
            round(lat * 1e7), round(lon * 1e7), 0, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0
        )

    def _stream(self, msg_id: int) -> MAVMessage | None:
        self._advance_pose()
        boot = self.boot_ms()
        vn, ve = self.speed * math.cos(self.psi), self.speed * math.sin(self.psi)
        if msg_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
            return mavlink2.MAVLink_attitude_message(boot, 0.0, 0.0, self.psi, 0.0, 0.0, 0.0)
        if msg_id == mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon = self.frame.to_global(self.x, self.y)
            hdg = round(math.degrees(self.psi) % 360.0 * 100) % 36000
            return mavlink2.MAVLink_global_position_int_message(
                boot,
                round(float(lat) * 1e7),
                round(float(lon) * 1e7),
                0,
                0,
                round(vn * 100),
                round(ve * 100),
                0,
                hdg,
            )
        if msg_id == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return mavlink2.MAVLink_local_position_ned_message(
                boot, self.x, self.y, 0.0, vn, ve, 0.0
            )
        return None

    async def _streams(self) -> None:
        """HEARTBEAT at 1 Hz and the requested streams, each on its own drift-free schedule."""
        t0 = self.clock.now()
        next_hb = t0
        due: dict[int, float] = {}
        while True:
            now = self.clock.now()
            if now >= next_hb - 1e-9:
                self.send(self._heartbeat())
                next_hb += HEARTBEAT_PERIOD_S
            for msg_id, period in list(self.intervals_s.items()):
                t_due = due.setdefault(msg_id, now)
                if now >= t_due - 1e-9:
                    msg = self._stream(msg_id)
                    if msg is not None:
                        self.send(msg)
                    due[msg_id] = max(t_due + period, now)
            for msg_id in list(due):
                if msg_id not in self.intervals_s:
                    del due[msg_id]
            wake = min([next_hb, *due.values()])
            with contextlib.suppress(TimeoutError):
                await wait_for(self.clock, self._kick.wait(), max(0.0, wake - self.clock.now()))
            self._kick.clear()
