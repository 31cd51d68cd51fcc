"""Vessel profiles from the command line: a built-in name or a YAML file of VesselModel fields.

    # my-boat.yaml
    base: otter          # optional: start from a built-in profile
    name: my-otter
    m11: 90.0            # kg
    d11: 80.0            # N s/m

Errors read ``FILE:LINE:COL: message`` and point at the offending field.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path as FsPath

from .errors import VesselError
from .mission.readers import Reader
from .vessel import PROFILES, VesselModel, get_profile, vessel_from_mapping
from .yamlsrc import Map, load_located_file

DEFAULT_VESSEL = "cybership2-paper"  # the profile of a mission that names none


def vessel_name_for(explicit: str | None, mission_vessel: str | None) -> tuple[str, str | None]:
    """The vessel to use (``--vessel``, else the mission's, else ``DEFAULT_VESSEL``), and a
    warning when it is the default because neither names one (None otherwise)."""
    if explicit or mission_vessel:
        return str(explicit or mission_vessel), None
    return DEFAULT_VESSEL, (
        f"the mission names no vessel: using {DEFAULT_VESSEL} (the paper's model ship); "
        "give --vessel NAME|FILE or 'vessel:' in the mission"
    )


_FIELD_IN_MESSAGE = re.compile(r"field '([A-Za-z0-9_]+)'")


def load_vessel(name_or_file: str) -> VesselModel:
    """A built-in profile by name, or a profile read from a YAML file."""
    if name_or_file in PROFILES:
        return get_profile(name_or_file)
    p = FsPath(name_or_file)
    if not p.is_file():
        try:
            return get_profile(name_or_file)  # raises the "unknown vessel" message
        except VesselError as exc:
            lowered = {name.lower(): name for name in PROFILES}
            close = difflib.get_close_matches(name_or_file.lower(), list(lowered), n=1)
            if not close:
                raise
            raise VesselError(f"{exc.message}; did you mean {lowered[close[0]]!r}?") from None
    root = load_located_file(p, error=VesselError)
    reader = Reader(str(p), VesselError, fail_fast=True)
    if not isinstance(root, Map):
        raise reader.fail(root, "a vessel file must be a mapping of fields")
    data = root.to_plain()
    try:
        return vessel_from_mapping(data, name=str(data.get("name", p.stem)))
    except VesselError as exc:
        m = _FIELD_IN_MESSAGE.search(exc.message)
        node = None
        if m:
            node = root.get(m.group(1)) if m.group(1) in root else None
            node = node or root.key_node(m.group(1))
        raise reader.fail(node or root, exc.message) from None
