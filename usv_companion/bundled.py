"""The example missions shipped inside the package, and how a mission argument is resolved.

The repository keeps its missions in the top-level ``missions/`` directory. The package reaches
them through ``usv_companion/missions``, a symbolic link to ``../missions`` that setuptools
follows when it builds a wheel (``[tool.setuptools.package-data]`` in ``pyproject.toml``), so an
installed wheel carries the same files at ``usv_companion/missions/*.yaml``.

A mission argument of ``demo`` and ``simulate`` is a file path if such a file exists, else the
name of a bundled mission, with or without ``.yaml`` (``paper-case1-circle``). So
``usv-companion demo paper-case1-circle`` works from any directory, with or without a clone.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .errors import MissionError

SUFFIX = ".yaml"


def bundled_dir() -> Path:
    """The directory of the bundled missions (inside the installed package, or the clone)."""
    return Path(str(resources.files("usv_companion") / "missions"))


def bundled_missions() -> dict[str, Path]:
    """Bundled mission name -> file, sorted by name."""
    folder = bundled_dir()
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.glob(f"*{SUFFIX}"))}


def resolve_mission(arg: str) -> str:
    """The file a mission argument names: an existing path, else a bundled mission.

    Raises
    ------
    MissionError
        Neither a file nor a bundled mission; the message lists the bundled ones.
    """
    if Path(arg).is_file():
        return arg
    name = Path(arg).name
    name = name[: -len(SUFFIX)] if name.endswith(SUFFIX) else name
    known = bundled_missions()
    if name in known and (Path(arg).parent == Path(".") or not Path(arg).parent.exists()):
        return str(known[name])
    import difflib

    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else "."
    listing = ", ".join(known) or "(none found)"
    raise MissionError(
        f"no mission file {arg!r}{hint} Bundled missions (usable by name from any directory): "
        f"{listing}"
    )
