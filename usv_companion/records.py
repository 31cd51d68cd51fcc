"""The small immutable records the control law takes and gives (eq. 1-12 of Liu et al. 2017).

One control evaluation is ``control_law(setup, state, geo, ref)``:

* :class:`LawSetup`: what stays fixed over a run: hull model, backstepping gains, guidance law,
  options. Checked once, when it is made.
* :class:`VesselState`: eta = (x, y, psi) in local NED and nu = (u, v, r) over ground.
* :class:`usv_companion.paths.PathSample`: the path at s (point, tangent angle, curvature).
* :class:`Reference`: the speed reference and its derivatives, the current estimate and the
  guidance law's internal state at this instant.
* :class:`LawOutput`: everything one evaluation produces.

Every field may be a float or a numpy array of boats (the batch simulator). NamedTuples: they
are built at every control step, and this is the cheapest immutable record in CPython.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    from .backstepping import BacksteppingGains
    from .guidance.los import LookAhead
    from .vessel import VesselModel

STATE_FIELDS: tuple[str, ...] = ("x", "y", "psi", "u", "v", "r")

new_record = tuple.__new__
"""``new_record(Record, (a, b, ...))`` is ``Record(a, b, ...)`` for a NamedTuple given every
field in order: the same tuple, without the Python-level ``__new__`` the NamedTuple wraps around
``tuple.__new__`` (0.15 us instead of 0.5 us). For the records built several times per law
evaluation (issue 10); elsewhere the plain call reads better."""


class VesselState(NamedTuple):
    """Pose in local NED and body velocities over ground: eta = (x, y, psi), nu = (u, v, r)."""

    x: Any  # north (m)
    y: Any  # east (m)
    psi: Any  # yaw, clockwise from north (rad)
    u: Any  # surge (m/s)
    v: Any  # sway (m/s)
    r: Any  # yaw rate (rad/s)

    def as_tuple(self) -> tuple[Any, Any, Any, Any, Any, Any]:
        return tuple(self)  # type: ignore[return-value]

    def non_finite(self) -> str | None:
        """The name of the first NaN or infinite component (scalars), or None."""
        for name, value in zip(STATE_FIELDS, self, strict=True):
            if not math.isfinite(value):
                return name
        return None


class LawSetup(NamedTuple):
    """The fixed part of the law: hull, gains, guidance and options.

    The hull is checked where it is made (:func:`usv_companion.vessel.validate_vessel`: the implicit
    yaw law (10) needs m22 > m11).

    ``saturation_aware``: take u_dot from the *applied* tau_u while it saturates (see
    :func:`usv_companion.controller.control_law`).
    """

    vessel: VesselModel
    gains: BacksteppingGains
    guidance: LookAhead
    saturation_aware: bool = False


class Reference(NamedTuple):
    """What the law is asked to do at this instant, and the estimates it is given.

    ``current``: an estimate (V_n, V_e) of the ocean current (m/s, NED); None is the paper's
    law, which takes the ground velocity for the velocity through the water.
    ``z``: the internal state of a stateful guidance law (ILOS, ALOS), followed by the
    integrators z_u, z_r when the profile has integral action; () for the initial state.
    """

    u_d: Any  # desired surge speed (m/s)
    u_d_dot: Any = 0.0  # m/s^2
    u_d_ddot: Any = 0.0  # m/s^3
    current: tuple[Any, Any] | None = None
    z: tuple[Any, ...] = ()


class LawOutput(NamedTuple):
    """Everything one evaluation of the law produces (floats, or arrays in batch use)."""

    tau_u: Any  # applied surge force, after saturation (N)
    tau_r: Any  # applied yaw moment, after saturation (N m)
    tau_u_cmd: Any  # surge force the law asked for (N)
    tau_r_cmd: Any  # yaw moment the law asked for (N m)
    s_dot: Any  # path-parameter rate (m/s)
    x_e: Any  # along-track error (m)
    y_e: Any  # cross-track error (m)
    phi_e: Any  # course error (rad)
    phi_los: Any  # LOS angle (rad)
    theta1: Any  # u - u_d (m/s)
    theta2: Any  # phi_e - phi_los (rad)
    theta3: Any  # Theta2_dot (rad/s)
    beta: Any  # drift angle (rad)
    U: Any  # speed (m/s)
    r_dot_cmd: Any  # commanded yaw acceleration (rad/s^2)
    z_dot: tuple[Any, ...] = ()  # rates of the guidance law's internal states (ILOS, ALOS)
    phi_los_dot: Any = None  # rad/s, with a stateful law's integrator dynamics included
    z_u: Any = 0.0  # m, the integral of Theta1 the law used (after its clamp); 0: no integral
    z_r: Any = 0.0  # rad s, the integral of Theta2 the law used (after its clamp)

    @property
    def saturated_u(self) -> Any:
        return self.tau_u != self.tau_u_cmd

    @property
    def saturated_r(self) -> Any:
        return self.tau_r != self.tau_r_cmd

    @property
    def saturation_excess(self) -> tuple[Any, Any]:
        """By how much each command was cut: (tau_u_cmd - tau_u, tau_r_cmd - tau_r)."""
        return self.tau_u_cmd - self.tau_u, self.tau_r_cmd - self.tau_r
