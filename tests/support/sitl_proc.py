"""Start ``usv-sitl`` in a subprocess for a test, and always stop it.

Typical use (the test binds its own UDP port first, so ports never collide under xdist)::

    from tests.support.sitl_proc import mavlink_listener, run_sitl

    with mavlink_listener() as (conn, port), run_sitl(outs=[port], speedup=5) as sitl:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        ...

``run_sitl(*extra_args, outs=[port, ...], speedup=1.0, vessel=None, seed=None,
ready_timeout=15.0)``

* starts ``sys.executable -m sitl.cli --out udp:127.0.0.1:PORT ... *extra_args``;
* waits (bounded by ``ready_timeout``) for the ``usv-sitl ready`` line on stdout, and raises
  ``SitlError`` with the process output if it exits or stays silent instead;
* yields a :class:`SitlProcess`: ``.proc`` (Popen), ``.ready_line``, ``.ports`` (the SITL's own
  UDP ports, one per ``--out``), ``.lines()`` (stdout so far), ``.wait_for_line(text, timeout)``,
  ``.terminate(timeout)`` (SIGTERM, then returns the exit code);
* on exit from the ``with`` block, always stops it: SIGTERM, then SIGKILL after 5 s.

``mavlink_listener(source_system=255)`` yields a pymavlink ``udpin`` connection bound to
127.0.0.1 port 0 and the port number to pass in ``outs``. It replies to whoever sent last (the
SITL's link socket), which is how a GCS behind mavproxy ``--out`` talks to a vehicle.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from . import zygote
from .net import LOOPBACK

REPO_ROOT = Path(__file__).resolve().parents[2]
READY_PREFIX = "usv-sitl ready"


class SitlError(RuntimeError):
    """usv-sitl did not start, or did not stop, as expected."""


@dataclass
class SitlProcess:
    """A running usv-sitl and its collected stdout."""

    proc: subprocess.Popen[str]
    ready_line: str = ""
    _lines: list[str] = field(default_factory=list)
    _cond: threading.Condition = field(default_factory=threading.Condition)
    _reader: threading.Thread | None = None

    @property
    def ports(self) -> list[int]:
        """The SITL's own UDP ports, in ``--out`` order (from the ready line)."""
        for part in self.ready_line.split():
            if part.startswith("ports="):
                return [int(p) for p in part[len("ports=") :].split(",") if p]
        return []

    def lines(self) -> list[str]:
        with self._cond:
            return list(self._lines)

    def output(self) -> str:
        return "\n".join(self.lines())

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            with self._cond:
                self._lines.append(raw.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_for_line(self, text: str, timeout: float = 10.0, start: int = 0) -> str:
        """The first stdout line (from ``start``) containing ``text``; SitlError on timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for line in self._lines[start:]:
                    if text in line:
                        return line
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (self.proc.poll() is not None and not self._reader_alive()):
                    raise SitlError(
                        f"usv-sitl printed no line with {text!r} within {timeout} s; "
                        f"output:\n{chr(10).join(self._lines)}"
                    )
                self._cond.wait(min(remaining, 0.2))

    def _reader_alive(self) -> bool:
        return self._reader is not None and self._reader.is_alive()

    def terminate(self, timeout: float = 5.0) -> int:
        """SIGTERM and wait; returns the exit code (SitlError if it does not exit in time)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise SitlError(f"usv-sitl did not exit within {timeout} s of SIGTERM") from None
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        return code

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=5.0)
        if self._reader is not None:
            self._reader.join(timeout=2.0)


def sitl_command(
    *extra_args: str,
    outs: Sequence[int | str] = (),
    speedup: float | None = 1.0,
    vessel: str | None = None,
    seed: int | None = None,
) -> list[str]:
    """The argv that :func:`run_sitl` starts (ports become ``udp:127.0.0.1:PORT``)."""
    cmd = [sys.executable, "-m", "sitl.cli"]
    for out in outs:
        cmd += ["--out", out if isinstance(out, str) else f"udp:{LOOPBACK}:{out}"]
    if speedup is not None:
        cmd += ["--speedup", f"{speedup:g}"]
    if vessel is not None:
        cmd += ["--vessel", vessel]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    return cmd + [str(a) for a in extra_args]


