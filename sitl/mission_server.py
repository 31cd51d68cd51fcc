"""The mission protocol's old address: it is :mod:`sitl.server.missions` now."""

from __future__ import annotations

from sitl.server.missions import (
    MAX_ITEMS,
    MISSION_TYPE,
    REQUEST_RESEND_S,
    UPLOAD_TIMEOUT_S,
    MissionItem,
    MissionServer,
    Reply,
)

__all__ = [
    "MAX_ITEMS",
    "MISSION_TYPE",
    "REQUEST_RESEND_S",
    "UPLOAD_TIMEOUT_S",
    "MissionItem",
    "MissionServer",
    "Reply",
]
