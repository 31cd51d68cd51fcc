"""benchmarks/tune_ardupilot.py's plumbing (issue 13 goal 3b): the search on a deterministic
objective, the confirmation's statistics, the candidate files. No ArduPilot: the SITL runs are
what the script measures, not what these tests check."""

from __future__ import annotations

import json
import math

import pytest

from tests.support.benchmarks import load_benchmark
from usv_companion import tune as tn
from usv_companion.mission.loader import load_mission
from usv_companion.vessel_io import load_vessel

pytest.importorskip("optuna")
bench = load_benchmark("tune_ardupilot")


def test_the_defaults_are_the_identified_profile_and_the_line_missions_gains() -> None:
    d = bench.base_gains()
    assert (d["k1"], d["k2"], d["k3"]) == (10.0, 20.0, 20.0)
    assert (d["l1"], d["l2"], d["l3"], d["l4"]) == (10.0, 0.5, 1.0, 20.0)
    assert (d["ki_u"], d["ki_r"], d["ilos_kappa"]) == (4.0, 4.0, 0.5)
    assert set(d) == set(tn.SPACE)


def test_a_candidate_written_loads_with_its_gains_through_the_vessel_and_mission_loaders(
    tmp_path,
) -> None:
    gains = {**bench.base_gains(), "k1": 3.5, "k2": 12.0, "l1": 25.0, "l4": 2.5,
             "ki_u": 1.25, "ki_r": 0.75, "ilos_kappa": 2.0}  # fmt: skip
    profile, mission = bench.write_candidate(gains, tmp_path, "c1")
    v = load_vessel(str(profile))
    assert (v.ki_u, v.ki_r, v.ilos_kappa) == (1.25, 0.75, 2.0)
    base = load_vessel(str(bench.PROFILE))
    assert (v.m11, v.d33, v.rudder_moment_coeff) == (base.m11, base.d33, base.rudder_moment_coeff)
    m = load_mission(mission)
    assert (m.gains.k1, m.gains.k2, m.gains.k3) == (3.5, 12.0, 20.0)
    assert (m.guidance.l1, m.guidance.l2, m.guidance.l3, m.guidance.l4) == (25.0, 0.5, 1.0, 2.5)
    assert m.guidance.name == "improved-los"
    assert m.path.length == pytest.approx(load_mission(bench.MISSION).path.length)


def test_candidate_specs_change_scale_or_read_the_best_of_a_tune_run(tmp_path) -> None:
    d = bench.base_gains()
    name, g = bench.parse_candidate("stiff:x2=k1,k2", d)
    assert name == "stiff" and (g["k1"], g["k2"], g["k3"]) == (20.0, 40.0, 20.0)
    _, g = bench.parse_candidate("off:ki_u=0,ilos_kappa=0", d)
    assert (g["ki_u"], g["ilos_kappa"], g["ki_r"]) == (0.0, 0.0, 4.0)
    f = tmp_path / "tune.json"
    f.write_text(json.dumps({"best": {"gains": {**d, "l1": 33.0}}}))
    assert bench.parse_candidate(f"t:@{f}", d)[1]["l1"] == 33.0
    with pytest.raises(ValueError, match="unknown gain 'kx'"):
        bench.parse_candidate("bad:kx=1", d)
    with pytest.raises(ValueError, match="expected NAME"):
        bench.parse_candidate("k1=3", d)


def test_a_candidate_spec_is_held_to_the_course_loops_stability_bound() -> None:
    d = bench.base_gains()
    _, g = bench.parse_candidate("hot:ki_r=30,k2=2,k3=3", d)
    assert g["ki_r"] == pytest.approx(tn.KI_R_STABLE_FRACTION * 2 * 3)


def test_a_run_that_failed_diverged_or_had_no_window_scores_failed() -> None:
    ok = {"status": "ok", "diverged": False, "rms": 0.0061}
    assert bench.run_value(ok) == 0.0061
    assert bench.run_value({**ok, "diverged": True}) == bench.FAILED_M
    assert bench.run_value({**ok, "rms": None}) == bench.FAILED_M
    assert bench.run_value({"status": "error", "error": "no SITL"}) == bench.FAILED_M


def test_the_confirmation_compares_medians_and_says_whether_the_ranges_overlap() -> None:
    v = bench.verdict([0.006, 0.0058, 0.0071], [0.0049, 0.0052, 0.0060])
    assert v.defaults.median == 0.006 and v.candidate.median == 0.0052
    assert v.beats and not v.separated  # 0.0060 is not below 0.0058
    assert v.candidate.spread == pytest.approx(0.0011)
    assert v.change == pytest.approx(0.0052 / 0.006 - 1)
    apart = bench.verdict([0.006, 0.0058, 0.0071], [0.0049, 0.0052, 0.0055])
    assert apart.beats and apart.separated
    worse = bench.verdict([0.006, 0.0058], [0.010, 0.011])
    assert not worse.beats and not worse.separated
    assert math.isnan(bench.summarise([]).median)


