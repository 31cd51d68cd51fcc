"""Issue 14 item 16: ``run --shadow LAW`` computes and logs a second guidance law's commands on
the live telemetry and never sends them."""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

from tests.support import zygote
from tests.support.fake_rig import FakeRig, run_fake
from usv_companion.columns import SHADOW_COLUMNS

REPO = Path(__file__).resolve().parents[1]
CASE2 = REPO / "missions" / "paper-case2-line.yaml"


def test_shadow_law_is_logged_beside_the_main_one_and_never_sent(tmp_path: Path) -> None:
    log = tmp_path / "run.csv"

    async def scenario(rig: FakeRig) -> None:
        t0 = await rig.wait_engaged()
        await rig.run_until(t0 + 5.0)

    rig = run_fake(
        CASE2, scenario, auto_engage=True, vehicle_speed_m_s=2.0, log=str(log), shadow="classic-los"
    )
    with open(log, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and list(rows[0])[-len(SHADOW_COLUMNS) :] == list(SHADOW_COLUMNS)
    f = [{k: float(v) for k, v in r.items()} for r in rows]
    assert all(math.isfinite(r["shadow_tau_u"]) and math.isfinite(r["shadow_tau_r"]) for r in f)
    assert all(math.isnan(r["shadow_r_d"]) for r in f)  # manual-rc: no r_d
    # the same boat: the same cross-track error at the start, another law's commands
    assert abs(f[0]["shadow_y_e"] - f[0]["y_e"]) < 1e-6
    assert max(abs(r["shadow_tau_r"] - r["tau_r"]) for r in f) > 1.0
    # one set-point per engaged tick, the main law's: nothing of the shadow went out
    sent = [
        s
        for s in rig.vehicle.received
        if s.msg.get_type() == "RC_CHANNELS_OVERRIDE" and s.msg.chan1_raw not in (0, 1500)
    ]
    assert len(sent) <= len(rows) + 1


def test_shadow_of_an_unknown_law_is_refused_before_start() -> None:
    p = zygote.run(
        [
            sys.executable, "-m", "usv_companion.cli", "run", "--connect", "udpin:127.0.0.1:0",
            "--mission", str(CASE2), "--shadow", "classic-lso", "--no-tlog",
        ],
        cwd=str(REPO), capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert p.returncode == 2
    assert "--shadow must be one of" in p.stderr and "classic-los" in p.stderr
