"""The MAVLink mission protocol, ground-station side: upload and download with pymavlink.

Upload (mavlink.io "Mission Protocol"; the vehicle side is ArduPilot's
``libraries/GCS_MAVLink/MissionItemProtocol.cpp``)::

    GCS  MISSION_COUNT(n)            ->  vehicle
         <-  MISSION_REQUEST_INT(0)      (ArduPilot also sends the legacy MISSION_REQUEST)
    GCS  MISSION_ITEM_INT(0)         ->
         ...                             until seq n-1
         <-  MISSION_ACK(MAV_MISSION_ACCEPTED, or the failure: NO_SPACE, DENIED, ...)

Download::

    GCS  MISSION_REQUEST_LIST        ->
         <-  MISSION_COUNT(n)
    GCS  MISSION_REQUEST_INT(i)      ->  for i in 0..n-1
         <-  MISSION_ITEM_INT(i)         (or MISSION_ITEM)
    GCS  MISSION_ACK(ACCEPTED)       ->

Losses are repaired by timeouts on our side: with no answer within ``timeout_s`` the last
message is sent again (MISSION_COUNT, the last item, or the request), up to ``retries`` times
in a row; any progress resets the count. Answers that make no progress (the same item
requested again, a repeated MISSION_COUNT) do not extend the transfer: with no progress for
``stall_s`` (default ``(retries + 1) * timeout_s``) it fails by name, saying what the vehicle
kept sending ("the vehicle requested item 0 37 times without progress for 9.0 s"). The
vehicle re-requests on its own too (ArduPilot after 1 s, ``MissionItemProtocol::update``),
and answers a repeated item it has already stored with a request for the next one, so
duplicates are harmless. A failure is reported by
name: the MAV_MISSION_RESULT of a MISSION_ACK (``MAV_MISSION_NO_SPACE``, ...), or
``timeout`` with what was awaited.

The sessions (:class:`Uploader`, :class:`Downloader`) are sans-IO: ``start``, ``handle(msg)``
and ``poll(now)`` return the messages to send, so the daemon can drive them on its own link
and the tests with messages built in memory. :class:`~.exchange.MissionExchange` drives one
over the same asyncio :class:`~usv_companion.mavlink.link.Link` (and signing) as the daemon;
this module does no I/O and imports neither asyncio nor sockets.

No vehicle reply raises anything but a named :class:`ProtocolError` (through the session's
``error``): a MISSION_ITEM(_INT) that is not a mission item (an infinite parameter, a NaN or
out-of-range latitude/longitude where the command needs a position, a coordinate that does
not fit an int32) fails the download naming the item, the field and the message type. NaN is
kept where MAVLink gives it a meaning ("NaN or INT32_MAX may be used in float/integer params
to indicate optional/default values", MISSION_ITEM_INT in common.xml): in param1-4 and z, and
in x/y of a command without a position (as INT32_MAX, the MISSION_ITEM_INT spelling).

:func:`compare_items` checks a read-back mission against the one uploaded, field by field, as
the vehicle stores it; :meth:`.exchange.MissionExchange.upload` uses it to verify an upload.
"""

from __future__ import annotations

import math
import os
import struct
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ..errors import ProtocolError
from .items import GLOBAL_FRAMES, MissionItem

