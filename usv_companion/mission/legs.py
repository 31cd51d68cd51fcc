"""The leg builders: one function per leg kind, from its YAML mapping to a path.

Each builder takes the :class:`~usv_companion.mission.readers.MissionReader`, the leg's fields,
the context its messages start with (``leg 3 (arc)``), the node they point at for the leg as a
whole, and where the previous leg ended (a leg may start there). It returns the path and its
start point, or None after reporting every problem of the leg. :func:`read_legs` checks the
list of legs, their options (speed, join, label) and that each starts where the last one ended.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ExpressionError, PathError
from ..paths import Arc, Line, Parametric, Path
from ..yamlsrc import Map, Node, Scalar, Seq, describe, did_you_mean
from . import expr as expressions
from . import geometry
from .readers import (
    MAX_COORD_M,
    MAX_RADIUS_M,
    MissionReader,
    Point,
    fmt_g,
    show_key,
)

LEG_KINDS: tuple[str, ...] = ("line", "arc", "circle", "waypoints", "curve", "survey")
LEG_OPTIONS: tuple[str, ...] = ("speed", "join", "label")
KIND_KEYS: dict[str, tuple[str, ...]] = {
    "line": ("from", "to"),
    "arc": ("center", "radius", "start_angle_deg", "sweep_deg", "direction"),
    "circle": ("center", "radius", "turns", "direction", "start_angle_deg"),
    "waypoints": ("points", "corner_radius", "smoothing"),
    "curve": ("x", "y", "range", "offset"),
    "survey": ("polygon", "rectangle", "spacing", "heading_deg", "turn_radius"),
}
DIRECTIONS: tuple[str, ...] = ("cw", "ccw")
MAX_TURNS = 100.0
MAX_SWEEP_DEG = 36_000.0
MAX_PATH_M = 1_000_000.0
GAP_TOL_M = 0.05  # consecutive legs closer than this meet
MAX_PARAM = 1e6  # curve parameter range


@dataclass
class Built:
    """One leg, built: its path, where it starts and ends, its settings."""

    kind: str
    path: Path
    start: Point
    end: Point
    speed: float
    node: Node
    anchor: Node  # where messages about the leg as a whole point
    label: str | None
    join: bool
    index: int


def read_legs(r: MissionReader, root: Map, default_speed: float | None) -> list[Built]:
    node = root.get("legs")
    if node is None:
        r.err(root, "missing 'legs' (the list of legs: line, arc, circle, waypoints, ...)")
        return []
    if not isinstance(node, Seq):
        r.err(node, f"legs must be a list of legs, got {describe(node)}")
        return []
    if len(node) == 0:
        r.err(node, "legs is empty: a mission needs at least one leg")
        return []
    built: list[Built] = []
    prev: Built | None = None
    broken = False
    for i, item in enumerate(node):
        b = _leg(r, i, item, prev, default_speed, broken)
        if b is None:
            broken = True
            prev = None
            continue
        if prev is not None or not broken:
            _continuity(r, prev, b)
        built.append(b)
        prev = b
        broken = False
    return built


def _leg(
    r: MissionReader,
    i: int,
    item: Node,
    prev: Built | None,
    default_speed: float | None,
    broken: bool,
) -> Built | None:
    n = i + 1
    example = "'- line: {from: [0, 0], to: [100, 0]}'"
    if not isinstance(item, Map):
        r.err(item, f"leg {n} must be a mapping like {example}, got {describe(item)}")
        return None
    kinds = [k for k, _ in item.items() if isinstance(k.value, str) and k.value in LEG_KINDS]
    for key, _ in item.items():
        if isinstance(key.value, str) and (key.value in LEG_KINDS or key.value in LEG_OPTIONS):
            continue
        hint = did_you_mean(key.value, [*LEG_KINDS, *LEG_OPTIONS])
        if not kinds and hint:
            r.err(key, f"unknown leg kind {show_key(key)} in leg {n}{hint}")
        else:
            r.err(
                key,
                f"unknown key {show_key(key)} in leg {n}{hint} (a leg is one of "
                f"{', '.join(LEG_KINDS)}, with optional {', '.join(LEG_OPTIONS)})",
            )
        return None
    if not kinds:
        r.err(item, f"leg {n} has no kind: expected one of {', '.join(LEG_KINDS)}")
        return None
    if len(kinds) > 1:
        r.err(
            kinds[1],
            f"leg {n} has two kinds ({kinds[0].value} and {kinds[1].value}): write each as "
            "its own list item",
        )
        return None
    kind_key = kinds[0]
    kind = str(kind_key.value)
    ctx = f"leg {n} ({kind})"
    spec = item.get(kind)
    m = r.mapping(spec, ctx, " of its fields")
    if m is None:
        return None
    allowed = (*KIND_KEYS[kind], *LEG_OPTIONS)
    for key, _ in m.items():
        if isinstance(key.value, str) and key.value in allowed:
            continue
        if isinstance(key.value, str) and key.value in item and key.value in LEG_OPTIONS:
            continue
        hint = did_you_mean(key.value, allowed)
        r.err(key, f"unknown key {show_key(key)} in {ctx}{hint}")
        return None
    options: dict[str, Node] = {}
    for opt in LEG_OPTIONS:
        a, b = m.get(opt), item.get(opt)
        if a is not None and b is not None:
            r.err(item.key_node(opt), f"{ctx}: {opt} is given twice")
            return None
        if a is not None or b is not None:
            options[opt] = a if a is not None else b  # type: ignore[assignment]
    before = r.n_errors()
    speed = default_speed
    if "speed" in options:
        speed = r.speed(options["speed"], ctx)
    join = False
    if "join" in options:
        j = options["join"]
        if not (isinstance(j, Scalar) and j.value == "auto"):
            r.err(
                j,
                f"{ctx}: join must be 'auto' (bridge a gap with a straight line), got "
                f"{describe(j)}",
            )
        else:
            join = True
    label = None
    if "label" in options:
        label = r.string(options["label"], ctx, "label")
    prev_end = prev.end if prev is not None else None
    try:
        got = BUILDERS[kind](r, m, ctx, kind_key, prev_end, n, broken)
    except PathError as exc:
        r.err(kind_key, f"{ctx}: {exc}")
        return None
    if got is None or r.n_errors() != before:
        return None
    path, start = got
    if speed is None:
        if default_speed is None and "speed" not in options:
            pass  # already reported as a missing default speed
        return None
    if path.length > MAX_PATH_M:
        r.err(
            kind_key,
            f"{ctx}: {path.length / 1000:.0f} km long; the limit is {MAX_PATH_M / 1000:g} km",
        )
        return None
    g = path.eval(path.length)
    end = (float(g.x), float(g.y))
    return Built(kind, path, start, end, speed, m, kind_key, label, join, n)


def _continuity(r: MissionReader, prev: Built | None, b: Built) -> None:
    if prev is None:
        return
    gap = math.dist(prev.end, b.start)
    if gap <= GAP_TOL_M:
        return
    if b.join:
        return
    r.err(
        b.anchor,
        f"leg {b.index} ({b.kind}) starts {_m(gap)} from where leg {prev.index} ended "
        f"{r.show_point(prev.end)}; make them meet, or add 'join: auto' to bridge the gap",
    )


def leg_line(
    r: MissionReader, m: Map, ctx: str, anchor: Node, prev_end: Point | None, n: int, broken: bool
) -> tuple[Path, Point] | None:
    if "from" in m:
        start = r.point(m.get("from"), ctx, "from")
    elif prev_end is not None:
        start = prev_end
    else:
        if "to" not in m:
            r.err(anchor, f"{ctx}: missing 'to'")
        if not broken:
            r.err(anchor, f"{ctx}: missing 'from' (the first leg has no previous end to start at)")
        return None
    to = r.point(m.get("to"), ctx, "to") if "to" in m else None
    if "to" not in m:
        r.err(anchor, f"{ctx}: missing 'to'")
    if start is None or to is None:
        return None
    if math.dist(start, to) < 1e-3:
        r.err(m.get("to"), f"{ctx}: from and to are the same point (zero length)")
        return None
    return Line(start, to), start


def _circle_common(
    r: MissionReader, m: Map, ctx: str, anchor: Node, prev_end: Point | None, need: Sequence[str]
) -> tuple[Point, float, float, float] | None:
    for k in need:
        if k not in m:
            r.err(anchor, f"{ctx}: missing {k!r}")
    center = r.point(m.get("center"), ctx, "center") if "center" in m else None
    radius = None
    if "radius" in m:
        radius = r.radius(m, ctx, "radius")
    direction = "cw"
    if "direction" in m:
        direction = r.string(m.get("direction"), ctx, "direction", DIRECTIONS) or ""
    start_deg: float | None = None
    if "start_angle_deg" in m:
        start_deg = r.number(
            m.get("start_angle_deg"),
            ctx,
            "start_angle_deg",
            lo=-360.0,
            hi=360.0,
            rule="an angle between -360 and 360 degrees",
        )
        if start_deg is None:
            return None
    if center is None or radius is None or not direction:
        return None
    if start_deg is not None:
        start = math.radians(start_deg)
    elif prev_end is not None and math.dist(prev_end, center) > 1e-6:
        start = math.atan2(prev_end[1] - center[1], prev_end[0] - center[0])
    else:
        start = 0.0
    return center, radius, start, 1.0 if direction == "cw" else -1.0


def leg_arc(
    r: MissionReader, m: Map, ctx: str, anchor: Node, prev_end: Point | None, n: int, broken: bool
) -> tuple[Path, Point] | None:
    common = _circle_common(r, m, ctx, anchor, prev_end, ("center", "radius", "sweep_deg"))
    sweep = None
    if "sweep_deg" in m:
        sweep = r.number(
            m.get("sweep_deg"),
            ctx,
            "sweep_deg",
            lo=0.0,
            hi=MAX_SWEEP_DEG,
            lo_open=True,
            rule=f"a positive angle of at most {MAX_SWEEP_DEG:g} degrees (use direction for "
            "the sense)",
        )
    if common is None or sweep is None:
        return None
    center, radius, start, sign = common
    arc = Arc(center, radius, start, sign * math.radians(sweep))
    g = arc.eval(0.0)
    return arc, (float(g.x), float(g.y))


def leg_circle(
    r: MissionReader, m: Map, ctx: str, anchor: Node, prev_end: Point | None, n: int, broken: bool
) -> tuple[Path, Point] | None:
    common = _circle_common(r, m, ctx, anchor, prev_end, ("center", "radius"))
    turns = 1.0
    if "turns" in m:
        t = r.number(
            m.get("turns"),
            ctx,
            "turns",
            lo=0.0,
            hi=MAX_TURNS,
            lo_open=True,
            rule=f"a positive number of turns up to {MAX_TURNS:g}",
        )
        if t is None:
            return None
        turns = t
    if common is None:
        return None
    center, radius, start, sign = common
    arc = Arc(center, radius, start, sign * 2 * math.pi * turns)
    g = arc.eval(0.0)
    return arc, (float(g.x), float(g.y))


def leg_waypoints(
    r: MissionReader, m: Map, ctx: str, anchor: Node, prev_end: Point | None, n: int, broken: bool
) -> tuple[Path, Point] | None:
    if "points" not in m:
        r.err(anchor, f"{ctx}: missing 'points'")
        return None
    pts_node = m.get("points")
    pts = r.points(pts_node, ctx, "points", 2)
    radius: float | None = None
    smoothing: float | None = None
    if "corner_radius" in m and "smoothing" in m:
        r.err(m.key_node("smoothing"), f"{ctx}: give corner_radius or smoothing, not both")
        return None
    if "corner_radius" in m:
        radius = r.number(
            m.get("corner_radius"),
            ctx,
            "corner_radius",
            lo=0.0,
            hi=MAX_RADIUS_M,
            rule=f"between 0 and {MAX_RADIUS_M / 1000:g} km",
        )
        if radius is None:
            return None
    if "smoothing" in m:
        smoothing = r.number(
            m.get("smoothing"),
            ctx,
            "smoothing",
            lo=0.0,
            hi=1.0,
            lo_open=True,
            rule="a fraction in (0, 1]",
        )
        if smoothing is None:
            return None
    if pts is None:
        return None
    radii = geometry.corner_radii(pts, radius, smoothing)
    problems = geometry.check_route(pts, radii)
    if problems:
        p = problems[0]
        assert isinstance(pts_node, Seq)
        r.err(pts_node[p.point], f"{ctx}: {p.message}")
        return None
    return geometry.route(pts, radii), pts[0]


def leg_curve(
    r: MissionReader, m: Map, ctx: str, anchor: Node, prev_end: Point | None, n: int, broken: bool
) -> tuple[Path, Point] | None:
    for k in ("x", "y", "range"):
        if k not in m:
            r.err(anchor, f"{ctx}: missing {k!r}")
    ex = _expression(r, m.get("x"), ctx, "x") if "x" in m else None
    ey = _expression(r, m.get("y"), ctx, "y") if "y" in m else None
    rng = _range(r, m.get("range"), ctx) if "range" in m else None
    offset: Point = (0.0, 0.0)
    if "offset" in m:
        got = r.point(m.get("offset"), ctx, "offset")
        if got is None:
            return None
        offset = got
    elif r.frame_kind == "global" and r.frame is None:
        r.err(
            anchor,
            f"{ctx}: a curve in a global mission needs 'offset' [lat, lon] (or "
            "the mission an 'origin')",
        )
        return None
    if ex is None or ey is None or rng is None:
        return None
    t0, t1 = rng
    t = np.linspace(t0, t1, 2049)
    for e, axis, off in ((ex, "x", offset[0]), (ey, "y", offset[1])):
        node = m.get(axis)
        vals = e.curve_fn()(t)
        if not np.all(np.isfinite(vals[0])):
            where = expressions.first_nonfinite(e.root, t)
            pos, s_bad, why = where if where is not None else (0, float(t[0]), "")
            _expr_err(r, node, f"{ctx}: {axis}(s) is not finite at s = {s_bad:g}{why}", pos)
            return None
        if not all(np.all(np.isfinite(v)) for v in vals[1:]):
            k = int(np.flatnonzero(~np.all(np.isfinite(np.vstack(vals[1:])), axis=0))[0])
            r.err(
                node,
                f"{ctx}: {axis}(s) is not smooth at s = {t[k]:g} (its "
                "derivatives are not finite there)",
            )
            return None
        if np.max(np.abs(vals[0] + off)) > MAX_COORD_M:
            r.err(
                node,
                f"{ctx}: {axis}(s) goes {np.max(np.abs(vals[0] + off)) / 1000:.0f} km "
                f"from the origin (the limit is {MAX_COORD_M / 1000:g} km)",
            )
            return None
    fx = _shifted(ex.curve_fn(), offset[0])
    fy = _shifted(ey.curve_fn(), offset[1])
    try:
        curve = Parametric(fx, fy, t0, t1)
    except PathError as exc:
        r.err(anchor, f"{ctx}: {exc}")
        return None
    g = curve.eval(0.0)
    return curve, (float(g.x), float(g.y))


def _expression(
    r: MissionReader, node: Node | None, ctx: str, axis: str
) -> expressions.Expression | None:
    if (
        isinstance(node, Scalar)
        and isinstance(node.value, int | float)
        and not isinstance(node.value, bool)
    ):
        v = float(node.value)
        if not math.isfinite(v):
            r.err(node, f"{ctx}: {axis} must be finite, got {node.text}")
            return None
        if abs(v) > MAX_COORD_M:
            r.err(
                node,
                f"{ctx}: {axis} = {v:g} m is absurdly far from the origin (the "
                f"limit is {MAX_COORD_M / 1000:g} km)",
            )
            return None
        return expressions.parse(repr(v))
    if not (isinstance(node, Scalar) and isinstance(node.value, str)):
        r.err(
            node,
            f'{ctx}: {axis} must be an expression in s such as "50*cos(s)", got {describe(node)}',
        )
        return None
    try:
        e = expressions.parse(node.value)
        e.derivatives(3)
        return e
    except ExpressionError as exc:
        _expr_err(r, node, f"{ctx}: {axis}: {exc.message}", exc.pos or 0)
        return None


def _expr_err(r: MissionReader, node: Node | None, message: str, pos: int) -> None:
    """Point at character ``pos`` of the expression when the scalar's text is verbatim."""
    if isinstance(node, Scalar) and isinstance(node.value, str):
        width = node.end.col - node.mark.col
        quote = 1 if node.quoted else 0
        same_line = node.end.line == node.mark.line
        if same_line and width == len(node.value) + 2 * quote:
            r.err(node, message, col_offset=quote + pos)
            return
    r.err(node, message)


