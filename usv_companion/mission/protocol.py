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
in a row; any progress resets the count. The vehicle re-requests on its own too (ArduPilot
after 1 s, ``MissionItemProtocol::update``), and answers a repeated item it has already
stored with a request for the next one, so duplicates are harmless. A failure is reported by
name: the MAV_MISSION_RESULT of a MISSION_ACK (``MAV_MISSION_NO_SPACE``, ...), or
``timeout`` with what was awaited.

The sessions (:class:`Uploader`, :class:`Downloader`) are sans-IO: ``start``, ``handle(msg)``
and ``poll(now)`` return the messages to send, so the daemon can drive them on its own link
and the tests with messages built in memory. :class:`~.exchange.MissionExchange` drives one
over the same asyncio :class:`~usv_companion.mavlink.link.Link` (and signing) as the daemon;
this module does no I/O and imports neither asyncio nor sockets.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ..errors import ProtocolError
from .items import MissionItem

MISSION_TYPE = mavlink2.MAV_MISSION_TYPE_MISSION
ACCEPTED = mavlink2.MAV_MISSION_ACCEPTED
GCS_SYSTEM = 255  # a ground station's usual system id
GCS_COMPONENT = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190
DEFAULT_TIMEOUT_S = 1.0
DEFAULT_RETRIES = 8
HEARTBEAT_TIMEOUT_S = 5.0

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
    """MISSION_ITEM_INT, or legacy MISSION_ITEM (float degrees), as an item."""
    if msg.get_type() == "MISSION_ITEM" and msg.frame != mavlink2.MAV_FRAME_MISSION:
        x, y = round(msg.x * 1e7), round(msg.y * 1e7)
    else:
        x, y = int(msg.x), int(msg.y)
    return MissionItem(
        int(msg.seq),
        int(msg.command),
        int(msg.frame),
        from_float32(msg.param1),
        from_float32(msg.param2),
        from_float32(msg.param3),
        from_float32(msg.param4),
        x,
        y,
        from_float32(msg.z),
        int(msg.current),
        int(msg.autocontinue),
    )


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
    _deadline: float = 0.0
    _tries: int = 0
    _last: list[Any] = field(default_factory=list)

    @property
    def deadline(self) -> float:
        """When :meth:`poll` must run next (monotonic seconds)."""
        return self._deadline

    def _note(self, text: str) -> None:
        if self.log is not None:
            self.log(text)

    def _send(self, msgs: list[Any], now: float, progress: bool) -> list[Any]:
        """Send ``msgs``, remember them for a resend, and rearm the timer."""
        self._last = msgs
        self._deadline = now + self.timeout_s
        if progress:
            self._tries = 0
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
        """Resend on timeout; fail after ``retries`` resends without progress."""
        if self.done or now < self._deadline:
            return []
        if self._tries >= self.retries:
            return self._fail(
                now,
                f"timeout: {self._waiting_for()} (no answer after "
                f"{self.retries + 1} tries, {self.timeout_s:g} s apart)",
            )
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
                if 0 <= self._sent == self._requested < last:
                    self._sent += 1
                    nxt = self.items[self._sent].with_seq(self._sent)
                    msgs = [item_message(nxt, self.target_system, self.target_component)]
                    return self._send(msgs, now, progress=False)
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
        if self._verifying:
            return []
        seq = int(msg.seq)
        self._note(f"<- {_describe(msg)}")
        if not 0 <= seq < len(self.items):
            return self._fail(now, f"the vehicle requested item {seq} of {len(self.items)}")
        new = seq > self._requested
        if new:
            self._requested = seq
            if self.progress is not None:
                self.progress(seq, len(self.items))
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
            return []  # a repeated COUNT: our first request is on its way
        if self.count is None:
            return []
        seq = int(msg.seq)
        if seq != len(self.items):
            return []  # a duplicate or a stray item: the pending request stands
        self.items.append(item_from_message(msg))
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
    """How a transfer went."""

    items: list[MissionItem]
    seconds: float
    resends: int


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
