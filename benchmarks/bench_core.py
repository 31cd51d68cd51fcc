"""Benchmarks of the pure core (issues 2 and 10). Prints figures; asserts nothing.

1. Control step: the median time of one full control step (errors, guidance, laws,
   saturation) against the median cost, in the same run, of pymavlink decoding one ATTITUDE
   plus one GLOBAL_POSITION_INT and encoding one RC_CHANNELS_OVERRIDE. Goal: ratio <= 0.5.
2. Simulation speed: simulated seconds per wall second for paper Case 1 at the default
   settings (zoh, 50 Hz control, 100 Hz RK4). Goal: >= 500x real time.

On a shared machine, ``--repeats N`` runs both N times and prints the medians as well (the ratio
is taken within each round, so both of its terms see the same load).

Run: .venv/bin/python benchmarks/bench_core.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path as FsPath

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(FsPath(__file__).resolve().parent.parent))

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from usv_companion.controller import Controller, VesselState
from usv_companion.mission.loader import load_mission
from usv_companion.simulate import SimConfig, simulate
from usv_companion.vessel import CYBERSHIP2_PAPER

ROOT = FsPath(__file__).resolve().parent.parent
REPEATS = 7


def per_call(fn, n: int) -> float:
    """Median over REPEATS of the mean time of one call, in seconds."""
    samples = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        samples.append((time.perf_counter() - t0) / n)
    return statistics.median(samples)


def bench_control_step() -> tuple[float, float]:
    mission = load_mission(ROOT / "missions" / "paper-case1-circle.yaml")
    ctrl = Controller(CYBERSHIP2_PAPER, mission.path, mission.guidance, mission.gains, 5.0, s0=3.0)
    state = VesselState(10.0, 5.0, 0.3, 2.0, 0.1, 0.05)

    def control() -> None:
        ctrl.s = 3.0
        ctrl.step(state, 0.02)

    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    att = mav.attitude_encode(1000, 0.01, -0.02, 0.3, 0.001, 0.002, 0.05).pack(mav)
    gpi = mav.global_position_int_encode(1000, 634389000, 103990000, 0, 0, 250, -30, 0, 1720)
    gpi_bytes = gpi.pack(mav)
    rx = mavlink2.MAVLink(None)
    rx.robust_parsing = True
    out = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)

    def messages() -> None:
        rx.parse_buffer(att)
        rx.parse_buffer(gpi_bytes)
        out.rc_channels_override_encode(1, 1, 1550, 0, 1600, 0, 0, 0, 0, 0).pack(out)

    for _ in range(200):  # warm up
        control()
        messages()
    return per_call(control, 2000), per_call(messages, 2000)


def bench_simulation() -> float:
    mission = load_mission(ROOT / "missions" / "paper-case1-circle.yaml")
    walls = []
    for _ in range(5):
        t0 = time.perf_counter()
        r = simulate(mission, CYBERSHIP2_PAPER, config=SimConfig())
        walls.append(time.perf_counter() - t0)
    return float(r["t"][-1]) / statistics.median(walls)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1, help="rounds; medians printed when > 1")
    args = ap.parse_args()
    ratios, speeds = [], []
    for _ in range(max(1, args.repeats)):
        step, msgs = bench_control_step()
        print(f"control step, median:                            {step * 1e6:8.1f} us")
        print("pymavlink decode ATTITUDE + GLOBAL_POSITION_INT")
        print(f"  + encode RC_CHANNELS_OVERRIDE, median:         {msgs * 1e6:8.1f} us")
        print(f"ratio control / messages:                        {step / msgs:8.2f}  (goal <= 0.5)")
        speed = bench_simulation()
        print(
            f"simulation speed, Case 1, zoh 50 Hz, RK4 100 Hz: {speed:8.0f} x real time "
            "(goal >= 500)"
        )
        ratios.append(step / msgs)
        speeds.append(speed)
    if len(ratios) > 1:
        print(
            f"medians over {len(ratios)} rounds: ratio {statistics.median(ratios):.2f}, "
            f"simulation {statistics.median(speeds):.0f} x real time"
        )


if __name__ == "__main__":
    main()
