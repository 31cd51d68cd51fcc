"""Missions as MAVLink mission items, and back: the pivot of upload, download, .plan and WPL.

Mission -> items (:func:`mission_to_items`), as ArduPilot Rover runs them:

* seq 0 is home (``libraries/AP_Mission/AP_Mission.cpp``: command 0 is always home; the vehicle
  replaces what an upload sends there with its own home). We send the mission origin (or a
  given home) as MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL.
* MAV_CMD_DO_CHANGE_SPEED (param2 = speed m/s, param3 = -1 throttle unchanged) before the first
  leg and wherever the speed changes (``Rover/mode_auto.cpp`` ``do_change_speed``).
* MAV_CMD_NAV_WAYPOINT for the start and for the end of every straight piece.
* MAV_CMD_NAV_LOITER_TURNS for a circle leg of whole turns (param1 turns, param3 radius,
  positive clockwise; ``Rover/mode_auto.cpp`` ``do_circle``). ArduPilot stores the turns as an
  8-bit integer and the radius as an integer number of metres up to 255 m, in 10 m steps above
  (``AP_Mission::mavlink_int_to_mission_cmd``, MAV_CMD_NAV_LOITER_TURNS); a circle it cannot
  store exactly is sampled into waypoints instead.
* Arcs, corners, curves, survey turns: waypoints sampled so that the polyline stays within
  ``tolerance_m`` (default 0.5 m) cross-track of the path.
* ``end: loop`` -> MAV_CMD_DO_JUMP to the first waypoint, repeat -1 (forever); ``end: hold`` ->
  MAV_CMD_NAV_LOITER_UNLIM at the end point; ``end: stop`` -> nothing (Rover stops at the end
  of a mission, MIS_DONE_BEHAVE 0).

Items -> mission document (:func:`items_to_document`): a global-frame ``usv_mission: 1``
document: runs of waypoints become ``waypoints`` legs, LOITER_TURNS ``circle`` legs, speed
changes per-leg speeds, DO_JUMP to the start ``end: loop`` and a final LOITER_UNLIM
``end: hold``. Commands without a path meaning are listed in ``notes`` and skipped.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ..errors import MissionError
from . import geometry
from .geodesy import LocalFrame, great_circle_m
from .legs import GAP_TOL_M
from .model import Mission

NAV_WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT  # 16
NAV_LOITER_UNLIM = mavlink2.MAV_CMD_NAV_LOITER_UNLIM  # 17
NAV_LOITER_TURNS = mavlink2.MAV_CMD_NAV_LOITER_TURNS  # 18
NAV_RETURN_TO_LAUNCH = mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH  # 20
DO_JUMP = mavlink2.MAV_CMD_DO_JUMP  # 177
DO_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED  # 178
FRAME_GLOBAL = mavlink2.MAV_FRAME_GLOBAL  # 0: home, as ArduPilot sends it
FRAME_MISSION = mavlink2.MAV_FRAME_MISSION  # 2: commands without a position
FRAME_GLOBAL_REL = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT  # 3: what QGC uses for waypoints
SPEED_TYPE_GROUND = 1  # DO_CHANGE_SPEED param1
MAX_ITEMS = 65535  # MISSION_COUNT.count is a uint16
DEFAULT_TOLERANCE_M = 0.5
DEFAULT_SPEED_M_S = 1.5  # for a vehicle mission without DO_CHANGE_SPEED
MAX_HOME_DISTANCE_M = 50_000.0  # farther than this, home cannot be the local origin
MAX_SPEED_M_S = 20.0  # the loader's limits, checked here to name the offending item
MAX_RADIUS_M = 10_000.0
MAX_TURNS = 100.0
GLOBAL_FRAMES = {
    mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_INT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT: x, y in 1e-7 degrees for global frames, z in metres."""

    seq: int
    command: int
    frame: int = FRAME_GLOBAL_REL
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7

    @property
    def has_position(self) -> bool:
        return self.frame in GLOBAL_FRAMES and self.command in (
            NAV_WAYPOINT,
            NAV_LOITER_TURNS,
            NAV_LOITER_UNLIM,
            mavlink2.MAV_CMD_NAV_LOITER_TIME,
        )

    def with_seq(self, seq: int) -> MissionItem:
        return MissionItem(
            seq,
            self.command,
            self.frame,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x,
            self.y,
            self.z,
            self.current,
            self.autocontinue,
        )


def command_name(command: int) -> str:
    entry = mavlink2.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD {command}"


