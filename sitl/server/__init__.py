"""The MAVLink endpoint of usv-sitl, in rooms of one idea each (read them in this order):

* :mod:`~sitl.server.transport`: one UDP socket per ``--out`` address, the parser and encoder of
  each link, MAVLink 2 signing, and the drop / latency impairments;
* :mod:`~sitl.server.loop`: :class:`Server`, the select loop and its ticks, the routing of each
  message to the room that answers it, and the count of bad input;
* :mod:`~sitl.server.streams`: what is streamed, at which intervals (SET_MESSAGE_INTERVAL,
  REQUEST_DATA_STREAM), the message builders, and STATUSTEXT;
* :mod:`~sitl.server.commands`: COMMAND_LONG / COMMAND_INT, SET_MODE, RC override,
  MANUAL_CONTROL, and the GUIDED targets;
* :mod:`~sitl.server.params`: the PARAM protocol (and the MAVFTP NAK that sends GCSs to it);
* :mod:`~sitl.server.missions`: the mission protocol (sans-IO; the loop drives it).

What the rest of the project imports is re-exported here.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from sitl.server.loop import Server, SimConfig, print_ready
from sitl.server.streams import DEFAULT_INTERVALS_S, ON_REQUEST, STREAM_GROUPS
from sitl.server.transport import COMPID, SYSID, Link, parse_out

__all__ = [
    "COMPID",
    "DEFAULT_INTERVALS_S",
    "ON_REQUEST",
    "STREAM_GROUPS",
    "SYSID",
    "Link",
    "Server",
    "SimConfig",
    "parse_out",
    "print_ready",
]
