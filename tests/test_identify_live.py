"""``identify --live`` against usv-sitl: a short programme completes inside the radius and fits to
a profile ``load_vessel`` accepts; an operator mode change mid-manoeuvre aborts it with neutral,
the sticks released and a non-zero exit naming the mode."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import threading
from pathlib import Path

from pymavlink import mavutil

from tests.support import zygote
from tests.support.net import LOOPBACK, free_udp_port
from tests.support.sitl_proc import REPO_ROOT, mavlink_listener, run_sitl
from usv_companion.vessel_io import load_vessel

SCALE = "0.1"  # 17 s of manoeuvres
WAIT_S = 80.0  # bounded; generous for a loaded 2-core machine


def _command(port: int, tmp: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "usv_companion.cli",
        "identify",
        str(tmp / "live.csv"),
        "--live",
        "--connect",
        f"udpin:{LOOPBACK}:{port}",
        "--arm",
        "--scale",
        SCALE,
        "--max-speed",
        "4",
        "--fix",
        "m11=90",
        "--fix",  # the SITL has no actuator lag: a free T_a runs to 0 and the fit to max_nfev
        "T_a=0.05",
        "--horizon",
        "2",
        "--tlog",
        str(tmp / "live.tlog"),
        "--out",
        str(tmp / "prof.yaml"),
        *extra,
    ]


def _start(cmd: list[str]) -> tuple[subprocess.Popen[str], list[str], threading.Condition]:
    env = dict(os.environ, PYTHONUNBUFFERED="1", MAVLINK20="1")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH")) if p)
    proc = zygote.Popen(
        cmd,
        cwd=str(REPO_ROOT),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    lines: list[str] = []
    cond = threading.Condition()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            with cond:
                lines.append(line.rstrip("\n"))
                cond.notify_all()
        with cond:
            lines.append("<eof>")
            cond.notify_all()

    threading.Thread(target=read, daemon=True).start()
    return proc, lines, cond


def _stop(proc: subprocess.Popen[str], lines: list[str]) -> int:
    try:
        return proc.wait(timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        raise AssertionError("identify --live did not finish:\n" + "\n".join(lines)) from None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)


def _overrides(tlog: Path) -> list[tuple[int, int]]:
    """(ch1, ch3) of every RC_CHANNELS_OVERRIDE we sent, in order."""
    m = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    out = []
    while (msg := m.recv_match(type=["RC_CHANNELS_OVERRIDE"])) is not None:
        out.append((msg.chan1_raw, msg.chan3_raw))
    return out


def _statustexts(tlog: Path) -> list[str]:
    m = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    out = []
    while (msg := m.recv_match(type=["STATUSTEXT"])) is not None:
        if msg.get_srcSystem() == 255:
            out.append(msg.text)
    return out


def test_short_programme_completes_within_radius_and_fits(tmp_path: Path) -> None:
    port = free_udp_port()
    with run_sitl(outs=[port], vessel="otter"):
        proc, lines, _ = _start(_command(port, tmp_path, "--radius", "40"))
        rc = _stop(proc, lines)
    out = "\n".join(lines)
    assert rc == 0, out
    assert "programme complete" in out
    with open(tmp_path / "live.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[-1]["t"]) > 15.0  # the whole (scaled) programme was flown
    far = max(math.hypot(float(r["x"]), float(r["y"])) for r in rows)
    assert 5.0 < far <= 40.0
    assert {"u", "v", "r", "psi", "throttle", "steering"} <= set(rows[0])
    vessel = load_vessel(str(tmp_path / "prof.yaml"))
    assert 50 < vessel.m22 < 400  # the Otter's is ~ 160 kg (mass plus added mass)
    sent = _overrides(tmp_path / "live.tlog")
    assert sent[-1] == (0, 0) and (1500, 1500) in sent[-6:]
    assert any("programme done" in t for t in _statustexts(tmp_path / "live.tlog"))


def test_operator_mode_change_aborts_with_neutral_and_release(tmp_path: Path) -> None:
    port = free_udp_port()
    with mavlink_listener() as (gcs, gcs_port), run_sitl(outs=[port, gcs_port], vessel="otter"):
        assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
        proc, lines, cond = _start(_command(port, tmp_path))
        try:
            with cond:  # synchronise on the manoeuvre starting, not on time
                ok = cond.wait_for(
                    lambda: any("zig-zag 10/10" in ln or ln == "<eof>" for ln in lines), 30
                )
            assert ok and "<eof>" not in lines, "\n".join(lines)
            gcs.mav.command_long_send(
                1,
                1,
                mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                0,
                mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                4,  # Rover HOLD
                0,
                0,
                0,
                0,
                0,
            )
        finally:
            rc = _stop(proc, lines)
    out = "\n".join(lines)
    assert rc != 0, out
    assert "aborted" in out and "HOLD" in out
    assert "programme complete" not in out
    sent = _overrides(tmp_path / "live.tlog")
    assert sent[-1] == (0, 0)  # released last
    neutral_at = max(i for i, s in enumerate(sent) if s == (1500, 1500))
    assert all(s == (0, 0) for s in sent[neutral_at + 1 :])
    assert any(s[1] != 1500 for s in sent[:neutral_at])  # it was driving before
    assert any("HOLD" in t for t in _statustexts(tmp_path / "live.tlog"))
    with open(tmp_path / "live.csv") as fh:
        assert len(list(csv.DictReader(fh))) > 10  # the partial log is kept