def _range(r: MissionReader, node: Node | None, ctx: str) -> tuple[float, float] | None:
    if not (isinstance(node, Seq) and len(node) == 2):
        r.err(node, f"{ctx}: range must be [s_start, s_end], got {describe(node)}")
        return None
    out = []
    for i, v in enumerate(node):
        which = ("s_start", "s_end")[i]
        if isinstance(v, Scalar) and isinstance(v.value, str):
            try:
                val = expressions.parse_constant(v.value)
            except ExpressionError as exc:
                _expr_err(r, v, f"{ctx}: range {which}: {exc.message}", exc.pos or 0)
                return None
        else:
            got = r.number(v, ctx, f"range {which}")
            if got is None:
                return None
            val = got
        if abs(val) > MAX_PARAM:
            r.err(v, f"{ctx}: range {which} {val:g} is absurdly large (limit {MAX_PARAM:g})")
            return None
        out.append(val)
    if not out[1] > out[0]:
        r.err(
            node,
            f"{ctx}: range must increase (s_start < s_end), got [{fmt_g(out[0])}, {fmt_g(out[1])}]",
        )
        return None
    return out[0], out[1]


def leg_survey(
    r: MissionReader, m: Map, ctx: str, anchor: Node, prev_end: Point | None, n: int, broken: bool
) -> tuple[Path, Point] | None:
    if "spacing" not in m:
        r.err(anchor, f"{ctx}: missing 'spacing'")
    has_poly, has_rect = "polygon" in m, "rectangle" in m
    if has_poly and has_rect:
        r.err(m.key_node("rectangle"), f"{ctx}: give polygon or rectangle, not both")
        return None
    if not has_poly and not has_rect:
        r.err(anchor, f"{ctx}: missing 'polygon' or 'rectangle' (the area to survey)")
        return None
    spacing = None
    if "spacing" in m:
        spacing = r.number(
            m.get("spacing"),
            ctx,
            "spacing",
            lo=0.5,
            hi=10_000.0,
            rule="a line spacing between 0.5 m and 10 km",
        )
    heading_deg = 0.0
    if "heading_deg" in m:
        h = r.number(
            m.get("heading_deg"),
            ctx,
            "heading_deg",
            lo=-360.0,
            hi=360.0,
            rule="an angle between -360 and 360 degrees",
        )
        if h is None:
            return None
        heading_deg = h
    heading = math.radians(heading_deg)
    turn_radius = None
    if "turn_radius" in m:
        turn_radius = r.radius(m, ctx, "turn_radius")
        if turn_radius is None:
            return None
    poly: list[Point] | None = None
    area_node = m.get("polygon") if has_poly else m.get("rectangle")
    if has_poly:
        poly = r.points(area_node, ctx, "polygon", 3)
    else:
        poly = _rectangle(r, area_node, ctx, heading)
    if poly is None or spacing is None:
        return None
    problem = geometry.polygon_problem(poly)
    if problem is not None:
        r.err(area_node, f"{ctx}: {problem}")
        return None
    R = spacing / 2 if turn_radius is None else turn_radius
    if spacing + 1e-9 < 2 * R:
        r.err(
            m.get("turn_radius"),
            f"{ctx}: turn_radius {R:g} m is too large for spacing {spacing:g} m: a U-turn "
            f"between lines needs spacing >= 2 x turn_radius (at most {spacing / 2:g} m here)",
        )
        return None
    count = geometry.survey_line_count(poly, spacing, heading)
    if count > geometry.MAX_SURVEY_LINES:
        r.err(
            m.get("spacing"),
            f"{ctx}: spacing {spacing:g} m gives {count} lines over this area (the limit is "
            f"{geometry.MAX_SURVEY_LINES})",
        )
        return None
    survey = geometry.lawnmower(poly, spacing, heading, R)
    g = survey.path.eval(0.0)
    return survey.path, (float(g.x), float(g.y))


