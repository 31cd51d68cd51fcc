"""Predict the vessel state forward to the control instant.

Telemetry arrives slower than the control loop runs (ArduPilot streams at most 0.8 times its
loop rate) and late (transport, queueing). A law evaluated on the last sample would act on a
state up to one telemetry period plus the latency old. Each tick therefore carries the last
good state from its sample time t0 to the control instant t1 before the law sees it:

* With the inputs known (``manual-rc``, ``manual-control``: the daemon knows the tau it sent,
  after quantisation), the 3-DOF model of eq. (1)-(2) is integrated with RK4 in steps of at most
  ``max_step`` (20 ms: one or two per tick), holding each recorded input over its own
  interval::

      eta_dot = R(psi) nu,    M nu_dot + C(nu) nu + D nu = tau                         (1)-(2)

* Without them (``guided-rate``: the autopilot's own loops make tau), or on a profile that
  declares its model approximate (integral action: :attr:`VesselModel.approximate`), the body
  velocities are held and the pose follows exactly, turning at constant r (a constant-turn-rate
  model)::

      psi(t) = psi0 + r t
      x(t)   = x0 + (u (sin psi(t) - sin psi0) + v (cos psi(t) - cos psi0)) / r
      y(t)   = y0 + (v (sin psi(t) - sin psi0) - u (cos psi(t) - cos psi0)) / r

The state's velocities are over ground; with a current the model's damping acts on the velocity
relative to the water, so the model prediction is slightly off in a current (by d11 V_c / m11
in surge acceleration). Over the tens of milliseconds it bridges that is small, and the next
sample corrects it.

Why not the model on an approximate profile: its integral action takes up the model's
mismatch in the law, but the prediction would integrate the bare model. On ArduPilot's
motorboat at 1 m/s the profile's damping (d11 = 2.5 N s/m, the secant at 5 m/s) against the
0.8 N actually sent predicts -1.7 m/s^2: over the 20-40 ms bridged, u read 0.03-0.07 m/s low,
and the law held the predicted u at 1.00 m/s while the boat ran 1.03-1.05 m/s over ground
(benchmarks/results/ardupilot.md, tight-corners and harbour-tour in manual-rc; guided-rate,
which already held the velocities, ran 0.99-1.00).

The horizon is capped at ``MAX_HORIZON_S``: beyond it the daemon is in failsafe anyway.

Pure: no I/O.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from .controller import VesselState
from .dynamics import Plant
from .vessel import VesselModel

MAX_HORIZON_S = 1.0  # longest prediction (s)
MAX_STEP_S = 0.02  # RK4 step of the model prediction (s): one or two steps per tick
HISTORY_S = 2.0  # how much input history is kept (s)


@dataclass(frozen=True)
class InputSample:
    """An input applied from ``t`` until the next sample (ZOH)."""

    t: float  # s, our clock
    tau_u: float  # N
    tau_r: float  # N m


class InputHistory:
    """The inputs the daemon sent, as a piecewise-constant signal of time."""

    def __init__(self, keep_s: float = HISTORY_S) -> None:
        self.keep_s = keep_s
        self._samples: deque[InputSample] = deque()

    def record(self, t: float, tau_u: float, tau_r: float) -> None:
        while self._samples and self._samples[-1].t >= t:
            self._samples.pop()  # time went backwards or repeated: the newest wins
        self._samples.append(InputSample(t, tau_u, tau_r))
        while len(self._samples) > 1 and self._samples[1].t < t - self.keep_s:
            self._samples.popleft()

    def clear(self) -> None:
        self._samples.clear()

    def __len__(self) -> int:
        return len(self._samples)

    def segments(self, t0: float, t1: float) -> list[tuple[float, float, float, float]] | None:
        """(start, end, tau_u, tau_r) covering [t0, t1]; None when t0 precedes the history."""
        s = self._samples
        if not s or t0 < s[0].t:
            return None
        # the sample in force at t0: t0 is recent (a telemetry age), so search from the newest
        i = len(s) - 1
        while s[i].t > t0:
            i -= 1
        out = []
        start = t0
        while start < t1:
            end = t1 if i + 1 >= len(s) else min(t1, s[i + 1].t)
            if end > start:
                out.append((start, end, s[i].tau_u, s[i].tau_r))
            start = end
            i += 1
        return out


def predict_kinematic(state: VesselState, dt: float) -> VesselState:
    """Constant body velocities over ``dt`` (s): the exact constant-turn-rate pose."""
    x0, y0, psi0, u, v, r = state.as_tuple()
    psi1 = psi0 + r * dt
    if abs(r * dt) < 1e-9:
        c, s = math.cos(psi0), math.sin(psi0)
        x1 = x0 + (u * c - v * s) * dt
        y1 = y0 + (u * s + v * c) * dt
    else:
        ds = math.sin(psi1) - math.sin(psi0)
        dc = math.cos(psi1) - math.cos(psi0)
        x1 = x0 + (u * ds + v * dc) / r
        y1 = y0 + (v * ds - u * dc) / r
    return VesselState(x1, y1, math.remainder(psi1, 2 * math.pi), u, v, r)


_PLANTS: dict[tuple[int, float], Plant] = {}


def _plant(vessel: VesselModel, dt: float) -> Plant:
    """One plant per hull and step, made once (its clock ``t`` is not used here)."""
    key = (id(vessel), dt)
    plant = _PLANTS.get(key)
    if plant is None or plant.vessel is not vessel:
        plant = _PLANTS[key] = Plant(vessel, dt=dt)
    return plant


def predict_model(
    state: VesselState,
    vessel: VesselModel,
    segments: list[tuple[float, float, float, float]],
    max_step: float = MAX_STEP_S,
) -> VesselState:
    """Integrate eq. (1)-(2) through piecewise-constant inputs with the SITL's own plant (RK4,
    each segment in equal steps <= ``max_step``)."""
    plant = _plant(vessel, max_step)
    st = state.as_tuple()
    for start, end, tau_u, tau_r in segments:
        st = plant.step(st, tau_u, tau_r, end - start)
    x, y, psi, u, v, r = st
    return VesselState(x, y, math.remainder(psi, 2 * math.pi), u, v, r)


def predict(
    state: VesselState,
    t0: float,
    t1: float,
    vessel: VesselModel | None = None,
    inputs: InputHistory | None = None,
    max_horizon: float = MAX_HORIZON_S,
) -> VesselState:
    """The state sampled at ``t0`` carried to ``t1`` (see the module docstring).

    Uses the model when ``vessel`` and ``inputs`` are given, the inputs cover [t0, t1] and
    the profile does not declare its model approximate (:attr:`VesselModel.approximate`);
    otherwise constant body velocities. ``t1 <= t0`` returns the state unchanged.
    """
    dt = min(t1 - t0, max_horizon)
    if not dt > 0.0:
        return state
    t1 = t0 + dt
    if vessel is not None and inputs is not None and not vessel.approximate:
        segs = inputs.segments(t0, t1)
        if segs is not None:
            return predict_model(state, vessel, segs)
    return predict_kinematic(state, dt)
