"""In-process closed loop: the controller on the SITL's plant, with no MAVLink.

Two ways to run the controller (``mode``):

* ``zoh`` (default): a digital controller. Every ``control_dt`` the law is evaluated once and
  its output held while the plant is integrated (RK4 at ``plant_dt``); s advances by the held
  s_dot.
* ``continuous``: the law is evaluated inside every RK4 stage, with s a state of the integrator,
  as the paper's continuous-time analysis assumes. The RK4 step is ``control_dt``.

A guidance law with internal states (ILOS, ALOS) has them advanced like s: by z_dot dt in zoh
mode, as states of the integrator in continuous mode. Their history is in
``result.extras["guidance_state"]``, shape (rows, n_states).

One boat runs on floats through the batch engine (:func:`usv_companion.batch.simulate_batch`),
so it is stepped by the same code as a vectorised Monte Carlo run (``tests/test_batch.py``
checks the float and the array paths agree to 1e-9). Two options of that engine:

* ``current_observer``: a :class:`usv_companion.current_observer.CurrentObserver` (default
  gains) estimates the current from the ground velocity the law sees, and the law uses the
  estimate (``Reference.current`` of :func:`usv_companion.controller.control_law`); its state
  is advanced like s (by its rate times dt in zoh mode, as states of the integrator in
  continuous mode). History in
  ``result.extras["observer_state"]``, shape (rows, 4): u_hat, v_hat, V_n_hat, V_e_hat.
* ``speed_governor``: a :class:`usv_companion.speed_governor.SpeedGovernor` (defaults) scales
  u_d down while the yaw moment saturates (zoh mode only); the ``u_d`` column is the scaled one.

Runs are deterministic.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .backstepping import BacksteppingGains
from .batch import SETTLE_Y_E_M, BatchConfig, ControlMode, InitialStates, simulate_batch
from .columns import LOG_COLUMNS
from .controller import VesselState
from .current_observer import CurrentObserver
from .guidance import LookAhead, make_guidance
from .mission.model import Mission
from .speed_governor import SpeedGovernor
from .vessel import VesselModel

SETTLE_Y_E_FINE_M = 0.01  # m
SETTLE_X_E_M = 0.1  # m
SETTLE_U_M_S = 0.05  # m/s


@dataclass(frozen=True)
class SimConfig:
    """How to run a simulation."""

    duration: float = 60.0  # s
    control_dt: float = 0.02  # controller period (s), 50 Hz as the daemon
    mode: ControlMode = "zoh"
    plant_dt: float = 0.01  # RK4 step of the plant in zoh mode (s)
    current_ned: tuple[float, float] = (0.0, 0.0)  # m/s
    saturation_aware: bool = False  # u_dot from the applied tau_u (controller.control_law)
    current_observer: bool = False  # estimate the current, hand it to the law (module docstring)
    speed_governor: bool = False  # slow down while tau_r saturates (zoh only; module docstring)


@dataclass
class SimResult:
    """The logged run: one row per control instant, columns of :data:`LOG_COLUMNS`."""

    columns: dict[str, np.ndarray]
    mission: Mission
    vessel: VesselModel
    guidance: LookAhead
    config: SimConfig
    saturated_time_s: float = 0.0
    extras: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]

    def metrics(self) -> dict[str, Any]:
        """The figures of ``simulate --json`` (SI units, radians, None where never settled)."""
        c = self.columns
        t = c["t"]
        u_err = c["u"] - c["u_d"]
        y_settle = settle_time(t, c["y_e"], SETTLE_Y_E_M)
        after = t >= y_settle if y_settle is not None else np.zeros_like(t, dtype=bool)
        return {
            "mission": self.mission.name,
            "vessel": self.vessel.name,
            "guidance": self.guidance.name,
            "control": self.config.mode,
            "control_dt_s": self.config.control_dt,
            "duration_s": float(t[-1]),
            "y_e_settle_s": y_settle,
            "y_e_settle_fine_s": settle_time(t, c["y_e"], SETTLE_Y_E_FINE_M),
            "x_e_settle_s": settle_time(t, c["x_e"], SETTLE_X_E_M),
            "u_settle_s": settle_time(t, u_err, SETTLE_U_M_S),
            "final": {
                "x_e": float(c["x_e"][-1]),
                "y_e": float(c["y_e"][-1]),
                "phi_e": float(c["phi_e"][-1]),
                "u": float(c["u"][-1]),
            },
            "peak_tau_u": float(np.max(np.abs(c["tau_u"]))),
            "peak_tau_r": float(np.max(np.abs(c["tau_r"]))),
            "y_e_rms_m": float(np.sqrt(np.mean(c["y_e"] ** 2))),
            "y_e_rms_after_settle_m": (
                float(np.sqrt(np.mean(c["y_e"][after] ** 2))) if np.any(after) else None
            ),
            "saturated_s": self.saturated_time_s,
        }


def settle_time(t: np.ndarray, err: np.ndarray, bound: float) -> float | None:
    """First time after which |err| stays below ``bound``; None if it is not below at the end."""
    outside = np.flatnonzero(~(np.abs(err) < bound))
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    if last + 1 >= len(t):
        return None
    return float(t[last + 1])


def default_initial(mission: Mission) -> VesselState:
    """The mission's start state, or at rest at the start of the path, heading along it."""
    if mission.initial is not None:
        return mission.initial
    g = mission.path.eval(0.0)
    return VesselState(g.x, g.y, g.phi, 0.0, 0.0, 0.0)


