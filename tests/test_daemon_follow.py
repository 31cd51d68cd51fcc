"""The daemon against usv-sitl's own vehicle code, in process on fake time: does the boat follow?

The same scenarios and figures as over UDP (``tests/test_daemon_loopback.py``, which keeps Case 2
on real processes and sockets so the transport stays covered), but the SITL server
(:mod:`tests.support.fake_sitl`) and the daemon's service (:mod:`tests.support.fake_rig`) share a
:class:`usv_companion.clock.FakeClock`: both tick at 50 Hz of fake time, so a minute of following
takes seconds. Errors are measured from the SITL's own telemetry (the cross-track distance of the
reported GLOBAL_POSITION_INT to the path), never from the daemon's belief. Time zero is the first
set-point the vehicle received.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest

from tests.support.companion import CASE1, CASE2, truth_of
from tests.support.fake_rig import FakeRig, run_fake
from tests.support.fake_sitl import sitl_vehicle
from tests.test_daemon_loopback import (
    GUIDED_BOUND_M,
    GUIDED_CONVERGE_S,
    OTTER_ROUTE,
    SETTLE_BOUND_M,
    sim_settle,
)
from usv_companion.mission.loader import load_mission
from usv_companion.simulate import settle_time

COARSE_S = 0.1  # fake-time step of waits whose answer carries its own time stamp (s)
STOP_TIMEOUT_S = 10.0  # real seconds the service may take to stop


async def stop(rig: FakeRig) -> int:
    """Stop the daemon as SIGTERM does; its exit code."""
    rig.daemon.request_stop("test over")
    return await asyncio.wait_for(asyncio.shield(rig.task), STOP_TIMEOUT_S)


def follow(mission_file: Path, extra_s: float) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Run the paper case in manual-rc at 50 Hz: (sim settle, fake-time settle, t, |y_e|)."""
    expected = sim_settle(mission_file)
    mission = load_mission(mission_file)
    got: dict[str, object] = {}

    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 1.5 * expected + extra_s)
        got["truth"] = truth_of(mission, rig.vehicle.seen("GLOBAL_POSITION_INT", after=t0))
        got["t0"] = t0
        assert await stop(rig) == 0

    run_fake(mission_file, scenario, vehicle=sitl_vehicle(), auto_engage=True, output="manual-rc")
    truth = got["truth"]
    t = truth.t - got["t0"]  # type: ignore[attr-defined]
    settled = settle_time(t, truth.y_e, SETTLE_BOUND_M)  # type: ignore[attr-defined]
    assert settled is not None, f"never settled; final |y_e| = {abs(truth.y_e[-1]):.3f} m"  # type: ignore[attr-defined]
    return expected, settled, t, np.abs(truth.y_e)  # type: ignore[attr-defined]


def test_paper_case2_line_settles_within_one_and_a_half_simulated_settle_times() -> None:
    expected, settled, t, err = follow(CASE2, extra_s=3.0)
    assert settled <= 1.5 * expected, (settled, expected)
    assert err[t > t[-1] - 2.0].max() < 0.05  # and stays close: the last 2 s


def test_paper_case1_circle_settles_within_one_and_a_half_simulated_settle_times() -> None:
    expected, settled, t, err = follow(CASE1, extra_s=3.0)
    assert settled <= 1.5 * expected, (settled, expected)
    assert err[t > t[-1] - 2.0].max() < 0.05


def test_guided_rate_on_the_otter_follows_a_waypoint_route_within_the_bound(
    tmp_path: Path,
) -> None:
    route = tmp_path / "otter-route.yaml"
    route.write_text(OTTER_ROUTE, encoding="utf-8")
    mission = load_mission(route)
    got: dict[str, object] = {}

    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        t_done, _ = await rig.wait_for_line("-> DONE", 70.0, step_s=COARSE_S)
        got["truth"] = truth_of(mission, rig.vehicle.seen("GLOBAL_POSITION_INT", after=t0))
        got["sent"] = rig.vehicle.seen("SET_POSITION_TARGET_LOCAL_NED", after=t0, sent=False)
        got["t0"], got["t_done"] = t0, t_done
        assert await stop(rig) == 0

    run_fake(
        route,
        scenario,
        vehicle=sitl_vehicle(vessel="otter"),
        vessel="otter",
        auto_engage=True,
        output="guided-rate",
    )
    truth, sent = got["truth"], got["sent"]
    t = truth.t - got["t0"]  # type: ignore[attr-defined]
    on_route = (t > GUIDED_CONVERGE_S) & (truth.t < got["t_done"])  # type: ignore[attr-defined]
    assert on_route.sum() > 40 * 20  # at least 20 s of telemetry on the route
    worst = float(np.abs(truth.y_e[on_route]).max())  # type: ignore[attr-defined]
    assert worst < GUIDED_BOUND_M, f"max |y_e| on the route {worst:.3f} m"
    # the set-points are body-frame speed + yaw rate, with the mission's speed
    assert len(sent) > 50 * 20  # type: ignore[arg-type]
    assert max(s.msg.vx for s in sent) == pytest.approx(1.5)  # type: ignore[attr-defined]
    assert max(abs(s.msg.yaw_rate) for s in sent) > 0.1  # type: ignore[attr-defined]  # it turned
