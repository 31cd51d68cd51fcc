"""A UDP relay between usv-sitl and the daemon that a test controls and listens to.

    usv-sitl --out udp:127.0.0.1:SITL_PORT <-> relay <-> run --connect udpout:127.0.0.1:DAEMON_PORT

The relay binds both ports itself (port 0, so tests run in parallel), forwards every datagram
to the other side, and parses both directions with pymavlink, keeping each message with its
arrival time (``time.monotonic``). The test can:

* read the vehicle's telemetry as the SITL sent it (``from_vehicle``): the ground truth the
  daemon's errors are measured against, independent of the daemon's own belief;
* read what the daemon sent (``to_vehicle``): set-points, heartbeats, STATUSTEXT;
* cut the link (``cut = True`` drops both directions; the relay still records what arrives);
* inject its own messages to the vehicle (``send_to_vehicle``) as another GCS would;
* learn the daemon's address (``daemon_addr``) to flood it;
* drop one stream to the daemon (``drop_types``: a datagram whose messages are all of these
  types is not forwarded), delay (``delay_s``) and duplicate (``duplicate``) what goes to the
  daemon, and inject frames into the daemon as if from the vehicle (``send_to_daemon``);
  ``forwarded`` keeps what actually went on to the daemon, with its send time.

Everything runs in one thread with a selector; :meth:`wait_for` blocks on a condition with a
timeout, never on a fixed sleep.
"""

from __future__ import annotations

import heapq
import itertools
import os
import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .net import LOOPBACK


@dataclass(frozen=True)
class Seen:
    """A message the relay saw, with its arrival time."""

    t: float
    msg: Any


class _Sink:
    def __init__(self) -> None:
        self.buf = b""

    def write(self, data: bytes) -> None:
        self.buf = data


class MavRelay:
    """See the module docstring. Use as a context manager; the thread stops on exit."""

    def __init__(self, source_system: int = 250, source_component: int = 190) -> None:
        self.sitl_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sitl_sock.bind((LOOPBACK, 0))
        self.daemon_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.daemon_sock.bind((LOOPBACK, 0))
        self.sitl_addr: tuple[str, int] | None = None
        self.daemon_addr: tuple[str, int] | None = None
        self.cut = False
        self.from_vehicle: list[Seen] = []
        self.to_vehicle: list[Seen] = []
        self.forwarded: list[Seen] = []  # what went on to the daemon (genuine and injected)
        self.drop_types: frozenset[str] = frozenset()
        self.delay_s = 0.0  # added to every datagram to the daemon (s)
        self.duplicate = False  # every datagram to the daemon twice
        self._due: list[tuple[float, int, bytes, list[Any]]] = []  # (when, seq, data, msgs)
        self._seq = itertools.count()
        self._lock = threading.Lock()
        self.cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavrelay", daemon=True)
        self._parse_vehicle = mavlink2.MAVLink(None)
        self._parse_vehicle.robust_parsing = True
        self._parse_daemon = mavlink2.MAVLink(None)
        self._parse_daemon.robust_parsing = True
        self._sink = _Sink()
        self._mav = mavlink2.MAVLink(self._sink, source_system, source_component)

    @property
    def sitl_port(self) -> int:
        return int(self.sitl_sock.getsockname()[1])

    @property
    def daemon_port(self) -> int:
        return int(self.daemon_sock.getsockname()[1])

    def __enter__(self) -> MavRelay:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sitl_sock.close()
        self.daemon_sock.close()

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.sitl_sock, selectors.EVENT_READ, "sitl")
        sel.register(self.daemon_sock, selectors.EVENT_READ, "daemon")
        while not self._stop.is_set():
            self._flush_due()
            with self._lock:
                wait = 0.1 if not self._due else self._due[0][0] - time.monotonic()
            for key, _ in sel.select(timeout=min(0.1, max(0.0, wait))):
                sock = key.fileobj
                assert isinstance(sock, socket.socket)
                try:
                    data, addr = sock.recvfrom(65536)
                except OSError:
                    continue
                t = time.monotonic()
                if key.data == "sitl":
                    self.sitl_addr = addr
                    msgs = self._record(self._parse_vehicle, data, t, self.from_vehicle)
                    types = {m.get_type() for m in msgs}
                    if types and types <= self.drop_types:
                        continue
                    if not self.cut:
                        self._to_daemon(data, msgs, t + self.delay_s)
                        if self.duplicate:
                            self._to_daemon(data, msgs, t + self.delay_s)
                else:
                    self.daemon_addr = addr
                    self._record(self._parse_daemon, data, t, self.to_vehicle)
                    if not self.cut and self.sitl_addr is not None:
                        self.sitl_sock.sendto(data, self.sitl_addr)
        sel.close()

    def _record(self, parser: Any, data: bytes, t: float, into: list[Seen]) -> list[Any]:
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # robust parsing should not raise; a test relay never dies of it
            msgs = []
        msgs = [m for m in msgs if m.get_type() != "BAD_DATA"]
        with self.cond:
            into.extend(Seen(t, m) for m in msgs)
            self.cond.notify_all()
        return msgs

    def _to_daemon(self, data: bytes, msgs: list[Any], when: float) -> None:
        with self._lock:
            heapq.heappush(self._due, (when, next(self._seq), data, msgs))
        self._flush_due()

    def _flush_due(self) -> None:
        """Send every datagram to the daemon whose time has come, in order."""
        while True:
            with self._lock:
                if not self._due or self._due[0][0] > time.monotonic():
                    return
                _, _, data, msgs = heapq.heappop(self._due)
            if self.daemon_addr is None:
                continue
            self.daemon_sock.sendto(data, self.daemon_addr)
            t = time.monotonic()
            with self.cond:
                self.forwarded.extend(Seen(t, m) for m in msgs)
                self.cond.notify_all()

    def send_to_daemon(self, msg: Any, sysid: int = 1, compid: int = 1) -> float:
        """Inject ``msg`` into the daemon as system ``sysid`` (the vehicle's by default), from
        the vehicle's side of the relay; returns when it was sent (``time.monotonic``)."""
        if self.daemon_addr is None:
            raise AssertionError("the daemon has not sent anything to the relay yet")
        sink = _Sink()
        mavlink2.MAVLink(sink, sysid, compid).send(msg)
        self._to_daemon(sink.buf, [msg], time.monotonic())
        return time.monotonic()

    def send_to_vehicle(self, msg: Any) -> None:
        """Send a message to the SITL as this relay's own system (a second GCS)."""
        if self.sitl_addr is None:
            raise AssertionError("the SITL has not sent anything to the relay yet")
        self._mav.send(msg)
        self.sitl_sock.sendto(self._sink.buf, self.sitl_addr)

    def wait_for(
        self,
        direction: str,
        pred: Callable[[Any], bool],
        timeout: float,
        after: float = 0.0,
        what: str = "message",
    ) -> Seen:
        """The first message in ``direction`` ('from_vehicle' or 'to_vehicle') that arrived at
        or after ``after`` and satisfies ``pred``; AssertionError after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        start = 0
        with self.cond:
            while True:
                seq: list[Seen] = getattr(self, direction)
                for i in range(start, len(seq)):
                    s = seq[i]
                    if s.t >= after and pred(s.msg):
                        return s
                start = len(seq)
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise AssertionError(f"no {what} in {direction} within {timeout} s")
                self.cond.wait(min(remaining, 0.2))

    def messages(self, direction: str, mtype: str, after: float = 0.0) -> list[Seen]:
        with self.cond:
            seq: list[Seen] = list(getattr(self, direction))
        return [s for s in seq if s.t >= after and s.msg.get_type() == mtype]