def simulate(
    mission: Mission,
    vessel: VesselModel,
    guidance: LookAhead | str | None = None,
    config: SimConfig | None = None,
    gains: BacksteppingGains | None = None,
    initial: VesselState | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> SimResult:
    """Run the closed loop of one boat and log it (see the module docstring for the two modes).

    One boat on floats through the engine of :func:`usv_companion.batch.simulate_batch`, so the
    single-boat and the vectorised runs share every line of the stepping. ``guidance`` is a law,
    a name of :data:`usv_companion.guidance.GUIDANCE_LAWS` (built from the mission's law by
    :func:`usv_companion.guidance.make_guidance`), or None for the mission's.
    """
    cfg = config or SimConfig()
    if isinstance(guidance, str):
        guidance = make_guidance(guidance, mission.guidance)
    law_g = guidance or mission.guidance
    start = initial or default_initial(mission)
    batch_cfg = BatchConfig(
        duration=cfg.duration,
        control_dt=cfg.control_dt,
        plant_dt=cfg.plant_dt,
        mode=cfg.mode,
        current_ned=cfg.current_ned,
        saturation_aware=cfg.saturation_aware,
        log_columns=LOG_COLUMNS[1:],
        end=mission.end,
        stop_when_done=True,
    )
    res = simulate_batch(
        mission.path,
        mission.speeds,
        vessel,
        law_g,
        gains or mission.gains,
        InitialStates.single(start, mission.s0),
        batch_cfg,
        progress=progress,
        observer=CurrentObserver() if cfg.current_observer else None,
        governor=SpeedGovernor() if cfg.speed_governor else None,
    )
    columns = {"t": res.t, **{name: res.columns[name][:, 0] for name in LOG_COLUMNS[1:]}}
    extras: dict[str, Any] = {
        "guidance_state": res.guidance_state[:, 0, :],
        "observer_state": res.observer_state[:, 0, :],
    }
    return SimResult(
        columns,
        mission,
        vessel,
        law_g,
        cfg,
        saturated_time_s=float(res.saturated_s[0]),
        extras=extras,
    )


def stderr_progress() -> Callable[[float, float], None] | None:
    """A progress callback that draws a bar on stderr when it is a terminal, else None."""
    if not sys.stderr.isatty():
        return None

    def show(t: float, total: float) -> None:
        frac = min(1.0, t / total) if total > 0 else 1.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\rsimulating [{bar:<30}] {t:6.1f}/{total:.0f} s")
        if frac >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def write_csv(result: SimResult, file: str) -> None:
    """The run log: a header row, then one row per control instant."""
    arr = np.column_stack([result.columns[c] for c in LOG_COLUMNS])
    np.savetxt(file, arr, delimiter=",", header=",".join(LOG_COLUMNS), comments="", fmt="%.9g")
