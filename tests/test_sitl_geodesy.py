"""usv-sitl's lat/lon: pymap3d's numbers, one conversion per tick, shared, following the boat.

:mod:`sitl.geodesy` runs pymap3d on floats (its numpy-free path); its degE7 integers are
checked against pymap3d's usual (numpy) ``ned2geodetic``. The server is built in this process
as ``usv-sitl`` builds it and ticked by hand; the messages are the ones its streams would send
that tick (``Streams.build``), compared with ``ned2geodetic`` of the tick's measured position.
"""

from __future__ import annotations

import contextlib
import random
import socket
import subprocess
import sys
from collections.abc import Iterator

import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.cli import build_parser, build_server
from sitl.geodesy import NedToLatLon, pymap3d_on_floats
from sitl.server import Server

ORIGIN = (63.4389, 10.3990)


@contextlib.contextmanager
def server(*extra: str) -> Iterator[Server]:
    """A usv-sitl server streaming to a UDP socket of ours on 127.0.0.1 (nobody reads it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        argv = ["--origin", f"{ORIGIN[0]},{ORIGIN[1]}", "--out",
                f"udp:127.0.0.1:{sink.getsockname()[1]}", *extra]  # fmt: skip
        srv = build_server(build_parser().parse_args(argv))
        try:
            yield srv
        finally:
            srv.close()


def ned2geodetic_e7(north: float, east: float, lat0: float, lon0: float) -> tuple[int, int]:
    lat, lon, _ = pymap3d.ned2geodetic(north, east, 0.0, lat0, lon0, 0.0)
    return round(float(lat) * 1e7), round(float(lon) * 1e7)


@pytest.mark.parametrize(
    "origin",
    [ORIGIN, (-35.363262, 149.165237), (0.0, 0.0), (0.001, 179.999), (-60.0, -170.0), (85.0, 3.0)],
)
def test_degE7_on_floats_are_pymap3d_ned2geodetic_s_within_10_km(origin) -> None:
    rng = random.Random(f"{origin}")
    to_e7 = NedToLatLon(*origin).e7
    points = [(rng.uniform(-1e4, 1e4), rng.uniform(-1e4, 1e4)) for _ in range(3000)]
    points += [(0.0, 0.0), (0.0, 5.0), (-5.0, 0.0), (1e-9, -1e-9)]
    mismatches = [p for p in points if to_e7(*p) != ned2geodetic_e7(*p, *origin)]
    assert mismatches == []


def test_the_float_copy_of_pymap3d_leaves_numpy_and_pymap3d_alone() -> None:
    import numpy

    pm = pymap3d_on_floats()
    assert pm is not pymap3d and not hasattr(pm.ecef, "asarray")  # its math path
    assert sys.modules["numpy"] is numpy and sys.modules["pymap3d"] is pymap3d
    assert pymap3d.ecef.asarray is numpy.asarray  # the real one still runs on numpy
    assert isinstance(pm.ned2geodetic(1.0, 2.0, 0.0, *ORIGIN, 0.0)[0], float)


def test_the_float_copy_imported_first_leaves_one_copy_of_each_module_it_uses() -> None:
    """Imported before logging, threading, ... (a script's first import), the private copy's
    modules use the ones everybody else then imports, not copies dropped from sys.modules."""
    probe = (
        "import sys, types, sitl.geodesy\n"
        "import logging, threading, datetime, typing, dataclasses\n"
        "bad = sorted({(n, v.__name__) for n, m in list(sys.modules.items())\n"
        "    if n.startswith('sitl._pymap3d_on_floats') for v in vars(m).values()\n"
        "    if isinstance(v, types.ModuleType) and not v.__name__.startswith('sitl.')\n"
        "    and sys.modules.get(v.__name__, v) is not v})\n"
        "print(bad)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stdout.strip() == "[]", done.stdout


def reference_e7(srv: Server) -> tuple[int, int]:
    """pymap3d ned2geodetic of the tick's measured position, in degE7."""
    return ned2geodetic_e7(srv.meas.north, srv.meas.east, *ORIGIN)


@pytest.mark.parametrize(
    "extra",
    [
        ("--initial=0,0,30,1.5,0,4",),  # turning at 1.5 m/s: a new position every tick
        ("--initial=3,-2,0,0,0,0", "--noise", "0.5"),  # at rest, a new noise draw every tick
    ],
)
def test_gps_raw_int_and_global_position_int_of_a_tick_agree_and_follow_the_boat(extra) -> None:
    with server(*extra) as srv:
        seen = set()
        for _ in range(100):
            srv.tick()
            gpi = srv.streams.build(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
            gps = srv.streams.build(mav.MAVLINK_MSG_ID_GPS_RAW_INT)
            assert (gpi.lat, gpi.lon) == (gps.lat, gps.lon) == reference_e7(srv)
            seen.add((gpi.lat, gpi.lon))
        assert len(seen) > 90  # the position was converted afresh as the boat moved


def test_the_position_is_converted_again_when_the_boat_comes_back_after_moving() -> None:
    with server("--initial=0,0,0,1,0,0") as srv:
        srv.tick()
        first = srv.streams.build(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
        start = srv.world.state
        for _ in range(50):
            srv.tick()
        moved = srv.streams.build(mav.MAVLINK_MSG_ID_GPS_RAW_INT)
        assert (moved.lat, moved.lon) == reference_e7(srv) != (first.lat, first.lon)
        srv.world.state = start  # put the boat back where it was
        srv.meas = srv.world.measure()
        back = srv.streams.build(mav.MAVLINK_MSG_ID_GPS_RAW_INT)
        assert (back.lat, back.lon) == reference_e7(srv) == (first.lat, first.lon)


def test_a_pymap3d_that_cannot_be_loaded_on_floats_falls_back_to_its_numpy_path(
    monkeypatch,
) -> None:
    import sitl.geodesy as geodesy

    def refuse() -> None:
        raise ImportError("pymap3d found numpy although it was hidden")

    monkeypatch.setattr(geodesy, "pymap3d_on_floats", refuse)
    assert geodesy._float_path_or_pymap3d() is pymap3d
    monkeypatch.setattr(geodesy, "_PYMAP3D", pymap3d)
    rng = random.Random(7)
    points = [(rng.uniform(-5e3, 5e3), rng.uniform(-5e3, 5e3)) for _ in range(200)]
    on_numpy = NedToLatLon(*ORIGIN)
    assert [on_numpy.e7(*p) for p in points] == [ned2geodetic_e7(*p, *ORIGIN) for p in points]
