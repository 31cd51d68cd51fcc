"""The mission protocol on the asyncio MAVLink link: one stack, one parser, one signing.

:class:`MissionExchange` drives the sans-IO sessions of :mod:`.protocol` (:class:`Uploader`,
:class:`Downloader`) over any ``send`` function and a feed of received messages, so it runs on
the daemon's own :class:`~usv_companion.mavlink.link.Link` as well as on one opened here. Every
wait goes through the injected :class:`~usv_companion.clock.Clock`, so the protocol's timeouts
and resends are tested on a :class:`~usv_companion.clock.FakeClock`.

:func:`open_vehicle` is the stand-alone way in, for ``usv-companion mission upload/download``
and for ``run --mission vehicle`` before the service starts: it parses the connection string
with :func:`~usv_companion.mavlink.link.parse_endpoint` (the daemon's parser, so ``run`` and
``mission`` read every string alike), opens a Link, signs when given a
:class:`~usv_companion.mavlink.signing.Signer` (exactly as the daemon does), waits a bounded time
for the vehicle's HEARTBEAT, and closes everything on the way out. :func:`upload_mission`,
:func:`download_mission` and :func:`fetch_vehicle_mission` wrap it for synchronous callers.

A ground station sends its own HEARTBEAT once a second while connected (as MAVProxy and QGC
do): an ``udpout`` or ``tcp`` peer learns our address from it, and ArduPilot's GCS failsafe sees
a live ground station (libraries/GCS_MAVLink/GCS_Common.cpp, ``handle_heartbeat``).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
from collections.abc import AsyncIterator, Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

os.environ.setdefault("MAVLINK20", "1")

from ..clock import Clock, MonotonicClock
from ..errors import LinkError, ProtocolError, UsvError
from ..mavlink.link import Endpoint, Link, MAVMessage, mavlink2, parse_endpoint
from .items import MissionItem
from .protocol import (
    DEFAULT_RETRIES,
    DEFAULT_TIMEOUT_S,
    GCS_COMPONENT,
    GCS_SYSTEM,
    HEARTBEAT_TIMEOUT_S,
    Downloader,
    Progress,
    Transfer,
    Uploader,
    compare_items,
    mission_from_items,
)

if TYPE_CHECKING:
    from ..config import SigningSettings
    from ..mavlink.signing import Signer

HEARTBEAT_PERIOD_S = 1.0  # our GCS heartbeat while connected (s)


async def wait_or_deadline(fut: asyncio.Future[Any], clock: Clock, deadline: float) -> bool:
    """Wait until ``fut`` is done or the clock reaches ``deadline``; True when ``fut`` is done.

    The only timer is ``clock.sleep_until``: on a FakeClock the deadline passes exactly when
    the test advances time past it.
    """
    if fut.done():
        return True
    sleeper = asyncio.ensure_future(clock.sleep_until(deadline))
    try:
        await asyncio.wait({sleeper, fut}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        sleeper.cancel()
    return fut.done()


class MissionExchange:
    """Drives the sans-IO Uploader/Downloader over a send function and a message feed.

    Parameters
    ----------
    send
        Hands one message to the link (the daemon's ``Link.send``, a test's in-memory wire).
    clock
        All waits: the answer timeouts and resends of the sessions.
    target
        The vehicle's (system id, component id).
    progress
        ``progress(done, total)`` during a transfer (e.g. :func:`.protocol.stderr_progress`).
    timeout_s, retries
        Per-answer timeout (s) and resends without progress before failing (see
        :class:`.protocol.Uploader`).
    log
        Receives a line per protocol message sent and received (``-v``).
    own_system
        Our MAVLink system id: answers addressed to it (or to 0, or to 255) are ours.

    Only one transfer runs at a time; :meth:`on_message` returns False while none runs, so the
    caller can pass every message through it first.
    """

    def __init__(
        self,
        send: Callable[[MAVMessage], None],
        clock: Clock,
        target: tuple[int, int],
        *,
        progress: Progress | None = None,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        retries: int = DEFAULT_RETRIES,
        log: Callable[[str], None] | None = None,
        own_system: int = GCS_SYSTEM,
    ) -> None:
        self.send = send
        self.clock = clock
        self.target = target
        self.progress = progress
        self.timeout_s = timeout_s
        self.retries = retries
        self.log = log
        self.own_system = own_system
        self.last_transfer: Transfer | None = None  # the outcome of the last finished transfer
        self._session: Uploader | Downloader | None = None
        self._wake: asyncio.Future[None] | None = None
        self._abort: BaseException | None = None

    @property
    def busy(self) -> bool:
        """True while a transfer runs."""
        return self._session is not None

    def on_message(self, msg: MAVMessage) -> bool:
        """Feed every received message; True if it was a mission-protocol message it consumed."""
        session = self._session
        if session is None:
            return False
        mine, out = session.consume(msg, self.clock.now())
        self._emit(out)
        if session.done:
            self._wake_driver()
        return mine

    def _emit(self, msgs: list[Any]) -> None:
        for m in msgs:
            try:
                self.send(m)
            except (OSError, UsvError) as exc:  # a send function that raises ends the transfer
                self._abort = exc
                self._wake_driver()
                return

    def _wake_driver(self) -> None:
        if self._wake is not None and not self._wake.done():
            self._wake.set_result(None)

    async def _drive(self, session: Uploader | Downloader) -> None:
        if self._session is not None:
            raise ProtocolError("a mission transfer is already in progress on this link")
        session._own_system = self.own_system
        loop = asyncio.get_running_loop()
        self._abort = None
        self._session = session
        try:
            self._wake = loop.create_future()
            self._emit(session.start(self.clock.now()))
            while not session.done and self._abort is None:
                if self._wake.done():
                    self._wake = loop.create_future()
                await wait_or_deadline(self._wake, self.clock, session.deadline)
                if not session.done and self._abort is None:
                    self._emit(session.poll(self.clock.now()))
        finally:
            self._session = None
            self._wake = None
        if self._abort is not None:
            raise LinkError(f"the mission transfer stopped: {self._abort}") from self._abort
        if session.error is not None:
            raise session.error

    async def download(self) -> list[MissionItem]:
        """The vehicle's mission items (seq 0 = home). Raises ProtocolError naming the failure."""
        down = Downloader(*self.target, self.timeout_s, self.retries, self.progress, self.log)
        await self._drive(down)
        self.last_transfer = Transfer(down.items, down.finished_at - down.started_at, down.resends)
        return down.items

    async def upload(self, items: Sequence[MissionItem], verify: bool = True) -> Transfer:
        """Upload ``items`` (seq 0 = home); with ``verify``, then read the mission back over
        the same link and compare it item by item (:func:`.protocol.compare_items`): a
        MISSION_ACK ACCEPTED alone does not show that the vehicle holds *this* mission.

        Raises
        ------
        ProtocolError
            Naming the failure: the upload's, the read-back's, or the first item and field
            where the vehicle's mission differs from ``items``.
        """
        items = list(items)
        up = Uploader(
            *self.target, self.timeout_s, self.retries, self.progress, self.log, items=items
        )
        await self._drive(up)
        seconds = up.finished_at - up.started_at
        self.last_transfer = Transfer(items, seconds, up.resends)
        if not verify:
            return self.last_transfer
        down = Downloader(*self.target, self.timeout_s, self.retries, None, self.log)
        try:
            await self._drive(down)
        except ProtocolError as exc:
            raise ProtocolError(
                f"the upload was accepted, but reading it back to verify it failed: {exc}"
            ) from exc
        compare_items(items, down.items, down.sources)
        self.last_transfer = Transfer(
            items, seconds, up.resends, True, down.finished_at - down.started_at
        )
        return self.last_transfer


