"""The companion service: follow a mission on a real MAVLink link, in one asyncio TaskGroup.

Tasks, all owned by one ``asyncio.TaskGroup`` (an exception in any of them stops the service
with the reason logged; nothing is fire-and-forget):

* **link**: keeps a TCP or serial link open (reopens it when it drops);
* **receive**: while it runs, every parsed message is handled in the link's own callback, as
  it is read (telemetry, pending requests, engagement state: no queue, no extra pass of the
  event loop per message); an exception raised there is handed to this task, which raises it
  in the TaskGroup. Messages read before it starts wait in a queue and go first, in order;
* **tick**: the control loop on a drift-free monotonic schedule (default 50 Hz,
  :class:`usv_companion.clock.Ticker`): state machine, prediction to the control instant
  (:mod:`usv_companion.predict`), the controller, the allocation, the set-point;
* **send**: writes queued messages (heartbeats, commands, STATUSTEXT) to the link; the tick
  writes its own set-point at once when nothing is queued ahead of it (writes never block), and
  after it its status values (NAMED_VALUE_FLOAT), in one datagram on UDP;
* **heartbeat**: HEARTBEAT at 1 Hz as MAV_TYPE_ONBOARD_CONTROLLER from
  MAV_COMP_ID_ONBOARD_COMPUTER, with the configured sysid;
* **session**: start-up with the vehicle (origin, MAV_GCS_SYSID, stream rates), the rates
  report, and ``--auto-engage``;
* **stop**: waits for SIGINT/SIGTERM.

The engagement decision is :mod:`.engagement`'s pure state machine; the start-up
conversation :mod:`.session`; the run log :mod:`.runlog`; the exit report :mod:`.report`.
Every wait goes through the injected :class:`usv_companion.clock.Clock`.

A mode change away from the output's mode releases the RC channels at once
(RC_CHANNELS_OVERRIDE with 0 on ch1/ch3, ``GCS_Common.cpp``), so the last override does not
linger.

guided-rate: the vehicle's own speed and turn-rate loops (Rover's GUIDED,
``set_desired_turn_rate_and_speed``) take u_d and the yaw-rate reference r_d of
:mod:`usv_companion.guidance.guided_rate`, limited to ``guided_max_yaw_rate``.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import signal
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any, Protocol

from ..clock import Clock, MonotonicClock, Tick, Ticker
from ..columns import OBSERVER_COLUMNS, SHADOW_COLUMNS
from ..controller import Controller, ControlStep, LawOutput, VesselState
from ..current_observer import CurrentObserver
from ..errors import LinkError, UsvError
from ..guidance import make_guidance
from ..guidance.guided_rate import clamp_rate, guided_heading_gain, guided_rate_reference
from ..legquality import LegQuality, LegSummary
from ..mavlink.link import Endpoint, Link, MAVMessage, mavlink2, parse_endpoint
from ..mavlink.setpoints import Setpoint, SetpointEncoder, mode_name
from ..mavlink.telemetry import Telemetry, VehicleState
from ..mission.model import Mission
from ..paths import Path
from ..predict import InputHistory, predict
from ..tlog import TlogWriter
from ..vessel import VesselModel
from .engagement import Conditions, State, next_state
from .report import RunStats, report
from .requests import Requests
from .runlog import RunLog, open_run_log
from .session import Session
from .statustext import StatusTextJoiner

log = logging.getLogger("usv_companion.daemon")

COMPONENT_ID = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
HEARTBEAT_PERIOD_S = 1.0
TCP_LINGER_S = 0.25  # a TCP link stays open, reading, this long after the final neutral (s)
FAULT_HOLD_S = 1.0  # a fault keeps the daemon in FAILSAFE this long before it retries (s)
# The stale check looks one tick ahead plus the recent worst lateness of a tick (which decays
# with this half-life, and counts up to this cap): the tick after the last fresh one may start
# late, and its neutral must still go out within the timeout (issue 11, item 9; measured over
# UDP with no margin: 0.484-0.517 s, median 0.507 s, for a 0.5 s timeout).
LATENESS_HALF_LIFE_S = 2.0
LATENESS_CAP_S = 0.05
RX_QUEUE_MAX = 4096  # parsed messages waiting for the receive task
STATUSTEXT_MAX = 50  # characters in one STATUSTEXT
WAIT_STATUS_PERIOD_S = 5.0  # while not engaged, a log line says what the daemon waits for (s)
WAIT_STATUS_FIRST_S = 2.0  # the first such line, this long after the start (s)
# Live status for a GCS, once a second in every state (issue 14 item 17), as NAMED_VALUE_FLOAT
# (names <= 10 characters): usv_state (STATE_CODES), and while following leg (1-based),
# leg_rms / leg_max (|y_e| so far on it, m) and, with --current-observer, cur_n / cur_e (m/s).
# State changes and each leg's end go out as STATUSTEXT.
GCS_STATUS_PERIOD_S = 1.0
STATE_CODES: dict[State, int] = {
    State.WAITING_LINK: 0,
    State.READY: 1,
    State.ENGAGED: 2,
    State.DONE: 3,
    State.FAILSAFE: 4,
}
# Re-engaging searches the path within this much of the last s: the distance the boat can have
# gone since the takeover at this speed (twice the fastest mission speed in missions/, the
# paper's 5 m/s), but never less than the floor (the cross-track error at the takeover, GNSS).
REENGAGE_MAX_SPEED_M_S = 10.0
REENGAGE_WINDOW_MIN_M = 50.0


# --------------------------------------------------------------------------- hooks


@dataclass
class DaemonHooks:
    """Where another part of the system plugs in (systemd notify, watchdog, signing).

    on_tick(tick, on_time): after every control tick; ``on_time`` is False for a tick that
        started late or overran (see :class:`usv_companion.clock.Ticker`).
    on_state(state, reason): on every state change (systemd STATUS=).
    on_ready(): once, when the link is up, the vehicle heard and the mission loaded (READY=1).
    on_stopping(): when shutdown starts (STOPPING=1).
    on_heartbeat(): once a second, from the heartbeat task (e.g. a signing timestamp refresh).
    on_message(msg): every parsed message, BAD_DATA included, before the daemon filters it
        (e.g. to tell a signing key mismatch from a quiet link). An exception raised by a hook
        stops the service with that reason.
    configure_link(link): before the link opens (e.g. ``link.add_mavlink_setup(...)`` for
        signing).
    """

    on_tick: Callable[[Tick, bool], None] | None = None
    on_state: Callable[[State, str], None] | None = None
    on_ready: Callable[[], None] | None = None
    on_stopping: Callable[[], None] | None = None
    on_heartbeat: Callable[[], None] | None = None
    on_message: Callable[[MAVMessage], None] | None = None
    configure_link: Callable[[Link], None] | None = None


class MessageConsumer(Protocol):
    """Something the receive task offers every message from the vehicle to (a mission
    exchange, see :mod:`.session`); ``on_message`` is True when it took the message."""

    def on_message(self, msg: MAVMessage) -> bool: ...


LinkFactory = Callable[[Endpoint, int, int, Callable[[MAVMessage, float], None], Clock], Link]


class _Stop(Exception):
    """Raised inside the TaskGroup to end the service on a signal."""


# --------------------------------------------------------------------------- the daemon


class Daemon:
    """One run of the companion service (see the module docstring).

    Parameters
    ----------
    settings : a :class:`usv_companion.config.RunSettings`.
    mission : the mission to follow; None (``--mission vehicle``) to download the vehicle's own
        over the service's link during the start-up session (:mod:`.session`).
    vessel : the hull model (prediction, allocation, control law).
    clock : the time source of the control loop.
    hooks : see :class:`DaemonHooks`.
    link_factory : makes the link, ``(endpoint, sysid, compid, on_message, clock) -> Link``;
        :class:`usv_companion.mavlink.link.Link` by default (tests pass an in-memory one).
    """

    def __init__(
        self,
        settings: Any,
        mission: Mission | None,
        vessel: VesselModel,
        clock: Clock | None = None,
        hooks: DaemonHooks | None = None,
        link_factory: LinkFactory | None = None,
    ) -> None:
        self.cfg = settings
        self._link_factory: LinkFactory = link_factory or Link
        self.mission: Mission | None = None
        self.vessel = vessel
        self.clock = clock or MonotonicClock()
        self.hooks = hooks or DaemonHooks()
        self.endpoint: Endpoint = parse_endpoint(settings.connect)
        self.period = 1.0 / settings.rate
        self.state = State.WAITING_LINK
        self.stats = RunStats()
        # plausibility limits from the hull; an input older than the timeout is stale on its own
        self.telemetry = Telemetry(
            target_system=settings.target_sysid,
            vessel=vessel,
            timeout=settings.telemetry_timeout,
        )
        self.inputs = InputHistory()
        self.ticker = Ticker(self.clock, self.period, on_tick=self._on_tick)
        self.link: Link | None = None
        self.encoder: SetpointEncoder | None = None
        self.requests = Requests(self.queue_message, self.clock)
        self.session = Session(self)
        self.consumers: list[MessageConsumer] = []  # offered every message before the rest
        self.controller: Controller | None = None
        # --current-observer: stepped once per control tick from the state the law sees and
        # the thrust actually sent, as the batch simulator steps it (usv_companion.batch)
        self.observer = CurrentObserver() if settings.current_observer else None
        # issue 12: on a hull whose model is known to be wrong (the profile carries integral
        # action for that reason) the observer learns the mismatch as a current (3.0 m/s
        # reported for a 0.4 m/s tide on ArduPilot); the integrals take up a steady current
        self._observer_off = self.observer is not None and vessel.approximate
        if self._observer_off:
            self.observer = None
        self.observer_state: tuple[float, ...] = ()
        self.k_g = 0.0
        self.blocker: str | None = "start-up checks not done"
        self.mission_done = False
        self.engaged_once = False
        self.taken_over = False
        self.t_start = self.clock.now()
        self.t_engaged: float | None = None
        self.last_vehicle_t: float | None = None
        self.stop_reason = "stopped"
        self.exit_code = 0
        self.csv: RunLog | None = None
        self.tlog: TlogWriter | None = None
        self._rx: asyncio.Queue[tuple[MAVMessage, float]] | None = None
        self._direct = False  # the receive task runs: messages are handled as they are read
        self._rx_failure: BaseException | None = None  # what handling a message raised
        self._rx_failed: asyncio.Event | None = None
        self._tx: asyncio.Queue[tuple[MAVMessage, float | None]] | None = None
        self._stop_event: asyncio.Event | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._last_s_dot = 0.0
        self._last_status_t = -math.inf
        self._last_gcs_status_t = -math.inf
        self.legs: LegQuality | None = None
        self.shadow: Controller | None = None  # --shadow LAW: computed and logged, never sent
        self._shadow_s_dot = 0.0
        self._status_period = 1.0 / settings.status_rate
        self._release_pending = False
        self._fault: tuple[str, float] | None = None  # (reason, until) of the last fault
        self._lateness = 0.0  # recent worst tick lateness, decaying (s); 0 on a fake clock
        self._lateness_decay = 0.5 ** (self.period / LATENESS_HALF_LIFE_S)
        self._t_released: float | None = None  # when the operator last took over (clock, s)
        self._vehicle_text = StatusTextJoiner()  # the vehicle's STATUSTEXT chunks, joined
        self._last_wait_t = self.t_start  # the last "waiting for ..." line (clock, s)
        self._far_warned = False
        if mission is not None:
            self.bind_mission(mission)

    def bind_mission(self, mission: Mission) -> None:
        """Follow ``mission``: its origin for the local frame, its path, guidance and gains."""
        self.mission = mission
        if mission.origin is not None and self.telemetry.frame is None:
            self.telemetry.set_origin(mission.origin[0], mission.origin[1], "mission")
        self.controller = Controller(
            self.vessel,
            mission.path,
            mission.guidance,
            mission.gains,
            mission.speeds.at,
            mission.s0,
        )
        if self.cfg.shadow:
            self.shadow = Controller(
                self.vessel,
                mission.path,
                make_guidance(self.cfg.shadow, mission.guidance),
                mission.gains,
                mission.speeds.at,
                mission.s0,
            )
        self.legs = LegQuality(
            [leg.s_start for leg in mission.legs],
            [leg.label or f"{i + 1} {leg.kind}" for i, leg in enumerate(mission.legs)],
        )
        self.k_g = self.cfg.guided_heading_gain or guided_heading_gain(
            mission.gains.k2, mission.gains.k3
        )

    # ------------------------------------------------------------------ small helpers

    def boot_ms(self) -> int:
        """Our time since start in ms (the time_boot_ms of what we send)."""
        return int(1e3 * (self.clock.now() - self.t_start)) & 0xFFFFFFFF

    @property
    def target(self) -> tuple[int, int]:
        t = self.telemetry
        return (t.target_system or 1, t.target_component or 1)

    def queue_message(self, msg: MAVMessage, tick_start: float | None = None) -> None:
        if self._tx is not None:
            self._tx.put_nowait((msg, tick_start))

    def _send_from_tick(self, msg: MAVMessage, tick_start: float) -> None:
        """Write a message the tick produced: at once when nothing is queued ahead of it.

        The link's writes never block (UDP sendto, or a bounded buffer on streams), so the tick
        writes its own set-point instead of waking the send task for it: one event-loop pass
        less per tick, in CPU and in latency. Anything already queued (the STATUSTEXT of a
        transition this tick made, a heartbeat) goes first, in order, written here too: so the
        set-point is always stamped with the tick's start in the tlog, ahead of any frame
        received after it (what ``replay`` relies on), and the queued ones with the same
        instant, keeping the stamps in order.
        """
        tx, link = self._tx, self.link
        if tx is None or link is None:
            self.queue_message(msg, tick_start)
            return
        while not tx.empty():
            self._write(link, *tx.get_nowait(), at=tick_start)
        self._write(link, msg, tick_start, at=tick_start)

    def _write(
        self, link: Link, msg: MAVMessage, tick_start: float | None, at: float | None = None
    ) -> None:
        """Send ``msg`` (``at``: its instant in the tlog, :meth:`Link.send`); a tick's message
        adds its tick-start -> kernel latency to the statistics."""
        if link.send(msg, at=at) and tick_start is not None and link.last_send_time is not None:
            self.stats.send_latency.add(link.last_send_time - tick_start)

    def _send_all_from_tick(self, msgs: list[MAVMessage]) -> None:
        """Write what the tick made after its set-point (status values) at once, in one
        datagram on UDP (:meth:`Link.send_all`), when nothing is queued ahead of it; else
        queue it, in order."""
        tx, link = self._tx, self.link
        if tx is None or link is None or not tx.empty():
            for msg in msgs:
                self.queue_message(msg)
            return
        link.send_all(msgs)

    def statustext(self, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT to the vehicle (ArduPilot forwards it to the ground station)."""
        data = text.encode("ascii", "replace")[:STATUSTEXT_MAX]
        self.queue_message(mavlink2.MAVLink_statustext_message(severity, data, 0, 0))

    def request_stop(self, reason: str = "stop requested") -> None:
        """Stop the service (what SIGINT and SIGTERM do)."""
        self.stop_reason = reason
        if self._stop_event is not None:
            self._stop_event.set()

    # ------------------------------------------------------------------ running

    async def run(self) -> int:
        """Run until a signal or a failure. Returns the exit code (0, or 1 on a failure)."""
        loop = asyncio.get_running_loop()
        self._rx = asyncio.Queue(maxsize=RX_QUEUE_MAX)
        self._rx_failed = asyncio.Event()
        self._rx_failure = None
        self._tx = asyncio.Queue()
        self._stop_event = asyncio.Event()
        self.t_start = self.clock.now()
        self._last_wait_t = self.t_start - WAIT_STATUS_PERIOD_S + WAIT_STATUS_FIRST_S
        self.link = self._link_factory(
            self.endpoint, self.cfg.sysid, COMPONENT_ID, self._on_message, self.clock
        )
        if self.hooks.configure_link is not None:
            self.hooks.configure_link(self.link)
        if self.cfg.tlog:
            self.tlog = TlogWriter(self.cfg.tlog)
            self.link.recorder = self.tlog.recorder(self.clock)
            log.info("tlog: %s", self.cfg.tlog)
        try:
            await self.link.open()
        except LinkError:
            if self.tlog is not None:
                self.tlog.close()
            raise
        shadow = bool(self.cfg.shadow)
        if self.cfg.log:
            self.csv = open_run_log(
                self.cfg.log,
                time.time(),
                (*(OBSERVER_COLUMNS if self.observer else ()), *(SHADOW_COLUMNS if shadow else ())),
                keep=self.cfg.log_keep,
                max_mb=self.cfg.log_max_mb,
            )
            log.info("run log: %s", self.csv.path)
        log.info(
            "usv-companion run: mission %s, vessel %s, output %s at %g Hz, sysid %d, "
            "telemetry timeout %g s",
            self.mission.name if self.mission is not None else "from the vehicle",
            self.vessel.name,
            self.cfg.output,
            self.cfg.rate,
            self.cfg.sysid,
            self.cfg.telemetry_timeout,
        )
        if self._observer_off:
            log.warning(
                "current observer stays off: profile %r has integral action, i.e. its model "
                "is not exact, and the observer would take the model's mismatch for a current "
                "(the vehicle reports no speed through the water to check it against); the "
                "integrals take up a steady current instead",
                self.vessel.name,
            )
        if self.link.local_address is not None:
            host, port = self.link.local_address
            log.info("link: local address %s:%d", host, port)
        self.encoder = SetpointEncoder(self.cfg.output, self.vessel, *self.target)
        signals = (signal.SIGINT, signal.SIGTERM)
        installed = []
        for sig in signals:
            try:
                loop.add_signal_handler(sig, self.request_stop, f"signal {sig.name}")
                installed.append(sig)
            except (NotImplementedError, RuntimeError, ValueError):
                pass  # not the main thread (tests drive the daemon directly)
        try:
            async with asyncio.TaskGroup() as tg:
                self._tg = tg
                tg.create_task(self._stop_task(), name="stop")
                tg.create_task(self.link.run(), name="link")
                tg.create_task(self._receive_task(), name="receive")
                tg.create_task(self._send_task(), name="send")
                tg.create_task(self._heartbeat_task(), name="heartbeat")
                tg.create_task(self.session.run(), name="session")
                tg.create_task(self.ticker.run(self._tick), name="tick")
        except* _Stop:
            pass
        except* Exception as group:
            # a named error (a bad vehicle reply, a refused mission...) is logged as its
            # message and exits 2, as every command does; anything else is a bug: traceback, 1
            for exc in group.exceptions:
                if isinstance(exc, UsvError):
                    log.error("service failed: %s", exc)
                else:
                    log.error("service failed: %s: %s", type(exc).__name__, exc, exc_info=exc)
            first = group.exceptions[0]
            self.stop_reason = f"failure: {type(first).__name__}: {first}"
            self.exit_code = 2 if all(isinstance(e, UsvError) for e in group.exceptions) else 1
        finally:
            self._tg = None
            for sig in installed:
                loop.remove_signal_handler(sig)
            await self._shutdown()
        return self.exit_code

    async def _shutdown(self) -> None:
        """Neutral set-point if we were steering, close the link, flush the log, report.

        On TCP the link lingers ``TCP_LINGER_S`` after the neutral, still reading, before it
        closes: closing a socket with unread incoming data sends RST, and the autopilot's stack
        then drops what its application had not read yet, the neutral among it (measured
        against ArduPilot SITL: the override then lapsed only after RC_OVERRIDE_TIME, 3 s).
        """
        if self.hooks.on_stopping is not None:
            self.hooks.on_stopping()
        link, enc = self.link, self.encoder
        if (
            link is not None
            and enc is not None
            and self.state
            in (
                State.ENGAGED,
                State.FAILSAFE,
                State.DONE,
            )
        ):
            sp = enc.neutral(self.boot_ms())
            for _ in range(3):  # UDP may lose one; the vehicle takes the last
                link.send(sp.msg)
            self.stats.neutral_setpoints += 1
            log.info("shutdown: neutral set-point sent")
            if link.endpoint.kind == "tcp":
                await self.clock.sleep_until(self.clock.now() + TCP_LINGER_S)
        if link is not None:
            link.close()
        if self.csv is not None:
            self.csv.close()
        for whole in self._vehicle_text.flush():
            self._say_vehicle_text(whole.text, whole.complete)
        if self.tlog is not None:
            self.tlog.close()
        if self.legs is not None:
            self.legs.finish(complete=False)
        # The exit report is the command's output, on stdout (``run`` prints it, once): not
        # also logged here, as under systemd stdout and stderr both reach the journal.
        report = self.report()
        if self.cfg.report_json:
            try:
                with open(self.cfg.report_json, "w", encoding="utf-8") as fh:
                    json.dump(report, fh, indent=1)
            except OSError as exc:
                log.error("cannot write %s: %s", self.cfg.report_json, exc.strerror)

    async def _stop_task(self) -> None:
        assert self._stop_event is not None
        await self._stop_event.wait()
        log.info("stopping: %s", self.stop_reason)
        raise _Stop

    # ------------------------------------------------------------------ receiving

    def _on_message(self, msg: MAVMessage, t: float) -> None:
        """The link's callback: handle the message now while the receive task runs, else queue
        it for that task (see the module docstring)."""
        if self._direct:
            if self._rx_failure is not None:  # the service is stopping on that failure
                return
            try:
                self._dispatch(msg, t)
            except Exception as exc:  # raised in the TaskGroup by the receive task
                assert self._rx_failed is not None
                self._rx_failure = exc
                self._rx_failed.set()
            return
        assert self._rx is not None
        try:
            self._rx.put_nowait((msg, t))
        except asyncio.QueueFull:
            self.stats.rx_dropped += 1

    async def _receive_task(self) -> None:
        rx, failed = self._rx, self._rx_failed
        assert rx is not None and failed is not None
        while not rx.empty():  # what came before the service started, in order
            msg, t = rx.get_nowait()
            self._dispatch(msg, t)
        self._direct = True
        try:
            await failed.wait()
            assert self._rx_failure is not None
            raise self._rx_failure
        finally:
            self._direct = False

    def _dispatch(self, msg: MAVMessage, t: float) -> None:
        if self.hooks.on_message is not None:
            self.hooks.on_message(msg)
        tel = self.telemetry
        known = tel.target_system is not None
        if not tel.accept(msg):
            return
        if not known and tel.target_system is not None:
            self._vehicle_identified()
        self.last_vehicle_t = t
        for consumer in self.consumers:
            if consumer.on_message(msg):
                return
        mtype = msg.get_type()
        if mtype in ("COMMAND_ACK", "PARAM_VALUE"):
            self.requests.on_message(msg)
            return
        if mtype == "STATUSTEXT":
            sender = (msg.get_srcSystem(), msg.get_srcComponent())
            chunk = (str(msg.text), int(getattr(msg, "id", 0)), int(getattr(msg, "chunk_seq", 0)))
            for whole in self._vehicle_text.add(sender, int(msg.severity), *chunk, t):
                self._say_vehicle_text(whole.text, whole.complete)
            return
        kind = tel.update(msg, t)
        if kind == "reboot":
            # mode and arming are forgotten until a fresh heartbeat: nothing steers on them
            log.warning("vehicle rebooted: waiting for its heartbeat before steering again")
            self.statustext("USV: vehicle reboot seen", mavlink2.MAV_SEVERITY_WARNING)
        elif kind == "status":
            self.session.on_status()
        elif kind == "home":
            self.session.on_home()

    @staticmethod
    def _say_vehicle_text(text: str, complete: bool) -> None:
        log.info("vehicle says: %s%s", text, "" if complete else " [...]")

    def waiting_for(self, now: float) -> str | None:
        """What the daemon waits for before it can engage, as one line (None: nothing).

        Logged every ``WAIT_STATUS_PERIOD_S`` while not engaged, so a silent start says why.
        """
        tel, st = self.telemetry, self.state
        where = self.cfg.connect
        if self.link is not None and self.link.local_address is not None:
            host, port = self.link.local_address
            where += f" (local {host}:{port})"
        if tel.target_system is None or self.last_vehicle_t is None:
            return f"waiting for a heartbeat on {where}"
        if st is State.WAITING_LINK:
            quiet = now - self.last_vehicle_t
            return f"waiting for the vehicle: nothing heard for {quiet:.0f} s on {where}"
        if st in (State.ENGAGED, State.DONE):
            return None
        if self.mission is None:
            return "waiting for the vehicle's mission (downloading)"
        if tel.frame is None:
            return "waiting for HOME_POSITION (the local origin)"
        far = self.far_away()
        if far is not None:
            return far
        c = self.conditions(now)
        if c.blocker is not None:
            return f"{st.value}: not engaging: {c.blocker}"
        if not c.fresh:
            return f"{st.value}: waiting for telemetry: {c.stale}"
        if st is State.FAILSAFE:
            return f"FAILSAFE: {c.fault or 'waiting for fresh telemetry'}"
        spec = self.encoder.spec if self.encoder is not None else None
        want = spec.mode_name if spec is not None else "the output's mode"
        now_is = f"vehicle in {c.mode}, {'armed' if c.armed else 'disarmed'}"
        return f"READY: waiting for {want} and armed ({now_is})"

    def far_away(self) -> str | None:
        """The vehicle is far from the mission's origin: where it is, and what to do."""
        far, frame = self.telemetry.far_fix, self.telemetry.frame
        if far is None or frame is None:
            return None
        km = far.distance_m / 1000.0
        return (
            f"the vehicle is at {far.lat_deg:.5f}, {far.lon_deg:.5f}, {km:,.1f} km (great circle) "
            f"from the mission origin {frame.lat0_deg:.5f}, {frame.lon0_deg:.5f}: its positions "
            f"are refused beyond {self.telemetry.limits.max_range_m / 1000:g} km. Bring the boat "
            "to the mission, use a mission near the boat, or start the simulator at the "
            "mission (usv-sitl --mission FILE)"
        )

    def _status_line(self, now: float) -> None:
        """Every few seconds while not engaged: what the daemon waits for; stale vehicle text."""
        for whole in self._vehicle_text.flush(now):
            self._say_vehicle_text(whole.text, whole.complete)
        if not self._far_warned and self.telemetry.far_fix is not None:
            self._far_warned = True  # at once, the first time; then with the status lines
            log.warning("%s", self.far_away())
            self.statustext("USV: vehicle far from mission origin", mavlink2.MAV_SEVERITY_WARNING)
            self._last_wait_t = now
        if self.state is State.ENGAGED or now - self._last_wait_t < WAIT_STATUS_PERIOD_S:
            return
        self._last_wait_t = now
        text = self.waiting_for(now)
        if text is not None:
            log.info("%s", text)

    def _vehicle_identified(self) -> None:
        tel = self.telemetry
        assert self.link is not None and tel.target_system is not None
        self.link.target_system = tel.target_system
        self.encoder = SetpointEncoder(self.cfg.output, self.vessel, *self.target)
        log.info("vehicle: sysid %d compid %d", tel.target_system, tel.target_component)

    # ------------------------------------------------------------------ sending

    async def _send_task(self) -> None:
        tx = self._tx
        link = self.link
        assert tx is not None and link is not None
        while True:
            self._write(link, *await tx.get())

    async def _heartbeat_task(self) -> None:
        while True:
            status = (
                mavlink2.MAV_STATE_ACTIVE
                if self.state is State.ENGAGED
                else mavlink2.MAV_STATE_STANDBY
            )
            self.queue_message(
                mavlink2.MAVLink_heartbeat_message(
                    mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink2.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    status,
                    3,
                )
            )
            if self.hooks.on_heartbeat is not None:
                self.hooks.on_heartbeat()
            await self.clock.sleep_until(self.clock.now() + HEARTBEAT_PERIOD_S)

    def spawn(self, coro: Coroutine[Any, Any, Any], name: str) -> None:
        """Run a coroutine as a task of the service's TaskGroup (its failure stops the service)."""
        if self._tg is None:
            coro.close()
            return
        self._tg.create_task(coro, name=name)

    # ------------------------------------------------------------------ the control tick

    def _on_tick(self, tick: Tick, on_time: bool) -> None:
        if self.hooks.on_tick is not None:
            self.hooks.on_tick(tick, on_time)

    def conditions(self, now: float) -> Conditions:
        tel = self.telemetry
        link_up = self.last_vehicle_t is not None and (
            now - self.last_vehicle_t <= self.cfg.link_timeout
        )
        # look one tick ahead (and the lateness the next tick may have), so that neutral goes
        # out within the timeout (issue 11, item 9)
        lead = self.period + min(self._lateness, LATENESS_CAP_S)
        stale = tel.stale_input(now, self.cfg.telemetry_timeout, lead=lead)
        st = tel.status
        spec = self.encoder.spec if self.encoder is not None else None
        return Conditions(
            link_up=link_up,
            fresh=stale is None,
            stale=stale,
            blocker=self.blocker,
            armed=bool(st and st.armed),
            mode_ok=bool(st and spec and st.custom_mode == spec.mode),
            mode=mode_name(st.custom_mode) if st else "unknown",
            done=self.mission_done,
            fault=self._fault[0] if self._fault is not None and now < self._fault[1] else None,
        )

    def _tick(self, tick: Tick) -> None:
        """One control tick: the state machine, then this tick's set-point, written at once;
        what does not decide the set-point (statistics, status lines, GCS status) comes after
        it, so that it never delays the datagram (issue 10)."""
        now = tick.start
        counted = self.state is not State.WAITING_LINK  # its telemetry age goes in the report
        self._lateness = max(tick.lateness, self._lateness * self._lateness_decay)
        new, reason = next_state(self.state, self.conditions(now))
        if new is not self.state:
            self._transition(new, reason, now)
        self._steer(tick)
        age = self.telemetry.age(now)
        if age is not None and counted:
            self.stats.telemetry_age.add(age)
        self._status_line(now)
        if now - self._last_gcs_status_t >= GCS_STATUS_PERIOD_S - 1e-6:
            self._last_gcs_status_t = now
            self._gcs_status()

    def _steer(self, tick: Tick) -> None:
        """This tick's set-point for the state the tick is in (none while not steering)."""
        enc = self.encoder
        if enc is None:
            return
        if self._release_pending:
            self._release_pending = False
            rel = enc.release()
            if rel is not None:
                self.queue_message(rel, None)
        if self.state is State.ENGAGED:
            self._control(tick)
        elif self.state is State.FAILSAFE or (
            self.state is State.DONE
            and self.mission is not None
            and self.mission.end != "hold"
            and self._steerable()
        ):
            self._send_setpoint(enc.neutral(self.boot_ms()), tick)

    def _gcs_status(self) -> None:
        """The once-a-second NAMED_VALUE_FLOATs (see GCS_STATUS_PERIOD_S)."""
        values: list[tuple[str, float]] = [("usv_state", float(STATE_CODES[self.state]))]
        legs = self.legs
        if self.state is State.ENGAGED and legs is not None and legs.current is not None:
            values.append(("leg", float(legs.current + 1)))
            run = legs.running()
            if run is not None:
                values += [("leg_rms", run[0]), ("leg_max", run[1])]
        if self.observer is not None and self.observer_state:
            values += [("cur_n", self.observer_state[2]), ("cur_e", self.observer_state[3])]
        boot = self.boot_ms()
        self._send_all_from_tick(
            [
                mavlink2.MAVLink_named_value_float_message(boot, name.encode("ascii"), value)
                for name, value in values
            ]
        )

    def _leg_ended(self, summary: LegSummary) -> None:
        log.info(
            "leg %d (%s) %s: |y_e| RMS %.3f m, max %.3f m, settled %s",
            summary.index + 1,
            summary.label,
            "done" if summary.complete else "stopped",
            summary.rms_y_e_m,
            summary.max_y_e_m,
            "never" if summary.settle_s is None else f"after {summary.settle_s:.1f} s",
        )
        self.statustext(summary.statustext())

    def _steerable(self) -> bool:
        st = self.telemetry.status
        return bool(st and self.encoder and st.armed and st.custom_mode == self.encoder.spec.mode)

    def _transition(self, new: State, reason: str, now: float) -> None:
        old = self.state
        self.state = new
        self.stats.transitions[f"{old.value}->{new.value}"] += 1
        text = f"state {old.value} -> {new.value}" + (f": {reason}" if reason else "")
        level = logging.WARNING if new in (State.FAILSAFE, State.WAITING_LINK) else logging.INFO
        log.log(level, "%s", text)
        severity = {
            State.FAILSAFE: mavlink2.MAV_SEVERITY_WARNING,
            State.WAITING_LINK: mavlink2.MAV_SEVERITY_WARNING,
            State.ENGAGED: mavlink2.MAV_SEVERITY_NOTICE,
            State.READY: mavlink2.MAV_SEVERITY_NOTICE,
            State.DONE: mavlink2.MAV_SEVERITY_INFO,
        }[new]
        self.statustext(f"USV {new.value}" + (f": {reason}" if reason else ""), severity)
        if self.hooks.on_state is not None:
            self.hooks.on_state(new, reason)
        if new is State.ENGAGED and old is State.READY:
            self._engage(now)
        if old in (State.ENGAGED, State.FAILSAFE, State.DONE) and new is State.READY:
            self.taken_over = True
            self._release_pending = True  # hand the sticks back at once
            self._t_released = now
            if self.controller is not None:  # what was learnt under our thrust is stale now
                self.controller.reset_integrators()
        if new is State.WAITING_LINK:
            self.session.on_link_lost()
        if new is State.DONE and self.mission is not None and self.mission.end == "hold":
            self.spawn(self.session.request_hold(), "hold")

    def _engage(self, now: float) -> None:
        """Start (or restart after a takeover) following the path."""
        mission, ctl = self.mission, self.controller
        assert mission is not None and ctl is not None  # engaging needs no blocker: it is bound
        self.inputs.clear()
        ctl.reset_integrators()  # integral action starts from 0 at every engagement
        st = self.telemetry.state
        if self.engaged_once and st is not None:
            # re-engaging after a takeover: pick the path up where the boat is now
            ctl.s = self._reengage_s(mission.path, ctl.s, st.state.x, st.state.y, now)
            if self.shadow is not None:
                self.shadow.s = ctl.s
        self.engaged_once = True
        if self.observer is not None and st is not None:
            # the velocity prediction restarts from the measurement; a current learnt before a
            # takeover is kept (it changes slowly, the thrust while the operator drove is unknown)
            u, v = st.state.u, st.state.v
            if self.observer_state:
                self.observer_state = (u, v, *self.observer_state[2:])
            else:
                self.observer_state = self.observer.initial_state(u, v)
        if self.t_engaged is None:
            self.t_engaged = now
        start = "the nearest point of the path" if ctl.s is None else f"s = {ctl.s:.1f} m"
        log.info("following %s from %s", mission.name, start)

    def _reengage_s(
        self, path: Path, s_last: float | None, x: float, y: float, now: float
    ) -> float:
        """Where to pick the path up again: near the last s, on the whole path only if need be.

        The window is how far the boat can have gone since the takeover (time x
        REENGAGE_MAX_SPEED_M_S, at least REENGAGE_WINDOW_MIN_M), so the search costs what the
        window holds, not the whole path (a 115 km survey: ~0.1 ms instead of ~110 ms), and
        it cannot jump to another line of a survey. When even the best point in the window is
        farther than the window (the boat went somewhere unexpected), the whole path is
        searched, and the log says so.
        """
        if s_last is None or not math.isfinite(s_last):
            return path.project(x, y)
        dt = now - self._t_released if self._t_released is not None else math.inf
        window = max(REENGAGE_WINDOW_MIN_M, REENGAGE_MAX_SPEED_M_S * max(0.0, dt))
        if not math.isfinite(window) or 2.0 * window >= path.length:
            return path.project(x, y)
        s = path.project_near(x, y, s_last, window)
        px, py = path.point(s)
        off = math.hypot(px - x, py - y)
        if off <= window:
            return s
        s_global = path.project(x, y)
        log.warning(
            "re-engage: nearest point within %.0f m of s = %.1f m is %.0f m away; "
            "using the whole-path projection, s = %.1f m",
            window,
            s_last,
            off,
            s_global,
        )
        return s_global

    def _send_setpoint(self, sp: Setpoint, tick: Tick) -> None:
        self._send_from_tick(sp.msg, tick.start)
        self.stats.setpoints += 1
        if sp.neutral:
            self.stats.neutral_setpoints += 1

    def _fail(self, reason: str, tick: Tick) -> None:
        """A fault in this tick: neutral now, FAILSAFE with the reason, held FAULT_HOLD_S."""
        enc = self.encoder
        assert enc is not None
        self._fault = (reason, tick.start + FAULT_HOLD_S)
        self.stats.faults[reason] += 1
        self._transition(State.FAILSAFE, reason, tick.start)
        self._send_setpoint(enc.neutral(self.boot_ms()), tick)

    def _control(self, tick: Tick) -> None:
        vs = self.telemetry.state
        enc, mission, ctl = self.encoder, self.mission, self.controller
        assert vs is not None and enc is not None and mission is not None and ctl is not None
        now = tick.start
        x = self._predicted(vs, now)
        if tick.skipped and ctl.s is not None:
            ctl.s += self._last_s_dot * tick.skipped * self.period
        obs = self.observer_state
        if obs:
            ctl.current = (obs[2], obs[3])
        s_before, z_before = ctl.s, ctl.z
        step = ctl.step(x, self.period)
        law = step.law
        bad = _first_non_finite(law)
        if bad is not None:  # never send it; keep the last good s and z, fail safe at once
            ctl.s, ctl.z = s_before, z_before
            self._fail(f"non-finite {bad} from the law", tick)
            return
        self._last_s_dot = float(law.s_dot)
        path = mission.path
        if step.done and mission.end != "loop":
            if self.shadow is not None:
                self._shadow_step(x, tick, path)
            last = self.legs.finish(complete=True) if self.legs is not None else None
            if last is not None:
                self._leg_ended(last)
            self.mission_done = True
            self._transition(State.DONE, "end of mission", now)
            if mission.end != "hold":
                self._send_setpoint(enc.neutral(self.boot_ms()), tick)
            return
        looping = mission.end == "loop" and not path.closed
        if looping and ctl.s is not None and ctl.s >= path.length:
            ctl.s -= path.length
        u_d = mission.speeds.at(step.s)
        r_d = 0.0
        if not enc.spec.knows_tau:
            r_max = self.cfg.guided_max_yaw_rate
            r_ref = guided_rate_reference(law, path.eval(step.s), self.k_g, x, self.vessel)
            # integral action in GUIDED: on the turn rate and on the speed asked for (control.md)
            r_ref -= self.vessel.ki_r / mission.gains.k3 * float(law.z_r)
            u_d -= self.vessel.ki_u / mission.gains.k1 * float(law.z_u)
            r_d = clamp_rate(r_ref, r_max)
            if not math.isfinite(r_d):  # never a full-rate turn from a NaN (see clamp_rate)
                self._after_send(x, tick, step)
                self._fail("non-finite yaw-rate reference r_d", tick)
                return
        boot = self.boot_ms()
        sp = enc.command(float(law.tau_u), float(law.tau_r), u_d, r_d, boot, u=x.u)
        self._send_setpoint(sp, tick)
        shadow_row = self._after_send(x, tick, step)
        if sp.tau_u is not None and sp.tau_r is not None:
            self.inputs.record(now, sp.tau_u, sp.tau_r)
            if obs and self.observer is not None:  # one Euler step, as batch's zoh mode
                rates = self.observer.rates(self.vessel, x.psi, x.u, x.v, x.r, sp.tau_u, obs)
                dt = self.period * (1 + tick.skipped)
                self.observer_state = tuple(o + d * dt for o, d in zip(obs, rates, strict=True))
        if now - self._last_status_t >= self._status_period - 1e-6:
            self._last_status_t = now
            self._send_all_from_tick(
                [
                    mavlink2.MAVLink_named_value_float_message(boot, name, float(value))
                    for name, value in ((b"xte", law.y_e), (b"ate", law.x_e), (b"hdg_e", law.phi_e))
                ]
            )
        if self.csv is not None:
            t0 = self.t_engaged if self.t_engaged is not None else now
            self.csv.write(
                (
                    now - t0,
                    *x.as_tuple(),
                    step.s,
                    law.x_e,
                    law.y_e,
                    law.phi_e,
                    law.phi_los,
                    law.theta1,
                    law.theta2,
                    law.theta3,
                    law.tau_u,
                    law.tau_r,
                    law.tau_u_cmd,
                    law.tau_r_cmd,
                    law.s_dot,
                    law.beta,
                    u_d,
                    time.time(),
                    now - vs.t,
                    *(self._estimate_columns(obs) if self.observer is not None else ()),
                    *shadow_row,
                )
            )

    def _after_send(self, x: VesselState, tick: Tick, step: ControlStep) -> tuple[float, ...]:
        """What only records a step, once its set-point is out: the --shadow law (its CSV
        values, returned) and the leg quality (a leg's end says so in a STATUSTEXT)."""
        assert self.mission is not None
        row = self._shadow_step(x, tick, self.mission.path) if self.shadow is not None else ()
        if self.legs is not None:
            for ended in self.legs.update(tick.start, step.s, float(step.law.y_e)):
                self._leg_ended(ended)
        return row

    def _shadow_step(self, x: VesselState, tick: Tick, path: Path) -> tuple[float, ...]:
        """One step of the --shadow law on the state the main law saw: SHADOW_COLUMNS' values.

        Nothing of it is sent. A law that fails (non-finite or an arithmetic error) gives NaN
        for this tick and its s is held, as the main law's would be.
        """
        sh = self.shadow
        assert sh is not None
        nan = math.nan
        s_before, z_before = sh.s, sh.z
        if tick.skipped and sh.s is not None:
            sh.s += self._shadow_s_dot * tick.skipped * self.period
        try:
            step = sh.step(x, self.period)
        except (ArithmeticError, ValueError):
            sh.s, sh.z = s_before, z_before
            return (nan,) * len(SHADOW_COLUMNS)
        law = step.law
        if _first_non_finite(law) is not None:
            sh.s, sh.z = s_before, z_before
            return (nan,) * len(SHADOW_COLUMNS)
        self._shadow_s_dot = float(law.s_dot)
        looping = self.mission is not None and self.mission.end == "loop" and not path.closed
        if looping and sh.s is not None and sh.s >= path.length:
            sh.s -= path.length
        r_d = nan
        if self.encoder is not None and not self.encoder.spec.knows_tau:
            r_ref = guided_rate_reference(law, path.eval(step.s), self.k_g, x, self.vessel)
            r_d = clamp_rate(r_ref, self.cfg.guided_max_yaw_rate)
        return (step.s, law.y_e, law.tau_u, law.tau_r, r_d)

    @staticmethod
    def _estimate_columns(obs: tuple[float, ...]) -> tuple[float, float]:
        """The current estimate (V_n, V_e) for the CSV; NaN before the observer started."""
        return (obs[2], obs[3]) if obs else (math.nan, math.nan)

    def _predicted(self, vs: VehicleState, now: float) -> VesselState:
        if not self.cfg.predict:
            return vs.state
        knows_tau = self.encoder is not None and self.encoder.spec.knows_tau
        return predict(vs.state, vs.t, now, self.vessel, self.inputs if knows_tau else None)

    # ------------------------------------------------------------------ the report

    def report(self) -> dict[str, Any]:
        """The exit report (see :mod:`.report`)."""
        return report(self)


async def run_daemon(
    settings: Any,
    mission: Mission,
    vessel: VesselModel,
    hooks: DaemonHooks | None = None,
) -> int:
    """Run the service until a signal; the exit code."""
    try:
        return await Daemon(settings, mission, vessel, hooks=hooks).run()
    except LinkError as exc:
        log.error("%s", exc)
        raise


def _first_non_finite(law: LawOutput) -> str | None:
    """The name of the first non-finite command or rate the tick would use, or None."""
    for name in ("tau_u", "tau_r", "s_dot"):
        if not math.isfinite(getattr(law, name)):
            return name
    return None
