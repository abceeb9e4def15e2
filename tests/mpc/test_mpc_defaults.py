"""Tests of the default MPC of flexcontrol.mpc.build: the default DLQR's weights and terminal
cost, its set-point transition as a moving reference, and the move it makes on a truer plant."""

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.design.lqr import design_lqr
from flexcontrol.mpc import build

RATE = 100.0  # Hz, the MPC default
TARGET = (0.5, 0.5)  # rad


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


@pytest.fixture(scope="module")
def dlqr(arm):
    return design_lqr(arm, theta_ref=TARGET, discrete=True, rate=RATE, transition=None)


def test_unconstrained_lmpc_applies_the_dlqr_torques(arm, dlqr):
    # no active constraint and a fixed reference: the horizon with the Riccati terminal cost is
    # the infinite-horizon DLQR (python-control's dlqr on the same ZOH model and weights)
    mpc = build("lmpc", arm, target=TARGET, horizon=20, modal_deflection=None, transition=None)
    rng = np.random.default_rng(1)
    x_ref = dlqr.x_ref
    for _ in range(4):
        x = x_ref + np.concatenate([rng.normal(0, 0.05, 2), rng.normal(0, 1e-3, arm.nq - 2), np.zeros(arm.nq)])
        mpc.reset()
        u = mpc(0.0, x)
        u_lqr = -dlqr.gain @ (x - x_ref)
        # two Riccati solvers and the MPC terminal weight's 1e-9 regulariser agree to ~1e-6
        # relative; DAQP's solution is exact to 1e-6 N m
        assert np.allclose(u, u_lqr, rtol=1e-4, atol=1e-5)


def test_reference_follows_the_lqr_transition(arm):
    mpc = build("lmpc", arm, target=TARGET, horizon=10)
    p = mpc.problem
    default = design_lqr(arm, theta_ref=TARGET, discrete=True, rate=RATE).controller.transition
    # the same rule as the default LQR at the MPC rate (same duration for this move)
    assert p.transition.duration_for(TARGET) == pytest.approx(default.duration_for(TARGET), rel=1e-12)
    T = p.transition.duration_for(np.array([0.4, 0.7]))
    th0 = np.array([0.1, -0.2])
    start = p.transition_start(3, th0)
    k_mid = 3 + T * RATE / 2
    X, U = p.reference_window(3, int(np.ceil(T * RATE)) + 5, start)
    assert np.allclose(X[0, :2], th0, atol=0.0) and np.allclose(X[-1, :2], TARGET, atol=1e-15)
    # the quintic s^3 (10 - 15 s + 6 s^2) at s = 1/2 is 1/2 (k_mid may fall between samples:
    # the rate at mid-move is 1.875 / T rad/rad per s, i.e. under 1 % of the move per sample)
    j = int(round(k_mid)) - 3
    assert np.allclose(X[j, :2], th0 + 0.5 * (np.asarray(TARGET) - th0), atol=0.01 * 0.7)
    assert np.all(X[:, 2:] == p.x_ref[-1, 2:]) and np.all(U == 0.0)


@pytest.mark.parametrize("kind", ["lmpc", "nmpc-rti"])
def test_default_mpc_settles_on_the_exact_plant(arm, kind):
    from flexcontrol.model import plant_from_spec

    plant = plant_from_spec(arm, "exact:3")
    lim = (1.0, 0.5)
    mpc = build(kind, arm, target=TARGET, horizon=20, torque_limit=lim)
    tr = simulate(plant, np.zeros(plant.nq), duration=3.0, controller=mpc)
    st = mpc.statistics().summary()
    assert tr.success and st["fallbacks"] == 0
    # the acceptance figure: within 0.01 rad of the target at 3 s (measured: about 6e-4 rad)
    assert np.max(np.abs(tr.q[-1, :2] - TARGET)) < 0.01
    # torques within the limits (clipped exactly by the controller)
    assert np.all(np.abs(tr.u) <= np.asarray(lim) + 1e-12)