MISSION_TYPE = mavlink2.MAV_MISSION_TYPE_MISSION
ACCEPTED = mavlink2.MAV_MISSION_ACCEPTED
GCS_SYSTEM = 255  # a ground station's usual system id
GCS_COMPONENT = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190
DEFAULT_TIMEOUT_S = 1.0
DEFAULT_RETRIES = 8
HEARTBEAT_TIMEOUT_S = 5.0
INT32_MAX = 2**31 - 1  # "no value" in an integer field of MISSION_ITEM_INT (common.xml)
# Commands whose x/y are plain parameters, not latitude/longitude (AP_Mission.cpp,
# convert_MISSION_ITEM_to_MISSION_ITEM_INT: every other command has x/y as lat/lon).
XY_NOT_LATLON = frozenset(
    {
        mavlink2.MAV_CMD_DO_DIGICAM_CONTROL,
        mavlink2.MAV_CMD_DO_DIGICAM_CONFIGURE,
        mavlink2.MAV_CMD_NAV_ATTITUDE_TIME,
        mavlink2.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    }
)
# The frame an autopilot reports back for the one we sent: AP_Mission stores a location's
# altitude frame, not the wire encoding, and answers MAV_FRAME_GLOBAL or
# MAV_FRAME_GLOBAL_RELATIVE_ALT (AP_Mission::mission_cmd_to_mavlink_int).
_SAME_FRAME = {
    mavlink2.MAV_FRAME_GLOBAL_INT: mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
ALT_RESOLUTION_M = 0.01  # AP_Mission stores a location's altitude in whole cm

Progress = Callable[[int, int], None]  # (items done, total)


def result_name(code: int) -> str:
    """The MAV_MISSION_RESULT name of a MISSION_ACK type, e.g. ``MAV_MISSION_NO_SPACE``."""
    entry = mavlink2.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {code}"


def item_message(it: MissionItem, target_system: int, target_component: int) -> Any:
    return mavlink2.MAVLink_mission_item_int_message(
        target_system,
        target_component,
        it.seq,
        it.frame,
        it.command,
        it.current,
        it.autocontinue,
        it.param1,
        it.param2,
        it.param3,
        it.param4,
        it.x,
        it.y,
        it.z,
        MISSION_TYPE,
    )


def item_from_message(msg: Any) -> MissionItem:
    """MISSION_ITEM_INT, or legacy MISSION_ITEM (float degrees), as an item.

    Raises
    ------
    ProtocolError
        The message is not a mission item we can hold, naming the item, the field and the
        message type: an infinite float; a latitude/longitude that is NaN or out of range
        where the command has a position; a coordinate that does not fit an int32.
    """
    mtype = msg.get_type()
    seq, command, frame = int(msg.seq), int(msg.command), int(msg.frame)

    def bad(name: str, value: float, why: str) -> ProtocolError:
        shown = from_float32(value) if isinstance(value, float) else value  # as it was sent
        return ProtocolError(
            f"the vehicle sent a bad mission item: {mtype} seq {seq} "
            f"({_command_label(command)}) has {name} = {shown!r}: {why}"
        )

    floats = {}
    for name in ("param1", "param2", "param3", "param4", "z"):
        v = float(getattr(msg, name))
        if math.isinf(v):
            raise bad(name, v, "infinite (MAVLink allows NaN here, for a default, never inf)")
        floats[name] = v
    positioned = MissionItem(seq, command, frame).has_position
    latlon = frame in GLOBAL_FRAMES and command not in XY_NOT_LATLON
    xy: list[int] = []
    for name, limit in (("x", 90.0), ("y", 180.0)):
        label = f"{name} ({'latitude' if name == 'x' else 'longitude'})" if latlon else name
        raw = getattr(msg, name)
        if mtype == "MISSION_ITEM":
            v = float(raw)
            if math.isnan(v) and not positioned:
                xy.append(INT32_MAX)  # "no value" (common.xml, MISSION_ITEM_INT)
                continue
            if not math.isfinite(v):
                raise bad(label, v, "not a number where the command needs a position")
            if latlon and not -limit <= v <= limit:
                raise bad(label, v, f"out of range (at most {limit:g} degrees)")
            # float degrees, except where the frame is not a coordinate frame
            scaled = frame != mavlink2.MAV_FRAME_MISSION and command not in XY_NOT_LATLON
            n = round(v * 1e7) if scaled else round(v)
            if not -(2**31) <= n <= INT32_MAX:
                raise bad(label, v, "does not fit the int32 of MISSION_ITEM_INT")
            xy.append(n)
        else:
            n = int(raw)
            if positioned and not -limit * 1e7 <= n <= limit * 1e7:
                raise bad(label, n, f"out of range (at most {limit:g} degrees x 1e7)")
            xy.append(n)
    return MissionItem(
        seq,
        command,
        frame,
        from_float32(floats["param1"]),
        from_float32(floats["param2"]),
        from_float32(floats["param3"]),
        from_float32(floats["param4"]),
        xy[0],
        xy[1],
        from_float32(floats["z"]),
        int(msg.current),
        int(msg.autocontinue),
    )


def _command_label(command: int) -> str:
    cmd = mavlink2.enums["MAV_CMD"].get(command)
    return cmd.name if cmd is not None else f"MAV_CMD {command}"


def from_float32(v: float) -> float:
    """A MAVLink float parameter (float32 on the wire) as the decimal it most likely was:
    its shortest form to float32 precision, so 1.2 comes back as 1.2, not 1.2000000476837158."""
    v = float(v)
    if not math.isfinite(v):
        return v
    return float(f"{v:.7g}")


@dataclass
class _Session:
    """Common state: who we talk to, the timer, the outcome, a transcript."""

    target_system: int
    target_component: int
    timeout_s: float = DEFAULT_TIMEOUT_S
    retries: int = DEFAULT_RETRIES
    progress: Progress | None = None
    log: Callable[[str], None] | None = None
    done: bool = False
    error: ProtocolError | None = None
    resends: int = 0
    ignored: int = 0
    started_at: float = 0.0
    finished_at: float = 0.0
    stall_s: float | None = None  # longest time without progress (s); None: see stall_limit_s
    _deadline: float = 0.0
    _tries: int = 0
    _last: list[Any] = field(default_factory=list)
    _progress_at: float = 0.0  # when the transfer last made progress
    _unproductive: dict[str, int] = field(default_factory=dict)  # answers since then

    @property
    def stall_limit_s(self) -> float:
        """The longest time without progress before failing (s): ``stall_s``, by default
        ``(retries + 1) * timeout_s``, the time a silent vehicle takes to fail."""
        if self.stall_s is not None:
            return self.stall_s
        return (self.retries + 1) * self.timeout_s

    @property
    def deadline(self) -> float:
        """When :meth:`poll` must run next (monotonic seconds): the next resend, or the end
        of the time allowed without progress, whichever comes first."""
        if not self._unproductive:
            return self._deadline
        return min(self._deadline, self._progress_at + self.stall_limit_s)

    def _progressed(self, now: float) -> None:
        self._progress_at = now
        self._tries = 0
        self._unproductive.clear()

    def _unproductive_answer(self, what: str) -> None:
        """Count an answer that moves nothing on (``what`` the vehicle did, e.g.
        "requested item 0"); :meth:`poll` names the commonest one if the transfer stalls."""
        self._unproductive[what] = self._unproductive.get(what, 0) + 1

    def _note(self, text: str) -> None:
        if self.log is not None:
            self.log(text)

    def _send(self, msgs: list[Any], now: float, progress: bool) -> list[Any]:
        """Send ``msgs``, remember them for a resend, and rearm the timer."""
        self._last = msgs
        self._deadline = now + self.timeout_s
        if progress:
            self._progressed(now)
        for m in msgs:
            self._note(f"-> {_describe(m)}")
        return msgs

    def _fail(self, now: float, reason: str) -> list[Any]:
        self.done = True
        self.finished_at = now
        self.error = ProtocolError(reason)
        self._note(f"failed: {reason}")
        return []

    def _from_vehicle(self, msg: Any) -> bool:
        ok = msg.get_srcSystem() == self.target_system and (
            getattr(msg, "mission_type", MISSION_TYPE) == MISSION_TYPE
        )
        ts = getattr(msg, "target_system", 0)
        if ok and ts not in (0, GCS_SYSTEM, self._own_system):
            ok = False
        if not ok:
            self.ignored += 1
        return ok

    _own_system: int = GCS_SYSTEM
    TYPES: ClassVar[frozenset[str]] = frozenset()  # the message types :meth:`handle` reads

    def handle(self, msg: Any, now: float) -> list[Any]:  # pragma: no cover - overridden
        raise NotImplementedError

    def consume(self, msg: Any, now: float) -> tuple[bool, list[Any]]:
        """:meth:`handle`, and whether ``msg`` was this session's: one of its message types,
        from the vehicle, for us and for the mission (not the fence or rally points)."""
        if self.done or msg.get_type() not in self.TYPES:
            return False, []
        ignored = self.ignored
        out = self.handle(msg, now)
        return self.ignored == ignored, out

    def poll(self, now: float) -> list[Any]:
        """Resend on timeout; fail after ``retries`` resends, or ``stall_limit_s``, without
        progress."""
        if self.done:
            return []
        if now >= self._deadline and self._tries >= self.retries:
            return self._fail(
                now,
                f"timeout: {self._waiting_for()} (no answer after "
                f"{self.retries + 1} tries, {self.timeout_s:g} s apart)",
            )
        # A silent vehicle ends above; one that keeps answering without progress (each answer
        # re-arms the resend timer) ends here.
        if self._unproductive and now >= self._progress_at + self.stall_limit_s:
            what, n = max(self._unproductive.items(), key=lambda kv: kv[1])
            return self._fail(
                now,
                f"the vehicle {what} {n} times without progress for "
                f"{now - self._progress_at:.1f} s ({self._waiting_for()})",
            )
        if now < self._deadline:
            return []
        self._tries += 1
        self.resends += 1
        self._note(f"   (timeout, resending: try {self._tries + 1} of {self.retries + 1})")
        return self._send(self._last, now, progress=False)

    def _waiting_for(self) -> str:  # pragma: no cover - overridden
        return "the vehicle"


@dataclass
class Uploader(_Session):
    """Upload ``items`` (seq 0 = home). ``done`` with ``error`` None means MAV_MISSION_ACCEPTED.

    Two answers are not failures, as ArduPilot sends them during a lossy upload:

    * MAV_MISSION_INVALID_SEQUENCE: our resent item arrived after the vehicle had already
      moved on (its request for the next one was lost); we send the next item at once.
    * MAV_MISSION_ERROR to a resent *last* item: the vehicle had completed the upload and its
      MISSION_ACK was lost, so the repeat found no upload in progress. We then ask for the
      mission's MISSION_COUNT; the upload is confirmed when it equals ours (``verified``).
    """

    TYPES: ClassVar[frozenset[str]] = frozenset(
        {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT"}
    )
    items: Sequence[MissionItem] = ()
    verified: bool = False
    _requested: int = -1  # highest seq requested so far
    _sent: int = -1  # seq of the last item sent
    _verifying: bool = False

    def start(self, now: float) -> list[Any]:
        self.started_at = now
        n = len(self.items)
        if n > 65535:
            return self._fail(now, f"{n} items do not fit a MISSION_COUNT (at most 65535)")
        count = mavlink2.MAVLink_mission_count_message(
            self.target_system, self.target_component, n, MISSION_TYPE
        )
        return self._send([count], now, progress=True)

    def _waiting_for(self) -> str:
        if self._verifying:
            return "no MISSION_COUNT to confirm the upload"
        if self._requested < 0:
            return "no MISSION_REQUEST for item 0 after MISSION_COUNT"
        if self._requested >= len(self.items) - 1:
            return "no MISSION_ACK after the last item"
        return f"no MISSION_REQUEST for item {self._requested + 1}"

    def _accept(self, now: float) -> list[Any]:
        self.done = True
        self.finished_at = now
        return []

    def handle(self, msg: Any, now: float) -> list[Any]:
        if self.done:
            return []
        mtype = msg.get_type()
        if mtype not in self.TYPES:
            return []
        if not self._from_vehicle(msg):
            return []
        last = len(self.items) - 1
        if mtype == "MISSION_COUNT":
            if not self._verifying:
                self._unproductive_answer("sent MISSION_COUNT")
                return []
            self._note(f"<- {_describe(msg)}")
            if int(msg.count) == len(self.items):
                self.verified = True
                return self._accept(now)
            return self._fail(
                now,
                f"the upload did not complete: the vehicle holds "
                f"{msg.count} items, not {len(self.items)}",
            )
        if mtype == "MISSION_ACK":
            self._note(f"<- {_describe(msg)}")
            if msg.type == ACCEPTED:
                # The last item may have gone unrequested (the INVALID_SEQUENCE shortcut
                # below): having sent it is what lets the vehicle accept.
                if max(self._requested, self._sent) < last:
                    return self._fail(
                        now,
                        f"MAV_MISSION_ACCEPTED after only {self._requested + 1} of "
                        f"{len(self.items)} items",
                    )
                return self._accept(now)
            if msg.type == mavlink2.MAV_MISSION_INVALID_SEQUENCE and not self._verifying:
                # Our repeat of item k arrived after the vehicle had stored it: its request for
                # k + 1 was lost. ArduPilot takes any item whose seq is the one it expects
                # (MissionItemProtocol::handle_mission_item), so send k + 1 now instead of
                # waiting for its own re-request a second later.
                # That is progress (the vehicle holds item k), and it happens at most once per
                # item: only when the item sent is the highest one requested.
                if 0 <= self._sent == self._requested < last:
                    self._sent += 1
                    nxt = self.items[self._sent].with_seq(self._sent)
                    msgs = [item_message(nxt, self.target_system, self.target_component)]
                    return self._send(msgs, now, progress=True)
                self._unproductive_answer("answered MAV_MISSION_INVALID_SEQUENCE")
                return []
            if (
                msg.type == mavlink2.MAV_MISSION_ERROR
                and self._sent == last
                and self._requested >= last - 1  # requested, or sent after INVALID_SEQUENCE
                and self.resends > 0
            ):
                self._verifying = True
                req = mavlink2.MAVLink_mission_request_list_message(
                    self.target_system, self.target_component, MISSION_TYPE
                )
                return self._send([req], now, progress=True)
            return self._fail(
                now, f"{result_name(msg.type)} (the vehicle refused the upload{self._at_item()})"
            )
        seq = int(msg.seq)
        if self._verifying:
            self._unproductive_answer(f"requested item {seq}")
            return []
        self._note(f"<- {_describe(msg)}")
        if not 0 <= seq < len(self.items):
            return self._fail(now, f"the vehicle requested item {seq} of {len(self.items)}")
        new = seq > self._requested
        if new:
            self._requested = seq
            if self.progress is not None:
                self.progress(seq, len(self.items))
        else:
            self._unproductive_answer(f"requested item {seq}")
        self._sent = seq
        it = self.items[seq]
        if it.seq != seq:
            it = it.with_seq(seq)
        return self._send(
            [item_message(it, self.target_system, self.target_component)], now, progress=new
        )

    def _at_item(self) -> str:
        return f" at item {self._sent}" if self._sent >= 0 else ""


@dataclass
class Downloader(_Session):
    """Download the vehicle's mission; ``items`` holds it when ``done`` without ``error``."""

    TYPES: ClassVar[frozenset[str]] = frozenset(
        {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"}
    )
    items: list[MissionItem] = field(default_factory=list)
    count: int | None = None
    sources: list[str] = field(default_factory=list)  # message type each item came in

    def start(self, now: float) -> list[Any]:
        self.started_at = now
        req = mavlink2.MAVLink_mission_request_list_message(
            self.target_system, self.target_component, MISSION_TYPE
        )
        return self._send([req], now, progress=True)

    def _waiting_for(self) -> str:
        if self.count is None:
            return "no MISSION_COUNT after MISSION_REQUEST_LIST"
        return f"no MISSION_ITEM_INT {len(self.items)} of {self.count}"

    def _request(self, now: float, progress: bool) -> list[Any]:
        req = mavlink2.MAVLink_mission_request_int_message(
            self.target_system, self.target_component, len(self.items), MISSION_TYPE
        )
        return self._send([req], now, progress=progress)

    def _finish(self, now: float) -> list[Any]:
        ack = mavlink2.MAVLink_mission_ack_message(
            self.target_system, self.target_component, ACCEPTED, MISSION_TYPE
        )
        self._note(f"-> {_describe(ack)}")
        self.done = True
        self.finished_at = now
        return [ack]

    def handle(self, msg: Any, now: float) -> list[Any]:
        if self.done:
            return []
        mtype = msg.get_type()
        if mtype not in self.TYPES:
            return []
        if not self._from_vehicle(msg):
            return []
        self._note(f"<- {_describe(msg)}")
        if mtype == "MISSION_ACK":
            if msg.type == ACCEPTED:
                self._unproductive_answer("sent MISSION_ACK ACCEPTED unasked")
                return []  # not an answer to anything we asked
            return self._fail(now, f"{result_name(msg.type)} (the vehicle refused the download)")
        if mtype == "MISSION_COUNT":
            if self.count is None:
                self.count = int(msg.count)
                if self.count == 0:
                    return self._finish(now)
                return self._request(now, progress=True)
            if int(msg.count) != self.count:
                return self._fail(now, "the vehicle's mission changed during the download")
            self._unproductive_answer("sent MISSION_COUNT again")
            return []  # a repeated COUNT: our first request is on its way
        if self.count is None:
            self._unproductive_answer(f"sent {mtype} before MISSION_COUNT")
            return []
        seq = int(msg.seq)
        if seq != len(self.items):
            self._unproductive_answer(f"sent item {seq} instead of {len(self.items)}")
            return []  # a duplicate or a stray item: the pending request stands
        try:
            item = item_from_message(msg)
        except ProtocolError as exc:
            return self._fail(now, str(exc))
        self.items.append(item)
        self.sources.append(mtype)
        if self.progress is not None:
            self.progress(len(self.items), self.count)
        if len(self.items) == self.count:
            return self._finish(now)
        return self._request(now, progress=True)


def _describe(msg: Any) -> str:
    t = msg.get_type()
    if t == "MISSION_COUNT":
        return f"MISSION_COUNT count={msg.count}"
    if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
        return f"{t} seq={msg.seq}"
    if t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
        cmd = mavlink2.enums["MAV_CMD"].get(msg.command)
        name = cmd.name.removeprefix("MAV_CMD_") if cmd is not None else str(msg.command)
        return f"{t} seq={msg.seq} {name}"
    if t == "MISSION_ACK":
        return f"MISSION_ACK {result_name(msg.type)}"
    return t


# --------------------------------------------------------------------------- outcomes


@dataclass(frozen=True)
class Transfer:
    """How a transfer went. ``verified``: an upload read back and found identical
    (:func:`compare_items`), which took ``verify_seconds`` more."""

    items: list[MissionItem]
    seconds: float
    resends: int
    verified: bool = False
    verify_seconds: float = 0.0


# --------------------------------------------------------------------------- verification


def _f32(v: float) -> float:
    """``v`` as the float32 MAVLink carries."""
    return float(struct.unpack("<f", struct.pack("<f", v))[0])


def _f32_ulp(v: float) -> float:
    """The spacing of float32 values around ``v``."""
    if v == 0.0:
        return 2.0**-149
    _, e = math.frexp(abs(v))
    return 2.0 ** (e - 24)


def _same_float(sent: float, held: float) -> bool:
    """A float32 parameter as stored: equal, or anything where we sent NaN ("NaN ... may be
    used ... to indicate optional/default values", common.xml MISSION_ITEM_INT: the vehicle
    stores its default, e.g. AP_Mission an integer field's 0)."""
    if math.isnan(sent):
        return True
    return _f32(sent) == _f32(held)


def _same_xy(sent: int, held: int, scaled: bool, legacy: bool) -> bool:
    """x/y: the int32 itself for MISSION_ITEM_INT; through the vehicle's float32 (degrees when
    ``scaled``) for a legacy MISSION_ITEM, to two float32 steps (the vehicle's int-to-float
    arithmetic, AP_Mission::convert_MISSION_ITEM_INT_to_MISSION_ITEM, rounds once more)."""
    if not legacy or sent == held:
        return sent == held
    value = sent / 1e7 if scaled else float(sent)
    step = 2.0 * _f32_ulp(value) * (1e7 if scaled else 1.0)
    return abs(held - sent) <= step + 1.0


def _same_frame(sent: MissionItem, held: MissionItem) -> bool:
    a, b = _SAME_FRAME.get(sent.frame, sent.frame), _SAME_FRAME.get(held.frame, held.frame)
    if a == b:
        return True
    # AP_Mission keeps no frame for a command without a location and reports 0
    # (AP_Mission::mission_cmd_to_mavlink_int: "packet.frame = 0")
    return a == mavlink2.MAV_FRAME_MISSION and b == mavlink2.MAV_FRAME_GLOBAL


def item_difference(
    sent: MissionItem, held: MissionItem, source: str = "MISSION_ITEM_INT"
) -> tuple[str, str, str] | None:
    """The first field where the vehicle's ``held`` item is not the ``sent`` one, as
    (field, sent value, held value); None when they agree.

    Compared as the vehicle stores them: command; frame (the ``_INT`` frames as their plain
    twins, and a frame-less command's MAV_FRAME_MISSION as 0, as AP_Mission reports them);
    param1-4 as float32 (a NaN sent matches anything: it asked for the vehicle's default);
    x, y as int32 1e-7 degrees (MISSION_ITEM_INT) or as float32 degrees (``source``
    MISSION_ITEM); z to ``ALT_RESOLUTION_M`` (AP_Mission keeps whole centimetres). Not
    compared: ``current`` (the vehicle's) and ``autocontinue`` (AP_Mission always reports 1).
    """
    if sent.command != held.command:
        return "command", _command_label(sent.command), _command_label(held.command)
    if not _same_frame(sent, held):
        return "frame", _frame_label(sent.frame), _frame_label(held.frame)
    for name in ("param1", "param2", "param3", "param4"):
        a, b = getattr(sent, name), getattr(held, name)
        if not _same_float(a, b):
            return name, f"{a:g}", f"{b:g}"
    legacy = source == "MISSION_ITEM"
    scaled = sent.frame != mavlink2.MAV_FRAME_MISSION and sent.command not in XY_NOT_LATLON
    for name in ("x", "y"):
        a, b = getattr(sent, name), getattr(held, name)
        if not _same_xy(a, b, scaled, legacy):
            return name, str(a), str(b)
    if not math.isnan(sent.z) and not abs(_f32(sent.z) - _f32(held.z)) <= ALT_RESOLUTION_M:
        return "z", f"{sent.z:g}", f"{held.z:g}"
    return None


def compare_items(
    sent: Sequence[MissionItem], held: Sequence[MissionItem], sources: Sequence[str] = ()
) -> None:
    """Check the mission read back from the vehicle (``held``, each item's message type in
    ``sources``) against the one uploaded (``sent``), item by item (:func:`item_difference`).
    Item 0 is home, which the vehicle keeps as its own (AP_Mission), so it is not compared.

    Raises
    ------
    ProtocolError
        Naming the first item and field that differ, or the counts.
    """
    if len(held) != len(sent):
        raise ProtocolError(
            f"verification failed: the vehicle holds {len(held)} items, not the "
            f"{len(sent)} uploaded"
        )
    for k in range(1, len(sent)):
        source = sources[k] if k < len(sources) else "MISSION_ITEM_INT"
        diff = item_difference(sent[k], held[k], source)
        if diff is not None:
            name, want, got = diff
            raise ProtocolError(
                f"verification failed: item {k} ({_command_label(sent[k].command)}) differs "
                f"in {name}: sent {want}, the vehicle holds {got}"
            )


def _frame_label(frame: int) -> str:
    entry = mavlink2.enums["MAV_FRAME"].get(frame)
    return entry.name if entry is not None else f"MAV_FRAME {frame}"


def mission_from_items(
    items: Sequence[MissionItem],
    name: str = "vehicle",
    smoothing: float | None = 0.5,
    template: Any = None,
    default_speed: float | None = None,
) -> Any:
    """Vehicle items -> a validated Mission (through the YAML document and the loader)."""
    from .items import DEFAULT_SPEED_M_S, document_to_yaml, items_to_document
    from .loader import load_mission_text

    doc = items_to_document(
        items,
        name=name,
        default_speed=default_speed if default_speed is not None else DEFAULT_SPEED_M_S,
        smoothing=smoothing,
        template=template,
    )
    return load_mission_text(document_to_yaml(doc), f"<{name} mission>")


def stderr_progress(label: str, min_items: int = 20) -> Progress:
    """Progress on stderr for long transfers: a bar on a terminal, else a line per 10 %."""
    state = {"shown": -1}

    def show(done: int, total: int) -> None:
        if total < min_items:
            return
        frac = (done + 1) / total if label == "upload" else done / total
        frac = min(1.0, frac)
        if sys.stderr.isatty():
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r{label} [{bar:<30}] {round(frac * total)}/{total} items")
            if frac >= 1.0:
                sys.stderr.write("\n")
        else:
            step = int(frac * 10)
            if step > state["shown"]:
                state["shown"] = step
                sys.stderr.write(f"{label}: {round(frac * total)}/{total} items\n")
        sys.stderr.flush()

    return show
