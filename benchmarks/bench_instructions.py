"""Instruction counts of the daemon's per-tick work (issue 10), immune to a noisy machine.

On a shared 2-core machine wall and CPU times move by tens of percent from one minute to the
next; the number of instructions a piece of work executes does not. This runs, under valgrind's
callgrind (``valgrind`` must be installed), N rounds of:

* **tick**: the state prediction to the control instant, one control step on paper Case 1, the
  manual-rc set-point encoding and its pymavlink packing;
* **rx**: one ATTITUDE, one GLOBAL_POSITION_INT and one LOCAL_POSITION_NED parsed by pymavlink
  and taken by :class:`usv_companion.mavlink.telemetry.Telemetry` (what the vehicle sends per
  tick at 50 Hz),

and prints the instructions per round: (count with N rounds - count with none) / N, so start-up
and imports cancel out. ``PYTHONHASHSEED=0`` and the cyclic collector off make the count the
same from run to run. ``--against TREE`` counts another checkout's code the same way (only
APIs both trees have are used), e.g. the pre-redesign tree.

Not measured here: the event loop, the system calls and the cold caches of a real 50 Hz loop
(``bench_daemon.py`` measures those, as CPU time).

Run: .venv/bin/python benchmarks/bench_instructions.py [--against ../wt-base] [--rounds 300]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PARTS = ("tick", "rx")
FRAMES = 1000  # telemetry frames packed in advance: the most rounds a count can have


def work(rounds: int, part: str) -> None:
    """The measured work (run in the child, under callgrind, with the tree on PYTHONPATH)."""
    import gc
    import inspect

    gc.disable()  # no collections in the count
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    import usv_companion
    from usv_companion.controller import Controller, VesselState
    from usv_companion.mavlink.setpoints import SetpointEncoder
    from usv_companion.mavlink.telemetry import Telemetry
    from usv_companion.mission.loader import load_mission
    from usv_companion.predict import InputHistory, predict
    from usv_companion.vessel import CYBERSHIP2_PAPER as vessel

    tree = Path(usv_companion.__file__).resolve().parent.parent
    mission = load_mission(tree / "missions" / "paper-case1-circle.yaml")
    ctl = Controller(vessel, mission.path, mission.guidance, mission.gains, 5.0, s0=3.0)
    state = VesselState(10.0, 5.0, 0.3, 2.0, 0.1, 0.05)
    inputs = InputHistory()
    for k in range(10):
        inputs.record(k * 0.02, 100.0, 5.0)
    enc = SetpointEncoder("manual-rc", vessel, 1, 1)
    extra = {"u": 2.0} if "u" in inspect.signature(enc.command).parameters else {}

    class Sink:
        def write(self, buf: bytes) -> None:
            pass

    out = mavlink2.MAVLink(Sink(), 255, 191)
    src = mavlink2.MAVLink(None, 1, 1)
    params = inspect.signature(Telemetry).parameters
    kw = {k: v for k, v in (("vessel", vessel), ("timeout", 0.5)) if k in params}
    tel = Telemetry(target_system=1, **kw)  # type: ignore[arg-type]
    tel.target_component = 1
    tel.set_origin(63.4389, 10.3990, "mission")
    rx = mavlink2.MAVLink(None)
    rx.robust_parsing = True
    # the frames are packed for every run alike (also for rounds = 0), so their cost cancels
    frames = [
        src.attitude_encode(1000 + 20 * k, 0.0, 0.0, 0.3, 0.0, 0.0, 0.05).pack(src)
        + src.global_position_int_encode(
            1000 + 20 * k, 634389000 + k, 103990000 + k, 0, 0, 250, -30, 0, 1720
        ).pack(src)
        + src.local_position_ned_encode(1000 + 20 * k, 1.0, 2.0, 0.0, 2.5, -0.3, 0.0).pack(src)
        for k in range(FRAMES)
    ]
    for k in range(rounds):
        if part == "tick":
            ctl.s = 3.0
            x = predict(state, 0.165, 0.18, vessel, inputs)
            law = ctl.step(x, 0.02).law
            sp = enc.command(float(law.tau_u), float(law.tau_r), 5.0, 0.0, 1000, **extra)
            out.send(sp.msg)
        else:
            for msg in rx.parse_buffer(frames[k % FRAMES]) or []:
                if tel.accept(msg):
                    tel.update(msg, 1.0 + 0.02 * k)
    if part == "rx" and rounds and tel.state is None:
        raise SystemExit("rx: the telemetry never made a state (the harness is wrong)")


def callgrind_count(argv: list[str], tree: Path) -> int:
    """Instructions (user space) of ``argv`` run under callgrind with the code of ``tree``
    (``PYTHONPATH``, working directory) and ``PYTHONHASHSEED=0``; its output discarded.
    Also used by bench_sitl_instructions.py."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        env = dict(os.environ, PYTHONPATH=str(tree), PYTHONHASHSEED="0")
        subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", *argv],
            env=env, cwd=str(tree), check=True,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        m = re.search(r"^(?:summary|totals):\s*(\d+)", out.read_text(), re.M)
        if m is None:
            raise SystemExit("no instruction count in the callgrind output")
        return int(m.group(1))


def count(tree: Path, rounds: int, part: str) -> int:
    """Instructions of one child run of :func:`work` under callgrind."""
    return callgrind_count([sys.executable, __file__, "--work", str(rounds), part], tree)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=300, help=f"rounds per count (<= {FRAMES})")
    ap.add_argument("--against", metavar="TREE", help="another checkout, counted the same way")
    ap.add_argument("--work", nargs=2, metavar=("N", "PART"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.work is not None:
        work(int(args.work[0]), args.work[1])
        return
    if shutil.which("valgrind") is None:
        raise SystemExit("bench_instructions: valgrind is not installed")
    rounds = min(max(1, args.rounds), FRAMES)
    trees = {"this": ROOT}
    if args.against:
        trees["against"] = Path(args.against).resolve()
    print(f"bench_instructions: instructions per round (callgrind, {rounds} rounds)")
    print(f"  {'part':44s}" + "".join(f"{name:>12s}" for name in trees))
    results = {}
    for name, tree in trees.items():
        base = count(tree, 0, "tick")
        results[name] = {part: (count(tree, rounds, part) - base) / rounds for part in PARTS}
    labels = {
        "tick": "tick: predict + control step + encode + pack",
        "rx": "rx: ATTITUDE + GLOBAL_POSITION_INT + LOCAL_POS",
    }
    for part in PARTS:
        print(f"  {labels[part]:44s}" + "".join(f"{results[n][part]:12,.0f}" for n in trees))


if __name__ == "__main__":
    main()
