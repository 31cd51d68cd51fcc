"""Start ``usv-companion run`` in a subprocess for a test, read its log, and always stop it.

    with run_daemon("--connect", f"udpout:127.0.0.1:{port}", "--mission", MISSION) as d:
        d.wait_for_line("-> ENGAGED", timeout=20)
        ...
        code = d.terminate()          # SIGTERM, the exit code

stderr (the log) and stdout (the exit report) are collected by reader threads; waits are
bounded and synchronise on lines, never on fixed sleeps. On leaving the block the process is
stopped: SIGTERM, then SIGKILL after 5 s.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from . import zygote

REPO_ROOT = Path(__file__).resolve().parents[2]


@dataclass
class DaemonProcess:
    proc: subprocess.Popen[str]
    _lines: list[tuple[float, str]] = field(default_factory=list)  # (monotonic time, line)
    _out: list[str] = field(default_factory=list)
    _cond: threading.Condition = field(default_factory=threading.Condition)
    _readers: list[threading.Thread] = field(default_factory=list)

    def _read(self, stream: object, into: list) -> None:  # type: ignore[type-arg]
        for raw in stream:  # type: ignore[attr-defined]
            line = raw.rstrip("\n")
            with self._cond:
                into.append((time.monotonic(), line) if into is self._lines else line)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def log(self) -> str:
        with self._cond:
            return "\n".join(line for _, line in self._lines)

    def stdout(self) -> str:
        with self._cond:
            return "\n".join(self._out)

    def wait_for_line(self, text: str, timeout: float = 10.0, start: int = 0) -> tuple[float, str]:
        """(arrival time, line) of the first log line from ``start`` containing ``text``."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for t, line in self._lines[start:]:
                    if text in line:
                        return t, line
                remaining = deadline - time.monotonic()
                alive = any(r.is_alive() for r in self._readers)
                if remaining <= 0 or (self.proc.poll() is not None and not alive):
                    raise AssertionError(
                        f"the daemon logged no line with {text!r} within {timeout} s; log:\n"
                        + "\n".join(line for _, line in self._lines[-80:])
                    )
                self._cond.wait(min(remaining, 0.2))

    def line_count(self) -> int:
        with self._cond:
            return len(self._lines)

    def terminate(self, timeout: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        code = self.proc.wait(timeout=timeout)
        for r in self._readers:
            r.join(timeout=2.0)
        return code


def start_daemon(
    args: list[str],
    env_extra: dict[str, str] | None = None,
    prefix: list[str] | None = None,
) -> DaemonProcess:
    """Start ``usv-companion run ARGS`` (after ``prefix``, e.g. an ``nsenter`` into a network
    namespace) with its stdout and stderr read by threads; the caller stops it."""
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH", "")) if p)
    env.pop("NOTIFY_SOCKET", None)
    env.update(env_extra or {})
    proc = zygote.Popen(
        [*(prefix or []), sys.executable, "-m", "usv_companion.cli", "run", *args],
        cwd=str(REPO_ROOT),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    d = DaemonProcess(proc)
    for stream, into in ((proc.stderr, d._lines), (proc.stdout, d._out)):
        r = threading.Thread(target=d._read, args=(stream, into), daemon=True)
        r.start()
        d._readers.append(r)
    return d


@contextlib.contextmanager
def run_daemon(*args: str, env_extra: dict[str, str] | None = None) -> Iterator[DaemonProcess]:
    """``usv-companion run ARGS``; ``env_extra`` adds variables (systemd's NOTIFY_SOCKET,
    WATCHDOG_USEC, ...), which are otherwise kept out of the child."""
    d = start_daemon(list(args), env_extra=env_extra)
    proc = d.proc
    try:
        yield d
    finally:
        try:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    proc.send_signal(signal.SIGCONT)  # a test may have stopped it
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=5.0)
        finally:
            for r in d._readers:
                r.join(timeout=2.0)
            for s in (proc.stdout, proc.stderr):
                if s is not None:
                    s.close()
