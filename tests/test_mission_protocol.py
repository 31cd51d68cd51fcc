"""The mission protocol client against messages built in memory: a real vehicle-side state
machine (the SITL's MissionServer) on the other end of an in-memory, optionally lossy link,
with a fake clock, and hand-built answers for the edge cases."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import os
import random
import re
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl.mission_server import MissionServer
from usv_companion.clock import FakeClock, settle
from usv_companion.errors import LinkError, ProtocolError
from usv_companion.mission.exchange import MissionExchange
from usv_companion.mission.items import MissionItem, mission_to_items
from usv_companion.mission.loader import load_mission
from usv_companion.mission.protocol import Downloader, Transfer, Uploader, result_name

ROOT = Path(__file__).resolve().parent.parent
VEHICLE = (1, 1)
GCS = (255, 190)


class Wire:
    """One direction of a link: pack with the sender's MAVLink, parse with the receiver's."""

    def __init__(self, src: tuple[int, int]) -> None:
        self.tx = mavlink2.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        self.rx = mavlink2.MAVLink(None, srcSystem=0, srcComponent=0)

    def carry(self, msg) -> list:
        return self.rx.parse_buffer(msg.pack(self.tx)) or []


def items_of(name: str) -> list[MissionItem]:
    return mission_to_items(load_mission(ROOT / "missions" / name)).items


def server() -> MissionServer:
    return MissionServer(home_lat_e7=634389000, home_lon_e7=103990000)


def run(
    session,
    vehicle: MissionServer | None,
    drop: float = 0.0,
    seed: int = 0,
    max_time: float = 300.0,
    dt: float = 0.01,
    tamper: Callable[[object], list] | None = None,
) -> float:
    """Drive ``session`` against ``vehicle`` until done; returns the fake time it took."""
    rng = random.Random(seed)
    up, down = Wire(GCS), Wire(VEHICLE)
    to_vehicle: deque = deque()
    to_gcs: deque = deque()

    def send(msgs):
        for m in msgs:
            if rng.random() >= drop:
                to_vehicle.extend(up.carry(m))

    def reply(m):
        for out in tamper(m) if tamper else [m]:
            if rng.random() >= drop:
                to_gcs.extend(down.carry(out))

    t = 0.0
    send(session.start(t))
    while not session.done and t < max_time:
        while to_vehicle:
            msg = to_vehicle.popleft()
            if vehicle is not None:
                vehicle.handle(msg, reply, t)
        while to_gcs and not session.done:
            send(session.handle(to_gcs.popleft(), t))
        t += dt
        if vehicle is not None:
            vehicle.update(t)
        send(session.poll(t))
    assert session.done, "the session never finished"
    return t


def upload(items, vehicle, **kw) -> Uploader:
    up = Uploader(
        *VEHICLE, timeout_s=kw.pop("timeout_s", 0.5), retries=kw.pop("retries", 8), items=items
    )
    run(up, vehicle, **kw)
    return up


def download(vehicle, **kw) -> Downloader:
    down = Downloader(*VEHICLE, timeout_s=kw.pop("timeout_s", 0.5), retries=kw.pop("retries", 8))
    run(down, vehicle, **kw)
    return down


def same_mission(a: list[MissionItem], b: list[MissionItem]) -> bool:
    """Equal apart from home (the vehicle's own) and the current flag."""
    strip = [(i.command, i.frame, i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z) for i in a]
    other = [(i.command, i.frame, i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z) for i in b]
    return strip[1:] == other[1:] and len(a) == len(b)


@pytest.mark.parametrize("name", ["harbour-tour.yaml", "paper-case1-circle.yaml"])
def test_upload_then_download_returns_the_same_items(name):
    items = items_of(name)
    v = server()
    up = upload(items, v)
    assert up.error is None and up.resends == 0
    down = download(v)
    assert down.error is None
    assert same_mission(items, down.items)
    assert down.items[0].x == 634389000  # seq 0 is the vehicle's home


@pytest.mark.parametrize("seed", range(6))
def test_upload_and_download_complete_with_20_percent_loss(seed):
    items = items_of("lawnmower-survey.yaml")
    assert len(items) > 50
    v = server()
    up = upload(items, v, drop=0.2, seed=seed)
    assert up.error is None, up.error
    assert up.resends > 0
    assert [(i.command, i.x, i.y) for i in v.items] == [(i.command, i.x, i.y) for i in items[1:]]
    down = download(v, drop=0.2, seed=seed + 100)
    assert down.error is None, down.error
    assert same_mission(items, down.items)


def test_a_lost_final_ack_is_confirmed_by_the_mission_count():
    items = items_of("paper-case2-line.yaml")
    v = server()
    dropped = {"done": False}

    def lose_first_accepted(m):
        if m.get_type() == "MISSION_ACK" and m.type == 0 and not dropped["done"]:
            dropped["done"] = True
            return []
        return [m]

    up = upload(items, v, tamper=lose_first_accepted)
    assert dropped["done"]
    assert up.error is None and up.verified
    assert len(v.items) == len(items) - 1


def test_a_vehicle_that_never_answers_times_out_by_name_in_bounded_time():
    up = Uploader(*VEHICLE, timeout_s=1.0, retries=4, items=items_of("paper-case2-line.yaml"))
    t = run(up, None)
    assert str(up.error) == (
        "timeout: no MISSION_REQUEST for item 0 after MISSION_COUNT (no answer after 5 tries, "
        "1 s apart)"
    )
    assert 5.0 <= t <= 5.1  # (retries + 1) x timeout
    down = Downloader(*VEHICLE, timeout_s=0.5, retries=2)
    t = run(down, None)
    assert str(down.error).startswith("timeout: no MISSION_COUNT after MISSION_REQUEST_LIST")
    assert t <= 1.6


def test_no_space_is_reported_by_name():
    first = items_of("paper-case2-line.yaml")[0]
    items = [first.with_seq(i) for i in range(800)]
    up = upload(items, server())
    assert "MAV_MISSION_NO_SPACE" in str(up.error)
    assert result_name(mavlink2.MAV_MISSION_NO_SPACE) == "MAV_MISSION_NO_SPACE"


def test_another_uploader_in_progress_gets_denied_by_name():
    v = server()
    other = mavlink2.MAVLink_mission_count_message(1, 1, 5, 0)
    (msg,) = Wire((254, 190)).carry(other)
    v.handle(msg, lambda m: None, 0.0)
    up = upload(items_of("paper-case2-line.yaml"), v, max_time=5.0)
    assert str(up.error).startswith("MAV_MISSION_DENIED")


def _from_vehicle(msg, src=VEHICLE):
    (m,) = Wire(src).carry(msg)
    return m


def test_messages_from_other_systems_are_ignored():
    up = Uploader(*VEHICLE, items=items_of("paper-case2-line.yaml"))
    up.start(0.0)
    stranger = _from_vehicle(mavlink2.MAVLink_mission_ack_message(255, 190, 1, 0), src=(7, 1))
    assert up.handle(stranger, 0.1) == [] and not up.done and up.ignored == 1
    fence = _from_vehicle(mavlink2.MAVLink_mission_request_int_message(255, 190, 0, 1))
    assert up.handle(fence, 0.1) == [] and up.ignored == 2  # another mission_type


def test_legacy_request_gets_an_item_int_and_invalid_sequence_moves_on():
    items = items_of("paper-case2-line.yaml")
    up = Uploader(*VEHICLE, items=items)
    up.start(0.0)
    out = up.handle(_from_vehicle(mavlink2.MAVLink_mission_request_message(255, 190, 0, 0)), 0.1)
    assert [m.get_type() for m in out] == ["MISSION_ITEM_INT"] and out[0].seq == 0
    late = _from_vehicle(mavlink2.MAVLink_mission_ack_message(255, 190, 13, 0))
    assert result_name(13) == "MAV_MISSION_INVALID_SEQUENCE"
    out = up.handle(late, 0.2)  # item 0 arrived, the request for 1 was lost: send 1 at once
    assert [(m.get_type(), m.seq) for m in out] == [("MISSION_ITEM_INT", 1)] and not up.done


def test_an_accept_before_all_items_is_a_failure():
    up = Uploader(*VEHICLE, items=items_of("paper-case2-line.yaml"))
    up.start(0.0)
    up.handle(_from_vehicle(mavlink2.MAVLink_mission_request_int_message(255, 190, 0, 0)), 0.1)
    up.handle(_from_vehicle(mavlink2.MAVLink_mission_ack_message(255, 190, 0, 0)), 0.2)
    assert str(up.error) == "MAV_MISSION_ACCEPTED after only 1 of 4 items"


def test_download_accepts_legacy_mission_item_in_degrees():
    down = Downloader(*VEHICLE)
    down.start(0.0)
    out = down.handle(_from_vehicle(mavlink2.MAVLink_mission_count_message(255, 190, 1, 0)), 0.1)
    assert out[0].get_type() == "MISSION_REQUEST_INT" and out[0].seq == 0
    item = mavlink2.MAVLink_mission_item_message(
        255, 190, 0, 0, 16, 0, 1, 0, 0, 0, 0, 63.4389123, 10.3990456, 0.0, 0
    )
    out = down.handle(_from_vehicle(item), 0.2)
    assert [m.get_type() for m in out] == ["MISSION_ACK"] and down.done and down.error is None
    lat32, lon32 = np.float32(63.4389123), np.float32(10.3990456)  # MISSION_ITEM is float32
    assert (down.items[0].x, down.items[0].y) == (
        round(float(lat32) * 1e7),
        round(float(lon32) * 1e7),
    )


def test_progress_reaches_the_total():
    items = items_of("lawnmower-survey.yaml")
    seen: list[tuple[int, int]] = []
    up = Uploader(*VEHICLE, timeout_s=0.5, items=items, progress=lambda d, n: seen.append((d, n)))
    run(up, server())
    assert seen[-1] == (len(items) - 1, len(items))
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


# ---------------------------------------------------------------- MissionExchange on fake time


class LossyPeer:
    """The vehicle's MissionServer behind an in-memory link that drops a fraction of frames in
    each direction; frames are delivered on the next pass of the event loop, never inside the
    sender's call (as a socket would)."""

    def __init__(self, clock: FakeClock, vehicle: MissionServer | None, drop: float, seed: int):
        self.clock = clock
        self.vehicle = vehicle
        self.drop = drop
        self.rng = random.Random(seed)
        self.up, self.down = Wire(GCS), Wire(VEHICLE)
        self.exchange: MissionExchange | None = None
        self.sent: list[str] = []

    def send(self, msg) -> None:
        self.sent.append(msg.get_type())
        if self.rng.random() < self.drop:
            return
        for m in self.up.carry(msg):
            asyncio.get_running_loop().call_soon(self._at_vehicle, m)

    def _at_vehicle(self, msg) -> None:
        if self.vehicle is not None:
            self.vehicle.handle(msg, self._reply, self.clock.now())

    def _reply(self, msg) -> None:
        if self.rng.random() < self.drop:
            return
        assert self.exchange is not None
        for m in self.down.carry(msg):
            asyncio.get_running_loop().call_soon(self.exchange.on_message, m)

    def update(self) -> None:
        if self.vehicle is not None:
            self.vehicle.update(self.clock.now())


def on_fake_time(work, drop=0.0, seed=0, vehicle=None, step=0.01, max_time=300.0, **kw):
    """Run ``work(exchange)`` against a lossy peer on a FakeClock; (result or error, peer,
    fake seconds it took)."""

    async def main():
        clock = FakeClock()
        peer = LossyPeer(clock, vehicle, drop, seed)
        ex = MissionExchange(peer.send, clock, VEHICLE, **kw)
        peer.exchange = ex
        t0 = clock.now()
        task = asyncio.create_task(work(ex))
        while not task.done() and clock.now() - t0 < max_time:
            await clock.advance(step)
            peer.update()
        assert task.done(), "the transfer never finished"
        exc = task.exception()
        return (exc if exc is not None else task.result()), peer, clock.now() - t0

    return asyncio.run(main())


@pytest.mark.parametrize("seed", range(3))
def test_exchange_uploads_and_downloads_through_20_percent_loss_on_fake_time(seed):
    items = items_of("lawnmower-survey.yaml")
    v = server()
    got, _, _ = on_fake_time(lambda ex: ex.upload(items), 0.2, seed, v, timeout_s=0.5)
    assert isinstance(got, Transfer), got
    assert got.resends > 0  # the loss was real, the resends repaired it
    assert [(i.command, i.x, i.y) for i in v.items] == [(i.command, i.x, i.y) for i in items[1:]]
    down, _, _ = on_fake_time(lambda ex: ex.download(), 0.2, seed + 10, v, timeout_s=0.5)
    assert isinstance(down, list), down
    assert same_mission(items, down)


def test_exchange_download_sets_last_transfer_and_acks():
    items = items_of("paper-case2-line.yaml")
    v = server()
    on_fake_time(lambda ex: ex.upload(items), vehicle=v)

    async def download_and_keep(ex):
        got = await ex.download()
        return got, ex.last_transfer

    (got, last), peer, _ = on_fake_time(download_and_keep, vehicle=v)
    assert last.items == got and last.resends == 0 and len(got) == len(items)
    assert peer.sent[0] == "MISSION_REQUEST_LIST" and peer.sent[-1] == "MISSION_ACK"


def test_exchange_times_out_by_name_after_exactly_retries_plus_one_timeouts():
    items = items_of("paper-case2-line.yaml")
    err, peer, t = on_fake_time(lambda ex: ex.upload(items), timeout_s=1.0, retries=4, step=0.25)
    assert isinstance(err, ProtocolError)
    assert str(err) == (
        "timeout: no MISSION_REQUEST for item 0 after MISSION_COUNT (no answer after 5 tries, "
        "1 s apart)"
    )
    assert peer.sent == ["MISSION_COUNT"] * 5
    assert t == pytest.approx(5.0, abs=0.25)  # the fake clock: 5 x 1 s, to the step
    err, peer, t = on_fake_time(lambda ex: ex.download(), timeout_s=0.5, retries=2, step=0.1)
    assert str(err).startswith("timeout: no MISSION_COUNT after MISSION_REQUEST_LIST")
    assert peer.sent == ["MISSION_REQUEST_LIST"] * 3 and t == pytest.approx(1.5, abs=0.1)


def test_exchange_consumes_only_its_own_mission_messages():
    async def main():
        clock = FakeClock()
        sent: list = []
        ex = MissionExchange(sent.append, clock, VEHICLE)
        hb = _from_vehicle(mavlink2.MAVLink_heartbeat_message(10, 3, 0, 0, 4, 3))
        req0 = _from_vehicle(mavlink2.MAVLink_mission_request_int_message(255, 190, 0, 0))
        assert not ex.on_message(req0)  # idle: nothing is ours
        task = asyncio.create_task(ex.upload(items_of("paper-case2-line.yaml")))
        await settle()
        assert ex.busy and [m.get_type() for m in sent] == ["MISSION_COUNT"]
        assert not ex.on_message(hb)
        stranger = _from_vehicle(mavlink2.MAVLink_mission_ack_message(255, 190, 1, 0), (7, 1))
        assert not ex.on_message(stranger)
        fence = _from_vehicle(mavlink2.MAVLink_mission_request_int_message(255, 190, 0, 1))
        assert not ex.on_message(fence)
        assert ex.on_message(req0)
        assert [m.get_type() for m in sent] == ["MISSION_COUNT", "MISSION_ITEM_INT"]
        with pytest.raises(ProtocolError, match="already in progress"):
            await ex.download()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        assert not ex.busy

    asyncio.run(main())


def test_a_send_that_fails_ends_the_transfer_with_a_link_error():
    def broken(_msg) -> None:
        raise LinkError("cannot send: the port is gone")

    async def main():
        ex = MissionExchange(broken, FakeClock(), VEHICLE)
        with pytest.raises(LinkError, match="the port is gone"):
            await ex.download()
        assert not ex.busy

    asyncio.run(main())


def test_an_invalid_sequence_before_the_last_item_then_accepted_completes_the_upload():
    """Seen on real UDP with 20 % loss: the request for the last item is lost, our resent
    second-to-last gets INVALID_SEQUENCE, we send the last at once, and the vehicle accepts."""
    items = items_of("paper-case2-line.yaml")
    last = len(items) - 1
    up = Uploader(*VEHICLE, items=items)
    up.start(0.0)
    for seq in range(last):
        req = _from_vehicle(mavlink2.MAVLink_mission_request_int_message(255, 190, seq, 0))
        up.handle(req, 0.1 * (seq + 1))
    up.poll(10.0)  # the request for the last item was lost: item last - 1 goes again
    late = _from_vehicle(mavlink2.MAVLink_mission_ack_message(255, 190, 13, 0))
    out = up.handle(late, 10.1)
    assert [(m.get_type(), m.seq) for m in out] == [("MISSION_ITEM_INT", last)]
    up.handle(_from_vehicle(mavlink2.MAVLink_mission_ack_message(255, 190, 0, 0)), 10.2)
    assert up.done and up.error is None


def test_a_lost_accept_after_the_invalid_sequence_shortcut_is_confirmed_by_the_count():
    """As above, but the ACCEPTED is lost too: our resent last item finds no upload in
    progress (MAV_MISSION_ERROR), and the vehicle's MISSION_COUNT confirms the upload."""
    items = items_of("paper-case2-line.yaml")
    last = len(items) - 1
    up = Uploader(*VEHICLE, items=items)
    up.start(0.0)
    for seq in range(last):
        req = _from_vehicle(mavlink2.MAVLink_mission_request_int_message(255, 190, seq, 0))
        up.handle(req, 0.1 * (seq + 1))
    up.poll(10.0)
    up.handle(_from_vehicle(mavlink2.MAVLink_mission_ack_message(255, 190, 13, 0)), 10.1)
    (resent,) = up.poll(20.0)
    assert (resent.get_type(), resent.seq) == ("MISSION_ITEM_INT", last)
    error = _from_vehicle(mavlink2.MAVLink_mission_ack_message(255, 190, 1, 0))
    (ask,) = up.handle(error, 20.1)
    assert ask.get_type() == "MISSION_REQUEST_LIST" and not up.done
    count = mavlink2.MAVLink_mission_count_message(255, 190, len(items), 0)
    up.handle(_from_vehicle(count), 20.2)
    assert up.done and up.error is None and up.verified


# ---------------------------------------------------------------- hostile vehicles (issue 11.5)


class ReRequester:
    """A vehicle that answers MISSION_COUNT and every item with requests from ``pattern``
    (e.g. item 0 for ever): always answering, never progressing."""

    def __init__(self, pattern: tuple[int, ...] = (0,)) -> None:
        self.pattern = pattern
        self.n = 0

    def handle(self, msg, reply, now: float) -> bool:
        if msg.get_type() in ("MISSION_COUNT", "MISSION_ITEM_INT"):
            seq = self.pattern[self.n % len(self.pattern)]
            self.n += 1
            reply(mavlink2.MAVLink_mission_request_int_message(255, 190, seq, 0))
        return True

    def update(self, now: float) -> None:
        pass


@pytest.mark.parametrize("pattern", [(0,), (0, 1)])
def test_a_vehicle_that_keeps_re_requesting_fails_by_name_in_bounded_time(pattern):
    items = items_of("paper-case2-line.yaml")
    up = Uploader(*VEHICLE, timeout_s=1.0, retries=8, items=items)
    t = run(up, ReRequester(pattern), max_time=60.0)
    assert re.fullmatch(
        rf"the vehicle requested item [{''.join(map(str, pattern))}] \d+ times without "
        rf"progress for 9\.0 s \(no MISSION_REQUEST for item {max(pattern) + 1}\)",
        str(up.error),
    ), up.error
    assert 9.0 <= t <= 9.05  # (retries + 1) x timeout after the last progress


def test_a_re_requesting_vehicle_fails_on_fake_time_through_the_exchange():
    items = items_of("paper-case2-line.yaml")
    err, peer, t = on_fake_time(
        lambda ex: ex.upload(items), vehicle=ReRequester(), timeout_s=1.0, retries=9, step=0.1
    )
    assert isinstance(err, ProtocolError), err
    n = peer.sent.count("MISSION_ITEM_INT")
    assert n > 50  # the vehicle really kept asking, every 0.1 s step or faster
    assert str(err).startswith(f"the vehicle requested item 0 {n - 1} times without progress")
    assert "for 10.0 s (no MISSION_REQUEST for item 1)" in str(err)
    assert t == pytest.approx(10.0, abs=0.1)


class BadItemVehicle:
    """Answers a download with a mission of ``len(items)`` whose items it sends as given:
    ``items[k]`` is a function (seq) -> message."""

    def __init__(self, items) -> None:
        self.items = items

    def handle(self, msg, reply, now: float) -> bool:
        if msg.get_type() == "MISSION_REQUEST_LIST":
            reply(mavlink2.MAVLink_mission_count_message(255, 190, len(self.items), 0))
        elif msg.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            reply(self.items[msg.seq](msg.seq))
        return True

    def update(self, now: float) -> None:
        pass


NAN = float("nan")


def legacy(cmd=16, frame=3, x=63.44, y=10.4, z=0.0, p=(0.0, 0.0, 0.0, 0.0)):
    return lambda seq: mavlink2.MAVLink_mission_item_message(
        255, 190, seq, frame, cmd, 0, 1, *p, x, y, z, 0
    )


def item_int(cmd=16, frame=3, x=634400000, y=104000000, z=0.0, p=(0.0, 0.0, 0.0, 0.0)):
    return lambda seq: mavlink2.MAVLink_mission_item_int_message(
        255, 190, seq, frame, cmd, 0, 1, *p, x, y, z, 0
    )


HOME = legacy(frame=0)


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (
            legacy(x=NAN, y=NAN),
            "MISSION_ITEM seq 1 (MAV_CMD_NAV_WAYPOINT) has x (latitude) = nan",
        ),
        (legacy(y=NAN), "MISSION_ITEM seq 1 (MAV_CMD_NAV_WAYPOINT) has y (longitude) = nan"),
        (legacy(x=91.0), "has x (latitude) = 91.0: out of range (at most 90 degrees)"),
        (legacy(p=(0.0, float("inf"), 0.0, 0.0)), "has param2 = inf: infinite"),
        (legacy(z=float("-inf")), "MISSION_ITEM seq 1 (MAV_CMD_NAV_WAYPOINT) has z = -inf"),
        (
            item_int(x=1_900_000_000),
            "MISSION_ITEM_INT seq 1 (MAV_CMD_NAV_WAYPOINT) has x (latitude) = 1900000000",
        ),
        (legacy(cmd=178, frame=2, x=1e30), "has x = 1e+30: does not fit the int32"),
    ],
)
def test_a_bad_item_fails_the_download_by_name_not_with_a_traceback(bad, message):
    down = download(BadItemVehicle([HOME, bad, legacy()]), max_time=5.0)
    assert isinstance(down.error, ProtocolError)
    assert str(down.error).startswith("the vehicle sent a bad mission item: ")
    assert message in str(down.error)
    assert len(down.items) == 1  # stopped at the bad item


