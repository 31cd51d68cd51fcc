"""QGroundControl mission files, both ways: ``.plan`` JSON and ``QGC WPL 110`` text.

Both carry the MAVLink items of :mod:`usv_companion.mission.items`:

* **QGC WPL 110** (QGC and Mission Planner ``.waypoints``/``.txt``): a header line
  ``QGC WPL 110``, then one item per line, tab separated::

      INDEX  CURRENT  FRAME  COMMAND  P1  P2  P3  P4  LAT  LON  ALT  AUTOCONTINUE

  line 0 is home (seq 0), as ArduPilot numbers items.
* **.plan** (QGC's JSON): ``mission.plannedHomePosition`` is home ([lat, lon, alt]) and
  ``mission.items`` the rest, each ``{"type": "SimpleItem", "command", "frame", "params": [7],
  "doJumpId", "autoContinue", ...}`` (NaN parameters are ``null``). A survey or other
  ``ComplexItem`` is read through the items QGC generated for it
  (``TransectStyleComplexItem.Items``) when present. We write ``doJumpId`` equal to the
  item's sequence number, so a DO_JUMP's param1 means the same in both numberings.

Reading never raises anything but :class:`~usv_companion.errors.MissionError`, with the line
(and column for WPL) of the offending entry.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

from ..errors import MissionError
from ..yamlsrc import read_file
from .items import FRAME_GLOBAL, MissionItem

WPL_HEADER = "QGC WPL 110"
QGC_FIRMWARE_ARDUPILOT = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
QGC_VEHICLE_SURFACE_BOAT = 11  # MAV_TYPE_SURFACE_BOAT
MAX_WPL_ITEMS = 65535
PLAN_EXTRA_KEY = "usvCompanion"  # our key in a .plan: {"vessel": NAME}; QGC ignores it
FENCE_COMMANDS = range(5000, 5005)  # MAV_CMD_NAV_FENCE_RETURN_POINT .. _CIRCLE_EXCLUSION
RALLY_COMMANDS = (5100,)  # MAV_CMD_NAV_RALLY_POINT


def _f(v: float) -> str:
    """A parameter as WPL text: integers without a fraction, others to 1e-8."""
    if math.isnan(v):
        return "nan"
    if float(v).is_integer():
        return str(int(v))
    return f"{v:.8f}".rstrip("0")


# --------------------------------------------------------------------------- WPL


def write_wpl(items: Sequence[MissionItem]) -> str:
    """Items (seq 0 = home) as QGC WPL 110 text."""
    lines = [WPL_HEADER]
    for i, it in enumerate(items):
        lat = f"{it.x / 1e7:.7f}" if it.frame != 2 else _f(float(it.x))
        lon = f"{it.y / 1e7:.7f}" if it.frame != 2 else _f(float(it.y))
        fields = [
            str(i),
            "1" if i == 0 else str(it.current),
            str(it.frame),
            str(it.command),
            _f(it.param1),
            _f(it.param2),
            _f(it.param3),
            _f(it.param4),
            lat,
            lon,
            _f(it.z),
            str(it.autocontinue),
        ]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def read_wpl(text: str, file: str | None = None) -> list[MissionItem]:
    """QGC WPL 110 text -> items. Line 0 must be home."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        got = lines[0].strip()[:40] if lines else ""
        raise MissionError(
            f"not a QGC WPL 110 file: the first line must be {WPL_HEADER!r}, got {got!r}",
            file=file,
            line=1,
            col=1,
        )
    items: list[MissionItem] = []
    for lineno, raw in enumerate(lines[1:], start=2):
        if not raw.strip():
            continue
        fields, cols = _split(raw)
        if len(fields) != 12:
            raise MissionError(
                f"a WPL item has 12 fields (index, current, frame, command, p1-p4, lat, lon, "
                f"alt, autocontinue), got {len(fields)}",
                file=file,
                line=lineno,
                col=1,
            )
        vals: list[float] = []
        for k, (text_v, col) in enumerate(zip(fields, cols, strict=True)):
            try:
                v = float(text_v)
            except ValueError:
                raise MissionError(
                    f"field {k + 1} must be a number, got {text_v[:20]!r}",
                    file=file,
                    line=lineno,
                    col=col,
                ) from None
            if k in (0, 1, 2, 3, 11) and not (v.is_integer() and 0 <= v <= 65535):
                raise MissionError(
                    f"field {k + 1} must be a whole number, got {text_v[:20]!r}",
                    file=file,
                    line=lineno,
                    col=col,
                )
            if k in (8, 9, 10) and not math.isfinite(v):
                raise MissionError(
                    f"field {k + 1} must be finite, got {text_v!r}", file=file, line=lineno, col=col
                )
            vals.append(v)
        index = int(vals[0])
        if index != len(items):
            raise MissionError(
                f"item index {index} is out of order (expected {len(items)})",
                file=file,
                line=lineno,
                col=cols[0],
            )
        frame = int(vals[2])
        lat, lon = vals[8], vals[9]
        if frame != 2:
            if not -90.0 <= lat <= 90.0:
                raise MissionError(
                    f"latitude {lat:g} is out of range [-90, 90]",
                    file=file,
                    line=lineno,
                    col=cols[8],
                )
            if not -180.0 <= lon <= 180.0:
                raise MissionError(
                    f"longitude {lon:g} is out of range [-180, 180]",
                    file=file,
                    line=lineno,
                    col=cols[9],
                )
            x, y = round(lat * 1e7), round(lon * 1e7)
        else:
            x, y = round(lat), round(lon)
        items.append(
            MissionItem(
                seq=index,
                command=int(vals[3]),
                frame=frame,
                param1=vals[4],
                param2=vals[5],
                param3=vals[6],
                param4=vals[7],
                x=x,
                y=y,
                z=vals[10],
                current=0,
                autocontinue=int(vals[11]),
            )
        )
        if len(items) > MAX_WPL_ITEMS:
            raise MissionError(f"more than {MAX_WPL_ITEMS} items", file=file, line=lineno)
    if not items:
        raise MissionError("the WPL file has no items (not even home)", file=file, line=1)
    return items


