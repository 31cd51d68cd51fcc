"""Local NED metres around an origin <-> WGS-84 latitude/longitude, with pymap3d.

The local frame of a mission is the tangent plane at ``origin`` (x north, y east, metres), the
frame of MAVLink's LOCAL_NED. A point of the sea surface (height 0 on the ellipsoid) maps to
its north/east coordinates in that plane (pymap3d ``geodetic2ned``); the inverse finds the
surface point whose north/east coordinates are (x, y): the plane lies above the curved surface
by about d^2 / (2 R) (7.8 m at 10 km), so the down coordinate is solved for by fixed-point
iteration on

    (lat, lon, h) = ned2geodetic(x, y, z_k),   z_{k+1} = z_k + h,

which converges to h = 0 in two or three steps (the correction shrinks by a factor d/R each time).
The round trip is exact to well below a millimetre at 10 km; against a geodesic reference
(Vincenty) the plane's distances differ by d^3 / (6 R^2), 4 mm at 10 km.

Far from the origin the plane means nothing (it folds back beyond a quarter of the globe: a
point 15,800 km away lies 3,900 km from the origin in it), so a distance to report is the
great-circle (geodesic) one, :func:`great_circle_m`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pymap3d
import pymap3d.vincenty

from ..errors import MissionError

MAX_LOCAL_M = 200_000.0  # the tangent plane is not used beyond 200 km of its origin
WGS84_A = 6378137.0  # semi-major axis (m), pymap3d's "wgs84"
WGS84_B = 6356752.31424518  # semi-minor axis (m), idem

ArrayLike = Any  # float or numpy array


@dataclass(frozen=True)
class LocalFrame:
    """The tangent-plane frame at ``(lat0_deg, lon0_deg)`` on the WGS-84 surface."""

    lat0_deg: float
    lon0_deg: float

    def __post_init__(self) -> None:
        if not (-90.0 < self.lat0_deg < 90.0):
            raise MissionError(f"origin latitude {self.lat0_deg} is out of range (-90, 90)")
        if not (-180.0 <= self.lon0_deg <= 180.0):
            raise MissionError(f"origin longitude {self.lon0_deg} is out of range [-180, 180]")

    def to_local(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[ArrayLike, ArrayLike]:
        """(x north, y east) in metres of surface points given in degrees.

        One point given as floats (every GLOBAL_POSITION_INT) takes :meth:`_to_local_scalar`,
        pymap3d's own arithmetic in ``math`` with the origin's terms computed once; arrays go
        through pymap3d.
        """
        if type(lat_deg) is float and type(lon_deg) is float:
            return self._to_local_scalar(lat_deg, lon_deg)
        n, e, _ = pymap3d.geodetic2ned(
            lat_deg, lon_deg, 0.0, self.lat0_deg, self.lon0_deg, 0.0, deg=True
        )
        return _out(n), _out(e)

    def _to_local_scalar(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """pymap3d ``geodetic2ned(lat, lon, 0, lat0, lon0, 0)`` for one point, in ``math``.

        The same operations in the same order (geodetic2ecef of both points, their difference
        turned by uvw2enu), so the result is pymap3d's to the last bits of float rounding
        (numpy's and the C library's sin/cos may differ by an ulp); about 6x faster.
        """
        x0, y0, z0, sin_lat0, cos_lat0, sin_lon0, cos_lon0 = self._origin_terms
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        x, y, z = _geodetic2ecef(lat, lon)
        u, v, w = x - x0, y - y0, z - z0
        t = cos_lon0 * u + sin_lon0 * v
        east = -sin_lon0 * u + cos_lon0 * v
        north = -sin_lat0 * t + cos_lat0 * w
        return north, east

    @functools.cached_property
    def _origin_terms(self) -> tuple[float, float, float, float, float, float, float]:
        """The origin's ECEF point and the sines and cosines of its latitude and longitude."""
        lat0, lon0 = math.radians(self.lat0_deg), math.radians(self.lon0_deg)
        return (
            *_geodetic2ecef(lat0, lon0),
            math.sin(lat0),
            math.cos(lat0),
            math.sin(lon0),
            math.cos(lon0),
        )

    def to_global(self, x: ArrayLike, y: ArrayLike) -> tuple[ArrayLike, ArrayLike]:
        """(lat, lon) in degrees of the surface points at local (x north, y east) metres."""
        x_arr = np.asarray(x, dtype=float)
        y_arr = np.asarray(y, dtype=float)
        down = (x_arr * x_arr + y_arr * y_arr) / (2.0 * 6_371_000.0)  # first guess: sphere
        for _ in range(4):
            lat, lon, h = pymap3d.ned2geodetic(
                x_arr, y_arr, down, self.lat0_deg, self.lon0_deg, 0.0, deg=True
            )
            down = down + np.asarray(h)
        lon = (np.asarray(lon) + 180.0) % 360.0 - 180.0
        return _out(lat), _out(lon)


def _geodetic2ecef(lat: float, lon: float) -> tuple[float, float, float]:
    """pymap3d's ``geodetic2ecef`` on WGS-84 at height 0, radians in, in ``math``."""
    cos_lat, sin_lat = math.cos(lat), math.sin(lat)
    n = WGS84_A**2 / math.hypot(WGS84_A * cos_lat, WGS84_B * sin_lat)
    return (
        (n + 0.0) * cos_lat * math.cos(lon),
        (n + 0.0) * cos_lat * math.sin(lon),
        (n * (WGS84_B / WGS84_A) ** 2 + 0.0) * sin_lat,
    )


def great_circle_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """The geodesic distance on the WGS-84 ellipsoid between two surface points (m).

    Vincenty's inverse formula (pymap3d ``vincenty.vdist``); for nearly antipodal points, where
    it may not converge, the haversine distance on the mean sphere (R = 6 371 km).
    """
    d = float(np.asarray(pymap3d.vincenty.vdist(lat1_deg, lon1_deg, lat2_deg, lon2_deg)[0]))
    if math.isfinite(d):
        return d
    p1, p2 = math.radians(lat1_deg), math.radians(lat2_deg)
    a = (
        math.sin((p2 - p1) / 2) ** 2
        + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2_deg - lon1_deg) / 2) ** 2
    )
    return 2.0 * 6_371_000.0 * math.asin(min(1.0, math.sqrt(a)))


def _out(v: Any) -> ArrayLike:
    arr = np.asarray(v, dtype=float)
    return float(arr) if arr.ndim == 0 else arr
