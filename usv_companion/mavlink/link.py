"""An asyncio MAVLink link over UDP, TCP or a serial port, with pymavlink doing the framing.

Connection strings are pymavlink's (``mavutil.mavlink_connection``), plus ``DEVICE:BAUD``.
:func:`parse_endpoint` is the one parser: ``run``, ``mission upload/download`` and
``install-service`` all read a string through it, so it means the same to each:

========================  ==================================================================
``udpin:HOST:PORT``       listen on HOST:PORT (``udp:`` is the same); replies go to the vehicle
``HOST:PORT``             the same as ``udpin:HOST:PORT`` (pymavlink listens on a bare one too)
``udpout:HOST:PORT``      send to HOST:PORT from an ephemeral port; the peer learns our address
``tcp:HOST:PORT``         connect to a TCP server (ArduPilot SITL's 5760), reconnecting
``tcpin:HOST:PORT``       accept one TCP client at a time
``/dev/ttyACM0,921600``   a serial device and its baud rate (``/dev/ttyAMA0:57600`` too;
                          115200 when no rate is given)
========================  ==================================================================

Nothing blocks the event loop. Datagrams arrive through an asyncio ``DatagramProtocol``; when
one is read, the ones already waiting behind it are read too (up to ``UDP_DRAIN_MAX``), so a
burst of telemetry costs one pass of the event loop instead of one per datagram (asyncio reads
one datagram per pass). TCP arrives through an asyncio ``Protocol``; a serial port is opened
non-blocking and read with ``loop.add_reader`` on its descriptor (writes that would block are
queued and finished with ``loop.add_writer``). Received bytes go through pymavlink's parser
(robust mode, so corrupt bytes become counted BAD_DATA instead of exceptions) and each message
is handed to ``on_message`` with its receive time.

UDP parsing keeps one parser per sender address, so bytes from a stranger can never splice into
a frame from the vehicle; at most ``MAX_UDP_PEERS`` are kept (least recently used dropped). In
``udpin`` mode replies go to the address the vehicle (``target_system``) last sent from, never to
whoever sent last, so a flood from another address cannot redirect the set-points.

Recording: when :attr:`Link.recorder` is set (the daemon's .tlog, :mod:`usv_companion.tlog`), it
gets the raw bytes of every frame parsed (BAD_DATA excepted) and of every frame written, in the
event loop, in the order they crossed the link, each with the clock time it stands for: a
received frame's receive stamp (the one its message is handled with), a sent frame's ``at``
(:meth:`Link.send`: a set-point's control instant, the tick's start), else the time of the
write. So a replay of the log sees the ages the daemon saw, to the microsecond
(``usv-companion replay``). It must not block (the tlog queues them).

Signing: :meth:`Link.setup_signing` gives the key to pymavlink's own MAVLink 2 signing on the
sending side and on every parser (see the signing issue for how keys are loaded).
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import os
import re
import select
import socket
import termios
import time
import tty
from collections import Counter, OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ..clock import Clock, MonotonicClock
from ..errors import LinkError

log = logging.getLogger("usv_companion.link")

MAVMessage = mavlink2.MAVLink_message
OnMessage = Callable[[MAVMessage, float], None]

MAX_UDP_PEERS = 16  # parsers kept for distinct UDP senders
UDP_DRAIN_MAX = 64  # datagrams read in one pass of the event loop (the rest wait for the next)
UDP_MAX_SIZE = 65536  # bytes read per datagram (a UDP datagram is at most 65507 bytes on IPv4)
DEFAULT_BAUD = 115200  # when a serial device is given without a rate
TX_BUFFER_MAX = 16384  # bytes queued on a stream; beyond it the oldest queued messages go
SHUTDOWN_DRAIN_S = 0.5  # longest close() waits for a serial port to take the queued bytes (s)
RECONNECT_S = 1.0  # delay between attempts to reopen a TCP or serial link (s)

KINDS = ("udpin", "udpout", "tcp", "tcpin", "serial")


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string."""

    kind: str  # one of KINDS
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"{self.device},{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


_HOSTPORT = re.compile(r"^(?P<host>\[[^\]]*\]|[^:]*):(?P<port>\d+)$")