def _split(raw: str) -> tuple[list[str], list[int]]:
    """Whitespace-separated fields with their 1-based columns."""
    fields: list[str] = []
    cols: list[int] = []
    i, n = 0, len(raw)
    while i < n:
        while i < n and raw[i] in " \t\r":
            i += 1
        if i >= n:
            break
        j = i
        while j < n and raw[j] not in " \t\r":
            j += 1
        fields.append(raw[i:j])
        cols.append(i + 1)
        i = j
    return fields, cols


# --------------------------------------------------------------------------- .plan


def write_plan(
    items: Sequence[MissionItem], cruise_speed: float | None = None, vessel: str | None = None
) -> str:
    """Items (seq 0 = home) as a QGC .plan JSON document.

    ``vessel``: the mission's vessel profile, kept under ``PLAN_EXTRA_KEY`` so that a
    YAML -> .plan -> YAML round trip keeps it (QGroundControl ignores keys it does not know).
    """
    home = items[0]
    out_items = []
    for it in items[1:]:
        positional = it.frame != 2
        params: list[float | None] = [
            it.param1,
            it.param2,
            it.param3,
            it.param4,
            it.x / 1e7 if positional else float(it.x),
            it.y / 1e7 if positional else float(it.y),
            it.z,
        ]
        out_items.append(
            {
                "AMSLAltAboveTerrain": None,
                "Altitude": it.z,
                "AltitudeMode": 1,
                "autoContinue": bool(it.autocontinue),
                "command": it.command,
                "doJumpId": it.seq,
                "frame": it.frame,
                "params": [None if (p is not None and math.isnan(p)) else p for p in params],
                "type": "SimpleItem",
            }
        )
    speeds = [it.param2 for it in items if it.command == 178 and it.param2 > 0]
    cruise = cruise_speed if cruise_speed is not None else (speeds[0] if speeds else 1.5)
    plan = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": cruise,
            "firmwareType": QGC_FIRMWARE_ARDUPILOT,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": cruise,
            "items": out_items,
            "plannedHomePosition": [home.x / 1e7, home.y / 1e7, home.z],
            "vehicleType": QGC_VEHICLE_SURFACE_BOAT,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    if vessel is not None:
        plan[PLAN_EXTRA_KEY] = {"vessel": vessel}
    return json.dumps(plan, indent=4) + "\n"


