"""Issue 14 item 16: ``usv-companion replay LOG.tlog`` and ``run --shadow LAW``.

A real run (daemon and usv-sitl on 127.0.0.1, manual-rc, Case 2) records a .tlog; the replay
through the CLI must reproduce the run log and the recorded set-points, and ``--compare`` must
catch a changed law.
"""

from __future__ import annotations

import csv
import itertools
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import zygote
from tests.support.companion import CASE2, companion_rig
from usv_companion.columns import DAEMON_COLUMNS, LOG_COLUMNS

pytestmark = pytest.mark.loopback
REPO = Path(__file__).resolve().parents[1]
ENGAGED_S = 6.0  # recorded after engagement (s)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("replay")
    with companion_rig(
        CASE2, "--auto-engage", "--tlog", str(d / "run.tlog"), "--log", str(d / "run.csv")
    ) as rig:
        t0 = rig.wait_engaged()
        rig.wait_until(t0 + ENGAGED_S)
        assert rig.daemon.terminate() == 0
    return d


def _replay(*args: str) -> subprocess.CompletedProcess[str]:
    return zygote.run(
        [sys.executable, "-m", "usv_companion.cli", "replay", *args],
        cwd=str(REPO),
        capture_output=True,
        text=True,
        timeout=120,
    )


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_replay_reproduces_the_run_log_and_the_recorded_setpoints(recorded: Path) -> None:
    out = recorded / "replay.csv"
    p = _replay(str(recorded / "run.tlog"), "--mission", str(CASE2), "--out", str(out), "--compare")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "compare: PASS" in p.stdout and "cross-track |y_e|: RMS" in p.stdout
    # the tlog carries the instants the daemon used (receive stamps, the tick's start): the
    # replayed PWM is the recorded one, to the microsecond of a stamp's rounding
    for ch in ("chan1_raw", "chan3_raw"):
        m = re.search(rf"compare {ch}: max (\d+) us", p.stdout)
        assert m is not None and int(m.group(1)) <= 1, p.stdout
    run, rep = _rows(recorded / "run.csv"), _rows(out)
    assert list(rep[0]) == [*LOG_COLUMNS, *DAEMON_COLUMNS]
    assert len(rep) == len(run)  # one replayed set-point per tick the daemon logged
    pairs = list(zip(run, rep, strict=True))  # tick by tick, in order
    # the same ticks: the row is written just after its set-point (OS preemption aside)
    assert max(abs(float(a["wall_time"]) - float(b["wall_time"])) for a, b in pairs) < 0.05
    assert max(abs(float(a["y_e"]) - float(b["y_e"])) for a, b in pairs) < 0.05
    # tau_u: in the first second after ENGAGED (u far from u_d, tau_u up to 1174 N) a frame
    # that arrived just before a tick may be taken just after it, live or in the replay; the
    # log cannot show which. After that second the two agree to a few newtons.
    du = [abs(float(a["tau_u"]) - float(b["tau_u"])) for a, b in pairs]
    steady = [d for d, (a, _) in zip(du, pairs, strict=True) if float(a["t"]) > 1.0]
    assert max(steady) < 20.0
    assert (sum(d * d for d in du) / len(du)) ** 0.5 < 20.0


def test_compare_fails_on_a_changed_law(recorded: Path, tmp_path: Path) -> None:
    """Other gains on the same telemetry: the set-points differ, exit 1 with the numbers."""
    changed = tmp_path / "case2-k1.yaml"
    changed.write_text(
        CASE2.read_text().replace(
            "control: {k1: 10, k2: 20, k3: 20}", "control: {k1: 3, k2: 20, k3: 20}"
        )
    )
    p = _replay(str(recorded / "run.tlog"), "--mission", str(changed), "--compare")
    assert p.returncode == 1, p.stdout + p.stderr
    assert "compare: FAIL" in p.stdout
    assert "compare chan3_raw: max" in p.stdout


def test_a_gcs_log_without_setpoints_replays_at_the_rate(recorded: Path, tmp_path: Path) -> None:
    """Only the vehicle's frames (what a GCS records): the law runs at --rate over the log."""
    raw = (recorded / "run.tlog").read_bytes()
    kept, i, frames = bytearray(), 0, 0
    while i + 8 < len(raw):
        head = raw[i + 8]
        n = raw[i + 9] + (12 if head == 0xFD else 8)
        if head == 0xFD and raw[i + 10] & 1:
            n += 13  # signed
        frame = raw[i + 8 : i + 8 + n]
        sysid = frame[5] if head == 0xFD else frame[3]
        if sysid == 1:
            kept += raw[i : i + 8] + frame
            frames += 1
        i += 8 + n
    assert frames > 100
    gcs = tmp_path / "gcs.tlog"
    gcs.write_bytes(bytes(kept))
    out = tmp_path / "gcs.csv"
    p = _replay(str(gcs), "--mission", str(CASE2), "--out", str(out), "--rate", "20")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "(0 recorded in the log)" in p.stdout
    rows = _rows(out)
    t = [float(r["t"]) for r in rows]
    assert struct.unpack(">Q", kept[:8])[0] > 1_600_000_000_000_000  # µs since the epoch
    assert len(rows) > 20 and all(abs((b - a) - 0.05) < 1e-6 for a, b in itertools.pairwise(t))
    p = _replay(str(gcs), "--mission", str(CASE2), "--compare")
    assert p.returncode == 1 and "no recorded set-points" in p.stdout


def test_replay_of_a_missing_file_is_an_error(tmp_path: Path) -> None:
    p = _replay(str(tmp_path / "none.tlog"), "--mission", str(CASE2))
    assert p.returncode == 2 and "no such tlog" in p.stderr
