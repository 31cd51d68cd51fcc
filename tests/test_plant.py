"""sitl.plant: RK4 on the hull equations, and the ground/water velocity conversion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.plant import Plant
from usv_companion.vessel import CYBERSHIP2_PAPER, OTTER


def test_state_from_ground_inverts_ground_velocity_body() -> None:
    plant = Plant(OTTER, current_ned=(0.3 * math.cos(0.5), 0.3 * math.sin(0.5)))
    state = plant.state_from_ground(5.0, -2.0, 1.1, 1.4, -0.2, 0.05)
    assert plant.ground_velocity_body(state) == pytest.approx((1.4, -0.2))
    # a boat drifting with the current has no velocity through the water
    drifting = plant.state_from_ground(
        0.0, 0.0, 2.0, *plant.ground_velocity_body((0.0, 0.0, 2.0, 0.0, 0.0, 0.0)), 0.0
    )
    assert drifting[3:5] == pytest.approx((0.0, 0.0), abs=1e-12)


def test_rk4_surge_decay_matches_the_analytic_solution() -> None:
    """tau = 0, v = r = 0: m11 u_dot = -d11 u, so u(t) = u0 exp(-d11 t / m11) and
    x(t) = u0 m11 / d11 (1 - exp(-d11 t / m11)); RK4 at 10 ms is accurate to ~1e-10."""
    plant = Plant(CYBERSHIP2_PAPER, dt=0.01)
    state = plant.step((0.0, 0.0, 0.0, 2.0, 0.0, 0.0), 0.0, 0.0, 3.0)
    k = CYBERSHIP2_PAPER.d11 / CYBERSHIP2_PAPER.m11
    assert state[3] == pytest.approx(2.0 * math.exp(-k * 3.0), rel=1e-9)
    assert state[0] == pytest.approx(2.0 / k * (1 - math.exp(-k * 3.0)), rel=1e-9)


def test_the_same_plant_integrates_a_batch_of_boats() -> None:
    plant_1, plant_n = Plant(OTTER), Plant(OTTER)
    x0 = (0.0, 0.0, 0.3, 1.0, 0.1, 0.02)
    one = plant_1.step(x0, 100.0, 5.0, 2.0)
    many = plant_n.step(tuple(np.full(4, c) for c in x0), np.full(4, 100.0), np.full(4, 5.0), 2.0)
    for a, b in zip(one, many, strict=True):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)


def fixed_step_rk4(plant: Plant, state, tau_u: float, tau_r: float, h: float, n: int):
    """Plain RK4 at a fixed step h, no sub-stepping: the reference."""
    from sitl.plant import rk4_step

    def f(t, st):
        return plant.derivatives(t, st, tau_u, tau_r)

    t = 0.0
    for _ in range(n):
        state = rk4_step(f, t, state, h)
        t += h
    return state


def test_where_the_step_is_stable_the_result_is_plain_rk4_bit_for_bit() -> None:
    x0 = (1.0, 2.0, 0.5, 1.5, 0.2, 0.3)  # paper speeds: L h ~ 0.03, far below 2.78 / 2
    plant = Plant(CYBERSHIP2_PAPER, dt=0.01)
    assert plant.rate_bound(x0) * 0.01 < 0.1
    assert plant.step(x0, 5.0, 0.5, 0.5) == fixed_step_rk4(plant, x0, 5.0, 0.5, 0.01, 50)


def test_a_stiff_spin_is_sub_stepped_and_matches_a_fine_reference() -> None:
    """cybership2-paper spinning at 700 rad/s (full steering, u ~ 0): |lambda| ~ 700 1/s, so
    plain RK4 at 0.01 s (|lambda| h = 7) diverges; the sub-stepped plant follows a 0.1 ms
    fixed-step reference."""
    x0 = (0.0, 0.0, 0.0, 0.0, 0.0, 700.0)
    plant = Plant(CYBERSHIP2_PAPER, dt=0.01)
    assert plant.rate_bound(x0) * 0.01 > 2.78
    with pytest.raises(ValueError):  # the old behaviour: cos(inf), math domain error
        fixed_step_rk4(Plant(CYBERSHIP2_PAPER), x0, 1500.0, 400.0, 0.01, 100)
    got = plant.step(x0, 1500.0, 400.0, 1.0)
    ref = fixed_step_rk4(Plant(CYBERSHIP2_PAPER), x0, 1500.0, 400.0, 1e-4, 10_000)
    assert math.isclose(plant.t, 1.0)
    # yaw is the slow mode and is followed closely; u, v are the 700 rad/s rotation of the
    # surge/sway pair, which RK4 at |lambda| h ~ 0.9 keeps stable but damps (|R| = 0.997 a
    # step, 15 % over this second): its amplitude stays bounded by the reference's
    assert got[5] == pytest.approx(ref[5], rel=1e-6)
    assert abs((got[2] - ref[2] + math.pi) % (2 * math.pi) - math.pi) < 1e-3
    amp, amp_ref = math.hypot(got[3], got[4]), math.hypot(ref[3], ref[4])
    assert 0.7 * amp_ref < amp <= amp_ref