def parse_endpoint(url: str) -> Endpoint:
    """Parse a connection string (see the module docstring).

    Raises
    ------
    LinkError
        With the accepted forms, for anything else.
    """
    text = url.strip()
    forms = (
        "udpin:HOST:PORT (or HOST:PORT), udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, "
        "/dev/DEVICE,BAUD or /dev/DEVICE:BAUD"
    )
    prefix, sep, rest = text.partition(":")
    if sep and prefix in ("udp", "udpin", "udpout", "tcp", "tcpin"):
        m = _HOSTPORT.match(rest)
        if not m:
            raise LinkError(f"bad connection string {url!r}: expected {prefix}:HOST:PORT")
        host = m.group("host").strip("[]") or ("0.0.0.0" if prefix in ("udp", "udpin") else "")
        port = int(m.group("port"))
        if not 0 <= port <= 65535:
            raise LinkError(f"bad connection string {url!r}: port {port} out of range")
        if prefix in ("udpout", "tcp") and (not host or port == 0):
            raise LinkError(f"bad connection string {url!r}: {prefix} needs a host and a port")
        kind = "udpin" if prefix == "udp" else prefix
        return Endpoint(kind, host=host or "0.0.0.0", port=port)
    if text.startswith("/") or text.upper().startswith("COM"):
        device, baud = text, DEFAULT_BAUD
        m = re.match(r"^(?P<dev>.+?)[,:](?P<baud>\d+)$", text)
        if m:
            device, baud = m.group("dev"), int(m.group("baud"))
        if baud <= 0:
            raise LinkError(f"bad connection string {url!r}: baud rate must be positive")
        return Endpoint("serial", device=device, baud=baud)
    bare = _HOSTPORT.match(text)
    if bare and bare.group("host"):
        # pymavlink's mavlink_connection opens any other "HOST:PORT" as udpin (input=True)
        port = int(bare.group("port"))
        if not 0 <= port <= 65535:
            raise LinkError(f"bad connection string {url!r}: port {port} out of range")
        return Endpoint("udpin", host=bare.group("host").strip("[]"), port=port)
    raise LinkError(f"bad connection string {url!r}; use one of {forms}")


def bad_data_reason(msg: MAVMessage) -> str:
    """A short category for a BAD_DATA message's reason, for counting."""
    reason = str(getattr(msg, "reason", "")).lower()
    for key, name in (
        ("signature", "bad signature"),
        ("unsigned", "bad signature"),
        ("crc", "bad CRC"),
        ("prefix", "bad prefix"),
        ("length", "bad length"),
        ("incompat", "bad header"),
        ("header", "bad header"),
    ):
        if key in reason:
            return name
    return "bad data"


def _new_parser(src_system: int, src_component: int) -> Any:
    mav = mavlink2.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    mav.robust_parsing = True
    return mav


