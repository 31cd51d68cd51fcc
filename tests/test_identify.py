"""usv-companion identify: fits on logs generated with known parameters (issue 13 item 1).

The Otter perturbed by +-30 % (a profile the identification never sees) is flown through the
identification programme in the SITL's world (sitl.environment.World: the project's plant,
its actuator lag and sensor noise); a rudder boat with quadratic damping is integrated by
dynamics.Plant with its own moment law. The fit must recover what a steady state determines
within 10 %, predict the held-out part, and its profile must fly a 60 s zig-zag within 0.5 m
of the truth.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("scipy")

from sitl import environment as env
from tests.support.ident_world import (
    RUDDER_TRUTH,
    fly,
    fly_rudder,
    make_world,
    perturbed_otter,
    programme,
    zigzag_track,
)
from usv_companion import identify as idf
from usv_companion.allocation import thrust_asymmetry
from usv_companion.cli import main
from usv_companion.errors import IdentifyError
from usv_companion.identify_io import read_log, record_from_columns
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER
from usv_companion.vessel_io import load_vessel

LAG_S = 0.3  # the truth's actuator lag (s)
NOISE = env.NoiseSpec(pos_m=0.1, vel_m_s=0.01, hdg_rad=0.002)  # RTK-class GPS velocity


def _write_csv(path: Path, cols: dict[str, np.ndarray]) -> None:
    names = list(cols)
    np.savetxt(
        path,
        np.column_stack([cols[n] for n in names]),
        delimiter=",",
        header=",".join(names),
        comments="",
        fmt="%.9g",
    )


@pytest.fixture(scope="module")
def otter_fit() -> tuple[object, idf.FitResult, idf.Record]:
    truth = perturbed_otter()
    log = fly(make_world(truth, lag_s=LAG_S, noise=NOISE, seed=7), programme())
    rec = record_from_columns(log)
    res = idf.identify(
        rec, OTTER, "skid", fixed={"m11": truth.m11}, asymmetry=thrust_asymmetry(truth)
    )
    return truth, res, rec


def test_perturbed_otter_steady_state_parameters_within_10_percent(otter_fit) -> None:
    truth, res, _ = otter_fit
    p = res.model.params
    pairs = {
        "d11": truth.d11,
        "F_fwd": truth.thrust_fwd_max_n,
        "F_rev": truth.thrust_rev_max_n,
        "m22": truth.m22,
        "d22": truth.d22,
    }
    for name, true in pairs.items():
        assert abs(p[name] / true - 1.0) < 0.10, (name, p[name], true)
    # the yaw triple is seen only as ratios when m11 ~ m22 (no Munk moment): those ratios
    assert abs((p["m33"] / p["y"]) / (truth.m33 / truth.thruster_y_m) - 1.0) < 0.10
    assert abs((p["d33"] / p["y"]) / (truth.d33 / truth.thruster_y_m) - 1.0) < 0.10
    assert abs(p["T_a"] / LAG_S - 1.0) < 0.10
    assert res.model.damping == "linear"  # the truth is linear: quadratic must not win
    # every free parameter has a finite interval containing the value
    for e in res.estimates:
        if not e.fixed:
            assert e.low <= e.value <= e.high and math.isfinite(e.high), e


def test_perturbed_otter_held_out_prediction(otter_fit) -> None:
    _, res, rec = otter_fit
    # short-horizon errors on the held-out 30 %: at the noise level, far below the signal
    assert res.holdout_rms[0] < 0.05 * np.std(rec.u)
    assert res.holdout_rms[1] < 0.10 * np.std(rec.v)
    assert res.holdout_rms[2] < 0.05 * np.std(rec.r)


def test_identified_profile_flies_a_zigzag_within_half_a_metre(otter_fit) -> None:
    truth, res, rec = otter_fit
    vessel = idf.vessel_of(idf.profile_fields(res.model, rec, OTTER, "ident"))
    asym = thrust_asymmetry(truth)  # the same autopilot (MOT_THST_ASYM) flies both
    a = zigzag_track(truth, LAG_S, 60.0, asym)
    b = zigzag_track(vessel, res.model.params["T_a"], 60.0, asym)
    assert len(a) == len(b) == 600
    assert np.sum(np.hypot(*np.diff(a, axis=0).T)) > 50.0  # it did travel
    assert float(np.max(np.hypot(*(a - b).T))) < 0.5


def test_rudder_boat_with_quadratic_damping() -> None:
    rec = record_from_columns(fly_rudder())
    res = idf.identify(rec, CYBERSHIP2_PAPER, "rudder", fixed={"m11": RUDDER_TRUTH["m11"]})
    p = res.model.params
    assert res.model.damping == "quadratic", [a.model.damping for a in res.alternatives]
    lin = res.alternatives[0]
    assert res.holdout_score() < lin.holdout_score()
    for name in ("d11", "F_fwd", "F_rev", "c_r", "m22", "d22"):
        assert abs(p[name] / RUDDER_TRUTH[name] - 1.0) < 0.10, (name, p[name])
    fields = idf.profile_fields(res.model, rec, CYBERSHIP2_PAPER, "rudder-boat")
    assert fields["propulsion"] == "rudder"
    assert fields["rudder_moment_coeff"] == pytest.approx(p["c_r"])
    assert fields["actuator_lag_s"] == pytest.approx(p["T_a"])
    # linearised at the log's mean speed ahead: more than the linear term alone
    assert fields["d11"] > p["d11"]
    # the profile a rudder fit writes is one the vessel reader takes (issue 12's schema)
    from usv_companion.vessel import validate_vessel, vessel_from_mapping

    boat = vessel_from_mapping({k: v for k, v in fields.items() if k != "name"}, "rudder-boat")
    validate_vessel(boat)
    assert boat.propulsion == "rudder"
    assert boat.rudder_moment_coeff == pytest.approx(p["c_r"])


def test_cli_writes_a_profile_that_simulate_accepts(tmp_path: Path, capsys) -> None:
    truth = perturbed_otter()
    log = fly(make_world(truth, lag_s=LAG_S, noise=NOISE, seed=2), programme(0.7))
    csv = tmp_path / "run.csv"
    _write_csv(csv, log)
    out = tmp_path / "boat.yaml"
    rc = main(
        [
            "identify",
            str(csv),
            "--fix",
            f"m11={truth.m11}",
            "--damping",
            "linear",
            "--thrust-asym",
            str(thrust_asymmetry(truth)),
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "held-out" in text and "d11" in text
    vessel = load_vessel(str(out))
    assert vessel.propulsion == "skid"
    assert abs(vessel.d11 / truth.d11 - 1.0) < 0.10
    assert abs(vessel.thrust_fwd_max_n / truth.thrust_fwd_max_n - 1.0) < 0.10
    rc = main(["simulate", "paper-case1-circle", "--vessel", str(out), "--duration", "2"])
    assert rc == 0


def test_run_log_with_tau_only_is_normalised_by_the_log_vessel(tmp_path: Path) -> None:
    log = fly(make_world(OTTER), programme(0.3))
    cols = {k: v for k, v in log.items() if k not in ("throttle", "steering")}
    cols["tau_u"] = log["throttle"] * OTTER.full_scale_tau_u
    cols["tau_r"] = log["steering"] * OTTER.full_scale_tau_r
    csv = tmp_path / "tau.csv"
    _write_csv(csv, cols)
    rec = read_log(str(csv), OTTER)
    assert np.allclose(rec.throttle, np.clip(log["throttle"], -1, 1), atol=1e-6)
    with pytest.raises(IdentifyError, match="log-vessel"):
        read_log(str(csv), None)


def test_tlog_is_read(tmp_path: Path) -> None:
    from pymavlink.dialects.v20 import ardupilotmega as mav

    log = fly(make_world(OTTER), programme(0.3))
    path = tmp_path / "run.tlog"
    link = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    t0 = 1.7e9
    with open(path, "wb") as f:
        for i in range(len(log["t"])):
            ts = t0 + float(log["t"][i])
            psi = float(log["psi"][i])
            c, s = math.cos(psi), math.sin(psi)
            u, v = float(log["u"][i]), float(log["v"][i])
            msgs = [
                mav.MAVLink_attitude_message(
                    int(1000 * log["t"][i]), 0, 0, psi, 0, 0, float(log["r"][i])
                ),
                mav.MAVLink_local_position_ned_message(
                    int(1000 * log["t"][i]),
                    float(log["x"][i]),
                    float(log["y"][i]),
                    0,
                    u * c - v * s,
                    u * s + v * c,
                    0,
                ),
                mav.MAVLink_rc_channels_override_message(
                    1,
                    1,
                    round(1500 + 500 * float(log["steering"][i])),
                    0,
                    round(1500 + 500 * float(log["throttle"][i])),
                    0,
                    0,
                    0,
                    0,
                    0,
                ),
            ]
            for m in msgs:
                f.write(int(ts * 1e6).to_bytes(8, "big") + m.pack(link))
    rec = read_log(str(path))
    assert abs(len(rec) - len(log["t"])) <= 2
    k = len(rec) // 2
    j = int(np.argmin(np.abs(log["t"] - rec.t[k])))
    assert rec.u[k] == pytest.approx(log["u"][j], abs=0.02)
    assert rec.throttle[k] == pytest.approx(log["throttle"][j], abs=0.01)


def test_scale_must_be_fixed_and_names_known() -> None:
    rec = record_from_columns(fly(make_world(OTTER), programme(0.3)))
    with pytest.raises(IdentifyError, match="scale"):
        idf.fit(rec, OTTER, "skid")
    with pytest.raises(IdentifyError, match="cannot fix"):
        idf.fit(rec, OTTER, "skid", fixed={"c_r": 1.0})
    with pytest.raises(IdentifyError, match="no column"):
        record_from_columns({"t": np.arange(30.0)})
