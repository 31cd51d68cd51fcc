"""Desired paths Omega(s) in the local NED plane, parametrised by arc length s.

Every path answers, at any s (a float or a numpy array):

* the point (x_p, y_p), m;
* the tangent angle phi_sf = atan2(y_p', x_p'), rad;
* the signed curvature K = d phi_sf / ds, 1/m (positive turns clockwise seen from above, i.e.
  from north towards east);
* dK/ds, 1/m^2;

and knows its ``length``. The Serret-Frenet error equations (eq. 4 of Liu et al. 2017) hold for
arc length (ERRATA: "These hold when s is arc length"); :class:`Parametric` converts its own
parameter to arc length with a quadrature table, so that ``s`` is arc length everywhere.

Outside [0, length] an open path continues along its end tangents as straight lines (K = 0),
so the guidance stays defined before the start and after the end. A closed path wraps s.

This module is pure: no I/O.
"""

from __future__ import annotations

import bisect
import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from .errors import PathError
from .records import new_record

ArrayLike = Any  # float or numpy array

# Gauss-Legendre nodes and weights on [0, 1] for the corner and arc-length quadratures.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


class PathSample(NamedTuple):
    """Geometry of a path at s: point, tangent angle, curvature and its derivative."""

    x: ArrayLike  # north (m)
    y: ArrayLike  # east (m)
    phi: ArrayLike  # tangent angle (rad)
    K: ArrayLike  # signed curvature (1/m)
    dK: ArrayLike  # dK/ds (1/m^2)


class Path(ABC):
    """A planar path parametrised by arc length."""

    length: float
    closed: bool = False

    @abstractmethod
    def _eval(self, s: ArrayLike) -> PathSample:
        """Geometry for s inside [0, length]."""

    def eval(self, s: ArrayLike) -> PathSample:
        """Geometry at s; beyond the ends an open path continues straight, a closed one wraps."""
        L = self.length
        if self.closed:
            return self._eval(np.mod(s, L) if isinstance(s, np.ndarray) else s % L)
        if isinstance(s, np.ndarray):
            if np.all((s >= 0.0) & (s <= L)):
                return self._eval(s)
            return self._eval_extended(s)
        if 0.0 <= s <= L:
            return self._eval(s)
        return self._eval_extended(np.asarray([s]), scalar=True)

    def _eval_extended(self, s: np.ndarray, scalar: bool = False) -> PathSample:
        L = self.length
        inside = np.clip(s, 0.0, L)
        base = self._eval(inside)
        over = s - inside
        x = base.x + over * np.cos(base.phi)
        y = base.y + over * np.sin(base.phi)
        outside = over != 0.0
        K = np.where(outside, 0.0, base.K)
        dK = np.where(outside, 0.0, base.dK)
        if scalar:
            return PathSample(
                float(x[0]), float(y[0]), float(base.phi[0]), float(K[0]), float(dK[0])
            )
        return PathSample(x, y, np.asarray(base.phi) + 0 * s, K, dK)

    def point(self, s: ArrayLike) -> tuple[ArrayLike, ArrayLike]:
        g = self.eval(s)
        return g.x, g.y

    def tangent(self, s: ArrayLike) -> ArrayLike:
        return self.eval(s).phi

    def curvature(self, s: ArrayLike) -> ArrayLike:
        return self.eval(s).K

    def dcurvature(self, s: ArrayLike) -> ArrayLike:
        return self.eval(s).dK

    def sample(self, n: int | None = None, spacing_m: float = 0.5) -> np.ndarray:
        """Points along the path, shape (n, 2), for plots and projection."""
        if n is None:
            n = int(min(max(self.length / spacing_m, 64), 200_000)) + 1
        s = np.linspace(0.0, self.length, n)
        g = self.eval(s)
        return np.column_stack([np.broadcast_to(g.x, s.shape), np.broadcast_to(g.y, s.shape)])

    def project(self, x: float, y: float) -> float:
        """Arc length of the point on the path nearest to (x, y).

        A coarse search over samples, then Newton iterations on (p(s) - q) . T(s) = 0, whose
        derivative is 1 - K (q - p) . N.
        """
        n = int(min(max(self.length / 0.5, 256), 200_000)) + 1
        s_grid = np.linspace(0.0, self.length, n)
        g = self.eval(s_grid)
        d2 = (g.x - x) ** 2 + (g.y - y) ** 2
        i = int(np.argmin(d2))
        step = self.length / (n - 1)
        lo, hi = max(s_grid[i] - step, 0.0), min(s_grid[i] + step, self.length)
        return self._refine_projection(x, y, float(s_grid[i]), lo, hi)

    def project_near(self, x: float, y: float, s_hint: float, window_m: float) -> float:
        """Arc length of the point nearest to (x, y) within ``[s_hint - w, s_hint + w]``.

        A local :meth:`project`: samples every 0.5 m (at least 64) over the window only, then
        the same Newton refinement on (p(s) - q) . T(s) = 0, kept inside the window. Cost grows
        with the window, not with the path, and a nearby leg wins over a closer point
        elsewhere (another line of a survey). An open path clips the window to [0, length];
        a closed one searches across s = 0 and returns s on the same lap as ``s_hint``.
        """
        w = max(0.0, float(window_m))
        L = self.length
        if self.closed and 2.0 * w >= L:
            return self.project(x, y)
        lo, hi = s_hint - w, s_hint + w
        if not self.closed:
            lo, hi = min(max(lo, 0.0), L), min(max(hi, 0.0), L)
        n = int(min(max((hi - lo) / 0.5, 64), 200_000)) + 1
        s_grid = np.linspace(lo, hi, n)
        g = self.eval(s_grid)
        d2 = (g.x - x) ** 2 + (g.y - y) ** 2
        i = int(np.argmin(d2))
        step = (hi - lo) / (n - 1)
        return self._refine_projection(
            x, y, float(s_grid[i]), max(s_grid[i] - step, lo), min(s_grid[i] + step, hi)
        )

    def _refine_projection(self, x: float, y: float, s: float, lo: float, hi: float) -> float:
        """Newton on f(s) = -(q - p(s)) . T(s), f' = 1 - K (q - p) . N, clamped to [lo, hi]."""
        for _ in range(20):
            p = self.eval(s)
            dx, dy = x - p.x, y - p.y
            c, sn = math.cos(p.phi), math.sin(p.phi)
            f = -(dx * c + dy * sn)
            fp = 1.0 - p.K * (-dx * sn + dy * c)
            if fp <= 1e-9:
                break
            s_new = min(max(s - f / fp, lo), hi)
            if abs(s_new - s) < 1e-12:
                return s_new
            s = s_new
        return s


