"""The companion service: follow a mission on a real MAVLink link, in one asyncio TaskGroup.

Tasks, all owned by one ``asyncio.TaskGroup`` (an exception in any of them stops the service
with the reason logged; nothing is fire-and-forget):

* **link**: keeps a TCP or serial link open (reopens it when it drops);
* **receive**: takes parsed messages off the link's queue and updates the telemetry, the
  pending requests and the engagement state;
* **tick**: the control loop on a drift-free monotonic schedule (default 50 Hz,
  :class:`usv_companion.clock.Ticker`): state machine, prediction to the control instant
  (:mod:`usv_companion.predict`), the controller, the allocation, the set-point;
* **send**: writes queued messages (heartbeats, commands, STATUSTEXT) to the link; the tick
  writes its own set-point at once when nothing is queued ahead of it (writes never block);
* **heartbeat**: HEARTBEAT at 1 Hz as MAV_TYPE_ONBOARD_CONTROLLER from
  MAV_COMP_ID_ONBOARD_COMPUTER, with the configured sysid;
* **session**: start-up with the vehicle (origin, MAV_GCS_SYSID, stream rates), the rates
  report, and ``--auto-engage``;
* **stop**: waits for SIGINT/SIGTERM.

States (STATUSTEXT on every change, and the ``on_state`` hook for systemd's STATUS=)::

    WAITING_LINK --vehicle heard--> READY --armed, in the output's mode--> ENGAGED
    ENGAGED --telemetry older than --telemetry-timeout--> FAILSAFE --fresh again--> ENGAGED
    ENGAGED/FAILSAFE --mode changed away or disarmed--> READY     (never fight the operator)
    ENGAGED --end of an open path--> DONE                          (neutral or HOLD, per mission)
    any --nothing from the vehicle for --link-timeout--> WAITING_LINK   (stop sending)

In FAILSAFE the daemon sends neutral set-points; in WAITING_LINK it sends none, so the
vehicle's own override timeout (RC_OVERRIDE_TIME) or guided timeout takes over. A mode change
away from the output's mode releases the RC channels at once (RC_CHANNELS_OVERRIDE with 0 on
ch1/ch3, ``GCS_Common.cpp``), so the last override does not linger. Engagement happens whenever
the vehicle is armed and in the output's mode with fresh telemetry and the start-up checks
passed; to hand control back after taking over, the operator switches back to that mode.

guided-rate: the vehicle's own speed and turn-rate loops (Rover's GUIDED,
``set_desired_turn_rate_and_speed``) take u_d and the yaw-rate reference r_d of
:mod:`usv_companion.guidance.guided_rate`, limited to ``guided_max_yaw_rate``.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import enum
import json
import logging
import math
import queue
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable, Coroutine
from dataclasses import dataclass, field
from typing import Any

from .clock import Clock, Histogram, MonotonicClock, Tick, Ticker
from .columns import DAEMON_COLUMNS, LOG_COLUMNS, OBSERVER_COLUMNS
from .controller import Controller, VesselState
from .current_observer import CurrentObserver
from .errors import LinkError, UsvError
from .guidance.guided_rate import clamp_rate, guided_heading_gain, guided_rate_reference
from .mavlink.link import Endpoint, Link, MAVMessage, mavlink2, parse_endpoint
from .mavlink.setpoints import Setpoint, SetpointEncoder, mode_name
from .mavlink.telemetry import Telemetry, VehicleState
from .mission.model import Mission
from .predict import InputHistory, predict
from .vessel import VesselModel

log = logging.getLogger("usv_companion.daemon")

COMPONENT_ID = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
HEARTBEAT_PERIOD_S = 1.0
RX_QUEUE_MAX = 4096  # parsed messages waiting for the receive task
RATE_WINDOW_S = 2.0  # telemetry rates are measured over this window after they are requested
REQUEST_TIMEOUT_S = 0.5  # one COMMAND_LONG / PARAM_REQUEST_READ attempt (s)
REQUEST_RETRIES = 4
AUTO_ENGAGE_PERIOD_S = 1.5  # between --auto-engage attempts (s)
AUTO_ENGAGE_ATTEMPTS = 8
FALLBACK_RATES_HZ = (50.0, 40.0, 25.0, 20.0, 10.0, 5.0, 2.0, 1.0)
STATUSTEXT_MAX = 50  # characters in one STATUSTEXT

# Streams the daemon steers by, by MAVLink message id.
STREAMS: dict[str, int] = {
    "ATTITUDE": mavlink2.MAVLINK_MSG_ID_ATTITUDE,
    "GLOBAL_POSITION_INT": mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "LOCAL_POSITION_NED": mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
}
CSV_COLUMNS: tuple[str, ...] = (*LOG_COLUMNS, *DAEMON_COLUMNS)


class State(enum.Enum):
    WAITING_LINK = "WAITING_LINK"
    READY = "READY"
    ENGAGED = "ENGAGED"
    DONE = "DONE"
    FAILSAFE = "FAILSAFE"


# --------------------------------------------------------------------------- the state machine


@dataclass(frozen=True)
class Conditions:
    """What the engagement decision looks at, at one instant."""

    link_up: bool  # the vehicle was heard within the link timeout
    fresh: bool  # the last good state is younger than the telemetry timeout
    blocker: str | None  # why engaging is not allowed now (start-up not done, GCS sysid, ...)
    armed: bool
    mode_ok: bool  # the vehicle is in the output's mode
    mode: str  # the vehicle's mode, for messages
    done: bool  # the mission has ended


def next_state(current: State, c: Conditions) -> tuple[State, str]:
    """The engagement state machine (see the module docstring). Returns (state, reason)."""
    if not c.link_up:
        return State.WAITING_LINK, "no message from the vehicle"
    if current is State.WAITING_LINK:
        return (State.DONE if c.done else State.READY), "vehicle heard"
    if current is State.DONE:
        return State.DONE, ""
    if current in (State.ENGAGED, State.FAILSAFE):
        if not c.armed:
            return State.READY, "vehicle disarmed"
        if not c.mode_ok:
            return State.READY, f"operator took over (mode {c.mode})"
        if c.done:
            return State.DONE, "end of mission"
        if current is State.ENGAGED and not c.fresh:
            return State.FAILSAFE, "telemetry timeout"
        if current is State.FAILSAFE and c.fresh:
            return State.ENGAGED, "telemetry back"
        return current, ""
    # READY
    if c.blocker is None and c.fresh and c.armed and c.mode_ok and not c.done:
        return State.ENGAGED, f"armed in {c.mode}"
    return State.READY, ""


# --------------------------------------------------------------------------- hooks and report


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


@dataclass
class RunStats:
    """What the daemon measured, for the exit report."""

    telemetry_age: Histogram = field(default_factory=Histogram)  # s, at each tick
    send_latency: Histogram = field(default_factory=Histogram)  # tick start -> written (s)
    setpoints: int = 0
    neutral_setpoints: int = 0
    transitions: Counter[str] = field(default_factory=Counter)
    rx_dropped: int = 0


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{1e3 * v:.3f} ms"


# --------------------------------------------------------------------------- requests


class Requests:
    """COMMAND_LONG with COMMAND_ACK, and PARAM_REQUEST_READ with PARAM_VALUE, with retries."""

    def __init__(self, send: Callable[[MAVMessage], None]) -> None:
        self._send = send
        self._acks: dict[int, list[asyncio.Future[int]]] = {}
        self._params: dict[str, list[asyncio.Future[float]]] = {}

    def on_message(self, msg: MAVMessage) -> None:
        mtype = msg.get_type()
        if mtype == "COMMAND_ACK":
            if msg.result == mavlink2.MAV_RESULT_IN_PROGRESS:
                return
            for fut in self._acks.pop(int(msg.command), []):
                if not fut.done():
                    fut.set_result(int(msg.result))
        elif mtype == "PARAM_VALUE":
            name = str(msg.param_id).rstrip("\x00")
            for pfut in self._params.pop(name, []):
                if not pfut.done():
                    pfut.set_result(float(msg.param_value))

    async def command(
        self,
        target: tuple[int, int],
        command: int,
        params: tuple[float, ...] = (),
        timeout: float = REQUEST_TIMEOUT_S,
        retries: int = REQUEST_RETRIES,
    ) -> int | None:
        """Send a COMMAND_LONG until it is acknowledged; the MAV_RESULT, or None on timeout."""
        p = (tuple(float(x) for x in params) + (0.0,) * 7)[:7]
        loop = asyncio.get_running_loop()
        for attempt in range(retries):
            fut: asyncio.Future[int] = loop.create_future()
            self._acks.setdefault(command, []).append(fut)
            self._send(
                mavlink2.MAVLink_command_long_message(target[0], target[1], command, attempt, *p)
            )
            try:
                return await asyncio.wait_for(fut, timeout)
            except TimeoutError:
                continue
        return None

    async def param(
        self,
        target: tuple[int, int],
        name: str,
        timeout: float = REQUEST_TIMEOUT_S,
        retries: int = REQUEST_RETRIES,
    ) -> float | None:
        """Read one parameter; None when the vehicle never answers (it does not have it)."""
        loop = asyncio.get_running_loop()
        for _ in range(retries):
            fut: asyncio.Future[float] = loop.create_future()
            self._params.setdefault(name, []).append(fut)
            self._send(
                mavlink2.MAVLink_param_request_read_message(
                    target[0], target[1], name.encode("ascii"), -1
                )
            )
            try:
                return await asyncio.wait_for(fut, timeout)
            except TimeoutError:
                continue
        return None


# --------------------------------------------------------------------------- CSV run log


class CsvLog:
    """The run log, written by a thread so file I/O never blocks the event loop."""

    def __init__(self, path: str, extra: tuple[str, ...] = ()) -> None:
        """``extra``: columns after telemetry_age (the observer's estimate)."""
        self.path = path
        self._n_extra = len(extra)
        try:
            self._file = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise UsvError(f"cannot write the run log {path}: {exc.strerror}") from None
        self._writer = csv.writer(self._file)
        self._writer.writerow((*CSV_COLUMNS, *extra))
        self._queue: queue.SimpleQueue[tuple[float, ...] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="csv-log", daemon=True)
        self._thread.start()
        self.rows = 0

    def write(self, row: tuple[float, ...]) -> None:
        self._queue.put(row)
        self.rows += 1

    def _run(self) -> None:
        while True:
            row = self._queue.get()
            if row is None:
                break
            # wall time needs microseconds of a 1.8e9 s epoch: fixed point, not 9 digits
            main = row[: len(row) - self._n_extra]
            *values, wall, age = main
            self._writer.writerow(
                [
                    *(f"{v:.9g}" for v in values),
                    f"{wall:.6f}",
                    f"{age:.6f}",
                    *(f"{v:.9g}" for v in row[len(main) :]),
                ]
            )
        self._file.flush()
        self._file.close()

    def close(self, timeout: float = 0.5) -> None:
        self._queue.put(None)
        self._thread.join(timeout)


class _Stop(Exception):
    """Raised inside the TaskGroup to end the service on a signal."""


# --------------------------------------------------------------------------- the daemon


class Daemon:
    """One run of the companion service (see the module docstring).

    Parameters
    ----------
    settings : a :class:`usv_companion.config.RunSettings`.
    mission : the mission to follow (``--mission vehicle`` is resolved before).
    vessel : the hull model (prediction, allocation, control law).
    clock : the time source of the control loop.
    hooks : see :class:`DaemonHooks`.
    """

    def __init__(
        self,
        settings: Any,
        mission: Mission,
        vessel: VesselModel,
        clock: Clock | None = None,
        hooks: DaemonHooks | None = None,
    ) -> None:
        self.cfg = settings
        self.mission = mission
        self.vessel = vessel
        self.clock = clock or MonotonicClock()
        self.hooks = hooks or DaemonHooks()
        self.endpoint: Endpoint = parse_endpoint(settings.connect)
        self.period = 1.0 / settings.rate
        self.state = State.WAITING_LINK
        self.stats = RunStats()
        self.telemetry = Telemetry(origin=mission.origin, target_system=settings.target_sysid)
        self.inputs = InputHistory()
        self.ticker = Ticker(self.clock, self.period, on_tick=self._on_tick)
        self.link: Link | None = None
        self.encoder: SetpointEncoder | None = None
        self.requests = Requests(self._queue_message)
        self.controller = Controller(
            vessel, mission.path, mission.guidance, mission.gains, mission.speeds.at, mission.s0
        )
        # --current-observer: stepped once per control tick from the state the law sees and
        # the thrust actually sent, as the batch simulator steps it (usv_companion.batch)
        self.observer = CurrentObserver() if settings.current_observer else None
        self.observer_state: tuple[float, ...] = ()
        self.k_g = settings.guided_heading_gain or guided_heading_gain(
            mission.gains.k2, mission.gains.k3
        )
        self.blocker: str | None = "start-up checks not done"
        self.mission_done = False
        self.engaged_once = False
        self.taken_over = False
        self.t_start = self.clock.now()
        self.t_engaged: float | None = None
        self.last_vehicle_t: float | None = None
        self.stop_reason = "stopped"
        self.exit_code = 0
        self.rates_asked: dict[str, str] = {}
        self.rates_received: dict[str, float] = {}
        self.csv: CsvLog | None = None
        self._rx: asyncio.Queue[tuple[MAVMessage, float]] | None = None
        self._tx: asyncio.Queue[tuple[MAVMessage, float | None]] | None = None
        self._stop_event: asyncio.Event | None = None
        self._vehicle_event: asyncio.Event | None = None
        self._home_event: asyncio.Event | None = None
        self._lost_event: asyncio.Event | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._last_s_dot = 0.0
        self._last_status_t = -math.inf
        self._status_period = 1.0 / settings.status_rate
        self._ready_announced = False
        self._release_pending = False

    # ------------------------------------------------------------------ small helpers

    def boot_ms(self) -> int:
        """Our time since start in ms (the time_boot_ms of what we send)."""
        return int(1e3 * (self.clock.now() - self.t_start)) & 0xFFFFFFFF

    @property
    def target(self) -> tuple[int, int]:
        t = self.telemetry
        return (t.target_system or 1, t.target_component or 1)

    def _queue_message(self, msg: MAVMessage, tick_start: float | None = None) -> None:
        if self._tx is not None:
            self._tx.put_nowait((msg, tick_start))

    def _send_from_tick(self, msg: MAVMessage, tick_start: float, measure: bool = True) -> None:
        """Write a message the tick produced: at once when nothing is queued ahead of it.

        The link's writes never block (UDP sendto, or a bounded buffer on streams), so the tick
        writes its own set-point instead of waking the send task for it: one event-loop pass
        less per tick, in CPU and in latency. Anything already queued goes first, in order.
        """
        tx, link = self._tx, self.link
        if tx is None or link is None or not tx.empty():
            self._queue_message(msg, tick_start if measure else None)
            return
        if link.send(msg) and measure and link.last_send_time is not None:
            self.stats.send_latency.add(link.last_send_time - tick_start)

    def statustext(self, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT to the vehicle (ArduPilot forwards it to the ground station)."""
        data = text.encode("ascii", "replace")[:STATUSTEXT_MAX]
        self._queue_message(mavlink2.MAVLink_statustext_message(severity, data, 0, 0))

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
        self._tx = asyncio.Queue()
        self._stop_event = asyncio.Event()
        self._vehicle_event = asyncio.Event()
        self._home_event = asyncio.Event()
        self._lost_event = asyncio.Event()
        self.t_start = self.clock.now()
        self.link = Link(self.endpoint, self.cfg.sysid, COMPONENT_ID, self._on_message, self.clock)
        if self.hooks.configure_link is not None:
            self.hooks.configure_link(self.link)
        await self.link.open()
        if self.cfg.log:
            self.csv = CsvLog(self.cfg.log, OBSERVER_COLUMNS if self.observer else ())
        log.info(
            "usv-companion run: mission %s, vessel %s, output %s at %g Hz, sysid %d, "
            "telemetry timeout %g s",
            self.mission.name,
            self.vessel.name,
            self.cfg.output,
            self.cfg.rate,
            self.cfg.sysid,
            self.cfg.telemetry_timeout,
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
                tg.create_task(self._session_task(), name="session")
                tg.create_task(self.ticker.run(self._tick), name="tick")
        except* _Stop:
            pass
        except* Exception as group:
            for exc in group.exceptions:
                log.error("service failed: %s: %s", type(exc).__name__, exc, exc_info=exc)
            first = group.exceptions[0]
            self.stop_reason = f"failure: {type(first).__name__}: {first}"
            self.exit_code = 1
        finally:
            self._tg = None
            for sig in installed:
                loop.remove_signal_handler(sig)
            self._shutdown()
        return self.exit_code

    def _shutdown(self) -> None:
        """Neutral set-point if we were steering, close the link, flush the log, report."""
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
        if link is not None:
            link.close()
        if self.csv is not None:
            self.csv.close()
        report = self.report()
        for line in format_report(report):
            log.info("%s", line)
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
        assert self._rx is not None
        try:
            self._rx.put_nowait((msg, t))
        except asyncio.QueueFull:
            self.stats.rx_dropped += 1

    async def _receive_task(self) -> None:
        rx = self._rx
        assert rx is not None
        while True:
            msg, t = await rx.get()
            self._dispatch(msg, t)
            while not rx.empty():
                msg, t = rx.get_nowait()
                self._dispatch(msg, t)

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
        mtype = msg.get_type()
        if mtype in ("COMMAND_ACK", "PARAM_VALUE"):
            self.requests.on_message(msg)
            return
        if mtype == "STATUSTEXT":
            log.info("vehicle says: %s", msg.text)
            return
        kind = tel.update(msg, t)
        if kind == "status" and self._vehicle_event is not None:
            self._vehicle_event.set()
        elif kind == "home" and self._home_event is not None:
            self._home_event.set()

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
            msg, tick_start = await tx.get()
            ok = link.send(msg)
            if ok and tick_start is not None and link.last_send_time is not None:
                self.stats.send_latency.add(link.last_send_time - tick_start)

    async def _heartbeat_task(self) -> None:
        while True:
            status = (
                mavlink2.MAV_STATE_ACTIVE
                if self.state is State.ENGAGED
                else mavlink2.MAV_STATE_STANDBY
            )
            self._queue_message(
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
            await asyncio.sleep(HEARTBEAT_PERIOD_S)

    # ------------------------------------------------------------------ start-up session

    async def _session_task(self) -> None:
        assert self._vehicle_event is not None
        first = True
        while True:
            await self._vehicle_event.wait()
            if not first:
                log.info("vehicle back: requesting its streams again")
            await self._setup(first)
            first = False
            self._vehicle_event.clear()
            if self.cfg.auto_engage:
                await self._auto_engage()
            # wait for the link to drop, then set up again when the vehicle is back
            assert self._lost_event is not None
            await self._lost_event.wait()
            self._lost_event.clear()
            self._vehicle_event.clear()

    async def _setup(self, first: bool) -> None:
        assert self._home_event is not None
        if first:
            if self.telemetry.frame is None:
                await self._wait_home()
            else:
                log.info(
                    "local origin: mission origin %.7f, %.7f",
                    self.telemetry.frame.lat0_deg,
                    self.telemetry.frame.lon0_deg,
                )
            self.blocker = await self._check_gcs_sysid()
            if self.blocker is not None:
                log.error("refusing to engage: %s", self.blocker)
                self.statustext("USV refuses: GCS sysid mismatch", mavlink2.MAV_SEVERITY_ERROR)
        await self._request_rates()
        if first and self.hooks.on_ready is not None and not self._ready_announced:
            self._ready_announced = True
            self.hooks.on_ready()
        self.spawn(self._measure_rates(), "rates")

    async def _wait_home(self) -> None:
        assert self._home_event is not None
        log.info("local origin: waiting for the vehicle's HOME_POSITION")
        while self.telemetry.frame is None:
            await self.requests.command(
                self.target,
                mavlink2.MAV_CMD_REQUEST_MESSAGE,
                (mavlink2.MAVLINK_MSG_ID_HOME_POSITION,),
            )
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._home_event.wait(), 2.0)
        frame = self.telemetry.frame
        log.info("local origin: vehicle home %.7f, %.7f", frame.lat0_deg, frame.lon0_deg)

    async def _check_gcs_sysid(self) -> str | None:
        """Why engaging is refused because of MAV_GCS_SYSID (None: it matches or is not needed).

        Current ArduPilot has MAV_GCS_SYSID and MAV_GCS_SYSID_HI (libraries/GCS_MAVLink/GCS.cpp:
        a sysid in [MAV_GCS_SYSID, MAV_GCS_SYSID_HI] counts as a GCS when HI >= MAV_GCS_SYSID);
        releases before it have SYSID_MYGCS (one value). Both are tried.
        """
        assert self.encoder is not None
        if not self.encoder.spec.needs_gcs_sysid:
            return None
        if not self.cfg.check_gcs_sysid:
            log.warning("MAV_GCS_SYSID check disabled by configuration")
            return None
        name = "MAV_GCS_SYSID"
        value = await self.requests.param(self.target, name)
        high: float | None = None
        if value is None:
            name = "SYSID_MYGCS"
            value = await self.requests.param(self.target, name)
        else:
            high = await self.requests.param(self.target, "MAV_GCS_SYSID_HI")
        ours = self.cfg.sysid
        if value is None:
            return (
                "cannot read MAV_GCS_SYSID (or SYSID_MYGCS) from the vehicle, so it may ignore "
                f"{self.cfg.output} set-points from sysid {ours}; check the link, or set "
                "check_gcs_sysid: false if you know they match"
            )
        low = int(value)
        accepted = ours == low or (high is not None and high >= low and low <= ours <= high)
        if accepted:
            log.info("%s is %d: set-points from sysid %d are accepted", name, low, ours)
            return None
        span = f"{low}" if high is None or high < low else f"{low}..{int(high)}"
        return (
            f"the vehicle's {name} is {span} but this daemon's sysid is {ours}; ArduPilot "
            f"ignores RC_CHANNELS_OVERRIDE and MANUAL_CONTROL from other systems. Set "
            f"{name}={ours} on the vehicle, or run with --sysid {low}"
        )

    async def _request_rates(self) -> None:
        want = self.cfg.telemetry_rate or self.cfg.rate
        for name, msg_id in STREAMS.items():
            candidates = [want] + [r for r in FALLBACK_RATES_HZ if r < want]
            outcome = "no answer"
            for rate in candidates:
                result = await self.requests.command(
                    self.target,
                    mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                    (msg_id, 1e6 / rate),
                )
                if result == mavlink2.MAV_RESULT_ACCEPTED:
                    outcome = f"{rate:g} Hz" + ("" if rate == want else f" (asked {want:g})")
                    break
                if result in (
                    mavlink2.MAV_RESULT_DENIED,
                    mavlink2.MAV_RESULT_TEMPORARILY_REJECTED,
                ):
                    outcome = f"denied {rate:g} Hz"
                    continue
                outcome = "no answer" if result is None else f"result {result}"
                break
            self.rates_asked[name] = outcome
            log.info("stream %s: granted %s", name, outcome)

    async def _measure_rates(self) -> None:
        before = Counter(self.telemetry.received)
        t0 = self.clock.now()
        await asyncio.sleep(RATE_WINDOW_S)
        span = self.clock.now() - t0
        after = self.telemetry.received
        self.rates_received = {k: (after[k] - before[k]) / span for k in STREAMS}
        log.info(
            "telemetry rates received: %s",
            ", ".join(f"{k} {v:.1f} Hz" for k, v in self.rates_received.items()),
        )

    async def _auto_engage(self) -> None:
        """Ask for the output's mode and for arming until engaged (never after a takeover)."""
        assert self.encoder is not None
        spec = self.encoder.spec
        attempts = 0
        while attempts < AUTO_ENGAGE_ATTEMPTS:
            if self.engaged_once or self.taken_over or self.blocker is not None:
                return
            status = self.telemetry.status
            fresh = self.conditions(self.clock.now()).fresh
            if self.state is not State.READY or status is None or not fresh:
                await asyncio.sleep(0.1)  # not ready to ask yet: wait for the next heartbeat
                continue
            attempts += 1
            if status.custom_mode != spec.mode:
                log.info("auto-engage: asking for mode %s", spec.mode_name)
                result = await self.requests.command(
                    self.target,
                    mavlink2.MAV_CMD_DO_SET_MODE,
                    (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, spec.mode),
                )
                if result != mavlink2.MAV_RESULT_ACCEPTED:
                    log.warning("auto-engage: mode %s refused (%s)", spec.mode_name, result)
            if not status.armed:
                log.info("auto-engage: asking to arm")
                result = await self.requests.command(
                    self.target, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)
                )
                if result != mavlink2.MAV_RESULT_ACCEPTED:
                    log.warning("auto-engage: arming refused (%s)", result)
            await asyncio.sleep(AUTO_ENGAGE_PERIOD_S)
        if not self.engaged_once:
            log.error("auto-engage: gave up after %d attempts", AUTO_ENGAGE_ATTEMPTS)

    def spawn(self, coro: Coroutine[Any, Any, Any], name: str) -> None:
        """Run a coroutine as a task of the service's TaskGroup (its failure stops the service)."""
        if self._tg is None:
            coro.close()
            return
        self._tg.create_task(coro, name=name)

    async def _request_hold(self) -> None:
        result = await self.requests.command(
            self.target,
            mavlink2.MAV_CMD_DO_SET_MODE,
            (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mavlink2.ROVER_MODE_HOLD),
        )
        log.info("end of mission: HOLD %s", "accepted" if result == 0 else f"result {result}")

    # ------------------------------------------------------------------ the control tick

    def _on_tick(self, tick: Tick, on_time: bool) -> None:
        if self.hooks.on_tick is not None:
            self.hooks.on_tick(tick, on_time)

    def conditions(self, now: float) -> Conditions:
        tel = self.telemetry
        link_up = self.last_vehicle_t is not None and (
            now - self.last_vehicle_t <= self.cfg.link_timeout
        )
        age = tel.age(now)
        fresh = age is not None and age <= self.cfg.telemetry_timeout
        st = tel.status
        spec = self.encoder.spec if self.encoder is not None else None
        return Conditions(
            link_up=link_up,
            fresh=fresh,
            blocker=self.blocker,
            armed=bool(st and st.armed),
            mode_ok=bool(st and spec and st.custom_mode == spec.mode),
            mode=mode_name(st.custom_mode) if st else "unknown",
            done=self.mission_done,
        )

    def _tick(self, tick: Tick) -> None:
        now = tick.start
        age = self.telemetry.age(now)
        if age is not None and self.state is not State.WAITING_LINK:
            self.stats.telemetry_age.add(age)
        new, reason = next_state(self.state, self.conditions(now))
        if new is not self.state:
            self._transition(new, reason, now)
        enc = self.encoder
        if enc is None:
            return
        if self._release_pending:
            self._release_pending = False
            rel = enc.release()
            if rel is not None:
                self._queue_message(rel, None)
        if self.state is State.ENGAGED:
            self._control(tick)
        elif self.state is State.FAILSAFE or (
            self.state is State.DONE and self.mission.end != "hold" and self._steerable()
        ):
            self._send_setpoint(enc.neutral(self.boot_ms()), tick)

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
        if new is State.WAITING_LINK and self._lost_event is not None:
            self._lost_event.set()
        if new is State.DONE and self.mission.end == "hold":
            self.spawn(self._request_hold(), "hold")

    def _engage(self, now: float) -> None:
        """Start (or restart after a takeover) following the path."""
        self.inputs.clear()
        st = self.telemetry.state
        if self.engaged_once and st is not None:
            # re-engaging after a takeover: pick the path up where the boat is now
            self.controller.s = self.mission.path.project(st.state.x, st.state.y)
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
        log.info("following %s from s = %s m", self.mission.name, self.controller.s)

    def _send_setpoint(self, sp: Setpoint, tick: Tick) -> None:
        self._send_from_tick(sp.msg, tick.start)
        self.stats.setpoints += 1
        if sp.neutral:
            self.stats.neutral_setpoints += 1

    def _control(self, tick: Tick) -> None:
        vs = self.telemetry.state
        enc = self.encoder
        assert vs is not None and enc is not None
        now = tick.start
        x = self._predicted(vs, now)
        ctl = self.controller
        if tick.skipped and ctl.s is not None:
            ctl.s += self._last_s_dot * tick.skipped * self.period
        obs = self.observer_state
        if obs:
            ctl.current = (obs[2], obs[3])
        step = ctl.step(x, self.period)
        law = step.law
        self._last_s_dot = float(law.s_dot)
        path = self.mission.path
        if step.done and self.mission.end != "loop":
            self.mission_done = True
            self._transition(State.DONE, "end of mission", now)
            if self.mission.end != "hold":
                self._send_setpoint(enc.neutral(self.boot_ms()), tick)
            return
        looping = self.mission.end == "loop" and not path.closed
        if looping and ctl.s is not None and ctl.s >= path.length:
            ctl.s -= path.length
        u_d = self.mission.speeds.at(step.s)
        r_d = 0.0
        if not enc.spec.knows_tau:
            r_max = self.cfg.guided_max_yaw_rate
            r_ref = guided_rate_reference(law, path.eval(step.s), self.k_g, x, self.vessel)
            r_d = clamp_rate(r_ref, r_max)
            if math.isnan(r_d):  # never a full-rate turn from a NaN (see clamp_rate)
                r_d = 0.0
        boot = self.boot_ms()
        sp = enc.command(float(law.tau_u), float(law.tau_r), u_d, r_d, boot)
        self._send_setpoint(sp, tick)
        if sp.tau_u is not None and sp.tau_r is not None:
            self.inputs.record(now, sp.tau_u, sp.tau_r)
            if obs and self.observer is not None:  # one Euler step, as batch's zoh mode
                rates = self.observer.rates(self.vessel, x.psi, x.u, x.v, x.r, sp.tau_u, obs)
                dt = self.period * (1 + tick.skipped)
                self.observer_state = tuple(o + d * dt for o, d in zip(obs, rates, strict=True))
        if now - self._last_status_t >= self._status_period - 1e-6:
            self._last_status_t = now
            for name, value in (("xte", law.y_e), ("ate", law.x_e), ("hdg_e", law.phi_e)):
                nvf = mavlink2.MAVLink_named_value_float_message(
                    boot, name.encode("ascii"), float(value)
                )
                self._send_from_tick(nvf, now, measure=False)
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
                )
            )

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
        st = self.ticker.stats
        rejected = Counter(self.telemetry.rejected)
        if self.link is not None:
            for key in ("truncated frame", "parser error"):
                if self.link.stats[key]:
                    rejected[key] += self.link.stats[key]
        if self.stats.rx_dropped:
            rejected["receive queue full"] += self.stats.rx_dropped
        return {
            "stop_reason": self.stop_reason,
            "exit_code": self.exit_code,
            "final_state": self.state.value,
            "ticks": st.ticks,
            "loop_rate_hz": st.rate_hz,
            "target_rate_hz": self.cfg.rate,
            "skipped_ticks": st.skipped,
            "late_ticks": st.late,
            "tick_jitter_s": st.jitter.summary(),
            "tick_work_s": st.work.summary(),
            "send_latency_s": self.stats.send_latency.summary(),
            "telemetry_age_s": self.stats.telemetry_age.summary(),
            "setpoints": self.stats.setpoints,
            "neutral_setpoints": self.stats.neutral_setpoints,
            "transitions": dict(self.stats.transitions),
            "streams_granted": dict(self.rates_asked),
            "telemetry_rates_hz": dict(self.rates_received),
            "rejected": dict(rejected),
            "rejected_total": sum(rejected.values()),
            "received": dict(self.telemetry.received),
            "link": dict(self.link.stats) if self.link is not None else {},
            "csv_rows": self.csv.rows if self.csv is not None else 0,
            "current_estimate_m_s": (
                [float(v) for v in self.observer_state[2:]] if self.observer_state else None
            ),
        }


