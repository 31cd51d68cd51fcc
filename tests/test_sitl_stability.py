"""usv-sitl survives what it accepts (issue 11 item 6): a stiff hull is sub-stepped, and a
numerical blow-up resets the hull and is reported as STATUSTEXT instead of ending the run.

The server is driven in process: datagrams go in through ``Server.receive`` and ticks are run
back to back; what it sends goes out over its real UDP link to a listener on 127.0.0.1.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.cli import build_parser, build_server
from sitl.environment import BLOWUP_TEXT
from sitl.server import Server
from usv_companion.vessel import CYBERSHIP2_PAPER


@contextmanager
def in_process_sitl(*args: str) -> Iterator[tuple[Server, socket.socket, mav.MAVLink]]:
    """A built (not running) usv-sitl whose one link sends to a listener socket we hold."""
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    argv = [*args, "--out", f"udp:127.0.0.1:{port}", "--speedup", "0"]
    server = build_server(build_parser().parse_args(argv))
    gcs = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    try:
        yield server, listener, gcs
    finally:
        server.close()
        listener.close()


def send(server: Server, gcs: mav.MAVLink, msg: mav.MAVLink_message) -> None:
    server.receive(server.links[0], msg.pack(gcs))


def arm_with_full_override(server: Server, gcs: mav.MAVLink) -> None:
    send(server, gcs, gcs.param_set_encode(1, 1, b"RC_OVERRIDE_TIME", -1, 9))
    send(server, gcs, gcs.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert server.autopilot.armed
    send(server, gcs, gcs.rc_channels_override_encode(1, 1, 2000, 0, 2000, 0, 0, 0, 0, 0))


def statustexts_until(listener: socket.socket, last: str) -> list[tuple[int, str]]:
    """Every STATUSTEXT the listener receives up to and including ``last`` (bounded wait)."""
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    found: list[tuple[int, str]] = []
    deadline = time.monotonic() + 5.0
    while not any(text == last for _, text in found):
        listener.settimeout(max(0.01, deadline - time.monotonic()))
        assert time.monotonic() < deadline, f"no STATUSTEXT {last!r}, got {found}"
        for msg in parser.parse_buffer(listener.recv(65535)) or []:
            if msg.get_type() == "STATUSTEXT":
                found.append((msg.severity, msg.text))
    return found


def test_full_steer_and_throttle_held_5_s_keeps_cybership2_finite_and_running() -> None:
    """The reported case: before the fix RK4 at 0.01 s went unstable at r ~ 330 rad/s and the
    server died at t = 3.12 s with ValueError (math domain error)."""
    with in_process_sitl("--vessel", "cybership2-paper") as (server, _listener, gcs):
        arm_with_full_override(server, gcs)
        for _ in range(round(5.0 / server.dt)):
            server.tick()
            assert all(math.isfinite(c) for c in server.world.state), server.world.state
        assert server.t >= 5.0 - 1e-9
        assert server.world.tau == (1500.0, 400.0)
        assert server.world.blowups == 0
        # the hull spins up with u ~ 0, so yaw is the first-order m33 r_dot = tau_r - d33 r
        m = CYBERSHIP2_PAPER
        expected = m.full_scale_tau_r / m.d33 * (1.0 - math.exp(-m.d33 / m.m33 * server.t))
        assert math.isclose(server.world.state[5], expected, rel_tol=0.02)
        assert math.isfinite(server.meas.r) and math.isfinite(server.meas.psi)


def test_a_blow_up_resets_the_hull_to_rest_sends_statustext_and_the_run_goes_on() -> None:
    with in_process_sitl("--vessel", "otter", "--initial", "3,4,30,1,0,0") as (
        server,
        listener,
        gcs,
    ):
        for _ in range(10):
            server.tick()
        pose = server.world.state[:3]
        t0 = server.t
        # a force model that overflows (as an absurd wind would): the state goes non-finite
        server.world.plant.disturbance = lambda t, state: (0.0, 0.0, math.inf)
        server.tick()
        assert server.world.blowups == 1
        assert server.world.state == (*pose, 0.0, 0.0, 0.0)
        assert math.isclose(server.t, t0 + server.dt) and math.isclose(server.world.t, server.t)
        texts = statustexts_until(listener, BLOWUP_TEXT)
        assert (mav.MAV_SEVERITY_CRITICAL, BLOWUP_TEXT) in texts
        assert len(BLOWUP_TEXT) <= 50
        assert "hull blow-ups: 1" in server.summary()
        # the run carries on: with the force model sane again nothing more is reported
        server.world.plant.disturbance = None
        for _ in range(20):
            server.tick()
        assert server.world.blowups == 1
        assert all(math.isfinite(c) for c in server.world.state)
        send(server, gcs, gcs.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        server.tick()  # arming queues "Throttle armed": everything sent before it is in
        later = statustexts_until(listener, "Throttle armed")
        assert BLOWUP_TEXT not in [text for _, text in later]
