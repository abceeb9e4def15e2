"""Plotting helpers (matplotlib, imported lazily, non-interactive backend).

One style for all figures: labelled axes with units, legends, and a fixed colour per
controller (:func:`color_for`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_trajectory", "save_figure", "color_for", "pyplot", "fit_to_page", "PALETTE", "COLORS", "STYLE"]

PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f",
           "#bcbd22", "#393b79", "#637939"]

#: Fixed colours of the toolbox's controllers and plans (lower-case names), the same in every figure.
COLORS = {
    "joint pd": PALETTE[0], "pd": PALETTE[0],
    "pole placement": PALETTE[1], "place": PALETTE[1],
    "lqr": PALETTE[2], "dlqr": "#8c6d31",
    "lqg": PALETTE[3],
    "scheduled lqr": PALETTE[4],
    "linear mpc": PALETTE[5], "lmpc": PALETTE[5],
    "nmpc-rti": PALETTE[6], "nmpc": PALETTE[6],
    "input shaping": PALETTE[7],
    "two-time-scale": PALETTE[8],
    "reflected tip": PALETTE[9],
    "inversion": PALETTE[10],
    "computed torque": PALETTE[11],
}


def color_for(name: str) -> str:
    """The colour of controller ``name``: fixed by name, independent of the order of drawing.

    Known names (:data:`COLORS`, case-insensitive, also as a prefix such as "DLQR + inversion")
    have their own colour; other names get a palette entry chosen by a stable hash of the name.

    Examples
    --------
    >>> color_for("DLQR") == color_for("dlqr") == COLORS["dlqr"]
    True
    >>> color_for("my controller") == color_for("my controller")
    True
    """
    import zlib

    key = name.strip().lower()
    if key in COLORS:
        return COLORS[key]
    for known in sorted(COLORS, key=len, reverse=True):
        if key.startswith(known):
            return COLORS[known]
    return PALETTE[zlib.crc32(key.encode()) % len(PALETTE)]


#: Text width of an A4 page with 2 cm margins, inches: figures are laid out at most this wide, so
#: that their type keeps its size in a report.
PAGE_WIDTH_IN = 6.7

#: The house style: no type under 7 pt at the page width, tight bounding boxes (nothing clipped).
STYLE = {"font.size": 8.0, "axes.titlesize": 8.5, "axes.labelsize": 8.0, "legend.fontsize": 7.0,
         "xtick.labelsize": 7.5, "ytick.labelsize": 7.5, "figure.titlesize": 9.0, "savefig.bbox": "tight",
         "savefig.pad_inches": 0.03, "axes.grid": True, "grid.alpha": 0.3}


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend in the house style (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    plt.rcParams.update(STYLE)
    return plt


def fit_to_page(fig) -> None:
    """Shrink ``fig`` to :data:`PAGE_WIDTH_IN` (same aspect) when it is wider: type keeps its point size."""
    w, h = fig.get_size_inches()
    if w > PAGE_WIDTH_IN:
        fig.set_size_inches(PAGE_WIDTH_IN, h * PAGE_WIDTH_IN / w)


def plot_trajectory(arm, tr, *, title: str | None = None):
    """Joint angles, tip deflections, torques and the tip path of one trajectory."""
    plt = pyplot()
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
    fit_to_page(fig)
    with atomic_path(p) as tmp:
        fig.savefig(tmp, format=p.suffix.lstrip("."), dpi=150)
    pyplot().close(fig)
    return p

