"""Local projection for re-engaging (issue 11, item 8): ``Path.project_near`` searches around the
last s, so on a long lawnmower survey it stays on the leg the boat left instead of jumping to a
neighbouring line, and its cost does not grow with the path (timings printed, not asserted)."""

from __future__ import annotations

import math
import statistics
import time

import pytest

from usv_companion.paths import Composite, Path, circle, polyline

LEG_M = 5000.0  # survey line length (m)
SPACING_M = 40.0  # distance between lines (m)
LINES = 23  # 23 x 5 km + connectors: about 115 km
WINDOW_M = 200.0


def lawnmower() -> Composite:
    pts = []
    for k in range(LINES):
        y = k * SPACING_M
        a, b = (0.0, y), (LEG_M, y)
        pts += [a, b] if k % 2 == 0 else [b, a]
    return polyline(pts, corner_radius=8.0)


def median_time(fn, repeats: int = 7) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def test_project_near_keeps_the_leg_the_boat_left_on_a_115_km_survey() -> None:
    path = lawnmower()
    assert 114_000.0 < path.length < 117_000.0
    # On line k = 5 (heading north, y = 200 m), 2.5 km along; the operator then drove the boat
    # 25 m across, towards line 6 (15 m from it), and 60 m on.
    k = 5
    s_line = path.project(2500.0, k * SPACING_M)
    x, y = 2500.0 - 60.0 * (1 if k % 2 else -1), k * SPACING_M + 25.0
    s_global = path.project(x, y)
    s_local = path.project_near(x, y, s_line, WINDOW_M)
    p_local, p_global = path.point(s_local), path.point(s_global)
    # the whole-path projection takes the nearer, other line: the jump to avoid
    assert abs(p_global[1] - (k + 1) * SPACING_M) < 1e-6
    # the local one stays on line k, at the foot of the perpendicular
    assert abs(s_local - s_line) <= WINDOW_M
    assert abs(p_local[1] - k * SPACING_M) < 1e-6
    assert abs(p_local[0] - x) < 1e-6
    t_global = median_time(lambda: path.project(x, y))
    t_local = median_time(lambda: path.project_near(x, y, s_line, WINDOW_M))
    print(
        f"\n115 km lawnmower ({path.length / 1e3:.1f} km, {len(path.segments)} segments): "
        f"project {1e3 * t_global:.2f} ms, project_near(window {WINDOW_M:g} m) "
        f"{1e3 * t_local:.3f} ms (medians of 7)"
    )


@pytest.mark.parametrize(
    "path",
    [
        polyline([(0, 0), (100, 0), (100, 80), (0, 80)], corner_radius=10.0),
        circle((0.0, 0.0), 50.0),
    ],
    ids=["polyline", "circle"],
)
def test_project_near_matches_project_when_the_answer_is_in_the_window(path: Path) -> None:
    for s_true in (5.0, 0.3 * path.length, 0.71 * path.length):
        g = path.eval(s_true)
        # 3 m to the left of the path
        x, y = g.x - 3.0 * math.sin(g.phi), g.y + 3.0 * math.cos(g.phi)
        s = path.project_near(x, y, s_true + 7.0, 30.0)
        assert s == pytest.approx(path.project(x, y), abs=1e-6)
        assert s == pytest.approx(s_true, abs=1e-6)


def test_project_near_clips_to_an_open_path_and_wraps_a_closed_one() -> None:
    line_path = polyline([(0, 0), (100, 0)], corner_radius=0.0)
    assert line_path.project_near(-20.0, 1.0, 2.0, 50.0) == 0.0
    assert line_path.project_near(50.0, 1.0, 500.0, 10.0) == pytest.approx(100.0)
    ring = circle((0.0, 0.0), 50.0)  # closed, s = 0 at (50, 0)
    g = ring.eval(ring.length - 2.0)
    s = ring.project_near(g.x, g.y, 1.0, 10.0)  # hint just past s = 0: the answer is s = -2
    assert s == pytest.approx(-2.0, abs=1e-6)
