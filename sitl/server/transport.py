"""The wire under usv-sitl: one UDP socket per ``--out`` address, and its impairments.

**Links.** One UDP socket per ``--out`` address, bound to an ephemeral port on 127.0.0.1 (or
the address's interface). The vehicle sends its streams to the address and accepts whatever
comes back on that socket: this is ArduPilot SITL behind mavproxy ``--out``, so a daemon
listening with ``udpin:`` and a ground station can share the vehicle. Each link has its own
sequence numbers and parser (an ArduPilot "channel"); MAVLink 2 signing, when on, signs what
goes out and drops unsigned input (counted by the loop).

**Impairments** (``--drop-rate``, ``--latency-ms``, and their run-time parameters
``SIM_DROP_RATE``, ``SIM_LATENCY_MS``, read live from the :class:`SimConfig`): each datagram, in
either direction, is lost with probability ``drop_rate`` (one seeded generator for both
directions, so a seed replays the same losses), and the ones that survive are held for
``latency_s`` of simulated time before they are sent or handled.

A datagram holds whole frames: :func:`parse_datagram` never lets a torn frame swallow the next
datagram.
"""

from __future__ import annotations

import contextlib
import heapq
import random
import selectors
import socket
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

if TYPE_CHECKING:
    from sitl.server.loop import SimConfig

SYSID = 1
COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1


def parse_out(text: str) -> tuple[str, int]:
    """``udp:HOST:PORT`` (or ``udpout:``, or ``HOST:PORT``) -> (host, port)."""
    body = text
    for prefix in ("udpout:", "udp:"):
        if body.startswith(prefix):
            body = body[len(prefix) :]
            break
    host, sep, port_txt = body.rpartition(":")
    if not sep or not host:
        raise ValueError(f"--out: expected udp:HOST:PORT, got {text!r}")
    try:
        port = int(port_txt)
    except ValueError:
        raise ValueError(f"--out: port must be a number, got {text!r}") from None
    if not 0 < port < 65536:
        raise ValueError(f"--out: port out of range in {text!r}")
    return host, port


@dataclass(eq=False)  # compared by identity: the other rooms key their per-link state on it
class Link:
    """One ``--out`` address: socket, pymavlink encoder (seq) and parser, datagram counts."""

    name: str
    remote: tuple[str, int]
    sock: socket.socket
    mav: Any  # pymavlink MAVLink object: encoder (seq) and parser state of this link
    sent: int = 0
    received: int = 0


def parse_datagram(mav: Any, data: bytes) -> tuple[list[Any], bool]:
    """Every message in one datagram, and whether part of it was torn or undecodable.

    pymavlink keeps a partial frame for the next call; a UDP datagram holds whole frames, so a
    torn one is dropped here (and the parser reset) instead of swallowing the next datagram.
    """
    try:
        msgs = mav.parse_buffer(data) or []
    except Exception:  # pymavlink raises on some corrupt input even when robust
        msgs = [None]
    torn = mav.buf_len() > 0 or None in msgs
    if torn:
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        msgs = [m for m in msgs if m is not None]
    return msgs, torn


class Transport:
    """The links of one vehicle, the select loop's sockets, and the link impairments.

    Parameters
    ----------
    config
        Read live: ``drop_rate`` and ``latency_s`` may change while running.
    receive
        Called with ``(link, datagram)`` for every datagram that survives the impairments.
    """

    def __init__(self, config: SimConfig, receive: Callable[[Link, bytes], None]) -> None:
        self.config = config
        self.receive = receive
        self.links: list[Link] = []
        self._rng = random.Random(config.seed * 1000 + 404)  # link drop decisions
        self._delayed: list[tuple[float, int, str, Link | None, bytes]] = []  # heap
        self._delay_seq = 0
        self._sel = selectors.DefaultSelector()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._sel.register(self._wake_r, selectors.EVENT_READ, None)
        for host, port in config.outs:
            self._open_link(host, port)

    # --- set-up and tear-down ------------------------------------------------------------------

    def _open_link(self, host: str, port: int) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
        mav = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
        mav.robust_parsing = True
        if self.config.signer is not None:  # sign what we send; drop unsigned input, counted
            self.config.signer.apply(mav)
        link = Link(f"udp:{host}:{port}", (host, port), sock, mav)
        self.links.append(link)
        self._sel.register(sock, selectors.EVENT_READ, link)

    def local_ports(self) -> list[int]:
        return [int(link.sock.getsockname()[1]) for link in self.links]

    def close(self) -> None:
        for link in self.links:
            with contextlib.suppress(Exception):
                self._sel.unregister(link.sock)
            link.sock.close()
        self._sel.close()
        self._wake_r.close()
        self._wake_w.close()

    def wake(self) -> None:
        """End a ``poll`` that is waiting (safe from signal handlers)."""
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")

    def refresh_signing(self) -> None:
        """Let the signing timestamp follow the clock (see ``Signer.refresh``)."""
        self.config.signer.refresh([link.mav for link in self.links])

    # --- receiving -----------------------------------------------------------------------------

    def poll(self, timeout: float, now: float) -> None:
        """Wait up to ``timeout`` s for datagrams, and take in what has arrived."""
        for key, _ in self._sel.select(timeout):
            link = key.data
            if link is None:
                with contextlib.suppress(OSError):
                    self._wake_r.recv(64)
                continue
            self._drain(link, now)

    def _drain(self, link: Link, now: float) -> None:
        for _ in range(256):  # bounded: never starve the ticks under a flood
            try:
                data, _addr = link.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # e.g. ICMP port unreachable reported on the socket
            if self.config.drop_rate > 0 and self._rng.random() < self.config.drop_rate:
                continue
            if self.config.latency_s > 0:
                self._delay(now + self.config.latency_s, "in", link, data)
                continue
            self.receive(link, data)

    # --- sending -------------------------------------------------------------------------------

    def send(self, link: Link, msg: Any, now: float) -> None:
        """Encode ``msg`` on ``link`` (its seq advances even if the datagram is then lost)."""
        data = msg.pack(link.mav)
        if self.config.drop_rate > 0 and self._rng.random() < self.config.drop_rate:
            return
        if self.config.latency_s > 0:
            self._delay(now + self.config.latency_s, "out", link, data)
            return
        self._sendto(link, data)

    def _sendto(self, link: Link, data: bytes) -> None:
        try:
            link.sock.sendto(data, link.remote)
            link.sent += 1
        except (BlockingIOError, ConnectionRefusedError, OSError):
            # no listener yet, or a full buffer: a radio link loses packets too
            pass

    # --- latency -------------------------------------------------------------------------------

    def _delay(self, release_t: float, kind: str, link: Link | None, data: bytes) -> None:
        self._delay_seq += 1
        heapq.heappush(self._delayed, (release_t, self._delay_seq, kind, link, data))

    def release(self, now: float) -> None:
        """Send or handle every held datagram whose latency has passed by ``now``."""
        while self._delayed and self._delayed[0][0] <= now + 1e-9:
            _, _, kind, link, data = heapq.heappop(self._delayed)
            if link is None:
                continue
            if kind == "out":
                self._sendto(link, data)
            else:
                self.receive(link, data)
