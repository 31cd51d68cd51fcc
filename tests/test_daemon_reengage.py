"""Re-engaging after a takeover picks the path up near the last s (issue 11, item 8), on a
115 km lawnmower survey: the leg the boat left, not the neighbouring line, and the whole path
only when the boat is somewhere the window cannot explain (said in the log)."""

from __future__ import annotations

import logging

import pytest

from tests.support.companion import CASE2
from tests.test_paths_local_projection import SPACING_M, lawnmower
from usv_companion.clock import FakeClock
from usv_companion.config import merge_settings
from usv_companion.daemon import Daemon
from usv_companion.daemon.service import REENGAGE_MAX_SPEED_M_S, REENGAGE_WINDOW_MIN_M
from usv_companion.mission.loader import load_mission
from usv_companion.vessel_io import load_vessel


def make_daemon(clock: FakeClock) -> Daemon:
    mission = load_mission(CASE2)
    cfg = merge_settings({}, {"connect": "udpin:127.0.0.1:0", "mission": str(CASE2)})
    return Daemon(cfg, mission, load_vessel("cybership2-paper"), clock=clock)


def test_reengage_stays_on_the_leg_the_boat_left() -> None:
    clock = FakeClock()
    daemon = make_daemon(clock)
    path = lawnmower()
    k = 5
    s_last = path.project(2500.0, k * SPACING_M)
    daemon._t_released = clock.now() - 3.0  # 3 s in the operator's hands: the window's floor
    # 25 m across towards line 6 (15 m from it) and 20 m on
    x, y = 2500.0 - 20.0, k * SPACING_M + 25.0
    s = daemon._reengage_s(path, s_last, x, y, clock.now())
    assert abs(s - s_last) <= REENGAGE_WINDOW_MIN_M
    assert path.point(s)[1] == pytest.approx(k * SPACING_M, abs=1e-6)
    assert path.point(path.project(x, y))[1] == pytest.approx((k + 1) * SPACING_M, abs=1e-6)


def test_the_window_grows_with_the_time_since_the_takeover() -> None:
    clock = FakeClock()
    daemon = make_daemon(clock)
    path = lawnmower()
    k = 5
    s_last = path.project(2500.0, k * SPACING_M)
    dt = 60.0  # a minute: the boat may be up to 600 m along the line
    daemon._t_released = clock.now() - dt
    x, y = 2500.0 - 0.8 * REENGAGE_MAX_SPEED_M_S * dt, k * SPACING_M + 5.0
    s = daemon._reengage_s(path, s_last, x, y, clock.now())
    assert path.point(s) == pytest.approx((x, k * SPACING_M), abs=1e-6)


def test_far_from_the_window_falls_back_to_the_whole_path_and_says_so(
    caplog: pytest.LogCaptureFixture,
) -> None:
    clock = FakeClock()
    daemon = make_daemon(clock)
    path = lawnmower()
    s_last = path.project(2500.0, 5 * SPACING_M)
    daemon._t_released = clock.now() - 3.0
    x, y = 1000.0, 18 * SPACING_M + 3.0  # 13 lines away: not where 3 s could have taken it
    with caplog.at_level(logging.WARNING, logger="usv_companion"):
        s = daemon._reengage_s(path, s_last, x, y, clock.now())
    assert s == pytest.approx(path.project(x, y))
    assert path.point(s)[1] == pytest.approx(18 * SPACING_M, abs=1e-6)
    assert "whole-path projection" in caplog.text
