"""The mission protocol over real UDP on 127.0.0.1 against usv-sitl's mission server:
YAML -> upload -> download -> YAML; through a QGC WPL file with the CLI; MAVProxy as the
uploader; 20 % datagram loss; and vehicles that never answer. Our side is always the asyncio
Link of :mod:`usv_companion.mission.exchange` (the daemon's own stack)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support import zygote
from tests.support.net import LOOPBACK, free_udp_port
from tests.support.sitl_proc import run_sitl
from usv_companion.cli import main
from usv_companion.errors import ProtocolError
from usv_companion.mission import exchange
from usv_companion.mission.exchange import LinkOptions, open_vehicle
from usv_companion.mission.items import document_to_yaml, items_to_document, mission_to_items
from usv_companion.mission.loader import load_mission
from usv_companion.mission.qgc import read_wpl

pytestmark = pytest.mark.loopback

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted(p.name for p in (ROOT / "missions").glob("*.yaml"))


def origin_arg(mission) -> str:
    return f"{mission.origin[0]},{mission.origin[1]}"


def upload_then_download(url: str, items, timeout_s: float = 0.5, retries: int = 8):
    """Both transfers on one link, as a ground station does: (upload Transfer, items)."""

    async def go():
        async with open_vehicle(
            url, heartbeat_timeout_s=10.0, timeout_s=timeout_s, retries=retries
        ) as v:
            up = await v.exchange.upload(items)
            return up, await v.exchange.download()

    return asyncio.run(go())


def comparable(items):
    """Items as the vehicle stores them, home aside (it is the vehicle's own)."""
    return [
        (
            i.seq,
            i.command,
            i.frame,
            i.param1,
            i.param2,
            i.param3,
            i.param4,
            i.x,
            i.y,
            i.z,
            i.autocontinue,
        )
        for i in items[1:]
    ]


@pytest.mark.parametrize("name", SHIPPED)
def test_yaml_upload_download_yaml_round_trip(name):
    m = load_mission(ROOT / "missions" / name)
    plan = mission_to_items(m)
    port = free_udp_port()  # our Link binds it (udpin)
    with run_sitl("--origin", origin_arg(m), outs=[port]):
        up, down = upload_then_download(f"udpin:{LOOPBACK}:{port}", plan.items)
    assert up.resends == 0 and len(down) == len(plan.items)
    assert comparable(down) == comparable(plan.items)
    sent = document_to_yaml(items_to_document(plan.items, m.name))
    got = document_to_yaml(items_to_document(down, m.name))
    assert got == sent
    back = load_mission(ROOT / "missions" / name)  # the file itself is untouched
    assert back.path.length == m.path.length


def test_upload_and_download_through_qgc_wpl_files_with_the_cli(tmp_path, capsys):
    src = ROOT / "missions" / "harbour-tour.yaml"
    wpl, got_wpl, got_yaml = (
        tmp_path / "tour.waypoints",
        tmp_path / "got.waypoints",
        tmp_path / "got.yaml",
    )
    assert main(["mission", "convert", str(src), str(wpl)]) == 0
    port = free_udp_port()  # the CLI binds it itself (udpin), so it cannot be ours first
    url = f"udpin:{LOOPBACK}:{port}"
    with run_sitl("--origin", "63.4389,10.399", outs=[port]):
        assert main(["mission", "upload", str(wpl), "--connect", url, "-v"]) == 0
        out = capsys.readouterr().out
        assert main(["mission", "download", "--connect", url, "--out", str(got_wpl)]) == 0
        bare = f"{LOOPBACK}:{port}"  # HOST:PORT is udpin, as for pymavlink and for `run`
        assert main(["mission", "download", "--connect", bare, "--out", str(got_yaml)]) == 0
    assert "-> MISSION_COUNT count=35" in out
    assert "<- MISSION_ACK MAV_MISSION_ACCEPTED" in out
    assert "uploaded 35 items in" in out
    assert ": MAV_MISSION_ACCEPTED, verified (read back in " in out
    assert out.index("<- MISSION_ACK MAV_MISSION_ACCEPTED") < out.index("-> MISSION_REQUEST_LIST")
    assert comparable(read_wpl(got_wpl.read_text())) == comparable(read_wpl(wpl.read_text()))
    m0, m1 = load_mission(src), load_mission(got_yaml)
    assert m1.frame == "global" and m1.end == "stop"
    assert m1.path.length == pytest.approx(m0.path.length, rel=0.002)


def test_mavproxy_uploads_a_wpl_file_that_we_download_intact(tmp_path):
    src = ROOT / "missions" / "lawnmower-survey.yaml"
    plan = mission_to_items(load_mission(src))
    wpl = tmp_path / "survey.waypoints"
    assert main(["mission", "convert", str(src), str(wpl)]) == 0
    mp_port = free_udp_port()  # MAVProxy binds it (udpin)
    port = free_udp_port()  # and our Link this one
    with run_sitl("--origin", "63.4389,10.399", outs=[port, mp_port]):
        lines: list[str] = []
        cond = threading.Condition()
        proc = subprocess.Popen(
            [
                sys.executable,
                str(Path(sys.executable).parent / "mavproxy.py"),
                f"--master=udpin:{LOOPBACK}:{mp_port}",
                f"--state-basedir={tmp_path}",
                "--default-modules=wp,link",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=tmp_path,
        )

        def read() -> None:
            assert proc.stdout is not None
            for raw in proc.stdout:
                with cond:
                    lines.append(raw.rstrip())
                    cond.notify_all()

        reader = threading.Thread(target=read, daemon=True)
        reader.start()

        def wait_line(text: str, timeout: float) -> str:
            deadline = time.monotonic() + timeout
            with cond:
                while True:
                    hit = next((ln for ln in lines if text in ln), None)
                    if hit is not None:
                        return hit
                    left = deadline - time.monotonic()
                    assert left > 0, f"MAVProxy printed no {text!r}:\n" + "\n".join(lines)
                    cond.wait(min(left, 0.2))

        try:
            wait_line("online system 1", 20.0)
            assert proc.stdin is not None
            proc.stdin.write(f"wp load {wpl}\n")
            proc.stdin.flush()
            wait_line("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 20.0)
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5.0)
            reader.join(timeout=2.0)
        down = exchange.download_mission(
            f"udpin:{LOOPBACK}:{port}", LinkOptions(heartbeat_timeout_s=10.0, timeout_s=0.5)
        )
    assert any(f"Sent all {len(plan.items)} waypoints" in ln for ln in lines)
    got, want = comparable(down.items), comparable(plan.items)
    assert [g[:7] for g in got] == [w[:7] for w in want]
    # MAVProxy truncates degrees * 1e7 to an integer where we round: at most 1e-7 deg apart
    pairs = zip(got, want, strict=True)
    assert all(abs(g[7] - w[7]) <= 1 and abs(g[8] - w[8]) <= 1 for g, w in pairs)


def test_upload_completes_with_20_percent_of_datagrams_dropped():
    m = load_mission(ROOT / "missions" / "lawnmower-survey.yaml")
    plan = mission_to_items(m)
    port = free_udp_port()
    with run_sitl("--origin", origin_arg(m), "--drop-rate", "0.2", outs=[port], seed=7):
        up, down = upload_then_download(
            f"udpin:{LOOPBACK}:{port}", plan.items, timeout_s=0.3, retries=12
        )
    assert up.resends > 0  # the loss was real and the retries repaired it
    assert comparable(down) == comparable(plan.items)


@contextlib.contextmanager
def heartbeat_only_vehicle(port: int):
    """A peer that sends an autopilot HEARTBEAT to ``port`` every 0.2 s and never answers."""
    peer = mavutil.mavlink_connection(
        f"udpout:{LOOPBACK}:{port}", source_system=1, source_component=1, dialect="ardupilotmega"
    )
    stop = threading.Event()

    def beat() -> None:
        while not stop.is_set():
            peer.mav.heartbeat_send(
                mavlink2.MAV_TYPE_SURFACE_BOAT, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0
            )
            stop.wait(0.2)

    t = threading.Thread(target=beat, daemon=True)
    t.start()
    try:
        yield
    finally:
        stop.set()
        t.join(timeout=2.0)
        peer.close()


def test_a_vehicle_that_never_answers_the_mission_protocol_times_out_clearly():
    items = mission_to_items(load_mission(ROOT / "missions" / "paper-case2-line.yaml")).items
    port = free_udp_port()
    opts = LinkOptions(heartbeat_timeout_s=5.0, timeout_s=0.25, retries=3)
    with heartbeat_only_vehicle(port):
        start = time.monotonic()
        with pytest.raises(ProtocolError) as info:
            exchange.upload_mission(f"udpin:{LOOPBACK}:{port}", items, opts)
        elapsed = time.monotonic() - start
    assert str(info.value) == (
        "timeout: no MISSION_REQUEST for item 0 after MISSION_COUNT (no answer after 4 tries, "
        "0.25 s apart)"
    )
    assert elapsed < 3.0  # bounded: a heartbeat (0.2 s), (retries + 1) x timeout, scheduling


def test_no_vehicle_at_all_is_a_clear_timeout_from_the_cli(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOOPBACK, 0))  # reserve nothing: pick a port and let the CLI listen on it
        port = s.getsockname()[1]
    start = time.monotonic()
    code = main(
        [
            "mission",
            "upload",
            str(ROOT / "missions" / "paper-case2-line.yaml"),
            "--connect",
            f"udpin:{LOOPBACK}:{port}",
            "--heartbeat-timeout",
            "1",
        ]
    )
    elapsed = time.monotonic() - start
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip() == (
        f"usv-companion: upload failed: timeout: no HEARTBEAT from a vehicle on "
        f"udpin:{LOOPBACK}:{port} within 1 s (is it running, and is this the right --connect?)"
    )
    assert elapsed < 3.0


def test_fetch_vehicle_mission_gives_a_mission_for_run_mission_vehicle():
    m = load_mission(ROOT / "missions" / "figure-eight.yaml")
    plan = mission_to_items(m)
    fetch_port = free_udp_port()  # fetch_vehicle_mission opens its own link (udpin)
    port = free_udp_port()
    with run_sitl("--origin", origin_arg(m), outs=[port, fetch_port]):
        exchange.upload_mission(
            f"udpin:{LOOPBACK}:{port}", plan.items, LinkOptions(heartbeat_timeout_s=10.0)
        )
        got = exchange.fetch_vehicle_mission(f"udpin:{LOOPBACK}:{fetch_port}", template=m)
    assert got.end == "loop" and got.path.closed
    assert got.guidance == m.guidance and got.vessel == m.vessel
    assert got.path.length == pytest.approx(m.path.length, rel=0.005)


class NanItemVehicle:
    """A hostile vehicle on its own 127.0.0.1 UDP socket: it beats like an autopilot and
    answers a mission download with a legacy MISSION_ITEM whose x/y are NaN (item 1)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.peer: tuple[str, int] | None = None
        self.asked: list[str] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)

    def _send(self, msg) -> None:
        if self.peer is not None:
            self.sock.sendto(msg.pack(self.mav), self.peer)

    def _answer(self, msg) -> None:
        t = msg.get_type()
        if t == "MISSION_REQUEST_LIST":
            self.asked.append(t)
            self._send(mavlink2.MAVLink_mission_count_message(255, 190, 2, 0))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self.asked.append(f"{t} {msg.seq}")
            x, y = (63.4389, 10.399) if msg.seq == 0 else (float("nan"), float("nan"))
            frame = 0 if msg.seq == 0 else 3
            item = mavlink2.MAVLink_mission_item_message(
                255, 190, msg.seq, frame, 16, 0, 1, 0, 0, 0, 0, x, y, 0, 0
            )
            self._send(item)

    def _serve(self) -> None:
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        beat = time.monotonic()
        while not self.stop.is_set():
            if time.monotonic() >= beat:
                beat += 0.2
                self._send(
                    mavlink2.MAVLink_heartbeat_message(
                        mavlink2.MAV_TYPE_SURFACE_BOAT,
                        mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        0,
                        0,
                        0,
                        3,
                    )
                )
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            self.peer = addr
            for msg in parser.parse_buffer(data) or []:
                self._answer(msg)

    def __enter__(self) -> NanItemVehicle:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(timeout=2.0)
        self.sock.close()


@pytest.mark.parametrize(
    "command",
    [
        ["mission", "download", "--out", "{tmp}/got.yaml"],
        ["run", "--mission", "vehicle"],
    ],
)
def test_a_nan_mission_item_ends_the_cli_by_name_without_a_traceback(command, tmp_path):
    """Issue 11.5: under systemd a traceback here meant five restarts and a failed unit."""
    with NanItemVehicle() as vehicle:
        args = [a.replace("{tmp}", str(tmp_path)) for a in command]
        url = f"udpout:{LOOPBACK}:{vehicle.port}"
        proc = zygote.run(
            [sys.executable, "-m", "usv_companion.cli", *args, "--connect", url],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=ROOT,
        )
    assert "MISSION_REQUEST_INT 1" in vehicle.asked  # the hostile item was really sent
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert (
        "the vehicle sent a bad mission item: MISSION_ITEM seq 1 (MAV_CMD_NAV_WAYPOINT) has "
        "x (latitude) = nan: not a number where the command needs a position"
    ) in proc.stderr
    assert not (tmp_path / "got.yaml").exists()