def format_report(r: dict[str, Any]) -> list[str]:
    """The exit report as lines of text."""
    rate = r["loop_rate_hz"]
    jit, age, lat = r["tick_jitter_s"], r["telemetry_age_s"], r["send_latency_s"]
    rej = r["rejected"]
    lines = [
        f"exit: {r['stop_reason']} (state {r['final_state']})",
        f"loop rate: {rate:.2f} Hz (target {r['target_rate_hz']:g} Hz), {r['ticks']} ticks, "
        f"{r['skipped_ticks']} skipped, {r['late_ticks']} late"
        if rate is not None
        else f"loop rate: - ({r['ticks']} ticks)",
        f"tick jitter: p50 {_ms(jit['p50'])}, p99 {_ms(jit['p99'])}, max {_ms(jit['max'])}",
        f"tick to set-point sent: p50 {_ms(lat['p50'])}, p99 {_ms(lat['p99'])}",
        f"telemetry age: p50 {_ms(age['p50'])}, p99 {_ms(age['p99'])}",
        "telemetry rates: "
        + (", ".join(f"{k} {v:.1f} Hz" for k, v in r["telemetry_rates_hz"].items()) or "-"),
        f"rejected messages: {r['rejected_total']}"
        + (
            " ("
            + ", ".join(f"{k} {v}" for k, v in sorted(rej.items(), key=lambda kv: -kv[1]))
            + ")"
            if rej
            else ""
        ),
        f"set-points sent: {r['setpoints']} ({r['neutral_setpoints']} neutral)",
    ]
    est = r.get("current_estimate_m_s")
    if est is not None:
        speed = math.hypot(est[0], est[1])
        towards = math.degrees(math.atan2(est[1], est[0])) % 360.0
        lines.append(
            f"current estimate: {speed:.3f} m/s towards {towards:.0f} deg "
            f"(N {est[0]:+.3f}, E {est[1]:+.3f} m/s)"
        )
    return lines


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
