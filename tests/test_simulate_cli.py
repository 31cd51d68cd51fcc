"""``usv-companion simulate`` end to end: JSON keys, CSV log columns, plot file, bad input."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path as FsPath

import pytest

from tests.core_support import CASE1, CASE2
from tests.support import zygote
from usv_companion.cli import main

REQUIRED_COLUMNS = [
    "t",
    "x",
    "y",
    "psi",
    "u",
    "v",
    "r",
    "s",
    "x_e",
    "y_e",
    "phi_e",
    "phi_los",
    "theta1",
    "theta2",
    "theta3",
    "tau_u",
    "tau_r",
]


@pytest.mark.parametrize("case", [CASE1, CASE2], ids=["case1", "case2"])
def test_simulate_json_reports_convergence(case: FsPath, tmp_path: FsPath, capsys) -> None:
    log, png = tmp_path / "run.csv", tmp_path / "run.png"
    code = main(["simulate", str(case), "--json", "--log", str(log), "--plot", str(png)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "y_e_settle_s",
        "y_e_settle_fine_s",
        "x_e_settle_s",
        "u_settle_s",
        "final",
        "peak_tau_u",
        "peak_tau_r",
        "y_e_rms_m",
    ):
        assert key in out
    assert set(out["final"]) >= {"x_e", "y_e", "phi_e", "u"}
    assert 0 < out["y_e_settle_s"] < 20
    assert out["y_e_settle_fine_s"] >= out["y_e_settle_s"]
    assert abs(out["final"]["y_e"]) < 1e-3
    assert out["peak_tau_u"] == pytest.approx(1174.5)  # d11 u(0) + k1 m11 (u_d - u(0))
    with log.open() as f:
        rows = list(csv.reader(f))
    assert all(c in rows[0] for c in REQUIRED_COLUMNS)
    assert len(rows) == 1 + 3001  # header + 60 s at 50 Hz including t = 0
    assert png.stat().st_size > 20_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_classic_los_selectable_and_slower_from_s0_zero(capsys) -> None:
    main(["simulate", str(CASE2), "--json"])
    improved = json.loads(capsys.readouterr().out)
    main(["simulate", str(CASE2), "--json", "--guidance", "classic-los"])
    classic = json.loads(capsys.readouterr().out)
    assert classic["guidance"] == "classic-los"
    # with s(0) = 0 the target starts 42 m behind the boat, where the improved look-ahead helps
    assert improved["y_e_settle_s"] < classic["y_e_settle_s"]


def test_continuous_mode_runs(capsys) -> None:
    main(
        [
            "simulate",
            str(CASE2),
            "--json",
            "--control",
            "continuous",
            "--control-dt",
            "0.01",
            "--duration",
            "20",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert out["control"] == "continuous" and out["duration_s"] == pytest.approx(20.0)


def test_bad_mission_file_gives_one_line_not_a_traceback(tmp_path: FsPath) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("usv_mission: 1\nlegs: [\n")
    proc = zygote.run(
        [sys.executable, "-m", "usv_companion.cli", "simulate", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert str(bad) in proc.stderr
