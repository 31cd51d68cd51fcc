"""What the identification writes for the law (issue 13 goal 2): the rudder's speed exponent
n_r of (I3c), the soft sway (S1) of a hull without sideslip, the integral action carried from
the prior, and the identified ArduPilot profiles that follow on the SITL
(benchmarks/results/identify.md)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.support.ident_world import RUDDER_TRUTH, fly_rudder, two_speed_programme
from usv_companion import identify as idf
from usv_companion.cli import main
from usv_companion.identify_io import read_log, record_from_columns
from usv_companion.vessel import ARDUPILOT_MOTORBOAT, CYBERSHIP2_PAPER, OTTER
from usv_companion.vessel_io import load_vessel

pytest.importorskip("scipy")

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "tests" / "fixtures" / "identify"
RESULTS = ROOT / "benchmarks" / "results"
STIFF_SWAY = {"m11": 1.0, "m22": 2.0, "d22": 100.0, "d22q": 0.001}
YAW = {"m33": 0.05, "d33": 1.0, "d33q": 0.001}


@pytest.mark.parametrize("n_true", [1.0, 1.5])
def test_the_rudder_speed_exponent_is_fitted_from_turns_at_two_speeds(n_true: float) -> None:
    truth = {**RUDDER_TRUTH, "n_r": n_true}
    rec = record_from_columns(fly_rudder(truth, prog=two_speed_programme()))
    res = idf.fit(
        rec, CYBERSHIP2_PAPER, "rudder", "quadratic", fixed={"m11": truth["m11"]}, fit_exponent=True
    )
    p = res.model.params
    assert p["n_r"] == pytest.approx(n_true, abs=0.08)
    assert p["c_r"] == pytest.approx(truth["c_r"], rel=0.12)
    fields = idf.profile_fields(res.model, rec, CYBERSHIP2_PAPER, "boat")
    assert fields["rudder_speed_exponent"] == pytest.approx(p["n_r"])


def test_the_exponent_is_held_at_two_unless_fitted_or_fixed() -> None:
    rec = record_from_columns(fly_rudder(prog=two_speed_programme()))
    held = idf.fit(rec, CYBERSHIP2_PAPER, "rudder", "linear", fixed={"m11": 60.0}, horizon_s=0.5)
    assert next(e for e in held.estimates if e.name == "n_r").fixed
    assert held.model.params["n_r"] == 2.0
    # the profile field's name is taken as well
    one = idf.fit(
        rec,
        CYBERSHIP2_PAPER,
        "rudder",
        "linear",
        fixed={"m11": 60.0, "rudder_speed_exponent": 1.0},
        horizon_s=0.5,
    )
    assert one.model.params["n_r"] == 1.0
    # the truth is n_r = 2: held at 1 the model predicts worse
    assert one.cost > held.cost


def test_sideslip_is_told_from_an_estimators_bias() -> None:
    slips = record_from_columns(fly_rudder())  # a hull with sway dynamics
    assert idf.sideslip_r2(slips) > 0.9
    for log in ("ardupilot-motorboat-live.csv", "ardupilot-skid-live.csv"):
        # ArduPilot's SITL has no sideslip: its v is the EKF's bias and noise
        assert idf.sideslip_r2(read_log(str(FIXTURES / log))) < idf.NO_SIDESLIP_R2


def test_a_log_without_sideslip_gets_the_soft_sway_and_a_yaw_scale_without_munk_moment() -> None:
    rec = idf.with_dead_zone(read_log(str(FIXTURES / "ardupilot-motorboat-live.csv")), 30.0)
    params = {
        **STIFF_SWAY,
        **YAW,
        "d11": 0.3,
        "d11q": 0.14,
        "F_fwd": 18.0,
        "F_rev": 21.0,
        "c_r": 0.78,
        "n_r": 1.0,
        "T_a": 0.01,
    }
    model = idf.Model("rudder", "quadratic", params)
    fitted = idf.profile_fields(model, rec, ARDUPILOT_MOTORBOAT, "b", sway="fitted")
    auto = idf.profile_fields(model, rec, ARDUPILOT_MOTORBOAT, "b")
    assert (fitted["m22"], fitted["d22"]) == (2.0, pytest.approx(100.0, rel=1e-3))
    # (S1): m22 = 10 m11, d22 = 0.1 m22
    assert auto["m22"] == 10.0 and auto["d22"] == pytest.approx(1.0)
    # the yaw row scaled as one: its time constant and the turn gain c_r / d33 unchanged
    k = auto["d33"] / fitted["d33"]
    assert k > 100.0
    assert auto["m33"] / auto["d33"] == pytest.approx(fitted["m33"] / fitted["d33"])
    assert auto["rudder_moment_coeff"] == pytest.approx(k * fitted["rudder_moment_coeff"])
    # and the Munk moment of the log's v is 1 % of d33 r at the log's RMS values
    rms = [math.sqrt(float(np.mean(c**2))) for c in (rec.u, rec.v, rec.r)]
    munk = (auto["m22"] - auto["m11"]) * rms[0] * rms[1]
    assert munk == pytest.approx(idf.MUNK_SHARE * auto["d33"] * rms[2], rel=1e-6)
    # the integral action is carried only when asked for, and then all of it
    assert "ki_u" not in auto
    carried = idf.profile_fields(model, rec, ARDUPILOT_MOTORBOAT, "b", integral_from=OTTER)
    assert "ki_u" not in carried  # the Otter has none
    carried = idf.profile_fields(
        model, rec, ARDUPILOT_MOTORBOAT, "b", integral_from=ARDUPILOT_MOTORBOAT
    )
    assert {k: carried[k] for k in idf.INTEGRAL_FIELDS} == {
        k: getattr(ARDUPILOT_MOTORBOAT, k) for k in idf.INTEGRAL_FIELDS
    }


@pytest.mark.parametrize(
    ("name", "propulsion"),
    [("ardupilot-motorboat-identified", "rudder"), ("ardupilot-skid-identified", "skid")],
)
def test_the_identified_ardupilot_profiles_load_with_soft_sway_and_integral_action(
    name: str, propulsion: str
) -> None:
    boat = load_vessel(str(RESULTS / f"{name}.yaml"))
    assert boat.propulsion == propulsion
    assert boat.m22 == pytest.approx(idf.SOFT_SWAY_MASS * boat.m11)
    assert boat.d22 == pytest.approx(idf.SOFT_SWAY_RATE * boat.m22)
    assert boat.ki_u > 0 and boat.ki_r > 0 and boat.ilos_kappa > 0 and boat.ilos_gate_m > 0
    if propulsion == "rudder":
        assert boat.rudder_speed_exponent == 1.0  # the SIM turns on a fixed circle


def test_cli_writes_the_soft_sway_exponent_and_integral_action(tmp_path: Path, capsys) -> None:
    out = tmp_path / "boat.yaml"
    fix = [f"{k}={v}" for k, v in {**STIFF_SWAY, **YAW, "n_r": 1.0}.items()]
    argv = ["identify", str(FIXTURES / "ardupilot-motorboat-short-live.csv"), "--propulsion"]
    argv += ["rudder", "--prior", "ardupilot-motorboat", "--dead-zone", "30", "--damping"]
    argv += ["quadratic", "--horizon", "0.5", "--out", str(out)]
    argv += [a for f in fix for a in ("--fix", f)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "sway written: soft (no sideslip)" in printed
    boat = load_vessel(str(out))
    assert boat.m22 == 10.0 and boat.rudder_speed_exponent == 1.0
    assert (boat.ki_u, boat.ki_r, boat.ilos_kappa) == (
        ARDUPILOT_MOTORBOAT.ki_u,
        ARDUPILOT_MOTORBOAT.ki_r,
        ARDUPILOT_MOTORBOAT.ilos_kappa,
    )
    assert "integral action from ardupilot-motorboat" in out.read_text()
