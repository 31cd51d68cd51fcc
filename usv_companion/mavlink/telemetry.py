"""Telemetry -> vehicle state: the boat's pose and body velocities over ground, with sample times.

Sources (ArduPilot's streams, ``libraries/GCS_MAVLink/GCS_Common.cpp``):

* ``GLOBAL_POSITION_INT``: position (lat, lon in 1e-7 deg) and ground velocity (vx, vy in
  cm/s, NED). The position becomes local NED around the origin (the mission's, or the vehicle's
  HOME_POSITION) with :class:`usv_companion.mission.geodesy.LocalFrame`.
* ``LOCAL_POSITION_NED``: ground velocity in m/s as floats; used instead of the cm/s one when
  its sample is within ``VELOCITY_MATCH_S`` of the position's. Its position is relative to the
  EKF origin, which need not be ours, so it is not used.
* ``ATTITUDE``: yaw psi and yaw rate r (rad, rad/s).
* ``HEARTBEAT``: mode, armed flag, and the vehicle's identity.

Body velocities are the ground velocity rotated into the body frame::

    u =  cos(psi) v_n + sin(psi) v_e,      v = -sin(psi) v_n + cos(psi) v_e

so the drift angle beta = atan2(v, u) contains the crab angle a current causes, and the
guidance, which works on the course psi + beta, compensates a steady current (ERRATA, "Drift
angle and currents").

**An age per input.** The law uses three inputs: attitude (psi, r), position (x, y) and
velocity (v_n, v_e). Each keeps its own sample time; :meth:`Telemetry.stale_input` names the
first one older than the timeout. The fused state is referred to the newest sample time and the
older inputs are carried to it kinematically (position with the ground velocity, heading with
r), but never by more than the timeout: when one stream stops, no new fused state is made, so
nothing dead-reckons a lost stream. Prediction to the control instant is
:mod:`usv_companion.predict`'s job.

**Time.** Timestamps come from ``time_boot_ms``, mapped onto our monotonic clock by
:class:`VehicleClock`, which holds a *time base* (a :class:`BootClock`) and judges every sample
against it before the sample may refine it. No single datagram moves the clock: an outlier is
rejected and counted; a new time base (a reboot, a re-synchronisation) is adopted only from
``REBASE_FRAMES`` frames in a row that agree with one another (see :class:`VehicleClock`).

**Plausibility.** Limits come from the vessel profile (:func:`plausible_limits`), and each
position is gated against the prediction from the last good fix, with a gate that opens with
the time elapsed (:func:`position_gate_m`). Rejected data counts as missing: it is never used,
so its input ages and fails safe.

Bad input is rejected and counted by reason (NaN or infinite fields, values out of physical
range, stamps out of order or off the time base, messages from systems other than the vehicle);
the last good inputs are kept, and age.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from ..controller import VesselState
from ..errors import MissionError
from ..mission.geodesy import LocalFrame, great_circle_m
from ..vessel import VesselModel
from .link import MAVMessage, bad_data_reason, mavlink2

# Limits used when no vessel profile is given (a generic small boat).
MAX_SPEED_M_S = 30.0  # fastest plausible boat over ground (m/s)
MAX_YAW_RATE = 6.0  # fastest plausible turn (rad/s)
MAX_RANGE_M = 100_000.0  # farthest plausible distance from the local origin (m)
LIMIT_MARGIN = 1.5  # plausibility limits are this times the model's steady-state extremes (-)
CURRENT_ALLOWANCE_M_S = 2.0  # a current adds this much to the speed over ground (m/s)
POSITION_GATE_M = 10.0  # a fix may be this far off the prediction at no elapsed time (m)
GATE_REFERENCES = 3  # a fix is gated against each of the last this many good fixes (-)

VELOCITY_MATCH_S = 0.1  # LOCAL_POSITION_NED velocity is used when this close to the position (s)
TELEMETRY_TIMEOUT_S = 0.5  # default of the daemon's --telemetry-timeout (s)

BOOT_CLOCK_WINDOW_S = 10.0  # sliding window of the boot-clock offset estimate (s)
FUTURE_STAMP_S = 0.05  # a sample may be stamped this much later than the time base allows (s)
LATE_STAMP_S = 1.0  # ... and arrive this much later than the time base says (s), at least
CONFIRM_FRAMES = 3  # the offset fed to the estimate is the largest of this many in a row (-)
REBASE_FRAMES = 5  # frames in a row that must agree before a new time base is adopted (-)
REBASE_SPREAD_S = 0.25  # ... agreeing within this much (s)
BASE_HISTORY = 8  # earlier time bases remembered, to return to after a false re-base (-)

# Heartbeats of these types are not a vehicle we could steer.
NOT_A_VEHICLE = frozenset(
    {
        mavlink2.MAV_TYPE_GCS,
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink2.MAV_TYPE_GIMBAL,
        mavlink2.MAV_TYPE_ADSB,
        mavlink2.MAV_TYPE_CAMERA,
        mavlink2.MAV_TYPE_CHARGING_STATION,
        mavlink2.MAV_TYPE_FLARM,
        mavlink2.MAV_TYPE_SERVO,
        mavlink2.MAV_TYPE_ODID,
        mavlink2.MAV_TYPE_BATTERY,
        mavlink2.MAV_TYPE_PARACHUTE,
        mavlink2.MAV_TYPE_LOG,
        mavlink2.MAV_TYPE_OSD,
        mavlink2.MAV_TYPE_IMU,
        mavlink2.MAV_TYPE_GPS,
        mavlink2.MAV_TYPE_WINCH,
    }
)
TELEMETRY_TYPES = frozenset({"ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"})


class VehicleState(NamedTuple):
    """The boat's state from telemetry, at one instant of our clock.

    This record and the per-sample ones below are NamedTuples: one or more are made for every
    message received, and a NamedTuple is the cheapest immutable record in CPython.
    """

    state: VesselState  # x, y, psi in local NED; u, v, r over ground in the body frame
    t: float  # sample instant on our monotonic clock (s)
    time_boot_ms: int  # the vehicle's time of the newest sample that went into it
    t_received: float  # when the newest sample arrived (s)


@dataclass(frozen=True)
class VehicleStatus:
    """What the vehicle's heartbeat says."""

    system: int
    component: int
    vehicle_type: int  # MAV_TYPE
    autopilot: int  # MAV_AUTOPILOT
    custom_mode: int  # Rover's mode number (MANUAL 0, HOLD 4, GUIDED 15, ...)
    armed: bool
    system_status: int  # MAV_STATE
    t: float  # receive time (s)


