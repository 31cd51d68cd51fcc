"""MAVLink 2 signing over real UDP on 127.0.0.1: a signed usv-sitl, signed and unsigned peers.

The vehicle signs what it sends and acts only on frames signed with its key; an injector that
forges the ground station's sysid, without the key or with another one, changes nothing.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from tests.support import zygote
from tests.support.daemon_proc import run_daemon
from tests.support.mavrelay import MavRelay
from tests.support.sitl_proc import (
    command,
    connect,
    drain,
    mavlink_listener,
    run_sitl,
    sitl_command,
    wait_msg,
)
from usv_companion.mavlink.signing import Signer

pytestmark = pytest.mark.loopback

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))
ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
ACCEPTED = mav.MAV_RESULT_ACCEPTED
STOP_TIMEOUT_S = 10.0


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    path = tmp_path / "signing.key"
    path.write_text(KEY.hex() + "\n")
    path.chmod(0o600)
    return path


def _sign(conn: object, key: bytes) -> Signer:
    signer = Signer(key)
    signer.apply(conn.mav)  # type: ignore[attr-defined]
    return signer


def _signed(msg: object) -> bool:
    return bool(msg.get_header().incompat_flags & mav.MAVLINK_IFLAG_SIGNED)  # type: ignore[attr-defined]


def _mission_count(conn: object) -> int:
    conn.mav.mission_request_list_send(1, 1, 0)  # type: ignore[attr-defined]
    return int(wait_msg(conn, "MISSION_COUNT").count)  # type: ignore[arg-type, attr-defined]


def test_a_signed_ground_station_and_a_signed_sitl_work_together(key_file: Path) -> None:
    with (
        mavlink_listener(source_system=255) as (gcs, port),
        run_sitl("--signing-key", str(key_file), outs=[port], speedup=4) as sitl,
    ):
        gcs_signer = _sign(gcs, KEY)
        hb = connect(gcs)
        assert _signed(hb)
        assert command(gcs, ARM, 1) == ACCEPTED
        gcs.mav.rc_channels_override_send(1, 1, 1600, 0, 1700, 0, 0, 0, 0, 0)
        on = wait_msg(gcs, "SERVO_OUTPUT_RAW", cond=lambda m: m.servo3_raw == 1700)
        assert on.servo1_raw == 1600
        assert gcs.mav.signing.goodsig_count > 0
        assert not gcs_signer.rejected and gcs.mav.signing.badsig_count == 0
        assert sitl.terminate(STOP_TIMEOUT_S) == 0
        summary = sitl.wait_for_line("usv-sitl: stopped")
        assert "signature" not in summary, summary


@pytest.mark.parametrize("injector_key", [None, OTHER_KEY], ids=["unsigned", "wrong-key"])
def test_forged_overrides_and_a_foreign_mission_upload_are_ignored(
    key_file: Path, injector_key: bytes | None
) -> None:
    with (
        mavlink_listener(source_system=255) as (gcs, port),
        mavlink_listener(source_system=255) as (injector, port2),  # forges the GCS sysid
        run_sitl("--signing-key", str(key_file), outs=[port, port2], speedup=4) as sitl,
    ):
        _sign(gcs, KEY)
        if injector_key is not None:
            _sign(injector, injector_key)
            # It signs with its own key but still reads everything, to see any answer.
            injector.mav.signing.allow_unsigned_callback = lambda _mav, _msg_id: True
        connect(gcs)
        connect(injector)  # it hears the vehicle: signed frames parse without the key
        assert command(gcs, ARM, 1) == ACCEPTED
        count_before = _mission_count(gcs)
        drain(injector)

        # The injector tries to drive the boat and to replace its mission.
        for _ in range(20):
            injector.mav.rc_channels_override_send(1, 1, 1900, 0, 1900, 0, 0, 0, 0, 0)
        injector.mav.mission_count_send(1, 1, 3, 0)
        injector.mav.command_long_send(1, 1, ARM, 0, 0, 0, 0, 0, 0, 0, 0)  # disarm

        # For one simulated second the outputs stay neutral and the boat stays armed.
        first = wait_msg(gcs, "SERVO_OUTPUT_RAW")
        t0 = first.time_usec
        while True:
            out = wait_msg(gcs, "SERVO_OUTPUT_RAW")
            assert (out.servo1_raw, out.servo3_raw) == (1500, 1500)
            if out.time_usec > t0 + 1_000_000:
                break
        hb = wait_msg(gcs, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 1)
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        # No answer ever reached the injector: no mission request, no command ack.
        assert injector.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST"]) is None
        assert injector.recv_match(type="COMMAND_ACK") is None
        assert _mission_count(gcs) == count_before

        # The signed ground station still drives it.
        gcs.mav.rc_channels_override_send(1, 1, 1500, 0, 1650, 0, 0, 0, 0, 0)
        wait_msg(gcs, "SERVO_OUTPUT_RAW", cond=lambda m: m.servo3_raw == 1650)

        assert sitl.terminate(STOP_TIMEOUT_S) == 0
        summary = sitl.wait_for_line("usv-sitl: stopped")
        assert "RC_CHANNELS_OVERRIDE: unsigned or bad signature: 20" in summary, summary
        assert "MISSION_COUNT: unsigned or bad signature: 1" in summary, summary
        assert "COMMAND_LONG: unsigned or bad signature: 1" in summary, summary


def test_a_bad_key_file_stops_usv_sitl_at_start(tmp_path: Path) -> None:
    short = tmp_path / "short.key"
    short.write_text("abcd" * 8 + "\n")
    res = zygote.run(
        sitl_command("--signing-key", str(short), outs=[9]),
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert res.returncode == 2
    assert f"{short}: a signing key is 32 bytes; 32 hex digits give 16" in res.stderr


# ---------------------------------------------------------------- the daemon and the SITL

MISSION = str(Path(__file__).resolve().parents[1] / "missions" / "paper-case2-line.yaml")


def _daemon_config(tmp_path: Path, key_path: Path, relay: MavRelay) -> str:
    cfg = tmp_path / "config.yaml"
    cfg.write_text(
        f"connect: udpout:127.0.0.1:{relay.daemon_port}\n"
        f"mission: {MISSION}\n"
        "output: manual-rc\n"
        "signing:\n"
        f"  key_file: {key_path}\n"
        f"  timestamp_file: {tmp_path / 'signing-timestamp'}\n"
    )
    return str(cfg)


def test_a_signed_daemon_and_a_signed_sitl_work_together(key_file: Path, tmp_path: Path) -> None:
    """Every exchange of the start-up goes through signed: the vehicle's heartbeat (READY), the
    parameter read of MAV_GCS_SYSID and the stream-rate commands with their ACKs."""
    with (
        MavRelay() as relay,
        run_sitl("--signing-key", str(key_file), outs=[relay.sitl_port], speedup=1) as sitl,
        run_daemon("--config", _daemon_config(tmp_path, key_file, relay)) as d,
    ):
        d.wait_for_line("MAV_GCS_SYSID is 255", timeout=30)  # PARAM_REQUEST_READ answered
        d.wait_for_line("stream ATTITUDE: granted", timeout=30)  # COMMAND_LONG acknowledged
        d.wait_for_line("-> READY", timeout=30)
        sent = relay.wait_for(
            "to_vehicle", lambda m: m.get_type() == "HEARTBEAT", timeout=5, what="heartbeat"
        )
        assert _signed(sent.msg), "the daemon's frames are not signed"
        got = relay.wait_for(
            "from_vehicle", lambda m: m.get_type() == "ATTITUDE", timeout=5, what="attitude"
        )
        assert _signed(got.msg)
        assert d.terminate(timeout=10.0) == 0
        assert sitl.terminate(STOP_TIMEOUT_S) == 0
        summary = sitl.wait_for_line("usv-sitl: stopped")
    assert "signature" not in summary, summary
    assert "does not match" not in d.log()
    # The last timestamp used is on disk for the next start, no earlier than what was sent.
    sent_ts = int.from_bytes(sent.msg.get_msgbuf()[-12:-6], "little")
    assert int((tmp_path / "signing-timestamp").read_text()) >= sent_ts


def test_a_wrong_key_fails_loudly_at_start(tmp_path: Path) -> None:
    vehicle_key = tmp_path / "vehicle.key"
    vehicle_key.write_text(OTHER_KEY.hex())
    ours = tmp_path / "ours.key"
    ours.write_text(KEY.hex())
    ours.chmod(0o600)
    with (
        MavRelay() as relay,
        run_sitl("--signing-key", str(vehicle_key), outs=[relay.sitl_port], speedup=1),
        run_daemon("--config", _daemon_config(tmp_path, ours, relay)) as d,
    ):
        d.wait_for_line("does not match the vehicle", timeout=20)
        code = d.proc.wait(timeout=10)
    assert code != 0
    assert str(ours) in d.log()


def test_the_signed_daemon_rejects_and_counts_forged_telemetry_and_commands(
    key_file: Path, tmp_path: Path
) -> None:
    """Unsigned frames posing as the vehicle (a mode change to HOLD, a position 1 km away, a
    mission count) are dropped and counted; the daemon's picture of the vehicle stays true."""
    forger = mav.MAVLink(None, srcSystem=1, srcComponent=1)  # the vehicle's ids, no key
    frames = [
        forger.heartbeat_encode(
            mav.MAV_TYPE_SURFACE_BOAT, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 4
        ).pack(forger),
        forger.local_position_ned_encode(1000, 1000.0, 1000.0, 0, 5.0, 5.0, 0).pack(forger),
        forger.mission_count_encode(255, 191, 7, 0).pack(forger),
    ]
    with (
        MavRelay() as relay,
        run_sitl("--signing-key", str(key_file), outs=[relay.sitl_port], speedup=1),
        run_daemon("--config", _daemon_config(tmp_path, key_file, relay)) as d,
    ):
        d.wait_for_line("-> READY", timeout=30)
        assert relay.daemon_addr is not None
        # The forger shares the vehicle's side of the link, as on a radio or a serial line.
        for _ in range(10):
            for frame in frames:
                relay.daemon_sock.sendto(frame, relay.daemon_addr)
        # The daemon keeps hearing the real vehicle: a signed heartbeat after the forgeries.
        t_forged = time.monotonic()
        relay.wait_for(
            "from_vehicle", lambda m: m.get_type() == "HEARTBEAT", timeout=5, after=t_forged
        )
        assert d.terminate(timeout=10.0) == 0
    report = d.stdout()
    assert "bad signature 30" in report, report
    assert "-> WAITING_LINK" not in d.log() and "HOLD" not in d.log()


