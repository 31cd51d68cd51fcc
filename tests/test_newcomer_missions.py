"""The mission commands on the files the MAVLink world writes (issue 14, item 13), and
``usv-sitl --mission`` (item 2), through the CLI in a subprocess.

The fixtures in tests/fixtures/mavlink_world are public test data of QGroundControl
(test/plans/ArduPilotSITL-ArduRover.plan, Apache-2.0 or GPL-3.0) and ArduPilot
(Tools/autotest/ArduRover_Tests/..., GPL-3.0); SOURCES.md there names each file's origin.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests.support import zygote
from tests.support.sitl_proc import mavlink_listener, run_sitl, wait_msg
from usv_companion.mission.geodesy import great_circle_m
from usv_companion.mission.loader import load_mission

REPO = Path(__file__).resolve().parents[1]
WORLD = REPO / "tests" / "fixtures" / "mavlink_world"
QGC_ROVER = WORLD / "ArduPilotSITL-ArduRover.plan"
AP_PATH_PLANNING = WORLD / "rover-path-planning-mission.txt"
HARBOUR = REPO / "missions" / "harbour-tour.yaml"
CASE2 = REPO / "missions" / "paper-case2-line.yaml"


def cli(*argv: str, cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    return zygote.run([sys.executable, "-m", "usv_companion.cli", *argv], cwd=str(cwd),
                          capture_output=True, text=True, timeout=120)  # fmt: skip


# ---------------------------------------------------------------- every sub-command takes .plan


@pytest.mark.parametrize("action", ["validate", "show"])
def test_qgc_rover_plan_is_taken_by_validate_and_show_as_convert_takes_it(action: str) -> None:
    done = cli("mission", action, str(QGC_ROVER))
    assert done.returncode == 0, done.stdout + done.stderr
    assert "usv_mission" not in done.stdout and "fileType" not in done.stdout
    assert "note: item 4: MAV_CMD_NAV_LOITER_TIME taken as a waypoint" in done.stderr
    if action == "validate":
        assert done.stdout.strip() == f"{QGC_ROVER}: ok (2 legs, 14103.7 m)"
    else:
        assert "total length 14103.7 m" in done.stdout
        assert "line 7" not in done.stdout  # no line numbers of a YAML the user never saw


def test_qgc_rover_plan_plots(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    png = tmp_path / "rover.png"
    done = cli("mission", "plot", str(QGC_ROVER), "--out", str(png))
    assert done.returncode == 0, done.stdout + done.stderr
    assert png.stat().st_size > 10_000


def test_run_takes_a_plan_as_its_mission() -> None:
    proc = zygote.Popen(
        [sys.executable, "-m", "usv_companion.cli", "run", "--connect", "udpin:127.0.0.1:0",
         "--mission", str(QGC_ROVER)],
        cwd=str(REPO), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    seen: list[str] = []
    try:
        assert proc.stderr is not None
        for line in proc.stderr:  # ends at EOF if run fails
            seen.append(line)
            if "waiting for a heartbeat" in line:
                break
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate(timeout=5)
    text = "".join(seen)
    assert "usv-companion run: mission ArduPilotSITL-ArduRover" in text, text
    assert "note: item 4: MAV_CMD_NAV_LOITER_TIME taken as a waypoint" in text
    assert "warning: the mission names no vessel" in text
    assert proc.returncode == 0


# ---------------------------------------------------------------- ArduPilot's autotest missions


def test_home_one_waypoint_and_rtl_is_home_to_waypoint_and_back(tmp_path: Path) -> None:
    out = tmp_path / "pp.yaml"
    done = cli("mission", "convert", str(AP_PATH_PLANNING), str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    assert "the path starts at home (item 0)" in done.stderr
    assert "item 2: MAV_CMD_NAV_RETURN_TO_LAUNCH taken as a leg back home" in done.stderr
    m = load_mission(out)
    assert [leg.kind for leg in m.legs] == ["line", "line"]
    d = great_circle_m(40.071377, -105.229790, 40.073799, -105.229156)
    assert m.path.length == pytest.approx(2 * d, rel=1e-3)
    start, end = m.path.eval(0.0), m.path.eval(m.path.length)
    assert abs(float(start.x)) < 0.01 and abs(float(end.x)) < 0.01  # home, both ends


@pytest.mark.parametrize(
    ("name", "what"),
    [
        ("rover-fence-ac-avoid.txt", "not a mission: a fence list"),
        ("rover-path-planning-fence-excerpt.txt", "not a mission: a fence list"),
        ("rover-test-rally.txt", "not a mission: a rally list"),
    ],
)
def test_a_fence_or_rally_file_is_named_for_what_it_is(
    name: str, what: str, tmp_path: Path
) -> None:
    for argv in (("convert", str(WORLD / name), str(tmp_path / "x.yaml")),
                 ("validate", str(WORLD / name)), ("show", str(WORLD / name))):  # fmt: skip
        done = cli("mission", *argv)
        assert done.returncode == 1, done.stdout + done.stderr
        assert what in done.stdout and "invalid YAML" not in done.stdout


# ---------------------------------------------------------------- what conversion writes


def test_plan_round_trip_keeps_the_vessel_and_yaml_has_no_anchors(tmp_path: Path) -> None:
    plan, back = tmp_path / "h.plan", tmp_path / "h.yaml"
    assert cli("mission", "convert", str(HARBOUR), str(plan)).returncode == 0
    assert json.loads(plan.read_text())["usvCompanion"] == {"vessel": "otter"}
    done = cli("mission", "convert", str(plan), str(back))
    assert done.returncode == 0, done.stdout + done.stderr
    text = back.read_text()
    assert "&id" not in text and "*id" not in text
    assert yaml.safe_load(text)["vessel"] == "otter"
    assert load_mission(back).vessel == "otter"


def test_written_yaml_repeats_a_shared_point_instead_of_an_anchor() -> None:
    from usv_companion.mission.items import document_to_yaml

    p = [63.4, 10.4]
    text = document_to_yaml({"legs": [{"line": {"from": p, "to": [63.5, 10.4]}}, {"to": p}]})
    assert "&id" not in text and "*id" not in text and text.count("63.4, 10.4") == 2


def test_a_mission_without_vessel_gets_the_default_with_a_warning(tmp_path: Path) -> None:
    done = cli("mission", "show", str(QGC_ROVER))
    assert "vessel cybership2-paper" in done.stdout
    assert "warning: the mission names no vessel: using cybership2-paper" in done.stderr
    own = cli("mission", "show", str(HARBOUR))
    assert "vessel otter" in own.stdout and "warning" not in own.stderr
    sim = cli("simulate", str(tmp_path / "x.yaml"))  # (missing file: no warning, an error)
    assert "names no vessel" not in sim.stderr


def test_show_columns_line_up_and_never_say_minus_zero() -> None:
    done = cli("mission", "show", str(HARBOUR))
    assert done.returncode == 0
    assert "-0.0" not in done.stdout
    rows = [ln for ln in done.stdout.splitlines() if ln.startswith("    ")]
    assert len(rows) == 4  # the header and three legs
    head = rows[0]
    for word in ("m/s", "->"):  # the same column in every row
        positions = {ln.index(word) for ln in rows[1:]}
        assert len(positions) == 1, rows
    # lengths end under the end of "length" (right-aligned numbers)
    assert {ln.index(" m ") + 1 for ln in rows[1:]} == {head.index("length") + len("length") - 1}


def test_an_error_line_and_the_next_note_are_separate_lines(tmp_path: Path) -> None:
    # notes go to stderr, errors to stdout: each line must be one write, so merged streams
    # never read "...in the missionnote: ..."
    done = zygote.run(
        [sys.executable, "-m", "usv_companion.cli", "mission", "validate", str(QGC_ROVER),
         str(WORLD / "rover-test-rally.txt")],
        cwd=str(REPO), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=120,
    )  # fmt: skip
    lines = done.stdout.splitlines()
    assert any(ln.startswith("note: item 4") for ln in lines), lines
    assert all("note:" not in ln or ln.startswith("note:") for ln in lines), lines


# ---------------------------------------------------------------- usv-sitl --mission


def test_usv_sitl_mission_places_the_boat_at_the_missions_origin_and_start() -> None:
    m = load_mission(HARBOUR)
    assert m.origin is not None and m.initial is not None
    with mavlink_listener() as (conn, port), run_sitl("--mission", str(HARBOUR), outs=[port]):
        gpi = wait_msg(conn, "GLOBAL_POSITION_INT", 10.0)
    lat, lon = gpi.lat * 1e-7, gpi.lon * 1e-7  # type: ignore[attr-defined]
    from usv_companion.mission.geodesy import LocalFrame

    want = LocalFrame(*m.origin).to_global(m.initial.x, m.initial.y)
    assert great_circle_m(lat, lon, *want) < 1.0  # the mission's start.state, not Canberra


def test_usv_sitl_mission_without_a_start_state_starts_on_the_path() -> None:
    from sitl.cli import mission_placement

    origin, initial = mission_placement(str(QGC_ROVER))
    assert origin == "-35.363261,149.16523"
    x, y, psi_deg, u, v, r = (float(t) for t in initial.split(","))
    m, _ = __import__("usv_companion.mission.formats", fromlist=["x"]).load_any_mission(QGC_ROVER)
    p0 = m.path.eval(0.0)
    assert (x, y) == pytest.approx((float(p0.x), float(p0.y)))
    assert (u, v, r) == (0.0, 0.0, 0.0) and -180.0 <= psi_deg <= 360.0


def test_a_far_home_is_noted_with_its_great_circle_distance() -> None:
    """A vehicle at Canberra holding the Trondheim mission (the issue's 3,860 km vs 15,830 km)."""
    from usv_companion.mission.items import MissionItem, items_to_document, mission_to_items

    items = mission_to_items(load_mission(CASE2), home=(-35.363262, 149.165237)).items
    assert items[0].x == round(-35.363262 * 1e7)
    doc = items_to_document(items)
    note = next(n for n in doc.notes if n.startswith("home is"))
    first = next(it for it in items[1:] if it.has_position)
    km = great_circle_m(-35.363262, 149.165237, first.lat_deg, first.lon_deg) / 1000
    assert f"home is {km:,.0f} km from the first waypoint (great circle)" in note
    assert 15_700 < km < 15_900
    assert isinstance(items[0], MissionItem)
