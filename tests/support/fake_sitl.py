"""usv-sitl's own vehicle, in process, on fake time: the physics loopback tests without sockets.

    rig = run_fake(CASE2, scenario, vehicle=sitl_vehicle("--current", "0.3@135"), ...)

:class:`SitlVehicle` stands where :class:`tests.support.fake_vehicle.FakeVehicle` stands (it is
what :class:`tests.support.fake_vehicle.MemoryLink` talks to), but the vehicle behind it is the
real one: the :class:`sitl.server.loop.Server` that ``usv-sitl`` builds from the same command
line (:func:`sitl.cli.build_server`: the hull of the vessel file, RK4 at ``--plant-rate``, the
Rover-like autopilot, the streams, the parameters, the mission protocol), with only its UDP
socket swapped for an in-memory one. Its loop ticks at ``--loop-rate`` on the
:class:`usv_companion.clock.FakeClock` the daemon runs on, so a minute of following a path takes
seconds. Bytes are real MAVLink both ways (pymavlink framing and CRC); delivery is one
event-loop pass later, as a datagram on 127.0.0.1 would be.

What the vehicle received and sent is kept as :class:`~tests.support.fake_vehicle.Seen` records
(fake time, message), as the relay of :mod:`tests.support.companion` keeps them, so ground truth
comes from the SITL's own telemetry (GLOBAL_POSITION_INT), never from the daemon's belief.
The real-process, real-UDP rig (:func:`tests.support.companion.companion_rig`) still runs Case 2
(``tests/test_daemon_loopback.py``), so the transport stays covered.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from typing import Any

from sitl.cli import build_parser, build_server
from sitl.server.loop import Server
from sitl.server.transport import parse_datagram
from tests.support.companion import initial_arg
from tests.support.fake_vehicle import MemoryLink, Seen, _parser
from usv_companion.clock import FakeClock
from usv_companion.mavlink.link import Endpoint, MAVMessage
from usv_companion.mission.model import Mission


class _MemorySocket:
    """What the SITL's link sends on: hands each datagram to the attached memory links."""

    def __init__(self, vehicle: SitlVehicle) -> None:
        self.vehicle = vehicle

    def sendto(self, data: bytes, _addr: Any) -> int:
        self.vehicle.transmit(data)
        return len(data)

    def getsockname(self) -> tuple[str, int]:
        return ("memory", 0)

    def close(self) -> None:
        pass

    def fileno(self) -> int:  # never registered with a selector
        return -1


class SitlVehicle:
    """The real usv-sitl server behind :class:`MemoryLink`s, ticked on a :class:`FakeClock`.

    Parameters
    ----------
    clock : the fake clock both sides run on.
    server : a server from :func:`sitl.cli.build_server` with exactly one ``--out`` link.
    """

    def __init__(self, clock: FakeClock, server: Server) -> None:
        if len(server.links) != 1:
            raise ValueError("the in-process SITL takes exactly one link")
        self.clock = clock
        self.server = server
        link = server.links[0]
        with contextlib.suppress(Exception):
            server.transport._sel.unregister(link.sock)
        link.sock.close()
        link.sock = _MemorySocket(self)  # type: ignore[assignment]
        self._link = link
        self.received: list[Seen] = []  # what reached the vehicle (daemon -> SITL)
        self.sent: list[Seen] = []  # what the vehicle sent (SITL -> daemon)
        self._in = _parser()
        self._links: list[MemoryLink] = []
        self._task: asyncio.Task[None] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    # ------------------------------------------------------------------ wiring (as FakeVehicle)

    def link_factory(
        self,
        endpoint: Endpoint,
        sysid: int,
        compid: int,
        on_message: Callable[[MAVMessage, float], None],
        clock: Any,
    ) -> MemoryLink:
        """What :class:`usv_companion.daemon.Daemon` takes as ``link_factory``."""

        def seen(msg: MAVMessage, t: float) -> None:
            self.sent.append(Seen(t, msg))
            on_message(msg, t)

        return MemoryLink(self, endpoint, sysid, compid, seen, clock)  # type: ignore[arg-type]

    def attach(self, link: MemoryLink) -> None:
        self._links.append(link)
        self._loop = asyncio.get_running_loop()
        if self._task is None:
            self._task = self._loop.create_task(self._ticks(), name="sitl-server")

    def detach(self, link: MemoryLink) -> None:
        if link in self._links:
            self._links.remove(link)
        if not self._links and self._task is not None:
            self._task.cancel()
            self._task = None
            self.server.close()

    # ------------------------------------------------------------------ bytes both ways

    def receive(self, data: bytes) -> None:
        """A datagram from the daemon: recorded, then handled by the server as from UDP."""
        t = self.clock.now()
        msgs, _ = parse_datagram(self._in, data)
        self.received.extend(Seen(t, m) for m in msgs if m.get_type() != "BAD_DATA")
        self.server.receive(self._link, data)

    def transmit(self, data: bytes) -> None:
        if self._loop is None:
            return
        for link in self._links:
            self._loop.call_soon(link.deliver, data)

    def seen(self, mtype: str, after: float = float("-inf"), sent: bool = True) -> list[Seen]:
        """The ``mtype`` messages the vehicle sent (``sent``) or received after ``after``."""
        pool = self.sent if sent else self.received
        return [s for s in pool if s.t > after and s.msg.get_type() == mtype]

    # ------------------------------------------------------------------ the loop

    async def _ticks(self) -> None:
        """Tick k at ``t0 + k dt`` of fake time: the server's own loop at ``--speedup 1``."""
        t0 = self.clock.now()
        dt = self.server.dt
        while True:
            await self.clock.sleep_until(t0 + (self.server.tick_count + 1) * dt)
            self.server.tick()


def sitl_vehicle(
    *sitl_args: str, vessel: str | None = None
) -> Callable[[FakeClock, Mission], SitlVehicle]:
    """A ``vehicle`` for :func:`tests.support.fake_rig.run_fake`: usv-sitl built from the same
    command line :func:`tests.support.companion.companion_rig` gives the process (origin and
    start state from the mission, the mission's vessel unless ``vessel``)."""

    def make(clock: FakeClock, mission: Mission) -> SitlVehicle:
        origin = mission.origin or (0.0, 0.0)
        argv = [
            "--origin",
            f"{origin[0]},{origin[1]}",
            *initial_arg(mission),
            *sitl_args,
            "--vessel",
            vessel or mission.vessel or "cybership2-paper",
            "--out",
            "udp:127.0.0.1:9",  # replaced by the memory socket before anything is sent
        ]
        return SitlVehicle(clock, build_server(build_parser().parse_args(argv)))

    return make
