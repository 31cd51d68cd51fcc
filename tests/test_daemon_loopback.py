"""The daemon against usv-sitl over real UDP on 127.0.0.1: does the boat follow the path?

The paper's Case 1, the guided-rate Otter route and Case 2 again run on fake time against the
same SITL code in process (``tests/test_daemon_follow.py``); these keep real processes and
sockets for the manual-rc (Case 2) and the guided-rate paths.

Errors are measured from the SITL's own telemetry as it passed the relay (the cross-track
distance of the reported position to the path), never from the daemon's belief. Time zero is
the first set-point the daemon sent. Everything runs in real time at 50 Hz.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.support.companion import CASE2, companion_rig
from usv_companion.mission.loader import load_mission
from usv_companion.simulate import SimConfig, settle_time, simulate
from usv_companion.vessel_io import load_vessel

pytestmark = [pytest.mark.loopback, pytest.mark.slow]

SETTLE_BOUND_M = 0.1  # |y_e| below this counts as settled (the criterion)


def sim_settle(mission_file: Path, duration: float = 40.0) -> float:
    mission = load_mission(mission_file)
    vessel = load_vessel(mission.vessel or "cybership2-paper")
    result = simulate(mission, vessel, config=SimConfig(duration=duration, control_dt=0.02))
    settle = result.metrics()["y_e_settle_s"]
    assert settle is not None
    return float(settle)


def follow(mission_file: Path, extra_s: float) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Run the paper case in manual-rc at 50 Hz: (sim settle, loopback settle, t, |y_e|)."""
    expected = sim_settle(mission_file)
    with companion_rig(mission_file, "--auto-engage", "--output", "manual-rc") as rig:
        t0 = rig.wait_engaged()
        rig.wait_until(t0 + 1.5 * expected + extra_s)
        truth = rig.truth(after=t0)
        assert rig.daemon.terminate() == 0
    t = truth.t - t0
    settled = settle_time(t, truth.y_e, SETTLE_BOUND_M)
    assert settled is not None, f"never settled; final |y_e| = {abs(truth.y_e[-1]):.3f} m"
    return expected, settled, t, np.abs(truth.y_e)


def test_paper_case2_line_settles_within_one_and_a_half_simulated_settle_times() -> None:
    expected, settled, t, err = follow(CASE2, extra_s=3.0)
    assert settled <= 1.5 * expected, (settled, expected)
    assert err[t > t[-1] - 2.0].max() < 0.05  # and stays close: the last 2 s


# A waypoint route for the Otter with 5 m corner arcs, at 1.5 m/s, followed in GUIDED with speed and
# yaw-rate targets: the autopilot's own speed and turn-rate loops do the rest.
OTTER_ROUTE = """\
usv_mission: 1
name: otter-route
frame: local
origin: {lat: 63.4389, lon: 10.3990}
vessel: otter
defaults:
  speed: 1.5
  guidance: {law: improved-los, l1: 10, l2: 0.5, l3: 1, l4: 20}
  control: {k1: 1, k2: 1, k3: 2}
  end: stop
legs:
  - waypoints: {points: [[0, 0], [20, 0], [20, 24], [0, 24]], corner_radius: 5}
start:
  state: {x: -3, y: 4, psi_deg: 0, u: 0, v: 0, r: 0}
"""
GUIDED_CONVERGE_S = 12.0  # from engagement, the boat is on the route after this (s)
GUIDED_BOUND_M = 0.15  # |y_e| bound from then on, corners included (m)


GUIDED_UDP_S = 8.0  # how long the real-process guided-rate run follows the route (s)


def test_guided_rate_set_points_reach_the_sitl_over_udp_and_move_the_otter(
    tmp_path: Path,
) -> None:
    """The guided-rate path over real processes and UDP (the full route and its bound are on fake
    time in ``tests/test_daemon_follow.py``): SET_POSITION_TARGET_LOCAL_NED at 50 Hz with the
    mission's speed reach the SITL through the relay, and its telemetry shows the boat going."""
    route = tmp_path / "otter-route.yaml"
    route.write_text(OTTER_ROUTE, encoding="utf-8")
    with companion_rig(route, "--auto-engage", "--output", "guided-rate", vessel="otter") as rig:
        t0 = rig.wait_engaged()
        rig.wait_until(t0 + GUIDED_UDP_S)
        truth = rig.truth(after=t0)
        sent = rig.relay.messages("to_vehicle", "SET_POSITION_TARGET_LOCAL_NED", after=t0)
        assert rig.daemon.terminate() == 0
    assert len(sent) > 40 * GUIDED_UDP_S  # 50 Hz, with room for a loaded machine
    assert max(s.msg.vx for s in sent) == pytest.approx(1.5)
    assert max(abs(s.msg.yaw_rate) for s in sent) > 0.0
    moved = float(np.hypot(truth.x[-1] - truth.x[0], truth.y[-1] - truth.y[0]))
    assert moved > 3.0, f"the Otter moved {moved:.2f} m in {GUIDED_UDP_S} s"
