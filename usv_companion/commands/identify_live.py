"""``usv-companion identify --live --connect URL``: fly the identification programme in MANUAL by
RC override, log it as a run log CSV, then hand the log to the offline fit.

The programme is :func:`usv_companion.manoeuvres.default_programme` (speed steps, 10/10 and
20/20 zig-zags, turning circles), shortened by ``--scale``. Each control tick (``--rate``, 10 Hz
by default) sends RC_CHANNELS_OVERRIDE ch1 (steering) and ch3 (throttle), the normalised
commands as PWM by (A2) (:func:`usv_companion.allocation.normalised_to_pwm`).

Safety (docs/identify.md, "Live"): the flight aborts at once, within one tick, when

* the vehicle leaves MANUAL (the operator took over) or is disarmed;
* an input the state is made of is older than ``--telemetry-timeout``
  (:meth:`Telemetry.stale_input`), or the link is lost;
* nothing at all has been received for ``--telemetry-timeout`` ("link lost": a radio out of
  range, a closed TCP connection), as distinct from one stream going stale;
* the boat is further than ``--radius`` from where the programme started, or faster than
  ``--max-speed`` over ground (abort rather than cut the throttle: a programme with a gap in
  it would fit worse than a shorter one, and the operator should know).

To stay inside the radius, straight runs and zig-zags beyond ``--home-radius`` (60 % of the
radius by default) that head away are interrupted by a homing turn
(:class:`usv_companion.manoeuvres.Programme`); ``--throttle`` scales every throttle of the
programme, for a boat whose full throttle is faster than ``--max-speed``.

On every end, normal or not, it sends neutral (1500 us on ch1/ch3), then releases the two
channels (0 = back to the RC radio, ``GCS_Common.cpp`` ``handle_rc_channels_override``) and a
STATUSTEXT. An abort raises :class:`IdentifyError` (exit code 2) naming the reason, after the
partial log is written. ArduPilot takes overrides only from MAV_GCS_SYSID (255 by default),
so ``--sysid`` must match it.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .. import allocation
from ..clock import Clock, MonotonicClock
from ..daemon.session import STREAMS
from ..errors import IdentifyError
from ..manoeuvres import HOMING_STEERING, Programme, default_programme
from ..mavlink.link import Link, MAVMessage, mavlink2, parse_endpoint
from ..mavlink.setpoints import mode_name, rc_override, rc_release
from ..mavlink.telemetry import Telemetry
from ..mission.protocol import GCS_COMPONENT

LIVE_COLUMNS: tuple[str, ...] = ("t", "x", "y", "psi", "u", "v", "r", "throttle", "steering")
MANUAL = mavlink2.ROVER_MODE_MANUAL
HEARTBEAT_PERIOD_S = 1.0
ENGAGE_TIMEOUT_S = 5.0  # --arm: how long MANUAL and armed may take to show in the heartbeat
END_REPEATS = 3  # neutral and release are each sent this many times (UDP may drop one)
STREAM_REQUEST_PERIOD_S = 1.0  # the stream requests are repeated this often until fresh (s)


@dataclass(frozen=True)
class LiveOptions:
    """How to fly the programme (see the module docstring)."""

    url: str
    radius_m: float = 100.0
    max_speed_m_s: float = 3.0
    scale: float = 1.0
    rate_hz: float = 10.0
    sysid: int = 255
    arm: bool = False
    telemetry_timeout_s: float = 1.0
    heartbeat_timeout_s: float = 10.0
    tlog: str | None = None
    telemetry_rate_hz: float = 10.0  # ATTITUDE, GLOBAL_POSITION_INT, LOCAL_POSITION_NED asked at
    throttle: float = 1.0  # fraction every throttle of the programme is multiplied by
    steering: float = 1.0  # fraction every steering amplitude (and the homing turn's) is
    home_radius_m: float | None = None  # homing turns beyond this (None: 60 % of radius_m)

    @property
    def homing_radius_m(self) -> float:
        return self.home_radius_m if self.home_radius_m is not None else 0.6 * self.radius_m


@dataclass
class LiveResult:
    """What was flown: the log rows, and why it stopped (None: the programme completed)."""

    rows: list[tuple[float, ...]] = field(default_factory=list)
    abort: str | None = None
    max_range_m: float = 0.0
    max_speed_m_s: float = 0.0
    duration_s: float = 0.0
    homing_turns: int = 0


def write_log(path: str, rows: list[tuple[float, ...]]) -> None:
    """The run log CSV the offline ``identify LOG`` reads (columns :data:`LIVE_COLUMNS`)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(LIVE_COLUMNS)
        for row in rows:
            w.writerow(f"{v:.6g}" for v in row)


