"""The run log: one CSV row per control tick, written by a thread so file I/O never blocks the
event loop.

The tick only hands the row's numbers to a queue; formatting and writing happen in the
writer thread. The queue is bounded: when the disk stalls and ``MAX_PENDING`` rows are waiting,
new rows are dropped and counted (``dropped``, in the exit report) instead of growing memory
or blocking the tick. The bound is kept with two counters (rows handed over, rows written; the
writer thread owns the second), so the tick's cost stays one lock-free ``SimpleQueue.put``.
"""

from __future__ import annotations

import csv
import queue
import threading

from ..columns import DAEMON_COLUMNS, LOG_COLUMNS
from ..errors import UsvError

CSV_COLUMNS: tuple[str, ...] = (*LOG_COLUMNS, *DAEMON_COLUMNS)
MAX_PENDING = 4096  # rows waiting for the writer (about 80 s at 50 Hz)


class RunLog:
    """The run log, written by a thread (see the module docstring).

    Parameters
    ----------
    path : the CSV file to write (truncated).
    extra : columns after telemetry_age (the observer's estimate).
    max_pending : rows allowed to wait for the writer before new ones are dropped.
    """

    def __init__(self, path: str, extra: tuple[str, ...] = (), max_pending: int = MAX_PENDING):
        self.path = path
        self.max_pending = max_pending
        self._n_extra = len(extra)
        try:
            self._file = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise UsvError(f"cannot write the run log {path}: {exc.strerror}") from None
        self._writer = csv.writer(self._file)
        self._writer.writerow((*CSV_COLUMNS, *extra))
        self._queue: queue.SimpleQueue[tuple[float, ...] | None] = queue.SimpleQueue()
        self.rows = 0  # rows accepted (handed to the writer)
        self.written = 0  # rows written (only the writer thread changes it)
        self.dropped = 0  # rows refused because max_pending were waiting
        self._thread = threading.Thread(target=self._run, name="csv-log", daemon=True)
        self._thread.start()

    def write(self, row: tuple[float, ...]) -> bool:
        """Queue one row; False (and counted) when the writer is too far behind."""
        if self.rows - self.written >= self.max_pending:
            self.dropped += 1
            return False
        self._queue.put(row)
        self.rows += 1
        return True

    def _run(self) -> None:
        while True:
            row = self._queue.get()
            if row is None:
                break
            # wall time needs microseconds of a 1.8e9 s epoch: fixed point, not 9 digits
            main = row[: len(row) - self._n_extra]
            *values, wall, age = main
            self._writer.writerow(
                [
                    *(f"{v:.9g}" for v in values),
                    f"{wall:.6f}",
                    f"{age:.6f}",
                    *(f"{v:.9g}" for v in row[len(main) :]),
                ]
            )
            self.written += 1
        self._file.flush()
        self._file.close()

    def close(self, timeout: float = 0.5) -> None:
        """Let the writer finish what is queued (at most ``timeout`` s) and close the file."""
        self._queue.put(None)
        self._thread.join(timeout)


CsvLog = RunLog  # the name it had in usv_companion.daemon
