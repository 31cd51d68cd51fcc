"""The parameter protocol of usv-sitl (and the MAVFTP refusal that sends GCSs to it).

PARAM_REQUEST_LIST (streamed over the next ticks, ``PARAMS_PER_TICK`` a tick), PARAM_REQUEST_READ
(by name or index), PARAM_SET (answered with PARAM_VALUE; out of range / read-only / non-finite
values are refused with a STATUSTEXT and the unchanged value). The GCS sysid parameter is
``MAV_GCS_SYSID`` as in current ArduPilot (``libraries/GCS_MAVLink/GCS.cpp``: the ``MAV``
group's ``_GCS_SYSID``, default 255, with ``MAV_GCS_SYSID_HI``); ArduPilot 4.6 and older call it
``SYSID_MYGCS``, which this SITL does not answer to (clients should try both). MAVFTP requests
get a NAK so ground stations fall back to the parameter protocol.

The values, ranges and run-time hooks live in :class:`~sitl.autopilot.ParamStore`.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.autopilot import ParamError

if TYPE_CHECKING:
    from sitl.server.loop import Server
    from sitl.server.transport import Link

MSG = mavlink

PARAMS_PER_TICK = 20  # PARAM_VALUEs sent per tick while answering PARAM_REQUEST_LIST

FTP_OPCODE_ACK = 128
FTP_OPCODE_NAK = 129
FTP_ERR_FAIL = 1
FTP_ERR_FILE_NOT_FOUND = 10


class ParamProtocol:
    """PARAM_* handlers, and each link's queue of names still to send for a request list."""

    def __init__(self, vehicle: Server) -> None:
        self.vehicle = vehicle
        self.queues: dict[Link, list[str]] = {link: [] for link in vehicle.links}

    def handlers(self) -> dict[str, Callable[[Link, Any], None]]:
        return {
            "PARAM_REQUEST_LIST": self.on_request_list,
            "PARAM_REQUEST_READ": self.on_request_read,
            "PARAM_SET": self.on_set,
            "FILE_TRANSFER_PROTOCOL": self.on_ftp,
        }

    def param_value(self, name: str) -> Any:
        """PARAM_VALUE for ``name``; an integer one is INT8, INT16 or INT32 by its range."""
        params = self.vehicle.params
        spec = params.spec(name)
        if spec.is_int:
            small = spec.low >= -128 and spec.high <= 127
            ptype = MSG.MAV_PARAM_TYPE_INT8 if small else MSG.MAV_PARAM_TYPE_INT16
            if spec.high > 32767 or spec.low < -32768:
                ptype = MSG.MAV_PARAM_TYPE_INT32
        else:
            ptype = MSG.MAV_PARAM_TYPE_REAL32
        names = params.names()
        return mavlink.MAVLink_param_value_message(
            name.encode("ascii"), params[name], ptype, len(names), params.index(name)
        )

    # --- the list, a few each tick -------------------------------------------------------------

    def on_request_list(self, link: Link, msg: Any) -> None:
        self.queues[link] = self.vehicle.params.names()

    def send_queued(self, link: Link) -> None:
        queue = self.queues[link]
        for _ in range(min(PARAMS_PER_TICK, len(queue))):
            self.vehicle.send(link, self.param_value(queue.pop(0)))

    # --- one parameter -------------------------------------------------------------------------

    def on_request_read(self, link: Link, msg: Any) -> None:
        v = self.vehicle
        names = v.params.names()
        if msg.param_index >= 0:
            if msg.param_index >= len(names):
                v.count("PARAM_REQUEST_READ: index out of range")
                return
            name = names[msg.param_index]
        else:
            name = _param_name(msg.param_id)
            if name not in v.params:
                v.count(f"PARAM_REQUEST_READ: unknown parameter {name!r}")
                return
        v.send(link, self.param_value(name))

    def on_set(self, link: Link, msg: Any) -> None:
        v = self.vehicle
        name = _param_name(msg.param_id)
        if name not in v.params:
            v.count(f"PARAM_SET: unknown parameter {name!r}")
            return
        try:
            v.params.set(name, float(msg.param_value))
        except ParamError as exc:
            v.count(f"PARAM_SET: {exc}")
            v.statustext(MSG.MAV_SEVERITY_WARNING, f"Param write denied ({name})")
        # answered with the value in force (new, or unchanged when refused) to every link
        v.broadcast(lambda: self.param_value(name))

    # --- MAVFTP --------------------------------------------------------------------------------

    def on_ftp(self, link: Link, msg: Any) -> None:
        """MAVFTP: NAK everything (TerminateSession/ResetSessions: ACK), so GCSs use PARAM_*."""
        payload = bytes(msg.payload)
        seq, session, opcode = struct.unpack_from("<HBB", payload)
        if opcode in (1, 2):  # TerminateSession, ResetSessions
            reply = struct.pack(
                "<HBBBBBBI", (seq + 1) & 0xFFFF, session, FTP_OPCODE_ACK, 0, opcode, 0, 0, 0
            )
        else:
            err = FTP_ERR_FILE_NOT_FOUND if opcode in (3, 4, 6, 7, 8) else FTP_ERR_FAIL
            reply = struct.pack(
                "<HBBBBBBIB", (seq + 1) & 0xFFFF, session, FTP_OPCODE_NAK, 1, opcode, 0, 0, 0, err
            )
        reply = reply + bytes(251 - len(reply))
        self.vehicle.send(
            link,
            mavlink.MAVLink_file_transfer_protocol_message(
                0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)
            ),
        )


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
