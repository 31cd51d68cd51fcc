"""Fuzz (issue 11, in the suite): hostile MAVLink streams into the running daemon, on fake time.

The real :class:`usv_companion.daemon.Daemon` runs in process on a
:class:`usv_companion.clock.FakeClock` against :class:`tests.support.fake_vehicle.FakeVehicle`
(real MAVLink bytes both ways), so the telemetry, the engagement state machine, the control law
and the set-point encoder are all the real ones. Once it is engaged, every frame the vehicle
sends passes a ``tamper`` hook, and hypothesis picks, for each frame slot, what goes on the wire:

* the genuine frame alone, or nothing (lost), or a stream paused for a while;
* the genuine frame plus a forged one, before or after it: a truncated copy, a broken CRC, a
  random message id, a poisoned field (NaN, inf, huge), a shifted time stamp (past or future,
  alone or in a consistent run), a foreign sysid, garbage, or a duplicate.

Forged frames travel with the genuine frame of their slot (never in place of it, never while
their stream is paused), and the daemon places every sample at or before its arrival, so no
input can be fresher in the daemon than the newest *genuine* frame that could carry it. That
is the oracle, computed from what the vehicle actually sent and needing no knowledge of the
implementation. Asserted over every example:

1. every set-point the vehicle receives is finite and in range (RC PWM in [1000, 2000], or
   0 = release on both channels, other channels UINT16_MAX; MANUAL_CONTROL axes in +-1000 or
   INT16_MAX = release; GUIDED targets finite with |r_d| <= guided_max_yaw_rate);
2. no steering set-point goes out while any input is stale: at each one, every input's age
   from the genuine frames is within the telemetry timeout;
3. steering resumes within 1 s of simulated time once only genuine frames flow again.

Also here, on the same rig: neutral within the timeout when ticks start late (the fake clock's
``lateness``), which the relay test over UDP found (issue 11, item 9).
"""

from __future__ import annotations

import math
import random
from typing import Any

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from tests.support.companion import CASE2
from tests.support.fake_rig import FakeRig, run_fake
from tests.support.fake_vehicle import VEHICLE_COMPID, VEHICLE_SYSID, Seen, _Capture, _parser
from usv_companion.mavlink.link import MAVMessage, mavlink2
from usv_companion.mavlink.setpoints import INT16_MAX, UINT16_MAX