# --------------------------------------------------------------------------- a link of our own


@dataclass
class VehicleLink:
    """An open link, the vehicle heard on it, and a :class:`MissionExchange` to it."""

    link: Link
    exchange: MissionExchange
    system: int
    component: int
    url: str
    signed: bool  # the vehicle's heartbeat carried a signature


def is_vehicle_heartbeat(msg: Any, target_system: int | None = None) -> bool:
    """An autopilot's HEARTBEAT (not a ground station's, not another companion's)."""
    if msg.get_type() != "HEARTBEAT":
        return False
    if msg.type == mavlink2.MAV_TYPE_GCS or msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
        return False
    return target_system is None or msg.get_srcSystem() == target_system


def _signed(msg: Any) -> bool:
    header = msg.get_header()
    return bool(getattr(header, "incompat_flags", 0) & mavlink2.MAVLINK_IFLAG_SIGNED)


def endpoint_of(url: str) -> Endpoint:
    """The endpoint a ``mission`` command opens for ``url``: the daemon's own parser."""
    return parse_endpoint(url)


@contextlib.asynccontextmanager
async def open_vehicle(
    url: str,
    *,
    signer: Signer | None = None,
    key_name: str = "the signing key file",
    heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
    progress: Progress | None = None,
    log: Callable[[str], None] | None = None,
    clock: Clock | None = None,
    source_system: int = GCS_SYSTEM,
    target_system: int | None = None,
) -> AsyncIterator[VehicleLink]:
    """Open a :class:`Link` for ``url`` as a ground station and wait for the vehicle.

    With ``signer``, everything sent is signed and only frames signed with its key are read,
    as in the daemon (:meth:`Signer.apply` on the sender and on every parser); the timestamp is
    saved on the way out (:meth:`Signer.refresh`). ``key_name`` names the key in messages.

    Raises
    ------
    LinkError
        A connection string that does not parse, a port that cannot be opened.
    ProtocolError
        No autopilot HEARTBEAT within ``heartbeat_timeout_s`` (with the signing problem when
        the vehicle's heartbeats were there but did not verify).
    """
    from ..mavlink.signing import SignatureMonitor

    endpoint = parse_endpoint(url)
    clock = clock or MonotonicClock()
    loop = asyncio.get_running_loop()
    heard: asyncio.Future[Any] = loop.create_future()
    monitor = SignatureMonitor(key_name) if signer is not None else None
    exchange: MissionExchange | None = None

    def on_message(msg: MAVMessage, _t: float) -> None:
        if monitor is not None:
            monitor.observe(msg)
        if exchange is not None and exchange.on_message(msg):
            return
        if not heard.done() and is_vehicle_heartbeat(msg, target_system):
            heard.set_result(msg)

    link = Link(endpoint, source_system, GCS_COMPONENT, on_message, clock)
    if signer is not None:
        link.add_mavlink_setup(lambda mav, _is_sender: signer.apply(mav, sign_outgoing=True))
    await link.open()
    tasks = [
        asyncio.ensure_future(link.run()),
        asyncio.ensure_future(_heartbeats(link, clock, signer)),
    ]
    try:
        if not await wait_or_deadline(heard, clock, clock.now() + heartbeat_timeout_s):
            problem = monitor.problem() if monitor is not None else None
            raise ProtocolError(
                problem
                or f"timeout: no HEARTBEAT from a vehicle on {url} within "
                f"{heartbeat_timeout_s:g} s (is it running, and is this the right --connect?)"
            )
        hb = heard.result()
        link.target_system = hb.get_srcSystem()  # udpin: replies follow the vehicle's address
        exchange = MissionExchange(
            link.send,
            clock,
            (hb.get_srcSystem(), hb.get_srcComponent()),
            progress=progress,
            timeout_s=timeout_s,
            retries=retries,
            log=log,
            own_system=source_system,
        )
        vehicle = VehicleLink(
            link, exchange, hb.get_srcSystem(), hb.get_srcComponent(), url, _signed(hb)
        )
        try:
            yield vehicle
        except ProtocolError as exc:
            if vehicle.signed and signer is None:
                raise ProtocolError(
                    f"{exc}; the vehicle signs its messages (MAVLink 2 signing) and drops "
                    "unsigned ones: give --signing-key FILE, or a --config with a signing section"
                ) from None
            raise
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await t
        if signer is not None:
            signer.refresh(link.mavlink_objects(), force_save=True)
        link.close()


