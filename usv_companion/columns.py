"""The run log's columns, defined once.

``simulate --log``, the daemon's ``--log`` run log and the demo's merged log all write
:data:`LOG_COLUMNS` first (SI units: m, rad, m/s, rad/s, N, N m; ``t`` in s from the start or
from ENGAGED); the daemon adds :data:`DAEMON_COLUMNS`, and :data:`OBSERVER_COLUMNS` with
``--current-observer``, and :data:`SHADOW_COLUMNS` with ``--shadow LAW``.
:func:`usv_companion.plot.plot_run` reads them by name.
"""

from __future__ import annotations

LOG_COLUMNS: tuple[str, ...] = (
    "t",  # s
    "x",  # north (m)
    "y",  # east (m)
    "psi",  # yaw (rad)
    "u",  # surge over ground (m/s)
    "v",  # sway over ground (m/s)
    "r",  # yaw rate (rad/s)
    "s",  # path parameter (m)
    "x_e",  # along-track error (m)
    "y_e",  # cross-track error (m)
    "phi_e",  # course error (rad)
    "phi_los",  # LOS angle (rad)
    "theta1",  # u - u_d (m/s)
    "theta2",  # course error less the LOS angle (rad)
    "theta3",  # its rate (rad/s)
    "tau_u",  # applied surge force (N)
    "tau_r",  # applied yaw moment (N m)
    "tau_u_cmd",  # surge force the law asked for (N)
    "tau_r_cmd",  # yaw moment the law asked for (N m)
    "s_dot",  # path-parameter rate (m/s)
    "beta",  # drift angle (rad)
    "u_d",  # desired speed (m/s)
)
DAEMON_COLUMNS: tuple[str, ...] = (
    "wall_time",  # s since the Unix epoch
    "telemetry_age",  # age of the state the law used, at the tick (s)
)
OBSERVER_COLUMNS: tuple[str, ...] = ("current_n_hat", "current_e_hat")  # m/s
# run --shadow LAW: the second law's s (m), y_e (m), tau_u (N), tau_r (N m) and, in guided-rate,
# r_d (rad/s; NaN in the manual outputs), computed on the same state and never sent
SHADOW_COLUMNS: tuple[str, ...] = (
    "shadow_s",
    "shadow_y_e",
    "shadow_tau_u",
    "shadow_tau_r",
    "shadow_r_d",
)
