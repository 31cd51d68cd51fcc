"""Plots of a run, as the paper's figures 2-5 show it: the trajectory over the desired path and
x_e, y_e, phi_e, u, tau_u, tau_r against time.

matplotlib is an optional extra (``pip install usv-companion[plot]``); it is imported only when
a plot is asked for.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path as FsPath

import numpy as np

from .errors import UsvError
from .paths import Path


def _pyplot():  # type: ignore[no-untyped-def]
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UsvError("plotting needs matplotlib: pip install 'usv-companion[plot]'") from None
    return plt


def plot_run(
    columns: Mapping[str, np.ndarray], path: Path, out_png: str | FsPath, title: str = ""
) -> None:
    """Write a PNG of one run (columns as in :data:`usv_companion.columns.LOG_COLUMNS`).

    The trajectory panel shows east on the horizontal axis and north up, as a chart does.
    """
    plt = _pyplot()
    t = columns["t"]
    fig = plt.figure(figsize=(14, 8), constrained_layout=True)
    grid = fig.add_gridspec(3, 4)
    ax = fig.add_subplot(grid[:, :2])
    pts = path.sample()
    ax.plot(pts[:, 1], pts[:, 0], "k--", lw=1.2, label="desired path")
    ax.plot(columns["y"], columns["x"], "C0", lw=1.6, label="USV trajectory")
    ax.plot(columns["y"][0], columns["x"][0], "o", color="C3", label="start")
    ax.plot(columns["y"][-1], columns["x"][-1], "s", color="C2", label="end")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "path following")
    panels = [
        ("x_e", "x_e (m)", "longitudinal error"),
        ("y_e", "y_e (m)", "lateral error"),
        ("phi_e", "phi_e (rad)", "heading (course) error"),
        ("u", "u (m/s)", "surge speed"),
        ("tau_u", "tau_u (N)", "surge force"),
        ("tau_r", "tau_r (N m)", "yaw moment"),
    ]
    for k, (key, label, name) in enumerate(panels):
        a = fig.add_subplot(grid[k // 2, 2 + k % 2])
        a.plot(t, columns[key], "C0", lw=1.2)
        if key == "u" and "u_d" in columns:
            a.plot(t, columns["u_d"], "k--", lw=0.8, label="u_d")
            a.legend(fontsize=7)
        a.set_xlabel("t (s)")
        a.set_ylabel(label)
        a.set_title(name, fontsize=9)
        a.grid(True, alpha=0.3)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
