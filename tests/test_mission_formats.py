"""Missions as MAVLink items, QGC .plan and QGC WPL 110, both ways; and show/plot/convert."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from usv_companion.cli import main
from usv_companion.errors import MissionError
from usv_companion.mission import geometry
from usv_companion.mission.geodesy import LocalFrame
from usv_companion.mission.items import (
    DO_CHANGE_SPEED,
    DO_JUMP,
    NAV_LOITER_TURNS,
    NAV_LOITER_UNLIM,
    NAV_WAYPOINT,
    MissionItem,
    document_to_yaml,
    items_to_document,
    mission_to_items,
)
from usv_companion.mission.loader import check_mission_text, load_mission, load_mission_text
from usv_companion.mission.qgc import read_plan, read_wpl, write_plan, write_wpl

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = sorted((ROOT / "missions").glob("*.yaml"))
IDS = [p.stem for p in MISSIONS]


def mission_text(legs: list, end: str = "stop", frame: str = "local") -> str:
    d = {
        "usv_mission": 1,
        "name": "t",
        "frame": frame,
        "origin": {"lat": 63.4389, "lon": 10.399},
        "defaults": {"speed": 2.0, "end": end},
        "legs": legs,
    }
    return yaml.safe_dump(d, sort_keys=False)


@pytest.mark.parametrize("path", MISSIONS, ids=IDS)
def test_wpl_and_plan_carry_the_items_exactly(path):
    items = mission_to_items(load_mission(path)).items
    assert read_wpl(write_wpl(items)) == items
    assert read_plan(write_plan(items)) == items


@pytest.mark.parametrize("path", MISSIONS, ids=IDS)
def test_items_back_to_yaml_give_the_same_path_within_tolerance(path):
    m = load_mission(path)
    plan = mission_to_items(m, tolerance_m=0.5)
    back = load_mission_text(document_to_yaml(items_to_document(plan.items, m.name)))
    assert back.end == m.end
    frame = LocalFrame(*m.origin)
    bx, by = back.path.point(np.linspace(0, back.path.length, 3000))
    lat, lon = LocalFrame(*back.origin).to_global(bx, by)
    x, y = frame.to_local(lat, lon)
    # every point of the downloaded path is within tolerance of the original path
    worst = max(
        math.hypot(*(np.subtract(m.path.point(m.path.project(px, py)), (px, py))))
        for px, py in zip(x[::10], y[::10], strict=True)
    )
    assert worst < 0.5 + 0.05
    assert back.path.length == pytest.approx(m.path.length, rel=0.01)
    assert [leg.speed for leg in back.legs][-1] == m.legs[-1].speed


def test_seq_0_is_home_then_the_speed_then_the_start():
    m = load_mission(ROOT / "missions" / "harbour-tour.yaml")
    items = mission_to_items(m, home=(63.43, 10.39)).items
    assert [it.seq for it in items] == list(range(len(items)))
    assert items[0].command == NAV_WAYPOINT and items[0].frame == 0
    assert (items[0].x, items[0].y) == (634300000, 103900000)
    assert items[1].command == DO_CHANGE_SPEED and items[1].param2 == 1.5
    assert (items[2].x, items[2].y) == (634389000, 103990000)
    speeds = [it.param2 for it in items if it.command == DO_CHANGE_SPEED]
    assert speeds == [1.5, 1.2, 1.5]


def test_a_whole_circle_is_loiter_turns_and_a_partial_one_is_sampled():
    legs = [{"circle": {"center": [0, 0], "radius": 20, "turns": 2, "direction": "ccw"}}]
    items = mission_to_items(load_mission_text(mission_text(legs))).items
    (lt,) = [it for it in items if it.command == NAV_LOITER_TURNS]
    assert (lt.param1, lt.param3) == (2.0, -20.0)  # counter-clockwise: negative radius
    legs = [{"circle": {"center": [0, 0], "radius": 20, "turns": 1.5}}]
    plan = mission_to_items(load_mission_text(mission_text(legs)), tolerance_m=0.5)
    assert not any(it.command == NAV_LOITER_TURNS for it in plan.items)
    assert plan.notes and "sampled" in plan.notes[0]
    # sagitta R (1 - cos(theta/2)) <= 0.5 m: at least pi / acos(1 - 0.5/20) chords per turn
    n_wp = sum(it.command == NAV_WAYPOINT for it in plan.items[1:])
    assert n_wp >= 1.5 * math.pi / math.acos(1 - 0.5 / 20)


def test_sampled_curves_stay_within_the_stated_tolerance():
    legs = [{"curve": {"x": "60*sin(s)", "y": "30*sin(2*s)", "range": [0, "2*pi"]}}]
    m = load_mission_text(mission_text(legs, end="loop"))
    for tol in (0.05, 0.5, 2.0):
        pts = geometry.sample_curve(m.path, tol)
        assert geometry.max_deviation(m.path, pts) <= tol
    assert len(geometry.sample_curve(m.path, 0.05)) > len(geometry.sample_curve(m.path, 2.0))


def test_end_actions_become_jump_and_loiter_and_come_back():
    closed = [{"circle": {"center": [0, 0], "radius": 30}}]
    items = mission_to_items(load_mission_text(mission_text(closed, end="loop"))).items
    assert items[-1].command == DO_JUMP and items[-1].param2 == -1
    assert items_to_document(items).data["defaults"]["end"] == "loop"
    line = [{"line": {"from": [0, 0], "to": [100, 0]}}]
    items = mission_to_items(load_mission_text(mission_text(line, end="hold"))).items
    assert items[-1].command == NAV_LOITER_UNLIM
    assert items_to_document(items).data["defaults"]["end"] == "hold"


def test_a_mission_without_origin_cannot_become_items():
    text = mission_text([{"line": {"from": [0, 0], "to": [100, 0]}}]).replace(
        "origin:\n  lat: 63.4389\n  lon: 10.399\n", ""
    )
    with pytest.raises(MissionError, match="has no origin"):
        mission_to_items(load_mission_text(text))


MP_WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t63.438900\t10.399000\t12.5\t1
1\t0\t3\t178\t1\t2.5\t-1\t0\t0\t0\t0\t1
2\t0\t3\t16\t0\t0\t0\t0\t63.439800\t10.399000\t0\t1
3\t0\t3\t16\t0\t0\t0\t0\t63.439800\t10.401000\t0\t1
4\t0\t3\t183\t9\t1500\t0\t0\t0\t0\t0\t1
5\t0\t3\t16\t0\t0\t0\t0\t63.438900\t10.401000\t0\t1
"""