@contextlib.contextmanager
def run_sitl(
    *extra_args: str,
    outs: Sequence[int | str] = (),
    speedup: float | None = 1.0,
    vessel: str | None = None,
    seed: int | None = None,
    ready_timeout: float = 15.0,
    env: dict[str, str] | None = None,
) -> Iterator[SitlProcess]:
    """Run usv-sitl for the duration of a ``with`` block (see the module docstring)."""
    cmd = sitl_command(*extra_args, outs=outs, speedup=speedup, vessel=vessel, seed=seed)
    child_env = dict(os.environ)
    child_env["PYTHONUNBUFFERED"] = "1"
    child_env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(REPO_ROOT), child_env.get("PYTHONPATH", "")) if p
    )
    if env:
        child_env.update(env)
    proc = zygote.Popen(
        cmd,
        cwd=str(REPO_ROOT),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=child_env,
    )
    sitl = SitlProcess(proc)
    sitl._reader = threading.Thread(target=sitl._read, name="usv-sitl-stdout", daemon=True)
    sitl._reader.start()
    try:
        sitl.ready_line = sitl.wait_for_line(READY_PREFIX, timeout=ready_timeout)
        yield sitl
    finally:
        try:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=5.0)
        finally:
            sitl.kill()
            if proc.stdout is not None:
                proc.stdout.close()


@contextlib.contextmanager
def mavlink_listener(
    source_system: int = 255, source_component: int = 190
) -> Iterator[tuple[mavutil.mavudp, int]]:
    """A pymavlink ``udpin`` connection on 127.0.0.1:0 and its port; closed on exit."""
    conn = mavutil.mavlink_connection(
        f"udpin:{LOOPBACK}:0",
        source_system=source_system,
        source_component=source_component,
        dialect="ardupilotmega",
    )
    try:
        port = int(conn.port.getsockname()[1])
        yield conn, port
    finally:
        conn.close()


# --- small pymavlink helpers for tests that talk to usv-sitl -----------------------------------


def wait_msg(
    conn: mavutil.mavudp,
    msg_type: str | Sequence[str],
    timeout: float = 5.0,
    cond: object = None,
) -> object:
    """The next message of ``msg_type`` (optionally satisfying ``cond(msg)``); AssertionError
    naming the type if none arrives within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise AssertionError(f"no {msg_type} within {timeout} s")
        msg = conn.recv_match(type=msg_type, blocking=True, timeout=min(remaining, 0.5))
        if msg is None:
            continue
        if cond is None or cond(msg):  # type: ignore[operator]
            return msg


def command(
    conn: mavutil.mavudp, cmd: int, *params: float, timeout: float = 5.0, target: int = 1
) -> int:
    """Send COMMAND_LONG ``cmd`` (params 1..7, missing ones 0) and return the ACK's result."""
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    conn.mav.command_long_send(target, 1, cmd, 0, *p)
    ack = wait_msg(conn, "COMMAND_ACK", timeout, lambda m: m.command == cmd)
    return int(ack.result)  # type: ignore[attr-defined]


def connect(conn: mavutil.mavudp, timeout: float = 10.0) -> object:
    """Wait for the vehicle's HEARTBEAT (which also tells pymavlink where to reply)."""
    hb = wait_msg(conn, "HEARTBEAT", timeout, lambda m: m.get_srcSystem() == 1)
    conn.target_system, conn.target_component = 1, 1
    return hb


def drain(conn: mavutil.mavudp, max_messages: int = 100_000) -> int:
    """Discard what is already buffered, so the next wait_msg sees fresh telemetry."""
    n = 0
    while n < max_messages and conn.recv_match(blocking=False) is not None:
        n += 1
    return n
