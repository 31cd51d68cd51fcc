"""Guidance: where the boat should point, and how fast the path's target point moves.

* :mod:`.los`: the improved LOS of Liu et al. (2017), eq. (5), (6), (12) with the corrected
  eq. (12), and the classic constant look-ahead LOS, with their closed-form time derivatives;
* :mod:`.baselines`: the stateful laws (integral LOS, adaptive LOS) on the same look-ahead,
  and :func:`with_integral`, the vessel profile's cross-track integral on a mission's law;
* :mod:`.guided_rate`: the yaw-rate reference for an autopilot that closes its own rate loop
  (Rover's GUIDED), from the first step of the backstepping design;
* :func:`make_guidance`: a law by name (what missions and the CLI use).

The modules import downwards only (los <- baselines <- this package): no import circle.
"""

from __future__ import annotations

import math

from ..errors import UsvError
from .baselines import BASELINE_LAWS, AdaptiveLOS, IntegralLOS, make_baseline, with_integral
from .guided_rate import guided_heading_gain, guided_rate_reference
from .los import (
    ClassicLOS,
    GuidanceTerms,
    ImprovedLOS,
    LookAhead,
    LosTerms,
    StatefulGuidance,
    guidance_states,
    initial_guidance_state,
    los_acceleration,
    los_rates,
    los_terms,
)

__all__ = [
    "BASELINE_LAWS",
    "GUIDANCE_LAWS",
    "AdaptiveLOS",
    "ClassicLOS",
    "GuidanceTerms",
    "ImprovedLOS",
    "IntegralLOS",
    "LookAhead",
    "LosTerms",
    "StatefulGuidance",
    "guidance_states",
    "guided_heading_gain",
    "guided_rate_reference",
    "initial_guidance_state",
    "los_acceleration",
    "los_rates",
    "los_terms",
    "make_baseline",
    "make_guidance",
    "with_integral",
]


GUIDANCE_LAWS: tuple[str, ...] = ("improved-los", "classic-los", *BASELINE_LAWS)


def make_guidance(name: str, reference: LookAhead | None = None) -> LookAhead:
    """A guidance law by name, sharing the gains of ``reference`` where they carry over.

    ``classic-los`` built from an improved-LOS reference takes Delta = sqrt(l1) / l3 and
    k_x = l4 / l3, the improved law's look-ahead and along-track gain at x_e = 0, so that a
    comparison differs only in the look-ahead's dependence on x_e. The stateful baselines
    (``ilos``, ``alos``, ``improved-ilos``, ``improved-alos``) are built the same way by
    :func:`usv_companion.guidance.baselines.make_baseline`.
    """
    if reference is not None and name == reference.name:
        return reference
    if name == "improved-los":
        return ImprovedLOS()
    if name == "classic-los":
        if isinstance(reference, ImprovedLOS):
            return ClassicLOS(delta=math.sqrt(reference.l1) / reference.l3, k_x=reference.k_x)
        return ClassicLOS()
    if name in BASELINE_LAWS:
        return make_baseline(name, reference)
    raise UsvError(f"unknown guidance law {name!r}; known: {', '.join(GUIDANCE_LAWS)}")
