"""The spin-up beam of Kane, Ryan & Banerjee (flexcontrol.model.spinup_beam, fem_beam).

Checks: the prescribed hub profile (continuity, its derivatives by finite differences); the
linear model diverges, and only after the hub rate has passed the beam's first clamped-free
frequency (written here from the textbook root 1.8751); the stiffened model stays bounded and
comes to rest after the spin-up; convergence in modes; agreement with the finite-element beam,
its convergence in elements and the third-order size of the difference; errors.
"""

import dataclasses
import functools
import math
import sys
from unittest import mock

import numpy as np
import pytest
from scipy.optimize import brentq

from flexcontrol.errors import InputError, ParameterError
from flexcontrol.model.spinup_beam import SpinupBeam, simulate_spinup

BEAM = SpinupBeam()


@functools.cache
def _spinup(modes, duration):
    """The stiffened default beam's run, made once per process (two tests use the 3-mode, 8 s run)."""
    return simulate_spinup(BEAM, modes=modes, duration=duration)
#: First clamped-free frequency of the default beam, rad/s (beta_1 L = 1.8751, textbook).
OMEGA_1 = 1.8751**2 * math.sqrt(14000.0 / 1.2) / 10.0**2


def test_defaults_are_kane_ryan_banerjee():
    assert BEAM.density == pytest.approx(3000.0 * 4e-4) and BEAM.flexural_rigidity == pytest.approx(7e10 * 2e-7)
    assert BEAM.axial_rigidity == pytest.approx(7e10 * 4e-4)
    assert (BEAM.length, BEAM.spin_time, BEAM.spin_rate) == (10.0, 15.0, 6.0)
    assert BEAM.modes(1).omega[0] == pytest.approx(OMEGA_1, rel=1e-4)   # 1.8751 has 5 digits


def test_hub_profile():
    ts = BEAM.spin_time
    assert float(BEAM.hub_rate(0.0)) == 0.0 and float(BEAM.hub_acceleration(0.0)) == 0.0
    # continuous at the end of the spin-up (angle, rate and acceleration), constant after
    for f in (BEAM.hub_angle, BEAM.hub_rate, BEAM.hub_acceleration):
        assert float(f(ts - 1e-9)) == pytest.approx(float(f(ts + 1e-9)), abs=1e-7)
    assert float(BEAM.hub_rate(20.0)) == 6.0 and float(BEAM.hub_angle(20.0)) == pytest.approx(6.0 * 20 - 45.0)
    t = np.linspace(0.1, 19.9, 199)
    e = 1e-5   # central differences: error ~ e^2 |f'''| ~ 1e-10
    assert np.allclose((BEAM.hub_angle(t + e) - BEAM.hub_angle(t - e)) / (2 * e), BEAM.hub_rate(t), atol=1e-7)
    assert np.allclose((BEAM.hub_rate(t + e) - BEAM.hub_rate(t - e)) / (2 * e), BEAM.hub_acceleration(t), atol=1e-7)


def test_linear_model_diverges_past_the_first_frequency():
    """Kane, Ryan & Banerjee's finding: without the stiffening the beam's first mode has
    ``omega^2 = omega_1^2 - Omega^2``, lost when the hub rate passes omega_1; the run ends."""
    r = simulate_spinup(BEAM, modes=2, shortening=False, duration=15.0)
    assert r.status == "diverged" and not r.success
    assert abs(r.tip_deflection[-1]) == pytest.approx(BEAM.length)   # stopped on the bound, no NaN
    assert np.all(np.isfinite(r.tip_deflection))
    t_cross = brentq(lambda t: float(BEAM.hub_rate(t)) - OMEGA_1, 0.0, BEAM.spin_time)
    assert t_cross < r.t[-1] < BEAM.spin_time


def test_stiffened_model_stays_bounded_and_settles():
    r = simulate_spinup(BEAM, modes=3, duration=20.0)
    assert r.success and r.model == "stiffened:3"
    w = r.tip_deflection
    # lags the hub (negative), by a few per cent of the length at most (0.58 m in the literature)
    assert -0.1 * BEAM.length < r.largest_deflection < 0.0
    # undamped, but the spin-up is slow against the first period (1.65 s): little is left after it
    assert np.max(np.abs(w[r.t > BEAM.spin_time + 1.0])) < 0.02 * np.max(np.abs(w))


def test_convergence_in_modes():
    peaks = {n: _spinup(n, 8.0).largest_deflection for n in (1, 2, 3, 5)}
    err = {n: abs(peaks[n] - peaks[5]) for n in (1, 2, 3)}
    assert err[3] < err[1] and err[3] < err[2]
    assert err[3] < 1e-3 * abs(peaks[5])   # the higher modes carry little of a quasi-static lag


def test_errors():
    with pytest.raises(ParameterError, match="length"):
        SpinupBeam(length=-1.0)
    with pytest.raises(InputError, match="modes"):
        simulate_spinup(BEAM, modes=0)
    with pytest.raises(InputError, match="beam"):
        simulate_spinup("beam")


def test_fem_without_exudyn():
    from flexcontrol.model.fem_beam import simulate_fem_spinup
    from flexcontrol.model.fem_build import FEMUnavailableError

    with mock.patch.dict(sys.modules, {"exudyn": None}), pytest.raises(FEMUnavailableError, match="exudyn"):
        simulate_fem_spinup(BEAM, duration=1.0)


def _difference(a, b):
    n = min(len(a.t), len(b.t))
    assert np.allclose(a.t[:n], b.t[:n])
    return float(np.max(np.abs(a.tip_deflection[:n] - b.tip_deflection[:n])))


def _third_order(peak, length):
    """The assumed-modes kinematics are exact to second order in the deflection; the cables'
    are exact: the two part at third order, ``(w/L)^2 |w|``, about 2 mm at 0.58 m."""
    return (peak / length) ** 2 * abs(peak)


def test_stiffened_model_follows_the_finite_element_beam():
    """Over the first 8 s (the peak lag at 6.8 s): within twice the third-order estimate."""
    pytest.importorskip("exudyn")
    from flexcontrol.model.fem_beam import simulate_fem_spinup

    fem = simulate_fem_spinup(BEAM, elements=8, duration=8.0)
    am = _spinup(3, 8.0)
    assert fem.success and fem.model == "fem:8"
    assert _difference(am, fem) < 2 * _third_order(fem.largest_deflection, BEAM.length)


@pytest.mark.slow
def test_finite_element_beam_converges_and_the_difference_is_third_order():
    pytest.importorskip("exudyn")
    from flexcontrol.model.fem_beam import simulate_fem_spinup

    f8, f16 = (simulate_fem_spinup(BEAM, elements=n, duration=25.0) for n in (8, 16))
    assert f8.success and f16.success
    assert _difference(f8, f16) < 0.05 * _third_order(f16.largest_deflection, BEAM.length)
    am = simulate_spinup(BEAM, modes=4, duration=25.0)
    d15 = _difference(am, f16)
    assert d15 < 2 * _third_order(f16.largest_deflection, BEAM.length)
    # a spin-up twice as slow lags half as much: the difference falls by about 2^3
    slow = dataclasses.replace(BEAM, spin_time=30.0)
    fs, ams = simulate_fem_spinup(slow, elements=8, duration=35.0), simulate_spinup(slow, modes=4, duration=35.0)
    ratio = f16.largest_deflection / fs.largest_deflection
    assert ratio**2 < d15 / _difference(ams, fs) < ratio**4