# ---------------------------------------------------------------- mission upload / download

WPL_MISSION = Path(__file__).resolve().parents[1] / "missions" / "harbour-tour.yaml"


def test_signed_mission_upload_and_download_round_trip_against_a_signed_sitl(
    key_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``mission upload --signing-key`` then ``mission download --config`` (its signing
    section): the vehicle acts only on signed frames, so the round trip proves both sign."""
    from tests.support.net import LOOPBACK, free_udp_port
    from usv_companion.cli import main
    from usv_companion.mission.qgc import read_wpl

    wpl, got = tmp_path / "tour.waypoints", tmp_path / "got.waypoints"
    assert main(["mission", "convert", str(WPL_MISSION), str(wpl)]) == 0
    port = free_udp_port()  # the CLI's Link binds it (udpin)
    url = f"udpin:{LOOPBACK}:{port}"
    cfg = tmp_path / "config.yaml"
    cfg.write_text(
        f"connect: {url}\nsigning:\n  key_file: {key_file}\n"
        f"  timestamp_file: {tmp_path / 'signing-timestamp'}\n"
    )
    with run_sitl(
        "--signing-key", str(key_file), "--origin", "63.4389,10.399", outs=[port], speedup=4
    ) as sitl:
        up = ["mission", "upload", str(wpl), "--connect", url, "--signing-key", str(key_file)]
        assert main(up) == 0
        assert main(["mission", "download", "--config", str(cfg), "--out", str(got)]) == 0
        out = capsys.readouterr().out
        assert sitl.terminate(STOP_TIMEOUT_S) == 0
        summary = sitl.wait_for_line("usv-sitl: stopped")
    assert f"vehicle: system 1, component 1 on {url}, signed" in out
    assert "uploaded 35 items in" in out and "downloaded 35 items in" in out
    sent, back = read_wpl(wpl.read_text()), read_wpl(got.read_text())
    fields = [(i.command, i.x, i.y) for i in sent[1:]]
    assert [(i.command, i.x, i.y) for i in back[1:]] == fields
    assert "signature" not in summary, summary  # the vehicle rejected nothing of ours
    assert int((tmp_path / "signing-timestamp").read_text()) > 0  # saved for the next start


def test_an_unsigned_mission_download_from_a_signed_sitl_says_to_give_the_key(
    key_file: Path, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from tests.support.net import LOOPBACK, free_udp_port
    from usv_companion.cli import main

    port = free_udp_port()
    url = f"udpin:{LOOPBACK}:{port}"
    with run_sitl("--signing-key", str(key_file), outs=[port], speedup=4):
        argv = ["mission", "download", "--connect", url, "--out", str(tmp_path / "x.yaml")]
        code = main([*argv, "--timeout", "0.2", "--retries", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert "timeout: no MISSION_COUNT after MISSION_REQUEST_LIST" in err
    assert "the vehicle signs its messages" in err and "--signing-key FILE" in err


def test_a_mission_download_with_the_wrong_key_names_the_key_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.support.net import LOOPBACK, free_udp_port
    from usv_companion.cli import main

    vehicle_key, ours = tmp_path / "vehicle.key", tmp_path / "ours.key"
    vehicle_key.write_text(OTHER_KEY.hex())
    ours.write_text(KEY.hex())
    ours.chmod(0o600)
    port = free_udp_port()
    url = f"udpin:{LOOPBACK}:{port}"
    with run_sitl("--signing-key", str(vehicle_key), outs=[port], speedup=4):
        argv = ["mission", "download", "--connect", url, "--out", str(tmp_path / "x.yaml")]
        code = main([*argv, "--signing-key", str(ours), "--heartbeat-timeout", "4"])
    err = capsys.readouterr().err
    assert code == 2
    assert f"does not verify with the key in {ours}" in err, err
