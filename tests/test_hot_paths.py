"""The per-tick and per-message shortcuts of issue 10 decide what the long ways decide.

Each shortcut is checked against the path it stands in for, on the same inputs: the clock's
fast placement against :meth:`VehicleClock.place`, the fused state made when read against one
read after every message, the encoder's kept thrust against the allocation's, the link's parse
loop against pymavlink's ``parse_buffer``.
"""

from __future__ import annotations

import random

import pytest

from usv_companion.mavlink.link import Link, _new_parser, mavlink2, parse_endpoint
from usv_companion.mavlink.setpoints import SetpointEncoder, mode_name
from usv_companion.mavlink.telemetry import Telemetry, VehicleClock
from usv_companion.vessel import ARDUPILOT_MOTORBOAT, CYBERSHIP2_PAPER, OTTER


def _samples(seed: int, n: int) -> list[tuple[str, int, float]]:
    """(type, time_boot_ms, t_received): mostly in order at 50 Hz with a little delay, with
    out-of-order, late, future-stamped and rebooted stretches."""
    rng = random.Random(seed)
    out = []
    boot, t = 5_000, 100.0
    types = ("ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")
    for _ in range(n):
        boot += 20
        t += 0.02
        kind = rng.random()
        ms, rx = boot, t + rng.uniform(0.0, 0.01)
        if kind < 0.05:
            ms = boot - rng.randint(1, 200)  # out of order
        elif kind < 0.08:
            rx += rng.uniform(0.3, 2.0)  # late
        elif kind < 0.11:
            ms = boot + rng.randint(100, 5_000)  # future stamp
        elif kind < 0.115:
            boot = rng.randint(0, 1_000)  # reboot: the stamps start again
            ms = boot
        out.append((rng.choice(types), ms, rx))
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_fast_placement_places_and_refuses_as_place_does(seed: int) -> None:
    """``accept_fast`` then ``place`` (what the telemetry does) against ``place`` alone: the
    same instant or rejection for every sample, and the same time base after each."""
    slow, fast = VehicleClock(late_s=1.0), VehicleClock(late_s=1.0)
    taken = 0
    for mtype, ms, rx in _samples(seed, 3000):
        want = slow.place(mtype, ms, rx)
        got_t = fast.accept_fast(mtype, ms, rx)
        if got_t is None:
            got = fast.place(mtype, ms, rx)
        else:
            taken += 1
            assert want.event is None and want.reason is None
            got = want._replace(t=got_t)
        assert got == want
        assert slow.ready == fast.ready
        if slow.ready:
            assert fast.offset == slow.offset
            assert fast._base is not None and slow._base is not None
            assert fast._base.last_ms == slow._base.last_ms
            assert fast._base.accepted == slow._base.accepted
            assert fast._base.last_rx == slow._base.last_rx
    assert taken > 2000  # the shortcut took the usual case


def _msgs(k: int) -> list[mavlink2.MAVLink_message]:
    src = mavlink2.MAVLink(None, 1, 1)
    ms = 1000 + 20 * k
    frames = [
        src.attitude_encode(ms, 0.0, 0.0, 0.3 + 0.01 * k, 0.0, 0.0, 0.05).pack(src),
        src.global_position_int_encode(
            ms, 634389000 + 3 * k, 103990000 + k, 0, 0, 250, -30, 0, 0
        ).pack(src),
        src.local_position_ned_encode(ms, 1.0, 2.0, 0.0, 2.5, -0.3, 0.0).pack(src),
    ]
    rx = _new_parser(255, 191)
    return [m for f in frames for m in rx.parse_buffer(f)]


def test_the_fused_state_read_late_is_the_one_read_at_once() -> None:
    """A state read only now and then is the one read after every message; when the last
    message cannot fuse (its stream stalled), the earlier fused state stays."""
    eager, lazy = (Telemetry((63.4389, 10.3990), 1, 1, vessel=CYBERSHIP2_PAPER) for _ in "ab")
    for k in range(60):
        for i, msg in enumerate(_msgs(k)):
            t = 1.0 + 0.02 * k + 0.001 * i
            assert eager.update(msg, t) == lazy.update(msg, t)
            assert eager.state is not None or k == 0
        if k % 7 == 0:
            assert lazy.state == eager.state
    assert lazy.state == eager.state
    before = eager.state
    att = _msgs(200)[0]  # attitude only, 3.2 s on: position is beyond the timeout
    assert eager.update(att, 5.0) == lazy.update(att, 5.0) is None
    assert lazy.state == eager.state == before