def test_a_nan_item_fails_the_exchange_download_with_a_protocol_error():
    vehicle = BadItemVehicle([HOME, legacy(x=NAN, y=NAN)])
    err, peer, _ = on_fake_time(lambda ex: ex.download(), vehicle=vehicle)
    assert isinstance(err, ProtocolError), err
    assert "MISSION_ITEM seq 1 (MAV_CMD_NAV_WAYPOINT) has x (latitude) = nan" in str(err)
    assert "MISSION_ACK" not in peer.sent  # a failed download is not acknowledged


def test_nan_where_mavlink_allows_it_is_kept_as_the_default():
    """common.xml: NaN (float) / INT32_MAX (integer) mark optional/default values."""
    speed_no_xy = legacy(cmd=178, frame=2, x=NAN, y=NAN, p=(1.0, 2.0, -1.0, NAN))
    yaw_default = legacy(p=(0.0, 0.0, 0.0, NAN), z=NAN)
    down = download(BadItemVehicle([HOME, speed_no_xy, yaw_default, legacy(x=63.45)]))
    assert down.error is None, down.error
    speed, wp = down.items[1], down.items[2]
    assert (speed.x, speed.y) == (2**31 - 1, 2**31 - 1)  # MISSION_ITEM_INT's "no value"
    assert speed.param2 == 2.0 and np.isnan(speed.param4)
    assert np.isnan(wp.param4) and np.isnan(wp.z) and wp.x == round(float(np.float32(63.44)) * 1e7)


