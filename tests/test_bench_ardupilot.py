"""benchmarks/ardupilot.py without ArduPilot: the observer's tracking projection and the per-case
figures on synthetic tracks whose answers are known, the case matrix, and the results files."""

from __future__ import annotations

import json
import math
from pathlib import Path as FsPath

import numpy as np
import pytest

from tests.support.benchmarks import load_benchmark
from usv_companion.mission.loader import load_mission
from usv_companion.vessel import get_profile

ROOT = FsPath(__file__).resolve().parent.parent


bench = load_benchmark("ardupilot")


def synthetic_track(
    mission, offset, speed=5.0, rate_hz=10.0, t_end=None, wobble=0.0, estimate_bias=0.0
):
    """A boat on the mission's path, ``offset(t)`` m to its right, at ``speed``, observed at
    ``rate_hz``: the track the observer would build from it; the truth (SIMSTATE) is
    ``estimate_bias`` m left of what the estimate (GLOBAL_POSITION_INT) says."""
    path = mission.path
    t_end = t_end if t_end is not None else path.length / speed
    tracker = bench.PathTracker(path, s_start=0.0)
    track = bench.Track()
    for t in np.arange(0.0, t_end, 1.0 / rate_hz):
        s_true = speed * t
        g = path.eval(s_true)
        d = offset(t) + wobble * math.sin(2.0 * math.pi * t / 7.0)
        x = g.x - d * math.sin(g.phi)  # right of the tangent (x north, y east)
        y = g.y + d * math.cos(g.phi)
        s, y_e, phi_e = tracker.update(x, y, g.phi)
        asked = mission.speeds.at(s % path.length)
        track.add(t, x, y, s, y_e, phi_e, speed, asked, y_e - estimate_bias)
    return track


def test_a_steady_offset_on_the_line_is_measured_with_its_sign():
    mission = load_mission(ROOT / "missions" / "paper-case2-line.yaml")
    track = synthetic_track(mission, lambda t: 0.3, wobble=0.1, estimate_bias=0.25)
    st = bench.case_stats(track, mission.path.length, mission.path.closed)
    assert st["mean_true"] == pytest.approx(0.05, abs=0.01)
    assert st["rms_true"] == pytest.approx(math.sqrt(0.05**2 + 0.005), abs=0.01)
    assert st["completed"] and not st["diverged"]
    # a 0.3 m offset plus a 0.1 m sine: mean 0.3, RMS sqrt(0.09 + 0.005)
    assert st["mean"] == pytest.approx(0.3, abs=0.01)
    assert st["rms"] == pytest.approx(math.sqrt(0.09 + 0.005), abs=0.01)
    assert st["max_abs"] == pytest.approx(0.4, abs=0.01)
    w = st["window"]
    assert w["t0"] == pytest.approx(bench.MIN_SETTLE_S, abs=0.11)  # acquired at once
    assert w["s1"] <= mission.path.length - bench.END_MARGIN_M
    assert st["sog_mean"] == pytest.approx(5.0) and st["asked_mean"] == pytest.approx(5.0)
    assert st["progress_m_s"] == pytest.approx(5.0, rel=1e-3)


def test_the_window_starts_after_acquisition_and_the_transient_is_left_out():
    mission = load_mission(ROOT / "missions" / "paper-case2-line.yaml")
    # 8 m off, closing at 0.2 m/s to -0.05 m: acquired when |y_e| < ACQUIRE_M
    track = synthetic_track(mission, lambda t: max(8.0 - 0.2 * t, -0.05))
    st = bench.case_stats(track, mission.path.length, mission.path.closed)
    assert st["t_acquired"] == pytest.approx((8.0 - bench.ACQUIRE_M) / 0.2, abs=0.15)
    assert st["window"]["t0"] == pytest.approx(st["t_acquired"] + bench.SETTLE_S, abs=0.11)
    assert st["mean"] == pytest.approx(-0.05, abs=1e-3)
    assert st["max_abs_all"] < bench.ACQUIRE_M


def test_a_boat_that_runs_away_is_diverged_and_not_completed():
    mission = load_mission(ROOT / "missions" / "paper-case2-line.yaml")
    track = synthetic_track(mission, lambda t: 0.0 if t < 30 else 1.0 * (t - 30), t_end=60.0)
    st = bench.case_stats(track, mission.path.length, mission.path.closed)
    assert st["diverged"] and not st["completed"]
    assert st["max_abs_all"] > bench.DIVERGED_M


def test_the_tracker_follows_a_figure_eight_through_its_crossing_and_counts_laps():
    """At the crossing a nearest-point projection may jump to the other branch; the tracking
    one keeps s increasing, and a second lap goes on past the length."""
    mission = load_mission(ROOT / "missions" / "figure-eight.yaml")
    L = mission.path.length
    track = synthetic_track(mission, lambda t: 0.2, speed=1.5, rate_hz=5.0, t_end=1.3 * L / 1.5)
    s = np.asarray(track.s)
    assert np.all(np.diff(s) > 0), "s went backwards"
    assert s[-1] == pytest.approx(1.3 * L, rel=0.01)
    assert np.allclose(track.y_e, 0.2, atol=0.01)
    st = bench.case_stats(track, L, closed=True)
    assert st["completed"] and st["mean"] == pytest.approx(0.2, abs=0.01)


