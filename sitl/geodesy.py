"""The boat's latitude and longitude: pymap3d on floats, one point a tick.

pymap3d computes with numpy when numpy can be imported, and with the standard library's
``math`` when it cannot (``pymap3d/mathfun.py``, and the ``except NameError`` branches of
``pymap3d.ecef``). For one point its numpy path is dominated by array overhead (0-d arrays,
three ``numpy.isclose``, boolean indexing): about 80 us for ``ned2geodetic``, against 8 us for
its ``math`` path, and usv-sitl converts a position at 40 Hz (GLOBAL_POSITION_INT at the rate a
50 Hz companion is granted), where it was 40 % of the SITL's instructions.

So :func:`pymap3d_on_floats` loads a private second copy of pymap3d with numpy hidden while it
is imported: pymap3d's own code, on Python floats. The numbers are pymap3d's formulas in the
same order; numpy's and the C library's ``sin``/``atan``/``hypot`` may differ in the last bit,
so a float may differ by an ulp (1e-14 deg), which moves a degE7 integer only if it lies
within 1e-7 of a rounding boundary: in 200 000 random points within 5 km of five origins not
one lat or lon in degE7 differed, nor in the 18 000 within 10 km of six origins that
tests/test_sitl_geodesy.py checks.

The :class:`NedToLatLon` converter then does what ``ned2geodetic(n, e, 0, lat0, lon0, 0)`` does
(``enu2ecef``: the origin's ECEF point plus ``enu2uvw`` of the offset; then
``ecef2geodetic``) with the origin's point and the ellipsoid made once.
"""

from __future__ import annotations

import functools
import importlib.util
import sys
from types import ModuleType

_PRIVATE = "sitl._pymap3d_on_floats"


@functools.cache
def pymap3d_on_floats() -> ModuleType:
    """pymap3d, loaded again under a private name with ``import numpy`` failing meanwhile.

    Nothing else sees it: the real ``pymap3d`` and ``numpy`` modules stay as they are, and any
    other module first imported meanwhile (a half import that found numpy missing) is dropped
    from ``sys.modules`` again, so a later import makes it afresh. It is loaded (17 ms) when
    this module is imported, i.e. at start-up before any thread of the program exists, so no
    other thread can import numpy in the moment it is hidden.
    """
    found = importlib.util.find_spec("pymap3d")
    if found is None or found.origin is None or found.submodule_search_locations is None:
        raise ImportError("pymap3d is not installed")
    spec = importlib.util.spec_from_file_location(
        _PRIVATE, found.origin, submodule_search_locations=list(found.submodule_search_locations)
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    # pymap3d's dependencies (logging, datetime, dateutil, ...) loaded the ordinary way first:
    # imported only while numpy is hidden they would be dropped below, and a later import
    # would make a second logging, threading, typing... beside the copy pymap3d holds
    importlib.import_module("pymap3d")
    before = set(sys.modules)
    had_numpy, numpy = "numpy" in sys.modules, sys.modules.get("numpy")
    sys.modules[_PRIVATE] = module
    sys.modules["numpy"] = None  # type: ignore[assignment]  # import numpy -> ImportError
    try:
        spec.loader.exec_module(module)
    finally:
        if had_numpy:
            sys.modules["numpy"] = numpy  # type: ignore[assignment]
        else:
            del sys.modules["numpy"]
        for name in set(sys.modules) - before:
            if name != _PRIVATE and not name.startswith(_PRIVATE + "."):
                del sys.modules[name]
    if hasattr(module.ecef, "asarray"):
        raise ImportError("pymap3d found numpy although it was hidden")
    return module


def _float_path_or_pymap3d() -> ModuleType:
    """The float copy, or the ordinary pymap3d (numpy path, same formulas) where a pymap3d
    release cannot be loaded that way: slower, never a SITL that does not start."""
    try:
        return pymap3d_on_floats()
    except ImportError:
        import pymap3d

        return pymap3d


_PYMAP3D = _float_path_or_pymap3d()  # now, at import (see pymap3d_on_floats' docstring)


class NedToLatLon:
    """Local NED (m) around ``(lat0_deg, lon0_deg)`` at height 0 -> (lat, lon) in degE7.

    pymap3d ``ned2geodetic(north, east, 0, lat0, lon0, 0)`` on floats, rounded as
    GLOBAL_POSITION_INT and GPS_RAW_INT carry it (``round(deg * 1e7)``).
    """

    def __init__(self, lat0_deg: float, lon0_deg: float) -> None:
        self._pm = _PYMAP3D
        self._lat0, self._lon0 = float(lat0_deg), float(lon0_deg)
        self._ell = self._pm.Ellipsoid.from_name("wgs84")
        self._origin = self._pm.geodetic2ecef(self._lat0, self._lon0, 0.0, self._ell)

    def e7(self, north: float, east: float) -> tuple[int, int]:
        x0, y0, z0 = self._origin
        u, v, w = self._pm.enu2uvw(float(east), float(north), -0.0, self._lat0, self._lon0)
        lat, lon, _ = self._pm.ecef2geodetic(x0 + u, y0 + v, z0 + w, self._ell)
        return round(float(lat) * 1e7), round(float(lon) * 1e7)