def test_a_do_jump_without_a_target_is_a_mission_error_not_a_value_error():
    from usv_companion.errors import MissionError
    from usv_companion.mission.protocol import mission_from_items

    jump = legacy(cmd=177, frame=2, x=0.0, y=0.0, p=(NAN, -1.0, 0.0, 0.0))
    down = download(BadItemVehicle([HOME, legacy(), legacy(x=63.45), jump]))
    assert down.error is None
    with pytest.raises(MissionError, match=r"item 3: DO_JUMP has no target item \(param1 is nan\)"):
        mission_from_items(down.items)


@st.composite
def vehicle_replies(draw):
    """A mission download's worth of hostile MISSION_ITEM / MISSION_ITEM_INT answers."""
    floats = st.floats(allow_nan=True, allow_infinity=True, width=32)
    n = draw(st.integers(1, 5))
    out = []
    for _ in range(n):
        cmd = draw(st.sampled_from([16, 17, 18, 19, 177, 178, 203, 0, 65535]))
        frame = draw(st.sampled_from([0, 2, 3, 5, 6, 1, 255]))
        p = tuple(draw(floats) for _ in range(4))
        z = draw(floats)
        if draw(st.booleans()):
            x, y = draw(floats), draw(floats)
            out.append(legacy(cmd, frame, x, y, z, p))
        else:
            x = draw(st.integers(-(2**31), 2**31 - 1))
            y = draw(st.integers(-(2**31), 2**31 - 1))
            out.append(item_int(cmd, frame, x, y, z, p))
    return out


