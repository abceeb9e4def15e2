"""Tests of flexcontrol.design.shaping: shaper algebra against the vibration sum, and shaped
designs on the exact plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.design import design_lqr
from flexcontrol.design.metrics import Manoeuvre, manoeuvre_metrics
from flexcontrol.design.shaping import combine, design_shaped, ei, zv, zvd


def _vibration(A, t, f, zeta):
    """|sum_i A_i exp(zeta w t_i) exp(j wd t_i)| (the residual of a damped mode, up to a common factor)."""
    w = 2 * math.pi * f
    wd = w * math.sqrt(1 - zeta ** 2)
    return abs(sum(a * math.exp(zeta * w * ti) * complex(math.cos(wd * ti), math.sin(wd * ti)) for a, ti in zip(A, t)))


@pytest.mark.parametrize("shaper", [zv, zvd])
@pytest.mark.parametrize("f, zeta", [(2.61, 0.0), (1.2, 0.2)])
def test_zero_vibration_at_the_design_mode(shaper, f, zeta):
    A, t = shaper(f, zeta)
    assert math.isclose(sum(A), 1.0, rel_tol=1e-12)
    assert _vibration(A, t, f, zeta) < 1e-12       # rounding only: the sum cancels exactly


def test_zvd_is_flat_and_ei_leaves_v_at_the_design_frequency():
    A, t = zvd(2.0, 0.0)
    # ZVD: zero slope at the design frequency, so a 2 % frequency error leaves O(1e-3): the
    # residual is quadratic in the error, (pi * 0.02)^2 / 4 ~ 1e-3
    assert _vibration(A, t, 2.04, 0.0) < 2e-3 and _vibration(A, t, 2.0, 0.0) < 1e-12
    A, t = ei(2.0, 0.0, V=0.05)
    assert math.isclose(_vibration(A, t, 2.0, 0.0), 0.05, rel_tol=1e-9)   # EI tolerates V at nominal


def test_combined_shaper_cancels_both_modes():
    A, t = combine(zv(1.0, 0.0), zv(3.0, 0.0))
    assert len(A) == 4 and np.all(np.diff(t) >= 0)
    assert _vibration(A, t, 1.0, 0.0) < 1e-12 and _vibration(A, t, 3.0, 0.0) < 1e-12


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


def test_shaped_lqr_leaves_less_vibration_on_its_model_and_settles_on_the_exact_plant(arm):
    man = Manoeuvre(start=(0.0, 0.0), target=(0.5, 0.5), duration=6.0, window=2.0)
    designs = (("plain", design_lqr(arm, theta_ref=man.target)),
               ("zvd", design_shaped(arm, base="lqr", kind="zvd", theta_ref=man.target)))
    out = {}
    for plant in (arm, Arm.from_preset(model="exact")):
        for name, d in designs:
            tr = simulate(plant, np.zeros(plant.nq), duration=man.duration, controller=d)
            assert tr.success, (name, tr.message)
            out[plant.model, name] = manoeuvre_metrics(plant, tr, man)
    # on the design model the shaper cancels the lightly damped 2.6 Hz mode the feedback leaves
    # alone: at least a halving of the residual vibration (measured: a third, 14 against 44 um)
    assert out["explicit", "zvd"]["residual_vibration_m"] < 0.5 * out["explicit", "plain"]["residual_vibration_m"]
    # on the exact plant (axial shortening: the large move's transient is not the design model's)
    # both leave under 20 um (measured 8 and 9 um) and the shaped loop settles within 1 mm in 4 s
    assert max(out["exact", n]["residual_vibration_m"] for n in ("plain", "zvd")) < 2e-5
    assert out["exact", "zvd"]["tip_settling_time_s"] <= 4.0


def test_configuration_dependent_delays_follow_the_elbow(arm):
    d = design_shaped(arm, base="pd", kind="zv", theta_ref=(0.5, 1.5), profile="step")
    tr = d.controller.transition
    grid, rows = (np.asarray(v) for v in tr.delay_table)
    # the left-alone mode's frequency changes with the elbow angle, so do the delays
    assert np.ptp(rows[:, -1]) > 0.01 * np.max(rows[:, -1])
    np.testing.assert_allclose(tr.delays_at(grid[3]), rows[3], rtol=1e-12)
