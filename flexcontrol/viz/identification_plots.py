"""The fit report of an identification: measured against fitted responses, and the residual's spectrum.

:func:`fit_responses` simulates the start and the fitted arm open loop under a record's torques
(from rest at its first angles, as the fit does); :func:`plot_identification` draws, per joint,
the measured, the start arm's and the fitted arm's angle (top), the residual measured - fitted
(middle) and the residual's power spectral density (Welch, bottom) with the fitted arm's
free-joint modal frequencies marked: a residual that is white noise at the encoder's level has no
peaks; a peak at a modal frequency is a mode the fit did not capture (or one the model lacks).

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm, simulate
>>> from flexcontrol.identify import JointRecord, design_excitation, identify
>>> from flexcontrol.identify.data import held
>>> arm = Arm.from_preset()
>>> exc = design_excitation(arm, 2.0)
>>> tr = simulate(arm, np.zeros(6), duration=2.0, torque=held(exc.t, exc.u), dt=exc.step)
>>> rec = JointRecord(tr.t, tr.q[:, :2], tr.u)
>>> fit = identify(rec, arm, max_evaluations=2)
>>> len(plot_identification(rec, fit, arm).axes)
6
"""

from __future__ import annotations

import numpy as np

__all__ = ["fit_responses", "plot_identification", "residual_spectrum"]


def fit_responses(record, fit, arm) -> dict:
    """Joint angles (rad, (n, 2)) of the start arm and of the fitted arm under the record's torques.

    Parameters
    ----------
    record : JointRecord
        The measured record (s, rad, N m).
    fit : Identification
        The result of :func:`flexcontrol.identify.identify` on it.
    arm : Arm
        The start arm (its model kind and mode count are used for both).

    Returns
    -------
    dict
        ``t`` (s, from 0), ``start`` and ``fitted`` (rad, (n, 2); a run that stops early is held at
        its last state), ``status`` (of each run).
    """
    from flexcontrol.identify.data import held
    from flexcontrol.model.arm import Arm
    from flexcontrol.sim.simulator import simulate

    t = record.t - record.t[0]
    torque = held(t, record.u)
    out = {"t": t, "status": {}}
    for key, a in (("start", arm), ("fitted", Arm(fit.parameters, model=arm.model))):
        q0 = np.zeros(a.nq)
        q0[:2] = record.theta[0]
        tr = simulate(a, q0, duration=float(t[-1]), torque=torque, dt=record.step, rtol=1e-10, atol=1e-12)
        th = np.asarray(tr.q[:, :2])
        if len(th) < len(t):
            th = np.vstack([th, np.repeat(th[-1:], len(t) - len(th), axis=0)])
        out[key], out["status"][key] = th[:len(t)], tr.status
    return out


def residual_spectrum(residual: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of each column of ``residual`` (rad), sampled every ``step`` s: ``(f Hz, P rad^2/Hz)``."""
    from scipy.signal import welch

    n = residual.shape[0]
    f, P = welch(residual, fs=1.0 / step, nperseg=min(n, max(256, n // 8)), axis=0, detrend="linear")
    return f, P


def plot_identification(record, fit, arm, *, responses: dict | None = None, title: str | None = None):
    """The fit report figure (see the module): 3 rows (angles, residual, residual PSD) x 2 joints.

    Parameters
    ----------
    record : JointRecord
        The measured record.
    fit : Identification
        Its identification.
    arm : Arm
        The start arm.
    responses : dict, optional
        :func:`fit_responses` of the same arguments (computed if not given).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from flexcontrol.linear.modal import modal_analysis
    from flexcontrol.model.arm import Arm
    from flexcontrol.viz.plotting import figure_legend, pyplot

    r = fit_responses(record, fit, arm) if responses is None else responses
    plt = pyplot()
    fig, ax = plt.subplots(3, 2, figsize=(9.0, 7.5), layout="constrained")
    res = record.theta - r["fitted"]
    f, P = residual_spectrum(res, record.step)
    # free-joint modes at the record's mean elbow angle (the excitation keeps it near its start)
    modes = np.asarray(modal_analysis(Arm(fit.parameters, model=arm.model),
                                      [float(np.mean(record.theta[:, 1]))]).frequencies_hz).ravel()
    for j in range(2):
        a = ax[0, j]
        a.plot(r["t"], record.theta[:, j], color="0.2", lw=1.2, label="measured")
        a.plot(r["t"], r["start"][:, j], color="tab:orange", lw=0.9, ls="--", label="start arm")
        a.plot(r["t"], r["fitted"][:, j], color="tab:blue", lw=0.9, label="fitted arm")
        a.set_title(f"joint {j + 1}")
        a.set_ylabel("angle (rad)")
        ax[1, j].plot(r["t"], 1e3 * res[:, j], color="tab:blue", lw=0.7)
        ax[1, j].set_ylabel("measured - fitted (mrad)")
        ax[1, j].set_xlabel("time (s)")
        ax[2, j].loglog(f[1:], P[1:, j], color="tab:blue", lw=0.8)
        for fm in modes[np.isfinite(modes) & (modes < f[-1])]:
            ax[2, j].axvline(fm, color="0.6", lw=0.6, ls=":")
        ax[2, j].set_xlabel("frequency (Hz; dotted: fitted arm's modes)")
        ax[2, j].set_ylabel("residual PSD (rad²/Hz)")
    figure_legend(fig, ax[0, :], where="below", ncol=3)
    fig.suptitle(title or f"identification: RMS residual {1e3 * float(np.sqrt(np.mean(res ** 2))):.3g} mrad (unfiltered)")
    return fig
