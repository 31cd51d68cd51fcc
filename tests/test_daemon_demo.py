"""``usv-companion demo``: the README's main job, on loopback, reporting from the SITL."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from tests.support import zygote
from usv_companion.mission.loader import load_mission
from usv_companion.simulate import SimConfig, simulate
from usv_companion.vessel_io import load_vessel

pytestmark = [pytest.mark.loopback, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
CASE2 = REPO / "missions" / "paper-case2-line.yaml"


def test_demo_follows_the_mission_and_prints_the_simulate_metrics(tmp_path: Path) -> None:
    png, log = tmp_path / "demo.png", tmp_path / "demo.csv"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    done = zygote.run(
        [sys.executable, "-m", "usv_companion.cli", "demo", str(CASE2), "--duration", "9", "--json",
         "--plot", str(png), "--log", str(log)],
        cwd=str(tmp_path), capture_output=True, text=True, timeout=80, env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    metrics = json.loads(done.stdout.strip().splitlines()[-1])
    mission = load_mission(CASE2)
    reference = simulate(mission, load_vessel("cybership2-paper"), config=SimConfig(duration=9))
    assert set(metrics) == set(reference.metrics())  # the same figures as simulate --json
    assert metrics["mission"] == "paper-case2-line"
    assert metrics["y_e_settle_s"] is not None
    assert metrics["y_e_settle_s"] <= 1.5 * reference.metrics()["y_e_settle_s"]
    assert abs(metrics["final"]["y_e"]) < 0.05
    assert png.stat().st_size > 10_000
    header = log.read_text().splitlines()[0]
    assert header.startswith("t,x,y,psi,u,v,r,s,x_e,y_e")
    assert "daemon: loop rate:" in done.stderr
