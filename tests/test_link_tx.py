"""The serial link's transmit queue (issue 11, item 8): a full queue sheds the OLDEST messages,
and closing the link first drains what is queued (bounded), so the daemon's final neutral
set-point reaches the port.

The port is a pty nobody reads at first, so the kernel's buffer fills and the link has to queue.
"""

from __future__ import annotations

import asyncio
import os
import select
import threading
import time
import tty
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from usv_companion.mavlink.link import TX_BUFFER_MAX, Endpoint, Link, mavlink2

pytestmark = pytest.mark.loopback

MAX_MESSAGES = 200_000  # bound on the fill loops (a pty buffer is tens of kB)
LATE_PTY_ROOM = 8192  # bytes: more than n_tty's 4 kB read buffer can free after the fill


@contextmanager
def pty_device() -> Iterator[tuple[int, str]]:
    """(master fd, slave device name); the slave stays open so the pty stays up."""
    master, slave = os.openpty()
    tty.setraw(master)
    os.set_blocking(master, False)
    try:
        yield master, os.ttyname(slave)
    finally:
        os.close(master)
        os.close(slave)


def marker(i: int) -> mavlink2.MAVLink_message:
    """A message that says which one it is (param1 = i)."""
    return mavlink2.MAVLink_command_long_message(1, 1, 31000, 0, float(i), 0, 0, 0, 0, 0, 0)


def parse_all(data: bytes) -> tuple[list[int], int]:
    """Marker numbers in order, and the count of BAD_DATA, from bytes read off the pty."""
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    found, bad = [], 0
    for msg in parser.parse_buffer(data) or []:
        if msg.get_type() == "COMMAND_LONG":
            found.append(int(msg.param1))
        elif msg.get_type() == "BAD_DATA":
            bad += 1
    return found, bad


def read_available(master: int) -> bytes:
    out = bytearray()
    while True:
        try:
            chunk = os.read(master, 65536)
        except BlockingIOError:
            return bytes(out)
        if not chunk:
            return bytes(out)
        out += chunk


async def open_filled_link(name: str) -> tuple[Link, int]:
    """A serial link on the pty, sent to until its own queue holds bytes; the next marker number."""
    link = Link(Endpoint("serial", device=name, baud=115200), 255, 191, lambda m, t: None)
    await link.open()
    i = 0
    while link.tx_queued_bytes == 0 and i < MAX_MESSAGES:
        assert link.send(marker(i))
        i += 1
    assert link.tx_queued_bytes > 0, "the pty never filled"
    return link, i


def test_full_tx_queue_drops_the_oldest_messages_and_keeps_the_newest() -> None:
    async def scenario(name: str) -> tuple[int, int, list[int], int, Link]:
        link, i = await open_filled_link(name)
        first_queued = i - 1
        while link.stats["tx dropped oldest"] < 50 and i < MAX_MESSAGES:
            assert link.send(marker(i))
            i += 1
        queued_bytes = link.tx_queued_bytes
        # what is still waiting for the port, whole frames after the (maybe partly sent) head
        frames = list(link._tx_frames)[1:]
        queued, bad = parse_all(b"".join(frames))
        assert bad == 0
        link.close(drain_s=0.0)
        return first_queued, i - 1, queued, queued_bytes, link

    with pty_device() as (_master, name):
        first_queued, newest, queued, queued_bytes, link = asyncio.run(scenario(name))
    assert queued_bytes <= TX_BUFFER_MAX
    assert queued[-1] == newest  # the newest message is kept ...
    assert queued[0] > first_queued + 1  # ... and the oldest queued ones were shed
    assert queued == list(range(queued[0], newest + 1))  # contiguous: only the oldest went
    assert link.stats["tx dropped oldest"] == queued[0] - first_queued - 1