@pytest.mark.parametrize("vessel", [CYBERSHIP2_PAPER, OTTER, ARDUPILOT_MOTORBOAT])
@pytest.mark.parametrize("output", ["manual-rc", "manual-control"])
def test_the_kept_thrust_of_a_pwm_pair_is_the_allocations(vessel: object, output: str) -> None:
    """The thrust the encoder returns, kept per PWM pair, is what Rover's chain gives for that
    pair, for the dead zones and steering type in force when it is asked (they change after
    start-up); a rudder hull's depends on the speed and is not kept."""
    rng = random.Random(7)
    enc = SetpointEncoder(output, vessel, 1, 1)  # type: ignore[arg-type]
    full_u, full_r = vessel.full_scale_tau_u, vessel.full_scale_tau_r  # type: ignore[attr-defined]
    for i in range(600):
        if i == 300:
            enc.dead_zones = (30, 20)
        if i == 450:
            enc.pilot_steer_type = 1
        # few distinct pairs, so that most are kept ones
        tau_u = full_u * rng.choice([-0.3, 0.2, 0.5, 0.51, 1.2])
        tau_r = full_r * rng.choice([-0.7, -0.01, 0.0, 0.3])
        u = rng.uniform(0.0, 3.0)
        sp = enc.command(tau_u, tau_r, 1.0, 0.0, 0, u=u)
        fresh = SetpointEncoder(output, vessel, 1, 1, enc.pilot_steer_type)  # type: ignore[arg-type]
        fresh.dead_zones = enc.dead_zones
        if output == "manual-rc":
            steer, thr = sp.msg.chan1_raw, sp.msg.chan3_raw
        else:
            from usv_companion import allocation

            steer = allocation.manual_control_to_pwm(sp.msg.y)
            thr = allocation.manual_control_to_pwm(sp.msg.z)
        want = fresh._rover_manual_tau(steer, thr, u)
        assert (sp.tau_u, sp.tau_r) == (want.tau_u, want.tau_r)
    kept = len(enc._tau_cache)
    assert (kept == 0) if vessel is ARDUPILOT_MOTORBOAT else (0 < kept < 600)
    # the same pairs asked again after the vehicle's dead zones and steering type are known
    enc = SetpointEncoder(output, vessel, 1, 1)  # type: ignore[arg-type]
    pairs = [(1500, 1500), (1510, 1490), (1480, 1520), (1700, 1400), (1000, 2000)]
    for dead_zones, steer_type in (((0, 0), 0), ((30, 20), 0), ((30, 20), 1)):
        enc.dead_zones, enc.pilot_steer_type = dead_zones, steer_type
        fresh = SetpointEncoder(output, vessel, 1, 1, steer_type)  # type: ignore[arg-type]
        fresh.dead_zones = dead_zones
        for steer, thr in pairs:
            assert enc._manual_tau(steer, thr, 1.0) == fresh._rover_manual_tau(steer, thr, 1.0)


def test_mode_name_names_known_and_unknown_modes() -> None:
    assert mode_name(mavlink2.ROVER_MODE_MANUAL) == "MANUAL"
    assert mode_name(99) == "mode 99"


def _datagrams() -> list[bytes]:
    src = mavlink2.MAVLink(None, 1, 1)

    def f(i: int) -> bytes:
        return bytes(src.named_value_float_encode(i, b"x", float(i)).pack(src))

    one, two, three = f(1), f(2), f(3)
    return [
        one,
        one + two + three,
        one + two[:7],  # a partial frame left over
        b"\x00\x01garbage" + three,
        two + b"\x13\x37",
        b"",
        b"\xfd",
    ]


def test_the_links_parse_loop_gives_what_parse_buffer_gives() -> None:
    """Link._parse stops one parse_char early when nothing is left; the messages, and what
    the parser keeps of the datagram, are pymavlink's parse_buffer's."""
    link = Link(parse_endpoint("udpin:127.0.0.1:0"), 255, 191, lambda m, t: None)
    for data in _datagrams():
        ours, theirs = _new_parser(255, 191), _new_parser(255, 191)
        got = link._parse(ours, data)
        want = theirs.parse_buffer(data) or []
        assert [(m.get_type(), bytes(m.get_msgbuf())) for m in got] == [
            (m.get_type(), bytes(m.get_msgbuf())) for m in want
        ]
        assert ours.buf_len() == theirs.buf_len()
        assert ours.total_bytes_received == theirs.total_bytes_received
        assert ours.total_packets_received == theirs.total_packets_received
        assert ours.total_receive_errors == theirs.total_receive_errors
