"""One connection-string parser for every command: ``run`` and ``mission upload/download`` open
the same transport for the same ``--connect`` (``mavlink.link.parse_endpoint``).

Proved by what each command does with the string, not by comparing parser calls: a
``/dev/...:BAUD`` string opens that serial device (a pty here) for both, where the mission
commands used to read it as a UDP host; a bare ``HOST:PORT`` listens on UDP for both.
"""

from __future__ import annotations

import os
import select
import socket
import time
import tty
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.daemon_proc import run_daemon
from tests.support.net import LOOPBACK, free_udp_port
from usv_companion.cli import main
from usv_companion.mavlink.link import Endpoint, parse_endpoint
from usv_companion.mission.cli import link_settings
from usv_companion.mission.cli import register as register_mission

pytestmark = pytest.mark.loopback

MISSION = str(Path(__file__).resolve().parents[1] / "missions" / "paper-case2-line.yaml")
TIMEOUT_S = 10.0


@contextmanager
def pty_device() -> Iterator[tuple[int, str]]:
    """(master fd, slave device name); the test keeps the slave open so the pty stays up."""
    master, slave = os.openpty()
    tty.setraw(master)
    try:
        yield master, os.ttyname(slave)
    finally:
        os.close(master)
        os.close(slave)


def heartbeats_from(master: int, timeout_s: float, want: int = 1) -> list:
    """HEARTBEATs parsed from what was written to the pty (bounded wait)."""
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    found: list = []
    deadline = time.monotonic() + timeout_s
    while len(found) < want and (left := deadline - time.monotonic()) > 0:
        ready, _, _ = select.select([master], [], [], min(left, 0.2))
        if not ready:
            continue
        for msg in parser.parse_buffer(os.read(master, 4096)) or []:
            if msg.get_type() == "HEARTBEAT":
                found.append(msg)
    return found


@pytest.mark.parametrize("sep", [":", ","])
def test_mission_download_opens_a_serial_device_given_as_dev_baud(
    sep: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    with pty_device() as (master, name):
        url = f"{name}{sep}57600"
        argv = ["mission", "download", "--connect", url, "--out", str(tmp_path / "x.yaml")]
        code = main([*argv, "--heartbeat-timeout", "1.5"])
        beats = heartbeats_from(master, 1.0)
    err = capsys.readouterr().err
    assert code == 2
    assert f"no HEARTBEAT from a vehicle on {url} within 1.5 s" in err, err
    assert beats and beats[0].type == mavlink2.MAV_TYPE_GCS  # we spoke on the serial line
    assert beats[0].get_srcSystem() == 255


def test_run_opens_the_same_serial_device_for_the_same_string() -> None:
    with (
        pty_device() as (master, name),
        run_daemon("--connect", f"{name}:57600", "--mission", MISSION) as d,
    ):
        beats = heartbeats_from(master, TIMEOUT_S)
        assert beats, "the daemon wrote no HEARTBEAT to the serial device:\n" + d.log()
        assert beats[0].type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
        assert d.terminate() == 0


def test_run_listens_on_udp_for_a_bare_host_port() -> None:
    """``HOST:PORT`` is udpin for run too: a vehicle's heartbeat there gets the daemon's back."""
    port = free_udp_port()  # the daemon binds it
    vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_SURFACE_BOAT, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3
    ).pack(vehicle)
    parser = mavlink2.MAVLink(None)
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
        run_daemon("--connect", f"{LOOPBACK}:{port}", "--mission", MISSION) as d,
    ):
        sock.bind((LOOPBACK, 0))
        d.wait_for_line("link open", TIMEOUT_S)
        deadline = time.monotonic() + TIMEOUT_S
        got = None
        while got is None and time.monotonic() < deadline:
            sock.sendto(hb, (LOOPBACK, port))
            ready, _, _ = select.select([sock], [], [], 0.5)
            if ready:
                msgs = parser.parse_buffer(sock.recv(4096)) or []
                got = next((m for m in msgs if m.get_type() == "HEARTBEAT"), None)
        assert got is not None, "no answer from the daemon on udpin:HOST:PORT:\n" + d.log()
        assert got.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
        assert d.terminate() == 0


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("127.0.0.1:14550", Endpoint("udpin", host="127.0.0.1", port=14550)),
        ("udpin:0.0.0.0:14550", Endpoint("udpin", host="0.0.0.0", port=14550)),
        ("/dev/ttyAMA0:57600", Endpoint("serial", device="/dev/ttyAMA0", baud=57600)),
        ("/dev/ttyACM0,115200", Endpoint("serial", device="/dev/ttyACM0", baud=115200)),
    ],
)
def test_the_mission_commands_take_connect_from_the_flag_or_the_run_config(
    url: str, expected: Endpoint, tmp_path: Path
) -> None:
    """The string reaches parse_endpoint unchanged from ``--connect`` or from the ``connect:``
    of the service's config file, so it names the endpoint the daemon opens for it."""
    import argparse

    parser = argparse.ArgumentParser()
    register_mission(parser.add_subparsers())
    cfg = tmp_path / "config.yaml"
    cfg.write_text(f"connect: '{url}'\nmission: {MISSION}\n")
    for argv in (["--connect", url], ["--config", str(cfg)]):
        args = parser.parse_args(["mission", "download", "--out", "x.yaml", *argv])
        got, signing = link_settings(args)
        assert parse_endpoint(got) == expected and signing is None