async def _heartbeats(link: Link, clock: Clock, signer: Signer | None) -> None:
    """A GCS HEARTBEAT once a second (and the signing timestamp kept up with the wall clock)."""
    hb = mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )
    t = clock.now()
    while True:
        if signer is not None:
            signer.refresh(link.mavlink_objects())
        link.send(hb)
        t += HEARTBEAT_PERIOD_S
        await clock.sleep_until(t)


def signer_from_settings(signing: SigningSettings | None) -> Signer | None:
    """The :class:`Signer` of a ``signing:`` section (key, link id, timestamp file), or None."""
    if signing is None:
        return None
    from ..mavlink.signing import Signer, TimestampStore, load_key

    return Signer(
        load_key(signing.key_file), signing.link_id, TimestampStore(signing.timestamp_file)
    )


# --------------------------------------------------------------------------- synchronous wrappers


@dataclass(frozen=True)
class LinkOptions:
    """How :func:`upload_mission` and friends reach the vehicle."""

    signing: SigningSettings | None = None
    heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S
    timeout_s: float = DEFAULT_TIMEOUT_S
    retries: int = DEFAULT_RETRIES
    progress: Progress | None = None
    log: Callable[[str], None] | None = None
    on_vehicle: Callable[[VehicleLink], None] | None = None  # called once the vehicle is heard


