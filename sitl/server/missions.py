"""The vehicle side of the MAVLink mission protocol, for mission_type 0 (MAV_MISSION_TYPE_MISSION).

Mirrors ArduPilot's ``libraries/GCS_MAVLink/MissionItemProtocol.cpp``:

* **Upload**: MISSION_COUNT -> MISSION_REQUEST_INT(0) ... each MISSION_ITEM_INT (or legacy
  MISSION_ITEM) with the expected seq is stored and the next one requested; after the last one
  MISSION_ACK(ACCEPTED). A request without an answer is repeated after 1 s; an upload with no
  item for 8 s (``upload_timeout_ms``) is cancelled with MISSION_ACK(OPERATION_CANCELLED). A
  second uploader is DENIED while one is in progress (the same one may restart); an item with
  the wrong seq gets INVALID_SEQUENCE (the upload goes on); a count above the capacity gets
  NO_SPACE. The new mission replaces the old one only when the upload completes.
* **Download**: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT / MISSION_REQUEST ->
  MISSION_ITEM_INT / MISSION_ITEM; a seq out of range gets INVALID_SEQUENCE. Downloads are
  DENIED during an upload.
* **Seq 0 is home** (AP_Mission): a download always returns the current home position as item 0
  (MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL); what an upload sends as item 0 is not kept.
* MISSION_CLEAR_ALL -> MISSION_ACK(ACCEPTED) (ERROR during an upload); MISSION_SET_CURRENT with a
  valid seq -> MISSION_CURRENT.
* Any other mission_type -> MISSION_ACK(UNSUPPORTED), counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

UPLOAD_TIMEOUT_S = 8.0  # MissionItemProtocol upload_timeout_ms
REQUEST_RESEND_S = 1.0  # MissionItemProtocol::update wp_recv_timeout_ms (1000 + slowdown)
MAX_ITEMS = 700  # storage capacity (items, home included)
MISSION_TYPE = mavlink.MAV_MISSION_TYPE_MISSION

Reply = Callable[[Any], None]  # send one pymavlink message back on the link it came from


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT, as stored (x, y in degE7 for global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @classmethod
    def from_msg(cls, msg: Any) -> MissionItem:
        """From MISSION_ITEM_INT, or MISSION_ITEM (float degrees, converted as ArduPilot does)."""
        if msg.get_type() == "MISSION_ITEM":
            x, y = _deg_to_e7(msg.x, msg.frame), _deg_to_e7(msg.y, msg.frame)
        else:
            x, y = int(msg.x), int(msg.y)
        return cls(
            int(msg.seq),
            int(msg.frame),
            int(msg.command),
            int(msg.current),
            int(msg.autocontinue),
            float(msg.param1),
            float(msg.param2),
            float(msg.param3),
            float(msg.param4),
            x,
            y,
            float(msg.z),
        )


def _deg_to_e7(value: float, frame: int) -> int:
    """MISSION_ITEM float coordinates to integer; degrees * 1e7 for global frames."""
    if not math.isfinite(value):
        raise ValueError("non-finite coordinate")
    if frame in _LOCAL_FRAMES:
        return int(value * 1e4)  # ArduPilot stores local-frame coordinates in 0.1 mm
    return round(value * 1e7)


_LOCAL_FRAMES = frozenset({mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_ENU})


@dataclass
class _Upload:
    sysid: int
    compid: int
    count: int
    reply: Reply
    items: list[MissionItem] = field(default_factory=list)
    last_receive: float = 0.0
    last_request: float = 0.0

    @property
    def next_seq(self) -> int:
        return len(self.items)


@dataclass
class MissionServer:
    """Mission storage and the protocol state machine. ``now`` is simulated time (s)."""

    home_lat_e7: int
    home_lon_e7: int
    home_alt_m: float = 0.0
    items: list[MissionItem] = field(default_factory=list)  # seq 1..n (home excluded)
    current_seq: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    on_event: Callable[[int, str], None] | None = None
    _upload: _Upload | None = None

    @property
    def count(self) -> int:
        """Items including home (what MISSION_COUNT reports)."""
        return len(self.items) + 1

    @property
    def receiving(self) -> bool:
        return self._upload is not None

    def _reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def home_item(self) -> MissionItem:
        return MissionItem(
            0,
            mavlink.MAV_FRAME_GLOBAL,
            mavlink.MAV_CMD_NAV_WAYPOINT,
            1 if self.current_seq == 0 else 0,
            1,
            0.0,
            0.0,
            0.0,
            0.0,
            self.home_lat_e7,
            self.home_lon_e7,
            self.home_alt_m,
        )

    def item(self, seq: int) -> MissionItem:
        """Item ``seq`` as a download returns it (0 = home)."""
        if seq == 0:
            return self.home_item()
        it = self.items[seq - 1]
        return replace(it, current=1 if seq == self.current_seq else 0)

    # --- message entry point -------------------------------------------------------------------

    def handle(self, msg: Any, reply: Reply, now: float) -> bool:
        """Handle one mission-protocol message; False if it is not one."""
        kind = msg.get_type()
        handler = _HANDLERS.get(kind)
        if handler is None:
            return False
        mission_type = getattr(msg, "mission_type", MISSION_TYPE)
        if mission_type != MISSION_TYPE:
            self._reject(f"{kind}: mission_type {mission_type} unsupported")
            reply(self._ack(msg, mavlink.MAV_MISSION_UNSUPPORTED, mission_type))
            return True
        handler(self, msg, reply, now)
        return True

    def _ack(self, msg: Any, result: int, mission_type: int = MISSION_TYPE) -> Any:
        return mavlink.MAVLink_mission_ack_message(
            msg.get_srcSystem(), msg.get_srcComponent(), result, mission_type
        )

    def _request(self, up: _Upload, now: float) -> None:
        up.last_request = now
        up.reply(
            mavlink.MAVLink_mission_request_int_message(
                up.sysid, up.compid, up.next_seq, MISSION_TYPE
            )
        )

    # --- upload -------------------------------------------------------------------------------

    def _on_count(self, msg: Any, reply: Reply, now: float) -> None:
        up = self._upload
        if up is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != (
            up.sysid,
            up.compid,
        ):
            self._reject("MISSION_COUNT: upload already in progress")
            reply(self._ack(msg, mavlink.MAV_MISSION_DENIED))
            return
        count = int(msg.count)
        if count > MAX_ITEMS:
            self._reject("MISSION_COUNT: too many items")
            reply(self._ack(msg, mavlink.MAV_MISSION_NO_SPACE))
            self._event(4, f"Only {MAX_ITEMS} items are supported")
            return
        if count == 0:
            self._upload = None
            self.items = []
            self.current_seq = 0
            reply(self._ack(msg, mavlink.MAV_MISSION_ACCEPTED))
            return
        self._upload = _Upload(
            msg.get_srcSystem(), msg.get_srcComponent(), count, reply, last_receive=now
        )
        self._request(self._upload, now)

    def _on_item(self, msg: Any, reply: Reply, now: float) -> None:
        up = self._upload
        if up is None:
            self._reject(f"{msg.get_type()}: no upload in progress")
            reply(self._ack(msg, mavlink.MAV_MISSION_ERROR))
            return
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (up.sysid, up.compid):
            self._reject(f"{msg.get_type()}: not from the uploader")
            reply(self._ack(msg, mavlink.MAV_MISSION_DENIED))
            return
        if int(msg.seq) != up.next_seq:
            self._reject(f"{msg.get_type()}: seq {msg.seq}, expected {up.next_seq}")
            reply(self._ack(msg, mavlink.MAV_MISSION_INVALID_SEQUENCE))
            return
        try:
            item = MissionItem.from_msg(msg)
        except (ValueError, OverflowError):
            self._reject(f"{msg.get_type()}: invalid coordinates")
            reply(self._ack(msg, mavlink.MAV_MISSION_INVALID))
            self._upload = None
            return
        up.items.append(item)
        up.last_receive = now
        if up.next_seq >= up.count:
            self.items = up.items[1:]  # seq 0 is home: not kept
            self.current_seq = 1 if self.items else 0
            self._upload = None
            reply(self._ack(msg, mavlink.MAV_MISSION_ACCEPTED))
            self._event(6, f"Mission: {len(self.items)} items received")
            return
        self._request(up, now)

    def update(self, now: float) -> None:
        """Timeouts of an upload in progress: resend the request, or cancel."""
        up = self._upload
        if up is None:
            return
        if now - up.last_receive > UPLOAD_TIMEOUT_S:
            self._upload = None
            self._reject("mission upload timed out")
            up.reply(
                mavlink.MAVLink_mission_ack_message(
                    up.sysid, up.compid, mavlink.MAV_MISSION_OPERATION_CANCELLED, MISSION_TYPE
                )
            )
            return
        if now - up.last_request > REQUEST_RESEND_S:
            self._request(up, now)

    # --- download, clear, current -------------------------------------------------------------

    def _on_request_list(self, msg: Any, reply: Reply, now: float) -> None:
        if self._upload is not None:
            self._reject("MISSION_REQUEST_LIST: upload in progress")
            reply(self._ack(msg, mavlink.MAV_MISSION_DENIED))
            return
        reply(
            mavlink.MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), self.count, MISSION_TYPE
            )
        )

    def _on_request(self, msg: Any, reply: Reply, now: float) -> None:
        if self._upload is not None:
            # an uploader might ask for items only in the wrong direction
            self._reject(f"{msg.get_type()}: upload in progress")
            reply(self._ack(msg, mavlink.MAV_MISSION_DENIED))
            return
        seq = int(msg.seq)
        if not 0 <= seq < self.count:
            self._reject(f"{msg.get_type()}: seq {seq} out of range")
            reply(self._ack(msg, mavlink.MAV_MISSION_INVALID_SEQUENCE))
            return
        it = self.item(seq)
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if msg.get_type() == "MISSION_REQUEST":
            local = it.frame in _LOCAL_FRAMES
            scale = 1e-4 if local else 1e-7
            reply(
                mavlink.MAVLink_mission_item_message(
                    sysid, compid, it.seq, it.frame, it.command, it.current, it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, it.x * scale, it.y * scale, it.z,
                    MISSION_TYPE,
                )
            )  # fmt: skip
            return
        reply(
            mavlink.MAVLink_mission_item_int_message(
                sysid, compid, it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, MISSION_TYPE,
            )
        )  # fmt: skip

    def _on_clear_all(self, msg: Any, reply: Reply, now: float) -> None:
        if self._upload is not None:
            self._reject("MISSION_CLEAR_ALL: upload in progress")
            reply(self._ack(msg, mavlink.MAV_MISSION_ERROR))
            return
        self.items = []
        self.current_seq = 0
        reply(self._ack(msg, mavlink.MAV_MISSION_ACCEPTED))

    def _on_set_current(self, msg: Any, reply: Reply, now: float) -> None:
        if not self.set_current(int(msg.seq)):
            self._reject(f"MISSION_SET_CURRENT: seq {msg.seq} out of range")
            return
        reply(self.current_message())

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` current (0 < seq < count, or 0 on an empty mission)."""
        if not 0 <= seq < self.count or (seq == 0 and self.items):
            return False
        self.current_seq = seq
        return True

    def current_message(self) -> Any:
        """MISSION_CURRENT: current seq, total items (home excluded), mission state."""
        state = (
            mavlink.MISSION_STATE_NO_MISSION
            if not self.items
            else mavlink.MISSION_STATE_NOT_STARTED
        )
        return mavlink.MAVLink_mission_current_message(self.current_seq, len(self.items), state, 0)

    def _event(self, severity: int, text: str) -> None:
        if self.on_event is not None:
            self.on_event(severity, text)


_HANDLERS: dict[str, Callable[[MissionServer, Any, Reply, float], None]] = {
    "MISSION_COUNT": MissionServer._on_count,
    "MISSION_ITEM_INT": MissionServer._on_item,
    "MISSION_ITEM": MissionServer._on_item,
    "MISSION_REQUEST_LIST": MissionServer._on_request_list,
    "MISSION_REQUEST_INT": MissionServer._on_request,
    "MISSION_REQUEST": MissionServer._on_request,
    "MISSION_CLEAR_ALL": MissionServer._on_clear_all,
    "MISSION_SET_CURRENT": MissionServer._on_set_current,
    "MISSION_ACK": lambda self, msg, reply, now: None,
}
