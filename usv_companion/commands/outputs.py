"""Checks on a command's outputs and optional dependencies, made before a run starts.

A run of ``demo`` lasts a minute or more; a plot aimed at a folder that does not exist, or a
missing matplotlib, must stop it at once with a message, not end it in a traceback.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import MissingDependencyError, OutputPathError


def check_output_file(path: str | None, option: str) -> None:
    """Refuse an output file whose folder is missing or not writable (``option`` names it).

    Raises
    ------
    OutputPathError
        With the option, the path and what to do.
    """
    if not path:
        return
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise OutputPathError(f"{option} {path}: is a directory; give a file name")
    if not folder.is_dir():
        raise OutputPathError(
            f"{option} {path}: the folder {str(folder)!r} does not exist; create it first "
            f"(mkdir -p {folder}) or choose another path"
        )
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option} {path}: the folder {str(folder)!r} is not writable")


def require_matplotlib(option: str = "--plot") -> None:
    """Refuse a plot when matplotlib is not installed (checked without drawing anything).

    Raises
    ------
    MissingDependencyError
        Saying how to install it, or to pass ``--no-plot``.
    """
    import importlib.util

    try:
        found = importlib.util.find_spec("matplotlib") is not None
    except (ImportError, ValueError):  # a broken installation
        found = False
    if not found:
        raise MissingDependencyError(
            f"{option} needs matplotlib, which is not installed: pip install "
            "'usv-companion[plot]' (or matplotlib), or run with --no-plot"
        )