def plan_vessel(text: str) -> str | None:
    """The vessel a .plan written by :func:`write_plan` names (None: none, or not a plan)."""
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        return None
    extra = doc.get(PLAN_EXTRA_KEY) if isinstance(doc, dict) else None
    vessel = extra.get("vessel") if isinstance(extra, dict) else None
    return vessel if isinstance(vessel, str) and vessel.strip() else None


def read_plan(text: str, file: str | None = None) -> list[MissionItem]:
    """A QGC .plan -> items, with home (plannedHomePosition) as seq 0."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(
            f"invalid JSON: {exc.msg}", file=file, line=exc.lineno, col=exc.colno
        ) from None
    except RecursionError:
        raise MissionError("invalid JSON: nested too deeply", file=file) from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionError('not a QGC plan: expected a JSON object with "fileType": "Plan"', file)
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionError('a QGC plan needs a "mission" object', file=file)
    home = mission.get("plannedHomePosition")
    if not (
        isinstance(home, list)
        and len(home) >= 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in home[:3])
    ):
        raise MissionError(
            "mission.plannedHomePosition must be [lat, lon, alt] (QGC needs a home)", file=file
        )
    lat, lon = float(home[0]), float(home[1])
    _check_latlon(lat, lon, "mission.plannedHomePosition", file)
    alt = float(home[2]) if len(home) > 2 else 0.0
    items = [MissionItem(0, 16, FRAME_GLOBAL, x=round(lat * 1e7), y=round(lon * 1e7), z=alt)]
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise MissionError("mission.items must be a list", file=file)
    jump_ids: dict[int, int] = {}
    for k, raw in enumerate(raw_items):
        for simple in _simple_items(raw, f"mission.items[{k}]", file):
            seq = len(items)
            jid = simple.get("doJumpId")
            if isinstance(jid, int):
                jump_ids[jid] = seq
            items.append(_item_from_json(simple, seq, f"mission.items[{k}]", file))
    # DO_JUMP param1 is a doJumpId in a plan; make it a sequence number
    out = []
    for it in items:
        if it.command == 177 and int(it.param1) in jump_ids:
            it = MissionItem(
                it.seq,
                it.command,
                it.frame,
                float(jump_ids[int(it.param1)]),
                it.param2,
                it.param3,
                it.param4,
                it.x,
                it.y,
                it.z,
                it.current,
                it.autocontinue,
            )
        out.append(it)
    return out


def _simple_items(raw: Any, where: str, file: str | None) -> list[dict[str, Any]]:
    if not isinstance(raw, dict):
        raise MissionError(f"{where} must be an object", file=file)
    kind = raw.get("type")
    if kind == "SimpleItem":
        return [raw]
    if kind == "ComplexItem":
        transect = raw.get("TransectStyleComplexItem")
        inner = transect.get("Items") if isinstance(transect, dict) else None
        if isinstance(inner, list) and all(isinstance(i, dict) for i in inner):
            return [i for i in inner if i.get("type") == "SimpleItem"]
        name = raw.get("complexItemType", "?")
        raise MissionError(
            f"{where}: QGC complex item {name!r} carries no generated items; open the plan in "
            "QGC and save it again, or convert the pattern to waypoints",
            file=file,
        )
    raise MissionError(f"{where}: unknown item type {kind!r}", file=file)


def _item_from_json(raw: dict[str, Any], seq: int, where: str, file: str | None) -> MissionItem:
    cmd, frame = raw.get("command"), raw.get("frame", 3)
    params = raw.get("params")
    if not (isinstance(cmd, int) and not isinstance(cmd, bool) and 0 <= cmd <= 65535):
        raise MissionError(f"{where}: command must be a MAV_CMD number, got {cmd!r}", file=file)
    if not (isinstance(frame, int) and not isinstance(frame, bool) and 0 <= frame <= 255):
        raise MissionError(f"{where}: frame must be a MAV_FRAME number, got {frame!r}", file=file)
    if not (isinstance(params, list) and len(params) == 7):
        raise MissionError(f"{where}: params must be a list of 7 values", file=file)
    vals: list[float] = []
    for i, p in enumerate(params):
        if p is None:
            vals.append(math.nan)
        elif isinstance(p, int | float) and not isinstance(p, bool):
            vals.append(float(p))
        else:
            raise MissionError(f"{where}: params[{i}] must be a number or null", file=file)
    if frame != 2:
        if math.isnan(vals[4]) or math.isnan(vals[5]):
            vals[4], vals[5] = 0.0, 0.0
        _check_latlon(vals[4], vals[5], where, file)
        x, y = round(vals[4] * 1e7), round(vals[5] * 1e7)
    else:
        x, y = (
            round(0.0 if math.isnan(vals[4]) else vals[4]),
            round(0.0 if math.isnan(vals[5]) else vals[5]),
        )
    z = 0.0 if math.isnan(vals[6]) else vals[6]
    return MissionItem(
        seq,
        cmd,
        frame,
        vals[0],
        vals[1],
        vals[2],
        vals[3],
        x,
        y,
        z,
        0,
        1 if raw.get("autoContinue", True) else 0,
    )


def _check_latlon(lat: float, lon: float, where: str, file: str | None) -> None:
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise MissionError(f"{where}: latitude {lat:g} is out of range [-90, 90]", file=file)
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise MissionError(f"{where}: longitude {lon:g} is out of range [-180, 180]", file=file)


# --------------------------------------------------------------------------- by file name


def file_kind(path: str | FsPath, text: str | None = None) -> str:
    """'yaml', 'plan' or 'wpl', from the extension or (when unclear) the content."""
    suffix = FsPath(path).suffix.lower()
    if suffix in (".yaml", ".yml"):
        return "yaml"
    if suffix == ".plan":
        return "plan"
    if suffix in (".waypoints", ".wpl", ".mission"):
        return "wpl"
    if text is not None:
        other = not_a_mission(text)
        if other is not None:
            raise MissionError(f"not a mission: {other}", file=str(path))
        head = text.lstrip()[:20]
        if head.startswith(WPL_HEADER):
            return "wpl"
        if head.startswith("{"):
            return "plan"
        return "yaml"
    if suffix == ".txt":
        return "wpl"
    raise MissionError(
        f"cannot tell the format of {str(path)!r}: use .yaml, .plan or .waypoints", file=str(path)
    )


def read_items(path: str | FsPath) -> list[MissionItem]:
    """Items from a .plan or WPL file."""
    name = str(path)
    text = read_file(path, MissionError, max_bytes=20_000_000)
    kind = file_kind(path, text)
    if kind == "wpl":
        items = read_wpl(text, name)
    elif kind == "plan":
        items = read_plan(text, name)
    else:
        raise MissionError("expected a .plan or QGC WPL file", file=name)
    other = _fence_or_rally_items(items)
    if other is not None:
        raise MissionError(f"not a mission: {other}", file=name)
    return items


def not_a_mission(text: str) -> str | None:
    """What a fence or rally file is, from its first line (None: it may be a mission).

    MAVProxy's ``fence save`` writes ``LAT LON`` lines (the first is the return point), its
    ``rally save`` writes ``RALLY LAT LON ...`` lines (ArduPilot's autotest keeps both, e.g.
    Tools/autotest/ArduRover_Tests/AC_Avoidance/rover-fence-ac-avoid.txt and
    Tools/autotest/ArduRover_Tests/Rally/rover-test-rally.txt).
    """
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), "")
    words = first.split()
    if words and words[0].upper() == "RALLY":
        return "a rally list (RALLY lines); upload rally points with your ground station"
    if len(words) == 2:
        try:
            lat, lon = float(words[0]), float(words[1])
        except ValueError:
            return None
        if -90 <= lat <= 90 and -180 <= lon <= 180:
            return "a fence list (LAT LON lines); upload the fence with your ground station"
    return None


def _fence_or_rally_items(items: Sequence[MissionItem]) -> str | None:
    """A WPL or plan of fence or rally items only (a fence/rally list in mission form)."""
    commands = {it.command for it in items}
    if commands and all(c in FENCE_COMMANDS for c in commands):
        return "a fence list (MAV_CMD_NAV_FENCE_* items); upload it as the fence"
    if commands and all(c in RALLY_COMMANDS for c in commands):
        return "a rally list (MAV_CMD_NAV_RALLY_POINT items); upload it as rally points"
    return None