# --------------------------------------------------------------------------- plausibility


@dataclass(frozen=True)
class TelemetryLimits:
    """What telemetry may plausibly say about this boat."""

    max_speed_m_s: float = MAX_SPEED_M_S  # speed over ground (m/s)
    max_yaw_rate_rad_s: float = MAX_YAW_RATE  # |r| (rad/s)
    max_range_m: float = MAX_RANGE_M  # distance from the local origin (m)
    position_gate_m: float = POSITION_GATE_M  # fix vs prediction at no elapsed time (m)


def plausible_limits(vessel: VesselModel, margin: float = LIMIT_MARGIN) -> TelemetryLimits:
    """Plausibility limits from the hull model of eq. (2), unless the profile sets them.

    The steady states of eq. (2) under the full-scale commands bound what the boat can do::

        u_ss = tau_u_fs / d11                  (eq. 2, surge, u_dot = 0, no sway)
        r_ss = tau_r_fs / d33                  (eq. 2, yaw, r_dot = 0, no Munk moment)

        max_speed_m_s      = margin * u_ss + CURRENT_ALLOWANCE_M_S   (over ground)
        max_yaw_rate_rad_s = margin * r_ss

    The Munk moment (m11 - m22) u v adds to r_ss in a turn (Otter: 2.51 rad/s simulated under
    full throttle and steering, against r_ss = 2.28 rad/s), which the margin covers. The
    cybership2-paper hull has unbounded actuators and tiny yaw damping, so its limits are
    loose (r_ss = 800 rad/s): the limits reject what the model cannot do, not what is unusual.
    """
    speed = vessel.max_speed_m_s
    if speed is None:
        speed = margin * vessel.full_scale_tau_u / vessel.d11 + CURRENT_ALLOWANCE_M_S
    rate = vessel.max_yaw_rate_rad_s
    if rate is None:
        rate = margin * vessel.full_scale_tau_r / vessel.d33
    return TelemetryLimits(max_speed_m_s=speed, max_yaw_rate_rad_s=rate)


