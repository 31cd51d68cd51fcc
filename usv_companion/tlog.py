"""Telemetry logs (``.tlog``): every MAVLink frame of a run, both directions, as MAVProxy and
QGroundControl write them.

Format: for each frame, an 8-byte big-endian unsigned time stamp in microseconds since the Unix
epoch, then the raw frame bytes (MAVLink 1 or 2, signature included), nothing else. pymavlink's
``mavutil.mavlink_connection("x.tlog")`` reads it back (its ``mavlogfile`` takes the 8 bytes as
``>Q`` and sets ``msg._timestamp``), and so do MAVExplorer and UAV Log Viewer.

Writing never blocks the event loop: :meth:`TlogWriter.record` stamps the frame and appends it
to a bounded deque; a thread takes what has gathered every ``FLUSH_S`` and writes it in one
call (waking a thread for every frame cost about 1.5 % of a core at 50 Hz: benchmarks/
bench_daemon.py). When ``max_pending`` frames are waiting (a stalled disk), new frames are
dropped and counted. Files are named by start time and rotated by
:mod:`usv_companion.logfiles`.
"""

from __future__ import annotations

import struct
import threading
import time
from collections import deque
from collections.abc import Callable

from .clock import Clock
from .errors import UsvError

__all__ = ["TLOG_KEEP", "TLOG_PREFIX", "TlogWriter", "stamp"]

MAX_PENDING = 8192  # frames waiting for the writer (about 30 s of a busy 50 Hz link)
FLUSH_S = 0.25  # the writer thread writes what has gathered this often (s)
TLOG_KEEP = 20  # default-named .tlog files kept in their directory (newest)
TLOG_PREFIX = "usv"  # default names: usv-YYYYmmdd-HHMMSS.tlog (usv_companion.logfiles)
_STAMP = struct.Struct(">Q")
STEP_US = 1_000_000  # a wall-clock step larger than this re-measures a recorder's offset (µs)


def stamp(t_us: int, frame: bytes) -> bytes:
    """One tlog record: the big-endian µs time stamp, then the frame."""
    return _STAMP.pack(t_us & 0xFFFFFFFFFFFFFFFF) + frame


class TlogWriter:
    """A .tlog written by a thread (see the module docstring).

    Parameters
    ----------
    path : the file (created or truncated).
    max_pending : frames allowed to wait before new ones are dropped.
    """

    def __init__(self, path: str, max_pending: int = MAX_PENDING) -> None:
        self.path = path
        self.max_pending = max_pending
        try:
            self._file = open(path, "wb")  # noqa: SIM115 - closed by the writer thread
        except OSError as exc:
            raise UsvError(f"cannot write the tlog {path}: {exc.strerror}") from None
        self._pending: deque[bytes] = deque()  # append and popleft are thread-safe
        self._stop = threading.Event()
        self.frames = 0  # frames accepted
        self.written = 0  # frames written (only the writer thread changes it)
        self.dropped = 0  # frames refused because max_pending were waiting
        self.bytes = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="tlog", daemon=True)
        self._thread.start()

    def record(self, frame: bytes, t_us: int | None = None) -> None:
        """Keep one frame, stamped ``t_us`` (µs since the Unix epoch; None: now, wall clock);
        never blocks."""
        if self._closed:
            return
        if len(self._pending) >= self.max_pending:
            self.dropped += 1
            return
        if t_us is None:
            t_us = time.time_ns() // 1000
        self._pending.append(stamp(t_us, bytes(frame)))
        self.frames += 1

    def recorder(self, clock: Clock) -> Callable[[bytes, float], None]:
        """A :attr:`usv_companion.mavlink.link.Link.recorder`: frames stamped with the time
        the link gives (``clock`` time), carried onto the wall clock by the offset between the
        two, so the stamps keep the clock's intervals exactly.

        The offset is measured at the start and again whenever the wall clock has stepped by
        more than ``STEP_US`` against it (a companion computer without a real-time clock whose
        time NTP or GPS sets after the daemon started): the log then carries the true date on,
        as the GCS's log and the autopilot's do."""
        offset_us = time.time_ns() // 1000 - round(clock.now() * 1e6)
        record = self.record

        def rec(frame: bytes, t: float) -> None:
            nonlocal offset_us
            now_us = time.time_ns() // 1000 - round(clock.now() * 1e6)
            if abs(now_us - offset_us) > STEP_US:
                offset_us = now_us
            record(frame, round(t * 1e6) + offset_us)

        return rec

    def _write_pending(self) -> None:
        pending = self._pending
        batch = [pending.popleft() for _ in range(len(pending))]
        if not batch:
            return
        data = b"".join(batch)
        try:
            self._file.write(data)
        except OSError:
            self.dropped += len(batch)
            return
        self.bytes += len(data)
        self.written += len(batch)

    def _run(self) -> None:
        while not self._stop.wait(FLUSH_S):
            self._write_pending()
        self._write_pending()
        self._file.flush()
        self._file.close()

    def close(self, timeout: float = 1.0) -> None:
        """Write what is queued (at most ``timeout`` s) and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join(timeout)
