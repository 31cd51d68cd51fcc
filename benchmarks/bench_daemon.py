"""Benchmark of the daemon at 50 Hz on loopback (issue 4). Prints figures; asserts nothing.

Runs, at the same time and for the same window:

* ``usv-sitl`` and ``usv-companion run`` following paper Case 1 (a circle: it never ends) in
  manual-rc at 50 Hz, engaged with --auto-engage;
* a **baseline**: an idle asyncio loop on the same event-loop type ticking the same
  :class:`usv_companion.clock.Ticker` at 50 Hz with an empty body, in its own process.

Figures (goals from issue 10 in brackets):

* tick jitter p50 / p99 (|start - deadline|) of the daemon and of the idle baseline  [p99 <= 1 ms]
* tick start -> set-point datagram handed to the kernel, median / p99             [p99 <= 0.3 ms]
* CPU of one core: the daemon, the idle baseline, and their difference            [<= 1.5 %]
* the tick body's wall time, and how often the daemon's main thread sleeps and wakes (voluntary
  context switches per second: each is a pass of the event loop that blocked in select)

The daemon's timing figures come from its exit report (--report-json): jitter over every tick,
latency over every set-point it sent. CPU is read from /proc/PID/stat over the measured window
only (after engagement), for both processes.

A/B on a shared, noisy machine: ``--against TREE`` runs the daemon of another checkout (e.g. the
pre-redesign tree) and this one's alternately (ABBA...), ``--pairs`` times each, every run with
its own idle baseline and against this tree's usv-sitl, and prints the medians side by side.

Run: .venv/bin/python benchmarks/bench_daemon.py [--duration 30]
     .venv/bin/python benchmarks/bench_daemon.py --against ../wt-base --pairs 3 [--duration 20]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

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


def spawn(argv: list[str], root: Path = ROOT) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(root))
    env.pop("NOTIFY_SOCKET", None)
    return subprocess.Popen(
        argv, cwd=str(root), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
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


def wakeups(pid: int) -> int:
    """Voluntary context switches of a process's main thread: how often it slept and woke."""
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("voluntary_ctxt_switches:"):
                return int(line.split()[1])
    return 0


def measure(root: Path, duration: float, daemon_args: list[str]) -> dict[str, Any]:
    """One run: the daemon of the tree at ``root`` against this tree's usv-sitl, with the
    idle-loop baseline (this tree's) over the same window. The figures as a dict."""
    mission = root / "missions" / "paper-case1-circle.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        daemon = spawn(
            [sys.executable, "-m", "usv_companion.cli", "run", "--connect", "udpin:127.0.0.1:0",
             "--mission", str(mission), "--auto-engage", "--report-json", str(report),
             *daemon_args],
            root,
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
            base = spawn([sys.executable, __file__, "--baseline", str(duration)])
            procs.append(base)
            cpu0 = {p.pid: cpu_seconds(p.pid) for p in (daemon, sitl)}
            wake0 = wakeups(daemon.pid)
            t0 = time.monotonic()
            base_out, _ = base.communicate(timeout=duration + 30)  # the window
            span = time.monotonic() - t0
            cpu1 = {p.pid: cpu_seconds(p.pid) for p in (daemon, sitl)}
            wake1 = wakeups(daemon.pid)
            base_stats = json.loads(base_out.strip().splitlines()[-1])
        finally:
            for p in reversed(procs):
                stop(p)
        r = json.loads(report.read_text())
    d_cpu = (cpu1[daemon.pid] - cpu0[daemon.pid]) / span
    return {
        "root": str(root),
        "duration": duration,
        "rate_hz": r["loop_rate_hz"],
        "skipped": r["skipped_ticks"],
        "jitter": r["tick_jitter_s"],
        "work": r["tick_work_s"],
        "latency": r["send_latency_s"],
        "age_p50": r["telemetry_age_s"]["p50"],
        "cpu": d_cpu,
        "base": base_stats,
        "cpu_above_idle": d_cpu - float(base_stats["cpu"]),
        "sitl_cpu": (cpu1[sitl.pid] - cpu0[sitl.pid]) / span,
        "wakeups_hz": (wake1 - wake0) / span,
    }


