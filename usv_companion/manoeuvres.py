"""The identification programme: speed steps, zig-zags and turning circles, as commands.

A :class:`Programme` turns (time, heading) into normalised (throttle, steering) in [-1, 1],
the commands RC override or a simulator takes. The zig-zag is the classic Kempf manoeuvre
(ITTC 7.5-04-02-01): steering +a until the heading has turned by +psi_s from the base
heading, then -a until it has turned by -psi_s, and so on. "10/10" is 10 deg of switching
heading; the steering amplitude is a fraction of full scale, since the commands are normalised.

Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field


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


def default_programme(scale: float = 1.0) -> tuple[Manoeuvre, ...]:
    """Speed steps, astern, 10/10 and 20/20 zig-zags, turning circles both ways, repeated steps.

    Every kind of manoeuvre comes before the last 30 % (the part held out of the fit), and the
    held-out part has its own mixture. ``scale`` multiplies every duration (1.0: 170 s).
    """
    s = scale
    return (
        Manoeuvre("speed 0.3", "hold", 15 * s, 0.3),
        Manoeuvre("speed 0.7", "hold", 15 * s, 0.7),
        Manoeuvre("speed 1.0", "hold", 15 * s, 1.0),
        Manoeuvre("astern", "hold", 10 * s, -0.6),
        Manoeuvre("zig-zag 10/10", "zigzag", 25 * s, 0.7, 0.3, 10.0),
        Manoeuvre("circle starboard", "circle", 20 * s, 0.6, 0.8),
        Manoeuvre("zig-zag 20/20", "zigzag", 25 * s, 0.7, 0.6, 20.0),
        Manoeuvre("circle port", "circle", 20 * s, 0.6, -0.8),
        Manoeuvre("speed 0.4", "hold", 10 * s, 0.4),
        Manoeuvre("astern", "hold", 8 * s, -0.5),
        Manoeuvre("stop", "hold", 7 * s, 0.0),
    )


def wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class Programme:
    """Steps through a sequence of manoeuvres; :meth:`command` at each control tick."""

    manoeuvres: Sequence[Manoeuvre] = field(default_factory=default_programme)
    _index: int = 0
    _t0: float | None = None
    _base_psi: float = 0.0
    _sign: float = 1.0

    @property
    def duration_s(self) -> float:
        return float(sum(m.duration_s for m in self.manoeuvres))

    @property
    def current(self) -> Manoeuvre | None:
        return self.manoeuvres[self._index] if self._index < len(self.manoeuvres) else None

    def command(self, t: float, psi: float) -> tuple[float, float] | None:
        """(throttle, steering) at time ``t`` (s) and heading ``psi`` (rad); None when done."""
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
        if m.kind == "zigzag":
            dev = wrap(psi - self._base_psi)
            lim = math.radians(m.switch_deg)
            if self._sign > 0 and dev >= lim:
                self._sign = -1.0
            elif self._sign < 0 and dev <= -lim:
                self._sign = 1.0
            return m.throttle, self._sign * m.steering
        return m.throttle, m.steering
