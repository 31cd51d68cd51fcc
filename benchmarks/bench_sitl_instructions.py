"""usv-sitl's cost per simulated second (issue 10), in instructions and in CPU time.

The SITL's work per tick, driven in this process on a fixed input, the way a daemon following a
mission in manual-rc at 50 Hz drives it: the server built by ``sitl.cli.build_server`` (the
arguments of ``bench_daemon.py``'s usv-sitl) with one ``--out`` to a UDP socket on 127.0.0.1
that nobody reads; the daemon's start-up (ARM, and ATTITUDE, GLOBAL_POSITION_INT and
LOCAL_POSITION_NED asked at 40 Hz with MAV_CMD_SET_MESSAGE_INTERVAL, the rate the SITL grants a
50 Hz ask); then per tick one RC_CHANNELS_OVERRIDE datagram (ch1 sweeping, ch3 fixed: the boat
turns and moves), a HEARTBEAT each second, ``Transport.poll(0)`` to take them in and
``Server.tick()``. What the loop does between ticks (sleeping in ``select``) is not in it.

Figures:

* **instructions per simulated second** under valgrind's callgrind (``valgrind`` must be
  installed): (count with ``--seconds`` - count with ``--seconds`` / 3) / (2/3 ``--seconds``),
  so start-up, imports and the set-up cancel out; ``PYTHONHASHSEED=0`` and the cyclic collector
  off make the count the same from run to run (the figure immune to a loaded machine);
* **CPU per simulated second** (process time, median of ``--repeats``), without valgrind;
* **digest**: a SHA-256 of every datagram the SITL sent, tick by tick (what and when), read
  from the sink in a separate run: two trees with the same digest behave identically on this
  input.

``--against TREE`` measures another checkout the same way (e.g. the tree before a change).

Run: .venv/bin/python benchmarks/bench_sitl_instructions.py [--against ../wt-base]
         [--seconds 15] [--repeats 5] [--no-callgrind]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

from bench_instructions import callgrind_count  # beside this file

ROOT = Path(__file__).resolve().parent.parent
RATE_HZ = 50  # the SITL's loop rate and the daemon's set-point rate
SITL_ARGS = (
    "--vessel", "cybership2-paper", "--origin", "63.4389,10.3990", "--initial=0,0,0,0.5,0,0",
)  # fmt: skip


def work(seconds: float, mode: str) -> None:
    """The measured work (in the child, with the tree on PYTHONPATH); prints a JSON line."""
    import gc
    import socket
    import time

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from sitl.cli import build_parser, build_server

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    port = sink.getsockname()[1]
    server = build_server(build_parser().parse_args([*SITL_ARGS, "--out", f"udp:127.0.0.1:{port}"]))
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    to = ("127.0.0.1", server.local_ports()[0])
    digest = hashlib.sha256()

    def feed(*datagrams: bytes) -> None:
        for data in datagrams:
            tx.sendto(data, to)

    def read_sink() -> None:
        while True:
            try:
                digest.update(sink.recv(65535))
            except BlockingIOError:
                return

    cmd = mavlink2.MAVLink_command_long_message
    feed(cmd(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs))
    for msgid in (30, 33, 32):  # ATTITUDE, GLOBAL_POSITION_INT, LOCAL_POSITION_NED at 40 Hz
        ask = cmd(1, 1, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid, 25_000, 0, 0, 0, 0, 0)
        feed(ask.pack(gcs))
    server.transport.poll(0.0, server.t)
    # the input datagrams, packed in advance: the daemon's work, not the SITL's
    ticks = round(seconds * RATE_HZ)
    inputs: list[list[bytes]] = []
    for k in range(ticks):
        steer = round(1500 + 300 * math.sin(2 * math.pi * k / (8 * RATE_HZ)))
        chans = [65535] * 8  # ch1 steering, ch3 throttle, the others left alone (manual-rc)
        chans[0], chans[2] = steer, 1750
        rc = mavlink2.MAVLink_rc_channels_override_message(1, 1, *chans)
        tick_in = [rc.pack(gcs)]
        if k % RATE_HZ == 0:  # the daemon's HEARTBEAT, 1 Hz
            tick_in.append(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(gcs))
        inputs.append(tick_in)
    if mode == "digest":
        read_sink()
        digest.update(b"start")
    gc.disable()  # no collections in the count
    cpu0 = time.process_time()
    for tick_in in inputs:
        feed(*tick_in)
        server.transport.poll(0.0, server.t)
        server.tick()
        if mode == "digest":
            read_sink()
            digest.update(b"tick")
    cpu = time.process_time() - cpu0
    if server.autopilot.armed is not True or server.meas.north == 0.0:
        raise SystemExit("bench_sitl_instructions: the boat never moved (the harness is wrong)")
    server.close()
    sink.close()
    tx.close()
    import sitl

    tree = str(Path(sitl.__file__).resolve().parent.parent)
    print(json.dumps({"tree": tree, "cpu": cpu, "digest": digest.hexdigest(), "t": server.t}))


def child(tree: Path, seconds: float, mode: str) -> dict:
    """One run of :func:`work` in a child process; its JSON line."""
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONHASHSEED="0")
    out = subprocess.run(
        [sys.executable, __file__, "--work", str(seconds), mode],
        env=env, cwd=str(tree), check=True, capture_output=True, text=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def instructions(tree: Path, seconds: float) -> int:
    """Instructions of one child run of :func:`work` under callgrind."""
    return callgrind_count([sys.executable, __file__, "--work", str(seconds), "count"], tree)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=15.0, help="simulated seconds (15)")
    ap.add_argument("--repeats", type=int, default=5, help="CPU-time runs per tree (5)")
    ap.add_argument("--against", metavar="TREE", help="another checkout, measured the same way")
    ap.add_argument("--no-callgrind", action="store_true", help="CPU time and digest only")
    ap.add_argument("--work", nargs=2, metavar=("SECONDS", "MODE"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.work is not None:
        work(float(args.work[0]), args.work[1])
        return
    trees = {"this": ROOT}
    if args.against:
        trees["against"] = Path(args.against).resolve()
    digest = {name: child(tree, args.seconds, "digest") for name, tree in trees.items()}
    for name, tree in trees.items():
        if Path(digest[name]["tree"]) != tree:
            raise SystemExit(f"{name}: imported sitl from {digest[name]['tree']}, not {tree}")
    cpu: dict[str, list[float]] = {name: [] for name in trees}
    for i in range(args.repeats):  # alternating, so the machine's load falls on both alike
        for name in trees if i % 2 == 0 else reversed(list(trees)):
            cpu[name].append(child(trees[name], args.seconds, "cpu")["cpu"])
    insn: dict[str, float] = {}
    if not args.no_callgrind:
        if shutil.which("valgrind") is None:
            raise SystemExit("bench_sitl_instructions: valgrind is not installed")
        short = args.seconds / 3
        for name, tree in trees.items():
            n_long, n_short = instructions(tree, args.seconds), instructions(tree, short)
            insn[name] = (n_long - n_short) / (args.seconds - short)
    print(
        f"bench_sitl_instructions: usv-sitl per simulated second ({args.seconds:g} s; "
        f"RC_CHANNELS_OVERRIDE in at {RATE_HZ} Hz, 3 streams out at 40 Hz)"
    )
    print(f"  {'figure':34s}" + "".join(f"{name:>20s}" for name in trees))
    if insn:
        print(f"  {'instructions (callgrind)':34s}" + "".join(f"{insn[n]:>20,.0f}" for n in trees))
    label = f"CPU ms, median of {args.repeats}"
    ms = {n: 1e3 * statistics.median(cpu[n]) / args.seconds for n in trees}
    print(f"  {label:34s}" + "".join(f"{ms[n]:>20.2f}" for n in trees))
    label = "digest of what it sent"
    print(f"  {label:34s}" + "".join(f"{digest[n]['digest'][:16]:>20s}" for n in trees))


if __name__ == "__main__":
    main()