class Line(Path):
    """Straight segment from p0 to p1 (m)."""

    def __init__(self, p0: Sequence[float], p1: Sequence[float]) -> None:
        self.p0 = (float(p0[0]), float(p0[1]))
        self.p1 = (float(p1[0]), float(p1[1]))
        dx, dy = self.p1[0] - self.p0[0], self.p1[1] - self.p0[1]
        self.length = math.hypot(dx, dy)
        if not self.length > 1e-6:
            raise PathError(f"line from {self.p0} to {self.p1} has zero length")
        self.phi = math.atan2(dy, dx)
        self._c, self._s = dx / self.length, dy / self.length

    def _eval(self, s: ArrayLike) -> PathSample:
        zero = 0.0 * s
        return new_record(
            PathSample,
            (self.p0[0] + self._c * s, self.p0[1] + self._s * s, self.phi + zero, zero, zero),
        )


class Arc(Path):
    """Circular arc about ``center`` (m) of ``radius`` (m).

    ``start_angle`` is the polar angle of the start point as seen from the centre, measured from
    north towards east (rad); ``sweep`` is the signed angle travelled: positive is clockwise on a
    north-up map (towards increasing polar angle), negative counter-clockwise. ``abs(sweep) =
    2 pi turns`` gives full circles; a single full turn is a closed path.
    """

    def __init__(
        self,
        center: Sequence[float],
        radius: float,
        start_angle: float,
        sweep: float,
        closed: bool | None = None,
    ) -> None:
        if not (radius > 1e-6 and math.isfinite(radius)):
            raise PathError(f"arc radius must be positive, got {radius}")
        if not (abs(sweep) > 1e-9 and math.isfinite(sweep)):
            raise PathError("arc sweep must be non-zero")
        self.center = (float(center[0]), float(center[1]))
        self.radius = float(radius)
        self.start_angle = float(start_angle)
        self.sweep = float(sweep)
        self.sign = 1.0 if sweep > 0 else -1.0
        self.length = self.radius * abs(self.sweep)
        full_turn = math.isclose(abs(sweep), 2 * math.pi, rel_tol=1e-12)
        self.closed = full_turn if closed is None else closed

    def _eval(self, s: ArrayLike) -> PathSample:
        a = self.start_angle + self.sign * s / self.radius
        if not isinstance(s, np.ndarray):
            phi = (a + self.sign * math.pi / 2 + math.pi) % (2 * math.pi) - math.pi
            return new_record(
                PathSample,
                (
                    self.center[0] + self.radius * math.cos(a),
                    self.center[1] + self.radius * math.sin(a),
                    phi,
                    self.sign / self.radius,
                    0.0,
                ),
            )
        c, sn = np.cos(a), np.sin(a)
        zero = 0.0 * s
        return PathSample(
            self.center[0] + self.radius * c,
            self.center[1] + self.radius * sn,
            np.mod(a + self.sign * math.pi / 2 + math.pi, 2 * math.pi) - math.pi,
            self.sign / self.radius + zero,
            zero,
        )