class Link:
    """One MAVLink link. Create it, ``await open()``, then keep ``run()`` going in a task.

    Parameters
    ----------
    endpoint : where to connect (see :func:`parse_endpoint`).
    source_system, source_component : our MAVLink identity (sysid, compid).
    on_message : called in the event loop for every parsed message, with its receive time.
        It must not block (the daemon handles the message in it, see :mod:`..daemon.service`).
    clock : receive times come from it.
    """

    def __init__(
        self,
        endpoint: Endpoint,
        source_system: int,
        source_component: int,
        on_message: OnMessage,
        clock: Clock | None = None,
    ) -> None:
        self.endpoint = endpoint
        self.source_system = source_system
        self.source_component = source_component
        self.on_message = on_message
        self.clock = clock or MonotonicClock()
        self.mav = mavlink2.MAVLink(self, srcSystem=source_system, srcComponent=source_component)
        self.target_system: int | None = None  # replies (udpin) follow this system's address
        self.destination: Any = None
        self.local_address: tuple[str, int] | None = None
        self.stats: Counter[str] = Counter()
        self.last_send_time: float | None = None  # clock time just after the last write
        self._send_at: float | None = None  # the recorder's time of the frame being sent
        self.last_send_ok = False
        # raw frame bytes, both directions, for the .tlog; must not block (see the docstring)
        self.recorder: Callable[[bytes, float], None] | None = None
        self._setups: list[Callable[[Any, bool], None]] = []
        self._udp_parsers: OrderedDict[Any, Any] = OrderedDict()
        self._stream_parser: Any = None
        self._udp: asyncio.DatagramTransport | None = None
        self._udp_sock: socket.socket | None = None  # the transport's socket (drained on reads)
        self._tcp: asyncio.Transport | None = None
        self._tcp_server: asyncio.Server | None = None
        self._serial_fd: int | None = None
        # Serial TX queue: whole packed frames, oldest first. The head may be partly written
        # (``_tx_head_sent`` bytes of it are already out); the rest are untouched frames, so
        # dropping from them never cuts a frame in two on the wire.
        self._collect: list[bytes] | None = None  # frames gathered by send_all
        self._tx_frames: deque[bytes] = deque()
        self._tx_head_sent = 0
        self._tx_queued = 0  # bytes in _tx_frames not yet written
        self._lost = asyncio.Event()
        self._closed = False

    # ------------------------------------------------------------------ opening and closing

    @property
    def connected(self) -> bool:
        """True when the transport is open (for UDP: bound); says nothing about the peer."""
        return self._udp is not None or self._tcp is not None or self._serial_fd is not None

    async def open(self) -> None:
        """Open the transport once. Raises LinkError when that fails."""
        ep = self.endpoint
        loop = asyncio.get_running_loop()
        try:
            if ep.kind in ("udpin", "udpout"):
                sock = await self._udp_socket()
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), sock=sock
                )
                self._udp = transport
                self._udp_sock = sock
                if ep.kind == "udpout":
                    self.destination = None  # connected socket: sendto without an address
            elif ep.kind == "tcp":
                await self._open_tcp()
            elif ep.kind == "tcpin":
                self._tcp_server = await loop.create_server(
                    lambda: _StreamProtocol(self), ep.host, ep.port
                )
                sock = self._tcp_server.sockets[0]
                self.local_address = sock.getsockname()[:2]
            elif ep.kind == "serial":
                self._open_serial()
            else:  # pragma: no cover - parse_endpoint only makes known kinds
                raise LinkError(f"unknown link kind {ep.kind!r}")
        except OSError as exc:
            raise LinkError(f"cannot open {ep}: {exc.strerror or exc}") from None
        if self._udp is not None:
            self.local_address = self._udp.get_extra_info("sockname")[:2]
        log.info("link open: %s (local %s)", ep, self._describe_local())

    async def _udp_socket(self) -> socket.socket:
        """A non-blocking UDP socket bound to the endpoint (udpin) or connected to it (udpout).

        Made here, as asyncio's ``create_datagram_endpoint`` makes it from ``local_addr`` or
        ``remote_addr`` (the first address ``getaddrinfo`` gives that works), so that the link
        holds the socket it drains (:meth:`_drain_udp`).
        """
        ep = self.endpoint
        infos = await asyncio.get_running_loop().getaddrinfo(
            ep.host, ep.port, type=socket.SOCK_DGRAM
        )
        error: OSError = OSError(f"no address for {ep.host}:{ep.port}")
        for family, kind, proto, _, addr in infos:
            sock = socket.socket(family, kind, proto)
            try:
                sock.setblocking(False)
                if ep.kind == "udpin":
                    sock.bind(addr)
                else:
                    sock.connect(addr)
            except OSError as exc:
                sock.close()
                error = exc
                continue
            return sock
        raise error

    def _describe_local(self) -> str:
        if self.local_address is None:
            return self.endpoint.device or "-"
        return f"{self.local_address[0]}:{self.local_address[1]}"

    async def _open_tcp(self) -> None:
        loop = asyncio.get_running_loop()
        transport, _ = await loop.create_connection(
            lambda: _StreamProtocol(self), self.endpoint.host, self.endpoint.port
        )
        self._attach_stream(transport)

    def _attach_stream(self, transport: asyncio.Transport) -> None:
        if self._tcp is not None and self._tcp is not transport:
            self._tcp.close()  # tcpin: one client at a time, the newest wins
        self._tcp = transport
        self._stream_parser = self._make_parser()
        self._lost.clear()
        sock = transport.get_extra_info("sockname")
        if sock:
            self.local_address = sock[:2]

    def _open_serial(self) -> None:
        ep = self.endpoint
        speed = getattr(termios, f"B{ep.baud}", None)
        if speed is None:
            raise LinkError(f"cannot open {ep}: baud rate {ep.baud} is not supported here")
        fd = os.open(ep.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            if os.isatty(fd):
                tty.setraw(fd)
                attrs = termios.tcgetattr(fd)
                attrs[4] = attrs[5] = speed  # ispeed, ospeed
                attrs[2] = (attrs[2] | termios.CLOCAL | termios.CREAD) & ~termios.CRTSCTS
                termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except (OSError, termios.error) as exc:
            os.close(fd)
            raise LinkError(f"cannot configure {ep}: {exc}") from None
        self._serial_fd = fd
        self._stream_parser = self._make_parser()
        self._tx_clear()
        self._lost.clear()
        asyncio.get_running_loop().add_reader(fd, self._on_serial_readable)

    def _close_serial(self) -> None:
        fd = self._serial_fd
        if fd is None:
            return
        self._serial_fd = None
        loop = asyncio.get_running_loop()
        loop.remove_reader(fd)
        loop.remove_writer(fd)
        with contextlib.suppress(OSError):
            os.close(fd)

    async def run(self) -> None:
        """Keep the link up: reopen TCP and serial links when they drop (UDP never drops)."""
        while not self._closed:
            await self._lost.wait()
            if self._closed:
                return
            self._lost.clear()
            if self.endpoint.kind not in ("tcp", "serial"):
                continue
            while not self._closed:
                await asyncio.sleep(RECONNECT_S)
                try:
                    if self.endpoint.kind == "tcp":
                        await self._open_tcp()
                    else:
                        self._open_serial()
                    log.info("link reopened: %s", self.endpoint)
                    break
                except (OSError, LinkError) as exc:
                    self.stats["reopen failed"] += 1
                    log.debug("cannot reopen %s: %s", self.endpoint, exc)

    def close(self, drain_s: float = SHUTDOWN_DRAIN_S) -> None:
        """Close the transport (idempotent).

        A serial port first gets up to ``drain_s`` seconds to take the bytes still queued (the
        daemon's last neutral set-point is usually among them): a blocking wait on the
        descriptor, bounded, done once at shutdown. TCP and UDP transports flush on their own
        (asyncio's ``close`` lets a stream's buffer go out; datagrams are never queued here).
        """
        if self._serial_fd is not None and self._tx_queued:
            self.drain_serial(drain_s)
        self._closed = True
        self._lost.set()
        if self._udp is not None:
            self._udp.close()
            self._udp = None
            self._udp_sock = None
        if self._tcp is not None:
            self._tcp.close()
            self._tcp = None
        if self._tcp_server is not None:
            self._tcp_server.close()
            self._tcp_server = None
        self._close_serial()

    def _connection_lost(self, why: str) -> None:
        self.stats["link lost"] += 1
        log.warning("link %s lost: %s", self.endpoint, why)
        self._lost.set()

    # ------------------------------------------------------------------ signing

    def add_mavlink_setup(self, setup: Callable[[Any, bool], None]) -> None:
        """Apply ``setup(mav, is_sender)`` to pymavlink's MAVLink objects, now and later.

        ``mav`` is the sending object (``is_sender`` True) or one of the parsers (a new parser
        is made for each UDP sender and each stream connection). This is where signing is
        switched on: ``mav.signing.secret_key = ...`` and friends.
        """
        self._setups.append(setup)
        setup(self.mav, True)
        for parser in self._parsers():
            setup(parser, False)

    def mavlink_objects(self) -> list[Any]:
        """The sending MAVLink object and every live parser (e.g. to refresh signing time)."""
        return [self.mav, *self._parsers()]

    def _parsers(self) -> list[Any]:
        out = list(self._udp_parsers.values())
        if self._stream_parser is not None:
            out.append(self._stream_parser)
        return out

    def setup_signing(
        self,
        secret_key: bytes,
        link_id: int = 0,
        sign_outgoing: bool = True,
        allow_unsigned: Callable[[Any, int], bool] | None = None,
        initial_timestamp: int | None = None,
    ) -> None:
        """Enable pymavlink's MAVLink 2 signing with a 32-byte key, on sending and parsing.

        ``allow_unsigned(mav, msg_id) -> bool`` decides which unsigned messages are still
        accepted (None: none). ``initial_timestamp`` is in the signing spec's units (10 us since
        2015-01-01); pymavlink's own default is used when it is None.
        """
        if len(secret_key) != 32:
            raise LinkError("a MAVLink signing key must be 32 bytes")
        key = bytes(secret_key)

        def setup(mav: Any, is_sender: bool) -> None:
            mav.signing.secret_key = key
            mav.signing.link_id = link_id
            mav.signing.sign_outgoing = sign_outgoing
            mav.signing.allow_unsigned_callback = allow_unsigned
            if initial_timestamp is not None:
                mav.signing.timestamp = max(mav.signing.timestamp, initial_timestamp)

        self.add_mavlink_setup(setup)

    def _make_parser(self) -> Any:
        mav = _new_parser(self.source_system, self.source_component)
        for setup in self._setups:
            setup(mav, False)
        return mav

    # ------------------------------------------------------------------ receiving

    def _on_udp(self, data: bytes, addr: Any) -> None:
        t = self.clock.now()
        self.stats["rx datagrams"] += 1
        self.stats["rx bytes"] += len(data)
        parser = self._udp_parsers.get(addr)
        if parser is None:
            parser = self._make_parser()
            self._udp_parsers[addr] = parser
            while len(self._udp_parsers) > MAX_UDP_PEERS:
                self._udp_parsers.popitem(last=False)
        else:
            self._udp_parsers.move_to_end(addr)
        rec = self.recorder
        for msg in self._parse(parser, data):
            mtype = msg.get_type()
            if mtype != "BAD_DATA" and not mtype.startswith("UNKNOWN"):
                self._learn_peer(msg, addr)
            if rec is not None:
                self._record_rx(rec, msg, t)
            self.on_message(msg, t)
        # A UDP datagram carries whole frames; a partial frame left over is garbage.
        if parser.buf_len() > 0:
            self.stats["truncated frame"] += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            parser.expected_length = mavlink2.HEADER_LEN_V1 + 2

    def _drain_udp(self) -> None:
        """Read the datagrams already waiting behind the one just handled (see the module
        docstring), at most ``UDP_DRAIN_MAX``, each stamped when it is read."""
        for _ in range(UDP_DRAIN_MAX):
            sock = self._udp_sock
            if sock is None:  # closed while handling the last one
                return
            try:
                data, addr = sock.recvfrom(UDP_MAX_SIZE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # as the transport's error_received: count, keep going
                self.stats["udp errors"] += 1
                return
            self._on_udp(data, addr)

    def _learn_peer(self, msg: MAVMessage, addr: Any) -> None:
        if self.endpoint.kind != "udpin":
            return
        if self.target_system is None:
            if self.destination is None:
                self.destination = addr
        elif msg.get_srcSystem() == self.target_system and addr != self.destination:
            if self.destination is not None:
                log.info("vehicle now at %s:%s", addr[0], addr[1])
            self.destination = addr

    def _on_stream(self, data: bytes) -> None:
        t = self.clock.now()
        self.stats["rx bytes"] += len(data)
        parser = self._stream_parser
        if parser is None:
            return
        rec = self.recorder
        for msg in self._parse(parser, data):
            if rec is not None:
                self._record_rx(rec, msg, t)
            self.on_message(msg, t)

    @staticmethod
    def _record_rx(rec: Callable[[bytes, float], None], msg: MAVMessage, t: float) -> None:
        if msg.get_type() == "BAD_DATA":
            return
        buf = msg.get_msgbuf()
        if buf:
            rec(bytes(buf), t)

    def _parse(self, parser: Any, data: bytes) -> list[MAVMessage]:
        try:
            msgs = parser.parse_buffer(data)
        except Exception as exc:  # pymavlink raised despite robust parsing: count, never crash
            self.stats["parser error"] += 1
            log.debug("parser error: %r", exc)
            parser.buf = bytearray()
            parser.buf_index = 0
            return []
        return msgs or []

    def _on_serial_readable(self) -> None:
        fd = self._serial_fd
        if fd is None:
            return
        try:
            data = os.read(fd, 4096)
        except BlockingIOError:
            return
        except OSError as exc:
            self._close_serial()
            self._connection_lost(exc.strerror or str(exc))
            return
        if not data:  # EOF: the device went away (a pty whose master closed, USB unplugged)
            self._close_serial()
            self._connection_lost("end of file")
            return
        self._on_stream(data)

    # ------------------------------------------------------------------ sending

    def write(self, buf: bytes) -> None:
        """pymavlink's MAVLink object writes packed frames here (it is our ``file``)."""
        if self._collect is not None:  # send_all gathers the frames for one datagram
            self._collect.append(bytes(buf))
            return
        self._write_frames(buf, None)

    def _write_frames(self, buf: bytes, frames: list[bytes] | None) -> None:
        """Write ``buf``: one frame, or the ``frames`` of a send_all joined (each recorded)."""
        self.last_send_ok = False
        if self._udp is not None:
            dest = None
            if self.endpoint.kind == "udpin":
                dest = self.destination
                if dest is None:
                    self.stats["tx no peer"] += 1
                    return
            self._udp_write(self._udp, buf, dest)
        elif self._tcp is not None:
            if self._tcp.get_write_buffer_size() > TX_BUFFER_MAX:
                self.stats["tx dropped"] += 1
                return
            self._tcp.write(buf)
        elif self._serial_fd is not None:
            self._write_serial(buf)
            if not self.last_send_ok:
                return
        else:
            self.stats["tx not open"] += 1
            return
        self.last_send_ok = True
        self.last_send_time = self.clock.now()
        self.stats["tx bytes"] += len(buf)
        if self.recorder is not None:
            at = self.last_send_time if self._send_at is None else self._send_at
            for frame in frames or (buf,):
                self.recorder(bytes(frame), at)

    def _udp_write(self, transport: asyncio.DatagramTransport, buf: bytes, dest: Any) -> None:
        """One datagram: straight to the socket when the transport has nothing queued (what
        the transport's own ``sendto`` does first, without its checks), else through it."""
        sock = self._udp_sock
        if sock is None or transport.get_write_buffer_size():
            transport.sendto(buf, dest)
            return
        try:
            if dest is None:
                sock.send(buf)  # udpout: the socket is connected
            else:
                sock.sendto(buf, dest)
        except (BlockingIOError, InterruptedError):
            transport.sendto(buf, dest)  # the transport queues it and writes it when it can
        except OSError:  # as the transport's error_received: count, keep going
            self.stats["udp errors"] += 1

    def _tx_clear(self) -> None:
        self._tx_frames.clear()
        self._tx_head_sent = 0
        self._tx_queued = 0

    def _tx_enqueue(self, buf: bytes) -> None:
        """Queue a whole frame; when the queue is full, drop the OLDEST untouched frames.

        The newest message is the one that matters (the latest set-point, the final neutral),
        so a full buffer sheds stale ones, counted as ``tx dropped oldest``. A partly written
        head frame is never dropped: its tail must follow its start on the wire.
        """
        self._tx_frames.append(bytes(buf))
        self._tx_queued += len(buf)
        keep_head = 1 if self._tx_head_sent else 0
        while self._tx_queued > TX_BUFFER_MAX and len(self._tx_frames) > keep_head + 1:
            old = self._tx_frames[keep_head]
            del self._tx_frames[keep_head]
            self._tx_queued -= len(old)
            self.stats["tx dropped oldest"] += 1

    def _write_serial(self, buf: bytes) -> None:
        fd = self._serial_fd
        assert fd is not None
        if self._tx_frames:
            self._tx_enqueue(buf)
            self.last_send_ok = True
            return
        try:
            n = os.write(fd, buf)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EINTR):
                n = 0
            else:
                self.stats["tx errors"] += 1
                return
        if n < len(buf):
            self._tx_enqueue(buf)
            self._tx_head_sent = n
            self._tx_queued -= n
            asyncio.get_running_loop().add_writer(fd, self._on_serial_writable)
        self.last_send_ok = True

    def _flush_serial_once(self, fd: int) -> bool:
        """Write what the port takes now. False on a write error (the queue is dropped)."""
        while self._tx_frames:
            head = self._tx_frames[0]
            try:
                n = os.write(fd, head[self._tx_head_sent :])
            except BlockingIOError:
                return True
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EINTR):
                    return True
                self.stats["tx errors"] += 1
                self._tx_clear()
                return False
            self._tx_head_sent += n
            self._tx_queued -= n
            if self._tx_head_sent < len(head):
                return True
            self._tx_frames.popleft()
            self._tx_head_sent = 0
        return True

    def _on_serial_writable(self) -> None:
        fd = self._serial_fd
        if fd is None:
            return
        self._flush_serial_once(fd)
        if not self._tx_frames:
            asyncio.get_running_loop().remove_writer(fd)

    @property
    def tx_queued_bytes(self) -> int:
        """Bytes queued for a serial port and not yet taken by it."""
        return self._tx_queued

    def drain_serial(self, timeout_s: float) -> bool:
        """Block until the serial TX queue is written out, for at most ``timeout_s`` seconds.

        For shutdown only (it blocks the event loop): ``select`` on the descriptor, bounded by
        the remaining time. True when everything was handed to the operating system; what is
        left after the timeout is counted as ``tx lost at close``. (The kernel then sends its
        own buffer before the close completes, bounded by the tty's closing_wait.)
        """
        fd = self._serial_fd
        if fd is None:
            return not self._tx_frames
        deadline = time.monotonic() + max(0.0, timeout_s)
        while self._tx_frames:
            if not self._flush_serial_once(fd) or not self._tx_frames:
                break
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                break
            try:
                select.select([], [fd], [], remaining)
            except (OSError, ValueError):
                break
        if self._tx_frames:
            self.stats["tx lost at close"] += len(self._tx_frames)
            return False
        return True

    def send(self, msg: MAVMessage, at: float | None = None) -> bool:
        """Pack ``msg`` with our identity (sequence, signing) and write it without blocking.

        ``at``: the clock time the message stands for, given to the recorder (a set-point's
        control instant; None: the time of the write).

        Returns True when the bytes were handed to the operating system (or queued on a
        stream); False when there is nowhere to send them yet.
        """
        self._send_at = at
        try:
            sent = self._mav_send(msg)
        finally:
            self._send_at = None
        if not sent:
            return False
        if self.last_send_ok:
            self.stats["tx messages"] += 1
        return self.last_send_ok

    def send_all(self, msgs: list[MAVMessage]) -> bool:
        """Send ``msgs`` in order; over UDP in one datagram: one system call for all of them.

        Each frame keeps its own sequence number and signature and goes to the recorder on
        its own; the vehicle parses the frames of a datagram one after the other (ArduPilot
        reads a link's bytes through ``mavlink_parse_char``, ``GCS_MAVLINK::update_receive``
        in ``libraries/GCS_MAVLink/GCS_Common.cpp``; pymavlink's ``parse_buffer`` likewise).
        TCP and serial links write them one by one, as :meth:`send`. True when every message
        was written.
        """
        if self._udp is None or len(msgs) < 2:
            return all([self.send(m) for m in msgs])
        frames: list[bytes] = []
        self._collect = frames
        try:
            packed = sum(1 for m in msgs if self._mav_send(m))
        finally:
            self._collect = None
        if not frames:
            return False
        self._write_frames(b"".join(frames), frames)
        if self.last_send_ok:
            self.stats["tx messages"] += len(frames)
        return self.last_send_ok and packed == len(msgs)

    def _mav_send(self, msg: MAVMessage) -> bool:
        """pymavlink packs and writes ``msg``; False (counted, logged) when it cannot."""
        try:
            self.mav.send(msg)
        except (OSError, ValueError, TypeError, mavlink2.MAVError) as exc:
            # struct.error is a subclass of Exception only; catch it by its base below
            self.stats["tx errors"] += 1
            log.warning("cannot send %s: %s", msg.get_type(), exc)
            return False
        except Exception as exc:  # struct.error from a field out of range: a bug upstream
            self.stats["tx errors"] += 1
            log.warning("cannot pack %s: %s", msg.get_type(), exc)
            return False
        return True


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: Link) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.link._on_udp(data, addr)
        self.link._drain_udp()

    def error_received(self, exc: Exception) -> None:
        # ECONNREFUSED on a connected socket when nobody listens yet: count, keep going.
        self.link.stats["udp errors"] += 1


class _StreamProtocol(asyncio.Protocol):
    def __init__(self, link: Link) -> None:
        self.link = link
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        self.link._attach_stream(transport)
        peer = transport.get_extra_info("peername")
        log.info("tcp connected: %s", peer)

    def data_received(self, data: bytes) -> None:
        if self.link._tcp is self.transport:
            self.link._on_stream(data)

    def connection_lost(self, exc: Exception | None) -> None:
        if self.link._tcp is self.transport:
            self.link._tcp = None
            if self.link.endpoint.kind == "tcp":
                self.link._connection_lost(str(exc) if exc else "closed by peer")
