"""Tests of flexcontrol.linear (system, modal, zeros): Jacobians, sampling, modes and tip zeros."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from flexcontrol import Arm, InputError
from flexcontrol.linear.modal import modal_analysis
from flexcontrol.linear.system import OUTPUT_GROUPS, linearize, linearize_matrices
from flexcontrol.linear.zeros import invariant_zeros, tip_zeros
from flexcontrol.viz.linear_plots import plot_modal, plot_pole_zero


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


def _fd_jacobians(arm, x, u, h=1e-6):
    """Central differences of the numpy forward dynamics: d(qd, qdd)/d(x, u)."""
    nq = arm.nq

    def f(xx, uu):
        return np.concatenate([xx[nq:], arm.forward_dynamics(xx[:nq], xx[nq:], uu)])

    A = np.empty((2 * nq, 2 * nq))
    B = np.empty((2 * nq, 2))
    for k in range(2 * nq):
        e = np.zeros(2 * nq)
        e[k] = h
        A[:, k] = (f(x + e, u) - f(x - e, u)) / (2 * h)
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        B[:, k] = (f(x, u + e) - f(x, u - e)) / (2 * h)
    return A, B


@pytest.mark.parametrize("point", ["equilibrium", "moving"])
def test_jacobians_match_central_differences(arm, point):
    rng = np.random.default_rng(1)
    if point == "equilibrium":
        x = np.zeros(12)
        x[:2] = (0.3, 0.5)
        u = np.zeros(2)
    else:
        x = np.r_[0.3, 0.5, 1e-3 * rng.standard_normal(4), 0.4, -0.7, 1e-2 * rng.standard_normal(4)]
        u = np.array([0.2, -0.1])
    lm = linearize_matrices(arm, x=x, u=u)
    A_fd, B_fd = _fd_jacobians(arm, x, u)
    # Central differences with h = 1e-6 have truncation error ~h^2 |f'''| ~ 1e-12 |A| and
    # round-off ~eps |f| / h ~ 1e-10 |A|; 1e-6 of the largest entry leaves a wide margin.
    np.testing.assert_allclose(lm.A, A_fd, rtol=0, atol=1e-6 * np.max(np.abs(A_fd)))
    np.testing.assert_allclose(lm.B, B_fd, rtol=0, atol=1e-6 * np.max(np.abs(B_fd)))
    assert lm.is_equilibrium == (point == "equilibrium")


def test_output_jacobians_match_model(arm):
    x = np.r_[0.3, 0.5, 2e-3, -1e-3, 1e-3, 5e-4, np.zeros(6)]
    lm = linearize_matrices(arm, x=x, outputs=("tip", "deflection", "curvature"))
    J = arm.tip_jacobian(x[:6])
    # The tip Jacobian is the same CasADi derivative evaluated two ways: equal to round-off.
    np.testing.assert_allclose(lm.C[:2, :6], J, atol=1e-12)
    np.testing.assert_allclose(lm.y[:2], arm.tip_position(x[:6]), atol=1e-12)
    np.testing.assert_allclose(lm.y[2:4], arm.tip_deflections(x[:6]), atol=1e-12)
    # Root curvature from the mode shapes' second derivative at x = 0.
    k1 = arm.modes[0].shape(0.0, 2) @ x[2:4]
    np.testing.assert_allclose(lm.y[4], k1, rtol=1e-12)
    assert np.all(lm.C[:, 6:] == 0) and np.all(lm.D == 0)


def test_statespace_labels(arm):
    sys = linearize(arm, theta=(0.0, 0.5))
    assert sys.state_labels[:3] == ["theta1", "theta2", "delta11"]
    assert sys.state_labels[6] == "theta1_rate"
    assert sys.input_labels == ["tau1", "tau2"]
    assert sys.output_labels == ["theta1", "theta2", "tip_x", "tip_y", "w1", "w2", "joint2_x", "joint2_y",
                                 "kappa1", "kappa2"]
    assert len(OUTPUT_GROUPS) == 5


def test_zoh_matches_control_sample_system(arm):
    import control as ct

    sysc = linearize(arm, theta=(0.0, 0.5), outputs=("joints",))
    sysd = linearize(arm, theta=(0.0, 0.5), outputs=("joints",), dt=1e-3)
    ref = ct.sample_system(sysc, 1e-3, method="zoh")
    # Two implementations of the same matrix exponential: agreement to ~1e-12 of unit entries.
    np.testing.assert_allclose(sysd.A, ref.A, atol=1e-10)
    np.testing.assert_allclose(sysd.B, ref.B, atol=1e-10)
    assert sysd.dt == 1e-3


def test_open_loop_poles_are_rigid_plus_pinned_modes(arm):
    A = linearize_matrices(arm, theta=(0.0, 0.5)).A
    ev = np.linalg.eigvals(A)
    flex = np.sort(ev.imag[ev.imag > 1.0]) / (2 * np.pi)
    pinned = modal_analysis(arm, [0.5], joints="pinned").frequencies_hz[0]
    # Both are eigenvalues of the same undamped system, computed two ways: ~1e-9 relative.
    np.testing.assert_allclose(flex, pinned, rtol=1e-8)


def test_clamped_frequencies_equal_deflection_block_eigenvalues(arm):
    grid = np.array([-1.0, 0.0, 0.5, 2.0])
    r = modal_analysis(arm, grid, joints="clamped")
    for k, th2 in enumerate(grid):
        B = arm.mass_matrix(np.r_[0.0, th2, np.zeros(4)])
        K = arm.stiffness_matrix
        w2 = scipy.linalg.eigh(K[2:, 2:], B[2:, 2:], eigvals_only=True)
        # Same generalised eigenproblem solved by a different algorithm: round-off only.
        np.testing.assert_allclose(r.frequencies_hz[k], np.sqrt(w2) / (2 * np.pi), rtol=1e-9)
    assert np.allclose(r.damping, 0.0, atol=1e-9)  # the benchmark arm is undamped


def test_pd_modes_are_damped(arm):
    r = modal_analysis(arm, [0.0, 0.5], joints=("pd", 2.0, 0.2))
    assert r.frequencies_hz.shape == (2, 6)
    assert np.all(r.eigenvalues.real <= 1e-9)
    assert np.all(r.damping[:, :2] > 0.05)


def test_tip_has_right_half_plane_zeros(arm):
    z = tip_zeros(arm, (0.0, 0.5))
    assert not z.minimum_phase
    assert np.all(z.rhp.real > 1.0)  # well away from the axis: rad/s scale of the modes
    # The collocated joint channel has no right-half-plane zero (zeros on the axis at most).
    zj = tip_zeros(arm, (0.0, 0.5), output="joints")
    assert np.all(zj.zeros.real < 1e-6)


def test_invariant_zeros_simple_system():
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[2.0, 1.0]])
    z = invariant_zeros(A, B, C, np.zeros((1, 1)))
    np.testing.assert_allclose(z, [-2.0], atol=1e-12)  # numerator s + 2


def test_plots_have_labelled_axes(arm):
    f1 = plot_modal(modal_analysis(arm, [0.0, 1.0]))
    f2 = plot_pole_zero(tip_zeros(arm, (0.0, 0.5)))
    assert all(a.get_xlabel() and a.get_ylabel() for a in f1.axes + f2.axes)


@pytest.mark.parametrize("kwargs, field", [
    (dict(theta=(0.0, 4.0)), "theta[1]"),
    (dict(theta=(0.0,)), "theta"),
    (dict(theta=(0.0, 0.0), x=np.zeros(12)), "theta"),
    (dict(x=np.zeros(5)), "x"),
    (dict(u=(1.0, np.nan)), "u"),
    (dict(dt=-1.0), "dt"),
    (dict(outputs=("elbow",)), "outputs"),
])
def test_bad_input_names_field(arm, kwargs, field):
    with pytest.raises(InputError) as err:
        linearize(arm, **kwargs)
    assert err.value.field == field
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("kwargs, field", [
    (dict(theta2_grid=[0.0, 5.0]), "theta2_grid[1]"),
    (dict(theta2_grid=[0.0], joints="free"), "joints"),
    (dict(theta2_grid=[0.0], joints=("pd", -1.0, 0.1)), "joints.kp"),
])
def test_modal_bad_input(arm, kwargs, field):
    with pytest.raises(InputError) as err:
        modal_analysis(arm, **kwargs)
    assert err.value.field == field