def test_a_mission_planner_wpl_file_becomes_a_valid_mission():
    items = read_wpl(MP_WPL, "mp.waypoints")
    doc = items_to_document(items, "mp", smoothing=0.5)
    assert any("DO_SET_SERVO" in n for n in doc.notes)
    m = load_mission_text(document_to_yaml(doc))
    assert m.frame == "global" and m.legs[0].speed == 2.5
    assert m.path.length == pytest.approx(99.6 + 100.2, rel=0.05)  # from the first waypoint


@pytest.mark.parametrize(
    ("text", "line", "col", "message"),
    [
        ("QGC WPL 100\n", 1, 1, "not a QGC WPL 110 file"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\n", 2, 1, "a WPL item has 12 fields"),
        (
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tabc\t10\t0\t1\n",
            2,
            18,
            "field 9 must be a number",
        ),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95\t10\t0\t1\n", 2, 18, "latitude 95"),
        ("QGC WPL 110\n3\t1\t0\t16\t0\t0\t0\t0\t60\t10\t0\t1\n", 2, 1, "out of order"),
        ("QGC WPL 110\n0\t1\t0\t16.5\t0\t0\t0\t0\t60\t10\t0\t1\n", 2, 7, "whole number"),
    ],
)
def test_wpl_errors_name_line_and_column(text, line, col, message):
    with pytest.raises(MissionError) as info:
        read_wpl(text, "f.waypoints")
    assert (info.value.line, info.value.col) == (line, col)
    assert message in info.value.message


def test_plan_errors_are_mission_errors():
    with pytest.raises(MissionError) as info:
        read_plan('{"fileType": "Plan",\n "mission": [1, }', "f.plan")
    assert info.value.line == 2 and "invalid JSON" in info.value.message
    with pytest.raises(MissionError, match="plannedHomePosition"):
        read_plan('{"fileType": "Plan", "mission": {"items": []}}', "f.plan")
    with pytest.raises(MissionError, match="fileType"):
        read_plan("[]", "f.plan")


def test_plan_complex_items_are_read_through_their_generated_items():
    simple = {
        "type": "SimpleItem",
        "command": 16,
        "frame": 3,
        "doJumpId": 1,
        "params": [0, 0, 0, None, 63.44, 10.40, 0],
    }
    survey = {
        "type": "ComplexItem",
        "complexItemType": "survey",
        "TransectStyleComplexItem": {
            "Items": [
                dict(simple, doJumpId=2),
                dict(simple, doJumpId=3, params=[0, 0, 0, None, 63.441, 10.4, 0]),
            ]
        },
    }
    plan = {
        "fileType": "Plan",
        "mission": {"plannedHomePosition": [63.4389, 10.399, 0], "items": [simple, survey]},
    }
    items = read_plan(json.dumps(plan))
    assert [it.seq for it in items] == [0, 1, 2, 3]
    assert items[3].x == 634410000
    plan["mission"]["items"] = [{"type": "ComplexItem", "complexItemType": "CorridorScan"}]
    with pytest.raises(MissionError, match="CorridorScan"):
        read_plan(json.dumps(plan))


def test_plan_file_looks_like_qgc_wrote_it():
    items = mission_to_items(load_mission(ROOT / "missions" / "paper-case1-circle.yaml")).items
    plan = json.loads(write_plan(items))
    assert plan["fileType"] == "Plan" and plan["groundStation"] == "QGroundControl"
    assert plan["mission"]["plannedHomePosition"] == [63.4389, 10.399, 0.0]
    assert [i["doJumpId"] for i in plan["mission"]["items"]] == [1, 2, 3, 4]
    assert all(len(i["params"]) == 7 for i in plan["mission"]["items"])


@pytest.mark.parametrize("ext", [".plan", ".waypoints"])
def test_convert_yaml_to_qgc_and_back(tmp_path, capsys, ext):
    src = ROOT / "missions" / "harbour-tour.yaml"
    qgc = tmp_path / f"tour{ext}"
    back = tmp_path / "tour.yaml"
    assert main(["mission", "convert", str(src), str(qgc)]) == 0
    assert main(["mission", "convert", str(qgc), str(back), "--template", str(src)]) == 0
    out = capsys.readouterr().out
    assert f"wrote {back}" in out
    m0, m1 = load_mission(src), load_mission(back)
    assert m1.vessel == "otter" and m1.guidance == m0.guidance
    assert m1.path.length == pytest.approx(m0.path.length, rel=0.005)
    assert main(["mission", "validate", "-q", str(back)]) == 0


def test_convert_reports_a_bad_input_as_located_lines(tmp_path, capsys):
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0 1 0 16 0 0 0 0 x 10 0 1\n")
    assert main(["mission", "convert", str(bad), str(tmp_path / "o.yaml")]) == 1
    assert capsys.readouterr().out == f"{bad}:2:18: field 9 must be a number, got 'x'\n"


def test_show_lists_legs_length_duration_and_box(capsys):
    assert main(["mission", "show", str(ROOT / "missions" / "harbour-tour.yaml")]) == 0
    out = capsys.readouterr().out
    assert "total length 1269.6 m" in out
    assert "estimated duration 14:" in out
    assert "bounding box: north" in out and "'buoy'" in out
    assert out.count("\n    ") >= 3  # one line per leg


def test_plot_writes_a_png(tmp_path, capsys):
    out = tmp_path / "m.png"
    assert (
        main(
            ["mission", "plot", str(ROOT / "missions" / "lawnmower-survey.yaml"), "--out", str(out)]
        )
        == 0
    )
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


_wpl_fields = st.lists(
    st.sampled_from(
        [
            "0",
            "1",
            "2",
            "3",
            "16",
            "18",
            "177",
            "178",
            "17",
            "-1",
            "1.5",
            "63.44",
            "10.4",
            "95",
            "nan",
            "inf",
            "x",
            "1e9",
            "255",
            "20",
        ]
    ),
    min_size=10,
    max_size=13,
)


@settings(max_examples=300, deadline=None)
@given(st.lists(_wpl_fields, min_size=1, max_size=8))
def test_any_wpl_text_gives_items_or_a_mission_error_and_items_a_valid_mission_or_one(rows):
    text = "QGC WPL 110\n" + "\n".join("\t".join(r) for r in rows) + "\n"
    try:
        items = read_wpl(text, "f.waypoints")
    except MissionError as exc:
        assert exc.line is not None
        return
    try:
        doc = items_to_document(items)
    except MissionError:
        return
    result = check_mission_text(document_to_yaml(doc), "converted.yaml")
    assert all(isinstance(e, MissionError) for e in result.errors)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=300))
