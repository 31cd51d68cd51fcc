"""The link's fast paths of issue 10: a burst of datagrams is read in one pass of the event loop;
a message is handled in the link's callback, whose failures still stop the service; several
messages go out in one datagram, each frame its own."""

from __future__ import annotations

import asyncio
import socket

import pytest

from tests.support.companion import CASE2
from tests.support.fake_rig import FakeRig, run_fake
from tests.support.net import LOOPBACK
from tests.test_daemon_link import TIMEOUT, Inbox, decode, frame, ping, recv_from
from usv_companion.mavlink.link import UDP_DRAIN_MAX, Link, MAVMessage, parse_endpoint


@pytest.mark.loopback
def test_a_burst_of_datagrams_is_read_in_one_pass_in_order() -> None:
    """Datagrams already waiting when the socket turns readable all reach ``on_message``
    before any other callback runs (asyncio alone reads one per pass), in the order sent, each
    stamped; a burst longer than UDP_DRAIN_MAX is read over more passes, none lost."""

    async def main() -> None:
        inbox = Inbox()
        stamps: list[float] = []

        def on_message(msg: MAVMessage, t: float) -> None:
            stamps.append(t)
            inbox(msg, t)

        link = Link(parse_endpoint(f"udpin:{LOOPBACK}:0"), 255, 191, on_message)
        await link.open()
        assert link.local_address is not None
        peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            n = 5
            for i in range(n):  # queued in the kernel before the loop looks at the socket
                peer.sendto(frame(ping(i)), link.local_address)
            await inbox.wait(lambda m: True)
            assert [m.value for m in inbox.msgs] == list(range(n))
            assert stamps == sorted(stamps)
            long = UDP_DRAIN_MAX + 10
            for i in range(long):
                peer.sendto(frame(ping(100 + i)), link.local_address)
            await inbox.wait(lambda m: m.value == 100 + long - 1, TIMEOUT)
            assert [m.value for m in inbox.msgs[n:]] == [100 + i for i in range(long)]
        finally:
            link.close()
            peer.close()

    asyncio.run(main())


def test_a_failure_in_a_message_handler_stops_the_service_with_its_reason() -> None:
    """An exception raised while a received message is handled (here by the on_message hook,
    in the link's callback) stops the TaskGroup: the run ends with exit code 1 and the reason,
    and nothing after the failing message is handled."""
    handled_after: list[str] = []

    async def scenario(rig: FakeRig) -> None:
        await rig.wait_engaged()

        def boom(msg: MAVMessage) -> None:
            if handled_after:
                raise AssertionError("a message was handled after the failure")
            handled_after.append(msg.get_type())
            raise RuntimeError("hook failed on " + msg.get_type())

        rig.daemon.hooks.on_message = boom
        await rig.within(5.0, rig.task.done, "the service to stop")

    rig = run_fake(CASE2, scenario, auto_engage=True)
    assert rig.task.result() == 1
    assert rig.daemon.stop_reason.startswith("failure: RuntimeError: hook failed on ")
    assert len(handled_after) == 1


@pytest.mark.loopback
def test_send_all_writes_one_datagram_of_whole_frames_each_recorded() -> None:
    """send_all over UDP: one datagram holding every frame in order, with consecutive sequence
    numbers (pymavlink packs each), and the recorder (the tlog) gets each frame on its own."""

    async def main() -> None:
        inbox = Inbox()
        link = Link(parse_endpoint(f"udpin:{LOOPBACK}:0"), 255, 191, inbox)
        recorded: list[bytes] = []
        link.recorder = lambda frame, _t: recorded.append(frame)
        await link.open()
        assert link.local_address is not None
        vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            vehicle.bind((LOOPBACK, 0))
            vehicle.sendto(frame(ping(0)), link.local_address)  # the link learns its peer
            await inbox.wait(lambda m: True)
            recorded.clear()  # the recorder has the frame received, too
            assert link.send_all([ping(1), ping(2), ping(3)])
            got = decode(await recv_from(vehicle))  # one datagram
            assert [m.value for m in got] == [1, 2, 3]
            seqs = [m.get_seq() for m in got]
            assert seqs == [seqs[0], (seqs[0] + 1) % 256, (seqs[0] + 2) % 256]
            assert [decode(r)[0].value for r in recorded] == [1, 2, 3]
            assert b"".join(recorded) == b"".join(m.get_msgbuf() for m in got)
            assert link.stats["tx messages"] == 3
        finally:
            link.close()
            vehicle.close()

    asyncio.run(main())