def _e7(deg: float) -> int:
    return round(deg * 1e7)


@dataclass
class ItemPlan:
    """The items of a mission and how they were made."""

    items: list[MissionItem]
    tolerance_m: float
    sampled_legs: int = 0  # legs (or circles) turned into waypoints
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        counts: dict[str, int] = {}
        for it in self.items[1:]:
            counts[command_name(it.command)] = counts.get(command_name(it.command), 0) + 1
        parts = ", ".join(f"{n} {k.removeprefix('MAV_CMD_')}" for k, n in counts.items())
        return f"{len(self.items)} items (home, {parts})"


def mission_to_items(
    mission: Mission,
    tolerance_m: float = DEFAULT_TOLERANCE_M,
    home: tuple[float, float] | None = None,
) -> ItemPlan:
    """The mission as MISSION_ITEM_INTs (see the module docstring). Raises MissionError."""
    if mission.origin is None:
        raise MissionError(
            "the mission has no origin, so it has no latitude/longitude: add "
            "'origin: {lat: ..., lon: ...}' to upload or export it",
            file=mission.source,
        )
    if not (0.01 <= tolerance_m <= 100.0):
        raise MissionError(f"tolerance must be between 0.01 and 100 m, got {tolerance_m:g}")
    frame = LocalFrame(*mission.origin)
    items: list[MissionItem] = []
    plan = ItemPlan(items, tolerance_m)

    def add(command: int, frame_id: int = FRAME_GLOBAL_REL, **kw: Any) -> MissionItem:
        it = MissionItem(len(items), command, frame_id, **kw)
        items.append(it)
        return it

    def waypoint(x: float, y: float) -> None:
        lat, lon = frame.to_global(x, y)
        add(NAV_WAYPOINT, x=_e7(lat), y=_e7(lon))

    def speed(u: float) -> None:
        add(DO_CHANGE_SPEED, FRAME_MISSION, param1=SPEED_TYPE_GROUND, param2=u, param3=-1.0)

    home_lat, home_lon = home if home is not None else mission.origin
    add(NAV_WAYPOINT, FRAME_GLOBAL, x=_e7(home_lat), y=_e7(home_lon))
    current_speed = mission.legs[0].speed
    speed(current_speed)
    g0 = mission.path.eval(0.0)
    waypoint(float(g0.x), float(g0.y))
    for leg in mission.legs:
        if leg.speed != current_speed:
            current_speed = leg.speed
            speed(current_speed)
        path = leg.path if leg.path is not None else mission.path
        for seg in geometry.flatten(path):
            if leg.kind == "circle" and _ardupilot_circle(seg):
                turns = round(abs(seg.sweep) / (2 * math.pi))  # type: ignore[attr-defined]
                radius = seg.radius  # type: ignore[attr-defined]
                lat, lon = frame.to_global(*seg.center)  # type: ignore[attr-defined]
                add(
                    NAV_LOITER_TURNS,
                    param1=float(turns),
                    param3=radius if seg.sweep > 0 else -radius,  # type: ignore[attr-defined]
                    x=_e7(lat),
                    y=_e7(lon),
                )
                continue
            if isinstance(seg, geometry.Line):
                waypoint(*seg.p1)
                continue
            if leg.kind == "circle":
                plan.notes.append(
                    "a circle ArduPilot cannot store exactly (fractional turns, or a radius "
                    "that is not whole metres) was sampled into waypoints"
                )
            try:
                pts = geometry.sample_curve(seg, tolerance_m, MAX_ITEMS)
            except ValueError:
                raise MissionError(
                    f"sampling the {leg.kind} leg within {tolerance_m:g} m needs too many "
                    "waypoints; raise the tolerance",
                    file=mission.source,
                    line=leg.line,
                ) from None
            for x, y in pts[1:]:
                waypoint(float(x), float(y))
            plan.sampled_legs += 1
        if len(items) > MAX_ITEMS:
            raise MissionError(
                f"the mission needs more than {MAX_ITEMS} items; raise the tolerance",
                file=mission.source,
            )
    if mission.end == "loop":
        add(DO_JUMP, FRAME_MISSION, param1=1.0, param2=-1.0)  # back to the speed, then start
    elif mission.end == "hold":
        g1 = mission.path.eval(mission.path.length)
        lat, lon = frame.to_global(float(g1.x), float(g1.y))
        add(NAV_LOITER_UNLIM, x=_e7(lat), y=_e7(lon))
    return plan


