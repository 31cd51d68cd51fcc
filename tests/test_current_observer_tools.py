"""The current observer as an option of the tools a user runs: ``simulate`` (in process and on
the command line) and the daemon (``usv-companion run --current-observer``, against usv-sitl's
own vehicle code, in process on fake time).

The scenario: the Otter on a straight line at 1.5 m/s in a 0.3 m/s current across it. The law
fed with ground velocity holds a steady cross-track offset (about 2 m); with the observer's
estimate the offset goes.
"""

from __future__ import annotations

import asyncio
import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sitl.environment import current_ned
from tests.support import zygote
from tests.support.companion import truth_of
from tests.support.fake_rig import FakeRig, run_fake
from tests.support.fake_sitl import sitl_vehicle
from usv_companion.config import merge_settings
from usv_companion.errors import ConfigError
from usv_companion.mission.loader import load_mission
from usv_companion.simulate import SimConfig, simulate
from usv_companion.vessel import OTTER

REPO = Path(__file__).resolve().parents[1]

# A straight line towards north-east; the current flows towards 135 deg: straight across it.
LINE = """\
usv_mission: 1
name: otter-cross-current
frame: local
origin: {lat: 63.4389, lon: 10.3990}
vessel: otter
defaults:
  speed: 1.5
  guidance: {law: improved-los, l1: 10, l2: 0.5, l3: 1, l4: 20}
  control: {k1: 1, k2: 1, k3: 2}
  end: stop
legs:
  - line: {from: [0, 0], to: [300, 300]}
start:
  state: {x: 0, y: 0, psi_deg: 45, u: 1.5, v: 0, r: 0}
"""
CURRENT_ARG = "0.3@135"
CURRENT = current_ned(0.3, math.radians(135.0))  # (V_n, V_e) m/s


@pytest.fixture
def line_file(tmp_path: Path) -> Path:
    f = tmp_path / "otter-line.yaml"
    f.write_text(LINE, encoding="utf-8")
    return f


def run_line(line_file: Path, observer: bool, current: tuple[float, float], **kw: object):
    cfg = SimConfig(duration=60.0, current_ned=current, current_observer=observer, **kw)  # type: ignore[arg-type]
    return simulate(load_mission(line_file), OTTER, config=cfg)


def test_the_observer_removes_the_steady_offset_a_cross_current_causes(line_file: Path) -> None:
    without = run_line(line_file, False, CURRENT)
    with_obs = run_line(line_file, True, CURRENT)
    assert abs(without["y_e"][-1]) > 0.5  # the offset of the law on ground velocity
    assert abs(with_obs["y_e"][-1]) < 0.05
    est = with_obs.extras["observer_state"][-1, 2:]
    assert math.hypot(est[0] - CURRENT[0], est[1] - CURRENT[1]) < 0.03
    assert without.extras["observer_state"].shape[1] == 0


@pytest.mark.parametrize("mode", ["zoh", "continuous"])
def test_without_a_current_the_observer_changes_nothing_measurable(
    line_file: Path, mode: str
) -> None:
    """The docstring's claim: with an exact model and no current the innovation stays 0. In
    continuous mode the observer is integrated in the plant's RK4 and stays exact to rounding;
    in zoh mode its Euler step differs from the plant's RK4 sub-steps by O(dt^2) per step."""
    dt = 0.02 if mode == "zoh" else 0.01
    kw = {"mode": mode, "control_dt": dt}
    plain = run_line(line_file, False, (0.0, 0.0), **kw)
    obs = run_line(line_file, True, (0.0, 0.0), **kw)
    bound = 1e-9 if mode == "continuous" else 1e-6
    for key in ("x_e", "y_e", "phi_e", "u", "tau_u", "tau_r"):
        assert abs(obs[key][-1] - plain[key][-1]) < bound, key
    assert np.max(np.abs(obs.extras["observer_state"][:, 2:])) < bound / 10


