"""A mission from any file the mission commands take: our YAML, a QGC ``.plan`` or QGC WPL 110.

``validate``, ``show``, ``plot``, ``upload``, ``run --mission`` and ``usv-sitl --mission`` read a
file through :func:`check_any_mission`, as ``convert`` does: a ``.plan`` or WPL file becomes the
MAVLink items (:mod:`.qgc`), the items a mission document (:func:`.items.items_to_document`,
with its notes: what was skipped or taken as what), and the document is checked by the mission
loader like any YAML. A fence or rally file is refused as what it is (``not a mission: ...``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path as FsPath

from ..errors import MissionError, MissionErrors
from ..yamlsrc import read_file
from .loader import check_mission, check_mission_text
from .model import Mission


@dataclass
class AnyMission:
    """What :func:`check_any_mission` found: the mission, or the errors; and the notes."""

    mission: Mission | None
    errors: tuple[MissionError, ...]
    notes: list[str] = field(default_factory=list)
    kind: str = "yaml"  # "yaml", "plan" or "wpl"


def peek(file: str | FsPath) -> str | None:
    """The first bytes of a file, to tell its format by content (None: unreadable)."""
    try:
        with open(file, "rb") as fh:
            return fh.read(256).decode("utf-8", "replace")
    except OSError:
        return None


def check_any_mission(
    file: str | FsPath,
    smoothing: float | None = None,
    default_speed: float | None = None,
    template: Mission | None = None,
) -> AnyMission:
    """Validate a YAML, ``.plan`` or WPL mission file; never raises for bad content.

    ``smoothing``, ``default_speed`` and ``template`` are as for ``mission convert``.
    """
    from .items import DEFAULT_SPEED_M_S, document_to_yaml, items_to_document
    from .qgc import file_kind, plan_vessel, read_items

    name = str(file)
    head = peek(name)
    if head is None:  # missing, a directory, unreadable: the YAML reader says which
        result = check_mission(name)
        return AnyMission(result.mission, result.errors)
    try:
        kind = file_kind(name, head)
    except MissionError as exc:
        return AnyMission(None, (exc,))
    if kind == "yaml":
        result = check_mission(name)
        return AnyMission(result.mission, result.errors)
    try:
        items = read_items(name)
        vessel = plan_vessel(read_file(name, MissionError)) if kind == "plan" else None
        doc = items_to_document(
            items,
            name=FsPath(name).stem,
            default_speed=default_speed if default_speed is not None else DEFAULT_SPEED_M_S,
            smoothing=smoothing,
            template=template,
            vessel=vessel,
        )
    except MissionError as exc:
        if exc.file is None:
            exc = MissionError(exc.message, file=name)
        return AnyMission(None, (exc,), kind=kind)
    text = document_to_yaml(doc)
    result = check_mission_text(text, name, base_dir=FsPath(name).parent)
    # the lines of the converted YAML are not the file's: report the messages alone
    errors = tuple(MissionError(f"as a mission, {e.message}", file=name) for e in result.errors)
    return AnyMission(result.mission, errors, list(doc.notes), kind)


def load_any_mission(file: str | FsPath) -> tuple[Mission, list[str]]:
    """(mission, notes) from a YAML, ``.plan`` or WPL file; raises the first error."""
    got = check_any_mission(file)
    if got.mission is None:
        raise MissionErrors(got.errors)
    return got.mission, got.notes