def position_gate_m(limits: TelemetryLimits, speed_m_s: float, elapsed_s: float) -> float:
    """How far a fix may lie from the prediction of the last good fix (m).

    The prediction is p_0 + v_0 dt; the boat's true velocity differs from v_0 by at most
    |v| + |v_0| <= max_speed + |v_0|, so::

        |p - (p_0 + v_0 dt)| <= position_gate_m + (max_speed + |v_0|) dt

    The gate opens with the time since the last *good* fix: a fix rejected by it does not
    reset dt, so after an outage (or a rejected jump) a boat that really moved is re-acquired as
    soon as the elapsed time could explain its displacement, and a false jump of D metres is
    rejected for (D - position_gate_m) / (max_speed + |v_0|) seconds, during which position
    is stale (fail safe).
    """
    return limits.position_gate_m + (limits.max_speed_m_s + speed_m_s) * max(elapsed_s, 0.0)


# --------------------------------------------------------------------------- time


class BootClock:
    """Maps the vehicle's ``time_boot_ms`` onto our monotonic clock.

    offset = min over the last ``BOOT_CLOCK_WINDOW_S`` of (t_received - time_boot_ms / 1000):
    the sample that arrived fastest fixes the mapping, so a mapped time is never later than the
    sample's arrival, and the sliding window follows a slow drift between the two clocks
    (50 ppm moves the mapping by at most 0.5 ms within the window). The one-way transport
    delay of the fastest sample is not observable and is not included.

    This is the estimator only; which samples may feed it is :class:`VehicleClock`'s decision.
    """

    def __init__(self, window_s: float = BOOT_CLOCK_WINDOW_S) -> None:
        self.window_s = window_s
        self._mins: deque[tuple[float, float]] = deque()  # (t_received, offset), offsets rising

    @property
    def ready(self) -> bool:
        return bool(self._mins)

    def reset(self) -> None:
        self._mins.clear()

    def observe(self, time_boot_ms: int, t_received: float) -> float:
        """Add one sample; return its time on our clock."""
        self.observe_offset(t_received - time_boot_ms / 1000.0, t_received)
        return self.to_local(time_boot_ms)

    def observe_offset(self, off: float, t_received: float) -> None:
        """Add one offset measurement (t_received - time_boot_ms / 1000) made at t_received."""
        while self._mins and self._mins[-1][1] >= off:
            self._mins.pop()
        self._mins.append((t_received, off))
        while len(self._mins) > 1 and self._mins[0][0] < t_received - self.window_s:
            self._mins.popleft()

    @property
    def offset(self) -> float:
        """Our clock minus the vehicle's boot clock (s); needs at least one sample."""
        return self._mins[0][1]

    def to_local(self, time_boot_ms: int) -> float:
        return time_boot_ms / 1000.0 + self._mins[0][1]


@dataclass
class _TimeBase:
    """One time base of the vehicle: the estimate, and what has been accepted on it."""

    clock: BootClock
    last_ms: dict[str, int] = field(default_factory=dict)  # newest accepted stamp per type
    last_rx: float = -math.inf  # arrival of the newest accepted sample (s)
    accepted: int = 0
    recent: deque[float] = field(default_factory=lambda: deque(maxlen=CONFIRM_FRAMES))

    @property
    def offset(self) -> float:
        return self.clock.offset

    def accept(self, mtype: str, boot_ms: int, t_rx: float, off: float) -> None:
        # the largest offset of the last CONFIRM_FRAMES: one fast (or future-stamped) sample
        # alone cannot lower the estimate, CONFIRM_FRAMES in a row can (a faster delivery)
        self.recent.append(off)
        self.clock.observe_offset(max(self.recent), t_rx)
        self.last_ms[mtype] = max(boot_ms, self.last_ms.get(mtype, boot_ms))
        self.last_rx = max(self.last_rx, t_rx)
        self.accepted += 1

    def place(self, boot_ms: int, t_rx: float) -> float:
        """The sample's instant on our clock: never after its arrival."""
        return min(t_rx, self.clock.to_local(boot_ms))


