"""Plots of a design's loop: Bode and Nyquist of each torque channel, singular values of S and T.

Every curve comes from :mod:`flexcontrol.design.margins` (the same sampled loop, broken at the
plant input with the other channel closed), so the plotted crossings are the reported margins.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design import design_lqr
>>> from flexcontrol.viz.design_plots import plot_loops
>>> arm = Arm.from_preset()
>>> fig = plot_loops(arm, design_lqr(arm, theta_ref=(0.5, 0.5)))
>>> len(fig.axes)
6
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_loops", "loop_responses"]


def loop_responses(design):
    """``(w rad/s, {"tau1": L1, "tau2": L2}, sigma_S, sigma_T)`` on the margins' frequency grid."""
    from flexcontrol.design.margins import _channel, _Response, frequency_grid

    loop = design.loop
    w = frequency_grid(loop)
    L = {}
    for i, name in enumerate(("tau1", "tau2")):
        A, b, c = _channel(loop, i)
        L[name] = _Response(A, b, c, loop.dt)(w)
    n = loop.A.shape[0]
    z = np.exp(1j * w * loop.dt)
    X = np.linalg.solve(z[:, None, None] * np.eye(n)[None] - loop.A[None], np.broadcast_to(loop.B, (len(z),) + loop.B.shape))
    S = np.linalg.inv(np.eye(2)[None] + loop.C[None] @ X)
    sS = np.linalg.svd(S, compute_uv=False)
    sT = np.linalg.svd(np.eye(2)[None] - S, compute_uv=False)
    return w, L, sS, sT


def plot_loops(arm, design, *, title: str | None = None):
    """Bode magnitude and phase and Nyquist plot of each channel's loop; singular values of S, T.

    The gain and phase margins of :func:`~flexcontrol.design.margins.loop_margins` are marked.
    """
    from flexcontrol.design.margins import loop_margins
    from flexcontrol.viz.plotting import pyplot

    plt = pyplot()
    w, L, sS, sT = loop_responses(design)
    m = loop_margins(arm, design, disk=False, peaks=False)
    f = w / (2 * np.pi)
    fig, ax = plt.subplots(2, 3, figsize=(13, 7), layout="constrained")
    for name, Li in L.items():
        c = m.channels.get(name)
        lab = name if c is None else (f"{name}: GM [{c.gain_margin_lower:.2g}, {c.gain_margin_upper:.3g}], "
                                      f"PM {c.phase_margin_deg:.0f} deg")
        ax[0, 0].loglog(f, np.abs(Li), label=lab)
        ax[1, 0].semilogx(f, np.degrees(np.unwrap(np.angle(Li))), label=name)
        ax[0, 1].plot(Li.real, Li.imag, label=name)
    ax[0, 0].axhline(1.0, color="k", lw=0.8)
    ax[0, 0].set(xlabel="frequency (Hz)", ylabel="|L| (-)", title="loop at each torque, other closed")
    ax[1, 0].set(xlabel="frequency (Hz)", ylabel="phase of L (deg)")
    ax[0, 1].plot([-1], [0], "r+", ms=12, mew=2)
    t = np.linspace(0, 2 * np.pi, 200)
    ax[0, 1].plot(np.cos(t), np.sin(t), "k:", lw=0.8)
    ax[0, 1].set(xlabel="Re L", ylabel="Im L", title="Nyquist (zoom on -1)", xlim=(-3, 1), ylim=(-2, 2))
    ax[1, 1].loglog(f, sS[:, 0], label="sigma_max(S)")
    ax[1, 1].loglog(f, sS[:, -1], "--", label="sigma_min(S)")
    ax[1, 1].set(xlabel="frequency (Hz)", ylabel="singular value (-)", title="input sensitivity S")
    ax[0, 2].loglog(f, sT[:, 0], label="sigma_max(T)")
    ax[0, 2].loglog(f, sT[:, -1], "--", label="sigma_min(T)")
    ax[0, 2].set(xlabel="frequency (Hz)", ylabel="singular value (-)", title="complementary sensitivity T")
    ax[1, 2].axis("off")
    ax[1, 2].text(0.0, 0.5, "\n".join([f"rate {m.rate:g} Hz", f"max |z| {m.spectral_radius:.6f}",
                                        f"one sample of delay: {'stable' if m.one_sample_delay_stable else 'UNSTABLE'}"]),
                  va="center", fontsize=10)
    for a in (ax[0, 0], ax[1, 0], ax[0, 1], ax[1, 1], ax[0, 2]):
        a.grid(True, which="both", alpha=0.3)
        a.legend(loc="best", fontsize=7)
    fig.suptitle(title or f"{design.name} at theta = ({design.theta[0]:.3g}, {design.theta[1]:.3g}) rad")
    return fig
