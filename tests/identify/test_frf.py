"""The frequency-domain start: the linear model's FRF against the linearisation, the H1 estimate
against known filters, the modal fit against an exact mode, and the refusals and fallback on
records that do not allow it."""

import warnings

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.errors import FlexcontrolWarning, InputError
from flexcontrol.identify import JointRecord, design_excitation, frf_estimate, frf_start, held, identify
from flexcontrol.identify.frf import _fit_mode, model_frf
from flexcontrol.linear.modal import modal_analysis


def test_model_frf_is_the_linearisation(arm):
    """model_frf (second-order form from B, K, D) equals the state-space FRF of the exact
    Jacobians (an independent derivation); both are exact linear algebra, so 1e-8 relative."""
    import dataclasses

    from flexcontrol.linear.system import linearize_matrices

    p = arm.parameters
    damped = Arm(dataclasses.replace(p, link1=dataclasses.replace(p.link1, damping=(0.02, 0.02)),
                                     link2=dataclasses.replace(p.link2, damping=(0.02, 0.02))))
    f = np.array([0.3, 1.0, 2.5, 7.0, 15.0])
    H = model_frf(damped, f, curvature=True)
    lm = linearize_matrices(damped, outputs=("joints", "curvature"))
    ref = np.array([lm.C @ np.linalg.solve(2j * np.pi * fk * np.eye(lm.A.shape[0]) - lm.A, lm.B) for fk in f])
    np.testing.assert_allclose(H, ref, rtol=1e-8, atol=1e-12 * np.max(np.abs(ref)))


def test_h1_recovers_known_filters():
    """Two independent white torques through known digital resonators, 1 % output noise: the H1
    estimate matches the filters' response. 120 s at 1 kHz in 2 s segments averages 119 segments,
    so the random error of |H| is about (1 - gamma^2)^0.5 / (2 n)^0.5 < 1 %; 5 % leaves room for
    the Hann window's bias near the resonance (2 % of its 0.75 Hz smearing at 20 Hz)."""
    from scipy.signal import freqz, iirpeak, lfilter

    rng = np.random.default_rng(1)
    n, dt = 120_000, 1e-3
    u = rng.normal(size=(n, 2))
    b1, a1 = iirpeak(20.0, 5.0, fs=1 / dt)
    b2, a2 = [0.2, 0.1], [1.0, -0.5]
    y1 = lfilter(b1, a1, u[:, 0]) + lfilter(b2, a2, u[:, 1])
    y2 = lfilter(b2, a2, u[:, 0])
    y = np.column_stack([y1, y2])
    y += 0.01 * np.std(y, axis=0) * rng.normal(size=y.shape)
    f, H, coh, valid = frf_estimate(JointRecord(np.arange(n) * dt, y, u), 2.0)
    sel = (f > 1) & (f < 100)
    assert valid[sel].all()   # white inputs: both torques excited everywhere
    _, h1 = freqz(b1, a1, worN=f[sel], fs=1 / dt)
    _, h2 = freqz(b2, a2, worN=f[sel], fs=1 / dt)
    np.testing.assert_allclose(np.abs(H[sel, 0, 0]), np.abs(h1), rtol=0.05)
    np.testing.assert_allclose(np.abs(H[sel, 0, 1]), np.abs(h2), rtol=0.05)
    np.testing.assert_allclose(np.abs(H[sel, 1, 0]), np.abs(h2), rtol=0.05)
    assert np.max(np.abs(H[sel, 1, 1])) < 0.05 * np.max(np.abs(h2))   # no path: below the noise
    assert np.median(coh[sel, 1]) > 0.9 and np.all((coh >= 0) & (coh <= 1))


def test_modal_fit_recovers_an_exact_mode():
    """Points of one exact second-order mode plus constants, in two entries: the fit returns its
    frequency and damping to the least-squares tolerance (xtol 1e-10; 1e-6 asserted)."""
    f = np.linspace(9.0, 11.0, 15)
    w, wk, z = 2 * np.pi * f, 2 * np.pi * 10.0, 0.012
    pole = 1.0 / (wk ** 2 - w ** 2 + 2j * z * wk * w)
    G = np.column_stack([3e3 * pole + 0.2, -1e3 * pole + 0.05j])
    fk, zk = _fit_mode(f, G, np.ones_like(G, dtype=float), 7)
    assert fk == pytest.approx(10.0, rel=1e-6) and zk == pytest.approx(0.012, rel=1e-6)


def _damped(arm):
    import dataclasses

    p = arm.parameters
    return Arm(dataclasses.replace(p, link1=dataclasses.replace(p.link1, damping=(0.01, 0.01)),
                                   link2=dataclasses.replace(p.link2, flexural_rigidity=0.85, damping=(0.01, 0.01)),
                                   payload=dataclasses.replace(p.payload, mass=0.15)))


@pytest.fixture(scope="module")
def record20(arm):
    exc = design_excitation(arm, 20.0)
    tr = simulate(_damped(arm), np.zeros(6), duration=exc.duration - exc.step, torque=held(exc.t, exc.u),
                  dt=exc.step)
    return JointRecord(tr.t, tr.q[:, :2], tr.u)


def test_frf_start_finds_the_lowest_mode(arm, record20):
    """On a noise-free 20 s record of an arm that is not the preset (EI2 x0.85, payload 0.15 kg,
    1 % damping), fitted from the preset, the fitted modes include the truth's lowest free-joint
    mode within 3 % (a Welch bin is 0.09 Hz there, 6 % of it; the fit interpolates between bins;
    0.5 % measured) and the start values stay finite and within the unknowns' bounds."""
    fs = frf_start(record20, arm)
    f1 = modal_analysis(_damped(arm), [0.0]).frequencies_hz[0, 0]
    assert np.min(np.abs(fs.modes_hz / f1 - 1)) < 0.03
    assert all(np.isfinite(v) and 0.1 <= v / 1.0 <= 10 for k, v in fs.start.items() if "rigidity" in k)
    assert np.all(np.isfinite(fs.frf)) and fs.frf.shape == (len(fs.frequency_hz), 2, 2)
    assert set(fs.to_dict()) >= {"modes_hz", "damping", "start", "model_hz"}


def test_short_or_silent_records_are_refused(arm, record20):
    short = JointRecord(record20.t[:3000], record20.theta[:3000], record20.u[:3000])
    with pytest.raises(InputError, match="too short for the FRF start") as err:
        frf_start(short, arm)
    assert "\n" not in str(err.value)
    silent = JointRecord(record20.t, record20.theta, np.zeros_like(record20.u))
    with pytest.raises(InputError, match="torque power|coherence"):
        frf_start(silent, arm)


def test_identify_falls_back_to_the_arm_with_a_warning(arm, record20):
    """A record too short for the FRF: identify warns, says why, and starts from the arm's values
    (a fallback is never a different start)."""
    short = JointRecord(record20.t[:3000], record20.theta[:3000], record20.u[:3000])
    with pytest.warns(FlexcontrolWarning, match="no FRF start.*too short"):
        fit = identify(short, arm, start="frf", max_evaluations=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ref = identify(short, arm, start="arm", max_evaluations=1)
    assert fit.start == ref.start and fit.info["frf"]["used"] is False
    with pytest.raises(InputError, match="start"):
        identify(short, arm, start="model")
    with pytest.raises(InputError, match="curvature_weight"):
        identify(short, arm, curvature_weight=-1.0)