class Placement(NamedTuple):
    """What :meth:`VehicleClock.place` decided about one sample."""

    t: float | None  # the sample's instant on our clock (s); None: rejected
    reason: str | None = None  # why it was rejected: "time jump", "stale stamp", "out of order"
    event: str | None = None  # "reboot", "re-based" or "restored" when the time base changed


class _Candidate(NamedTuple):
    mtype: str
    boot_ms: int
    t_rx: float
    off: float


def _continues(base: _TimeBase, c: _Candidate) -> bool:
    """The sample fits ``base``: on its time base and newer than anything accepted on it."""
    return (
        -FUTURE_STAMP_S <= c.off - base.offset <= REBASE_SPREAD_S
        and c.boot_ms > base.last_ms.get(c.mtype, -1)
    )


class VehicleClock:
    """The vehicle's time base, judged frame by frame; no single datagram moves it.

    Each sample's offset ``off = t_received - time_boot_ms / 1000`` is compared with the base's
    offset ``o``: its residual ``d = off - o`` is the delay beyond the fastest delivery.

    * ``-FUTURE_STAMP_S <= d <= late_s`` and in order for its type: accepted; its offset joins
      the estimate through the largest of the last ``CONFIRM_FRAMES`` (so a single sample
      cannot lower it), and its instant is ``min(t_received, time_boot_ms / 1000 + o)``.
    * ``d < -FUTURE_STAMP_S``: stamped in the future: rejected, "time jump".
    * ``d > late_s``: older than any delivery delay we accept: rejected, "stale stamp"
      (or "out of order" when it is behind its type's newest stamp).

    A rejected sample is *evidence*: ``REBASE_FRAMES`` rejected frames in a row (any type; an
    accepted frame breaks the row) whose offsets agree within ``REBASE_SPREAD_S`` describe a
    time base the vehicle really has. It is adopted as follows, with the frame that completes
    the row accepted on it:

    * the current base has fewer than ``REBASE_FRAMES`` accepted frames (it was learnt from a
      bad first frame): replaced ("re-based");
    * the row is ahead of the base (future stamps): adopted ("re-based"), the old base kept in
      a short history. Making data look older is the fail-safe direction;
    * the row is behind the base and continues an earlier base in order (stamps newer than the
      newest accepted on it, offsets within ``REBASE_SPREAD_S``): that base is restored
      ("restored") -- the genuine stream coming back after a flood of future stamps. A sample
      that continues an earlier base and is more than ``REBASE_SPREAD_S`` late on the current
      one counts as such evidence even when the current base would accept it;
    * the row is behind and its boot instant ``off`` is after the last accepted frame's
      arrival minus ``late_s``: the vehicle booted after we last heard it ("reboot"). A replay
      of old frames fails this (its boot instant is the old one, long before).
    * otherwise (a replay, a long-delayed burst) the frames stay rejected.

    Parameters
    ----------
    window_s : the offset estimate's sliding window (s).
    late_s : the largest delivery delay accepted (s).
    """

    def __init__(self, window_s: float = BOOT_CLOCK_WINDOW_S, late_s: float = LATE_STAMP_S):
        self.window_s = window_s
        self.late_s = late_s
        self._base: _TimeBase | None = None
        self._history: deque[_TimeBase] = deque(maxlen=BASE_HISTORY)
        self._row: list[_Candidate] = []

    @property
    def ready(self) -> bool:
        return self._base is not None

    @property
    def offset(self) -> float:
        """Our clock minus the vehicle's boot clock (s); needs a base."""
        assert self._base is not None
        return self._base.offset

    def reset(self) -> None:
        self._base = None
        self._history.clear()
        self._row.clear()

    def _new_base(self, row: list[_Candidate]) -> _TimeBase:
        base = _TimeBase(BootClock(self.window_s))
        for c in row:
            base.accept(c.mtype, c.boot_ms, c.t_rx, c.off)
        return base

    def place(self, mtype: str, boot_ms: int, t_rx: float) -> Placement:
        """Judge one sample of type ``mtype`` stamped ``boot_ms``, received at ``t_rx``."""
        off = t_rx - boot_ms / 1000.0
        cand = _Candidate(mtype, boot_ms, t_rx, off)
        base = self._base
        if base is None:
            self._base = self._new_base([cand])
            return Placement(self._base.place(boot_ms, t_rx))
        d = off - base.offset
        last = base.last_ms.get(mtype)
        behind = last is not None and boot_ms < last
        if -FUTURE_STAMP_S <= d <= self.late_s and not (
            d > REBASE_SPREAD_S and any(_continues(old, cand) for old in self._history)
        ):
            if behind:
                return Placement(None, "out of order")
            self._row.clear()
            base.accept(mtype, boot_ms, t_rx, off)
            return Placement(base.place(boot_ms, t_rx))
        reason = "out of order" if behind else ("time jump" if d < 0 else "stale stamp")
        event = self._evidence(cand)
        if event is None:
            return Placement(None, reason)
        assert self._base is not None
        return Placement(self._base.place(boot_ms, t_rx), None, event)

    def _evidence(self, cand: _Candidate) -> str | None:
        row = self._row
        if row and max(abs(cand.off - c.off) for c in row) > REBASE_SPREAD_S:
            row.clear()
        row.append(cand)
        if len(row) < REBASE_FRAMES:
            return None
        base = self._base
        assert base is not None
        off = min(c.off for c in row)
        event: str | None = None
        if base.accepted < REBASE_FRAMES:
            self._base, event = self._new_base(row), "re-based"
        elif off < base.offset:
            self._history.append(base)
            self._base, event = self._new_base(row), "re-based"
        else:
            for old in reversed(self._history):
                if all(_continues(old, c) for c in row):
                    self._history.remove(old)
                    self._history.append(base)
                    for c in row:
                        old.accept(c.mtype, c.boot_ms, c.t_rx, c.off)
                    self._base, event = old, "restored"
                    break
            else:
                if off >= base.last_rx - self.late_s:
                    self._history.clear()
                    self._base, event = self._new_base(row), "reboot"
        if event is None:
            row.pop(0)  # not adoptable: slide the row
        else:
            row.clear()
        return event