def test_drop_oldest_keeps_newest_in_queue_then_drains_on_close() -> None:
    """Fill, overflow, then let a reader take everything: the newest message arrives last, the
    oldest queued ones were shed, and no frame was cut."""
    got = bytearray()
    done = threading.Event()

    def reader(master: int, want: int) -> None:
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.1)
            if not ready:
                continue
            chunk = read_available(master)
            got.extend(chunk)
            for msg in parser.parse_buffer(chunk) or []:
                if msg.get_type() == "COMMAND_LONG" and int(msg.param1) == want:
                    done.set()
                    return

    async def scenario(name: str, master: int) -> tuple[int, int, Link]:
        link, i = await open_filled_link(name)
        first_queued = i - 1
        while link.stats["tx dropped oldest"] < 50 and i < MAX_MESSAGES:
            assert link.send(marker(i))
            i += 1
        newest = i  # the "final neutral": sent last, right before close
        assert link.send(marker(newest))
        thread = threading.Thread(target=reader, args=(master, newest), daemon=True)
        thread.start()
        link.close()  # drains (bounded) before closing the port
        assert done.wait(10.0), "the last message sent before close never reached the port"
        thread.join(10.0)
        return first_queued, newest, link

    with pty_device() as (master, name):
        first_queued, newest, link = asyncio.run(scenario(name, master))
    found, bad = parse_all(bytes(got))
    assert bad == 0
    assert found[-1] == newest
    assert link.stats["tx dropped oldest"] >= 50
    assert link.stats["tx lost at close"] == 0
    # the oldest queued messages were the ones shed: the first queued one never arrived
    assert first_queued + 1 not in found
    assert found == sorted(found)


def test_close_drain_is_bounded_when_the_port_takes_nothing() -> None:
    async def scenario(name: str) -> tuple[float, Link]:
        link, i = await open_filled_link(name)
        # queue more than the pty can still take late: its line discipline moves up to a 4 kB
        # read buffer on from a work queue, which on a loaded machine runs during the drain
        # and made room for a one-frame queue (seen: nothing lost at close)
        while link.tx_queued_bytes < LATE_PTY_ROOM and i < MAX_MESSAGES:
            assert link.send(marker(i))
            i += 1
        t0 = time.monotonic()
        link.close(drain_s=0.2)
        return time.monotonic() - t0, link

    with pty_device() as (_master, name):
        elapsed, link = asyncio.run(scenario(name))
    assert 0.15 <= elapsed < 2.0
    assert link.stats["tx lost at close"] > 0
    assert not link.connected


def test_daemon_shutdown_neutral_reaches_a_full_serial_port() -> None:
    """The daemon's _shutdown sends its neutral set-point into a full queue, then closes the
    link: the neutral must be the last thing on the wire, not lost with the queue."""
    from tests.support.companion import CASE2
    from usv_companion.clock import FakeClock
    from usv_companion.config import merge_settings
    from usv_companion.daemon import Daemon
    from usv_companion.daemon.engagement import State
    from usv_companion.mavlink.setpoints import SetpointEncoder, is_neutral
    from usv_companion.mission.loader import load_mission
    from usv_companion.vessel_io import load_vessel

    got = bytearray()
    seen_neutral = threading.Event()

    def reader(master: int) -> None:
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not seen_neutral.is_set():
            ready, _, _ = select.select([master], [], [], 0.1)
            if ready:
                chunk = read_available(master)
                got.extend(chunk)
                for msg in parser.parse_buffer(chunk) or []:
                    if msg.get_srcComponent() == 191 and is_neutral(msg):
                        seen_neutral.set()

    async def scenario(name: str, master: int) -> Link:
        vessel = load_vessel("cybership2-paper")
        cfg = merge_settings({}, {"connect": f"{name}:115200", "mission": str(CASE2)})
        daemon = Daemon(cfg, load_mission(CASE2), vessel, clock=FakeClock())
        link, _ = await open_filled_link(name)
        daemon.link = link
        daemon.encoder = SetpointEncoder(cfg.output, vessel, 1, 1)
        daemon.state = State.ENGAGED
        thread = threading.Thread(target=reader, args=(master,), daemon=True)
        thread.start()
        await daemon._shutdown()
        assert seen_neutral.wait(10.0), "the shutdown neutral never reached the serial port"
        thread.join(10.0)
        return link

    with pty_device() as (master, name):
        link = asyncio.run(scenario(name, master))
    assert link.stats["tx lost at close"] == 0
    assert not link.connected