def test_any_plan_text_gives_items_or_a_mission_error(text):
    try:
        read_plan(text, "f.plan")
    except MissionError:
        pass
    else:
        assert text.lstrip().startswith("{")


_commands = st.sampled_from([16, 16, 16, 17, 18, 19, 177, 178, 183, 20, 21])


@st.composite
def _vehicle_items(draw):
    n = draw(st.integers(1, 10))
    items = [MissionItem(0, 16, 0, x=634389000, y=103990000)]
    for seq in range(1, n):
        cmd = draw(_commands)
        frame = 2 if cmd in (177, 178, 183) else draw(st.sampled_from([0, 3, 6]))
        p = [
            draw(st.sampled_from([0.0, 1.0, -1.0, 2.5, 20.0, -20.0, 0.5, 3.0, 1e9, -5.0]))
            for _ in range(4)
        ]
        x = 634389000 + draw(st.integers(-20000, 20000))
        y = 103990000 + draw(st.integers(-40000, 40000))
        items.append(MissionItem(seq, cmd, frame, *p, x=x, y=y))
    return items


@settings(max_examples=400, deadline=None)
@given(_vehicle_items())
def test_any_vehicle_mission_becomes_a_valid_mission_or_a_named_error(items):
    try:
        doc = items_to_document(items, smoothing=0.5)
    except MissionError:
        return
    result = check_mission_text(document_to_yaml(doc), "converted.yaml")
    assert result.errors == ()  # what converts also validates


def test_home_one_waypoint_and_a_jump_to_it_loops_back_home() -> None:
    """Found by the property test above: with home taken as the start of a one-waypoint
    mission, a DO_JUMP loop must close back to home, not to the waypoint."""
    items = [
        MissionItem(0, 16, 0, x=634389000, y=103990000),
        MissionItem(1, 16, 0, x=634389000, y=103990011),
        MissionItem(2, 177, 2, 1.0, x=634389000, y=103990000),
    ]
    doc = items_to_document(items, smoothing=0.5)
    assert check_mission_text(document_to_yaml(doc), "converted.yaml").errors == ()
    assert doc.data["legs"][-1] == {"line": {"to": [63.4389, 10.399]}}