def test_the_speed_governor_is_refused_in_continuous_mode(line_file: Path) -> None:
    with pytest.raises(ValueError, match="needs the zoh mode"):
        run_line(line_file, False, (0.0, 0.0), mode="continuous", speed_governor=True)


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return zygote.run(
        [sys.executable, "-m", "usv_companion.cli", *args],
        cwd=str(REPO),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def test_simulate_command_shows_the_offset_and_its_removal(line_file: Path) -> None:
    common = ("simulate", str(line_file), "--duration", "60", "--current", CURRENT_ARG, "--json")
    plain = cli(*common)
    observed = cli(*common, "--current-observer")
    assert plain.returncode == 0 and observed.returncode == 0, plain.stderr + observed.stderr
    m0, m1 = json.loads(plain.stdout), json.loads(observed.stdout)
    assert m0["current_ned_m_s"] == pytest.approx(list(CURRENT))
    assert abs(m0["final"]["y_e"]) > 0.5 and m0["current_estimate_m_s"] is None
    assert abs(m1["final"]["y_e"]) < 0.05
    assert m1["current_estimate_m_s"] == pytest.approx(list(CURRENT), abs=0.03)
    text = cli("simulate", str(line_file), "--current", CURRENT_ARG, "--current-observer")
    assert text.returncode == 0 and "observer's estimate" in text.stdout


@pytest.mark.parametrize("bad", ["0.3", "0.3@x", "9@90", "0.3@90,2"])
def test_simulate_command_rejects_a_bad_current(line_file: Path, bad: str) -> None:
    r = cli("simulate", str(line_file), f"--current={bad}")
    assert r.returncode == 2 and "--current" in r.stderr


def test_the_daemon_refuses_the_observer_in_guided_rate() -> None:
    base = {"connect": "udpout:127.0.0.1:1", "mission": "m.yaml", "current_observer": True}
    assert merge_settings({}, base).current_observer
    with pytest.raises(ConfigError, match="current_observer needs an output"):
        merge_settings({}, {**base, "output": "guided-rate"})


# ------------------------------------------------------------------ the daemon, on fake time

FOLLOW_S = 25.0  # from engagement (s): the observer has learnt the current by then
TAIL_S = 3.0  # the cross-track error is measured over the last TAIL_S seconds
STOP_TIMEOUT_S = 10.0  # real seconds the service may take to stop


def test_the_daemon_learns_the_current_and_holds_the_line_closer_with_it(
    line_file: Path, tmp_path: Path
) -> None:
    """Both runs (50 Hz, manual-rc) against usv-sitl's own vehicle in 0.3 m/s at 135 deg, in
    process on fake time (:mod:`tests.support.fake_sitl`): the daemon's service and the SITL
    server tick on one fake clock; the log and the JSON report are the daemon's own files."""
    mission = load_mission(line_file)
    logs = {k: tmp_path / f"{k}.csv" for k in ("plain", "observer")}
    reports = {k: tmp_path / f"{k}.json" for k in ("plain", "observer")}
    tails: dict[str, float] = {}
    for key, observer in (("plain", False), ("observer", True)):

        async def scenario(rig: FakeRig, key: str = key) -> None:
            t0 = await rig.wait_engaged()
            await rig.run_until(t0 + FOLLOW_S)
            truth = truth_of(mission, rig.vehicle.seen("GLOBAL_POSITION_INT", after=t0))
            tail = truth.t > truth.t[-1] - TAIL_S
            tails[key] = float(np.sqrt(np.mean(truth.y_e[tail] ** 2)))
            rig.daemon.request_stop("test over")  # as SIGTERM does
            assert await asyncio.wait_for(asyncio.shield(rig.task), STOP_TIMEOUT_S) == 0

        run_fake(
            line_file,
            scenario,
            vehicle=sitl_vehicle("--current", CURRENT_ARG, vessel="otter"),
            vessel="otter",
            auto_engage=True,
            output="manual-rc",
            log=str(logs[key]),
            report_json=str(reports[key]),
            current_observer=observer,
        )
    plain, observed = (json.loads(reports[k].read_text()) for k in ("plain", "observer"))
    assert plain["current_estimate_m_s"] is None
    est = observed["current_estimate_m_s"]
    assert math.hypot(est[0] - CURRENT[0], est[1] - CURRENT[1]) < 0.05, est
    assert tails["plain"] > 1.0, tails  # the offset of the law on ground velocity
    assert tails["observer"] < 0.5 * tails["plain"], tails
    with logs["observer"].open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[-1]["current_e_hat"]) == pytest.approx(CURRENT[1], abs=0.05)
    with logs["plain"].open(encoding="utf-8") as fh:
        assert "current_n_hat" not in (csv.DictReader(fh).fieldnames or [])
