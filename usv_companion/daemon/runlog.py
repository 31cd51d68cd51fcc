"""The run log: one CSV row per control tick, written by a thread so file I/O never blocks the
event loop.

The tick only hands the row's numbers to a queue; formatting and writing happen in the
writer thread. The queue is bounded: when the disk stalls and ``MAX_PENDING`` rows are waiting,
new rows are dropped and counted (``dropped``, in the exit report) instead of growing memory
or blocking the tick. The bound is kept with two counters (rows handed over, rows written; the
writer thread owns the second), so the tick's cost stays one lock-free ``SimpleQueue.put``.

Each run writes its own file, named by its UTC start time (:func:`run_log_path`), and the
oldest are deleted beyond ``log_keep`` files or ``log_max_mb`` in total
(:func:`rotate_run_logs`): a restart never overwrites the log of the run that failed.
"""

from __future__ import annotations

import contextlib
import csv
import glob
import os
import queue
import re
import threading
import time

from ..columns import DAEMON_COLUMNS, LOG_COLUMNS
from ..errors import UsvError
from ..logfiles import prune, unique_path

CSV_COLUMNS: tuple[str, ...] = (*LOG_COLUMNS, *DAEMON_COLUMNS)
MAX_PENDING = 4096  # rows waiting for the writer (about 80 s at 50 Hz)


class RunLog:
    """The run log, written by a thread (see the module docstring).

    Parameters
    ----------
    path : the CSV file to write (truncated); the daemon names one per run with
        :func:`open_run_log`.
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


# --------------------------------------------------------------------------- one file per run

RUN_STAMP = "%Y%m%dT%H%M%SZ"  # UTC start time in a run log's name (sorts by time)
LOG_KEEP = 20  # run logs kept, this run's included (files)
LOG_MAX_MB = 1000.0  # run logs kept in total, the newest included (MB, 1e6 bytes)


def run_log_path(spec: str, start_s: float) -> tuple[str, str | None]:
    """The file of this run's log, and the name that points at the newest one (or None).

    ``spec`` is the ``--log`` value (or the config's ``log:``):

    * a directory (existing, or ending in ``/``): ``DIR/run-<UTC start>.csv``;
    * a name with strftime fields (``/var/log/usv/run-%Y%m%d-%H%M%S.csv``): that name, filled
      with the UTC start time;
    * a plain name (``run.csv``): ``run-<UTC start>.csv`` beside it, and ``run.csv`` becomes a
      symbolic link to the newest run's file, so the name given still opens the last run.

    A name already taken (two starts in one second) gets ``-1``, ``-2``, ... before the suffix:
    no run ever overwrites another's log.
    """
    stamp = time.strftime(RUN_STAMP, time.gmtime(start_s))
    latest: str | None = None
    if spec.endswith(os.sep) or os.path.isdir(spec):
        base = os.path.join(spec, f"run-{stamp}.csv")
    elif "%" in spec:
        base = time.strftime(spec, time.gmtime(start_s))
    else:
        root, ext = os.path.splitext(spec)
        base = f"{root}-{stamp}{ext or '.csv'}"
        latest = spec
    return str(unique_path(base)), latest


def _family(spec: str) -> tuple[str, str]:
    """(directory, glob) matching every run log that ``spec`` names, of any start time."""
    if spec.endswith(os.sep) or os.path.isdir(spec):
        return spec, "run-*.csv"
    folder, name = os.path.split(spec)
    if "%" in name:
        pattern = re.sub(r"%.", "*", name)
    else:
        root, ext = os.path.splitext(name)
        pattern = f"{root}-*{ext or '.csv'}"
    return folder or ".", pattern


def rotate_run_logs(
    spec: str, current: str, keep: int = LOG_KEEP, max_bytes: float = LOG_MAX_MB * 1e6
) -> list[str]:
    """Delete the oldest run logs of ``spec`` beyond ``keep`` files or ``max_bytes`` in total.

    ``keep`` counts ``current`` (this run's, never deleted); the others are kept newest first
    while both limits hold. Returns the files deleted.
    """
    folder, pattern = _family(spec)
    family = glob.glob(os.path.join(glob.escape(folder), pattern))
    return [str(p) for p in prune(family, current, keep, max_bytes)]


def open_run_log(
    spec: str,
    start_s: float,
    extra: tuple[str, ...] = (),
    keep: int = LOG_KEEP,
    max_mb: float = LOG_MAX_MB,
) -> RunLog:
    """This run's :class:`RunLog`, named by :func:`run_log_path`, older ones rotated.

    A plain name that is still a regular file (a log an older version wrote there) is first
    renamed to its own start-time name, so it is kept like any other run's.
    """
    path, latest = run_log_path(spec, start_s)
    if latest is not None and os.path.isfile(latest) and not os.path.islink(latest):
        with contextlib.suppress(OSError):
            old, _ = run_log_path(spec, os.path.getmtime(latest))
            os.rename(latest, old)
    rl = RunLog(path, extra)
    if latest is not None:
        try:
            if os.path.lexists(latest):
                os.remove(latest)
            target = os.path.relpath(path, os.path.dirname(latest) or ".")
            os.symlink(target, latest)
        except OSError as exc:
            rl.close()
            raise UsvError(f"cannot point {latest} at the run log {path}: {exc.strerror}") from None
    rotate_run_logs(spec, path, keep, max_mb * 1e6)
    return rl
