"""The daemon against the real autopilot: ArduPilot Rover 4.7 SITL (boat frames), each test in
its own network namespace (tests/support/ardupilot.py). Skipped, with the reason, when
ARDUPILOT_SITL is not set or ``unshare -n`` is not permitted."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import numpy as np
import pymap3d
import pytest
from pymavlink import mavutil

from tests.support.ardupilot import (
    HOME_LAT_DEG,
    HOME_LON_DEG,
    PORT_SERIAL0,
    ArduPilotSitl,
    ardupilot_sitl,
    read_param,
    request_interval,
    wait_message,
)
from tests.support.daemon_proc import REPO_ROOT

__all__ = ["ardupilot_sitl"]  # the fixture, imported for pytest

pytestmark = [pytest.mark.ardupilot, pytest.mark.slow]

MISSION = "missions/paper-case2-line.yaml"
SHIPPED_FOR_UPLOAD = ["missions/harbour-tour.yaml", "missions/paper-case1-circle.yaml"]
CLI = [sys.executable, "-m", "usv_companion.cli"]
# The mission's line, local frame (x north, y east, m) about its origin 63.4389, 10.3990 (= home)
LINE_FROM = np.array([0.0, 0.0])
LINE_TO = np.array([400.0, 400.0])
SETTLE_S = 30.0  # from ENGAGED to the start of the steady window (s, wall = simulated)
WINDOW_S = 25.0  # length of the steady window (s)
Y_E_BOUND_M = 5.0
RC_OVERRIDE_TIME_S = 3.0  # calm-boat.parm

# SERVOn_FUNCTION values (ArduPilot libraries/SRV_Channel/SRV_Channel.h, enum Aux_servo_function_t)
GROUND_STEERING = 26
THROTTLE = 70
THROTTLE_LEFT = 73
THROTTLE_RIGHT = 74


@pytest.mark.parametrize(
    ("ardupilot_sitl", "servo1", "servo3"),
    [
        ("motorboat", GROUND_STEERING, THROTTLE),
        ("motorboat-skid", THROTTLE_LEFT, THROTTLE_RIGHT),
    ],
    indirect=["ardupilot_sitl"],
)
def test_parameters_from_the_vehicle(ardupilot_sitl: ArduPilotSitl, servo1: int, servo3: int):
    link = ardupilot_sitl.link
    gcs = read_param(link, "MAV_GCS_SYSID")
    name = "MAV_GCS_SYSID"
    if gcs is None:  # ArduPilot before 4.7
        gcs, name = read_param(link, "SYSID_MYGCS"), "SYSID_MYGCS"
    print(
        f"\n{ardupilot_sitl.frame}: ready (EKF absolute position) after "
        f"{ardupilot_sitl.ready_s:.1f} s; {name}={gcs}"
    )
    assert gcs == 255, f"{name} read {gcs}, calm-boat.parm sets 255"
    assert read_param(link, "SERVO1_FUNCTION") == servo1
    assert read_param(link, "SERVO3_FUNCTION") == servo3
    assert read_param(link, "SIM_SPEEDUP") == 1.0


def _cross_track(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """(along-track s, cross-track y_e) of a position to the mission's line (m); y_e > 0 to the
    right of the line's direction (NED: x north, y east)."""
    n, e, _ = pymap3d.geodetic2ned(lat_deg, lon_deg, 0.0, HOME_LAT_DEG, HOME_LON_DEG, 0.0)
    d = LINE_TO - LINE_FROM
    t = d / np.linalg.norm(d)
    p = np.array([n, e]) - LINE_FROM
    return float(p @ t), float(t[0] * p[1] - t[1] * p[0])