def _ardupilot_circle(seg: Any) -> bool:
    """A whole-turn Arc that AP_Mission stores exactly (turns <= 255, radius in whole metres
    up to 255 m or in 10 m steps up to 2550 m)."""
    if not geometry.is_full_circle(seg):
        return False
    turns = round(abs(seg.sweep) / (2 * math.pi))
    r = seg.radius
    if not 1 <= turns <= 255:
        return False
    if r <= 255:
        return abs(r - round(r)) < 1e-9
    return r <= 2550 and abs(r / 10 - round(r / 10)) < 1e-9


# --------------------------------------------------------------------------- back


@dataclass
class Document:
    """A mission document (plain data, ready for YAML) and what was skipped making it."""

    data: dict[str, Any]
    notes: list[str] = field(default_factory=list)


def items_to_document(
    items: Sequence[MissionItem],
    name: str = "vehicle-mission",
    default_speed: float = DEFAULT_SPEED_M_S,
    smoothing: float | None = None,
    template: Mission | None = None,
    vessel: str | None = None,
) -> Document:
    """Items (seq 0 = home) as a global-frame mission document.

    ``smoothing`` rounds the corners of every waypoint leg (see docs/missions.md); ``template``
    lends its vessel, guidance and control gains (they are not part of a vehicle mission).
    """
    notes: list[str] = []
    if not items:
        raise MissionError("the vehicle has no mission (not even a home position)")
    home = items[0]
    if not home.has_position or (home.x == 0 and home.y == 0):
        raise MissionError("item 0 (home) has no position")
    origin = {"lat": home.lat_deg, "lon": home.lon_deg}
    origin_is_home = True
    first = next((it for it in items[1:] if it.has_position), None)
    if first is not None:
        # great-circle: the tangent plane folds back far away (usv_companion.mission.geodesy)
        d_home = great_circle_m(home.lat_deg, home.lon_deg, first.lat_deg, first.lon_deg)
        if d_home > MAX_HOME_DISTANCE_M:
            notes.append(
                f"home is {d_home / 1000:,.0f} km from the first waypoint (great circle); the "
                "mission's origin is that waypoint instead"
            )
            origin = {"lat": first.lat_deg, "lon": first.lon_deg}
            origin_is_home = False
    frame = LocalFrame(origin["lat"], origin["lon"])
    legs: list[dict[str, Any]] = []
    speed: float | None = None
    first_speed: float | None = None
    run: list[list[float]] = []  # points of the waypoint leg being collected
    run_speed: float | None = None
    last: list[float] | None = None  # the last position reached
    first_point: list[float] | None = None
    end = "stop"
    nav_seen = 0
    first_nav_seq: int | None = None

    def flush() -> None:
        nonlocal run
        # A route that doubles back (A -> B -> A) is legal on the vehicle; our waypoint legs
        # cannot turn 180 degrees at a corner, so split the run there into separate legs.
        nonlocal first_point
        for piece in _split_reversals(run, frame):
            if len(piece) >= 2 and not legs:
                first_point = piece[0]  # where the path starts
            if len(piece) == 2:
                legs.append(_leg("line", {"from": piece[0], "to": piece[1]}, run_speed, None))
            elif len(piece) > 2:
                legs.append(_leg("waypoints", {"points": piece}, run_speed, smoothing))
        run = []

    body = list(items[1:])
    for k, it in enumerate(body):
        cmd = it.command
        if cmd == DO_CHANGE_SPEED:
            if math.isfinite(it.param2) and it.param2 > MAX_SPEED_M_S:
                raise MissionError(
                    f"item {it.seq}: DO_CHANGE_SPEED to {it.param2:g} m/s is out of range "
                    f"(at most {MAX_SPEED_M_S:g} m/s)"
                )
            if it.param2 > 0 and math.isfinite(it.param2):
                if first_speed is None and nav_seen <= 1:
                    first_speed = it.param2
                if it.param2 != speed:
                    flush()
                    if last is not None:
                        run = [last]
                speed = it.param2
                run_speed = speed
            continue
        if cmd == DO_JUMP:
            if not math.isfinite(it.param1):
                raise MissionError(
                    f"item {it.seq}: DO_JUMP has no target item (param1 is {it.param1:g})"
                )
            target = int(it.param1)
            later_nav = any(b.command in (NAV_WAYPOINT, NAV_LOITER_TURNS) for b in body[k + 1 :])
            to_start = first_nav_seq is not None and 1 <= target <= first_nav_seq
            if to_start and not later_nav:
                end = "loop"
            else:
                notes.append(
                    f"item {it.seq}: DO_JUMP to item {target} is not a loop to the start; skipped"
                )
            continue
        final = not any(b.has_position for b in body[k + 1 :])
        if cmd == NAV_LOITER_UNLIM and final and last is not None and _same_place(it, last):
            end = "hold"
            continue
        if not it.has_position:
            notes.append(f"item {it.seq}: {command_name(cmd)} has no path meaning; skipped")
            continue
        p = [it.lat_deg, it.lon_deg]
        if first_nav_seq is None:
            first_nav_seq = it.seq
        nav_seen += 1
        if cmd == NAV_LOITER_TURNS:
            flush()
            radius = abs(it.param3)
            turns = it.param1
            if not (radius > 0 and turns > 0):
                notes.append(f"item {it.seq}: LOITER_TURNS without radius or turns; skipped")
                continue
            if not (0.1 <= radius <= MAX_RADIUS_M and turns <= MAX_TURNS):
                raise MissionError(
                    f"item {it.seq}: LOITER_TURNS of radius {radius:g} m and {turns:g} turns is "
                    f"out of range (radius 0.1 m to {MAX_RADIUS_M / 1000:g} km, at most "
                    f"{MAX_TURNS:g} turns)"
                )
            spec: dict[str, Any] = {
                "center": p,
                "radius": _num(radius),
                "turns": _num(turns),
                "direction": "cw" if it.param3 > 0 else "ccw",
            }
            join = False
            cx, cy = frame.to_local(p[0], p[1])
            start: list[float] | None = None
            if last is not None:
                lx, ly = frame.to_local(last[0], last[1])
                d = math.hypot(lx - cx, ly - cy)
                if d > 1e-3:
                    angle = round(math.degrees(math.atan2(ly - cy, lx - cx)), 6)
                    spec["start_angle_deg"] = angle + 0.0  # never -0.0
                join = abs(d - radius) > 0.05
                start = last if not join else None
            else:
                spec["start_angle_deg"] = 0.0
            leg = _leg("circle", spec, speed, None)
            a = math.radians(spec.get("start_angle_deg", 0.0))
            if start is None:
                lat, lon = frame.to_global(cx + radius * math.cos(a), cy + radius * math.sin(a))
                start = [_deg7(lat), _deg7(lon)]
            if not legs:
                first_point = start  # the path starts on the circle
            elif join:
                leg["join"] = "auto"
            legs.append(leg)
            if abs(turns - round(turns)) < 1e-9:
                last = start  # whole turns end where they start
            else:
                sign = 1.0 if it.param3 > 0 else -1.0
                b = a + sign * 2 * math.pi * turns
                lat, lon = frame.to_global(cx + radius * math.cos(b), cy + radius * math.sin(b))
                last = [_deg7(lat), _deg7(lon)]
            run = [last]
            run_speed = speed
            continue
        # a waypoint (or a loiter with a position, taken as one)
        if cmd != NAV_WAYPOINT:
            notes.append(f"item {it.seq}: {command_name(cmd)} taken as a waypoint")
        if last is not None and _same_place(it, last):
            continue
        if not run:
            run = [last] if last is not None else []
            run_speed = speed
        run.append(p)
        last = p
    flush()
    if not legs and last is not None and origin_is_home and not _same_place(home, last):
        # home + one waypoint (+ RTL), as ArduPilot's autotest rover-path-planning-mission.txt:
        # Rover drives from home to the waypoint (and back on RTL), so the path does too
        home_p = [home.lat_deg, home.lon_deg]
        legs.append(_leg("line", {"from": home_p, "to": last}, run_speed, None))
        first_point = home_p  # the path starts there now (a loop closes back to it)
        notes.append(
            "one waypoint only: the path starts at home (item 0), from where the vehicle "
            "drives to it"
        )
        rtl = next((it for it in body if it.command == NAV_RETURN_TO_LAUNCH), None)
        if rtl is not None:
            legs.append(_leg("line", {"to": home_p}, None, None))
            skipped = f"item {rtl.seq}: {command_name(rtl.command)} has no path meaning; skipped"
            notes[:] = [n for n in notes if n != skipped]
            notes.append(f"item {rtl.seq}: {command_name(rtl.command)} taken as a leg back home")
            last = home_p
    if not legs:
        raise MissionError(
            "the vehicle mission has no path: it needs at least two waypoints (after home)"
        )
    base_speed = first_speed if first_speed is not None else default_speed
    for leg in legs:
        if leg.get("speed") == base_speed:
            del leg["speed"]
    if end == "loop" and first_point is not None and last is not None:
        a = frame.to_local(*first_point)
        b = frame.to_local(*last)
        if math.dist(a, b) > 0.5 * GAP_TOL_M:
            # close the loop explicitly: a straight line back to the first point. Half the
            # loader's gap tolerance: a gap near the tolerance, measured here on the items and
            # there on the written YAML's path, must not fall on different sides of it
            legs.append(_leg("line", {"to": first_point}, None, None))
    defaults: dict[str, Any] = {"speed": _num(base_speed)}
    doc: dict[str, Any] = {"usv_mission": 1, "name": name, "frame": "global", "origin": origin}
    if vessel is not None:
        doc["vessel"] = vessel
    if template is not None:
        if template.vessel is not None:
            doc["vessel"] = template.vessel
        defaults["guidance"] = _law_document(template.guidance)
        defaults["control"] = {
            "k1": template.gains.k1,
            "k2": template.gains.k2,
            "k3": template.gains.k3,
        }
    defaults["end"] = end
    doc["defaults"] = defaults
    doc["legs"] = legs
    return Document(doc, notes)


