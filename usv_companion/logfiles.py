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
from pathlib import Path

__all__ = ["DEFAULT_MAX_BYTES", "default_log_dir", "per_run_path", "rotate"]

DEFAULT_MAX_BYTES = 2 * 1024**3  # all default-named files of one kind in one directory


def default_log_dir() -> Path:
    """Where logs go when no --log is given: $XDG_STATE_HOME/usv-companion (or ~/.local/state)."""
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(Path.home(), ".local", "state")
    return Path(base) / "usv-companion"


def per_run_path(directory: str | Path, prefix: str, suffix: str, now: float | None = None) -> Path:
    """A fresh per-run name in ``directory`` (created), named by the UTC start time."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    stem = f"{prefix}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime(now))}"
    path = d / f"{stem}{suffix}"
    n = 1
    while path.exists():
        path = d / f"{stem}-{n}{suffix}"
        n += 1
    return path


def rotate(
    directory: str | Path,
    prefix: str,
    suffix: str,
    keep: int,
    max_bytes: int = DEFAULT_MAX_BYTES,
) -> list[Path]:
    """Delete all but the newest ``keep`` per-run files (and beyond ``max_bytes``); the deleted."""
    pattern = re.compile(rf"^{re.escape(prefix)}-\d{{8}}-\d{{6}}(-\d+)?{re.escape(suffix)}$")
    d = Path(directory)
    try:
        files = [p for p in d.iterdir() if pattern.match(p.name) and p.is_file()]
    except OSError:
        return []
    files.sort(key=lambda p: (p.stat().st_mtime, p.name), reverse=True)
    removed: list[Path] = []
    total = 0
    for i, p in enumerate(files):
        size = p.stat().st_size
        total += size
        if i >= keep or (i > 0 and total > max_bytes):
            try:
                p.unlink()
                removed.append(p)
            except OSError:
                pass
    return removed
