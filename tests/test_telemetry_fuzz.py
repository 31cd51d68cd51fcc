"""Fuzz (issue 11): hostile MAVLink streams into Telemetry, on fake time, through pymavlink.

A genuine vehicle runs for 2 s; then, for every frame slot of a flood, hypothesis picks what
goes on the wire: the genuine frame, nothing, the frame truncated, with a broken CRC, with a
random message id, with a poisoned field (NaN, inf, huge), with a shifted time stamp (alone or
in a consistent run), from a foreign sysid, or garbage. Then the genuine vehicle resumes.

Asserted throughout: the fused state is finite; ``stale_input`` names an input whenever no
frame that could carry it has arrived within the timeout (an oracle that needs no knowledge of
the implementation: no input can be fresher than its newest arrival). After the flood: fresh
again within 1 s of simulated time.
"""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.telemetry_sim import LATENCY_S, ORIGIN, Receiver, Vehicle, fresh_at, pack
from usv_companion.mavlink.telemetry import Telemetry
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER

TIMEOUT = 0.5  # s
CARRIES = {  # which inputs a frame of each type could refresh
    "ATTITUDE": ("ATTITUDE",),
    "GLOBAL_POSITION_INT": ("GLOBAL_POSITION_INT", "velocity"),
    "LOCAL_POSITION_NED": ("velocity",),
}
POISON = [math.nan, math.inf, -math.inf, 1e30, -1e30, 3e38]
SHIFTS_MS = [-60_000, -6000, -700, -30, 30, 120, 700, 4900, 60_000]
FIELDS = {
    "ATTITUDE": ["yaw", "yawspeed", "roll", "pitch"],
    "GLOBAL_POSITION_INT": ["lat", "lon", "vx", "vy"],
    "LOCAL_POSITION_NED": ["vx", "vy", "x", "vz"],
}
INT_POISON = [2**31 - 1, -(2**31), 900_000_000, -900_000_000, 0]
INT16_POISON = [32767, -32768, 3100]

op = st.one_of(
    st.just(("genuine",)),
    st.just(("drop",)),
    st.tuples(st.just("truncate"), st.integers(1, 40)),
    st.tuples(st.just("crc"), st.integers(0, 255)),
    st.tuples(st.just("msgid"), st.integers(0, 2**24 - 1)),
    st.tuples(st.just("poison"), st.integers(0, 3), st.integers(0, 100)),
    st.tuples(st.just("shift"), st.sampled_from(SHIFTS_MS)),
    st.tuples(st.just("run"), st.sampled_from(SHIFTS_MS), st.integers(2, 25)),
    st.tuples(st.just("foreign"), st.integers(2, 255)),
    st.tuples(st.just("garbage"), st.binary(min_size=1, max_size=60)),
)


def _poison(msg: object, kind: str, which: int, pick: int) -> None:
    name = FIELDS[kind][which]
    if kind == "GLOBAL_POSITION_INT":
        values = INT_POISON if name in ("lat", "lon") else INT16_POISON
        setattr(msg, name, values[pick % len(values)])
    else:
        setattr(msg, name, POISON[pick % len(POISON)])


def _wire(v: Vehicle, kind: str, t: float, o: tuple, run_shift: int | None) -> list[bytes]:
    msg = v.message(kind, t)
    shift = run_shift
    if o[0] == "shift":
        shift = o[1]
    if shift is not None and kind != "HEARTBEAT":
        msg.time_boot_ms = min(max(v.boot_ms(t) + shift, 0), 2**32 - 1)
    if o[0] == "poison" and kind != "HEARTBEAT":
        _poison(msg, kind, o[1], o[2])
    if o[0] == "foreign":
        if kind == "GLOBAL_POSITION_INT":
            msg.lat += 10_000_000
        return [pack(msg, sysid=o[1])]
    data = bytearray(pack(msg))
    if o[0] == "truncate":
        return [bytes(data[: min(o[1], len(data) - 1)])]
    if o[0] == "crc":
        data[-1] ^= o[1] or 1
    if o[0] == "msgid":  # MAVLink 2: the 24-bit id at bytes 7..9; the CRC then fails
        data[7:10] = o[1].to_bytes(3, "little")
    if o[0] == "garbage":
        return [bytes(data), o[1]]
    return [bytes(data)]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ops=st.lists(op, min_size=1, max_size=100),
    vessel=st.sampled_from([None, OTTER, CYBERSHIP2_PAPER]),
    rate_hz=st.sampled_from([10.0, 20.0, 50.0]),
)
def test_no_flood_makes_the_state_non_finite_or_fresh_when_stale_and_it_recovers(
    ops: list[tuple], vessel: object, rate_hz: float
) -> None:
    v = Vehicle(rate_hz=rate_hz)
    tel = Telemetry(origin=ORIGIN, vessel=vessel, timeout=TIMEOUT)  # type: ignore[arg-type]
    rx = Receiver(tel)
    newest: dict[str, float] = {}  # input -> newest arrival of a frame that could carry it

    def check(now: float) -> None:
        s = tel.state
        if s is not None:
            assert all(math.isfinite(x) for x in (*s.state.as_tuple(), s.t)), s
        for name in ("ATTITUDE", "GLOBAL_POSITION_INT", "velocity"):
            if now - newest.get(name, -math.inf) > TIMEOUT:
                assert tel.stale_input(now, TIMEOUT) is not None, (name, now, newest)

    def send(chunks: list[bytes], t_rx: float) -> None:
        for chunk in chunks:
            for m in rx.deliver(chunk, t_rx):
                kind = m.get_type()
                if kind in CARRIES and m.get_srcSystem() == 1:
                    for name in CARRIES[kind]:
                        newest[name] = t_rx
        check(t_rx)
        check(t_rx + 0.01)

    rx.deliver(pack(v.message("HEARTBEAT", -2.01)), -2.01)
    t_end = -2.0
    for t, kind in v.schedule(-2.0, 0.0):
        send([pack(v.message(kind, t))], t + LATENCY_S)
    # the flood: one op per frame slot
    slots = list(v.schedule(0.0, 1e3))
    run_shift: int | None = None
    run_left = 0
    i = 0
    for o in ops:
        t, kind = slots[i]
        i += 1
        if o[0] == "run":
            run_shift, run_left = o[1], o[2]
        if o[0] == "drop":
            check(t + LATENCY_S)
            continue
        send(_wire(v, kind, t, o, run_shift if run_left > 0 else None), t + LATENCY_S)
        run_left -= 1
        t_end = t
    # genuine frames resume
    resume = slots[i][0]
    rx.parser = type(rx.parser)(None)  # a truncated frame must not swallow the next one
    rx.parser.robust_parsing = True
    fresh_since: float | None = None
    for t, kind in v.schedule(resume, resume + 2.0):
        send([pack(v.message(kind, t))], t + LATENCY_S)
        now = t + LATENCY_S
        if fresh_at(tel, now, TIMEOUT):
            fresh_since = now if fresh_since is None else fresh_since
        elif now - resume > 1.0:
            raise AssertionError(
                f"stale {now - resume:.3f} s after the flood ({tel.stale_input(now, TIMEOUT)}); "
                f"rejected {dict(tel.rejected)}, flood ended {t_end:.3f}"
            )
    assert fresh_since is not None and fresh_since - resume <= 1.0