def _command_long(ts: int, tc: int, command: int, *params: float) -> MAVMessage:
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    return mavlink2.MAVLink_command_long_message(ts, tc, command, 0, *p)


STATUSTEXT_CHUNK = 50  # bytes of text in one STATUSTEXT
STATUSTEXT_ID = 0x1D  # the id of our multi-part STATUSTEXT (any non-zero value)


def statustexts(text: str, severity: int) -> list[MAVMessage]:
    """``text`` as STATUSTEXT, split into 50-byte chunks of one id (MAVLink 2's ``id`` and
    ``chunk_seq``: a ground station joins them) when it is longer than one message holds."""
    data = text.encode()
    if len(data) <= STATUSTEXT_CHUNK:
        return [mavlink2.MAVLink_statustext_message(severity, data)]
    chunks = [data[i : i + STATUSTEXT_CHUNK] for i in range(0, len(data), STATUSTEXT_CHUNK)]
    return [
        mavlink2.MAVLink_statustext_message(severity, c, STATUSTEXT_ID, k)
        for k, c in enumerate(chunks)
    ]


LinkFactory = Callable[..., Any]  # (endpoint, sysid, compid, on_message, clock) -> a Link


class LiveFlight:
    """One live identification flight on an open :class:`Link`.

    ``link_factory`` builds the link (:class:`Link` by default; the tests give an in-memory
    one on fake time, as :class:`usv_companion.daemon.Daemon` takes).
    """

    def __init__(
        self,
        opts: LiveOptions,
        clock: Clock,
        say: Callable[[str], None],
        link_factory: LinkFactory | None = None,
    ) -> None:
        self.opts = opts
        self.clock = clock
        self.say = say
        self.telemetry = Telemetry(timeout=opts.telemetry_timeout_s)
        self.link = (link_factory or Link)(
            parse_endpoint(opts.url), opts.sysid, GCS_COMPONENT, self._on_message, clock
        )
        self.heard = asyncio.Event()
        self.last_rx: float | None = None  # when anything was last received (clock time)

    def _on_message(self, msg: MAVMessage, t: float) -> None:
        self.last_rx = self.clock.now()
        tel = self.telemetry
        if not tel.accept(msg):
            return
        if msg.get_type() == "GLOBAL_POSITION_INT" and tel.frame is None and msg.lat | msg.lon:
            tel.set_origin(msg.lat * 1e-7, msg.lon * 1e-7, "start")  # local (0, 0): first fix
        if tel.update(msg, t) == "status":
            self.link.target_system = tel.target_system
            self.heard.set()

    def _send(self, msg: MAVMessage) -> None:
        self.link.send(msg)

    def _target(self) -> tuple[int, int]:
        ts, tc = self.telemetry.target_system, self.telemetry.target_component
        assert ts is not None and tc is not None
        return ts, tc

    async def _heartbeats(self) -> None:
        hb = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
        )
        t = self.clock.now()
        while True:
            self._send(hb)
            t += HEARTBEAT_PERIOD_S
            await self.clock.sleep_until(t)

    async def _wait_for(self, cond: Callable[[], bool], timeout_s: float, step: float) -> bool:
        deadline = self.clock.now() + timeout_s
        while not cond():
            if self.clock.now() >= deadline:
                return False
            await self.clock.sleep_until(min(deadline, self.clock.now() + step))
        return True

    def _request_streams(self) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for the streams the log is made of (fire and forget:
        a vehicle that streams them already, at its own rate, is fine too)."""
        ts, tc = self._target()
        for msg_id in STREAMS.values():
            self._send(
                _command_long(
                    ts,
                    tc,
                    mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                    msg_id,
                    1e6 / self.opts.telemetry_rate_hz,
                )
            )

    def _engaged(self) -> bool:
        st = self.telemetry.status
        return st is not None and st.custom_mode == MANUAL and st.armed

    async def _engage(self) -> None:
        """MANUAL and armed: asked for with ``--arm``, otherwise required of the operator."""
        if self.opts.arm and not self._engaged():
            ts, tc = self._target()
            self._send(
                _command_long(
                    ts,
                    tc,
                    mavlink2.MAV_CMD_DO_SET_MODE,
                    mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    MANUAL,
                )
            )
            self._send(_command_long(ts, tc, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
            if not await self._wait_for(self._engaged, ENGAGE_TIMEOUT_S, 0.1):
                raise IdentifyError(
                    f"the vehicle did not enter MANUAL and arm within {ENGAGE_TIMEOUT_S:g} s"
                )
        st = self.telemetry.status
        assert st is not None
        if st.custom_mode != MANUAL:
            raise IdentifyError(
                f"the vehicle is in {mode_name(st.custom_mode)}: select MANUAL (or give --arm)"
            )
        if not st.armed:
            raise IdentifyError("the vehicle is disarmed: arm it (or give --arm)")

    def _check(
        self, now: float, start: tuple[float, float], link_task: asyncio.Task[Any]
    ) -> str | None:
        """Why the flight must stop now, or None."""
        if link_task.done():
            return "link lost (the connection closed)"
        if self.last_rx is not None and now - self.last_rx > self.opts.telemetry_timeout_s:
            return f"link lost: nothing received for {now - self.last_rx:.1f} s"
        st = self.telemetry.status
        if st is None:
            return "vehicle status lost (reboot?)"
        if st.custom_mode != MANUAL:
            return f"the vehicle left MANUAL for {mode_name(st.custom_mode)} (operator takeover)"
        if not st.armed:
            return "the vehicle was disarmed"
        if now - st.t > self.opts.telemetry_timeout_s + HEARTBEAT_PERIOD_S:
            return f"no HEARTBEAT for {now - st.t:.1f} s"
        stale = self.telemetry.stale_input(now, self.opts.telemetry_timeout_s)
        if stale is not None:
            return f"stale telemetry: {stale}"
        vs = self.telemetry.state
        if vs is None:
            return "no vehicle state"
        s = vs.state
        rng = math.hypot(s.x - start[0], s.y - start[1])
        if rng > self.opts.radius_m:
            return f"{rng:.1f} m from the start, beyond --radius {self.opts.radius_m:g} m"
        speed = math.hypot(s.u, s.v)
        if speed > self.opts.max_speed_m_s:
            return f"{speed:.2f} m/s, above --max-speed {self.opts.max_speed_m_s:g} m/s"
        return None

    def _finish(self, reason: str | None) -> None:
        """Neutral, release ch1/ch3, a STATUSTEXT; always, on every way out."""
        if self.telemetry.target_system is None:
            return
        ts, tc = self._target()
        pwm = allocation.normalised_to_pwm(0.0)
        for _ in range(END_REPEATS):
            self._send(rc_override(ts, tc, pwm, pwm))
        for _ in range(END_REPEATS):
            self._send(rc_release(ts, tc))
        if reason is None:
            texts = statustexts("identify: programme done", mavlink2.MAV_SEVERITY_NOTICE)
        else:
            texts = statustexts(f"identify abort: {reason}", mavlink2.MAV_SEVERITY_WARNING)
        for msg in texts:
            self._send(msg)

    async def fly(self) -> LiveResult:
        """Open, wait for the vehicle, engage, fly; returns the log (abort set when stopped)."""
        opts = self.opts
        tlog = None
        if opts.tlog:
            from ..tlog import TlogWriter

            tlog = TlogWriter(opts.tlog)
            self.link.recorder = tlog.recorder(self.clock)
        await self.link.open()
        link_task = asyncio.ensure_future(self.link.run())
        hb_task = asyncio.ensure_future(self._heartbeats())
        result = LiveResult()
        engaged = flown = False
        try:
            if not await self._wait_for(self.heard.is_set, opts.heartbeat_timeout_s, 0.1):
                raise IdentifyError(
                    f"no HEARTBEAT from a vehicle on {opts.url} within "
                    f"{opts.heartbeat_timeout_s:g} s (is it running, is --connect right?)"
                )

            next_request = self.clock.now()

            def fresh() -> bool:
                nonlocal next_request
                now = self.clock.now()
                tel = self.telemetry
                timeout = opts.telemetry_timeout_s
                ok = tel.state is not None and tel.stale_input(now, timeout) is None
                if not ok and now >= next_request:
                    self._request_streams()
                    next_request = now + STREAM_REQUEST_PERIOD_S
                return ok

            if not await self._wait_for(fresh, opts.heartbeat_timeout_s, 0.1):
                raise IdentifyError("no fresh position, heading and velocity from the vehicle")
            await self._engage()
            engaged = True
            result.abort = await self._programme(result, link_task)
            flown = True
        finally:
            if engaged or opts.arm:
                # an exception or Ctrl-C (cancellation) on the way is an abort too
                self._finish(result.abort if flown else "interrupted" if engaged else "not started")
            await asyncio.sleep(0)  # let the datagrams go out before the socket closes
            hb_task.cancel()
            link_task.cancel()
            for t in (hb_task, link_task):
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await t
            self.link.close()
            if tlog is not None:
                tlog.close()
        return result

    async def _programme(self, result: LiveResult, link_task: asyncio.Task[Any]) -> str | None:
        opts = self.opts
        programme = Programme(
            default_programme(opts.scale, opts.throttle, opts.steering),
            home_radius_m=opts.homing_radius_m,
            homing_steering=HOMING_STEERING * opts.steering,
        )
        vs = self.telemetry.state
        assert vs is not None
        start = (vs.state.x, vs.state.y)
        period = 1.0 / opts.rate_hz
        t0 = self.clock.now()
        k = 0
        current = None
        self.say(
            f"identify: flying {programme.duration_s:.0f} s of manoeuvres, radius "
            f"{opts.radius_m:g} m (homing turns beyond {opts.homing_radius_m:g} m), max speed "
            f"{opts.max_speed_m_s:g} m/s, throttle x{opts.throttle:g}, steering x{opts.steering:g}"
        )
        while True:
            now = self.clock.now()
            reason = self._check(now, start, link_task)
            result.duration_s = now - t0
            if reason is not None:
                self.say(f"identify: ABORT: {reason}")
                return reason
            s = self.telemetry.state.state  # type: ignore[union-attr]
            was_homing = programme.homing
            cmd = programme.command(now - t0, s.psi, (s.x, s.y))
            result.homing_turns = programme.homing_turns
            if programme.homing and not was_homing:
                out_m = math.hypot(s.x - start[0], s.y - start[1])
                self.say(f"identify: homing turn ({out_m:.0f} m out)")
            if cmd is None:
                self.say("identify: programme complete")
                return None
            if programme.current is not current:
                current = programme.current
                assert current is not None
                self.say(f"identify: manoeuvre {current.name}")
            thr, steer = cmd
            ts, tc = self._target()
            self._send(
                rc_override(
                    ts, tc, allocation.normalised_to_pwm(steer), allocation.normalised_to_pwm(thr)
                )
            )
            # the log holds the command as it will arrive, quantised to whole microseconds
            thr_q = allocation.pwm_to_normalised(allocation.normalised_to_pwm(thr))
            steer_q = allocation.pwm_to_normalised(allocation.normalised_to_pwm(steer))
            result.rows.append((now - t0, s.x, s.y, s.psi, s.u, s.v, s.r, thr_q, steer_q))
            result.max_range_m = max(result.max_range_m, math.hypot(s.x - start[0], s.y - start[1]))
            result.max_speed_m_s = max(result.max_speed_m_s, math.hypot(s.u, s.v))
            k += 1
            await self.clock.sleep_until(t0 + k * period)


def fly_live(
    opts: LiveOptions, log_path: str, say: Callable[[str], None], clock: Clock | None = None
) -> LiveResult:
    """Fly (in its own event loop), write the run log to ``log_path``; raise on an abort."""

    async def main() -> LiveResult:
        return await LiveFlight(opts, clock or MonotonicClock(), say).fly()

    result = asyncio.run(main())
    return logged(result, log_path, say)


def logged(result: LiveResult, log_path: str, say: Callable[[str], None]) -> LiveResult:
    """Write the flight's log, say what was flown; raise :class:`IdentifyError` on an abort."""
    write_log(log_path, result.rows)
    say(
        f"identify: {len(result.rows)} rows logged to {log_path}; {result.duration_s:.0f} s, "
        f"furthest {result.max_range_m:.1f} m, fastest {result.max_speed_m_s:.2f} m/s, "
        f"{result.homing_turns} homing turns"
    )
    if result.abort is not None:
        raise IdentifyError(
            f"live identification aborted: {result.abort}; neutral sent and ch1/ch3 released "
            f"(partial log in {log_path})"
        )
    return result