class SmoothCorner(Path):
    """A turn of angle ``turn`` (rad, signed) with continuous curvature and curvature rate.

    K(sigma) = (2 turn / L) sin^2(pi sigma / L), so K and dK/ds are zero at both ends and the
    corner joins straight legs with continuous tangent, curvature and dK/ds. The heading has the
    closed form phi(sigma) = phi0 + turn (sigma/L - sin(2 pi sigma / L) / (2 pi)); the position
    is its Gauss-Legendre quadrature. The tightest radius, at the apex, is L / (2 |turn|).
    """

    def __init__(self, start: Sequence[float], phi0: float, turn: float, length: float) -> None:
        self.start = (float(start[0]), float(start[1]))
        self.phi0 = float(phi0)
        self.turn = float(turn)
        self.length = float(length)

    @staticmethod
    def for_radius(turn: float, min_radius: float) -> tuple[float, float]:
        """Corner length and the distance d from each end to the vertex, for an apex radius.

        Returns
        -------
        (length, d): the curve length 2 |turn| R and the tangent distance, m.
        """
        length = 2.0 * abs(turn) * min_radius
        probe = SmoothCorner((0.0, 0.0), 0.0, turn, length)
        end = probe._eval(length)
        d = abs(end.y / math.sin(turn))
        return length, d

    def _heading(self, sig: ArrayLike) -> ArrayLike:
        L = self.length
        return self.phi0 + self.turn * (sig / L - np.sin(2 * math.pi * sig / L) / (2 * math.pi))

    def _eval(self, s: ArrayLike) -> PathSample:
        L = self.length
        sig = np.asarray(s, dtype=float)
        nodes = sig[..., None] * _GL_X  # quadrature nodes on [0, sigma]
        h = self._heading(nodes)
        x = self.start[0] + sig * np.sum(_GL_W * np.cos(h), axis=-1)
        y = self.start[1] + sig * np.sum(_GL_W * np.sin(h), axis=-1)
        arg = 2 * math.pi * sig / L
        phi = np.mod(self._heading(sig) + math.pi, 2 * math.pi) - math.pi
        K = (self.turn / L) * (1.0 - np.cos(arg))
        dK = (self.turn / L) * (2 * math.pi / L) * np.sin(arg)
        if sig.ndim == 0:
            return PathSample(float(x), float(y), float(phi), float(K), float(dK))
        return PathSample(x, y, phi, K, dK)


CurveFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


def _hermite(s: Any, s0: Any, s1: Any, t0: Any, t1: Any, m0: Any, m1: Any) -> Any:
    """Cubic Hermite t(s) on [s0, s1] from the end values t0, t1 and slopes m0, m1 (dt/ds), on
    floats or arrays alike (the same operations in the same order)."""
    h = s1 - s0
    x = (s - s0) / h
    x2 = x * x
    x3 = x2 * x
    return (
        (2 * x3 - 3 * x2 + 1) * t0
        + (x3 - 2 * x2 + x) * h * m0
        + (-2 * x3 + 3 * x2) * t1
        + (x3 - x2) * h * m1
    )


