"""The identification programme: speed steps, zig-zags and turning circles, as commands.

A :class:`Programme` turns (time, heading) into normalised (throttle, steering) in [-1, 1],
the commands RC override or a simulator takes. The zig-zag is the classic Kempf manoeuvre
(ITTC 7.5-04-02-01): steering +a until the heading has turned by +psi_s from the base
heading, then -a until it has turned by -psi_s, and so on. "10/10" is 10 deg of switching
heading; the steering amplitude is a fraction of full scale, since the commands are normalised.

Staying near the start (``home_radius_m``): the programme is not a path planner, but a boat at
speed runs out of any radius within a minute. Given the boat's position, a straight or zig-zag
manoeuvre ahead that finds the boat beyond ``home_radius_m`` from its start and heading away
(the bearing home more than 90 deg off the bow) is interrupted by a homing turn: the
manoeuvre's throttle, steering ``homing_steering`` towards the nearer side of home, until the
bow is within ``HOMING_DONE_DEG`` of the bearing home; then the manoeuvre resumes (a zig-zag
from the new heading). The turn is logged like any other command, so it is data for the fit.
Circles stay where they are; astern and stop manoeuvres are slow and are not interrupted (a
rudder steers the other way astern).

Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from .errors import IdentifyError


@dataclass(frozen=True)
class Manoeuvre:
    """One part of the programme.

    kind : ``hold`` (throttle and steering held), ``zigzag`` or ``circle``.
    duration_s : how long it lasts (s).
    throttle : normalised throttle.
    steering : steering (hold, circle) or zig-zag amplitude, normalised.
    switch_deg : zig-zag switching heading (deg).
    """

    name: str
    kind: str
    duration_s: float
    throttle: float
    steering: float = 0.0
    switch_deg: float = 0.0


HOMING_DONE_DEG = 15.0  # a homing turn ends with the bow this close to the bearing home (deg)
HOMING_STEERING = 0.5  # steering of a homing turn, normalised (-)


def default_programme(
    scale: float = 1.0, throttle: float = 1.0, steering: float = 1.0
) -> tuple[Manoeuvre, ...]:
    """Speed steps, astern, 10/10 and 20/20 zig-zags, turning circles both ways, repeated steps.

    Every kind of manoeuvre comes before the last 30 % (the part held out of the fit), and the
    held-out part has its own mixture. ``scale`` multiplies every duration (1.0: 170 s);
    ``throttle`` (0, 1] every throttle (1.0: steps up to full throttle), for a boat whose full
    throttle is faster than the water (or ``--max-speed``) allows: its steady speeds then span
    what it will sail at; ``steering`` (0, 1] every steering amplitude, for a boat that turns
    on a few metres at full rudder (ArduPilot's SITL motorboat: 1.8 m).
    """
    for name, value in (("throttle", throttle), ("steering", steering)):
        if not 0.0 < value <= 1.0:
            raise IdentifyError(f"the {name} fraction must be in (0, 1], got {value!r}")
    s, k, a = scale, throttle, steering
    return (
        Manoeuvre(f"speed {0.3 * k:.2g}", "hold", 15 * s, 0.3 * k),
        Manoeuvre(f"speed {0.7 * k:.2g}", "hold", 15 * s, 0.7 * k),
        Manoeuvre(f"speed {1.0 * k:.2g}", "hold", 15 * s, 1.0 * k),
        Manoeuvre("astern", "hold", 10 * s, -0.6 * k),
        Manoeuvre("zig-zag 10/10", "zigzag", 25 * s, 0.7 * k, 0.3 * a, 10.0),
        Manoeuvre("circle starboard", "circle", 20 * s, 0.6 * k, 0.8 * a),
        Manoeuvre("zig-zag 20/20", "zigzag", 25 * s, 0.7 * k, 0.6 * a, 20.0),
        Manoeuvre("circle port", "circle", 20 * s, 0.6 * k, -0.8 * a),
        Manoeuvre(f"speed {0.4 * k:.2g}", "hold", 10 * s, 0.4 * k),
        Manoeuvre("astern", "hold", 8 * s, -0.5 * k),
        Manoeuvre("stop", "hold", 7 * s, 0.0),
    )


def wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class Programme:
    """Steps through a sequence of manoeuvres; :meth:`command` at each control tick."""

    manoeuvres: Sequence[Manoeuvre] = field(default_factory=default_programme)
    home_radius_m: float | None = None  # homing turns beyond this from the start (None: never)
    homing_steering: float = HOMING_STEERING
    _index: int = 0
    _t0: float | None = None
    _base_psi: float = 0.0
    _sign: float = 1.0
    _home: tuple[float, float] | None = None
    _homing: float = 0.0  # steering sign of the homing turn under way, 0: none
    homing_turns: int = 0  # how many homing turns were flown

    @property
    def duration_s(self) -> float:
        return float(sum(m.duration_s for m in self.manoeuvres))

    @property
    def current(self) -> Manoeuvre | None:
        return self.manoeuvres[self._index] if self._index < len(self.manoeuvres) else None

    @property
    def homing(self) -> bool:
        """True while a homing turn is under way."""
        return self._homing != 0.0

    def command(
        self, t: float, psi: float, position: tuple[float, float] | None = None
    ) -> tuple[float, float] | None:
        """(throttle, steering) at time ``t`` (s), heading ``psi`` (rad) and ``position``
        (x, y in m; needed for homing turns); None when done."""
        if position is not None and self._home is None:
            self._home = position
        while True:
            m = self.current
            if m is None:
                return None
            if self._t0 is None:
                self._t0, self._base_psi, self._sign = t, psi, 1.0
            if t - self._t0 < m.duration_s:
                break
            self._index += 1
            self._t0 = None
            self._homing = 0.0
        if position is not None and self._homing_turn(m, psi, position):
            return m.throttle, self._homing * self.homing_steering
        if m.kind == "zigzag":
            dev = wrap(psi - self._base_psi)
            lim = math.radians(m.switch_deg)
            if self._sign > 0 and dev >= lim:
                self._sign = -1.0
            elif self._sign < 0 and dev <= -lim:
                self._sign = 1.0
            return m.throttle, self._sign * m.steering
        return m.throttle, m.steering

    def _homing_turn(self, m: Manoeuvre, psi: float, position: tuple[float, float]) -> bool:
        """Start, continue or end a homing turn (module docstring); True while turning."""
        if self.home_radius_m is None or self._home is None:
            return False
        if m.kind == "circle" or m.throttle <= 0.0:
            self._homing = 0.0
            return False
        dx, dy = self._home[0] - position[0], self._home[1] - position[1]
        off = wrap(math.atan2(dy, dx) - psi)  # bearing home relative to the bow
        if self._homing == 0.0:
            if math.hypot(dx, dy) > self.home_radius_m and abs(off) > 0.5 * math.pi:
                self._homing = 1.0 if off >= 0.0 else -1.0
                self.homing_turns += 1
            return self._homing != 0.0
        if abs(off) < math.radians(HOMING_DONE_DEG):
            self._homing = 0.0
            self._base_psi, self._sign = psi, 1.0  # a zig-zag resumes from here
            return False
        return True
