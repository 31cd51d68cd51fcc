"""Start-up with the vehicle, once it is heard: the local origin, the MAV_GCS_SYSID check, the
propulsion check (SERVOn_FUNCTION against the profile), the stream rates, the rates report, and
``--auto-engage``; again (streams only) after a link loss.

Every wait goes through the daemon's injected clock (:func:`usv_companion.clock.wait_for`,
``clock.sleep_until``), so the whole session runs on a :class:`usv_companion.clock.FakeClock`
in tests.

``run --mission vehicle`` (the daemon made with no mission): the first set-up downloads the
vehicle's mission over the service's own link, so with its signing, before the GCS sysid check
and before systemd hears READY=1. A :class:`usv_companion.mission.exchange.MissionExchange`
(sans-IO, sending through the daemon's send queue, waiting on its clock) is put in
:attr:`Daemon.consumers` for the transfer, so the receive task hands it the mission-protocol
messages; the items become a validated Mission with
:func:`usv_companion.mission.protocol.mission_from_items`. Until it is bound, engaging stays
blocked. A failed download stops the service with the protocol's error.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections import Counter
from typing import TYPE_CHECKING

from ..allocation import RC_CHANNEL_STEERING, RC_CHANNEL_THROTTLE
from ..clock import wait_for
from ..mavlink.link import mavlink2
from ..mission.exchange import MissionExchange
from ..mission.protocol import mission_from_items
from .engagement import State

if TYPE_CHECKING:
    from .service import Daemon

log = logging.getLogger("usv_companion.daemon")

RATE_WINDOW_S = 2.0  # telemetry rates are measured over this window after they are requested
HOME_WAIT_S = 2.0  # between HOME_POSITION requests (s)
AUTO_ENGAGE_PERIOD_S = 1.5  # between --auto-engage attempts (s)
AUTO_ENGAGE_POLL_S = 0.1  # while not ready to ask yet (s)
AUTO_ENGAGE_ATTEMPTS = 8
FALLBACK_RATES_HZ = (50.0, 40.0, 25.0, 20.0, 10.0, 5.0, 2.0, 1.0)

# SERVOn_FUNCTION values that tell the propulsion apart (libraries/SRV_Channel/SRV_Channel.h,
# enum Aux_servo_function_t: k_steering 26, k_throttle 70, k_throttleLeft 73,
# k_throttleRight 74). Rover has SERVO1..SERVO16 on every board.
SERVO_FUNCTION_NAMES: dict[int, str] = {
    0: "Disabled",
    26: "GroundSteering",
    70: "Throttle",
    73: "ThrottleLeft",
    74: "ThrottleRight",
}
SERVO_CHANNELS = 16
RUDDER_FUNCTIONS = frozenset((26, 70))
SKID_FUNCTIONS = frozenset((73, 74))
# the vehicle kinds each profile propulsion fits ("abstract" is not checked)
PROPULSION_FITS: dict[str, tuple[str, ...]] = {
    "rudder": ("rudder",),
    "steer-throttle": ("rudder",),
    "skid": ("skid",),
}


def propulsion_from_servo_functions(functions: dict[int, int]) -> str | None:
    """The vehicle's propulsion from its SERVOn_FUNCTION values (channel -> function).

    ``rudder``: a ground-steering (26) and a throttle (70) output and no left/right throttle;
    ``skid``: ThrottleLeft (73) and ThrottleRight (74) and no steering; None: neither, or both.
    """
    have = set(functions.values())
    rudder = have >= RUDDER_FUNCTIONS
    skid = have >= SKID_FUNCTIONS
    if rudder and not (have & SKID_FUNCTIONS):
        return "rudder"
    if skid and not (have & RUDDER_FUNCTIONS):
        return "skid"
    return None


def describe_servo_functions(functions: dict[int, int]) -> str:
    """``SERVO1=73 (ThrottleLeft), SERVO3=74 (ThrottleRight)``: the assigned outputs."""
    parts = [
        f"SERVO{ch}={fn}" + (f" ({SERVO_FUNCTION_NAMES[fn]})" if fn in SERVO_FUNCTION_NAMES else "")
        for ch, fn in sorted(functions.items())
        if fn != 0
    ]
    return ", ".join(parts) or "no output assigned"


# Streams the daemon steers by, by MAVLink message id.
STREAMS: dict[str, int] = {
    "ATTITUDE": mavlink2.MAVLINK_MSG_ID_ATTITUDE,
    "GLOBAL_POSITION_INT": mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "LOCAL_POSITION_NED": mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
}


class Session:
    """The start-up conversation with the vehicle (see the module docstring).

    The daemon's receive task calls :meth:`on_status`/:meth:`on_home`, its state machine
    :meth:`on_link_lost`; :meth:`run` is the ``session`` task of the service.
    """

    def __init__(self, daemon: Daemon) -> None:
        self.d = daemon
        self.rates_asked: dict[str, str] = {}
        self.rates_received: dict[str, float] = {}
        self._vehicle = asyncio.Event()
        self._home = asyncio.Event()
        self._lost = asyncio.Event()
        self._ready_announced = False

    # ------------------------------------------------------------------ events from the daemon

    def on_status(self) -> None:
        """A HEARTBEAT of the vehicle arrived."""
        self._vehicle.set()

    def on_home(self) -> None:
        """The vehicle's HOME_POSITION arrived."""
        self._home.set()

    def on_link_lost(self) -> None:
        """The state machine went to WAITING_LINK."""
        self._lost.set()

    # ------------------------------------------------------------------ the session task

    async def run(self) -> None:
        first = True
        while True:
            await self._vehicle.wait()
            if not first:
                log.info("vehicle back: requesting its streams again")
            await self.setup(first)
            first = False
            self._vehicle.clear()
            if self.d.cfg.auto_engage:
                await self.auto_engage()
            # wait for the link to drop, then set up again when the vehicle is back
            await self._lost.wait()
            self._lost.clear()
            self._vehicle.clear()

    async def setup(self, first: bool) -> None:
        d = self.d
        if first:
            if d.mission is None:
                await self.download_mission()
            if d.telemetry.frame is None:
                await self.wait_home()
            else:
                log.info(
                    "local origin: mission origin %.7f, %.7f",
                    d.telemetry.frame.lat0_deg,
                    d.telemetry.frame.lon0_deg,
                )
            d.blocker = await self.check_gcs_sysid()
            if d.blocker is not None:
                log.error("refusing to engage: %s", d.blocker)
                d.statustext("USV refuses: GCS sysid mismatch", mavlink2.MAV_SEVERITY_ERROR)
            else:
                refusal = await self.check_propulsion()
                if refusal is not None:
                    d.blocker, short = refusal
                    log.error("refusing to engage: %s", d.blocker)
                    d.statustext(f"USV refuses: {short}", mavlink2.MAV_SEVERITY_ERROR)
            if d.encoder is not None and d.encoder.spec.knows_tau:
                # beside the rest too: until the answer comes the dead zones count as 0
                d.spawn(self.read_dead_zones(), "rc-dead-zones")
            if d.cfg.output == "guided-rate" and d.mission is not None:
                # beside the rest of the start-up: a vehicle without WP_SPEED delays nothing
                d.spawn(self.check_guided_speed(max(d.mission.speeds.speeds)), "wp-speed")
        await self.request_rates()
        if first and d.hooks.on_ready is not None and not self._ready_announced:
            self._ready_announced = True
            d.hooks.on_ready()
        d.spawn(self.measure_rates(), "rates")

    async def check_guided_speed(self, top_speed: float) -> None:
        """Raise WP_SPEED to the mission's top speed when it is lower (guided-rate only).

        Rover clamps a SET_POSITION_TARGET speed to ``get_speed_default()``, WP_SPEED, 2 m/s
        by default (``Rover/GCS_MAVLink_Rover.cpp`` ``handle_set_position_target_local_ned``;
        ``Rover/mode.cpp`` ``get_speed_default``): u_d above it is silently cut (issue 14 item
        4, Case 2 at 5 m/s went at 2). A vehicle that refuses is reported, not blocked.
        """
        d = self.d
        wp_speed = await d.requests.param(d.target, "WP_SPEED")
        if wp_speed is None or wp_speed >= top_speed - 1e-3:
            return
        got = await d.requests.param_set(d.target, "WP_SPEED", top_speed)
        if got is not None and got >= top_speed - 1e-3:
            log.warning(
                "WP_SPEED was %.2f m/s, below the mission's %.2f m/s (GUIDED caps its speed "
                "there): set to %.2f m/s",
                wp_speed,
                top_speed,
                got,
            )
        else:
            log.warning(
                "WP_SPEED is %.2f m/s and the vehicle did not take %.2f m/s: GUIDED will go no "
                "faster than %.2f m/s",
                wp_speed,
                top_speed,
                wp_speed,
            )

    async def read_dead_zones(self) -> None:
        """RC1_DZ and RC3_DZ (us) for the manual outputs' encoder (allocation, A2').

        Rover reads an overridden channel through its dead zone (``RC_Channel::
        pwm_to_angle_dz_trim``; 30 us by default), so without this every command within 6 % of
        neutral is lost. A vehicle that does not answer keeps (0, 0).
        """
        d = self.d
        zones = []
        for ch in (RC_CHANNEL_STEERING, RC_CHANNEL_THROTTLE):
            value = await d.requests.param(d.target, f"RC{ch}_DZ")
            zones.append(0 if value is None or not 0 <= value <= 500 else int(value))
        if d.encoder is not None:
            d.encoder.dead_zones = (zones[0], zones[1])
        log.info(
            "RC dead zones: RC%d_DZ=%d us, RC%d_DZ=%d us (commands moved out of them)",
            RC_CHANNEL_STEERING,
            zones[0],
            RC_CHANNEL_THROTTLE,
            zones[1],
        )

    async def download_mission(self) -> None:
        """The vehicle's own mission, over the service's link, bound to the daemon."""
        d = self.d
        log.info("downloading the vehicle's mission on %s", d.cfg.connect)
        exchange = MissionExchange(d.queue_message, d.clock, d.target, own_system=d.cfg.sysid)
        d.consumers.append(exchange)
        try:
            items = await exchange.download()
        finally:
            d.consumers.remove(exchange)
        mission = mission_from_items(items, name="vehicle", smoothing=0.5)
        n = len(mission.legs)
        log.info("vehicle mission: %d leg%s, %.0f m", n, "" if n == 1 else "s", mission.path.length)
        d.bind_mission(mission)

    async def wait_home(self) -> None:
        d = self.d
        log.info("local origin: waiting for the vehicle's HOME_POSITION")
        while d.telemetry.frame is None:
            await d.requests.command(
                d.target,
                mavlink2.MAV_CMD_REQUEST_MESSAGE,
                (mavlink2.MAVLINK_MSG_ID_HOME_POSITION,),
            )
            with contextlib.suppress(TimeoutError):
                await wait_for(d.clock, self._home.wait(), HOME_WAIT_S)
        frame = d.telemetry.frame
        log.info("local origin: vehicle home %.7f, %.7f", frame.lat0_deg, frame.lon0_deg)

    async def check_gcs_sysid(self) -> str | None:
        """Why engaging is refused because of MAV_GCS_SYSID (None: it matches or is not needed).

        Current ArduPilot has MAV_GCS_SYSID and MAV_GCS_SYSID_HI (libraries/GCS_MAVLink/GCS.cpp:
        a sysid in [MAV_GCS_SYSID, MAV_GCS_SYSID_HI] counts as a GCS when HI >= MAV_GCS_SYSID);
        releases before it have SYSID_MYGCS (one value). Both are tried.
        """
        d = self.d
        assert d.encoder is not None
        if not d.encoder.spec.needs_gcs_sysid:
            return None
        if not d.cfg.check_gcs_sysid:
            log.warning("MAV_GCS_SYSID check disabled by configuration")
            return None
        name = "MAV_GCS_SYSID"
        value = await d.requests.param(d.target, name)
        high: float | None = None
        if value is None:
            name = "SYSID_MYGCS"
            value = await d.requests.param(d.target, name)
        else:
            high = await d.requests.param(d.target, "MAV_GCS_SYSID_HI")
        ours = d.cfg.sysid
        if value is None:
            return (
                "cannot read MAV_GCS_SYSID (or SYSID_MYGCS) from the vehicle, so it may ignore "
                f"{d.cfg.output} set-points from sysid {ours}; check the link, or set "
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

    async def check_propulsion(self) -> tuple[str, str] | None:
        """Why engaging is refused because the profile's propulsion is not the vehicle's.

        Reads SERVO1..SERVO16_FUNCTION (PARAM_REQUEST_READ) and compares the kind they make
        (:func:`propulsion_from_servo_functions`) with the profile's ``propulsion``. Returns
        (message, short form for STATUSTEXT), or None when they fit or the profile is
        ``abstract`` (it claims nothing about the actuators).
        """
        d = self.d
        vessel = d.vessel
        fits = PROPULSION_FITS.get(vessel.propulsion)
        if fits is None:
            return None
        first = await d.requests.param(d.target, "SERVO1_FUNCTION")
        if first is None:
            return (
                f"cannot read SERVO1_FUNCTION from the vehicle, so the profile "
                f"{vessel.name!r} (propulsion {vessel.propulsion}) cannot be checked against "
                "its outputs; check the link",
                "SERVO1_FUNCTION unreadable",
            )
        rest = await asyncio.gather(
            *(
                d.requests.param(d.target, f"SERVO{ch}_FUNCTION", retries=2)
                for ch in range(2, SERVO_CHANNELS + 1)
            )
        )
        functions = {1: int(first)}
        functions.update(
            {
                ch: int(v)
                for ch, v in zip(range(2, SERVO_CHANNELS + 1), rest, strict=True)
                if v is not None
            }
        )
        kind = propulsion_from_servo_functions(functions)
        outputs = describe_servo_functions(functions)
        if kind in fits:
            log.info("propulsion: the vehicle has %s (%s), as the profile says", kind, outputs)
            return None
        has = f"a {kind} boat" if kind is not None else "neither rudder nor skid steering"
        want = "26 + 70" if fits == ("rudder",) else "73 + 74"
        return (
            f"the vehicle's outputs are {outputs}: {has}; but the profile {vessel.name!r} says "
            f"propulsion {vessel.propulsion} (SERVOn_FUNCTION {want}). Run with a profile "
            "of the vehicle's propulsion (--vessel, or vessel: in the config), or fix the "
            "vehicle's SERVOn_FUNCTION",
            f"vehicle {kind or 'unknown'}, profile {vessel.propulsion}",
        )

    async def request_rates(self) -> None:
        d = self.d
        want = d.cfg.telemetry_rate or d.cfg.rate
        for name, msg_id in STREAMS.items():
            candidates = [want] + [r for r in FALLBACK_RATES_HZ if r < want]
            outcome = "no answer"
            for rate in candidates:
                result = await d.requests.command(
                    d.target,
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

    async def measure_rates(self) -> None:
        d = self.d
        before = Counter(d.telemetry.received)
        t0 = d.clock.now()
        await d.clock.sleep_until(t0 + RATE_WINDOW_S)
        span = d.clock.now() - t0
        after = d.telemetry.received
        self.rates_received = {k: (after[k] - before[k]) / span for k in STREAMS}
        log.info(
            "telemetry rates received: %s",
            ", ".join(f"{k} {v:.1f} Hz" for k, v in self.rates_received.items()),
        )

    async def auto_engage(self) -> None:
        """Ask for the output's mode and for arming until engaged (never after a takeover)."""
        d = self.d
        assert d.encoder is not None
        spec = d.encoder.spec
        attempts = 0
        while attempts < AUTO_ENGAGE_ATTEMPTS:
            if d.engaged_once or d.taken_over or d.blocker is not None:
                return
            status = d.telemetry.status
            fresh = d.conditions(d.clock.now()).fresh
            if d.state is not State.READY or status is None or not fresh:
                # not ready to ask yet: wait for the next heartbeat
                await d.clock.sleep_until(d.clock.now() + AUTO_ENGAGE_POLL_S)
                continue
            attempts += 1
            if status.custom_mode != spec.mode:
                log.info("auto-engage: asking for mode %s", spec.mode_name)
                result = await d.requests.command(
                    d.target,
                    mavlink2.MAV_CMD_DO_SET_MODE,
                    (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, spec.mode),
                )
                if result != mavlink2.MAV_RESULT_ACCEPTED:
                    log.warning("auto-engage: mode %s refused (%s)", spec.mode_name, result)
            if not status.armed:
                log.info("auto-engage: asking to arm")
                result = await d.requests.command(
                    d.target, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)
                )
                if result != mavlink2.MAV_RESULT_ACCEPTED:
                    log.warning("auto-engage: arming refused (%s)", result)
            await d.clock.sleep_until(d.clock.now() + AUTO_ENGAGE_PERIOD_S)
        if not d.engaged_once:
            log.error("auto-engage: gave up after %d attempts", AUTO_ENGAGE_ATTEMPTS)

    async def request_hold(self) -> None:
        """At the end of a ``hold`` mission: ask the vehicle for HOLD."""
        d = self.d
        result = await d.requests.command(
            d.target,
            mavlink2.MAV_CMD_DO_SET_MODE,
            (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mavlink2.ROVER_MODE_HOLD),
        )
        log.info("end of mission: HOLD %s", "accepted" if result == 0 else f"result {result}")