def _curvature(
    dx: Any, ddx: Any, dddx: Any, dy: Any, ddy: Any, dddy: Any, sqrt: Callable[[Any], Any]
) -> tuple[Any, Any]:
    """(K, dK/ds) of a plane curve from the derivatives of x(t), y(t): K = (x' y'' - y' x'') /
    |r'|^3 and its derivative along the arc, on floats (``math.sqrt``) or arrays
    (``np.sqrt``) alike."""
    sp2 = dx * dx + dy * dy
    sp = sqrt(sp2)
    cross = dx * ddy - dy * ddx
    K = cross / (sp2 * sp)
    dK = ((dx * dddy - dy * dddx) * sp2 - 3.0 * cross * (dx * ddx + dy * ddy)) / (sp2 * sp2 * sp2)
    return K, dK


class Parametric(Path):
    """A curve (x(t), y(t)), t in [t0, t1], re-parametrised by arc length.

    ``fx`` and ``fy`` map an array of t to the tuple (f, f', f'', f''') of the coordinate and its
    first three derivatives with respect to t (the mission loader builds them from expressions by
    symbolic differentiation).

    With r = (x, y), |r'| = ds/dt:

        phi = atan2(y', x'),   K = (x' y'' - y' x'') / |r'|^3
        dK/ds = [(x' y''' - y' x''') |r'|^2 - 3 (x' y'' - y' x'')(x' x'' + y' y'')] / |r'|^6

    The arc-length table s(t) uses 24-point Gauss-Legendre per interval. t(s) is the cubic
    Hermite interpolant of that table with the exact slopes dt/ds = 1/|r'(t)| at its nodes:
    one evaluation of the curve per query instead of a Newton iteration's several, and on a
    smooth curve an arc-length error far below 1e-9 m per m (tests/test_paths.py checks it).
    """

    def __init__(self, fx: CurveFn, fy: CurveFn, t0: float, t1: float, n_table: int = 1024) -> None:
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
            raise PathError(f"curve parameter range must be increasing, got [{t0}, {t1}]")
        self.fx, self.fy, self.t0, self.t1 = fx, fy, float(t0), float(t1)
        self._t = np.linspace(self.t0, self.t1, n_table + 1)
        seg = self._segment_lengths(self._t[:-1], self._t[1:])
        if not np.all(np.isfinite(seg)):
            raise PathError("curve is not finite over its parameter range")
        self._s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self._s[-1])
        if not self.length > 1e-6:
            raise PathError("curve has zero length")
        speed = self._speed(self._t)
        if np.min(speed) < 1e-9 * max(1.0, float(np.max(speed))):
            raise PathError("curve has a cusp or stops (|r'(t)| = 0): its tangent is undefined")
        self._dt_ds = 1.0 / speed  # slopes of t(s) at the table's nodes
        # the table as Python floats, for one s at a time (:meth:`_t_of_s_float`)
        self._s_list: list[float] = self._s.tolist()
        self._t_list: list[float] = self._t.tolist()
        self._dt_ds_list: list[float] = self._dt_ds.tolist()
        x0, y0 = fx(np.asarray([self.t0]))[0][0], fy(np.asarray([self.t0]))[0][0]
        x1, y1 = fx(np.asarray([self.t1]))[0][0], fy(np.asarray([self.t1]))[0][0]
        self.closed = bool(math.hypot(x1 - x0, y1 - y0) < 1e-9 * max(1.0, self.length))

    def _speed(self, t: np.ndarray) -> np.ndarray:
        _, dx, _, _ = self.fx(t)
        _, dy, _, _ = self.fy(t)
        return np.hypot(dx, dy)

    def _segment_lengths(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        nodes = a[..., None] + (b - a)[..., None] * _GL_X
        return (b - a) * np.sum(_GL_W * self._speed(nodes.ravel()).reshape(nodes.shape), axis=-1)

    def t_of_s(self, s: ArrayLike) -> np.ndarray:
        """The curve parameter at arc length s: cubic Hermite on the (s, t, dt/ds) table."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        k = np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, len(self._s) - 2)
        t = _hermite(s, self._s[k], self._s[k + 1], self._t[k], self._t[k + 1],
                     self._dt_ds[k], self._dt_ds[k + 1])  # fmt: skip
        return np.clip(t, self.t0, self.t1)

    def _t_of_s_float(self, s: float) -> float:
        """:meth:`t_of_s` of one float: the same operations in the same order on Python floats
        (bisect for searchsorted, min/max for clip), so the same bits, at a tenth of the cost of
        numpy on a 0-d array (a simulation evaluates the path several times a step)."""
        s = min(max(s, 0.0), self.length)
        s_tab, t_tab, slope = self._s_list, self._t_list, self._dt_ds_list
        k = min(max(bisect.bisect_right(s_tab, s) - 1, 0), len(s_tab) - 2)
        t = _hermite(s, s_tab[k], s_tab[k + 1], t_tab[k], t_tab[k + 1], slope[k], slope[k + 1])
        return min(max(t, self.t0), self.t1)

    def arc_length_to(self, t: ArrayLike) -> np.ndarray:
        """s(t) by quadrature from the nearest table node below t (for checks)."""
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, len(self._t) - 2)
        return self._s[k] + self._segment_lengths(self._t[k], t)

    def _eval(self, s: ArrayLike) -> PathSample:
        if isinstance(s, float | int):  # one s (a simulation step): floats but for fx, fy
            return self._eval_float(float(s))
        scalar = np.ndim(s) == 0
        t = np.atleast_1d(self.t_of_s(s))
        x, dx, ddx, dddx = self.fx(t)
        y, dy, ddy, dddy = self.fy(t)
        K, dK = _curvature(dx, ddx, dddx, dy, ddy, dddy, np.sqrt)
        phi = np.arctan2(dy, dx)
        if scalar:
            return PathSample(float(x[0]), float(y[0]), float(phi[0]), float(K[0]), float(dK[0]))
        return PathSample(x, y, phi, K, dK)

    def _eval_float(self, s: float) -> PathSample:
        """:meth:`_eval` of one float: fx, fy on a one-element array as there, the arithmetic
        after them on floats (the same operations in the same order; sqrt is correctly rounded
        either way) but for arctan2, left to numpy so that its bits are numpy's."""
        t = np.array([self._t_of_s_float(s)])
        xa, dxa, ddxa, dddxa = self.fx(t)
        ya, dya, ddya, dddya = self.fy(t)
        try:
            dx, ddx, dddx = float(dxa[0]), float(ddxa[0]), float(dddxa[0])
            dy, ddy, dddy = float(dya[0]), float(ddya[0]), float(dddya[0])
            x, y = float(xa[0]), float(ya[0])
        except (TypeError, IndexError):  # an fx or fy that gives a float for a constant
            return self._eval(np.asarray(s))
        K, dK = _curvature(dx, ddx, dddx, dy, ddy, dddy, math.sqrt)
        phi = float(np.arctan2(dya, dxa)[0])
        return new_record(PathSample, (x, y, phi, K, dK))


class Composite(Path):
    """Consecutive segments joined end to start, with arc length continuing across joins."""

    def __init__(self, segments: Sequence[Path], closed: bool | None = None) -> None:
        if not segments:
            raise PathError("a path needs at least one segment")
        self.segments = list(segments)
        self.starts = [0.0]
        for seg in self.segments:
            self.starts.append(self.starts[-1] + seg.length)
        self.length = self.starts[-1]
        if closed is None:
            a = self.segments[0].eval(0.0)
            b = self.segments[-1].eval(self.segments[-1].length)
            closed = math.hypot(a.x - b.x, a.y - b.y) < 1e-6
        self.closed = closed

    def _index(self, s: float) -> int:
        return min(max(bisect.bisect_right(self.starts, s) - 1, 0), len(self.segments) - 1)

    def _eval(self, s: ArrayLike) -> PathSample:
        if not isinstance(s, np.ndarray):
            i = self._index(s)
            return self.segments[i]._eval(s - self.starts[i])
        idx = np.clip(np.searchsorted(self.starts, s, side="right") - 1, 0, len(self.segments) - 1)
        out = {k: np.empty_like(s, dtype=float) for k in ("x", "y", "phi", "K", "dK")}
        for i in np.unique(idx):
            mask = idx == i
            g = self.segments[i]._eval(s[mask] - self.starts[i])
            for k in out:
                out[k][mask] = getattr(g, k)
        return PathSample(**out)

    def segment_at(self, s: float) -> tuple[int, float]:
        """Index of the segment holding s and the local arc length within it."""
        i = self._index(s)
        return i, s - self.starts[i]


def polyline(
    points: Sequence[Sequence[float]], corner_radius: float | Sequence[float]
) -> Composite:
    """Straight legs through waypoints, each corner rounded by a :class:`SmoothCorner`.

    ``corner_radius`` is the tightest turning radius at a corner's apex (m): one for all
    corners, or one per interior waypoint; 0 leaves that corner sharp. Collinear waypoints need
    no corner. A radius too large for the legs beside a corner raises :class:`PathError`.
    """
    pts = [(float(p[0]), float(p[1])) for p in points]
    if len(pts) < 2:
        raise PathError("a waypoint route needs at least two points")
    if isinstance(corner_radius, int | float):
        radii = [float(corner_radius)] * (len(pts) - 2)
    else:
        radii = [float(r) for r in corner_radius]
        if len(radii) != len(pts) - 2:
            raise PathError(f"{len(pts) - 2} corners need as many radii, got {len(radii)}")
    for r in radii:
        if not (r >= 0 and math.isfinite(r)):
            raise PathError(f"corner radius must be >= 0, got {r}")
    for i in range(len(pts) - 1):
        if math.dist(pts[i], pts[i + 1]) < 1e-6:
            raise PathError(f"waypoints {i + 1} and {i + 2} coincide: zero-length leg")
    headings = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in itertools.pairwise(pts)]
    # Per interior vertex: turn angle, corner length and tangent distance.
    corners: list[tuple[float, float, float] | None] = [None]
    for i in range(1, len(pts) - 1):
        turn = (headings[i] - headings[i - 1] + math.pi) % (2 * math.pi) - math.pi
        if abs(turn) < 1e-9 or radii[i - 1] == 0.0:
            corners.append(None)
            continue
        if abs(turn) > math.pi - 1e-3:
            raise PathError(f"waypoint {i + 1} reverses the route (turn of 180 degrees)")
        length, d = SmoothCorner.for_radius(turn, radii[i - 1])
        corners.append((turn, length, d))
    corners.append(None)
    for i in range(len(pts) - 1):
        need = sum(c[2] for c in (corners[i], corners[i + 1]) if c is not None)
        have = math.dist(pts[i], pts[i + 1])
        if need > have + 1e-9:
            worst = max(radii[j - 1] for j in (i, i + 1) if 0 < j <= len(radii))
            raise PathError(
                f"corner radius {worst:g} m is too large for the leg from waypoint "
                f"{i + 1} to {i + 2}: the corners need {need:.2f} m of its {have:.2f} m"
            )
    segments: list[Path] = []
    cursor = pts[0]
    for i in range(len(pts) - 1):
        c_end = corners[i + 1]
        d_end = c_end[2] if c_end is not None else 0.0
        ux, uy = math.cos(headings[i]), math.sin(headings[i])
        end = (pts[i + 1][0] - d_end * ux, pts[i + 1][1] - d_end * uy)
        if math.dist(cursor, end) > 1e-6:
            segments.append(Line(cursor, end))
        if c_end is not None:
            turn, length, _ = c_end
            corner = SmoothCorner(end, headings[i], turn, length)
            segments.append(corner)
            tail = corner._eval(length)
            cursor = (tail.x, tail.y)
        else:
            cursor = end
    return Composite(segments, closed=False)


def circle(
    center: Sequence[float],
    radius: float,
    turns: float = 1.0,
    clockwise: bool = True,
    start_angle: float = 0.0,
) -> Arc:
    """A circle (or several turns) as an :class:`Arc`; one full turn is closed."""
    sweep = 2 * math.pi * turns * (1.0 if clockwise else -1.0)
    return Arc(center, radius, start_angle, sweep)