# --------------------------------------------------------------------------- messages


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class _Attitude(NamedTuple):
    t: float
    boot_ms: int
    psi: float
    r: float


class _Position(NamedTuple):
    t: float
    boot_ms: int
    x: float
    y: float
    vn: float
    ve: float


class _Velocity(NamedTuple):
    t: float
    boot_ms: int
    vn: float
    ve: float


@dataclass(frozen=True)
class FarFix:
    """The last GLOBAL_POSITION_INT refused for being beyond ``max_range_m`` of the origin."""

    lat_deg: float
    lon_deg: float
    distance_m: float  # great circle from the local origin (m)


class Telemetry:
    """Turns the vehicle's messages into :class:`VehicleState` and :class:`VehicleStatus`.

    Parameters
    ----------
    origin : (lat_deg, lon_deg) of local (0, 0); None until HOME_POSITION gives one.
    target_system, target_component : the vehicle; None learns them from the first heartbeat of
        an autopilot (not a GCS, companion or peripheral).
    vessel : the boat's profile; the plausibility limits come from it
        (:func:`plausible_limits`). None: the generic ``MAX_SPEED_M_S`` and ``MAX_YAW_RATE``.
    timeout : the telemetry timeout (s): no input is carried further than this into the fused
        state, and delivery delays up to max(LATE_STAMP_S, timeout) are accepted.
    limits : explicit limits, overriding ``vessel``'s.

    Attributes
    ----------
    reboots : vehicle reboots detected. A reboot forgets every input, the fused state and the
        status (mode and armed flag) until the next HEARTBEAT; :meth:`update` returns "reboot".
    clock_events : time-base changes other than reboots ("re-based", "restored").
    """

    def __init__(
        self,
        origin: tuple[float, float] | None = None,
        target_system: int | None = None,
        target_component: int | None = None,
        *,
        vessel: VesselModel | None = None,
        timeout: float = TELEMETRY_TIMEOUT_S,
        limits: TelemetryLimits | None = None,
    ) -> None:
        self.frame: LocalFrame | None = None
        self.origin_source: str | None = None
        self.far_fix: FarFix | None = None  # the vehicle is far from the origin (None: not)
        self._gate: deque[_Position] = deque(maxlen=GATE_REFERENCES)  # the last good fixes
        if origin is not None:
            self.set_origin(origin[0], origin[1], "mission")
        self.target_system = target_system
        self.target_component = target_component
        if limits is None:
            limits = plausible_limits(vessel) if vessel is not None else TelemetryLimits()
        self.limits = limits
        self.timeout = timeout
        self.rejected: Counter[str] = Counter()
        self.received: Counter[str] = Counter()  # accepted messages by type
        self.reboots = 0
        self.clock_events: Counter[str] = Counter()
        self.status: VehicleStatus | None = None
        self.state: VehicleState | None = None
        self.clock = VehicleClock(late_s=max(LATE_STAMP_S, timeout))
        self._att: _Attitude | None = None
        self._pos: _Position | None = None
        self._vel: _Velocity | None = None

    # ------------------------------------------------------------------ identity

    def set_origin(self, lat_deg: float, lon_deg: float, source: str) -> None:
        """Set the local frame's origin (raises MissionError for an impossible one)."""
        self.frame = LocalFrame(lat_deg, lon_deg)
        self.origin_source = source
        self._pos = None
        self._gate.clear()
        self.state = None

    def reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    def accept(self, msg: MAVMessage) -> bool:
        """Gate for every message: False (and counted) for bad data and other systems' messages.

        Learns the vehicle from its first autopilot heartbeat when it is not configured.
        """
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.reject(bad_data_reason(msg))
            return False
        if mtype.startswith("UNKNOWN"):
            self.reject("unknown message")
            return False
        sysid = msg.get_srcSystem()
        if self.target_system is None:
            if mtype == "HEARTBEAT" and self._is_vehicle(msg):
                self.target_system = sysid
                self.target_component = msg.get_srcComponent()
                return True
            self.reject("before vehicle heartbeat")
            return False
        if sysid != self.target_system:
            self.reject("foreign sysid")
            return False
        return True

    @staticmethod
    def _is_vehicle(msg: MAVMessage) -> bool:
        return msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID and msg.type not in NOT_A_VEHICLE

    # ------------------------------------------------------------------ freshness

    def input_ages(self, now: float) -> dict[str, float | None]:
        """The age at ``now`` of each input the law uses (s); None for one never received."""
        att, pos, vel = self._att, self._pos, self._vel
        t_vel = max(pos.t if pos else -math.inf, vel.t if vel else -math.inf)
        return {
            "ATTITUDE": None if att is None else now - att.t,
            "GLOBAL_POSITION_INT": None if pos is None else now - pos.t,
            "velocity": None if t_vel == -math.inf else now - t_vel,
        }

    def stale_input(self, now: float, timeout: float, lead: float = 0.0) -> str | None:
        """The first input older than ``timeout`` at ``now + lead``, named; None when all fresh.

        ``lead`` is how far ahead to look: a daemon that checks once per tick period T and must
        send neutral within ``timeout`` of the last sample passes ``lead = T`` (issue 11,
        item 9). Returns e.g. "ATTITUDE 0.62 s old", or "no GLOBAL_POSITION_INT" for an input
        never received (or forgotten at a reboot).
        """
        for name, age in self.input_ages(now).items():
            if age is None:
                return f"no {name}"
            if not age + lead <= timeout:  # (a NaN age is stale)
                return f"{name} {age:.2f} s old"
        return None

    def age(self, now: float) -> float | None:
        """How old the last good fused state is at ``now`` (s), or None when there is none.

        The fused state is only made while every input is within ``timeout`` of the newest, so
        a lost stream makes this grow too, but up to ``timeout`` later than
        :meth:`stale_input`; steer on ``stale_input``.
        """
        return None if self.state is None else now - self.state.t

    # ------------------------------------------------------------------ updates

    def update(self, msg: MAVMessage, t_received: float) -> str | None:
        """Take one accepted message. Returns "status", "state", "home" or "reboot"."""
        mtype = msg.get_type()
        if msg.get_srcComponent() != self.target_component and (
            mtype in TELEMETRY_TYPES or mtype == "HEARTBEAT"
        ):
            if mtype != "HEARTBEAT":  # other components' heartbeats (a camera) are normal
                self.reject("foreign component")
            return None
        if mtype == "HEARTBEAT":
            return self._heartbeat(msg, t_received)
        if mtype == "HOME_POSITION":
            return self._home(msg)
        if mtype == "ATTITUDE":
            return self._attitude(msg, int(msg.time_boot_ms), t_received)
        if mtype == "GLOBAL_POSITION_INT":
            return self._global_position(msg, int(msg.time_boot_ms), t_received)
        if mtype == "LOCAL_POSITION_NED":
            return self._local_velocity(msg, int(msg.time_boot_ms), t_received)
        return None

    def _place(self, mtype: str, boot_ms: int, t_received: float) -> tuple[float | None, bool]:
        """The sample's instant (None: rejected) and whether a reboot was detected with it."""
        p = self.clock.place(mtype, boot_ms, t_received)
        rebooted = p.event == "reboot"
        if rebooted:
            self._forget_vehicle()
        elif p.event is not None:
            self.clock_events[p.event] += 1
        if p.t is None:
            self.reject(f"{p.reason} {mtype}")
        return p.t, rebooted

    def _forget_vehicle(self) -> None:
        """A new boot of the vehicle: nothing it said before holds (issue 11, item 7)."""
        self.reboots += 1
        self._att = self._pos = self._vel = None
        self.state = None
        self.status = None  # mode and armed state unknown until the next HEARTBEAT

    def _stored(self, mtype: str, t_received: float, rebooted: bool) -> str | None:
        self.received[mtype] += 1
        if self._fuse(t_received):
            return "state"
        return "reboot" if rebooted else None

    def _heartbeat(self, msg: MAVMessage, t: float) -> str:
        self.received["HEARTBEAT"] += 1
        self.status = VehicleStatus(
            system=msg.get_srcSystem(),
            component=msg.get_srcComponent(),
            vehicle_type=int(msg.type),
            autopilot=int(msg.autopilot),
            custom_mode=int(msg.custom_mode),
            armed=bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
            system_status=int(msg.system_status),
            t=t,
        )
        return "status"

    def _home(self, msg: MAVMessage) -> str | None:
        lat, lon = msg.latitude * 1e-7, msg.longitude * 1e-7
        if not (_finite(lat, lon) and -90 < lat < 90 and -180 <= lon <= 180) or (
            msg.latitude == 0 and msg.longitude == 0
        ):
            self.reject("absurd HOME_POSITION")
            return None
        self.received["HOME_POSITION"] += 1
        if self.origin_source == "mission":
            return None
        if self.frame is not None and (lat, lon) == (self.frame.lat0_deg, self.frame.lon0_deg):
            return None
        try:
            self.set_origin(lat, lon, "home")
        except MissionError:
            self.reject("absurd HOME_POSITION")
            return None
        return "home"

    def _attitude(self, msg: MAVMessage, boot_ms: int, t_received: float) -> str | None:
        yaw, r = float(msg.yaw), float(msg.yawspeed)
        if not _finite(yaw, r, float(msg.roll), float(msg.pitch)):
            self.reject("non-finite ATTITUDE")
            return None
        if abs(yaw) > 2 * math.pi + 1e-3 or abs(r) > self.limits.max_yaw_rate_rad_s:
            self.reject("absurd ATTITUDE")
            return None
        t, rebooted = self._place("ATTITUDE", boot_ms, t_received)
        if t is None:
            return "reboot" if rebooted else None
        self._att = _Attitude(t, boot_ms, math.remainder(yaw, 2 * math.pi), r)
        return self._stored("ATTITUDE", t_received, rebooted)

    def _global_position(self, msg: MAVMessage, boot_ms: int, t_received: float) -> str | None:
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        vn, ve = msg.vx * 0.01, msg.vy * 0.01
        if msg.lat == 0 and msg.lon == 0:
            self.reject("no position GLOBAL_POSITION_INT")
            return None
        if not (-90.0 < lat < 90.0 and -180.0 <= lon <= 180.0):
            self.reject("absurd GLOBAL_POSITION_INT")
            return None
        if math.hypot(vn, ve) > self.limits.max_speed_m_s:
            self.reject("absurd GLOBAL_POSITION_INT")
            return None
        if self.frame is None:
            self.reject("no origin yet")
            return None
        x, y = self.frame.to_local(lat, lon)
        if not _finite(x, y) or math.hypot(x, y) > self.limits.max_range_m:
            # a real fix, only far from the origin (a vehicle elsewhere than the mission):
            # kept, with its great-circle distance, so the daemon can say so (issue 14, item 2)
            self.far_fix = FarFix(
                lat, lon, great_circle_m(self.frame.lat0_deg, self.frame.lon0_deg, lat, lon)
            )
            self.reject("absurd GLOBAL_POSITION_INT")
            return None
        self.far_fix = None
        t, rebooted = self._place("GLOBAL_POSITION_INT", boot_ms, t_received)
        if t is None:
            return "reboot" if rebooted else None
        fix = _Position(t, boot_ms, float(x), float(y), vn, ve)
        if not self._in_gate(fix):
            self.reject("position jump GLOBAL_POSITION_INT")
            return "reboot" if rebooted else None
        self._pos = fix
        self._gate.append(fix)
        return self._stored("GLOBAL_POSITION_INT", t_received, rebooted)

    def _in_gate(self, fix: _Position) -> bool:
        """The fix against the predictions from the last good ones (:func:`position_gate_m`).

        It passes when it is within the gate of any of the last ``GATE_REFERENCES`` good fixes,
        so one bad fix that slipped through (after an outage, when the gate is wide) does not
        become the only reference and lock the genuine ones out.
        """
        if not self._gate:
            return True
        for ref in self._gate:
            dt = fix.t - ref.t
            px, py = ref.x + ref.vn * max(dt, 0.0), ref.y + ref.ve * max(dt, 0.0)
            gate = position_gate_m(self.limits, math.hypot(ref.vn, ref.ve), abs(dt))
            if math.hypot(fix.x - px, fix.y - py) <= gate:
                return True
        return False

    def _local_velocity(self, msg: MAVMessage, boot_ms: int, t_received: float) -> str | None:
        vn, ve = float(msg.vx), float(msg.vy)
        if not _finite(vn, ve, float(msg.x), float(msg.y), float(msg.vz)):
            self.reject("non-finite LOCAL_POSITION_NED")
            return None
        if math.hypot(vn, ve) > self.limits.max_speed_m_s:
            self.reject("absurd LOCAL_POSITION_NED")
            return None
        t, rebooted = self._place("LOCAL_POSITION_NED", boot_ms, t_received)
        if t is None:
            return "reboot" if rebooted else None
        self._vel = _Velocity(t, boot_ms, vn, ve)
        return self._stored("LOCAL_POSITION_NED", t_received, rebooted)

    def _fuse(self, t_received: float) -> bool:
        """Refer the inputs to the newest sample time; refuse to carry any beyond the timeout."""
        att, pos, vel = self._att, self._pos, self._vel
        if att is None or pos is None:
            return False
        vn, ve = pos.vn, pos.ve
        if vel is not None and abs(vel.t - pos.t) <= VELOCITY_MATCH_S:
            vn, ve = vel.vn, vel.ve
        t_ref = max(att.t, pos.t)
        if t_ref - att.t > self.timeout or t_ref - pos.t > self.timeout:
            return False  # one stream is lost: never dead-reckon it (issue 11, item 1)
        psi = math.remainder(att.psi + att.r * (t_ref - att.t), 2 * math.pi)
        x = pos.x + vn * (t_ref - pos.t)
        y = pos.y + ve * (t_ref - pos.t)
        c, s = math.cos(psi), math.sin(psi)
        self.state = VehicleState(
            state=VesselState(x, y, psi, c * vn + s * ve, -s * vn + c * ve, att.r),
            t=t_ref,
            time_boot_ms=max(att.boot_ms, pos.boot_ms),
            t_received=t_received,
        )
        return True

    def summary(self) -> dict[str, Any]:
        return {
            "vehicle": (self.target_system, self.target_component),
            "received": dict(self.received),
            "rejected": dict(self.rejected),
            "reboots": self.reboots,
            "clock_events": dict(self.clock_events),
        }