def test_daemon_follows_the_line_on_ardupilot(ardupilot_sitl: ArduPilotSitl):
    sitl = ardupilot_sitl
    obs = sitl.link  # observer on SERIAL1 (5762): ArduPilot's own telemetry
    request_interval(obs, mavutil.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10.0)
    request_interval(obs, mavutil.mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 10.0)
    daemon = sitl.run_daemon(
        "--connect",
        f"tcp:127.0.0.1:{PORT_SERIAL0}",
        "--mission",
        MISSION,
        "--output",
        "manual-rc",
        "--auto-engage",
    )
    t_start = time.monotonic()
    t_engaged, _ = daemon.wait_for_line("-> ENGAGED", timeout=30)
    engage_s = t_engaged - t_start

    samples: list[tuple[float, float, float]] = []  # (t from ENGAGED, s, y_e)
    end = t_engaged + SETTLE_S + WINDOW_S
    while (now := time.monotonic()) < end:
        msg = wait_message(obs, "GLOBAL_POSITION_INT", end - now)
        if msg is None:
            break
        s, y_e = _cross_track(msg.lat * 1e-7, msg.lon * 1e-7)
        samples.append((time.monotonic() - t_engaged, s, y_e))
    assert daemon.proc.poll() is None, "the daemon stopped:\n" + daemon.log()
    arr = np.array(samples)
    steady = arr[arr[:, 0] >= SETTLE_S]
    assert len(steady) > 5 * WINDOW_S, f"only {len(steady)} GLOBAL_POSITION_INT in the window"
    rms = math.sqrt(float(np.mean(steady[:, 2] ** 2)))
    mean = float(np.mean(steady[:, 2]))
    speed = (steady[-1, 1] - steady[0, 1]) / (steady[-1, 0] - steady[0, 0])
    print(
        f"\nengaged {engage_s:.1f} s after start; steady y_e ({SETTLE_S:.0f}-"
        f"{SETTLE_S + WINDOW_S:.0f} s after ENGAGED, {len(steady)} samples): "
        f"RMS {rms:.3f} m, mean {mean:+.3f} m, max |y_e| {np.max(np.abs(steady[:, 2])):.3f} m; "
        f"speed along the line {speed:.2f} m/s; s {steady[0, 1]:.0f} -> {steady[-1, 1]:.0f} m"
    )
    assert np.max(np.abs(steady[:, 2])) < Y_E_BOUND_M, "cross-track error not bounded"
    assert steady[-1, 1] - steady[0, 1] > 0.5 * WINDOW_S, "the boat did not move along the line"

    # SIGTERM: the daemon leaves the throttle at neutral (SERVO3 = trim 1500 on a rudder boat)
    busy = wait_message(obs, "SERVO_OUTPUT_RAW", 2.0)
    assert busy is not None and abs(busy.servo3_raw - 1500) > 20, "no thrust while engaged?"
    code = daemon.terminate(timeout=10)
    after: list[tuple[float, int, int]] = []  # (t from SIGTERM, SERVO1, SERVO3)
    t_term = time.monotonic()

    def back_to_neutral(m: object) -> bool:
        after.append((time.monotonic() - t_term, m.servo1_raw, m.servo3_raw))  # type: ignore[attr-defined]
        return abs(m.servo3_raw - 1500) <= 5  # type: ignore[attr-defined]

    neutral = wait_message(obs, "SERVO_OUTPUT_RAW", 5.0, back_to_neutral)
    assert "shutdown: neutral set-point sent" in daemon.log()
    assert code == 0
    assert neutral is not None, (
        f"throttle did not return to neutral within 5 s of SIGTERM: SERVO_OUTPUT_RAW "
        f"{after[-20:]}\n" + daemon.log()[-3000:]
    )
    t_neutral = after[-1][0]
    print(
        f"SIGTERM: exit {code}; SERVO3 {busy.servo3_raw} -> {neutral.servo3_raw} us "
        f"{t_neutral:.2f} s after the daemon exited"
    )
    # Before the daemon lingered on TCP after its last neutral (TCP_LINGER_S in
    # usv_companion/daemon/service.py), that neutral was lost to the RST of closing with
    # unread telemetry, and the throttle stayed up until the override lapsed
    # (RC_OVERRIDE_TIME = 3 s, calm-boat.parm): 2.8-2.9 s after exit, measured.
    assert t_neutral < 1.0, f"neutral only {t_neutral:.2f} s after the daemon exited"


