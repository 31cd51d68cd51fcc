"""The identification programme (usv_companion/manoeuvres.py): the throttle fraction and the
homing turns that keep a fast boat inside the radius. Pure: a kinematic boat, no SITL."""

from __future__ import annotations

import math

import pytest

from usv_companion.errors import IdentifyError
from usv_companion.manoeuvres import Programme, default_programme

DT = 0.1  # s, the live flight's tick


def _fly(programme: Programme, top_speed_m_s: float, turn_per_m: float) -> tuple[float, float]:
    """A rudder boat without inertia, as ArduPilot's SITL motorboat: speed = top speed x
    sqrt(throttle) (quadratic drag), yaw rate = turn_per_m x speed x steering. Returns the
    furthest range from the start (m) and the time flown (s)."""
    x = y = psi = t = 0.0
    far = 0.0
    while (cmd := programme.command(t, psi, (x, y))) is not None:
        thr, steer = cmd
        u = math.copysign(top_speed_m_s * math.sqrt(abs(thr)), thr)
        psi += turn_per_m * u * steer * DT
        x += u * math.cos(psi) * DT
        y += u * math.sin(psi) * DT
        t += DT
        far = max(far, math.hypot(x, y))
    return far, t


def test_throttle_fraction_scales_every_throttle_and_keeps_the_steering() -> None:
    full, third = default_programme(), default_programme(throttle=0.3)
    assert [m.throttle * 0.3 for m in full] == pytest.approx([m.throttle for m in third])
    assert [m.steering for m in full] == [m.steering for m in third]
    assert [m.duration_s for m in full] == [m.duration_s for m in third]
    with pytest.raises(IdentifyError, match="throttle fraction"):
        default_programme(throttle=1.5)


def test_homing_turns_keep_a_fast_boat_inside_the_radius() -> None:
    # the SITL motorboat at 30 % throttle: 5.5 m/s; 1.1 rad per m at full steering
    radius = 100.0
    free, t_free = _fly(Programme(default_programme(throttle=0.3)), 10.0, 1.1)
    assert free > 3 * radius  # without homing the programme runs far out
    prog = Programme(default_programme(throttle=0.3), home_radius_m=0.6 * radius)
    far, t = _fly(prog, 10.0, 1.1)
    assert prog.homing_turns >= 3
    assert far < radius, far
    # homing takes no time of its own: each manoeuvre starts at most a tick late, as without
    assert t == pytest.approx(t_free)
    assert prog.duration_s <= t <= prog.duration_s + len(prog.manoeuvres) * DT
