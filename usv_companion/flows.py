"""Speed-and-direction specifications of current, wind and waves (``SPEED@DIR_DEG[,EXTRA...]``).

Shared by ``usv-companion simulate`` and ``usv-sitl``. Directions are clockwise from north: a
current flows *towards* its direction (oceanographic), wind and waves come *from* theirs
(meteorological); see :mod:`sitl.environment` for the force models. Pure: no I/O.
"""

from __future__ import annotations

import math

__all__ = ["current_ned", "parse_speed_dir"]


def parse_speed_dir(text: str, what: str) -> tuple[float, float, list[float]]:
    """``SPEED@DIR_DEG[,EXTRA...]`` -> (speed, direction in rad, extras); ValueError names ``what``.

    Examples: ``0.5@90``, ``8@45,3``.
    """
    head, *extra_txt = text.split(",")
    if "@" not in head:
        raise ValueError(f"--{what}: expected SPEED@DIR_DEG, got {text!r}")
    speed_txt, dir_txt = head.split("@", 1)
    try:
        speed = float(speed_txt)
        direction = math.radians(float(dir_txt))
        extra = [float(x) for x in extra_txt]
    except ValueError:
        raise ValueError(f"--{what}: not a number in {text!r}") from None
    if not (math.isfinite(speed) and speed >= 0 and math.isfinite(direction)):
        raise ValueError(f"--{what}: speed must be >= 0 and both finite, got {text!r}")
    if not all(math.isfinite(x) and x >= 0 for x in extra):
        raise ValueError(f"--{what}: extra values must be finite and >= 0, got {text!r}")
    return speed, direction, extra


def current_ned(speed: float, towards_rad: float) -> tuple[float, float]:
    """Current (V_n, V_e) flowing towards ``towards_rad`` (clockwise from north)."""
    return speed * math.cos(towards_rad), speed * math.sin(towards_rad)
