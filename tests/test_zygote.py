"""The test zygote (tests/support/zygote.py): a command forked from it behaves as the same
command exec'd by ``subprocess`` (output, exit code, cwd, signals, waits), and whatever it cannot
start faithfully is exec'd."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import zygote

pytestmark = pytest.mark.loopback
REPO = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(REPO))
CLI = [sys.executable, "-m", "usv_companion.cli"]


def _both(argv: list[str], cwd: Path = REPO) -> tuple[zygote.Popen, tuple, tuple]:
    kw = {"cwd": str(cwd), "env": ENV, "stdout": subprocess.PIPE, "stderr": subprocess.PIPE}
    with zygote.Popen(argv, text=True, **kw) as z:
        z_out = (*z.communicate(timeout=60), z.returncode)
    done = subprocess.run(argv, text=True, timeout=60, check=False, **kw)
    return z, z_out, (done.stdout, done.stderr, done.returncode)


@pytest.mark.parametrize(
    "args",
    [
        ["--version"],
        ["no-such-command"],
        ["mission", "validate", "missions/paper-case2-line.yaml"],
        ["mission", "validate", "missions/no-such-mission.yaml"],
    ],
)
def test_a_forked_command_prints_and_exits_as_the_execd_one(args: list[str]) -> None:
    z, forked, execd = _both([*CLI, *args])
    assert z.forked
    assert forked == execd


def test_the_child_runs_in_the_cwd_it_is_given(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text((REPO / "missions" / "paper-case2-line.yaml").read_text())
    z, forked, execd = _both([*CLI, "mission", "validate", "m.yaml"], cwd=tmp_path)
    assert z.forked
    assert forked == execd
    assert forked[2] == 0


def test_signals_reach_the_child_and_its_exit_status_comes_back() -> None:
    argv = [sys.executable, "-m", "sitl.cli", "--out", "udp:127.0.0.1:9"]
    env = dict(ENV, PYTHONUNBUFFERED="1")
    for sig, code in ((signal.SIGTERM, 0), (signal.SIGKILL, -signal.SIGKILL)):
        with zygote.Popen(argv, env=env, stdout=subprocess.PIPE, text=True, cwd=str(REPO)) as p:
            assert p.forked
            assert p.stdout is not None
            assert p.stdout.readline().startswith("usv-sitl ready")
            assert p.poll() is None
            with pytest.raises(subprocess.TimeoutExpired):
                p.wait(timeout=0.1)
            p.send_signal(sig)
            assert p.wait(timeout=10) == code
            assert p.poll() == code


def test_what_the_zygote_cannot_start_faithfully_is_execd() -> None:
    other_env = dict(ENV, MAVLINK20="")  # read at import: the zygote's imports saw another
    with zygote.Popen([*CLI, "--version"], env=other_env, stdout=subprocess.PIPE) as p:
        out, _ = p.communicate(timeout=60)
    assert not p.forked and p.returncode == 0 and out.startswith(b"usv-companion")
    with zygote.Popen([sys.executable, "-c", "print(6 * 7)"], stdout=subprocess.PIPE) as p:
        out, _ = p.communicate(timeout=60)
    assert not p.forked and out == b"42\n"


def test_a_missing_cwd_is_the_error_subprocess_raises(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        zygote.run([*CLI, "--version"], cwd=str(tmp_path / "gone"), env=ENV)


def test_a_child_no_test_stopped_is_stopped_and_named_when_the_session_ends(
    capfd: pytest.CaptureFixture[str],
) -> None:
    """The rule "every process a test starts, it stops", kept by the zygote when a test breaks
    it: at shutdown the child gets SIGTERM (SIGKILL after LEAK_GRACE_S), no 30 s stall, and
    its pid and command are printed."""
    argv = [sys.executable, "-m", "sitl.cli", "--out", "udp:127.0.0.1:9"]
    env = dict(ENV, PYTHONUNBUFFERED="1")
    p = zygote.Popen(argv, env=env, stdout=subprocess.PIPE, text=True, cwd=str(REPO))
    try:
        assert p.forked
        assert p.stdout is not None and p.stdout.readline().startswith("usv-sitl ready")
        pidfd = os.pidfd_open(p.pid)  # the child itself, whatever reuses its pid later
        try:
            zygote.shutdown()  # as at the session's end, with the child still running
            ready, _, _ = select.select([pidfd], [], [], zygote.LEAK_GRACE_S + 10.0)
            assert ready, "the leaked child still runs after the zygote stopped"
        finally:
            os.close(pidfd)
    finally:
        if p.stdout is not None:
            p.stdout.close()
    err = capfd.readouterr().err
    assert f"stopped a leaked {p.pid} " in err and "sitl.cli" in err


def test_children_forked_while_others_run_are_forked_too() -> None:
    """The zygote forks beside children still running (a SITL and its daemon): each is a fork,
    not an exec fallback after a child that failed to set up."""
    argv = [sys.executable, "-m", "sitl.cli", "--out", "udp:127.0.0.1:9"]
    env = dict(ENV, PYTHONUNBUFFERED="1")
    kw = {"env": env, "stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
    procs = [zygote.Popen(argv, cwd=str(REPO), **kw) for _ in range(2)]
    try:
        for p in procs:
            assert p.forked
            assert p.stdout is not None and p.stdout.readline().startswith("usv-sitl ready")
        for p in procs:
            p.send_signal(signal.SIGTERM)
            _, err = p.communicate(timeout=10)
            assert p.returncode == 0 and "Traceback" not in err
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate(timeout=10)
