"""What ``run`` says while it waits, a far-away vehicle, joined STATUSTEXT, the exit report
printed once, and the wording of its messages (issue 14, items 2 and 12)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import zygote
from tests.support.fake_rig import FakeRig, run_fake
from usv_companion.daemon.statustext import StatusTextJoiner
from usv_companion.mavlink.link import mavlink2
from usv_companion.mission.geodesy import LocalFrame, great_circle_m

REPO = Path(__file__).resolve().parents[1]
CASE2 = REPO / "missions" / "paper-case2-line.yaml"  # origin 63.4389, 10.399
CANBERRA = (-35.363262, 149.165237)  # usv-sitl's default origin
TRONDHEIM = (63.4389, 10.399)


# ---------------------------------------------------------------- great-circle distance


def test_great_circle_distance_is_the_geodesic_not_the_tangent_plane() -> None:
    d = great_circle_m(*CANBERRA, *TRONDHEIM)
    assert 15_800e3 < d < 15_840e3  # the 15,830 km (WGS-84 geodesic)
    x, y = LocalFrame(*TRONDHEIM).to_local(*CANBERRA)
    assert abs((x * x + y * y) ** 0.5 - d) > 10_000e3  # the plane folds back: ~3,900 km
    # one degree of latitude at the equator, a known value: 110 574 m
    assert great_circle_m(0.0, 0.0, 1.0, 0.0) == pytest.approx(110_574.4, abs=1.0)


# ---------------------------------------------------------------- STATUSTEXT chunks


def test_statustext_chunks_are_joined_by_id_and_chunk_seq() -> None:
    j = StatusTextJoiner()
    first = "PreArm: Scheduler loop too slow for this board: Increas"[:50]
    rest = "PreArm: Scheduler loop too slow for this board: Increas"[50:] + "e SCHED_LOOP_RATE"
    assert j.add((1, 1), 4, first, 7, 0, 0.0) == []
    out = j.add((1, 1), 4, rest, 7, 1, 0.1)
    assert [m.text for m in out] == [first + rest]
    assert out[0].complete and out[0].severity == 4
    # id 0 is a message of its own, emitted at once
    assert [m.text for m in j.add((1, 1), 6, "Ready", 0, 0, 0.2)] == ["Ready"]


def test_statustext_chunks_out_of_order_and_duplicated_count_once() -> None:
    j = StatusTextJoiner()
    a, b, c = "a" * 50, "b" * 50, "end"
    assert j.add((1, 1), 6, c, 3, 2, 0.0) == []
    assert j.add((1, 1), 6, a, 3, 0, 0.0) == []
    assert j.add((1, 1), 6, a, 3, 0, 0.0) == []  # a duplicated frame
    assert [m.text for m in j.add((1, 1), 6, b, 3, 1, 0.0)] == [a + b + c]


def test_an_unfinished_statustext_is_emitted_when_stale_with_its_gap_marked() -> None:
    j = StatusTextJoiner(stale_s=1.0)
    assert j.add((1, 1), 6, "x" * 50, 9, 0, 0.0) == []
    assert j.flush(0.5) == []
    out = j.flush(1.0)
    assert [m.text for m in out] == ["x" * 50] and not out[0].complete
    # a lost middle chunk shows as [...]
    j.add((1, 1), 6, "y" * 50, 4, 0, 2.0)
    out = j.add((1, 1), 6, "z", 4, 2, 2.1)
    assert out == []
    out = j.flush(3.2)
    assert [m.text for m in out] == ["y" * 50 + "[...]" + "z"]


def _chunks(text: str, msg_id: int) -> list[mavlink2.MAVLink_statustext_message]:
    parts = [text[i : i + 50] for i in range(0, len(text), 50)]
    return [
        mavlink2.MAVLink_statustext_message(4, p.encode(), msg_id, seq)
        for seq, p in enumerate(parts)
    ]


def test_the_daemon_logs_a_chunked_vehicle_statustext_as_one_line() -> None:
    text = "PreArm: Scheduler loop rate too low for the EKF: Increase SCHED_LOOP_RATE"

    async def scenario(rig: FakeRig) -> None:
        await rig.wait_for_line("vehicle: sysid", 10.0)
        for msg in _chunks(text, 42):
            rig.vehicle.send(msg)
        _, line = await rig.wait_for_line("vehicle says:", 5.0)
        assert line == f"vehicle says: {text}"

    rig = run_fake(CASE2, scenario)
    assert "vehicle says: e SCHED" not in rig.log()


# ---------------------------------------------------------------- while it waits


def test_ready_says_what_it_waits_for_every_few_seconds() -> None:
    async def scenario(rig: FakeRig) -> None:
        t1, line = await rig.wait_for_line("READY: waiting for MANUAL and armed", 15.0)
        assert "(vehicle in HOLD, disarmed)" in line
        n = rig.line_count()
        t2, _ = await rig.wait_for_line("READY: waiting for MANUAL and armed", 10.0, start=n)
        assert 4.0 <= t2 - t1 <= 6.0

    run_fake(CASE2, scenario)


def test_a_vehicle_far_from_the_mission_is_named_with_its_great_circle_distance() -> None:
    async def scenario(rig: FakeRig) -> None:
        rig.vehicle.frame = LocalFrame(*CANBERRA)  # the boat is in Canberra, the mission not
        _, line = await rig.wait_for_line("km (great circle) from the mission origin", 15.0)
        km = great_circle_m(*CANBERRA, *TRONDHEIM) / 1000
        assert f"{km:,.1f} km" in line and line.startswith("the vehicle is at -35.36")
        assert "usv-sitl --mission FILE" in line  # what to do about it
        await rig.wait_for(
            lambda m: m.get_type() == "STATUSTEXT" and b"far from mission" in m.text.encode(),
            2.0,
            after=0.0,
            what="the far-away STATUSTEXT",
        )

    rig = run_fake(CASE2, scenario)
    assert rig.daemon.telemetry.far_fix is not None


def test_engaging_logs_where_on_the_path_it_starts_without_none() -> None:
    async def scenario(rig: FakeRig) -> None:
        # tight-corners is the Otter's mission: a skid boat (SERVO1/3 throttle left/right)
        rig.vehicle.params.update({"SERVO1_FUNCTION": 73.0, "SERVO3_FUNCTION": 74.0})
        await rig.wait_engaged()
        _, line = await rig.wait_for_line("following tight-corners from", 5.0)
        assert line == "following tight-corners from the nearest point of the path"

    run_fake(REPO / "missions" / "tight-corners.yaml", scenario, auto_engage=True)

    async def with_s0(rig: FakeRig) -> None:
        await rig.wait_engaged()
        _, line = await rig.wait_for_line("following paper-case2-line from", 5.0)
        assert line == "following paper-case2-line from s = 0.0 m"

    run_fake(CASE2, with_s0, auto_engage=True)


# ---------------------------------------------------------------- the CLI, through subprocess


def _start_run(*extra: str) -> subprocess.Popen[str]:
    return zygote.Popen(
        [sys.executable, "-m", "usv_companion.cli", "run", "--connect", "udpin:127.0.0.1:0",
         "--mission", str(CASE2), *extra],
        cwd=str(REPO), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _wait_line(proc: subprocess.Popen[str], text: str) -> list[str]:
    """stderr lines up to the first containing ``text`` (bounded by the reads: EOF ends it)."""
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:
        seen.append(line.rstrip("\n"))
        if text in line:
            return seen
    raise AssertionError(f"{text!r} never came; stderr:\n" + "\n".join(seen))


def _stop(proc: subprocess.Popen[str]) -> tuple[str, str]:
    proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate(timeout=5)
    return out, err


def test_run_without_a_vehicle_says_it_waits_for_a_heartbeat_and_reports_once(
    tmp_path: Path,
) -> None:
    report = tmp_path / "report.json"
    proc = _start_run("--report-json", str(report))
    try:
        lines = _wait_line(proc, "waiting for a heartbeat on udpin:127.0.0.1:0")
    finally:
        out, err = _stop(proc)
    assert proc.returncode == 0
    assert "(local 127.0.0.1:" in lines[-1]
    # the exit report: once, on stdout; not also as log lines on stderr
    assert out.count("loop rate:") == 1 and "exit: signal SIGTERM" in out
    assert "loop rate:" not in err and "rejected messages:" not in err
    assert json.loads(report.read_text())["stop_reason"] == "signal SIGTERM"


def test_simulate_prints_never_rather_than_after_never() -> None:
    done = zygote.run(
        [sys.executable, "-m", "usv_companion.cli", "simulate", str(CASE2), "--duration", "1"],
        cwd=str(REPO), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "after never" not in done.stdout
    assert "|y_e| < 0.1 m never" in done.stdout or "|y_e| < 0.1 m after " in done.stdout
