"""One run log per run, named by start time, rotated, never overwriting the last run's
(issue 14, item 11)."""

from __future__ import annotations

import calendar
import os
import signal
import subprocess
import sys
from pathlib import Path

from tests.support import zygote
from usv_companion.config import load_config_file, merge_settings
from usv_companion.daemon.runlog import open_run_log, rotate_run_logs, run_log_path

REPO = Path(__file__).resolve().parents[1]
CASE2 = REPO / "missions" / "paper-case2-line.yaml"
T0 = calendar.timegm((2026, 12, 15, 4, 30, 5, 0, 0, 0))  # 2026-12-15 04:30:05 UTC


def test_the_name_given_becomes_a_per_run_name_by_utc_start_time(tmp_path: Path) -> None:
    plain = str(tmp_path / "run.csv")
    assert run_log_path(plain, T0) == (str(tmp_path / "run-20261215T043005Z.csv"), plain)
    folder = str(tmp_path) + os.sep
    assert run_log_path(folder, T0) == (str(tmp_path / "run-20261215T043005Z.csv"), None)
    assert run_log_path(str(tmp_path), T0)[0] == str(tmp_path / "run-20261215T043005Z.csv")
    pattern = str(tmp_path / "boat-%Y%m%d-%H%M.csv")
    assert run_log_path(pattern, T0) == (str(tmp_path / "boat-20261215-0430.csv"), None)


def test_two_starts_in_one_second_get_two_files_and_the_name_links_the_newest(
    tmp_path: Path,
) -> None:
    spec = str(tmp_path / "run.csv")
    (tmp_path / "run.csv").write_text("an older version's log\n")  # kept, renamed
    a = open_run_log(spec, T0)
    a.close()
    b = open_run_log(spec, T0)
    b.close()
    assert a.path != b.path and b.path.endswith("-1.csv")
    assert os.path.realpath(spec) == os.path.realpath(b.path)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert len(names) == 4, names  # the old log, two runs, the link
    old = [p for p in tmp_path.iterdir() if p.read_text() == "an older version's log\n"]
    assert len(old) == 1 and not old[0].is_symlink()


def test_rotation_keeps_the_newest_files_within_the_count_and_the_size(tmp_path: Path) -> None:
    spec = str(tmp_path) + os.sep
    for i in range(6):
        p = tmp_path / f"run-2026121{i}T000000Z.csv"
        p.write_bytes(b"x" * 1000)
        os.utime(p, (T0 + i, T0 + i))
    (tmp_path / "notes.txt").write_text("not a run log")
    current = str(tmp_path / "run-20261216T000000Z.csv")
    Path(current).write_bytes(b"")
    deleted = rotate_run_logs(spec, current, keep=4, max_bytes=1e9)
    left = sorted(p.name for p in tmp_path.glob("run-*.csv"))
    # this run's and the three newest others
    assert left == [
        "run-20261213T000000Z.csv",
        "run-20261214T000000Z.csv",
        "run-20261215T000000Z.csv",
        "run-20261216T000000Z.csv",
    ]
    assert len(deleted) == 3 and (tmp_path / "notes.txt").exists()
    rotate_run_logs(spec, current, keep=100, max_bytes=2500)  # two of 1000 bytes fit
    assert len(list(tmp_path.glob("run-*.csv"))) == 3


def test_log_keep_and_log_max_mb_are_config_keys(tmp_path: Path) -> None:
    cfg = tmp_path / "config.yaml"
    cfg.write_text("log: /var/log/usv-companion/\nlog_keep: 5\nlog_max_mb: 50\n")
    s = merge_settings(load_config_file(str(cfg)), {"connect": "udpin:0.0.0.0:14550",
                                                     "mission": str(CASE2)})  # fmt: skip
    assert (s.log, s.log_keep, s.log_max_mb) == ("/var/log/usv-companion/", 5, 50.0)


def _one_run(log: str, tmp_path: Path) -> None:
    proc = zygote.Popen(
        [sys.executable, "-m", "usv_companion.cli", "run", "--connect", "udpin:127.0.0.1:0",
         "--mission", str(CASE2), "--log", log, "--log-keep", "2"],
        cwd=str(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stderr is not None
        named = False
        for line in proc.stderr:
            named = named or "run log: " in line
            if "waiting for a heartbeat" in line:  # running, its signal handlers installed
                break
        else:
            raise AssertionError("no 'waiting for a heartbeat' line")
        assert named
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate(timeout=5)
    assert proc.returncode == 0


def test_run_log_never_overwrites_the_last_runs_log(tmp_path: Path) -> None:
    _one_run("run.csv", tmp_path)
    first = os.path.realpath(tmp_path / "run.csv")
    Path(first).write_text(Path(first).read_text() + "# the failed run's rows\n")
    _one_run("run.csv", tmp_path)
    second = os.path.realpath(tmp_path / "run.csv")
    assert second != first
    assert Path(first).read_text().endswith("# the failed run's rows\n")
    assert Path(second).read_text().startswith("t,x,y,")
    _one_run("run.csv", tmp_path)  # --log-keep 2: the oldest goes
    runs = sorted(p for p in tmp_path.glob("run-*.csv"))
    assert len(runs) == 2 and Path(first) not in runs
