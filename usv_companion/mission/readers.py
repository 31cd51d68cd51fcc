"""Located readers: typed checks of YAML nodes that report ``FILE:LINE:COL: message``.

:class:`Reader` is shared by the three kinds of hand-written file: missions collect every problem
(``fail_fast=False``), the ``--config`` file and vessel files stop at the first one. Each getter
returns the value, or None after reporting why the node is not acceptable, so a caller reads a
field in one line and goes on to the next. :class:`MissionReader` adds the mission's frame:
points in local metres or [lat, lon], and the limits beyond which a value is a typo.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path as FsPath

from ..errors import MissionError, SourceError
from ..yamlsrc import Map, Mark, Node, Scalar, Seq, describe, did_you_mean, error_at
from .geodesy import LocalFrame, great_circle_m

# Limits beyond which a value is a typo, not a mission.
MAX_COORD_M = 100_000.0  # local coordinates, and global points, within 100 km of the origin
MAX_RADIUS_M = 10_000.0
MIN_RADIUS_M = 0.1
MAX_SPEED_M_S = 20.0

Point = tuple[float, float]


def show_key(key: Scalar) -> str:
    """A mapping key as a message quotes it."""
    return repr(key.value) if isinstance(key.value, str) else str(key.text or key.value)


def fmt_g(v: float) -> str:
    return f"{v:.6g}"


class Reader:
    """Typed, located getters over the nodes of one file.

    Parameters
    ----------
    file : str
        The file name the messages start with.
    error : type
        The exception each problem becomes (a :class:`~usv_companion.errors.UsvError` taking
        ``message, file=, line=, col=``).
    fail_fast : bool
        Raise the first problem instead of collecting them in :attr:`errors`.
    """

    def __init__(
        self, file: str, error: type[SourceError] = MissionError, fail_fast: bool = False
    ) -> None:
        self.file = file
        self.error = error
        self.fail_fast = fail_fast
        self.errors: list[SourceError] = []

    def fail(self, where: Node | Mark | None, message: str) -> SourceError:
        """The located error for ``message`` at ``where``, for the caller to raise."""
        return error_at(where, message, self.error, self.file)

    def err(self, where: Node | Mark | None, message: str, col_offset: int = 0) -> None:
        """Report ``message`` at ``where`` (raised at once when the reader is ``fail_fast``)."""
        mark = where.mark if isinstance(where, Node) else where
        if mark is None:
            exc = self.error(message, file=self.file)
        else:
            exc = self.error(message, file=self.file, line=mark.line, col=mark.col + col_offset)
        if self.fail_fast:
            raise exc
        self.errors.append(exc)

    def n_errors(self) -> int:
        return len(self.errors)

    # ---- typed getters (None after reporting a problem)

    def mapping(self, node: Node | None, ctx: str, what: str = "") -> Map | None:
        if isinstance(node, Map):
            return node
        self.err(node, f"{ctx} must be a mapping{what}, got {describe(node)}")
        return None

    def keys(
        self,
        m: Map,
        allowed: Sequence[str],
        ctx: str,
        required: Sequence[str] = (),
        anchor: Node | None = None,
        extra_hint: Sequence[str] = (),
    ) -> bool:
        ok = True
        for key, _ in m.items():
            if isinstance(key.value, str) and key.value in allowed:
                continue
            hint = did_you_mean(key.value, [*allowed, *extra_hint])
            self.err(key, f"unknown key {show_key(key)} in {ctx}{hint}")
            ok = False
        for k in required:
            if k not in m:
                self.err(anchor or m, f"{ctx}: missing {k!r}")
                ok = False
        return ok

    def number(
        self,
        node: Node | None,
        ctx: str,
        field: str,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        rule: str = "",
    ) -> float | None:
        if (
            not isinstance(node, Scalar)
            or isinstance(node.value, bool)
            or not isinstance(node.value, int | float)
        ):
            self.err(node, f"{ctx}: {field} must be a number, got {describe(node)}")
            return None
        v = float(node.value)
        if not math.isfinite(v):
            self.err(node, f"{ctx}: {field} must be a finite number, got {node.text}")
            return None
        bad_lo = lo is not None and (v <= lo if lo_open else v < lo)
        bad_hi = hi is not None and v > hi
        if bad_lo or bad_hi:
            self.err(node, f"{ctx}: {field} must be {rule}, got {v:g}")
            return None
        return v

    def string(
        self,
        node: Node | None,
        ctx: str,
        field: str,
        choices: Sequence[str] | None = None,
        what: str = "",
    ) -> str | None:
        if not isinstance(node, Scalar) or not isinstance(node.value, str):
            if choices:
                self.err(
                    node,
                    f"{ctx}: {field} must be one of {', '.join(choices)}, got {describe(node)}",
                )
            else:
                self.err(node, f"{ctx}: {field} must be text, got {describe(node)}")
            return None
        v = node.value
        if choices is not None and v not in choices:
            hint = did_you_mean(v, choices)
            prefix = "" if ctx == "the mission" else f"{ctx}: "
            self.err(
                node, f"{prefix}unknown {what or field} {v!r}{hint} (known: {', '.join(choices)})"
            )
            return None
        return v

    def get(self, m: Map, key: str) -> Node | None:
        return m.get(key)


class MissionReader(Reader):
    """A :class:`Reader` of one mission file, which knows its frame (local or global)."""

    def __init__(self, file: str, base_dir: FsPath | None) -> None:
        super().__init__(file, MissionError)
        self.base_dir = base_dir
        self.frame_kind = "local"
        self.frame: LocalFrame | None = None
        self.origin_from_file = False

    def radius(self, m: Map, ctx: str, key: str) -> float | None:
        """A turning or circle radius (m), within the one range every leg accepts."""
        return self.number(
            m.get(key),
            ctx,
            key,
            lo=MIN_RADIUS_M,
            hi=MAX_RADIUS_M,
            rule=f"between {MIN_RADIUS_M:g} m and {MAX_RADIUS_M / 1000:g} km",
        )

    # ---- coordinates

    def point(self, node: Node | None, ctx: str, field: str) -> Point | None:
        """A point of the mission's frame, as local metres."""
        form = "[lat, lon]" if self.frame_kind == "global" else "[north_m, east_m]"
        if not (isinstance(node, Seq) and len(node) == 2):
            self.err(node, f"{ctx}: {field} must be a point {form}, got {describe(node)}")
            return None
        if self.frame_kind == "global":
            lat = self.number(node[0], ctx, f"{field} latitude")
            lon = self.number(node[1], ctx, f"{field} longitude")
            if lat is None or lon is None:
                return None
            if not -90.0 <= lat <= 90.0:
                self.err(node[0], f"{ctx}: {field} latitude {lat:g} is out of range [-90, 90]")
                return None
            if not -180.0 <= lon <= 180.0:
                self.err(node[1], f"{ctx}: {field} longitude {lon:g} is out of range [-180, 180]")
                return None
            if self.frame is None:
                self.frame = LocalFrame(lat, lon) if abs(lat) < 90.0 else None
                if self.frame is None:
                    self.err(node[0], f"{ctx}: {field} at a pole cannot be a mission origin")
                    return None
            x, y = self.frame.to_local(lat, lon)
            if math.hypot(x, y) > MAX_COORD_M:
                # the distance said is the great-circle one: the tangent plane folds back
                d = great_circle_m(self.frame.lat0_deg, self.frame.lon0_deg, lat, lon)
                self.err(
                    node,
                    f"{ctx}: {field} is {d / 1000:,.1f} km from the origin "
                    f"(the limit is {MAX_COORD_M / 1000:g} km)",
                )
                return None
            return (float(x), float(y))
        out = []
        for i, axis in enumerate(("north", "east")):
            v = self.number(node[i], ctx, f"{field} {axis}")
            if v is None:
                return None
            if abs(v) > MAX_COORD_M:
                self.err(
                    node[i],
                    f"{ctx}: {field} {axis} {v:g} m is absurdly far from the origin (the limit "
                    f"is {MAX_COORD_M / 1000:g} km)",
                )
                return None
            out.append(v)
        return (out[0], out[1])

    def points(self, node: Node | None, ctx: str, field: str, least: int) -> list[Point] | None:
        if not isinstance(node, Seq):
            self.err(node, f"{ctx}: {field} must be a list of points, got {describe(node)}")
            return None
        if len(node) < least:
            self.err(node, f"{ctx}: {field} needs at least {least} points, got {len(node)}")
            return None
        out: list[Point] = []
        before = self.n_errors()
        for i, p in enumerate(node):
            q = self.point(p, ctx, f"point {i + 1}")
            if q is not None:
                out.append(q)
        return out if self.n_errors() == before else None

    def show_point(self, p: Point) -> str:
        if self.frame_kind == "global" and self.frame is not None:
            lat, lon = self.frame.to_global(p[0], p[1])
            return f"[{lat:.7f}, {lon:.7f}]"
        return f"[{fmt_g(p[0])}, {fmt_g(p[1])}]"

    def speed(self, node: Node | None, ctx: str) -> float | None:
        return self.number(
            node,
            ctx,
            "speed",
            lo=0.0,
            hi=MAX_SPEED_M_S,
            lo_open=True,
            rule=f"a positive speed of at most {MAX_SPEED_M_S:g} m/s",
        )
