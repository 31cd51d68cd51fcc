"""A fake vehicle on fake time: ArduPilot-like telemetry frames as bytes, for Telemetry tests.

The boat turns on a circle; ATTITUDE, GLOBAL_POSITION_INT and LOCAL_POSITION_NED go out at
``rate_hz`` each (staggered), HEARTBEAT at 1 Hz. Frames are packed by pymavlink and delivered
through a pymavlink parser, so they arrive exactly as from a link.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from usv_companion.mavlink.link import mavlink2
from usv_companion.mavlink.telemetry import Telemetry
from usv_companion.mission.geodesy import LocalFrame

ORIGIN = (63.4389, 10.3990)
FRAME = LocalFrame(*ORIGIN)
LATENCY_S = 0.004  # transport delay of every frame (s)


class _Sink:
    def __init__(self) -> None:
        self.buf = b""

    def write(self, b: bytes) -> None:
        self.buf += b


def pack(msg: mavlink2.MAVLink_message, sysid: int = 1, compid: int = 1) -> bytes:
    sink = _Sink()
    mavlink2.MAVLink(sink, sysid, compid).send(msg)
    return sink.buf


@dataclass
class Vehicle:
    """The genuine vehicle: its boot instant on our clock and its motion."""

    boot_at: float = -200.0  # our time when the vehicle booted (s): 200 s of uptime at t = 0
    rate_hz: float = 20.0
    speed_m_s: float = 1.5
    yaw_rate: float = 0.3  # rad/s
    armed: bool = True
    mode: int = 0  # MANUAL

    def boot_ms(self, t: float) -> int:
        return round(1e3 * (t - self.boot_at))

    def pose(self, t: float) -> tuple[float, float, float, float, float]:
        """(x, y, psi, v_n, v_e) at our time t: a circle through the origin."""
        psi = self.yaw_rate * t
        rad = self.speed_m_s / self.yaw_rate
        x, y = rad * math.sin(psi), rad * (1 - math.cos(psi))
        return x, y, psi, self.speed_m_s * math.cos(psi), self.speed_m_s * math.sin(psi)

    def message(self, kind: str, t: float) -> mavlink2.MAVLink_message:
        ms = self.boot_ms(t)
        x, y, psi, vn, ve = self.pose(t)
        if kind == "ATTITUDE":
            yaw = math.remainder(psi, 2 * math.pi)
            return mavlink2.MAVLink_attitude_message(ms, 0.0, 0.0, yaw, 0.0, 0.0, self.yaw_rate)
        if kind == "GLOBAL_POSITION_INT":
            lat, lon = FRAME.to_global(x, y)
            return mavlink2.MAVLink_global_position_int_message(
                ms, round(lat * 1e7), round(lon * 1e7), 0, 0, round(vn * 100), round(ve * 100),
                0, round(math.degrees(psi) * 100) % 36000,
            )  # fmt: skip
        if kind == "LOCAL_POSITION_NED":
            return mavlink2.MAVLink_local_position_ned_message(ms, x, y, 0.0, vn, ve, 0.0)
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        return mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_SURFACE_BOAT, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
            self.mode, mavlink2.MAV_STATE_ACTIVE, 3,
        )  # fmt: skip

    def schedule(self, t0: float, t1: float) -> Iterator[tuple[float, str]]:
        """(send time, kind) of every frame in [t0, t1), in time order."""
        period = 1.0 / self.rate_hz
        events: list[tuple[float, str]] = []
        kinds = ("ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")
        for i, kind in enumerate(kinds):
            k = math.ceil((t0 - i * period / 3) / period - 1e-9)
            while (t := k * period + i * period / 3) < t1:
                events.append((t, kind))
                k += 1
        k = math.ceil(t0 - 0.5 - 1e-9)
        while (t := k + 0.5) < t1:
            events.append((t, "HEARTBEAT"))
            k += 1
        yield from sorted(events)


class Receiver:
    """Parses bytes as the link does and hands every message to the Telemetry."""

    def __init__(self, tel: Telemetry) -> None:
        self.tel = tel
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.kinds: list[str | None] = []

    def deliver(self, data: bytes, t: float) -> list[object]:
        msgs = self.parser.parse_buffer(data) or []
        for m in msgs:
            if self.tel.accept(m):
                self.kinds.append(self.tel.update(m, t))
        return msgs


def run_genuine(
    rx: Receiver, vehicle: Vehicle, t0: float, t1: float, drop: frozenset[str] = frozenset()
) -> None:
    """Deliver the genuine vehicle's frames sent in [t0, t1), leaving out the ``drop`` kinds."""
    for t, kind in vehicle.schedule(t0, t1):
        if kind not in drop:
            rx.deliver(pack(vehicle.message(kind, t)), t + LATENCY_S)


def fresh_at(tel: Telemetry, now: float, timeout: float = 0.5) -> bool:
    age = tel.age(now)
    return tel.stale_input(now, timeout) is None and age is not None and age <= timeout


def first_fresh(
    rx: Receiver, vehicle: Vehicle, t0: float, t1: float, step: float = 0.002
) -> float | None:
    """Run the genuine vehicle from t0; the first instant (checked every ``step``) at which the
    telemetry is fresh, or None before t1."""
    frames = list(vehicle.schedule(t0, t1))
    i = 0
    n = math.ceil((t1 - t0) / step)
    for k in range(n + 1):
        now = t0 + k * step
        while i < len(frames) and frames[i][0] + LATENCY_S <= now:
            t, kind = frames[i]
            rx.deliver(pack(vehicle.message(kind, t)), t + LATENCY_S)
            i += 1
        if fresh_at(rx.tel, now):
            return now
    return None