def _rectangle(r: MissionReader, node: Node | None, ctx: str, heading: float) -> list[Point] | None:
    m = r.mapping(node, f"{ctx}: rectangle", " {center: [..], length: .., width: ..}")
    if m is None:
        return None
    rctx = f"{ctx} rectangle"
    if not r.keys(m, ("center", "length", "width"), rctx, ("center", "length", "width")):
        return None
    center = r.point(m.get("center"), rctx, "center")
    dims = []
    for k in ("length", "width"):
        dims.append(
            r.number(
                m.get(k),
                rctx,
                k,
                lo=0.5,
                hi=2 * MAX_COORD_M,
                rule=f"between 0.5 m and {2 * MAX_COORD_M / 1000:g} km",
            )
        )
    if center is None or dims[0] is None or dims[1] is None:
        return None
    return geometry.rectangle(center, dims[0], dims[1], heading)


def _shifted(fn: Callable[[np.ndarray], tuple[np.ndarray, ...]], off: float) -> Any:
    if off == 0.0:
        return fn

    def g(t: np.ndarray) -> tuple[np.ndarray, ...]:
        f, d1, d2, d3 = fn(t)
        return f + off, d1, d2, d3

    return g


def _m(d: float) -> str:
    return f"{d:.2f} m" if d < 10_000 else f"{d / 1000:.2f} km"


Builder = Callable[
    [MissionReader, Map, str, Node, Point | None, int, bool], "tuple[Path, Point] | None"
]
BUILDERS: dict[str, Builder] = {
    "line": leg_line,
    "arc": leg_arc,
    "circle": leg_circle,
    "waypoints": leg_waypoints,
    "curve": leg_curve,
    "survey": leg_survey,
}
