"""Baseline LOS laws with internal state: integral LOS (ILOS) and adaptive LOS (ALOS).

Both reuse a look-ahead law Delta(x_e) of :mod:`usv_companion.guidance.los` (constant for the
textbook laws, the improved Delta of Liu et al. (2017), eq. (5), for the ``improved-*``
variants) and the same virtual-target law s_dot = U (Delta + k_x x_e) / sqrt(Delta^2 + y_e^2)
of eq. (12), so that in a comparison only the steering part differs.

Integral LOS, after Børhaug, Pavlov and Pettersen (2008), with e = y_e + kappa y_int:

    phi_los   = -atan(e / Delta)                                                   (ILOS-1)
    y_int_dot = Delta y_e / (Delta^2 + e^2)                                        (ILOS-2)

Adaptive LOS, after Fossen (2023), with the crab-angle estimate beta_hat:

    phi_los      = -beta_hat - atan(y_e / Delta)                                   (ALOS-1)
    beta_hat_dot = gamma Delta y_e / sqrt(Delta^2 + y_e^2)                         (ALOS-2)

(ALOS-2) is the form of Fossen's MSS ``ALOSpsi.m``; the speed U of the Lyapunov design is folded
into gamma (1/(m s)). (ALOS-2) has no self-limiting term: started tens of metres off the path,
beta_hat winds up by radians and the heading reference spins (see the compare table). So beta_hat
is kept in [-beta_max, beta_max] by the standard parameter projection (Ioannou and Sun 1996,
sec. 8.5): beta_hat_dot = 0 while beta_hat is at a bound and (ALOS-2) pushes outwards.

Heading or course reference, and what happens to beta
-----------------------------------------------------
Liu et al.'s laws steer the *course* psi + beta: the backstepping error is
Theta2 = psi + beta - phi_sf - phi_los, with beta = atan2(v, u) taken from the velocity over
ground, so the crab angle is measured, not estimated. ILOS and ALOS were designed for a heading
autopilot that does not know beta: psi_d = phi_sf + phi_los, and the integral state or beta_hat
takes up the crab angle (current, wind, the sideslip of a turn). With ``reference="heading"``
(the default for ``ilos`` and ``alos``) the inner loop is therefore driven by

    Theta2 = psi - phi_sf - phi_los,   Theta3 = r - K s_dot - phi_los_dot,
    r_dot_cmd = -k2 Theta2 - k3 Theta3 + phi_sf_ddot + phi_los_ddot

i.e. the same backstepping law (10, corrected) with beta and its derivatives dropped from the
error (A = B = 0 in :func:`usv_companion.backstepping.yaw_law`). beta still enters the
kinematics (eq. 4) through which y_e_dot and y_e_ddot are computed. With ``reference="course"``
(the ``improved-*`` variants) beta stays in Theta2 as in the paper, and the integral or adaptive
state removes only what the measured beta misses (see below).

Why the improved LOS needs integral action at all: the corrected yaw law (10) differentiates
beta through the *relative-velocity* model v_dot = -(m11/m22) u r - (d22/m22) v. Fed with the
GPS (ground) velocity in a current, that model is wrong: on a straight leg at steady state it
predicts a drift-angle rate that does not exist, and Theta2 settles at a non-zero value, which
is a steady cross-track offset. ``improved-ilos`` and ``improved-alos`` cancel it.

Closed form for the corrected yaw law
-------------------------------------
phi_los_dot and phi_los_ddot include the integrator (adaptation) dynamics. With
Delta_dot = Delta' x_e_dot and Delta_ddot = Delta'' x_e_dot^2 + Delta' x_e_ddot:

    ILOS:  z = y_int,  e_dot = y_e_dot + kappa z_dot,  e_ddot = y_e_ddot + kappa z_ddot
           z_ddot = (Delta_dot y_e + Delta y_e_dot) / q - Delta y_e q_dot / q^2,
           q = Delta^2 + e^2,  q_dot = 2 Delta Delta_dot + 2 e e_dot
    ALOS:  z = beta_hat,  w = sqrt(Delta^2 + y_e^2),  w_dot = (Delta Delta_dot + y_e y_e_dot) / w
           z_ddot = gamma [(Delta_dot y_e + Delta y_e_dot) w - Delta y_e w_dot] / w^2

and for an angle a = -atan(n / Delta) with numerator n:

    a_dot  = -(Delta n_dot - n Delta_dot) / (Delta^2 + n^2)
    a_ddot = -[(Delta n_ddot - n Delta_ddot)(Delta^2 + n^2)
               - (Delta n_dot - n Delta_dot)(2 Delta Delta_dot + 2 n n_dot)] / (Delta^2 + n^2)^2

None of these contains r_dot, so the implicit yaw law keeps its closed-form solution.

References
----------
Børhaug E., Pavlov A., Pettersen K. Y. (2008). Integral LOS control for path following of
underactuated marine surface vessels in the presence of constant ocean currents. Proc. 47th IEEE
CDC, 4984-4991.

Fossen T. I. (2023). An adaptive line-of-sight (ALOS) guidance law for path following of aircraft
and marine craft. IEEE Trans. Control Systems Technology 31(6), 2887-2894.
doi:10.1109/TCST.2023.3259819

Ioannou P. A., Sun J. (1996). Robust Adaptive Control. Prentice Hall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar, Literal

from ..errors import UsvError
from ..ops import Ops, ScalarOps
from ..records import new_record
from .los import ClassicLOS, GuidanceTerms, ImprovedLOS, LookAhead, LosTerms

Reference = Literal["course", "heading"]
REFERENCES: tuple[str, ...] = ("course", "heading")


def _atan_rates(
    n: Any,
    n_dot: Any,
    n_ddot: Any,
    delta: Any,
    delta_dot: Any,
    delta_ddot: Any,
    ops: Ops,
) -> tuple[Any, Any, Any]:
    """a = -atan(n / Delta) and its first two time derivatives (module docstring)."""
    q = delta * delta + n * n
    num1 = delta * n_dot - n * delta_dot
    num2 = delta * n_ddot - n * delta_ddot
    a = -ops.atan2(n, delta)
    a_dot = -num1 / q
    a_ddot = -(num2 * q - num1 * 2.0 * (delta * delta_dot + n * n_dot)) / (q * q)
    return a, a_dot, a_ddot


def _gate(gate_m: float | None, y_e: Any, y_e_dot: Any) -> tuple[Any, Any]:
    """Conditional-integration factor sigma = g^2 / (g^2 + y_e^2) and its time derivative."""
    if gate_m is None:
        return 1.0, 0.0
    g2 = gate_m * gate_m
    d = g2 + y_e * y_e
    return g2 / d, -2.0 * g2 * y_e * y_e_dot / (d * d)


def _check_gate(gate_m: float | None, law: str) -> None:
    if gate_m is not None and not (math.isfinite(gate_m) and gate_m > 0):
        raise UsvError(f"{law}: gate_m must be a positive distance or absent, got {gate_m!r}")


def _check_reference(reference: str, law: str) -> None:
    if reference not in REFERENCES:
        raise UsvError(
            f"{law}: reference must be one of {', '.join(REFERENCES)}, got {reference!r}"
        )


class _OneStateOnBase:
    """What ILOS and ALOS share: the look-ahead and k_x of ``base``, one state starting at 0."""

    base: LookAhead

    @cached_property
    def k_x(self) -> float:  # cached: read three times per control step
        return self.base.k_x

    def lookahead(self, x_e: Any, ops: Ops = ScalarOps) -> tuple[Any, Any, Any]:
        return self.base.lookahead(x_e, ops)

    def initial_state(self) -> tuple[float, ...]:
        return (0.0,)


@dataclass(frozen=True)
class IntegralLOS(_OneStateOnBase):
    """Integral LOS (Børhaug et al. 2008), eq. (ILOS-1, ILOS-2), on any look-ahead law.

    Parameters
    ----------
    base : the look-ahead Delta(x_e) and along-track gain k_x (default: constant Delta).
    kappa : integral gain (m/m = -). Linearised on a straight line, the cross-track error
        obeys s^2 + (U/Delta) s + U kappa / Delta^2 = 0: kappa = U/4 is critical damping.
    reference : ``heading`` (as published; beta left to the integral) or ``course``.
    gate_m : optional conditional integration (m): the rate (ILOS-2) is multiplied by
        sigma = g^2 / (g^2 + y_e^2), so the integral barely moves during a large approach and
        acts as published near the path. ``None`` for the published law.
    """

    base: LookAhead = field(default_factory=ClassicLOS)
    kappa: float = 0.5  # integral gain (-)
    reference: Reference = "heading"
    gate_m: float | None = None  # conditional-integration band (m)
    name: str = "ilos"
    n_states: ClassVar[int] = 1
    state_names: ClassVar[tuple[str, ...]] = ("y_int",)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.kappa) and self.kappa > 0):
            raise UsvError(f"{self.name}: integral gain kappa must be positive, got {self.kappa!r}")
        _check_gate(self.gate_m, self.name)
        _check_reference(self.reference, self.name)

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
        ops: Ops = ScalarOps,
    ) -> GuidanceTerms:
        """phi_los, its two derivatives and y_int_dot, eq. (ILOS-1, ILOS-2)."""
        (y_int,) = z
        k = self.kappa
        delta = t.delta
        delta_dot = t.d_delta * x_e_dot
        delta_ddot = t.dd_delta * x_e_dot * x_e_dot + t.d_delta * x_e_ddot
        e = y_e + k * y_int
        q = delta * delta + e * e
        rate = delta * y_e / q
        sigma, sigma_dot = _gate(self.gate_m, y_e, y_e_dot)
        z_dot = sigma * rate
        e_dot = y_e_dot + k * z_dot
        q_dot = 2.0 * (delta * delta_dot + e * e_dot)
        rate_dot = (delta_dot * y_e + delta * y_e_dot) / q - delta * y_e * q_dot / (q * q)
        z_ddot = sigma_dot * rate + sigma * rate_dot
        e_ddot = y_e_ddot + k * z_ddot
        a, a_dot, a_ddot = _atan_rates(e, e_dot, e_ddot, delta, delta_dot, delta_ddot, ops)
        return new_record(GuidanceTerms, (a, a_dot, a_ddot, (z_dot,)))


@dataclass(frozen=True)
class AdaptiveLOS(_OneStateOnBase):
    """Adaptive LOS (Fossen 2023), eq. (ALOS-1, ALOS-2), on any look-ahead law.

    Parameters
    ----------
    base : the look-ahead Delta(x_e) and along-track gain k_x (default: constant Delta).
    gamma : adaptation gain (1/(m s)). Linearised on a straight line,
        s^2 + (U/Delta) s + U gamma = 0: gamma = U / (4 Delta^2) is critical damping, and
        gamma = kappa / Delta^2 matches an ILOS of gain kappa.
    reference : ``heading`` (as published; beta_hat estimates the crab angle) or ``course``.
    beta_max : projection bound on |beta_hat| (rad); ``math.inf`` for the unprojected law.
    gate_m : optional conditional adaptation band (m), as for :class:`IntegralLOS`.
    """

    base: LookAhead = field(default_factory=ClassicLOS)
    gamma: float = 0.05  # adaptation gain (1/(m s))
    reference: Reference = "heading"
    beta_max: float = math.radians(30.0)  # projection bound on |beta_hat| (rad)
    gate_m: float | None = None  # conditional-adaptation band (m)
    name: str = "alos"
    n_states: ClassVar[int] = 1
    state_names: ClassVar[tuple[str, ...]] = ("beta_hat",)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gamma) and self.gamma > 0):
            raise UsvError(
                f"{self.name}: adaptation gain gamma must be positive, got {self.gamma!r}"
            )
        if not self.beta_max > 0:
            raise UsvError(f"{self.name}: beta_max must be positive, got {self.beta_max!r}")
        _check_gate(self.gate_m, self.name)
        _check_reference(self.reference, self.name)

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
        ops: Ops = ScalarOps,
    ) -> GuidanceTerms:
        """phi_los, its two derivatives and beta_hat_dot, eq. (ALOS-1, ALOS-2)."""
        (beta_hat,) = z
        g = self.gamma
        delta = t.delta
        delta_dot = t.d_delta * x_e_dot
        delta_ddot = t.dd_delta * x_e_dot * x_e_dot + t.d_delta * x_e_ddot
        w = ops.sqrt(t.w2)  # sqrt(Delta^2 + y_e^2)
        w_dot = (delta * delta_dot + y_e * y_e_dot) / w
        rate = g * delta * y_e / w
        rate_dot = g * ((delta_dot * y_e + delta * y_e_dot) * w - delta * y_e * w_dot) / t.w2
        sigma, sigma_dot = _gate(self.gate_m, y_e, y_e_dot)
        z_dot = sigma * rate
        z_ddot = sigma_dot * rate + sigma * rate_dot
        if self.beta_max < math.inf:  # projection: hold beta_hat at a bound it pushes past
            held = ((beta_hat >= self.beta_max) & (z_dot > 0)) | (
                (beta_hat <= -self.beta_max) & (z_dot < 0)
            )
            zero = 0.0 * z_dot
            z_dot = ops.where(held, zero, z_dot)
            z_ddot = ops.where(held, zero, z_ddot)
        a, a_dot, a_ddot = _atan_rates(y_e, y_e_dot, y_e_ddot, delta, delta_dot, delta_ddot, ops)
        return new_record(GuidanceTerms, (a - beta_hat, a_dot - z_dot, a_ddot - z_ddot, (z_dot,)))


# --- The vessel profile's integral on the mission's law ------------------------------------------


def with_integral(law: LookAhead, kappa: float, gate_m: float | None = None) -> LookAhead:
    """``law`` with an integral of the cross-track error when ``kappa`` > 0 (else ``law``).

    The integral LOS (ILOS-1, ILOS-2) on ``law``'s own look-ahead Delta(x_e) and s_dot law,
    steering the course as ``law`` does (``reference="course"``): with e = y_e + kappa y_int,

        phi_los = -atan(e / Delta),   y_int_dot = sigma Delta y_e / (Delta^2 + e^2)

    and sigma = g^2 / (g^2 + y_e^2) for ``gate_m`` = g (conditional integration). This is how
    a vessel profile (``ilos_kappa``, ``ilos_gate_m``) adds integral action to the cross-track
    error of any mission: the backstepping design of Liu et al. (2017) makes Theta2 = phi_e -
    phi_los decay, so y_e = 0 at steady state only if the course it is fed is the true course
    over ground. A constant course bias b (the autopilot's heading or velocity estimate off by
    b, a crab the hull model does not predict) leaves y_e = -Delta tan(b) with the paper's
    phi_los; with the integral the steady state needs y_e = 0 (y_int_dot = 0) and the
    integral takes up b: kappa y_int = Delta tan(b).

    Linearised on a straight line with Theta2 = 0: y_e'' + (U/Delta) y_e' + (U kappa/Delta^2)
    y_e = 0, so the integral adds a pole near -kappa/Delta for kappa << U/4 (the paper's
    Delta(0) = sqrt(10) m at 5 m/s: kappa = 0.5 gives poles at -0.18 and -1.4 1/s).

    A law that has internal states already (ILOS, ALOS) is returned as it is: it has its own
    integral. The result's name is ``law.name + "+ilos"``.

    References
    ----------
    Børhaug, Pavlov, Pettersen (2008); see the module docstring.
    """
    if not kappa > 0.0 or getattr(law, "n_states", 0):
        return law
    return IntegralLOS(
        base=law, kappa=kappa, reference="course", gate_m=gate_m, name=f"{law.name}+ilos"
    )


# --- Construction by name ------------------------------------------------------------------------

BASELINE_LAWS: tuple[str, ...] = ("ilos", "alos", "improved-ilos", "improved-alos")


def _improved_base(reference: LookAhead | None) -> ImprovedLOS:
    if isinstance(reference, ImprovedLOS):
        return reference
    base = getattr(reference, "base", None)
    if isinstance(base, ImprovedLOS):
        return base
    return ImprovedLOS()


def _classic_base(reference: LookAhead | None) -> ClassicLOS:
    """Delta and k_x of the reference law at x_e = 0, so that only the steering differs."""
    if isinstance(reference, ClassicLOS):
        return reference
    base = getattr(reference, "base", None)
    if isinstance(base, ClassicLOS):
        return base
    imp = _improved_base(reference)
    return ClassicLOS(delta=math.sqrt(imp.l1) / imp.l3, k_x=imp.k_x)


def make_baseline(
    name: str,
    reference: LookAhead | None = None,
    kappa: float | None = None,
    gamma: float | None = None,
    guidance_reference: Reference | None = None,
    gate_m: float | None = None,
    beta_max: float | None = None,
) -> LookAhead:
    """One of :data:`BASELINE_LAWS`, its look-ahead taken from ``reference`` (a mission's law).

    ``ilos`` and ``alos`` get a constant Delta = Delta(0) of the reference law; ``improved-*``
    keep the reference's improved look-ahead. Unless given, kappa = 0.5 and
    gamma = kappa / Delta(0)^2, so that ILOS and ALOS have the same linearised poles.
    """
    if name not in BASELINE_LAWS:
        raise UsvError(f"unknown baseline guidance law {name!r}; known: {', '.join(BASELINE_LAWS)}")
    improved = name.startswith("improved-")
    base: LookAhead = _improved_base(reference) if improved else _classic_base(reference)
    delta0 = float(base.lookahead(0.0)[0])
    k = 0.5 if kappa is None else kappa
    ref: Reference = guidance_reference or ("course" if improved else "heading")
    if name.endswith("ilos"):
        return IntegralLOS(base=base, kappa=k, reference=ref, gate_m=gate_m, name=name)
    g = k / (delta0 * delta0) if gamma is None else gamma
    b_max = math.radians(30.0) if beta_max is None else beta_max
    return AdaptiveLOS(base=base, gamma=g, reference=ref, beta_max=b_max, gate_m=gate_m, name=name)
