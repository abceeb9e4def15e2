"""The identification fit report (flexcontrol.viz.identification_plots)."""

import dataclasses

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.identify import JointRecord, design_excitation, identify
from flexcontrol.identify.data import held
from flexcontrol.viz.identification_plots import fit_responses, plot_identification, residual_spectrum


def test_residual_spectrum_integrates_to_the_variance():
    """Parseval: the one-sided Welch PSD of white noise integrates to its variance (2 % for 2e5
    samples: the estimate's relative scatter is about 1 / sqrt(segments) ~ 4 % per bin, far less
    summed over 400 bins)."""
    rng = np.random.default_rng(0)
    r = rng.normal(scale=1e-4, size=(200_000, 2))
    f, P = residual_spectrum(r, 1e-3)
    var = np.trapezoid(P, f, axis=0) if hasattr(np, "trapezoid") else np.trapz(P, f, axis=0)
    assert var == pytest.approx(np.full(2, 1e-8), rel=0.02)


def test_fit_report_shows_the_fitted_arm_closer_than_the_start():
    """A record of an arm with EI of link 2 x0.85 and a 0.15 kg payload, fitted from the preset: the
    fitted arm's response is closer to the record than the start's (by more than a factor of 3 in
    RMS; measured 3.9 after the 25 simulations allowed here, which stop the fit before its last
    stage, so the bound checks that the report shows the fit's progress, not its accuracy), and
    the figure has its six panels."""
    start = Arm.from_preset()
    p = start.parameters
    true = Arm(dataclasses.replace(p, link2=dataclasses.replace(p.link2, flexural_rigidity=0.85),
                                   payload=dataclasses.replace(p.payload, mass=0.15)))
    exc = design_excitation(start, 6.0)
    tr = simulate(true, np.zeros(6), duration=6.0, torque=held(exc.t, exc.u), dt=exc.step)
    rec = JointRecord(tr.t, tr.q[:, :2], tr.u)
    fit = identify(rec, start, max_evaluations=25)
    r = fit_responses(rec, fit, start)
    rms = {k: float(np.sqrt(np.mean((rec.theta - r[k]) ** 2))) for k in ("start", "fitted")}
    assert r["status"] == {"start": "success", "fitted": "success"}
    assert rms["fitted"] < rms["start"] / 3
    fig = plot_identification(rec, fit, start, responses=r)
    assert len(fig.axes) == 6
