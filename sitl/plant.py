"""The simulated boat's hull: :mod:`usv_companion.dynamics`, the project's one copy of eq. (1)-(2).

The SITL integrates the same equations of motion as the daemon's prediction and the batch
simulator; disturbances (wind, waves: :mod:`sitl.environment`) enter through ``disturbance``.
"""

from __future__ import annotations

from usv_companion.dynamics import Disturbance, Plant, State, axpy, rk4_step

__all__ = ["Disturbance", "Plant", "State", "axpy", "rk4_step"]