async def _transfer(
    url: str, opts: LinkOptions, run: Callable[[MissionExchange], Awaitable[Any]]
) -> Transfer:
    signer = signer_from_settings(opts.signing)
    async with open_vehicle(
        url,
        signer=signer,
        key_name=opts.signing.key_file if opts.signing is not None else "the signing key file",
        heartbeat_timeout_s=opts.heartbeat_timeout_s,
        timeout_s=opts.timeout_s,
        retries=opts.retries,
        progress=opts.progress,
        log=opts.log,
    ) as vehicle:
        if opts.on_vehicle is not None:
            opts.on_vehicle(vehicle)
        await run(vehicle.exchange)
        got = vehicle.exchange.last_transfer
        assert got is not None
        return got


def transfer(
    url: str, run: Callable[[MissionExchange], Awaitable[Any]], opts: LinkOptions | None = None
) -> Transfer:
    """Open ``url`` (:func:`open_vehicle`), ``await run(exchange)``, close; in its own event
    loop. Returns the exchange's last transfer. Raises LinkError, ProtocolError, ConfigError."""
    return asyncio.run(_transfer(url, opts or LinkOptions(), run))


def upload_mission(
    url: str, items: Sequence[MissionItem], opts: LinkOptions | None = None, verify: bool = True
) -> Transfer:
    """Open ``url``, upload ``items`` (verified, see :meth:`MissionExchange.upload`), close
    (see :func:`transfer`)."""
    return transfer(url, lambda ex: ex.upload(items, verify), opts)


def download_mission(url: str, opts: LinkOptions | None = None) -> Transfer:
    """Open ``url``, download the vehicle's mission, close (see :func:`transfer`)."""
    return transfer(url, lambda ex: ex.download(), opts)


def fetch_vehicle_mission(
    url: str,
    heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
    smoothing: float | None = 0.5,
    template: Any = None,
    name: str = "vehicle",
    signing: SigningSettings | None = None,
) -> Any:
    """The vehicle's mission as a validated :class:`Mission`, for ``run --mission vehicle``.

    Opens ``url`` (signed with ``signing``, the config's section, as the daemon will be),
    downloads, converts (:func:`items.items_to_document`, corners rounded with ``smoothing`` so
    the path has a tangent everywhere) and loads it through the mission loader, so a vehicle
    mission is checked exactly like a file. ``template`` (a Mission) lends vessel, guidance and
    control gains. Raises LinkError, ProtocolError, ConfigError or MissionError. The daemon,
    which owns its link, can instead feed a :class:`MissionExchange` and call
    :func:`.protocol.mission_from_items`.
    """
    opts = LinkOptions(signing, heartbeat_timeout_s, timeout_s, retries)
    got = download_mission(url, opts)
    return mission_from_items(got.items, name=name, smoothing=smoothing, template=template)
