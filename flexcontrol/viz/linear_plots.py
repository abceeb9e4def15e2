"""Plots of linear analyses: modal frequencies and damping, pole-zero maps.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.linear.zeros import tip_zeros
>>> from flexcontrol.viz.linear_plots import plot_pole_zero
>>> plot_pole_zero(tip_zeros(Arm.from_preset(), (0.0, 0.5))).axes[0].get_xlabel()
'real part (1/s)'
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_modal", "plot_pole_zero"]

def plot_modal(result: ModalResult, *, title: str | None = None):
    """Natural frequency (Hz) and damping ratio against the elbow angle (rad).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> from flexcontrol.linear.modal import modal_analysis
    >>> fig = plot_modal(modal_analysis(Arm.from_preset(), [0.0, 1.0], joints="pinned"))
    >>> [a.get_xlabel() for a in fig.axes]
    ['elbow angle theta2 (rad)', 'elbow angle theta2 (rad)']
    """
    from flexcontrol.viz.plotting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8), layout="constrained")
    for j in range(result.frequencies_hz.shape[1]):
        ax[0].plot(result.theta2, result.frequencies_hz[:, j], "o-", ms=3, label=f"mode {j + 1}")
        ax[1].plot(result.theta2, result.damping[:, j], "o-", ms=3, label=f"mode {j + 1}")
    ax[0].set(xlabel="elbow angle theta2 (rad)", ylabel="natural frequency (Hz)", yscale="log")
    ax[1].set(xlabel="elbow angle theta2 (rad)", ylabel="damping ratio (-)")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.suptitle(title or f"Modes with {result.joints} joints")
    return fig


def plot_pole_zero(result: ZerosResult, *, title: str | None = None):
    """Pole-zero map (1/s) of the torque-to-tip channel; right-half-plane zeros highlighted.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> from flexcontrol.linear.zeros import tip_zeros
    >>> fig = plot_pole_zero(tip_zeros(Arm.from_preset(), (0.0, 0.5)))
    >>> fig.axes[0].get_xlabel()
    'real part (1/s)'
    """
    from flexcontrol.viz.plotting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 5), layout="constrained")
    p, z = np.asarray(result.poles), np.asarray(result.zeros, dtype=complex)
    ax.plot(p.real, p.imag, "x", ms=8, label="poles")
    lhp = z[z.real <= 0]
    rhp = np.asarray(result.rhp, dtype=complex)
    ax.plot(lhp.real, lhp.imag, "o", mfc="none", ms=8, label="zeros")
    if rhp.size:
        ax.plot(rhp.real, rhp.imag, "o", color="#d62728", mfc="none", ms=9, mew=2, label="RHP zeros")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set(xlabel="real part (1/s)", ylabel="imaginary part (1/s)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    th = result.theta
    ax.set_title(title or f"torque to {result.output} at theta = ({th[0]:.3g}, {th[1]:.3g}) rad")
    return fig