@settings(max_examples=150, deadline=None)
@given(vehicle_replies())
def test_no_vehicle_reply_raises_anything_but_a_named_error(replies):
    """The download and the conversion ``run --mission vehicle`` makes of it: a ProtocolError
    or a MissionError (both end the command by name), never another exception."""
    from usv_companion.errors import UsvError
    from usv_companion.mission.protocol import mission_from_items

    down = download(BadItemVehicle(replies), max_time=5.0)
    if down.error is not None:
        assert isinstance(down.error, ProtocolError)
        return
    assert len(down.items) == len(replies)
    with contextlib.suppress(UsvError):  # a MissionError or another named error: fine
        mission_from_items(down.items)


# ---------------------------------------------------------------- verified upload


class KeepsOldMission:
    """The SITL's MissionServer, but a completed upload is acknowledged and then dropped:
    the vehicle keeps the mission it had (the same length, so a count check passes)."""

    def __init__(self, vehicle: MissionServer) -> None:
        self.vehicle = vehicle

    def handle(self, msg, reply, now: float) -> bool:
        before = list(self.vehicle.items)
        ok = self.vehicle.handle(msg, reply, now)
        if self.vehicle.items != before and before:
            self.vehicle.items = before
        return ok

    def update(self, now: float) -> None:
        self.vehicle.update(now)


