"""Plotting helpers (matplotlib, imported lazily, non-interactive backend).

One style for all figures: labelled axes with units, one legend outside the axes
(:func:`figure_legend`), and a fixed colour, line style and marker per controller
(:func:`style_for`, :func:`color_for`) that keep up to 14 controllers apart, also in greyscale.

Examples
--------
>>> plt = pyplot()
>>> fig, ax = plt.subplots(layout="constrained")
>>> for name in ("LQR", "linear MPC"):
...     _ = ax.plot([0.0, 1.0], [0.0, 1.0], label=name, **style_for(name))
>>> len(figure_legend(fig).get_texts())
2
>>> plt.close(fig)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_trajectory", "save_figure", "color_for", "style_for", "style_at", "figure_legend", "pyplot", "fit_to_page",
           "PALETTE", "STYLES", "STYLE_INDEX", "COLORS", "STYLE"]

#: Colour-blind-safe colours: Okabe & Ito (2008) without its pale yellow, then Tol's "muted" scheme
#: (Tol 2021) for the rest; none is confused with another under the common colour-vision deficiencies.
PALETTE = ["#0072B2", "#D55E00", "#009E73", "#E69F00", "#CC79A7", "#56B4E9", "#000000", "#882255",
           "#999933", "#332288", "#44AA99", "#CC6677", "#777777", "#117733"]
_LINESTYLES = ("-", "--", "-.", ":")
_MARKERS = ("o", "s", "^", "D", "v", "x", "+", "*", "P", "X", "<", ">", "h", "d")

#: ``(colour, line style, marker)`` of each style: every pair of line style and marker differs, so the
#: curves stay distinguishable in greyscale and for colour-blind readers.
STYLES = tuple((PALETTE[k], _LINESTYLES[k % len(_LINESTYLES)], _MARKERS[k]) for k in range(len(PALETTE)))

#: Fixed style of the toolbox's controllers and plans (lower-case names), the same in every figure.
STYLE_INDEX = {
    "joint pd": 0, "pd": 0,
    "pole placement": 1, "place": 1,
    "lqr": 2,
    "dlqr": 3,
    "lqg": 4,
    "scheduled lqr": 5,
    "linear mpc": 6, "lmpc": 6,
    "nmpc-rti": 7, "nmpc": 7,
    "input shaping": 8,
    "two-time-scale": 9,
    "reflected tip": 10,
    "inversion": 11,
    "computed torque": 12,
    "linear mpc, no deflection bound": 13,
}
#: The colour of each name of :data:`STYLE_INDEX`.
COLORS = {name: STYLES[k][0] for name, k in STYLE_INDEX.items()}


def _style_index(name: str) -> int:
    import zlib

    key = name.strip().lower()
    if key in STYLE_INDEX:
        return STYLE_INDEX[key]
    for known in sorted(STYLE_INDEX, key=len, reverse=True):
        if key.startswith(known):
            return STYLE_INDEX[known]
    return zlib.crc32(key.encode()) % len(STYLES)


def color_for(name: str) -> str:
    """The colour of controller ``name``: fixed by name, independent of the order of drawing.

    Known names (:data:`STYLE_INDEX`, case-insensitive, also as a prefix such as "DLQR + inversion")
    have their own colour; other names get a palette entry chosen by a stable hash of the name.

    Examples
    --------
    >>> color_for("DLQR") == color_for("dlqr") == COLORS["dlqr"]
    True
    >>> color_for("my controller") == color_for("my controller")
    True
    """
    return STYLES[_style_index(name)][0]


#: Markers per curve when the number of samples is given (:func:`style_at`).
MARKS_PER_CURVE = 8


def style_at(k: int, *, markers: bool = True, linewidth: float = 1.0, n: int | None = None) -> dict:
    """Keyword arguments of ``Axes.plot`` (or ``step``) for the ``k``-th entry of :data:`STYLES`.

    For series without names (mode 1, 2, ...). ``markers=False`` for short data, where every point
    is drawn anyway. With ``n``, the number of samples of the curve, its markers sit at
    :data:`MARKS_PER_CURVE` evenly spaced samples, staggered by ``k`` so that curves on top of each
    other still show theirs (use it for long or noisy time series); without, markers are spaced
    along the drawn path.

    Examples
    --------
    >>> style_at(0)["color"] == PALETTE[0] and style_at(1)["linestyle"] == "--"
    True
    >>> style_at(1, n=800)["markevery"]
    [10, 110, 210, 310, 410, 510, 610, 710]
    """
    k = k % len(STYLES)
    color, ls, marker = STYLES[k]
    out = {"color": color, "linestyle": ls, "linewidth": linewidth}
    if markers:
        if n is None:
            every = (0.013 * k, 0.18)
        else:
            step = max(int(n) // MARKS_PER_CURVE, 1)
            every = [int(i) for i in range(step * (2 * k + 1) // (2 * len(STYLES)), int(n), step)][:MARKS_PER_CURVE]
        out.update(marker=marker, markersize=3.5, markevery=every, markerfacecolor="none", markeredgewidth=0.8)
    return out


def style_for(name: str, *, markers: bool = True, linewidth: float = 1.0, n: int | None = None) -> dict:
    """Keyword arguments of ``Axes.plot`` (or ``step``) that draw controller ``name`` in its fixed style.

    Colour, line style and marker come from :data:`STYLES` by name (see :func:`color_for`), so a
    controller looks the same in every figure; ``n`` (the curve's number of samples) places the
    markers at evenly spaced samples, see :func:`style_at`.

    Examples
    --------
    >>> s = style_for("LQG")
    >>> (s["color"], s["linestyle"], s["marker"]) == STYLES[STYLE_INDEX["lqg"]]
    True
    >>> style_for("joint PD") != style_for("pole placement")
    True
    """
    return style_at(_style_index(name), markers=markers, linewidth=linewidth, n=n)


def _drawn(handle) -> bool:
    """False for an artist that shows nothing (a line whose points are all NaN, an empty collection)."""
    if hasattr(handle, "get_xydata"):
        xy = np.asarray(handle.get_xydata(), dtype=float)
        return bool(xy.size) and bool(np.any(np.all(np.isfinite(xy), axis=-1)))
    if hasattr(handle, "get_offsets") and not hasattr(handle, "get_paths"):
        return len(handle.get_offsets()) > 0
    return True


def figure_legend(fig, axes=None, *, where: str = "below", ncol: int | None = None, title: str | None = None):
    """One legend for the whole figure, outside the axes (below them or to their right), never over data.

    Collects the labelled artists of ``axes`` (default: all axes of ``fig``), drops duplicate labels
    and artists that draw nothing (all-NaN lines), and removes any per-axes legends. The figure
    gets constrained layout if it has no layout engine, so the legend takes its own space.

    Parameters
    ----------
    fig : matplotlib Figure
    axes : iterable of Axes, optional
    where : {"below", "right"}
    ncol : int, optional
        Columns (default: up to 4 below, 1 on the right).
    title : str, optional

    Returns
    -------
    matplotlib.legend.Legend or None
        None when nothing labelled is drawn.

    Examples
    --------
    >>> plt = pyplot()
    >>> fig, ax = plt.subplots(layout="constrained")
    >>> _ = ax.plot([0, 1], [0, 1], label="drawn"); _ = ax.plot([0, 1], [np.nan, np.nan], label="empty")
    >>> [t.get_text() for t in figure_legend(fig).get_texts()]
    ['drawn']
    >>> plt.close(fig)
    """
    if where not in ("below", "right"):
        raise ValueError(f"where must be 'below' or 'right' (got {where!r})")
    if fig.get_layout_engine() is None:
        fig.set_layout_engine("constrained")
    handles, labels = [], []
    for ax in (fig.axes if axes is None else axes):
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        for h, lb in zip(*ax.get_legend_handles_labels()):
            if lb not in labels and _drawn(h):
                handles.append(h)
                labels.append(lb)
    if not handles:
        return None
    if where == "below":
        n = ncol or min(len(handles), 4)
        return fig.legend(handles, labels, loc="outside lower center", ncol=n, title=title, frameon=False)
    return fig.legend(handles, labels, loc="outside right upper", ncol=ncol or 1, title=title, frameon=False)


#: Text width of an A4 page with 2 cm margins, inches: figures are laid out at most this wide, so
#: that their type keeps its size in a report.
PAGE_WIDTH_IN = 6.7

#: The house style: no type under 7 pt at the page width, tight bounding boxes (nothing clipped),
#: fixed-notation tick labels where sensible.
STYLE = {"font.size": 8.0, "axes.titlesize": 8.5, "axes.labelsize": 8.0, "legend.fontsize": 7.0,
         "xtick.labelsize": 7.5, "ytick.labelsize": 7.5, "figure.titlesize": 9.0, "savefig.bbox": "tight",
         "savefig.pad_inches": 0.03, "axes.grid": True, "grid.alpha": 0.3,
         # fixed notation between 1e-3 and 1e5, a typeset "x 10^n" offset beyond (the report's rule for numbers)
         "axes.formatter.limits": (-3, 5), "axes.formatter.use_mathtext": True}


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
    for a in ax.flat:  # each panel names its own curves, beside it (never over them)
        a.grid(True, alpha=0.3)
        a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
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