TIMEOUT = 0.5  # s, the default --telemetry-timeout
R_MAX = 1.0  # rad/s, the default --guided-max-yaw-rate
RESUME_S = 1.0  # steering again within this long after the flood (s)
TELEMETRY = ("ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")
CARRIES = {  # input -> the frame types that could refresh it (telemetry.input_ages)
    "ATTITUDE": ("ATTITUDE",),
    "GLOBAL_POSITION_INT": ("GLOBAL_POSITION_INT",),
    "velocity": ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
}
PAUSES = (("ATTITUDE",), ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"), TELEMETRY)
POISON = [math.nan, math.inf, -math.inf, 1e30, -1e30, 3e38]
INT_POISON = [2**31 - 1, -(2**31), 900_000_000, -900_000_000, 0]
INT16_POISON = [32767, -32768, 3100]
FIELDS = {
    "ATTITUDE": ["yaw", "yawspeed", "roll", "pitch"],
    "GLOBAL_POSITION_INT": ["lat", "lon", "vx", "vy"],
    "LOCAL_POSITION_NED": ["vx", "vy", "x", "vz"],
}
SHIFTS_MS = [-60_000, -6000, -700, -30, 30, 120, 700, 4900, 60_000]

before = st.booleans()
op = st.one_of(
    st.just(("genuine",)),
    st.just(("drop",)),
    st.tuples(st.just("pause"), st.integers(0, len(PAUSES) - 1), st.floats(0.1, 1.2)),
    st.tuples(st.just("truncate"), st.integers(1, 40), before),
    st.tuples(st.just("crc"), st.integers(1, 255), before),
    st.tuples(st.just("msgid"), st.integers(0, 2**24 - 1), before),
    st.tuples(st.just("poison"), st.integers(0, 3), st.integers(0, 100), before),
    st.tuples(st.just("shift"), st.sampled_from(SHIFTS_MS), before),
    st.tuples(st.just("run"), st.sampled_from(SHIFTS_MS), st.integers(2, 25)),
    st.tuples(st.just("foreign"), st.integers(2, 255), before),
    st.tuples(st.just("garbage"), st.binary(min_size=1, max_size=60)),
    st.just(("dup",)),
)


def _pack(msg: MAVMessage, sysid: int = VEHICLE_SYSID) -> bytes:
    out = _Capture()
    mavlink2.MAVLink(out, sysid, VEHICLE_COMPID).send(msg)
    return out.data


def _copy(data: bytes) -> MAVMessage:
    """A fresh message object from the genuine bytes (the genuine one is kept as sent)."""
    msgs = _parser().parse_buffer(data) or []
    assert len(msgs) == 1
    return msgs[0]


def _poison(msg: Any, kind: str, which: int, pick: int) -> None:
    name = FIELDS[kind][which]
    if kind == "GLOBAL_POSITION_INT":
        values = INT_POISON if name in ("lat", "lon") else INT16_POISON
        setattr(msg, name, values[pick % len(values)])
    else:
        setattr(msg, name, POISON[pick % len(POISON)])


def _shifted(data: bytes, shift_ms: int) -> bytes:
    msg = _copy(data)
    msg.time_boot_ms = min(max(int(msg.time_boot_ms) + shift_ms, 0), 2**32 - 1)
    return _pack(msg)


class Flood:
    """The ``tamper`` hook: one op per genuine frame slot, then genuine frames only."""

    def __init__(self, rig: FakeRig, ops: list[tuple]) -> None:
        self.rig = rig
        self.ops = list(ops)
        self.paused: dict[str, float] = {}  # frame type -> fake time its pause ends
        self.run_shift = 0
        self.run_left = 0
        self.t_end: float | None = None  # when the last op was used

    @property
    def over(self) -> bool:
        return not self.ops and all(t <= self.rig.clock.now() for t in self.paused.values())

    def __call__(self, msg: MAVMessage, data: bytes) -> list[bytes]:
        now = self.rig.clock.now()
        kind = msg.get_type()
        if self.paused.get(kind, -math.inf) > now:
            return []  # the stream is lost, and nothing forged stands in for it
        if not self.ops:
            if self.t_end is None:
                self.t_end = now
            return [data]
        o = self.ops.pop(0)
        telemetry = kind in TELEMETRY
        extra: list[bytes] = []
        if self.run_left > 0 and telemetry:
            self.run_left -= 1
            extra.append(_shifted(data, self.run_shift))
        name = o[0]
        if name == "drop":
            return []
        if name == "pause":
            for k in PAUSES[o[1]]:
                self.paused[k] = now + o[2]
            return [] if kind in PAUSES[o[1]] else [data, *extra]
        if name == "run":
            self.run_shift, self.run_left = o[1], o[2]
        first = False
        if name == "truncate":
            extra.append(data[: min(o[1], len(data) - 1)])
            first = o[2]
        elif name == "crc":
            bad = bytearray(data)
            bad[-1] ^= o[1]
            extra.append(bytes(bad))
            first = o[2]
        elif name == "msgid":  # MAVLink 2: the 24-bit id at bytes 7..9; the CRC then fails
            bad = bytearray(data)
            bad[7:10] = o[1].to_bytes(3, "little")
            extra.append(bytes(bad))
            first = o[2]
        elif name == "poison" and telemetry:
            forged = _copy(data)
            _poison(forged, kind, o[1], o[2])
            extra.append(_pack(forged))
            first = o[3]
        elif name == "shift" and telemetry:
            extra.append(_shifted(data, o[1]))
            first = o[2]
        elif name == "foreign":
            forged = _copy(data)
            if kind == "GLOBAL_POSITION_INT":
                forged.lat += 10_000_000
            extra.append(_pack(forged, sysid=o[1]))
            first = o[2]
        elif name == "garbage":
            extra.append(o[1])
        elif name == "dup":
            extra.append(data)
        return [*extra, data] if first else [data, *extra]


def _is_setpoint(m: Any) -> bool:
    return m.get_type() in (
        "RC_CHANNELS_OVERRIDE",
        "MANUAL_CONTROL",
        "SET_POSITION_TARGET_LOCAL_NED",
    )


def _check_range(m: Any) -> None:
    """Assertion 1: finite, and within what the encoder may send."""
    mtype = m.get_type()
    if mtype == "RC_CHANNELS_OVERRIDE":
        ch = [getattr(m, f"chan{i}_raw") for i in range(1, 9)]
        steer, thr = ch[0], ch[2]
        assert (steer, thr) == (0, 0) or (1000 <= steer <= 2000 and 1000 <= thr <= 2000), ch
        assert all(c == UINT16_MAX for i, c in enumerate(ch) if i not in (0, 2)), ch
    elif mtype == "MANUAL_CONTROL":
        assert (m.y, m.z) == (INT16_MAX, INT16_MAX) or (
            -1000 <= m.y <= 1000 and -1000 <= m.z <= 1000
        ), m
    else:
        values = [m.vx, m.vy, m.vz, m.yaw_rate, m.x, m.y, m.z]
        assert all(math.isfinite(v) for v in values), m
        assert abs(m.yaw_rate) <= R_MAX + 1e-6, m
        assert 0.0 <= m.vx <= 10.0, m


def _is_steering(m: Any) -> bool:
    mtype = m.get_type()
    if mtype == "RC_CHANNELS_OVERRIDE":
        return (m.chan1_raw, m.chan3_raw) not in ((0, 0), (1500, 1500))
    if mtype == "MANUAL_CONTROL":
        return (m.y, m.z) not in ((0, 0), (INT16_MAX, INT16_MAX))
    return (m.vx, m.yaw_rate) != (0.0, 0.0)


def _stale_input(sent: list[Seen], t: float) -> str | None:
    """The input whose newest genuine frame is older than TIMEOUT at t (the oracle)."""
    newest: dict[str, float] = {}
    for s in sent:
        if s.t > t:
            break
        newest[s.msg.get_type()] = s.t
    for name, kinds in CARRIES.items():
        age = t - max(newest.get(k, -math.inf) for k in kinds)
        if not age <= TIMEOUT + 1e-9:
            return f"{name} {age:.3f} s old"
    return None


@settings(
    max_examples=20,
    deadline=None,
    derandomize=True,  # reproducible in CI
    phases=[Phase.explicit, Phase.generate],  # no shrinking: an example costs ~1 s
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(
    ops=st.lists(op, min_size=1, max_size=120),
    output=st.sampled_from(["manual-rc", "manual-control", "guided-rate"]),
)
def test_no_flood_into_the_daemon_makes_a_bad_set_point_or_steers_on_stale_input(
    ops: list[tuple], output: str
) -> None:
    flood: Flood | None = None

    async def scenario(rig: FakeRig) -> None:
        nonlocal flood
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 0.5)
        flood = Flood(rig, ops)
        rig.vehicle.tamper = flood
        await rig.within(30.0, lambda: flood is not None and flood.over, "the end of the flood")
        t_clean = rig.clock.now()
        # 3: only genuine frames flow from here; steering within RESUME_S
        await rig.wait_for(
            lambda m: _is_setpoint(m) and _is_steering(m), RESUME_S, t_clean, "steering"
        )
        await rig.run_until(t_clean + RESUME_S)

    rig = run_fake(CASE2, scenario, auto_engage=True, output=output)
    sent = rig.vehicle.sent
    setpoints = [s for s in rig.vehicle.received if _is_setpoint(s.msg)]
    assert setpoints
    steering = 0
    for s in setpoints:
        _check_range(s.msg)  # 1
        if _is_steering(s.msg):
            steering += 1
            stale = _stale_input(sent, s.t)
            assert stale is None, f"steered at {s.t:.3f} with {stale}; log:\n{rig.log()[-3000:]}"
    assert steering > 0


def test_a_late_tick_still_sends_neutral_within_the_timeout() -> None:
    """Item 9 with a loaded loop, on fake time: some ticks start 18 ms late (the clock's
    ``lateness``). Looking only one tick ahead, the late tick after the last fresh one sent
    neutral after the timeout; the daemon also looks ahead by the recent worst lateness."""

    def late(deadline: float) -> float:  # a third of the wake-ups 18 ms late, seeded by time
        return 0.018 if random.Random(round(deadline * 1e4)).random() < 0.3 else 0.0

    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        rig.clock.lateness = late
        await rig.run_until(t0 + 1.0)
        vehicle = rig.vehicle
        gaps: list[float] = []
        for k in range(12):  # outages at different phases of the tick grid
            await rig.run_until(rig.clock.now() + 0.007 * k)
            t_cut = rig.clock.now()
            last = max(s.t for s in vehicle.sent if s.msg.get_type() == "ATTITUDE")
            vehicle.drop_types = {"ATTITUDE"}
            neutral = await rig.wait_for(
                lambda m: (
                    m.get_type() == "RC_CHANNELS_OVERRIDE"
                    and (m.chan1_raw, m.chan3_raw) == (1500, 1500)
                ),
                1.0,
                t_cut,
                "neutral set-point",
            )
            gaps.append(neutral.t - last)
            vehicle.drop_types = set()
            await rig.wait_for(
                lambda m: _is_setpoint(m) and _is_steering(m), 1.0, neutral.t, "steering"
            )
            await rig.run_until(rig.clock.now() + 0.5)
        assert max(gaps) <= 0.3 + 1e-9, gaps

    run_fake(CASE2, scenario, auto_engage=True, telemetry_timeout=0.3)
