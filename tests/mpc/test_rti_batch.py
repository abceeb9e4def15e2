"""The RTI's shooting map in one compiled call (flexcontrol.mpc.shooting_batch) against CasADi's
own evaluation of the same RK4 step, and the RTI's use of it (linearisation and shift)."""

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.model.native import compiler_available
from flexcontrol.mpc.base import rk4_step_function
from flexcontrol.mpc.shooting_batch import rk4_batch

pytestmark = pytest.mark.skipif(compiler_available() is None, reason="needs a C compiler")


def test_the_rti_shift_simulates_the_last_state_with_the_batch():
    from flexcontrol.controllers import build

    ctrl = build("nmpc-rti", Arm.from_preset(), target=(0.3, 0.2), horizon=10)
    solver = ctrl.design._rti
    assert solver._batch is not None and solver._F is None  # nothing but the batch library was built
    N, nx = 10, 12
    X = np.zeros((N + 1, nx))
    X[-1, :2] = (0.3, 0.2)
    U = np.full((N, 2), 0.01)
    solver.shift(X, U)
    ref = np.asarray(rk4_step_function(Arm.from_preset(), solver.problem.dt, solver._rk4_steps,
                                       compiled=False)(X[-1], U[-1])[0]).ravel()
    np.testing.assert_allclose(solver.Xg[-1], ref, rtol=1e-12, atol=1e-14)


class _NonKinematicArm:
    """An ODE whose first half is not the state's second half (the generic path of the C loop)."""

    nq = 2

    def casadi_function(self, name):
        import casadi as ca

        assert name == "ode"
        x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
        xd = ca.vertcat(ca.sin(x[1]) + 0.3 * x[2] * u[0], x[0] * x[3] - u[1], ca.cos(x[0] + x[2]), x[1] ** 2 + u[0] * u[1])
        return ca.Function("ode", [x, u], [xd])


@pytest.mark.parametrize("arm", [Arm.from_preset(), _NonKinematicArm()], ids=["kinematic", "generic"])
def test_the_batch_equals_casadis_rk4_step(arm):
    """Both paths of the C loop (the preset's kinematic ODE, a generic one) against CasADi's
    Jacobian of the unrolled RK4 steps in its virtual machine (nothing compiled)."""
    from flexcontrol.mpc.shooting_batch import ode_jacobian_function

    assert ode_jacobian_function(arm)[1] is isinstance(arm, Arm)
    batch = rk4_batch(arm, 0.01, 2)
    F = rk4_step_function(arm, 0.01, 2, compiled=False)
    nq = arm.nq
    rng = np.random.default_rng(2)
    X = np.c_[rng.uniform(-1, 1, (7, 2)), rng.uniform(-1e-3, 1e-3, (7, nq - 2)), rng.uniform(-1, 1, (7, nq))]
    U = rng.uniform(-0.5, 0.5, (7, 2))
    xn, A, B = batch(X, U)
    for k in range(7):
        ref = [np.asarray(v) for v in F(X[k], U[k])]
        # the same derivative, summed in another order: round-off of a few operations on values
        # of order 1 (the states are the same operations in the same order)
        np.testing.assert_allclose(xn[k], ref[0].ravel(), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(A[k], ref[1], rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(B[k], ref[2], rtol=1e-11, atol=1e-13)
