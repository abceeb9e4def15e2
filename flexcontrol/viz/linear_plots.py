"""Plots of linear analyses: modal frequencies and damping, pole-zero maps, and the classification
of transmission zeros they draw (:func:`classify_zeros`).

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.linear.zeros import tip_zeros
>>> from flexcontrol.viz.linear_plots import plot_pole_zero
>>> plot_pole_zero(tip_zeros(Arm.from_preset(), (0.0, 0.5))).axes[0].get_xlabel()
'real part (1/s)'
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from flexcontrol.linear.modal import ModalResult
    from flexcontrol.linear.zeros import ZerosResult

__all__ = ["plot_modal", "plot_pole_zero", "classify_zeros", "ZERO_RTOL"]

#: Zeros within ``ZERO_RTOL`` times the system's scale (its largest pole magnitude, 1/s) of the origin
#: are numerically zero, and those that close to the imaginary axis lie on it. The zeros come from a
#: generalised eigenproblem solved in float64: a double zero at the origin splits into a pair of size
#: about sqrt(eps) ~ 1.5e-8 times the scale (seen: +-2.8e-6 1/s on a 184 1/s system), so a sign test
#: on such a zero's real part is noise. 1e-6 leaves a margin of about 70 over that, and lies five orders
#: below the arm's smallest physical tip zero (about 50 1/s, 0.3 of the scale).
ZERO_RTOL = 1e-6


def classify_zeros(result: ZerosResult, *, rtol: float = ZERO_RTOL) -> dict:
    """Split transmission zeros into ``rhp``, ``lhp``, ``axis`` (on the imaginary axis) and ``origin``.

    Relative to the system's scale ``max |pole|`` (1/s, at least 1): ``origin`` if ``|z| <= rtol *
    scale``, ``axis`` if ``|Re z| <= rtol * scale``, else by the sign of the real part. See
    :data:`ZERO_RTOL` for the reason of the tolerance.

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> r = SimpleNamespace(zeros=np.array([-50.0, 2.5e-6, 1e-12 + 118j, 89.0]), poles=np.array([184j, -184j]))
    >>> {k: v.size for k, v in classify_zeros(r).items()}
    {'rhp': 1, 'lhp': 1, 'axis': 1, 'origin': 1}
    """
    z = np.asarray(result.zeros, dtype=complex).ravel()
    scale = max(1.0, float(np.max(np.abs(np.asarray(result.poles, dtype=complex)), initial=0.0)))
    tol = rtol * scale
    origin = np.abs(z) <= tol
    axis = ~origin & (np.abs(z.real) <= tol)
    rhp = ~origin & ~axis & (z.real > 0)
    lhp = ~origin & ~axis & (z.real < 0)
    return {"rhp": z[rhp], "lhp": z[lhp], "axis": z[axis], "origin": z[origin]}


def plot_modal(result: ModalResult, *, title: str | None = None):
    """Natural frequency (Hz) and damping ratio against the elbow angle (rad).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> from flexcontrol.linear.modal import modal_analysis
    >>> fig = plot_modal(modal_analysis(Arm.from_preset(), [0.0, 1.0], joints="pinned"))
    >>> [a.get_xlabel().startswith("elbow angle") for a in fig.axes]
    [True, True]
    """
    from flexcontrol.viz.plotting import STYLES, figure_legend, pyplot, style_at

    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(6.7, 3.0), layout="constrained")
    for j in range(result.frequencies_hz.shape[1]):
        st = style_at(j, markers=False) | {"marker": STYLES[j % len(STYLES)][2], "ms": 3, "mfc": "none"}
        ax[0].plot(result.theta2, result.frequencies_hz[:, j], **st, label=f"mode {j + 1}")
        ax[1].plot(result.theta2, result.damping[:, j], **st)
    ax[0].set(xlabel=r"elbow angle $\theta_2$ (rad)", ylabel="natural frequency (Hz)", yscale="log")
    ax[1].set(xlabel=r"elbow angle $\theta_2$ (rad)", ylabel="damping ratio (-)")
    figure_legend(fig)
    fig.suptitle(title or f"Modes with {result.joints} joints")
    return fig


def plot_pole_zero(result: ZerosResult, *, title: str | None = None):
    """Pole-zero map (1/s) of the torque-to-tip channel; zeros by :func:`classify_zeros`, right-half-plane ones
    highlighted, numerically zero ones marked as such (not as right-half-plane zeros).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> from flexcontrol.linear.zeros import tip_zeros
    >>> fig = plot_pole_zero(tip_zeros(Arm.from_preset(), (0.0, 0.5)))
    >>> fig.axes[0].get_xlabel()
    'real part (1/s)'
    """
    from flexcontrol.viz.plotting import PALETTE, figure_legend, pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.0), layout="constrained")
    p = np.asarray(result.poles)
    c = classify_zeros(result)
    ax.plot(p.real, p.imag, "x", color=PALETTE[0], ms=7, label="poles")
    for key, style, label in (("lhp", {"marker": "o", "color": PALETTE[2]}, "zeros, left half plane"),
                              ("axis", {"marker": "D", "color": PALETTE[3]}, "zeros on the imaginary axis"),
                              ("origin", {"marker": "s", "color": "0.4"}, "zeros at the origin (numerically zero)"),
                              ("rhp", {"marker": "o", "color": PALETTE[1], "mew": 2}, "zeros, right half plane")):
        if c[key].size:
            ax.plot(c[key].real, c[key].imag, ls="none", mfc="none", ms=8, **style, label=label)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set(xlabel="real part (1/s)", ylabel="imaginary part (1/s)")
    figure_legend(fig, where="right")
    th = result.theta
    ax.set_title(title or rf"torque to {result.output} at $\theta$ = ({th[0]:.3g}, {th[1]:.3g}) rad")
    return fig
