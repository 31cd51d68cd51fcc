"""Line-of-sight guidance: the improved LOS of Liu et al. (2017) and the classic LOS.

Both are written in one form, with a look-ahead distance Delta(x_e) > 0:

    phi_los = -atan(y_e / Delta(x_e))                                                  (6)
    s_dot   = U (Delta + k_x x_e) / sqrt(Delta^2 + y_e^2)                              (12)

* Improved LOS, eq. (5): Delta = sqrt(l1 + (l2 x_e)^2) / l3 and k_x = l4 / l3. Multiplying by
  l3 gives the ERRATA form of eq. (12),
  s_dot = U (sqrt(l1 + (l2 x_e)^2) + l4 x_e) / sqrt(l1 + (l2 x_e)^2 + (l3 y_e)^2),
  so that V2_dot = -U (l4 x_e^2 + l3 y_e^2) / sqrt(l1 + (l2 x_e)^2 + (l3 y_e)^2)    (20)
* Classic LOS: a constant Delta (Fossen 2021, sec. 12.4.1), with the same s_dot law. Started at
  the boat's projection onto the path the two behave alike (ERRATA, "Cases").

For the corrected yaw law the closed-form first and second time derivatives of phi_los and
s_dot are given too. The guidance gives a course reference (psi + beta), so the drift angle
beta enters through the course error phi_e, not here.

Laws with internal state (ILOS, ALOS: :mod:`usv_companion.guidance.baselines`) also satisfy
:class:`StatefulGuidance`: ``n_states`` states z, advanced by the caller with the z_dot the law
returns, and ``guide(...)``, which gives phi_los with its closed-form derivatives (including the
integrator dynamics) for the corrected yaw law. Their ``reference`` says whether phi_los is a
course or a heading reference (see that module for how beta is handled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple, Protocol

from ..errors import UsvError
from ..ops import Ops, ScalarOps
from ..records import new_record


class LookAhead(Protocol):
    """A look-ahead law Delta(x_e) with its derivatives and the s_dot gain k_x."""

    name: str
    k_x: float

    def lookahead(self, x_e: Any, ops: Ops) -> tuple[Any, Any, Any]:
        """(Delta, dDelta/dx_e, d2Delta/dx_e^2), m, -, 1/m."""
        ...


class GuidanceTerms(NamedTuple):
    """What a stateful law gives the yaw law: phi_los, its time derivatives, and z_dot."""

    phi_los: Any  # rad, relative to phi_sf (course or heading, see ``reference``)
    phi_los_dot: Any  # rad/s, including the integrator/adaptation dynamics
    phi_los_ddot: Any  # rad/s^2, idem
    z_dot: tuple[Any, ...]  # rates of the law's internal states


class StatefulGuidance(LookAhead, Protocol):
    """A look-ahead law with internal states z (an integral, an adaptive estimate)."""

    n_states: int
    state_names: tuple[str, ...]
    reference: str  # "course" (psi + beta) or "heading" (psi)

    def initial_state(self) -> tuple[float, ...]: ...

    def guide(
        self,
        t: LosTerms,
        x_e_dot: Any,
        x_e_ddot: Any,
        y_e: Any,
        y_e_dot: Any,
        y_e_ddot: Any,
        U: Any,
        U_dot: Any,
        z: tuple[Any, ...],
        ops: Ops,
    ) -> GuidanceTerms:
        """phi_los with closed-form first and second derivatives, and z_dot."""
        ...


def guidance_states(law: LookAhead) -> int:
    """Number of internal states of a law (0 for the improved and classic LOS)."""
    return int(getattr(law, "n_states", 0))


def initial_guidance_state(law: LookAhead) -> tuple[float, ...]:
    """The initial internal state of a law, () for a stateless one."""
    return tuple(law.initial_state()) if guidance_states(law) else ()  # type: ignore[attr-defined]


@dataclass(frozen=True)
class ImprovedLOS:
    """Improved LOS of Liu et al. (2017), eq. (5), (6), (12) with the ERRATA correction."""

    l1: float = 10.0  # lambda_1 (m^2)
    l2: float = 0.5  # lambda_2 (-)
    l3: float = 1.0  # lambda_3 (-)
    l4: float = 20.0  # lambda_4 (-)
    name: str = "improved-los"

    def __post_init__(self) -> None:
        for key in ("l1", "l2", "l3", "l4"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise UsvError(f"improved LOS gain {key} must be positive, got {value!r}")

    @cached_property
    def k_x(self) -> float:  # cached: read three times per control step
        return self.l4 / self.l3

    def lookahead(self, x_e: Any, ops: Ops = ScalarOps) -> tuple[Any, Any, Any]:
        q = self.l1 + (self.l2 * x_e) ** 2
        root = ops.sqrt(q)
        l22 = self.l2 * self.l2
        delta = root / self.l3
        d_delta = l22 * x_e / (self.l3 * root)
        dd_delta = l22 * self.l1 / (self.l3 * q * root)
        return delta, d_delta, dd_delta


@dataclass(frozen=True)
class ClassicLOS:
    """Classic LOS with constant look-ahead ``delta`` (m) and the same s_dot law (gain k_x)."""

    delta: float = math.sqrt(10.0)  # look-ahead (m); sqrt(l1)/l3 of the paper's gains
    k_x: float = 20.0  # along-track gain of s_dot (-)
    name: str = "classic-los"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.delta) and self.delta > 0):
            raise UsvError(f"classic LOS look-ahead must be positive, got {self.delta!r}")
        if not (math.isfinite(self.k_x) and self.k_x > 0):
            raise UsvError(f"classic LOS gain k_x must be positive, got {self.k_x!r}")

    def lookahead(self, x_e: Any, ops: Ops = ScalarOps) -> tuple[Any, Any, Any]:
        zero = 0.0 * x_e
        return self.delta + zero, zero, zero


class LosTerms(NamedTuple):
    """phi_los and s_dot with the quantities their derivatives need."""

    phi_los: Any  # eq. (6) (rad)
    delta: Any  # look-ahead (m)
    d_delta: Any  # dDelta/dx_e
    dd_delta: Any  # d2Delta/dx_e^2 (1/m)
    w2: Any  # Delta^2 + y_e^2 (m^2)
    h: Any  # s_dot / U (-)


def los_terms(law: LookAhead, x_e: Any, y_e: Any, ops: Ops = ScalarOps) -> LosTerms:
    """phi_los (eq. 6) and the ratio h = s_dot / U (eq. 12)."""
    delta, d_delta, dd_delta = law.lookahead(x_e, ops)
    w2 = delta * delta + y_e * y_e
    h = (delta + law.k_x * x_e) / ops.sqrt(w2)
    return new_record(LosTerms, (-ops.atan2(y_e, delta), delta, d_delta, dd_delta, w2, h))


def los_rates(
    law: LookAhead,
    t: LosTerms,
    y_e: Any,
    x_e: Any,
    x_e_dot: Any,
    y_e_dot: Any,
    ops: Ops = ScalarOps,
) -> tuple[Any, Any, Any]:
    """(phi_los_dot, h_dot, num1): first time derivatives of phi_los and h.

    phi_los_dot = -(Delta y_e_dot - y_e Delta_dot) / (Delta^2 + y_e^2).
    ``num1`` = Delta y_e_dot - y_e Delta_dot is returned for the second derivative.
    """
    delta_dot = t.d_delta * x_e_dot
    num1 = t.delta * y_e_dot - y_e * delta_dot
    phi_los_dot = -num1 / t.w2
    w = ops.sqrt(t.w2)
    w_dot = (t.delta * delta_dot + y_e * y_e_dot) / w
    k_x = law.k_x
    h_dot = ((delta_dot + k_x * x_e_dot) * w - (t.delta + k_x * x_e) * w_dot) / t.w2
    return phi_los_dot, h_dot, num1


def los_acceleration(
    t: LosTerms, y_e: Any, x_e_dot: Any, y_e_dot: Any, x_e_ddot: Any, y_e_ddot: Any, num1: Any
) -> Any:
    """phi_los_ddot, the second time derivative of eq. (6), in closed form.

    phi_los_ddot = -[(Delta y_e_ddot - y_e Delta_ddot) w2 - num1 (2 Delta Delta_dot
                    + 2 y_e y_e_dot)] / w2^2, with Delta_ddot = Delta'' x_e_dot^2 + Delta' x_e_ddot.
    """
    delta_dot = t.d_delta * x_e_dot
    delta_ddot = t.dd_delta * x_e_dot * x_e_dot + t.d_delta * x_e_ddot
    num2 = t.delta * y_e_ddot - y_e * delta_ddot
    return -(num2 * t.w2 - num1 * 2.0 * (t.delta * delta_dot + y_e * y_e_dot)) / (t.w2 * t.w2)