def shifted(items: list[MissionItem], seq: int, dx: int) -> list[MissionItem]:
    out = list(items)
    out[seq] = dataclasses.replace(out[seq], x=out[seq].x + dx)
    return out


def test_an_upload_the_vehicle_does_not_keep_fails_verification_by_item_and_field():
    old = items_of("paper-case2-line.yaml")
    new = shifted(old, 2, 1)  # 1e-7 degree: the smallest difference there is
    v = server()
    got, _, _ = on_fake_time(lambda ex: ex.upload(old), vehicle=v)
    assert got.verified
    err, peer, _ = on_fake_time(lambda ex: ex.upload(new), vehicle=KeepsOldMission(v))
    assert isinstance(err, ProtocolError), err
    assert str(err) == (
        f"verification failed: item 2 (MAV_CMD_NAV_WAYPOINT) differs in x: sent {new[2].x}, "
        f"the vehicle holds {old[2].x}"
    )
    assert "MISSION_REQUEST_LIST" in peer.sent  # it read the mission back


def test_a_verified_upload_reads_back_over_the_same_exchange_and_says_so():
    items = items_of("harbour-tour.yaml")
    v = server()
    got, peer, _ = on_fake_time(lambda ex: ex.upload(items), 0.2, 3, v, timeout_s=0.5)
    assert isinstance(got, Transfer), got
    assert got.verified and got.verify_seconds > 0 and got.resends > 0
    first_list = peer.sent.index("MISSION_REQUEST_LIST")
    assert "MISSION_COUNT" in peer.sent[:first_list]  # the read-back follows the upload
    assert peer.sent[-1] == "MISSION_ACK"
    plain, peer, _ = on_fake_time(lambda ex: ex.upload(items, verify=False), vehicle=server())
    assert not plain.verified and "MISSION_REQUEST_LIST" not in peer.sent


