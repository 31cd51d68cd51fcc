"""usv-sitl's vehicle: the rooms wired together, one select loop, and the bad-input ledger.

**Time.** Simulated time advances in loop ticks (``--loop-rate``, default 50 Hz as Rover's
SCHED_LOOP_RATE). At ``--speedup N`` tick k is due at wall time ``start + k dt / N``; the loop
sleeps in ``select`` until then (no busy polling) and handles datagrams as they arrive. At
``--speedup 0`` ticks run back to back (as fast as possible). ``time_boot_ms`` is simulated time,
so it stays consistent with the physics at any speed-up.

**A tick**: autopilot, physics, mission timeouts, STATUSTEXTs of the tick, held datagrams whose
latency has passed, then on each link the streams that are due and the next parameters of a
PARAM_REQUEST_LIST.

**Routing** (ArduPilot's): a message for another system or component is not handled; the
others go to the room that answers their type (:mod:`~sitl.server.commands`,
:mod:`~sitl.server.streams`, :mod:`~sitl.server.params`), else to the mission protocol
(:mod:`~sitl.server.missions`); anything else (the GCS's HEARTBEAT, TIMESYNC, ...) needs no answer.

**A numerical blow-up** of the hull state never ends the run either: the world resets the hull
to rest (:class:`~sitl.environment.World`), counts it, and the tick sends its STATUSTEXT.

**Bad input** never crashes the loop: undecodable bytes, messages for another system or
component, messages from a non-GCS sysid where one is required, and out-of-range or non-finite
values are counted by reason (``counters``), answered where the protocol has an answer, and
reported in SYS_STATUS (``errors_comm`` = undecodable datagrams, ``errors_count1`` = wrong
target, ``errors_count2`` = rejected messages) and on exit.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sitl.autopilot import Autopilot, NavInput, ParamSpec, ParamStore
from sitl.environment import Measurement, World
from sitl.server.commands import Commands
from sitl.server.missions import MissionServer
from sitl.server.params import ParamProtocol
from sitl.server.streams import Streams
from sitl.server.transport import COMPID, SYSID, Link, Transport, parse_datagram
from usv_companion.mavlink.signing import frame_message_name


@dataclass
class SimConfig:
    """Everything the CLI decides; the server runs it."""

    outs: list[tuple[str, int]]
    origin: tuple[float, float] = (0.0, 0.0)  # lat, lon (deg)
    speedup: float = 1.0  # 0 = as fast as possible
    loop_rate_hz: float = 50.0
    duration_s: float | None = None  # simulated seconds
    seed: int = 0
    drop_rate: float = 0.0
    latency_s: float = 0.0
    extra_params: list[ParamSpec] = field(default_factory=list)
    signer: Any = None  # a usv_companion.mavlink.signing.Signer: MAVLink 2 signing (None: off)


class Server:
    """usv-sitl's vehicle: the :class:`~sitl.autopilot.Autopilot` and the
    :class:`~sitl.environment.World` behind MAVLink links."""

    def __init__(
        self,
        config: SimConfig,
        world: World,
        autopilot: Autopilot,
        params: ParamStore,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.config = config
        self.world = world
        self.autopilot = autopilot
        self.params = params
        self.log = log or (lambda text: print(text, flush=True))
        self.dt = 1.0 / config.loop_rate_hz
        self.t = 0.0
        self.tick_count = 0
        self.counters: dict[str, int] = {}
        self.parse_errors = 0
        self.wrong_target = 0
        self.rejected = 0
        self.mission = MissionServer(
            home_lat_e7=round(config.origin[0] * 1e7),
            home_lon_e7=round(config.origin[1] * 1e7),
            on_event=self.statustext,
        )
        self.meas: Measurement = world.measure()
        self._stop_reason: str | None = None
        self.transport = Transport(config, self.receive)
        self.streams = Streams(self)
        self.commands = Commands(self)
        self.param_protocol = ParamProtocol(self)
        self._handlers: dict[str, Callable[[Link, Any], None]] = {
            **self.commands.handlers(),
            **self.streams.handlers(),
            **self.param_protocol.handlers(),
        }

    @property
    def links(self) -> list[Link]:
        return self.transport.links

    def local_ports(self) -> list[int]:
        return self.transport.local_ports()

    def close(self) -> None:
        self.transport.close()

    # --- what the rooms share ------------------------------------------------------------------

    def count(self, reason: str) -> None:
        """Count one rejected input by reason (the text names the MAVLink message type)."""
        self.counters[reason] = self.counters.get(reason, 0) + 1
        self.rejected += 1

    def summary(self) -> str:
        mission = sum(self.mission.rejected.values())
        parts = [
            f"undecodable={self.parse_errors}",
            f"wrong_target={self.wrong_target}",
            f"rejected={self.rejected + mission}",
        ]
        details = {**self.counters, **self.mission.rejected}
        detail = "; ".join(f"{k}: {v}" for k, v in sorted(details.items()))
        blowups = f"; hull blow-ups: {self.world.blowups}" if self.world.blowups else ""
        return " ".join(parts) + (f" ({detail})" if detail else "") + blowups

    def send(self, link: Link, msg: Any) -> None:
        self.transport.send(link, msg, self.t)

    def broadcast(self, msg_factory: Callable[[], Any]) -> None:
        """Send one fresh message from ``msg_factory`` on every link."""
        for link in self.links:
            self.send(link, msg_factory())

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for every link (sent at the end of the tick)."""
        self.streams.statustext(severity, text)

    # --- the loop ------------------------------------------------------------------------------

    def request_stop(self, reason: str) -> None:
        """Ask the loop to end after the current tick (safe from signal handlers)."""
        self._stop_reason = reason
        self.transport.wake()

    def install_signal_handlers(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, frame: self.request_stop(signal.Signals(signum).name))

    def run(self) -> str:
        """Run until a signal or ``--duration``; returns why it stopped."""
        speedup = self.config.speedup
        start = time.monotonic()
        while self._stop_reason is None:
            target_t = (self.tick_count + 1) * self.dt
            if speedup > 0:
                deadline = start + target_t / speedup
                polled = False
                while self._stop_reason is None:
                    timeout = deadline - time.monotonic()
                    if timeout <= 0:
                        break
                    self.transport.poll(timeout, self.t)
                    polled = True
                if not polled:
                    self.transport.poll(0.0, self.t)  # running late: take in what has arrived
            else:
                self.transport.poll(0.0, self.t)
            if self._stop_reason is not None:
                break
            self.tick()
            if self.config.duration_s is not None and self.t >= self.config.duration_s - 1e-9:
                self._stop_reason = "duration"
        return self._stop_reason

    def tick(self) -> None:
        """One loop period: autopilot, physics, streams, protocol timeouts."""
        m = self.meas
        nav = NavInput(m.north, m.east, m.psi, m.r, m.forward_speed)
        out = self.autopilot.update(self.t, self.dt, nav)
        self.world.step(out.servo1, out.servo3, self.autopilot.armed, self.dt)
        for severity, text in self.world.events:  # a numerical blow-up, the hull reset
            self.statustext(severity, text)
        self.world.events.clear()
        self.tick_count += 1
        self.t = self.tick_count * self.dt
        self.meas = self.world.measure()
        self.mission.update(self.t)
        for severity, text in self.autopilot.events:
            self.statustext(severity, text)
        self.autopilot.events.clear()
        self.streams.flush_statustext()
        self.transport.release(self.t)
        once_a_second = self.tick_count % round(self.config.loop_rate_hz) == 0
        if self.config.signer is not None and once_a_second:
            self.transport.refresh_signing()  # signing time follows the clock
        for link in self.links:
            self.streams.send_due(link)
            self.param_protocol.send_queued(link)

    # --- receiving -----------------------------------------------------------------------------

    def receive(self, link: Link, data: bytes) -> None:
        """Decode one datagram and handle every message in it; never raises."""
        msgs, torn = parse_datagram(link.mav, data)
        if torn:
            self.parse_errors += 1
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if self.config.signer is not None and "signature" in str(msg.reason).lower():
                    self.count(f"{frame_message_name(msg.data)}: unsigned or bad signature")
                else:
                    self.parse_errors += 1
                continue
            link.received += 1
            try:
                self.handle(link, msg)
            except Exception as exc:  # a bug or an absurd value must not take the vehicle down
                self.count(f"{msg.get_type()}: {type(exc).__name__}: {exc}")

    def _for_us(self, msg: Any) -> bool:
        """ArduPilot routing: messages for another system or component are not handled."""
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, SYSID):
            self.wrong_target += 1
            return False
        tc = getattr(msg, "target_component", None)
        if tc is not None and ts not in (0, None) and tc not in (0, COMPID):
            self.wrong_target += 1
            return False
        return True

    def handle(self, link: Link, msg: Any) -> None:
        if not self._for_us(msg):
            return
        handler = self._handlers.get(msg.get_type())
        if handler is not None:
            handler(link, msg)
            return
        if self.mission.handle(msg, lambda reply: self.send(link, reply), self.t):
            return
        # everything else (HEARTBEAT of the GCS, TIMESYNC, ...) needs no answer here


def print_ready(server: Server, out: Any = None) -> None:
    """The line run_sitl() waits for: ``usv-sitl ready sysid=1 ports=P1,P2 outs=...``."""
    out = out or sys.stdout
    ports = ",".join(str(p) for p in server.local_ports())
    outs = ",".join(link.name for link in server.links)
    print(
        f"usv-sitl ready sysid={SYSID} loop_rate={server.config.loop_rate_hz:g} "
        f"speedup={server.config.speedup:g} ports={ports} outs={outs}",
        file=out,
        flush=True,
    )
