"""usv-sitl survives bad input and stops cleanly on SIGTERM, SIGINT and --duration."""

from __future__ import annotations

import os
import random
import signal
import socket
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from tests.support import zygote
from tests.support.sitl_proc import (
    REPO_ROOT,
    command,
    connect,
    drain,
    mavlink_listener,
    run_sitl,
    wait_msg,
)

pytestmark = pytest.mark.loopback


def test_garbage_wrong_targets_and_absurd_values_are_counted_and_survived() -> None:
    with mavlink_listener() as (conn, port), run_sitl(outs=[port], speedup=2) as sitl:
        connect(conn)
        rng = random.Random(1)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for _ in range(200):  # random datagrams, some starting like a MAVLink 2 frame
                data = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 280)))
                if rng.random() < 0.5:
                    data = b"\xfd" + data
                raw.sendto(data, ("127.0.0.1", sitl.ports[0]))
        finally:
            raw.close()
        # valid messages for someone else
        for _ in range(5):
            conn.mav.command_long_send(
                7, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
            )
            conn.mav.rc_channels_override_send(3, 1, 1900, 0, 1900, 0, 0, 0, 0, 0)
        # absurd values
        conn.mav.param_set_send(1, 1, b"WP_SPEED", float("nan"), mav.MAV_PARAM_TYPE_REAL32)
        conn.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, mav.MAV_PARAM_TYPE_REAL32)
        conn.mav.manual_control_send(1, 0, 30000, -30000, 0, 0)
        assert command(conn, mav.MAV_CMD_DO_SET_MODE, float("nan"), 15) == mav.MAV_RESULT_DENIED
        assert command(conn, mav.MAV_CMD_DO_SET_MODE, 1, 1e30) == mav.MAV_RESULT_FAILED
        assert command(conn, mav.MAV_CMD_SET_MESSAGE_INTERVAL, float("inf"), 1) == (
            mav.MAV_RESULT_DENIED
        )
        conn.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0)
        wait_msg(conn, "COMMAND_ACK")
        conn.mav.set_position_target_local_ned_send(
            0, 1, 1, mav.MAV_FRAME_BODY_NED, 0b1101_1100_0111, 0, 0, 0, float("nan"), 0, 0,
            0, 0, 0, 0, float("inf"),
        )  # fmt: skip
        # still alive, still streaming, and it says what it rejected
        drain(conn)
        status = wait_msg(conn, "SYS_STATUS")
        assert status.errors_comm > 0  # undecodable datagrams
        assert status.errors_count1 >= 10  # wrong target
        assert status.errors_count2 >= 5  # rejected values
        hb = wait_msg(conn, "HEARTBEAT")
        assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED  # the foreign ARM was ignored
        pv_cmd = mav.MAV_CMD_REQUEST_MESSAGE
        assert (
            command(conn, pv_cmd, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mav.MAV_RESULT_ACCEPTED
        )
        conn.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
        assert (
            wait_msg(conn, "PARAM_VALUE", cond=lambda m: m.param_id == "WP_SPEED").param_value == 2
        )
        assert sitl.terminate() == 0
        out = sitl.output()
        assert "PARAM_SET: parameter WP_SPEED: value nan is not finite" in out
        assert "PARAM_SET: unknown parameter 'NO_SUCH_PARAM'" in out
        assert "MANUAL_CONTROL: axis outside +-1000" in out
        assert "SET_POSITION_TARGET_LOCAL_NED: non-finite value" in out


def test_sigterm_stops_it_cleanly_and_quickly() -> None:
    with mavlink_listener() as (conn, port), run_sitl(outs=[port]) as sitl:
        connect(conn)
        t0 = time.monotonic()
        code = sitl.terminate(timeout=5)
        assert code == 0
        assert time.monotonic() - t0 < 1.0
        assert "stopped (SIGTERM)" in sitl.output()


def test_sigint_stops_it_cleanly() -> None:
    with mavlink_listener() as (conn, port), run_sitl(outs=[port]) as sitl:
        connect(conn)
        sitl.proc.send_signal(signal.SIGINT)
        assert sitl.proc.wait(timeout=5) == 0
        sitl.wait_for_line("stopped (SIGINT)", timeout=5)


def test_duration_ends_the_run_at_that_simulated_time() -> None:
    with (
        mavlink_listener() as (_conn, port),
        run_sitl("--duration", "3", outs=[port], speedup=10) as s,
    ):
        assert s.proc.wait(timeout=10) == 0
        line = s.wait_for_line("stopped (duration)")
        assert "t=3.000 s after 150 ticks" in line


def test_bad_command_line_is_refused_with_a_clear_message() -> None:
    cases = [
        (["--out", "udp:127.0.0.1:x"], "--out: port must be a number"),
        (["--out", "udp:127.0.0.1:9", "--current", "fast"], "--current: expected SPEED@DIR_DEG"),
        (["--out", "udp:127.0.0.1:9", "--plant-rate", "50"], "--plant-rate must be at least 100"),
        (["--out", "udp:127.0.0.1:9", "--vessel", "titanic"], "unknown vessel 'titanic'"),
        ([], "at least one --out"),
    ]
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    for args, text in cases:
        res = zygote.run(
            [sys.executable, "-m", "sitl.cli", *args],
            capture_output=True,
            text=True,
            timeout=30,
            cwd=REPO_ROOT,
            env=env,
        )
        assert res.returncode == 2, args
        assert text in res.stderr, (args, res.stderr)


def test_drop_rate_loses_about_that_share_of_datagrams() -> None:
    with mavlink_listener() as (conn, port), run_sitl("--drop-rate", "0.5", outs=[port], speedup=5):
        wait_msg(conn, "ATTITUDE")
        got, first, last = 0, None, None
        while last is None or last - first < 20_000:  # 20 simulated seconds at 10 Hz
            m = wait_msg(conn, "ATTITUDE")
            first = m.time_boot_ms if first is None else first
            last = m.time_boot_ms
            got += 1
        sent = (last - first) / 100 + 1
        assert 0.35 < got / sent < 0.65


def test_latency_delays_answers_by_twice_the_one_way_latency() -> None:
    with mavlink_listener() as (conn, port), run_sitl("--latency-ms", "300", outs=[port]):
        connect(conn)
        drain(conn)
        t0 = time.monotonic()
        assert command(conn, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
        assert time.monotonic() - t0 >= 0.55