def test_the_confirmation_alternates_the_candidates_round_by_round() -> None:
    assert bench.interleaved(["defaults", "tuned"], 3) == [
        ("defaults", 0), ("tuned", 0), ("defaults", 1), ("tuned", 1), ("defaults", 2),
        ("tuned", 2),
    ]  # fmt: skip


def _bowl(target: dict[str, float]):
    """A deterministic (S1)-like objective: the log-distance of k1 and l1 from ``target``."""

    def evaluate(g: dict[str, float]) -> list[float]:
        d = sum(math.log(g[k] / target[k]) ** 2 for k in target)
        return [d, d + 1.0, d - 1.0]  # the median is d

    return evaluate


def test_the_sitl_search_starts_from_the_defaults_and_keeps_the_better_enqueued_one() -> None:
    d = bench.base_gains()
    better = {**d, "k1": 3.0, "l1": 30.0}
    seen: list[dict] = []
    best, trials = bench.sitl_search(
        _bowl({"k1": 3.0, "l1": 30.0}), d, n_trials=3, enqueue=[better], on_trial=seen.append
    )
    assert trials == seen and len(trials) == 3
    assert trials[0]["gains"] == pytest.approx(d)
    assert trials[1]["gains"] == pytest.approx(better)
    assert trials[1]["median"] == pytest.approx(0.0)
    assert trials[1]["values"] == pytest.approx([0.0, 1.0, -1.0])
    assert best == pytest.approx(better)  # a random third trial cannot hit the bowl's bottom


def test_every_candidate_the_sitl_search_flies_respects_the_ki_r_bound() -> None:
    d = bench.base_gains()
    flown: list[dict[str, float]] = []

    def evaluate(g: dict[str, float]) -> list[float]:
        flown.append(g)
        return [-g["ki_r"]]  # rewards a large ki_r: the bound must hold it

    hot = {"k2": 2.0, "k3": 3.0, "ki_r": 40.0}
    bench.sitl_search(evaluate, d, n_trials=8, seed=3, enqueue=[hot])
    assert flown[1]["ki_r"] == pytest.approx(tn.KI_R_STABLE_FRACTION * 2.0 * 3.0)
    for g in flown:
        assert g["ki_r"] <= tn.KI_R_STABLE_FRACTION * g["k2"] * g["k3"] + 1e-12


def test_held_gains_stay_at_the_defaults_in_the_sitl_search() -> None:
    d = bench.base_gains()
    flown: list[dict[str, float]] = []
    bench.sitl_search(lambda g: flown.append(g) or [g["k1"]], d, n_trials=4, seed=1,
                      hold=tn.INTEGRAL)  # fmt: skip
    for g in flown:  # ki_r held, but still under the bound of the sampled k2, k3
        assert (g["ki_u"], g["ilos_kappa"]) == (4.0, 0.5)
        assert g["ki_r"] == pytest.approx(min(4.0, tn.KI_R_STABLE_FRACTION * g["k2"] * g["k3"]))
    assert len({g["k1"] for g in flown}) == 4


def test_the_local_search_stays_within_a_factor_of_the_defaults_and_inside_tunes_space() -> None:
    d = {**bench.base_gains(), "ki_u": 0.0}  # off: searched over its whole range
    space = bench.local_space(d, 3.0)
    assert space["k1"] == pytest.approx((10 / 3, 20.0))  # 30 is beyond SPACE's 20
    assert space["l2"] == pytest.approx((0.5 / 3, 1.5))
    assert space["ki_u"] == tn.SPACE["ki_u"]
    flown: list[dict[str, float]] = []
    bench.sitl_search(lambda g: flown.append(g) or [g["k2"]], d, n_trials=6, seed=2, around=3.0)
    for g in flown[1:]:
        for k in ("k1", "k2", "k3", "l1", "l2", "l3", "l4", "ilos_kappa"):
            assert space[k][0] <= g[k] <= space[k][1]


def test_a_candidate_given_as_files_has_the_gains_of_those_files(tmp_path) -> None:
    d = bench.base_gains()
    written = {**d, "k3": 11.0, "l3": 0.7, "ki_r": 2.5}
    profile, mission = bench.write_candidate(written, tmp_path, "f")
    spec = f"files:={profile},{mission}"
    assert bench.candidate_files(spec) == (profile.resolve(), mission.resolve())
    name, g = bench.parse_candidate(spec, d)
    assert name == "files" and g == pytest.approx(written)
    assert bench.candidate_files("x:k1=2") is None
    with pytest.raises(ValueError, match=r"PROFILE\.yaml,MISSION\.yaml"):
        bench.candidate_files(f"bad:={profile}")
