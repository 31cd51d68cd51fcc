"""A loopback rig for daemon tests: usv-sitl, the relay, ``usv-companion run``, ground truth.

    with companion_rig(MISSION, "--output", "manual-rc") as rig:
        rig.wait_engaged()
        truth = rig.truth()          # from the SITL's own telemetry, through the relay

The daemon talks ``udpout`` to the relay; the SITL's ``--out`` goes to the relay's other port
(:mod:`tests.support.mavrelay`). Errors are measured from what the SITL sent, never from the
daemon's belief: position from GLOBAL_POSITION_INT (converted with the mission's origin),
heading from ATTITUDE, and the cross-track error is the signed distance to the path at the
boat's projection onto it.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tests.support.daemon_proc import DaemonProcess, run_daemon
from tests.support.mavrelay import MavRelay
from tests.support.sitl_proc import SitlProcess, run_sitl
from usv_companion.mission.geodesy import LocalFrame
from usv_companion.mission.loader import load_mission
from usv_companion.mission.model import Mission

REPO = Path(__file__).resolve().parents[2]
CASE1 = REPO / "missions" / "paper-case1-circle.yaml"
CASE2 = REPO / "missions" / "paper-case2-line.yaml"


@dataclass
class Truth:
    """The SITL's telemetry as arrays: relay arrival time (s), local NED pose, speed, y_e."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    y_e: np.ndarray  # signed cross-track error at the projection onto the path (m)


@dataclass
class Rig:
    mission: Mission
    relay: MavRelay
    daemon: DaemonProcess
    sitl: SitlProcess
    t_engaged: float | None = None

    def wait_engaged(self, timeout: float = 30.0) -> float:
        """When the first set-point of the daemon passed the relay, after it logged ENGAGED."""
        t_log, _ = self.daemon.wait_for_line("-> ENGAGED", timeout)
        seen = self.relay.wait_for(
            "to_vehicle",
            lambda m: (
                m.get_type()
                in ("RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL", "SET_POSITION_TARGET_LOCAL_NED")
            ),
            timeout=5.0,
            after=t_log - 1.0,
            what="set-point",
        )
        self.t_engaged = seen.t
        return seen.t

    def wait_until(self, t: float, timeout: float = 120.0) -> None:
        """Block until the SITL's telemetry reaches relay time ``t`` (an event, not a sleep)."""
        self.relay.wait_for(
            "from_vehicle",
            lambda m: m.get_type() == "GLOBAL_POSITION_INT",
            timeout=timeout,
            after=t,
            what="telemetry",
        )

    def truth(self, after: float = 0.0) -> Truth:
        gpi = self.relay.messages("from_vehicle", "GLOBAL_POSITION_INT", after)
        return truth_of(self.mission, gpi)


def truth_of(mission: Mission, gpi: Sequence[Any]) -> Truth:
    """Ground truth from the vehicle's GLOBAL_POSITION_INT messages (each with ``.t``, ``.msg``):
    the relay's record here, the in-process SITL's in :mod:`tests.support.fake_sitl`."""
    frame = LocalFrame(*(mission.origin or (0.0, 0.0)))
    t = np.array([s.t for s in gpi])
    lat = np.array([s.msg.lat * 1e-7 for s in gpi])
    lon = np.array([s.msg.lon * 1e-7 for s in gpi])
    x, y = frame.to_local(lat, lon)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    y = np.atleast_1d(np.asarray(y, dtype=float))
    y_e = np.array([cross_track(mission, a, b) for a, b in zip(x, y, strict=True)])
    return Truth(t, x, y, y_e)


def cross_track(mission: Mission, x: float, y: float) -> float:
    """Signed distance from (x, y) to the path at its projection (m), as y_e of eq. (3)."""
    path = mission.path
    s = path.project(x, y)
    g = path.eval(s)
    return -math.sin(g.phi) * (x - g.x) + math.cos(g.phi) * (y - g.y)


def initial_arg(mission: Mission) -> list[str]:
    st = mission.initial
    if st is None:
        return []
    # one token with '=': a value starting with '-' would look like an option to argparse
    return [f"--initial={st.x},{st.y},{math.degrees(st.psi)},{st.u},{st.v},{math.degrees(st.r)}"]


@contextlib.contextmanager
def companion_rig(
    mission_file: Path | str,
    *daemon_args: str,
    sitl_args: tuple[str, ...] = (),
    vessel: str | None = None,
    udpin: bool = False,
) -> Iterator[Rig]:
    """Relay, daemon and SITL for one test; everything is stopped on exit.

    ``udpin``: the daemon listens (``udpin:127.0.0.1:0``, as on a boat behind a router) and the
    relay sends to the port the daemon logs; otherwise it sends to the relay (``udpout``).
    """
    mission = load_mission(mission_file)
    vessel_name = vessel or mission.vessel or "cybership2-paper"
    origin = mission.origin or (0.0, 0.0)
    with MavRelay() as relay:
        connect = "udpin:127.0.0.1:0" if udpin else f"udpout:127.0.0.1:{relay.daemon_port}"
        with run_daemon(
            "--connect",
            connect,
            "--mission",
            str(mission_file),
            "--vessel",
            vessel_name,
            *daemon_args,
        ) as daemon:
            if udpin:
                _, line = daemon.wait_for_line("link: local address", timeout=15.0)
                relay.daemon_addr = ("127.0.0.1", int(line.rsplit(":", 1)[1]))
            with run_sitl(
                "--origin",
                f"{origin[0]},{origin[1]}",
                *initial_arg(mission),
                *sitl_args,
                outs=[relay.sitl_port],
                vessel=vessel_name,
            ) as sitl:
                yield Rig(mission, relay, daemon, sitl)
