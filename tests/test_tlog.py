"""Issue 14 item 15: a .tlog of every run, both directions, readable by pymavlink's mavutil.

The unit tests check the record format and the rotation helper; the loopback tests run
``usv-companion run`` against usv-sitl on 127.0.0.1 and read the file back with
``mavutil.mavlink_connection``, as MAVExplorer does.
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from tests.support.companion import CASE2, companion_rig
from usv_companion.logfiles import per_run_path, rotate
from usv_companion.tlog import TlogWriter, stamp

DAEMON_SYSID = 255
VEHICLE_SYSID = 1


def _read(path: Path) -> list:  # type: ignore[type-arg]
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while True:
        m = conn.recv_match()
        if m is None:
            break
        if m.get_type() != "BAD_DATA":
            out.append(m)
    conn.close()
    return out


def test_record_is_big_endian_microseconds_then_the_frame() -> None:
    frame = b"\xfd\x09\x00\x00\x01\x01\x01\x00\x00\x00"
    rec = stamp(1_700_000_000_123_456, frame)
    assert rec[:8] == struct.pack(">Q", 1_700_000_000_123_456)
    assert rec[8:] == frame


def test_writer_output_reads_back_with_mavutil(tmp_path: Path) -> None:
    """Frames from two senders, written by the thread, come back in order with their times."""
    from pymavlink.dialects.v20 import ardupilotmega as m2

    a = m2.MAVLink(None, srcSystem=VEHICLE_SYSID, srcComponent=1)
    b = m2.MAVLink(None, srcSystem=DAEMON_SYSID, srcComponent=191)
    w = TlogWriter(str(tmp_path / "x.tlog"))
    t_before = time.time()
    for i in range(50):
        w.record(a.heartbeat_encode(10, 3, 0, i, 4).pack(a))
        w.record(b.named_value_float_encode(i, b"xte", float(i)).pack(b))
    w.close()
    t_after = time.time()
    msgs = _read(tmp_path / "x.tlog")
    assert len(msgs) == 100 and w.written == 100 and w.dropped == 0
    assert [m.get_srcSystem() for m in msgs[:4]] == [1, 255, 1, 255]
    assert [m.value for m in msgs if m.get_type() == "NAMED_VALUE_FLOAT"] == list(range(50))
    stamps = [m._timestamp for m in msgs]
    assert stamps == sorted(stamps)
    assert t_before - 1e-3 <= stamps[0] and stamps[-1] <= t_after + 1e-3


class _Clock:
    """A monotonic clock the test sets (the daemon's clock time a frame is given with)."""

    def __init__(self, t: float) -> None:
        self.t = t

    def now(self) -> float:
        return self.t


def test_recorder_stamps_the_links_instants_and_follows_a_wall_clock_step(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Frames keep the clock's intervals to the microsecond (the instants the daemon used,
    whenever the frame reaches the writer); a step of the wall clock (NTP setting the time
    after start) moves the stamps after it onto the new date."""
    from pymavlink.dialects.v20 import ardupilotmega as m2

    from usv_companion import tlog

    wall = {"ns": 1_700_000_000_000_000_000}
    monkeypatch.setattr(tlog.time, "time_ns", lambda: wall["ns"])
    a = m2.MAVLink(None, srcSystem=VEHICLE_SYSID, srcComponent=1)
    clock = _Clock(500.0)
    w = TlogWriter(str(tmp_path / "x.tlog"))
    rec = w.recorder(clock)
    clock.t = 500.2  # the frames are recorded later than the instants they stand for
    wall["ns"] += 200_000_000
    rec(a.heartbeat_encode(10, 3, 0, 0, 4).pack(a), 500.0123)
    rec(a.heartbeat_encode(10, 3, 0, 1, 4).pack(a), 500.0324)
    wall["ns"] += 3600 * 10**9  # the wall clock is set an hour on
    rec(a.heartbeat_encode(10, 3, 0, 2, 4).pack(a), 500.0525)
    rec(a.heartbeat_encode(10, 3, 0, 3, 4).pack(a), 500.0726)
    w.close()
    us = [round(m._timestamp * 1e6) for m in _read(tmp_path / "x.tlog")]
    t0 = 1_700_000_000_000_000  # the wall clock's µs at clock time 500.0
    assert us[0] == t0 + 12_300 and us[1] - us[0] == 20_100
    assert us[2] == t0 + 3_600_000_000 + 52_500 and us[3] - us[2] == 20_100


def test_a_full_queue_drops_and_counts(tmp_path: Path) -> None:
    w = TlogWriter(str(tmp_path / "y.tlog"), max_pending=0)
    w.record(b"\xfe\x00")
    w.close()
    assert w.dropped == 1 and w.frames == 0


def test_rotation_keeps_the_newest_per_run_files_only(tmp_path: Path) -> None:
    mine = tmp_path / "usv-mine.tlog"
    mine.write_bytes(b"x")  # a name the user chose: never touched
    made = []
    for i in range(5):
        p = per_run_path(tmp_path, "usv", ".tlog", now=1_700_000_000 + i)
        p.write_bytes(b"y" * 10)
        os.utime(p, (1_700_000_000 + i, 1_700_000_000 + i))
        made.append(p)
    same = per_run_path(tmp_path, "usv", ".tlog", now=1_700_000_004)
    assert same.name.endswith("-1.tlog")  # the same second: a new name, not an overwrite
    removed = rotate(tmp_path, "usv", ".tlog", keep=2)
    assert sorted(removed) == sorted(made[:3])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [mine.name, made[3].name, made[4].name]
    )
    assert rotate(tmp_path, "usv", ".tlog", keep=1, max_bytes=5) == [made[3]]


@pytest.mark.loopback
def test_run_writes_a_tlog_beside_the_log_with_both_directions(tmp_path: Path) -> None:
    """`run --log DIR/run.csv`: DIR/usv-START.tlog holds the vehicle's telemetry and the
    daemon's heartbeats and set-points, in order, with wall-clock times."""
    log = tmp_path / "run.csv"
    t0 = time.time()
    with companion_rig(CASE2, "--auto-engage", "--log", str(log)) as rig:
        t_eng = rig.wait_engaged()
        rig.wait_until(t_eng + 2.0)
        assert rig.daemon.terminate() == 0
        out = rig.daemon.stdout()
    t1 = time.time()
    tlogs = list(tmp_path.glob("usv-*.tlog"))
    assert len(tlogs) == 1, list(tmp_path.iterdir())
    assert f"tlog: {tlogs[0]}" in out
    msgs = _read(tlogs[0])
    kinds = {(m.get_srcSystem(), m.get_type()) for m in msgs}
    assert (VEHICLE_SYSID, "HEARTBEAT") in kinds and (VEHICLE_SYSID, "ATTITUDE") in kinds
    assert (DAEMON_SYSID, "HEARTBEAT") in kinds
    assert (DAEMON_SYSID, "RC_CHANNELS_OVERRIDE") in kinds
    stamps = [m._timestamp for m in msgs]
    assert stamps == sorted(stamps)
    assert t0 - 1.0 <= stamps[0] and stamps[-1] <= t1 + 1.0
    overrides = [m for m in msgs if m.get_type() == "RC_CHANNELS_OVERRIDE"]
    assert len(overrides) >= 50  # 2 s engaged at 50 Hz, less start-up
    assert overrides[-1].chan3_raw == 1500  # the final neutral is in the log too


@pytest.mark.loopback
def test_tlog_option_names_the_file_and_no_tlog_writes_none(tmp_path: Path) -> None:
    chosen = tmp_path / "chosen.tlog"
    with companion_rig(CASE2, "--tlog", str(chosen), "--log", str(tmp_path / "a.csv")) as rig:
        rig.daemon.wait_for_line("vehicle: sysid", timeout=20.0)
        assert rig.daemon.terminate() == 0
    assert any(m.get_srcSystem() == VEHICLE_SYSID for m in _read(chosen))
    assert not list(tmp_path.glob("usv-*.tlog"))
    other = tmp_path / "b"
    other.mkdir()
    with companion_rig(CASE2, "--no-tlog", "--log", str(other / "b.csv")) as rig:
        rig.daemon.wait_for_line("vehicle: sysid", timeout=20.0)
        assert rig.daemon.terminate() == 0
        assert "tlog:" not in rig.daemon.stdout()
    assert not list(other.glob("*.tlog"))


def test_without_log_the_tlog_goes_to_the_state_dir_and_old_ones_rotate(tmp_path: Path) -> None:
    """No --log: $XDG_STATE_HOME/usv-companion/usv-START.tlog; the newest 20 are kept."""
    from tests.support.daemon_proc import run_daemon
    from usv_companion.tlog import TLOG_KEEP

    state = tmp_path / "state"
    d = state / "usv-companion"
    d.mkdir(parents=True)
    old = []
    for i in range(TLOG_KEEP + 5):
        p = per_run_path(d, "usv", ".tlog", now=1_600_000_000 + 60 * i)
        p.write_bytes(b"")
        os.utime(p, (1_600_000_000 + 60 * i,) * 2)
        old.append(p)
    with run_daemon(
        "--connect", "udpin:127.0.0.1:0", "--mission", str(CASE2),
        env_extra={"XDG_STATE_HOME": str(state)},
    ) as daemon:  # fmt: skip
        _, line = daemon.wait_for_line("tlog: ", timeout=15.0)
        # the name is chosen and the old files rotated before the service starts; with no
        # vehicle there is no later line to wait for, so the exit code is not the point here
        daemon.terminate()
    new = Path(line.split("tlog: ", 1)[1].strip())
    assert new.parent == d and new.exists() and new not in old
    left = sorted(d.glob("usv-*.tlog"))
    assert len(left) == TLOG_KEEP
    assert set(left) == {new, *old[-(TLOG_KEEP - 1) :]}


def test_config_file_keys_follow_the_options(tmp_path: Path) -> None:
    """`tlog: FILE` is --tlog FILE and `no_tlog: true` is --no-tlog (key = option, '-' as '_')."""
    from usv_companion.config import load_config_file, merge_settings

    cfg = tmp_path / "c.yaml"
    cfg.write_text("connect: udpin:127.0.0.1:0\nmission: m.yaml\nno_tlog: true\n")
    assert merge_settings(load_config_file(str(cfg)), {}).record_tlog is False
    cfg.write_text("connect: udpin:127.0.0.1:0\nmission: m.yaml\ntlog: /tmp/x.tlog\n")
    s = merge_settings(load_config_file(str(cfg)), {})
    assert s.tlog == "/tmp/x.tlog" and s.record_tlog is True
