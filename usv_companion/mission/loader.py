"""Mission files (schema ``usv_mission: 1``): strict validation, then a :class:`Mission`.

The schema is documented with examples in ``docs/missions.md``. In short::

    usv_mission: 1
    name: harbour-tour
    frame: local                     # local: legs in metres north/east of origin; or global
    origin: {lat: 63.4389, lon: 10.3990}
    vessel: otter                    # a built-in profile or a vessel YAML file
    defaults:
      speed: 1.5                     # u_d (m/s)
      guidance: {law: improved-los, l1: 10, l2: 0.5, l3: 1, l4: 20}
      control: {k1: 10, k2: 20, k3: 20}
      end: stop                      # stop, hold or loop
    legs:
      - line: {from: [0, 0], to: [100, 0]}
      - arc: {center: [100, 20], radius: 20, sweep_deg: 180, direction: cw}
      - circle: {center: [0, 0], radius: 50, turns: 1, direction: cw, start_angle_deg: 0}
      - waypoints: {points: [[0, 0], [50, 0], [50, 50]], corner_radius: 5}
      - curve: {x: "60*sin(s)", y: "30*sin(2*s)", range: [0, 2*pi]}
      - survey: {polygon: [[0, 0], [0, 100], [80, 100], [80, 0]], spacing: 10, heading_deg: 0,
                 turn_radius: 5}
        speed: 1.0                   # per leg; also 'join: auto' and 'label: ...'
    start:
      state: {x: 0, y: 0, psi_deg: 0, u: 0.5, v: 0, r: 0}   # simulation only
      s0: 0                          # without it: the boat's projection onto the path

Every problem is reported as ``FILE:LINE:COL: message`` pointing at the offending key or value,
all of them at once (:class:`~usv_companion.errors.MissionErrors`); nothing but a
:class:`~usv_companion.errors.MissionError` ever leaves this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FsPath

from ..backstepping import BacksteppingGains
from ..errors import MissionError, MissionErrors, UsvError
from ..guidance import make_guidance
from ..paths import Composite, Line, Path
from ..vessel import PROFILES
from ..yamlsrc import Map, Node, Scalar, Seq, describe, did_you_mean, load_located, read_file
from . import geometry
from .defaults import build_guidance, configure_law, law_parameters, read_defaults
from .geodesy import LocalFrame
from .legs import GAP_TOL_M, LEG_KINDS, MAX_PATH_M, Built, _m, read_legs
from .model import Leg, Mission
from .readers import MissionReader
from .start import read_start

__all__ = [
    "INTERNAL_ERROR",
    "LEG_KINDS",
    "MissionCheck",
    "build_guidance",
    "check_mission",
    "check_mission_text",
    "configure_law",
    "law_parameters",
    "load_mission",
    "load_mission_text",
]

SCHEMA_VERSION = 1
FRAMES: tuple[str, ...] = ("local", "global")
TOP_KEYS: tuple[str, ...] = (
    "usv_mission",
    "name",
    "description",
    "frame",
    "origin",
    "vessel",
    "defaults",
    "legs",
    "start",
)
INTERNAL_ERROR = "internal error while checking this mission"


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class MissionCheck:
    """What :func:`check_mission` found: the mission when valid, else the errors (file order)."""

    mission: Mission | None
    errors: tuple[MissionError, ...]

    @property
    def ok(self) -> bool:
        return not self.errors


def load_mission(file: str | FsPath) -> Mission:
    """Read and check a mission file; raise :class:`MissionErrors` listing every problem."""
    result = check_mission(file)
    if result.mission is None:
        raise MissionErrors(result.errors)
    return result.mission


def load_mission_text(text: str | bytes, file: str = "<mission>") -> Mission:
    """Like :func:`load_mission`, from text."""
    result = check_mission_text(text, file)
    if result.mission is None:
        raise MissionErrors(result.errors)
    return result.mission


def check_mission(file: str | FsPath) -> MissionCheck:
    """Validate a mission file; never raises for bad content."""
    name = str(file)
    try:
        text = read_file(file, MissionError)
    except MissionError as exc:
        return MissionCheck(None, (exc,))
    return check_mission_text(text, name, base_dir=FsPath(file).parent)


def check_mission_text(
    text: str | bytes, file: str = "<mission>", base_dir: FsPath | None = None
) -> MissionCheck:
    """Validate mission text; never raises for bad content."""
    try:
        root = load_located(text, file, MissionError)
    except MissionError as exc:
        return MissionCheck(None, (exc,))
    assert root is not None
    checker = MissionReader(file, base_dir)
    try:
        mission = read_mission(checker, root)
    except _Abort:
        mission = None
    except RecursionError:  # pragma: no cover - yamlsrc bounds the depth
        checker.err(root, "the mission is nested too deeply")
        mission = None
    except Exception as exc:  # pragma: no cover - a bug here must not become a traceback
        checker.err(root, f"{INTERNAL_ERROR} ({type(exc).__name__}: {exc}); please report it")
        mission = None
    if checker.errors:
        errors = sorted(checker.errors, key=lambda e: (e.line or 0, e.col or 0))
        return MissionCheck(None, tuple(_dedupe(errors)))
    return MissionCheck(mission, ())


def _dedupe(errors: list[MissionError]) -> list[MissionError]:
    seen: set[str] = set()
    out = []
    for e in errors:
        key = e.format()
        if key not in seen:
            seen.add(key)
            out.append(e)
    return out


class _Abort(Exception):
    """Internal: stop checking (the rest would only repeat the same problem)."""


def read_mission(r: MissionReader, root: Node) -> Mission | None:
    if not isinstance(root, Map):
        r.err(
            root,
            f"a mission must be a mapping of keys (usv_mission, name, legs, ...), got "
            f"{describe(root)}",
        )
        raise _Abort
    r.keys(root, TOP_KEYS, "the mission")
    version = root.get("usv_mission")
    if version is None:
        r.err(root, "missing 'usv_mission: 1' (the schema version) at the top of the file")
    elif not (
        isinstance(version, Scalar)
        and isinstance(version.value, int)
        and not isinstance(version.value, bool)
    ):
        r.err(version, f"usv_mission must be the number 1, got {describe(version)}")
    elif version.value != SCHEMA_VERSION:
        r.err(
            version,
            f"unsupported schema version {version.value}; this program reads usv_mission: 1",
        )
    name_node = root.get("name")
    name = FsPath(r.file).stem
    if name_node is not None:
        got = r.string(name_node, "the mission", "name")
        name = got if got else name
    desc = root.get("description")
    if desc is not None:
        r.string(desc, "the mission", "description")
    frame = root.get("frame")
    if frame is not None:
        r.frame_kind = r.string(frame, "the mission", "frame", FRAMES) or "local"
    origin = _origin(r, root.get("origin"))
    if origin is not None:
        r.frame = LocalFrame(*origin)
        r.origin_from_file = True
    vessel = _vessel(r, root.get("vessel"))
    speed, law, gains, end, end_node = read_defaults(r, root)
    built = read_legs(r, root, speed)
    start_state, s0_node, s0 = read_start(r, root.get("start"))
    if r.errors or not built:
        return None
    path, legs = _assemble(r, built, end, end_node)
    if path is None:
        return None
    if s0 is not None and abs(s0) > max(MAX_PATH_M, 0.0):
        r.err(s0_node, "start: s0 is absurdly large")
        return None
    if r.frame is not None:
        origin = (r.frame.lat0_deg, r.frame.lon0_deg)
    return Mission(
        name=name,
        path=path,
        legs=tuple(legs),
        guidance=law if law is not None else make_guidance("improved-los"),
        gains=gains if gains is not None else BacksteppingGains(),
        end=end,  # type: ignore[arg-type]
        origin=origin,
        vessel=vessel,
        initial=start_state,
        s0=s0,
        source=r.file,
        frame=r.frame_kind,
    )


def _origin(r: MissionReader, node: Node | None) -> tuple[float, float] | None:
    if node is None:
        return None
    ctx = "origin"
    if isinstance(node, Seq) and len(node) == 2:
        lat_n, lon_n = node[0], node[1]
    elif isinstance(node, Map):
        r.keys(node, ("lat", "lon"), ctx, required=("lat", "lon"))
        lat_n, lon_n = node.get("lat"), node.get("lon")
        if lat_n is None or lon_n is None:
            return None
    else:
        r.err(node, f"origin must be {{lat: ..., lon: ...}}, got {describe(node)}")
        return None
    lat = r.number(lat_n, ctx, "lat")
    lon = r.number(lon_n, ctx, "lon")
    if lat is None or lon is None:
        return None
    if not -90.0 < lat < 90.0:
        r.err(lat_n, f"origin: latitude {lat:g} is out of range (-90, 90)")
        return None
    if not -180.0 <= lon <= 180.0:
        r.err(lon_n, f"origin: longitude {lon:g} is out of range [-180, 180]")
        return None
    return (lat, lon)


def _vessel(r: MissionReader, node: Node | None) -> str | None:
    if node is None:
        return None
    v = r.string(node, "the mission", "vessel")
    if v is None:
        return None
    if v in PROFILES:
        return v
    candidates = [FsPath(v)]
    if r.base_dir is not None and not FsPath(v).is_absolute():
        candidates.insert(0, r.base_dir / v)
    for c in candidates:
        try:
            if c.is_file():
                return _vessel_file(r, c, node)
        except OSError:
            continue
    hint = did_you_mean(v, list(PROFILES))
    looks_like_file = v.endswith((".yaml", ".yml")) or "/" in v
    if looks_like_file:
        r.err(node, f"vessel file {v!r} not found (relative to the mission file)")
    else:
        r.err(
            node,
            f"unknown vessel {v!r}{hint} (built-in profiles: {', '.join(sorted(PROFILES))}; "
            "or give a vessel YAML file)",
        )
    return None


def _vessel_file(r: MissionReader, path: FsPath, node: Node) -> str | None:
    from ..errors import VesselError
    from ..vessel_io import load_vessel

    try:
        load_vessel(str(path))
    except VesselError as exc:
        r.errors.append(MissionError(exc.message, exc.file, exc.line, exc.col))
        return None
    except (UsvError, OSError, ValueError) as exc:
        r.err(node, f"vessel file {str(path)!r}: {exc}")
        return None
    return str(path)


def _assemble(
    r: MissionReader, built: list[Built], end: str, end_node: Node | None
) -> tuple[Path | None, list[Leg]]:
    segments: list[Path] = []
    legs: list[Leg] = []
    s = 0.0
    prev: Built | None = None
    for b in built:
        if prev is not None and math.dist(prev.end, b.start) > 1e-6:
            gap = math.dist(prev.end, b.start)
            if gap > GAP_TOL_M or b.join:
                bridge = Line(prev.end, b.start) if gap > 1e-3 else None
                if bridge is not None:
                    legs.append(
                        Leg(
                            "join",
                            s,
                            s + bridge.length,
                            b.speed,
                            b.anchor.mark.line,
                            bridge,
                            None,
                        )
                    )
                    segments.append(bridge)
                    s += bridge.length
        legs.append(Leg(b.kind, s, s + b.path.length, b.speed, b.anchor.mark.line, b.path, b.label))
        segments.extend(geometry.flatten(b.path))
        s += b.path.length
        prev = b
    if s > MAX_PATH_M:
        r.err(
            built[0].anchor,
            f"the path is {s / 1000:.0f} km long; the limit is {MAX_PATH_M / 1000:g} km",
        )
        return None, legs
    first, last = built[0], built[-1]
    closing_gap = math.dist(first.start, last.end)
    if end == "loop" and closing_gap > GAP_TOL_M:
        r.err(
            end_node,
            f"defaults: end: loop needs a closed path, but the last leg ends {_m(closing_gap)} "
            f"from the start of the first leg {r.show_point(first.start)}; add a leg back "
            "to the start, or use end: stop or hold",
        )
        return None, legs
    if len(segments) == 1 and (end != "loop" or segments[0].closed):
        return segments[0], legs
    closed = end == "loop" or closing_gap <= 1e-6
    return Composite(segments, closed=closed), legs
