"""Loopback fault injection between usv-sitl and the daemon (issue 11, items 1, 2 and 9).

Real processes over 127.0.0.1 UDP, with :class:`tests.support.mavrelay.MavRelay` between them
dropping one stream, delaying and duplicating every frame, and injecting stale and future
stamped frames. Every time is read at the relay (``time.monotonic``): when the last frame of a
stream went on to the daemon, when the daemon's set-points came back. The figures the issue's
closing note asks for are printed (``pytest -s``): the time from the last frame of a dropped
stream to the first neutral (median over the outages), and the recovery time after injection.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.support.companion import CASE2, Rig, companion_rig
from usv_companion.daemon.service import LATENESS_CAP_S
from usv_companion.mavlink.link import mavlink2
from usv_companion.mavlink.setpoints import is_neutral

pytestmark = [pytest.mark.loopback, pytest.mark.slow]

TIMEOUT_S = 0.5  # the default --telemetry-timeout
OUTAGE_S = 2.0  # how long a stream is dropped (s)
JITTER_S = 0.05  # scheduling slack of real processes on a loaded machine, per event (s)
POSITION = frozenset({"GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"})
ATTITUDE = frozenset({"ATTITUDE"})
Y_E_BOUND_M = 1.0  # |y_e| while telemetry is late and doubled, once on the line (m)


def is_override(m: Any) -> bool:
    return m.get_type() == "RC_CHANNELS_OVERRIDE"


def is_steering(m: Any) -> bool:
    return is_override(m) and (m.chan1_raw, m.chan3_raw) != (0, 0) and not is_neutral(m)


def _outage(rig: Rig, lost: frozenset[str], named: str) -> tuple[float, float]:
    """Drop ``lost`` for OUTAGE_S; (last frame -> first neutral, stream back -> steering)."""
    relay, daemon = rig.relay, rig.daemon
    mark = daemon.line_count()
    relay.drop_types = lost
    t_drop = time.monotonic()
    last = max(s.t for t in lost for s in relay.messages("forwarded", t))
    neutral = relay.wait_for(
        "to_vehicle", lambda m: is_override(m) and is_neutral(m), 2.0, last, "neutral"
    )
    _, line = daemon.wait_for_line("-> FAILSAFE: telemetry timeout", 2.0, start=mark)
    assert named in line, line
    # nothing steers while the stream is gone (set-points after the neutral, up to the return)
    rig.wait_until(t_drop + OUTAGE_S)
    during = relay.messages("to_vehicle", "RC_CHANNELS_OVERRIDE", after=neutral.t)
    assert during and not [s for s in during if is_steering(s.msg)]
    t_back = time.monotonic()
    relay.drop_types = frozenset()
    steer = relay.wait_for("to_vehicle", is_steering, 2.0, t_back, "steering again")
    daemon.wait_for_line("-> ENGAGED: telemetry back", 2.0, start=mark)
    return neutral.t - last, steer.t - t_back


def test_losing_one_stream_over_udp_sends_neutral_within_the_timeout_and_recovers() -> None:
    """Item 1 and 9 on real processes: ATTITUDE alone, then position alone, twice each."""
    with companion_rig(CASE2, "--auto-engage") as rig:
        t0 = rig.wait_engaged()
        rig.wait_until(t0 + 2.0)
        to_neutral: list[float] = []
        to_steer: list[float] = []
        for lost, named in [(ATTITUDE, "ATTITUDE"), (POSITION, "GLOBAL_POSITION_INT")] * 2:
            dt_neutral, dt_steer = _outage(rig, lost, named)
            to_neutral.append(dt_neutral)
            to_steer.append(dt_steer)
            rig.wait_until(time.monotonic() + 1.0)
        median = statistics.median(to_neutral)
        assert rig.daemon.terminate() == 0
        print("\n" + rig.daemon.stdout())  # the exit report: tick jitter, late ticks
        print(
            f"\nlast frame of the dropped stream -> first neutral: median {median:.3f} s, "
            f"range {min(to_neutral):.3f}-{max(to_neutral):.3f} s over {len(to_neutral)} "
            f"outages; stream back -> steering: max {max(to_steer):.3f} s"
        )
        # Over real processes the figure carries this machine's scheduling (the 0.5 s
        # guarantee itself is asserted on fake time, tests/test_daemon_failsafe.py and the
        # late-tick test of tests/test_daemon_fuzz.py): here every outage must fail safe
        # within the timeout plus one scheduling allowance, the median printed for the note.
        assert max(to_neutral) <= TIMEOUT_S + JITTER_S
        assert max(to_steer) <= 1.0


def stream_gap(rig: Rig, t0: float, t1: float) -> float:
    """The longest silence of any input's streams from the SITL, at the relay, in [t0, t1] (s).

    The host is shared: when the SITL itself stalls for about the timeout, FAILSAFE is the
    right answer, and a test of "no FAILSAFE" has to tell that from a daemon fault.
    """
    worst = 0.0
    for kinds in (("ATTITUDE",), ("GLOBAL_POSITION_INT",), tuple(POSITION)):
        t = sorted(
            s.t for k in kinds for s in rig.relay.messages("from_vehicle", k) if t0 <= s.t <= t1
        )
        if len(t) > 1:
            worst = max(worst, float(np.diff(t).max()))
    return worst


def _attitude_shifted(rig: Rig, shift_ms: int) -> Any:
    """The newest genuine ATTITUDE, stamped ``shift_ms`` off."""
    m = rig.relay.messages("from_vehicle", "ATTITUDE")[-1].msg
    return mavlink2.MAVLink_attitude_message(
        max(0, int(m.time_boot_ms) + shift_ms),
        m.roll,
        m.pitch,
        m.yaw,
        m.rollspeed,
        m.pitchspeed,
        m.yawspeed,
    )


def test_stale_and_future_frames_and_a_late_doubled_link_do_not_fail_safe(
    tmp_path: Path,
) -> None:
    """Item 2 on real processes: one ATTITUDE stamped 6 s in the past and one 4.9 s in the
    future are rejected, with no FAILSAFE and no clock reset; then every frame to the daemon
    100 ms late and twice: it still follows the line, with no FAILSAFE."""
    report_json = tmp_path / "report.json"
    with companion_rig(CASE2, "--auto-engage", "--report-json", str(report_json)) as rig:
        relay, daemon = rig.relay, rig.daemon
        t0 = rig.wait_engaged()
        rig.wait_until(t0 + 8.0)  # on the line
        mark = daemon.line_count()
        recovery: list[float] = []
        for shift_ms in (-6000, 4900):
            t_inj = relay.send_to_daemon(_attitude_shifted(rig, shift_ms))
            steer = relay.wait_for("to_vehicle", is_steering, 1.0, t_inj, "steering")
            recovery.append(steer.t - t_inj)
            rig.wait_until(t_inj + 1.5)
        t_inj_end = time.monotonic()
        log_after = daemon.log().splitlines()[mark:]
        assert not [ln for ln in log_after if "rebooted" in ln], "\n".join(log_after)
        gap = stream_gap(rig, t0, t_inj_end)
        if gap < TIMEOUT_S - 0.02 - LATENESS_CAP_S:  # else the SITL stalled: FAILSAFE is right
            assert not [ln for ln in log_after if "FAILSAFE" in ln], "\n".join(log_after)
        steering = [
            s
            for s in relay.messages("to_vehicle", "RC_CHANNELS_OVERRIDE", after=t_inj_end - 3.0)
            if is_steering(s.msg)
        ]
        assert len(steering) > 100  # ~50 Hz throughout
        # 100 ms late and doubled
        relay.delay_s, relay.duplicate = 0.1, True
        t_late = time.monotonic()
        rig.wait_until(t_late + 8.0)
        truth = rig.truth(after=t_late + 1.0)
        worst = float(np.abs(truth.y_e).max())
        log_after = daemon.log().splitlines()[mark:]
        gap_late = stream_gap(rig, t_late - 1.0, time.monotonic())
        if gap_late < TIMEOUT_S - 0.1 - 0.02 - LATENESS_CAP_S:  # the delay ages every sample
            assert not [ln for ln in log_after if "FAILSAFE" in ln], "\n".join(log_after)
            late = relay.messages("to_vehicle", "RC_CHANNELS_OVERRIDE", after=t_late + 1.0)
            assert late and all(is_steering(s.msg) for s in late[: len(late) - 1])
        assert daemon.terminate() == 0
    report = json.loads(report_json.read_text(encoding="utf-8"))
    rejected = report["rejected"]
    print(
        f"\ninjected ATTITUDE -6 s / +4.9 s -> next steering set-point: "
        f"{recovery[0] * 1e3:.1f} / {recovery[1] * 1e3:.1f} ms; rejected {rejected}; "
        f"max |y_e| with 100 ms delay + duplicates: {worst:.3f} m; longest SITL silence "
        f"{gap:.3f} s, {gap_late:.3f} s while delayed"
    )
    assert report["rejected_total"] >= 1
    assert rejected.get("time jump ATTITUDE", 0) >= 1  # the +4.9 s one
    # no clock reset: a reset would reject every genuine frame after it (2404 of each type in
    # 60 s, before the fix); only the two injected ones are rejected once the vehicle is known
    after_start = {k: v for k, v in rejected.items() if k != "before vehicle heartbeat"}
    assert sum(after_start.values()) <= 2, rejected
    if max(gap, gap_late) < TIMEOUT_S - 0.1 - 0.02 - LATENESS_CAP_S:
        assert "FAILSAFE" not in " ".join(report["transitions"])
    assert max(recovery) <= 0.1
    assert worst < Y_E_BOUND_M