def _split_reversals(run: list[list[float]], frame: LocalFrame) -> list[list[list[float]]]:
    """``run`` cut at every point where it turns back on itself (the point ends one piece and
    starts the next)."""
    if len(run) < 3:
        return [run]
    xy = [frame.to_local(p[0], p[1]) for p in run]
    pieces: list[list[list[float]]] = [[run[0]]]
    for i in range(1, len(run)):
        pieces[-1].append(run[i])
        if 0 < i < len(run) - 1:
            h1 = math.atan2(xy[i][1] - xy[i - 1][1], xy[i][0] - xy[i - 1][0])
            h2 = math.atan2(xy[i + 1][1] - xy[i][1], xy[i + 1][0] - xy[i][0])
            turn = (h2 - h1 + math.pi) % (2 * math.pi) - math.pi
            if abs(turn) > geometry.REVERSAL_RAD - 1e-3:
                pieces.append([run[i]])
    return pieces


def _law_document(law: Any) -> dict[str, Any]:
    from .loader import law_parameters

    out: dict[str, Any] = {"law": law.name}
    for k, (owner, value) in law_parameters(law).items():
        if value is not None:
            out[k] = value
        del owner
    return out


def _leg(kind: str, spec: dict[str, Any], speed: float | None, smoothing: float | None) -> dict:
    spec = dict(spec)
    if smoothing is not None and kind == "waypoints" and len(spec["points"]) > 2:
        spec["smoothing"] = smoothing
    leg: dict[str, Any] = {kind: spec}
    if speed is not None:
        leg["speed"] = _num(speed)
    return leg


