"""Per-run log file names and their rotation, shared by the run's logs (the .tlog; the CSV run
log may use it too).

A default-named file is ``PREFIX-YYYYmmdd-HHMMSS[-N]SUFFIX`` (UTC start time, ``-N`` when that
name is taken), so a restart never overwrites the last run. :func:`rotate` keeps the newest
``keep`` such files of a directory and deletes older ones, and stops at ``max_bytes`` in all.
Only names of that pattern are touched, never a file the user named.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Iterable
from pathlib import Path

__all__ = [
    "DEFAULT_MAX_BYTES",
    "default_log_dir",
    "per_run_path",
    "prune",
    "rotate",
    "unique_path",
]

DEFAULT_MAX_BYTES = 2 * 1024**3  # all default-named files of one kind in one directory


def default_log_dir() -> Path:
    """Where logs go when no --log is given: $XDG_STATE_HOME/usv-companion (or ~/.local/state)."""
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(Path.home(), ".local", "state")
    return Path(base) / "usv-companion"


def unique_path(base: str | Path) -> Path:
    """``base``, or with ``-1``, ``-2``, ... before its suffix when that name is taken."""
    path = Path(base)
    root, suffix = path.with_suffix(""), path.suffix
    n = 0
    while os.path.lexists(path):
        n += 1
        path = Path(f"{root}-{n}{suffix}")
    return path


def prune(
    files: Iterable[str | Path], current: str | Path, keep: int, max_bytes: float
) -> list[Path]:
    """Delete the oldest of ``files`` beyond ``keep`` in all or ``max_bytes`` in total.

    ``current`` (this run's file) counts towards ``keep`` and is never deleted; the others are
    kept newest first while both limits hold. Returns the files deleted.
    """
    here = os.path.abspath(current)
    found = []
    for f in files:
        p = Path(f)
        if os.path.abspath(p) == here or p.is_symlink() or not p.is_file():
            continue
        try:
            st = p.stat()
        except OSError:
            continue
        found.append((st.st_mtime, p.name, p, st.st_size))
    found.sort(reverse=True)
    kept, total, deleted = 0, 0, []
    for _, _, p, size in found:
        if kept + 1 < keep and total + size <= max_bytes:
            kept += 1
            total += size
            continue
        try:
            p.unlink()
            deleted.append(p)
        except OSError:
            pass
    return deleted


def per_run_path(directory: str | Path, prefix: str, suffix: str, now: float | None = None) -> Path:
    """A fresh per-run name in ``directory`` (created), named by the UTC start time."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    return unique_path(d / f"{prefix}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime(now))}{suffix}")


def rotate(
    directory: str | Path,
    prefix: str,
    suffix: str,
    keep: int,
    max_bytes: int = DEFAULT_MAX_BYTES,
) -> list[Path]:
    """Delete all but the newest ``keep`` per-run files (and beyond ``max_bytes``); the deleted.

    Only names of the per-run pattern are touched; the newest of them is kept whatever its
    size (:func:`prune` with it as the current file).
    """
    pattern = re.compile(rf"^{re.escape(prefix)}-\d{{8}}-\d{{6}}(-\d+)?{re.escape(suffix)}$")
    d = Path(directory)
    try:
        files = [p for p in d.iterdir() if pattern.match(p.name) and p.is_file()]
    except OSError:
        return []
    if not files:
        return []
    newest = max(files, key=lambda p: (p.stat().st_mtime, p.name))
    return prune(files, newest, keep, max_bytes)