def print_run(m: dict[str, Any]) -> None:
    jit, lat, base = m["jitter"], m["latency"], m["base"]
    print(f"bench_daemon: {m['duration']:g} s engaged on paper Case 1, manual-rc at 50 Hz"
          f"  [{m['root']}]")  # fmt: skip
    print(f"  loop rate achieved       {m['rate_hz']:.3f} Hz, {m['skipped']} skipped")
    print(
        f"  tick jitter              daemon p50 {ms(jit['p50'])}  p99 {ms(jit['p99'])}   "
        f"idle loop p50 {ms(base['p50'])}  p99 {ms(base['p99'])}   (goal p99 <= 1 ms)"
    )
    print(
        f"  tick -> datagram sent    median {ms(lat['p50'])}  p99 {ms(lat['p99'])}   "
        f"(goal p99 <= 0.3 ms, {lat['count']} set-points)"
    )
    print(f"  tick body (wall)         median {ms(m['work']['p50'])}  p99 {ms(m['work']['p99'])}")
    print(
        f"  CPU of one core          daemon {100 * m['cpu']:.2f} %   idle 50 Hz loop "
        f"{100 * base['cpu']:.2f} %   difference {100 * m['cpu_above_idle']:.2f} %   "
        "(goal <= 1.5 %)"
    )
    print(
        f"  (usv-sitl {100 * m['sitl_cpu']:.2f} %; daemon wake-ups {m['wakeups_hz']:.0f}/s; "
        f"telemetry age p50 {ms(m['age_p50'])})"
    )


FIGURES: tuple[tuple[str, Callable[[dict[str, Any]], float | None], str], ...] = (
    ("CPU above idle loop (% core)", lambda m: 100 * m["cpu_above_idle"], "{:.2f}"),
    ("daemon CPU (% core)", lambda m: 100 * m["cpu"], "{:.2f}"),
    ("idle loop CPU (% core)", lambda m: 100 * m["base"]["cpu"], "{:.2f}"),
    ("tick -> datagram p50 (ms)", lambda m: _ms(m["latency"]["p50"]), "{:.3f}"),
    ("tick -> datagram p99 (ms)", lambda m: _ms(m["latency"]["p99"]), "{:.3f}"),
    ("tick jitter p99 (ms)", lambda m: _ms(m["jitter"]["p99"]), "{:.3f}"),
    ("idle loop jitter p99 (ms)", lambda m: _ms(m["base"]["p99"]), "{:.3f}"),
    ("tick body p50 (ms)", lambda m: _ms(m["work"]["p50"]), "{:.3f}"),
    ("daemon wake-ups (1/s)", lambda m: m["wakeups_hz"], "{:.0f}"),
)


def _ms(v: float | None) -> float | None:
    return None if v is None else 1e3 * v


def print_pairs(runs: dict[str, list[dict[str, Any]]]) -> None:
    """Medians over the runs of each tree, side by side."""
    names = list(runs)
    n = min(len(v) for v in runs.values())
    print(f"\nmedians over {n} alternating pairs ({', '.join(names)}):")
    print(f"  {'figure':32s}" + "".join(f"{name:>14s}" for name in names))
    for label, get, fmt in FIGURES:
        cells = []
        for name in names:
            vals = [v for v in (get(m) for m in runs[name]) if v is not None]
            cells.append(fmt.format(statistics.median(vals)) if vals else "-")
        print(f"  {label:32s}" + "".join(f"{c:>14s}" for c in cells))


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
    ap.add_argument(
        "--against",
        metavar="TREE",
        help="another checkout (e.g. the pre-redesign tree): its daemon is run alternately "
        "with this one's, against the same usv-sitl, and the medians are printed side by side",
    )
    ap.add_argument(
        "--pairs", type=int, default=3, help="alternating runs of each tree with --against (3)"
    )
    args = ap.parse_args()
    if args.baseline is not None:
        baseline(args.baseline)
        return
    if args.against is None:
        print_run(measure(ROOT, args.duration, args.daemon_arg))
        return
    trees = {"this": ROOT, "against": Path(args.against).resolve()}
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
    for i in range(args.pairs):
        order = list(trees) if i % 2 == 0 else list(reversed(trees))  # ABBA...
        for name in order:
            m = measure(trees[name], args.duration, args.daemon_arg if name == "this" else [])
            runs[name].append(m)
            print_run(m)
            sys.stdout.flush()
    print_pairs(runs)


if __name__ == "__main__":
    main()
