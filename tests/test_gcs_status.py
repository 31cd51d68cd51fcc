"""Issue 14 item 17: live status for a GCS (NAMED_VALUE_FLOAT once a second, STATUSTEXT on state
changes and at each leg's end) and the per-leg quality table in the exit report."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest

from tests.support.fake_rig import FakeRig, run_fake
from usv_companion.daemon import format_report
from usv_companion.daemon.engagement import State
from usv_companion.daemon.service import STATE_CODES
from usv_companion.legquality import LegQuality

TWO_LEGS = """\
usv_mission: 1
name: two-legs
frame: local
origin: {lat: 63.4389, lon: 10.3990}
vessel: cybership2-paper
defaults:
  speed: 5.0
  guidance: {law: improved-los, l1: 10, l2: 0.5, l3: 1, l4: 20}
  control: {k1: 10, k2: 20, k3: 20}
  end: stop
legs:
  - line: {from: [0, 0], to: [50, 0]}
  - line: {from: [50, 0], to: [100, 0]}
start:
  state: {x: 0, y: 1, psi_deg: 0, u: 5, v: 0, r: 0}
  s0: 0
"""


def test_leg_quality_rms_max_and_robust_settle_time() -> None:
    q = LegQuality([0.0, 10.0], ["a", "b"], bound=0.5)
    dt = 0.02
    ended = []
    for k in range(1000):  # leg a: 2 m decaying to 0 with one 1-tick spike at 8 s
        t = k * dt
        y = 2.0 * math.exp(-t) + (1.0 if k == 400 else 0.0)
        ended += q.update(t, 0.5 * t, y)
    assert ended == []  # still on leg a (s < 10)
    ended = q.update(20.0, 12.0, 0.9)  # leg b starts outside the band: a ends
    assert len(ended) == 1 and ended[0].label == "a"
    a = ended[0]
    ys = [2.0 * math.exp(-k * dt) + (1.0 if k == 400 else 0.0) for k in range(1000)]
    assert a.max_y_e_m == pytest.approx(2.0)
    assert a.rms_y_e_m == pytest.approx(math.sqrt(sum(y * y for y in ys) / 1000))
    assert a.settle_s == pytest.approx(math.log(4.0), abs=dt)  # the spike does not count
    assert a.complete and "ts 1.4s" in a.statustext() and len(a.statustext()) <= 50
    b = q.finish(complete=False)
    assert b is not None and b.settle_s is None and not b.complete
    assert "never" in b.statustext()


def test_status_statustext_per_leg_and_report_table(tmp_path: Path) -> None:
    mission = tmp_path / "two-legs.yaml"
    mission.write_text(TWO_LEGS)

    def nvf(rig: FakeRig, name: str) -> list[tuple[float, float]]:
        return [
            (s.t, s.msg.value)
            for s in rig.vehicle.seen("NAMED_VALUE_FLOAT")
            if str(s.msg.name).rstrip("\x00") == name
        ]

    def texts(rig: FakeRig) -> list[str]:
        return [str(s.msg.text).rstrip("\x00") for s in rig.vehicle.seen("STATUSTEXT")]

    async def scenario(rig: FakeRig) -> None:
        t_eng = await rig.wait_engaged()
        await rig.within(30.0, lambda: any("leg 1 done" in t for t in texts(rig)), "leg 1 end")
        await rig.within(30.0, lambda: any("leg 2 done" in t for t in texts(rig)), "leg 2 end")
        states = nvf(rig, "usv_state")
        before = [v for t, v in states if t < t_eng - 0.1]
        assert before and set(before) <= {STATE_CODES[State.WAITING_LINK], STATE_CODES[State.READY]}
        assert STATE_CODES[State.ENGAGED] in [v for _, v in states]
        assert STATE_CODES[State.DONE] == states[-1][1] or any("USV DONE" in t for t in texts(rig))
        times = [t for t, _ in states]
        gaps = [b - a for a, b in itertools.pairwise(times)]
        assert gaps and max(gaps) < 1.1 and min(gaps) > 0.9  # 1 Hz
        assert {v for _, v in nvf(rig, "leg")} == {1.0, 2.0}
        rms = [v for _, v in nvf(rig, "leg_rms")]
        assert rms and all(0.5 < v < 1.5 for v in rms)  # the fake boat goes straight, 1 m off
        assert nvf(rig, "xte")  # the existing 10 Hz errors are still there
        assert all(len(t) <= 50 for t in texts(rig))

    rig = run_fake(mission, scenario, auto_engage=True, vehicle_speed_m_s=5.0)
    legs = rig.daemon.report()["legs"]
    assert [g["leg"] for g in legs] == [1, 2]
    assert all(g["complete"] for g in legs)
    assert all(g["max_y_e_m"] == pytest.approx(1.0, abs=0.05) for g in legs)
    assert all(g["settle_s"] is None for g in legs)  # 1 m off the line: never within 0.5 m
    lines = format_report(rig.daemon.report())
    assert any(line.startswith("legs (|y_e|)") for line in lines)
    assert sum(" never " in line for line in lines) == 2