def _same_place(it: MissionItem, p: Sequence[float]) -> bool:
    return it.x == _e7(p[0]) and it.y == _e7(p[1])


def _deg7(v: float) -> float:
    return _e7(v) / 1e7


def _num(v: float) -> float | int:
    return int(v) if float(v).is_integer() else float(v)


# --------------------------------------------------------------------------- YAML text


def document_to_yaml(doc: Document | dict[str, Any], header: str = "") -> str:
    """The document as YAML in our usual layout (points and small mappings in flow style)."""
    import yaml

    data = doc.data if isinstance(doc, Document) else doc

    class _Dumper(yaml.SafeDumper):
        pass

    def scalars(value: list[Any]) -> bool:
        return all(not isinstance(v, dict | list) for v in value)

    def rep_list(dumper: yaml.SafeDumper, value: list[Any]) -> Any:
        return dumper.represent_sequence("tag:yaml.org,2002:seq", value, flow_style=scalars(value))

    def rep_dict(dumper: yaml.SafeDumper, value: dict[str, Any]) -> Any:
        flow = len(value) <= 6 and all(
            not isinstance(v, dict) and not (isinstance(v, list) and not scalars(v))
            for v in value.values()
        )
        return dumper.represent_mapping("tag:yaml.org,2002:map", value.items(), flow_style=flow)

    # a value used twice (one point list in two legs) is written twice, never as &id001/*id001
    _Dumper.ignore_aliases = lambda self, data: True  # type: ignore[method-assign]
    _Dumper.add_representer(list, rep_list)
    _Dumper.add_representer(dict, rep_dict)
    text = yaml.dump(data, Dumper=_Dumper, sort_keys=False, width=100, allow_unicode=False)
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    return ("\n".join(lines) + "\n" if lines else "") + text
