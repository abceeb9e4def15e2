"""Plotting helpers (matplotlib, imported lazily, non-interactive backend).

One style for all figures: labelled axes with units, legends, and a fixed colour per
controller (:func:`color_for`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_trajectory", "save_figure", "color_for", "PALETTE"]

PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f"]
_NAMES: dict[str, str] = {}


def color_for(name: str) -> str:
    """A colour fixed per controller name across all figures of a run."""
    if name not in _NAMES:
        _NAMES[name] = PALETTE[len(_NAMES) % len(PALETTE)]
    return _NAMES[name]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_trajectory(arm, tr, *, title: str | None = None):
    """Joint angles, tip deflections, torques and the tip path of one trajectory."""
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(9, 6.5), layout="constrained")
    ax[0, 0].plot(tr.t, tr.q[:, 0], label=r"$\theta_1$")
    ax[0, 0].plot(tr.t, tr.q[:, 1], label=r"$\theta_2$")
    ax[0, 0].set(xlabel="time (s)", ylabel="joint angle (rad)")
    w = arm.tip_deflections(tr.q)
    ax[0, 1].plot(tr.t, 1e3 * w[:, 0], label="link 1")
    ax[0, 1].plot(tr.t, 1e3 * w[:, 1], label="link 2")
    ax[0, 1].set(xlabel="time (s)", ylabel="tip deflection (mm)")
    ax[1, 0].step(tr.t, tr.u[:, 0], where="post", label=r"$\tau_1$")
    ax[1, 0].step(tr.t, tr.u[:, 1], where="post", label=r"$\tau_2$")
    ax[1, 0].set(xlabel="time (s)", ylabel="torque (N m)")
    ax[1, 1].plot(tr.tip[:, 0], tr.tip[:, 1], label="tip path")
    ax[1, 1].plot(tr.tip[:1, 0], tr.tip[:1, 1], "o", label="start")
    ax[1, 1].set(xlabel="x (m)", ylabel="y (m)", aspect="equal")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.suptitle(title or f"{arm.parameters.name}: {tr.status}")
    return fig


def save_figure(fig, path: str | Path) -> Path:
    """Save atomically (PNG at 150 dpi, or vector PDF/SVG) and close the figure."""
    from flexcontrol.io import atomic_path

    p = Path(path)
    with atomic_path(p) as tmp:
        fig.savefig(tmp, format=p.suffix.lstrip("."), dpi=150)
    _plt().close(fig)
    return p
