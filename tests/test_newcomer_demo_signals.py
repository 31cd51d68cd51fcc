"""Stopping ``usv-companion demo`` (issue 14, item 9): SIGTERM, SIGHUP and Ctrl-C (SIGINT) stop
its usv-sitl and daemon children, remove its temporary folder, and print an "interrupted"
line; once it follows the path, the metrics so far are printed too."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.loopback, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]


def children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out += [int(c) for c in text]
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_stop_signal_stops_the_children_and_reports(tmp_path: Path, sig: signal.Signals) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(tmp_path))
    proc = subprocess.Popen(
        [sys.executable, "-m", "usv_companion.cli", "demo", "paper-case2-line",
         "--duration", "60", "--no-plot"],
        cwd=str(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    err_lines: list[str] = []
    seen = threading.Event()

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            err_lines.append(line)
            if line.startswith("demo [") and "1" in line.split("]", 1)[1].split("/")[0]:
                seen.set()  # following, for at least a second

    out_lines: list[str] = []

    def read_out() -> None:
        assert proc.stdout is not None
        out_lines.extend(proc.stdout)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    out_reader = threading.Thread(target=read_out, daemon=True)
    out_reader.start()
    kids: list[int] = []
    try:
        assert seen.wait(60), "".join(err_lines)[-3000:]
        kids = children(proc.pid)
        assert len(kids) == 2, kids  # usv-sitl and the daemon
        assert list(tmp_path.glob("usv-demo-*"))
        proc.send_signal(sig)
        proc.wait(timeout=30)
        reader.join(timeout=5)
        out_reader.join(timeout=5)
        out = "".join(out_lines)
        err = "".join(err_lines)
        assert proc.returncode == 128 + sig, err[-3000:]
        assert f"interrupted by {sig.name}" in err
        assert "partial metrics" in err
        assert "cross-track |y_e| < 0.1 m from" in out
        deadline = time.monotonic() + 10
        while any(alive(k) for k in kids) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(alive(k) for k in kids)
        assert not list(tmp_path.glob("usv-demo-*"))
    finally:
        for k in kids:
            if alive(k):
                os.kill(k, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
