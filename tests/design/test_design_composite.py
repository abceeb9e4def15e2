"""Tests of flexcontrol.design.composite (Siciliano & Book two-time-scale control)."""

from __future__ import annotations

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.design import loop_margins
from flexcontrol.design.composite import design_composite

THETA = (0.5, 0.5)


@pytest.fixture(scope="module")
def design():
    return design_composite(Arm.from_preset(), theta_ref=THETA, transition=None)


def test_gain_is_the_controllers_linearisation(design):
    c = design.controller
    c.reset()
    x0 = design.x_ref.copy()
    h = 1e-6
    J = np.zeros_like(design.gain)
    for k in range(len(x0)):
        e = np.zeros(len(x0))
        e[k] = h
        c.reset()
        up = c(0.0, x0 + e)
        c.reset()
        um = c(0.0, x0 - e)
        J[:, k] = -(up - um) / (2 * h)
    # central differences of a smooth map: error ~ h^2 times the third derivative (B(q) is
    # trigonometric in theta2); 1e-6 relative to the largest gain covers it and rounding (1e-10 / h)
    np.testing.assert_allclose(J, design.gain, atol=1e-6 * np.max(np.abs(design.gain)))


def test_composite_is_stable_with_margins_and_runs_on_the_exact_plant(design):
    assert design.stable
    m = loop_margins(design.arm, design, disk=False, peaks=False)
    assert m.one_sample_delay_stable and all(c.gain_margin_upper >= 2 for c in m.channels.values())
    plant = Arm.from_preset(model="exact")
    d = design_composite(Arm.from_preset(), theta_ref=THETA)
    tr = simulate(plant, np.zeros(plant.nq), duration=4.0, controller=d)
    assert tr.success, tr.message
    assert np.all(np.abs(tr.q[-1, :2] - THETA) < np.abs(THETA))   # moving towards the set-point
