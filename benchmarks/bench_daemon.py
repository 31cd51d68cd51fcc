"""Benchmark of the daemon at 50 Hz on loopback (issue 4). Prints figures; asserts nothing.

Runs, at the same time and for the same window:

* ``usv-sitl`` and ``usv-companion run`` following paper Case 1 (a circle: it never ends) in
  manual-rc at 50 Hz, engaged with --auto-engage;
* a **baseline**: an idle asyncio loop on the same event-loop type ticking the same
  :class:`usv_companion.clock.Ticker` at 50 Hz with an empty body, in its own process.

Figures (goals from the issue in brackets):

* tick jitter p50 / p99 (|start - deadline|) of the daemon and of the idle baseline  [p99 <= 1 ms]
* tick start -> set-point datagram handed to the kernel, median / p99             [p99 <= 0.5 ms]
* CPU of one core: the daemon, the idle baseline, and their difference            [<= 3 %]

The daemon's timing figures come from its exit report (--report-json): jitter over every tick,
latency over every set-point it sent. CPU is read from /proc/PID/stat over the measured window
only (after engagement), for both processes.

Run: .venv/bin/python benchmarks/bench_daemon.py [--duration 30]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (s), from /proc/PID/stat."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def baseline(duration: float) -> None:
    """The idle loop: the daemon's event loop and Ticker, with nothing to do."""
    from usv_companion.clock import MonotonicClock, Ticker, precise_event_loop

    ticker = Ticker(MonotonicClock(), 0.02)

    async def main() -> None:
        task = asyncio.create_task(ticker.run(lambda tick: None))
        await asyncio.sleep(duration)
        task.cancel()

    cpu0, t0 = time.process_time(), time.monotonic()
    with asyncio.Runner(loop_factory=precise_event_loop) as runner:
        runner.run(main())
    cpu = (time.process_time() - cpu0) / (time.monotonic() - t0)
    j = ticker.stats.jitter
    print(json.dumps({"p50": j.percentile(50), "p99": j.percentile(99), "n": j.count, "cpu": cpu}))


class Lines:
    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: list[str] = []
        self.cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            with self.cond:
                self.lines.append(raw.rstrip("\n"))
                self.cond.notify_all()

    def wait(self, text: str, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                for line in self.lines:
                    if text in line:
                        return line
                left = deadline - time.monotonic()
                if left <= 0:
                    raise SystemExit(f"no {text!r} within {timeout} s:\n" + "\n".join(self.lines))
                self.cond.wait(min(left, 0.2))


def spawn(argv: list[str]) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT))
    env.pop("NOTIFY_SOCKET", None)
    return subprocess.Popen(
        argv, cwd=str(ROOT), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
    )


def stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def ms(v: float | None) -> str:
    return "-" if v is None else f"{1e3 * v:.3f} ms"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=30.0, help="measured window (s)")
    ap.add_argument("--baseline", type=float, help=argparse.SUPPRESS)
    ap.add_argument(
        "--daemon-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="an extra argument for usv-companion run (repeat), e.g. --daemon-arg=--no-tlog",
    )
    args = ap.parse_args()
    if args.baseline is not None:
        baseline(args.baseline)
        return
    mission = ROOT / "missions" / "paper-case1-circle.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        daemon = spawn(
            [sys.executable, "-m", "usv_companion.cli", "run", "--connect", "udpin:127.0.0.1:0",
             "--mission", str(mission), "--auto-engage", "--report-json", str(report),
             *args.daemon_arg]
        )  # fmt: skip
        procs = [daemon]
        try:
            dl = Lines(daemon)
            port = int(dl.wait("link: local address", 20).rsplit(":", 1)[1])
            sitl = spawn(
                [sys.executable, "-m", "sitl.cli", "--vessel", "cybership2-paper",
                 "--origin", "63.4389,10.3990", "--initial=0,0,0,0.5,0,0",
                 "--out", f"udp:127.0.0.1:{port}"]
            )  # fmt: skip
            procs.append(sitl)
            dl.wait("-> ENGAGED", 30)
            base = spawn([sys.executable, __file__, "--baseline", str(args.duration)])
            procs.append(base)
            cpu0 = {p.pid: cpu_seconds(p.pid) for p in (daemon, sitl)}
            t0 = time.monotonic()
            base_out, _ = base.communicate(timeout=args.duration + 30)  # the window
            span = time.monotonic() - t0
            cpu1 = {p.pid: cpu_seconds(p.pid) for p in (daemon, sitl)}
            base_stats = json.loads(base_out.strip().splitlines()[-1])
        finally:
            for p in reversed(procs):
                stop(p)
        r = json.loads(report.read_text())
    d_cpu = (cpu1[daemon.pid] - cpu0[daemon.pid]) / span
    s_cpu = (cpu1[sitl.pid] - cpu0[sitl.pid]) / span
    base_cpu = float(base_stats["cpu"])
    jit, lat = r["tick_jitter_s"], r["send_latency_s"]
    print(f"bench_daemon: {args.duration:g} s engaged on paper Case 1, manual-rc at 50 Hz")
    print(f"  loop rate achieved       {r['loop_rate_hz']:.3f} Hz, {r['skipped_ticks']} skipped")
    print(
        f"  tick jitter              daemon p50 {ms(jit['p50'])}  p99 {ms(jit['p99'])}   "
        f"idle loop p50 {ms(base_stats['p50'])}  p99 {ms(base_stats['p99'])}   (goal p99 <= 1 ms)"
    )
    print(
        f"  tick -> datagram sent    median {ms(lat['p50'])}  p99 {ms(lat['p99'])}   "
        f"(goal p99 <= 0.5 ms, {lat['count']} set-points)"
    )
    print(
        f"  CPU of one core          daemon {100 * d_cpu:.2f} %   idle 50 Hz loop "
        f"{100 * base_cpu:.2f} %   difference {100 * (d_cpu - base_cpu):.2f} %   (goal <= 3 %)"
    )
    print(f"  (usv-sitl {100 * s_cpu:.2f} %; telemetry age p50 {ms(r['telemetry_age_s']['p50'])})")


if __name__ == "__main__":
    main()
