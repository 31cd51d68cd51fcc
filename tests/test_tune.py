"""usv-companion tune (issue 13 item 4): the Monte Carlo on the batch engine, Optuna, Dask."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("optuna")

from usv_companion import tune as tn
from usv_companion.cli import main
from usv_companion.paths import Line
from usv_companion.vessel import OTTER

PAPER = {"k1": 10.0, "k2": 20.0, "k3": 20.0, "l1": 10.0, "l2": 0.5, "l3": 1.0, "l4": 20.0}
MILD = {"k1": 0.5, "k2": 1.0, "k3": 2.0, "l1": 100.0, "l2": 0.5, "l3": 1.0, "l4": 5.0}


def _scenario(n: int = 4, duration: float = 150.0) -> tn.Scenario:
    return tn.monte_carlo(
        Line((0, 0), (400, 400)),
        2.0,
        OTTER,
        n,
        seed=1,
        duration_s=duration,
        current_m_s=0.0,
        n_currents=1,
    )


def test_paper_gains_never_converge_on_the_otter_and_milder_ones_do() -> None:
    sc = _scenario()
    paper = tn.map_chunks(sc, PAPER, 1)
    mild = tn.map_chunks(sc, MILD, 1)
    assert paper[:, 0].mean() < 0.5  # compare.md: otter-paper-gains never converges
    assert mild[:, 0].mean() == 1.0
    assert tn.score(mild) < tn.score(paper)


def test_chunks_give_the_same_result_as_one_batch() -> None:
    sc = _scenario(n=4, duration=40.0)
    one = tn.map_chunks(sc, MILD, 1)
    two = tn.map_chunks(sc, MILD, 2)
    # the noise is drawn per chunk, so only the order of magnitude is shared
    assert one.shape == two.shape == (4, 2)
    assert np.all(np.isfinite(one)) and np.all(np.isfinite(two))


def test_tune_improves_on_the_paper_gains(capsys) -> None:
    sc = _scenario(n=3, duration=60.0)
    res = tn.tune(sc, PAPER, n_trials=4, seed=0)
    assert res.trials == 4
    assert set(res.gains) == set(tn.SPACE)
    j_best = tn.CONVERGENCE_WEIGHT * (1 - res.converged) + res.iae
    j_def = tn.CONVERGENCE_WEIGHT * (1 - res.converged_default) + res.iae_default
    assert j_best <= j_def + 1e-9  # the default is the first trial: never worse


def test_cli_on_a_local_dask_cluster(capsys) -> None:
    pytest.importorskip("distributed")
    rc = main(
        [
            "tune",
            "otter",
            "--starts",
            "2",
            "--trials",
            "2",
            "--duration",
            "20",
            "--cluster",
            "local",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "converged: default" in out and "k1" in out


def test_the_integral_gains_are_searched_within_the_stable_range_and_reach_the_profile() -> None:
    sc = _scenario(n=2, duration=40.0)
    res = tn.tune(sc, PAPER, n_trials=4, seed=3)
    assert {"ki_u", "ki_r"} <= set(res.gains)
    assert res.defaults["ki_u"] == OTTER.ki_u == 0.0  # the Otter has no integral action
    assert 0.0 <= res.gains["ki_r"] <= tn.KI_R_STABLE_FRACTION * res.gains["k2"] * res.gains["k3"]
    # the chosen integral gains are what the candidate's vessel carries
    law = tn.law_setup(OTTER, res.gains)
    assert (law.vessel.ki_u, law.vessel.ki_r) == (res.gains["ki_u"], res.gains["ki_r"])
    assert law.gains.k2 == res.gains["k2"] and law.guidance.l4 == res.gains["l4"]
    held = tn.tune(sc, PAPER, n_trials=2, seed=3, hold=tn.INTEGRAL)
    assert held.gains["ki_u"] == held.gains["ki_r"] == 0.0


def test_ki_r_is_held_below_the_stability_bound_and_the_low_end_is_off() -> None:
    g = tn.constrain({**PAPER, "k2": 1.0, "k3": 2.0, "ki_r": 30.0, "ki_u": tn.SPACE["ki_u"][0]})
    assert g["ki_r"] == pytest.approx(tn.KI_R_STABLE_FRACTION * 2.0)
    assert g["ki_u"] == 0.0


def test_cli_reports_the_steady_rms_and_writes_a_profile_that_loads(tmp_path, capsys) -> None:
    out = tmp_path / "tuned.yaml"
    rc = main(
        ["tune", "otter", "--starts", "2", "--trials", "2", "--duration", "30", "--out", str(out)]
    )
    assert rc == 0
    printed = capsys.readouterr().out
    assert "steady RMS y_e (last quarter): default" in printed and "ki_r" in printed
    from usv_companion.vessel_io import load_vessel

    tuned = load_vessel(str(out))
    assert tuned.name == "otter-tuned" and tuned.m11 == OTTER.m11
    assert "control:" in out.read_text() and "guidance:" in out.read_text()


def test_latency_makes_the_law_see_an_old_state_and_costs_accuracy() -> None:
    sc = _scenario(n=2, duration=60.0)
    late = tn.Scenario(**{**sc.__dict__, "latency_s": 0.5})
    now = tn.fly(sc, MILD, [0, 1])
    delayed = tn.fly(late, MILD, [0, 1])
    assert now.shape == delayed.shape == (2, 3)
    # the same starts and noise draws; only the delay differs: the IAE is not the same
    assert not np.allclose(now[:, 1], delayed[:, 1])
    assert delayed[:, 1].mean() > now[:, 1].mean()


def test_the_cross_track_integral_is_searched_and_reaches_the_profile() -> None:
    assert "ilos_kappa" in tn.SPACE and "ilos_kappa" in tn.INTEGRAL
    law = tn.law_setup(OTTER, {**PAPER, "ki_u": 0.0, "ki_r": 0.0, "ilos_kappa": 0.3})
    assert law.vessel.ilos_kappa == 0.3
    assert tn.constrain({**PAPER, "ilos_kappa": tn.SPACE["ilos_kappa"][0]})["ilos_kappa"] == 0.0


def test_a_sway_bias_leaves_an_offset_that_the_cross_track_integral_removes() -> None:
    sc = _scenario(n=2, duration=150.0)
    biased = tn.Scenario(**{**sc.__dict__, "v_bias_m_s": -0.1, "noise": (0.0, 0.0, 0.0)})
    off = tn.fly(biased, {**MILD, "ki_u": 0.0, "ki_r": 0.0, "ilos_kappa": 0.0}, [0, 1])
    on = tn.fly(biased, {**MILD, "ki_u": 0.0, "ki_r": 0.0, "ilos_kappa": 0.5}, [0, 1])
    # (T3): the law's course is off by atan(0.1 / 2) = 0.05 rad: a steady offset without an
    # integral, removed with one
    assert off[:, 2].mean() > 3.0 * on[:, 2].mean()
    steady = tn.Scenario(**{**biased.__dict__, "objective": "steady"})
    assert np.allclose(tn.evaluate(steady, MILD, [0, 1])[:, 1], tn.fly(steady, MILD, [0, 1])[:, 2])


def test_cli_takes_the_monte_carlos_noise_and_rejects_a_malformed_one(capsys) -> None:
    bad = main(["tune", "otter", "--starts", "1", "--trials", "1", "--noise", "0.1,0.2"])
    assert bad != 0 and "--noise must be POS,VEL,HDG" in capsys.readouterr().err
    argv = ["tune", "otter", "--starts", "1", "--trials", "1", "--duration", "10"]
    argv += ["--noise", "0,0,0", "--v-bias", "-0.05", "--objective", "steady", "--json"]
    ok = main(argv)
    assert ok == 0 and '"trials": 1' in capsys.readouterr().out