def test_the_matrix_and_its_filters():
    cases = bench.all_cases()
    assert len(cases) == 6 * 2 * 3 + 2 * 3
    assert len({c.id for c in cases}) == len(cases)
    assert {c.mission for c in cases} == {p.stem for p in (ROOT / "missions").glob("*.yaml")}
    extra = [c for c in cases if c.env != "calm"]
    assert {(c.mission, c.frame) for c in extra} == {("paper-case2-line", "motorboat")}
    one = bench.select_cases(cases, ["tight-corners"], ["motorboat-skid"], ["guided-rate"], None)
    assert [c.id for c in one] == ["tight-corners/motorboat-skid/guided-rate/calm"]
    # the profile fits the frame's SERVOn_FUNCTION (the daemon refuses a mismatch)
    assert get_profile(bench.PROFILE_FOR_FRAME["motorboat"]).propulsion == "rudder"
    assert get_profile(bench.PROFILE_FOR_FRAME["motorboat-skid"]).propulsion == "skid"
    with pytest.raises(SystemExit):
        bench.parse_args(["--frame", "catamaran"])


def _row(case, rms, revision):
    return {
        "id": case.id, "mission": case.mission, "frame": case.frame, "output": case.output,
        "env": case.env, "status": "ok", "revision": revision, "completed": True,
        "diverged": False, "rms": rms, "mean": 0.01, "max_abs": 0.2, "sog_mean": 4.95,
        "asked_mean": 5.0, "duration_s": 110.0, "s_end": 563.0, "length": 565.7,
        "window": {"t0": 20.0, "t1": 100.0, "s0": 80.0, "s1": 555.0}, "ended": "reached the end",
    }  # fmt: skip


def test_results_keep_the_other_cases_and_replace_a_rerun_one(tmp_path):
    a, b = (
        bench.Case("paper-case2-line", "motorboat", "manual-rc"),
        bench.Case("paper-case2-line", "motorboat", "auto"),
    )
    out = tmp_path / "ardupilot.md"
    bench.write_results(out, [_row(a, 0.5, "rev1"), _row(b, 0.13, "rev1")])
    merged = bench.write_results(out, [_row(a, 0.04, "rev2")])
    assert {r["id"]: r["rms"] for r in merged} == {a.id: 0.04, b.id: 0.13}
    cases = json.loads(out.with_suffix(".json").read_text())["cases"]
    assert [r["output"] for r in cases] == ["manual-rc", "auto"]  # the table's order
    text = out.read_text()
    assert "`rev1`, `rev2`" in text
    assert "| paper-case2-line | calm | motorboat | manual-rc | yes | no | 0.040 |" in text


def test_the_goals_are_checked_against_the_rows():
    line = bench.Case("paper-case2-line", "motorboat", "manual-rc")
    auto = bench.Case("paper-case2-line", "motorboat", "auto")
    rows = [_row(line, 0.04, "r"), _row(auto, 0.13, "r")]
    got = {(g, c): m for g, c, _, m in bench.goals(rows)}
    assert got[("line 5 m/s, calm: RMS <= 0.05 m", line.id)] is True
    assert got[("line 5 m/s, calm: speed within 2 %", line.id)] is True  # 4.95 of 5: -1 %
    assert got[("lower steady RMS than ArduPilot AUTO", line.id)] is True
    assert got[("completes, never diverges", line.id)] is True
    rows[0]["rms"], rows[0]["sog_mean"] = 0.2, 4.8
    got = {(g, c): m for g, c, _, m in bench.goals(rows)}
    assert got[("line 5 m/s, calm: RMS <= 0.05 m", line.id)] is False
    assert got[("line 5 m/s, calm: speed within 2 %", line.id)] is False
    assert got[("lower steady RMS than ArduPilot AUTO", line.id)] is False
    guided = bench.Case("paper-case2-line", "motorboat", "guided-rate")
    assert got[("line 5 m/s, calm: RMS <= 0.05 m", guided.id)] is None  # not run


def test_a_boat_that_never_acquires_the_path_and_drifts_off_is_diverged():
    mission = load_mission(ROOT / "missions" / "paper-case2-line.yaml")
    drifting = synthetic_track(mission, lambda t: -5.0 - t, t_end=30.0)  # 5 m off, then 35 m
    st = bench.case_stats(drifting, mission.path.length, mission.path.closed)
    assert st["t_acquired"] is None and st["diverged"] and st["rms"] is None
    # from the circle's centre, 50 m off and closing: not acquired yet, but not diverged
    circle = load_mission(ROOT / "missions" / "paper-case1-circle.yaml")
    closing = synthetic_track(circle, lambda t: -50.0 + t, t_end=30.0)
    st = bench.case_stats(closing, circle.path.length, circle.path.closed)
    assert st["t_acquired"] is None and not st["diverged"]


def test_at_a_crossing_both_branches_are_tracked_and_the_boats_one_is_taken():
    """The boat leaves the figure-eight's crossing on the branch of s = L/2 (the daemon's own
    choice, which the observer does not read): the tracker of that branch wins."""
    mission = load_mission(ROOT / "missions" / "figure-eight.yaml")
    path, L = mission.path, mission.path.length
    s_true0 = L / 2.0
    g0 = path.eval(s_true0)
    candidates = bench.start_candidates(path, g0.x, g0.y, mission.s0)
    assert len(candidates) == 2 and min(abs(c - s_true0) for c in candidates) < 0.5
    multi = bench.MultiTracker(path, candidates)
    worst = 0.0
    for t in np.arange(0.0, 60.0, 0.2):
        g = path.eval(s_true0 + 1.5 * t)
        x, y = g.x - 0.3 * math.sin(g.phi), g.y + 0.3 * math.cos(g.phi)  # 0.3 m right
        est = multi.update(x, y, g.phi)
        worst = max(worst, *(abs(e[1]) for e in est))
    s, y_e, _ = est[multi.best]
    assert y_e == pytest.approx(0.3, abs=0.01)
    assert (s - s_true0) % L == pytest.approx(90.0, abs=0.5)
    assert worst > 3.0  # the other branch's tracker had the boat metres off
