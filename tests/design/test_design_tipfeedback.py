"""Tests of flexcontrol.design.tipfeedback: the redefined output is minimum phase, the tip is not,
and the PD on it is robust and stable on the exact plant."""

from __future__ import annotations

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.design import loop_margins
from flexcontrol.design.tipfeedback import critical_alpha, design_redefined_output, redefined_output_matrix
from flexcontrol.linear.system import linearize_matrices
from flexcontrol.linear.zeros import invariant_zeros, tip_zeros

THETA = (0.5, 0.5)


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


def _max_real_zero(arm, alpha):
    lm = linearize_matrices(arm, THETA)
    C = np.hstack([redefined_output_matrix(arm, alpha), np.zeros((2, arm.nq))])
    z = np.asarray(invariant_zeros(lm.A, lm.B, C, np.zeros((2, 2))), dtype=complex)
    return float(np.max(z[np.abs(z) < 1e6].real))


def test_output_matrix_is_joint_plus_scaled_tip_deflection(arm):
    C = redefined_output_matrix(arm, 1.0)
    n1 = arm.modes[0].n
    np.testing.assert_allclose(C[:, :2], np.eye(2))
    np.testing.assert_allclose(C[0, 2:2 + n1], np.asarray(arm.modes[0].phi_e) / arm.lengths[0], rtol=1e-15)


def test_reflected_tip_minimum_phase_tip_not(arm):
    assert not tip_zeros(arm, THETA).minimum_phase                # the tip itself: RHP zeros
    assert _max_real_zero(arm, 1.0) > 1.0                         # alpha = 1: a real zero near +125 1/s
    # the reflected tip: zeros on the imaginary axis (no structural damping), none to the right;
    # 1e-6 of the largest finite zero (~100 1/s) is rounding
    assert _max_real_zero(arm, -1.0) < 1e-4
    a = critical_alpha(arm, THETA)
    assert -1.0 <= a < 1.0
    assert _max_real_zero(arm, a) < 1e-4 and _max_real_zero(arm, min(a + 0.05, 1.0)) > 1e-3


def test_redefined_output_design_is_robust_and_runs_on_the_exact_plant(arm):
    d = design_redefined_output(arm, theta_ref=THETA)
    assert d.stable and d.info["minimum_phase"] and d.info["alpha"] < d.info["alpha_critical"]
    m = loop_margins(arm, d, disk=False, peaks=False)
    assert m.one_sample_delay_stable
    assert all(c.gain_margin_upper >= 2 and c.phase_margin_deg >= 30 for c in m.channels.values())
    plant = Arm.from_preset(model="exact")
    tr = simulate(plant, np.zeros(plant.nq), duration=4.0, controller=d)
    assert tr.success, tr.message
    # halfway there at least after 4 s (the tuned PD on y is slow: decay rate ~0.5 1/s)
    assert abs(tr.q[-1, 1] - THETA[1]) < 0.5 * THETA[1]


def test_alpha_with_rhp_zeros_is_refused(arm):
    from flexcontrol import InputError

    with pytest.raises(InputError) as err:
        design_redefined_output(arm, theta_ref=THETA, alpha=1.0)
    assert err.value.field == "alpha"