@pytest.mark.parametrize("ardupilot_sitl", ["motorboat"], indirect=True)
@pytest.mark.parametrize("mission", SHIPPED_FOR_UPLOAD)
def test_mission_upload_is_verified_and_downloads_intact_on_ardupilot(
    ardupilot_sitl: ArduPilotSitl, mission: str, tmp_path
) -> None:
    """`mission upload` reads the mission back and compares it item by item (the verification
    has to agree with how ArduPilot stores items, AP_Mission::mission_cmd_to_mavlink_int), and
    `mission download` gets the same path back."""
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    url = f"tcp:127.0.0.1:{PORT_SERIAL0}"
    up = ardupilot_sitl.popen(
        [*CLI, "mission", "upload", mission, "--connect", url],
        cwd=str(REPO_ROOT),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    out, err = up.communicate(timeout=60)
    print(out, err)
    assert up.returncode == 0, err
    assert "verified" in out + err
    got = tmp_path / "back.yaml"
    down = ardupilot_sitl.popen(
        [*CLI, "mission", "download", "--out", str(got), "--connect", url],
        cwd=str(REPO_ROOT),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    out, err = down.communicate(timeout=60)
    assert down.returncode == 0, err
    from usv_companion.mission.geodesy import LocalFrame
    from usv_companion.mission.loader import load_mission

    sent, back = load_mission(REPO_ROOT / mission), load_mission(got)
    assert back.path.length == pytest.approx(sent.path.length, rel=1e-3)
    # each mission in its own local frame (the download's is the vehicle's home): compare on
    # the ground, as geodetic points, in the sent mission's frame: every point of the path that
    # came back lies on the path that was sent (arc lengths may differ by 1e-3, as above).
    # Rebuilding a smooth corner from its MAVLink items moves it by up to ~0.3 m (the same
    # items verify, so this is the YAML -> items -> mission conversion, not the vehicle).
    f_sent, f_back = LocalFrame(*sent.origin), LocalFrame(*back.origin)
    worst = 0.0
    for s in np.linspace(0.0, back.path.length, 400):
        b = back.path.eval(float(s))
        lat, lon = f_back.to_global(b.x, b.y)
        bx, by = f_sent.to_local(lat, lon)
        a = sent.path.eval(sent.path.project(float(bx), float(by)))
        worst = max(worst, math.hypot(a.x - bx, a.y - by))
    print(f"{mission}: farthest point of the downloaded path from the sent one {worst:.3f} m")
    assert worst < 0.5


# --- the propulsion check and the rudder profile (issue 12, items 2-3) --------------------------


@pytest.mark.parametrize("ardupilot_sitl", ["motorboat-skid"], indirect=True)
def test_the_propulsion_check_refuses_a_rudder_profile_on_the_skid_frame(
    ardupilot_sitl: ArduPilotSitl,
):
    """SERVO1/3_FUNCTION 73/74 (rover-skid.parm): the rudder profile is refused with what the
    vehicle has and what the profile says; the Otter's (skid) is accepted."""
    url = f"tcp:127.0.0.1:{PORT_SERIAL0}"
    wrong = ardupilot_sitl.run_daemon(
        "--connect", url, "--mission", MISSION, "--vessel", "ardupilot-motorboat", "--auto-engage"
    )
    _, line = wrong.wait_for_line("refusing to engage", timeout=30)
    print(f"\n{line}")
    assert "SERVO1=73 (ThrottleLeft), SERVO3=74 (ThrottleRight): a skid boat" in line
    assert "profile 'ardupilot-motorboat' says propulsion rudder" in line
    assert wrong.terminate(timeout=10) == 0
    assert "-> ENGAGED" not in wrong.log()
    right = ardupilot_sitl.run_daemon(
        "--connect", url, "--mission", "missions/tight-corners.yaml", "--vessel", "otter"
    )
    _, line = right.wait_for_line("propulsion: the vehicle has skid", timeout=30)
    right.wait_for_line("-> READY", timeout=30)
    assert "refusing" not in right.log()
    assert right.terminate(timeout=10) == 0


SPEED_M_S = 5.0  # the Case 2 line's speed


@pytest.mark.parametrize(
    ("ardupilot_sitl", "vessel", "output", "propulsion"),
    [
        ("motorboat", "ardupilot-motorboat", "manual-rc", "rudder"),
        ("motorboat", "ardupilot-motorboat", "guided-rate", "rudder"),
        ("motorboat-skid", "ardupilot-motorboat-skid", "manual-rc", "skid"),
    ],
    indirect=["ardupilot_sitl"],
)
def test_the_case2_line_on_the_motorboat_with_its_rudder_profile(
    ardupilot_sitl: ArduPilotSitl, vessel: str, output: str, propulsion: str
):
    """The frame's own profile (integral action on speed, course and cross-track): the steady
    cross-track error and the speed along the line, from ArduPilot's own telemetry on a second
    port. The goals of issue 12 (RMS <= 0.05 m, |mean| <= 0.02 m, speed within 2 %) are
    printed; the assertions are the bounds this test guarantees, far from the measured figures.
    ``ARDUPILOT_RUN_LOG=FILE`` keeps the daemon's run log."""
    sitl = ardupilot_sitl
    obs = sitl.link
    request_interval(obs, mavutil.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10.0)
    daemon = sitl.run_daemon(
        "--connect",
        f"tcp:127.0.0.1:{PORT_SERIAL0}",
        "--mission",
        MISSION,
        "--vessel",
        vessel,
        "--output",
        output,
        "--auto-engage",
        *(["--log", os.environ["ARDUPILOT_RUN_LOG"]] if "ARDUPILOT_RUN_LOG" in os.environ else []),
    )
    daemon.wait_for_line(f"propulsion: the vehicle has {propulsion}", timeout=30)
    t_engaged, _ = daemon.wait_for_line("-> ENGAGED", timeout=30)
    samples: list[tuple[float, float, float]] = []
    end = t_engaged + SETTLE_S + WINDOW_S
    while (now := time.monotonic()) < end:
        msg = wait_message(obs, "GLOBAL_POSITION_INT", end - now)
        if msg is None:
            break
        s, y_e = _cross_track(msg.lat * 1e-7, msg.lon * 1e-7)
        samples.append((time.monotonic() - t_engaged, s, y_e))
    assert daemon.proc.poll() is None, "the daemon stopped:\n" + daemon.log()
    arr = np.array(samples)
    steady = arr[arr[:, 0] >= SETTLE_S]
    assert len(steady) > 5 * WINDOW_S
    rms = math.sqrt(float(np.mean(steady[:, 2] ** 2)))
    mean = float(np.mean(steady[:, 2]))
    speed = (steady[-1, 1] - steady[0, 1]) / (steady[-1, 0] - steady[0, 0])
    err = (speed - SPEED_M_S) / SPEED_M_S
    print(
        f"\n{sitl.frame}, {vessel}, {output}: steady y_e RMS {rms:.3f} m (goal 0.05), "
        f"mean {mean:+.3f} m (goal 0.02), max |y_e| {np.max(np.abs(steady[:, 2])):.3f} m; "
        f"speed along the line {speed:.3f} m/s ({err:+.1%}, goal 2 %)"
    )
    assert daemon.terminate(timeout=10) == 0
    # measured (30-55 s window): RMS 0.007 / 0.014 / 0.008 m, mean -0.001 / -0.003 / +0.003 m,
    # speed +0.6 % (rudder manual-rc, rudder guided-rate, skid manual-rc). Before the profile's
    # sway model was rescaled, the RC dead zone compensated and the cross-track integral added:
    # RMS 0.035-0.43 m, mean up to 0.4 m (manual-rc), 2.0 m off in guided-rate.
    assert np.max(np.abs(steady[:, 2])) < 2.0, "the profile diverges"
    assert rms < 0.05, f"steady y_e RMS {rms:.3f} m"
    assert abs(mean) < 0.05, f"steady mean y_e {mean:+.3f} m"
    assert abs(err) < 0.02, f"speed {speed:.3f} m/s, not within 2 % of {SPEED_M_S}"
