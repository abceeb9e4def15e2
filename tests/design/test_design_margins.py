"""Tests of flexcontrol.design.margins against the closed-loop eigenvalues (independent scans)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.design import design_lqr, design_pd, loop_margins
from flexcontrol.linear.system import linearize_matrices

TARGET = (0.5, 0.5)


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


@pytest.fixture(scope="module")
def static_designs(arm):
    return {"pd": design_pd(arm, theta_ref=TARGET), "dlqr": design_lqr(arm, theta_ref=TARGET, discrete=True),
            "lqr": design_lqr(arm, theta_ref=TARGET)}


def _radius(arm, d, channel, k, delay=0):
    """Spectral radius of the ZOH loop with torque factor k (and ``delay`` samples) on one channel."""
    lm = linearize_matrices(arm, d.theta, dt=1.0 / d.rate)
    A, B, K = lm.A, lm.B, d.gain
    g = np.ones(2)
    g[channel] = k
    if delay == 0:
        return float(np.max(np.abs(np.linalg.eigvals(A - B @ np.diag(g) @ K))))
    n = A.shape[0]
    N = n + delay
    M = np.zeros((N, N))
    other = 1 - channel
    M[:n, :n] = A - np.outer(B[:, other], K[other])
    M[:n, N - 1] = B[:, channel]                     # oldest stored torque reaches the plant
    M[n, :n] = -k * K[channel]
    for j in range(1, delay):
        M[n + j, n + j - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.mark.parametrize("name", ["pd", "dlqr", "lqr"])
def test_gain_margins_match_the_eigenvalue_boundary(arm, static_designs, name):
    d = static_designs[name]
    m = loop_margins(arm, d)
    assert m.success and m.spectral_radius < 1
    for i, ch in enumerate(("tau1", "tau2")):
        lo, hi = m[ch].gain_margin_lower, m[ch].gain_margin_upper
        assert 0 <= lo < 1 < hi
        # 1 % either side of each reported boundary: stable inside, unstable outside (the issue's
        # agreement requirement); an infinite margin is checked at 100x.
        if math.isfinite(hi):
            assert _radius(arm, d, i, hi * 0.99) < 1 < _radius(arm, d, i, hi * 1.01), (name, ch, hi)
        else:
            assert _radius(arm, d, i, 100.0) < 1, (name, ch)
        if lo > 0:
            assert _radius(arm, d, i, lo * 1.01) < 1 < _radius(arm, d, i, lo * 0.99), (name, ch, lo)
        top = min(hi, 100.0) * 0.99
        bottom = max(lo * 1.01, 1e-2)
        scan = np.geomspace(bottom, top, 60)
        # no boundary inside the reported interval (a scan finer than the 1 % agreement is not needed
        # to catch a missed crossing: stability changes only at crossings)
        assert all(_radius(arm, d, i, k) < 1 for k in scan), (name, ch)


def test_delay_margin_agrees_with_sample_delays(arm, static_designs):
    d = static_designs["dlqr"]
    m = loop_margins(arm, d)
    T = 1.0 / d.rate
    for i, ch in enumerate(("tau1", "tau2")):
        n = m[ch].delay_margin_s / T
        if n > 40 or abs(n - round(n)) < 0.05:
            continue  # too long to build, or too close to an integer number of samples to tell
        if math.floor(n) >= 1:
            assert _radius(arm, d, i, 1.0, delay=math.floor(n)) < 1, (ch, n)
        assert _radius(arm, d, i, 1.0, delay=math.ceil(n)) > 1, (ch, n)


def test_phase_margins_are_in_range_and_peaks_bound_disk_margin(arm, static_designs):
    for name, d in static_designs.items():
        m = loop_margins(arm, d)
        for ch in ("tau1", "tau2"):
            assert 0 <= m[ch].phase_margin_deg <= 180, (name, ch)
            lo, hi = m[ch].disk_gain_margin
            # the disk is a subset of the true gain interval (small slack for the frequency grid)
            assert m[ch].gain_margin_lower <= lo * (1 + 1e-3) and hi <= m[ch].gain_margin_upper * (1 + 1e-3), (name, ch)
        assert m.sensitivity_peak >= 1 and m.complementary_peak > 0


def test_lqg_loop_includes_the_estimator(arm):
    from flexcontrol.design import design_lqg

    d = design_lqg(arm, theta_ref=TARGET)
    m = loop_margins(arm, d)
    # the loop model closed nominally has exactly the design's closed-loop poles
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(d.loop.closed()))),
                               np.sort(np.abs(d.sampled_poles)), atol=1e-9)
    assert m.success and m["tau1"].gain_margin_upper > 1


def test_unstable_design_reports_status(arm):
    d = design_pd(arm, theta_ref=TARGET, kp=(2.0, 1.0), kd=(0.3, 5.0))   # elbow rate gain 1 kHz cannot realise
    m = loop_margins(arm, d)
    assert not d.stable and not m.success and m.status == "unstable" and not m.channels


@pytest.mark.parametrize("name", ["pd", "dlqr", "lqr"])
def test_disk_margins_equal_python_controls(arm, static_designs, name):
    """The vectorised disk margin on the margins' own response against control.disk_margins on
    the same loop and grid: the same formulas, evaluated at the same frequencies; they differ by
    the response's round-off (a solve per frequency against a batched one), ~1e-15 relative,
    lifted by 1/|1 + L| near the worst frequency: 1e-10 is far below any design decision."""
    import control as ct

    from flexcontrol.design.margins import _channel, frequency_grid

    d = static_designs[name]
    m = loop_margins(arm, d, peaks=False)
    w = frequency_grid(d.loop)
    for i, ch in enumerate(m.channels):
        A, b, c = _channel(d.loop, i)
        L = ct.ss(A, b[:, None], c[None, :], np.zeros((1, 1)), d.loop.dt)
        dm, _, dpm = ct.disk_margins(L, w, skew=0.0)
        assert m[ch].disk_margin == pytest.approx(float(dm), rel=1e-10)
        assert m[ch].disk_phase_margin_deg == pytest.approx(float(dpm), rel=1e-10)
        assert 0.1 < m[ch].disk_margin < 2.0       # a finite margin: the comparison is not of infinities