def _it(**kw) -> MissionItem:
    base = {"seq": 1, "command": 16, "frame": 3, "x": 634389123, "y": 103990456}
    return MissionItem(**{**base, **kw})


@pytest.mark.parametrize(
    ("sent", "held", "source", "diff"),
    [
        (_it(), _it(), "MISSION_ITEM_INT", None),
        (_it(frame=6), _it(frame=3), "MISSION_ITEM_INT", None),  # AP reports the plain frame
        (
            _it(frame=3),
            _it(frame=0),
            "MISSION_ITEM_INT",
            ("frame", "MAV_FRAME_GLOBAL_RELATIVE_ALT", "MAV_FRAME_GLOBAL"),
        ),
        (_it(command=178, frame=2), _it(command=178, frame=0), "MISSION_ITEM_INT", None),
        (
            _it(command=178),
            _it(command=16),
            "MISSION_ITEM_INT",
            ("command", "MAV_CMD_DO_CHANGE_SPEED", "MAV_CMD_NAV_WAYPOINT"),
        ),
        (_it(param2=1.2), _it(param2=float(np.float32(1.2))), "MISSION_ITEM_INT", None),
        (_it(param2=1.2), _it(param2=1.3), "MISSION_ITEM_INT", ("param2", "1.2", "1.3")),
        (_it(param4=NAN), _it(param4=0.0), "MISSION_ITEM_INT", None),  # NaN: the default
        (_it(param4=0.0), _it(param4=NAN), "MISSION_ITEM_INT", ("param4", "0", "nan")),
        (_it(y=103990457), _it(), "MISSION_ITEM_INT", ("y", "103990457", "103990456")),
        (_it(), _it(x=round(float(np.float32(63.4389123)) * 1e7)), "MISSION_ITEM", None),
        (_it(), _it(x=634389123 + 200), "MISSION_ITEM", ("x", "634389123", "634389323")),
        (_it(z=2.345), _it(z=2.34), "MISSION_ITEM_INT", None),  # AP keeps centimetres
        (_it(z=2.345), _it(z=2.2), "MISSION_ITEM_INT", ("z", "2.345", "2.2")),
    ],
)
def test_item_difference_compares_as_the_vehicle_stores(sent, held, source, diff):
    from usv_companion.mission.protocol import item_difference

    assert item_difference(sent, held, source) == diff


def test_compare_items_names_a_count_mismatch():
    from usv_companion.mission.protocol import compare_items

    items = items_of("paper-case2-line.yaml")
    with pytest.raises(ProtocolError, match="the vehicle holds 3 items, not the 4 uploaded"):
        compare_items(items, items[:3])
    compare_items(items, [dataclasses.replace(items[0], x=1), *items[1:]])  # home: its own
