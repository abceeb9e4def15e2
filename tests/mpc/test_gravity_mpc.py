"""Linear and nonlinear MPC on an arm in a vertical plane (gravity along -y).

The reference is the target's deflected equilibrium and its holding torques; the linear MPC
predicts with the model linearised there (torques as deviations from the holding torques), the
nonlinear MPC with the full model, and the torque limits bound the total torque. Checked: from
rest at another configuration both settle at the target on their design model and, on the exact
model with three modes per link, where the loop's static response to the plant's different sag
predicts (without an active constraint an MPC whose terminal weight is the DARE solution applies
the LQR of that weight, so its static gain is the LQR's).
"""

import dataclasses

import numpy as np
import pytest

import flexcontrol as fc
from flexcontrol.errors import InputError
from flexcontrol.linear.system import linearize_matrices
from flexcontrol.model import plant_from_spec
from flexcontrol.model.parameters import ArmParameters
from flexcontrol.model.plant import state_map
from flexcontrol.mpc import build
from flexcontrol.mpc.problem import MPCProblem
from flexcontrol.mpc.weights import MPCWeights

G = 9.81
TARGET = (0.4, 0.3)
START = (0.3, 0.2)
#: Torque limits, N m, on the total torque: 1.5 and 0.7 N m of margin over the target's holding
#: torques (1.505 and 0.273 N m); the moves stay within them.
LIMIT = (3.0, 1.0)
#: Joint weight of the tests' MPCs, 1/(rad^2 s): the default (the DLQR's weights) leaves a 1.2 s
#: time constant on this arm; 300 settles the move within about 1.1 s (to 1e-3 rad) at 200 Hz (with
#: rate weights of 1 or 10 the 200 Hz loop rings on the design model or destabilises exact:3).
WEIGHTS = MPCWeights(output=300.0, deflection=0.0, rates=0.1, torque=1.0)


@pytest.fixture(scope="module")
def arm():
    """The benchmark with EI 10 N m^2, a 0.1 kg elbow hub and a 20 g payload: a static tip sag
    of 3.5 cm at the target (well inside the model's 12.5 cm validity bound) and a highest mode
    (pinned joints) of 96 Hz, which the MPCs at 200 Hz resolve."""
    p = ArmParameters.from_preset()
    link = {"flexural_rigidity": 10.0, "damping": (0.01, 0.01)}
    return fc.Arm(dataclasses.replace(p, gravity=(0.0, -G), link1=dataclasses.replace(p.link1, **link),
                                      link2=dataclasses.replace(p.link2, **link),
                                      hub2=dataclasses.replace(p.hub2, mass=0.1),
                                      payload=dataclasses.replace(p.payload, mass=0.02)))


@pytest.fixture(scope="module")
def exact3(arm):
    return plant_from_spec(arm, "exact:3")


def _run(plant, mpc, duration=3.0):
    x0, _ = plant.equilibrium(START)
    run = fc.simulate(plant, x0[:plant.nq], x0[plant.nq:], duration=duration, controller=mpc)
    assert run.status == "success", run.message
    assert not np.any(mpc.statistics().fallback)
    assert np.max(np.abs(run.qd[-1])) < 1e-4      # at rest (the runs end at about 2e-6 rad/s)
    return run, np.abs(run.q[-1, :2] - np.asarray(TARGET))


def _predicted_offset(arm, plant, K, u_ref):
    """Static offset (rad) of ``u = u_ref - K (x - x_ref)`` on ``plant`` (as in the designs' test)."""
    x_ref, _ = arm.equilibrium(TARGET)
    xp, up = plant.equilibrium(TARGET)
    d = u_ref - K @ (state_map(arm, plant) @ xp - x_ref) - up
    lm = linearize_matrices(arm, TARGET)
    return np.abs(np.linalg.solve(lm.A - lm.B @ K, lm.B @ d)[:2])


def _check(kind, arm, exact3):
    mpc = build(kind, arm, target=TARGET, horizon=20, rate=200.0, torque_limit=LIMIT, weights=WEIGHTS)
    x_ref, u_hold = arm.equilibrium(TARGET)
    np.testing.assert_allclose(mpc.problem.x_ref[-1], x_ref, rtol=0, atol=0)
    np.testing.assert_allclose(mpc.problem.u_ref[-1], u_hold, rtol=0, atol=0)
    run, err = _run(arm, mpc)
    # on the design model the holding torques are exact: measured 6e-8 rad at 3 s
    assert np.max(err) < 1e-6
    assert np.all(np.abs(run.u) <= np.asarray(LIMIT) + 1e-9)
    # the last torque is the holding torque but for the feedback on the last micro-radians/s
    np.testing.assert_allclose(run.u[-1], u_hold, rtol=0, atol=1e-4)
    # exact:3 sags more than the two-mode model at this load; no integral action, so the loop settles
    # where the LQR's static gain puts it (5.4e-4 rad on theta2); the runs end within 10 % of that
    # linear prediction (measured 7 % for the RTI, whose model is the nonlinear one)
    run3, err3 = _run(exact3, mpc)
    predicted = _predicted_offset(arm, exact3, mpc.problem.lqr_gain, u_hold)
    assert np.max(np.abs(err3 - predicted)) < 0.1 * np.max(predicted), (err3, predicted)
    assert np.max(predicted) < 2e-3


def test_linear_mpc_under_gravity_settles_at_the_target(arm, exact3):
    _check("lmpc", arm, exact3)


@pytest.mark.slow    # compiles the RTI's RK4 map of the loaded arm on a fresh machine (minutes)
def test_rti_under_gravity_settles_at_the_target(arm, exact3):
    _check("nmpc-rti", arm, exact3)


def test_mpc_references_under_gravity_are_checked(arm):
    with pytest.raises(InputError, match="target needs holding torques .* beyond the torque limit"):
        build("lmpc", arm, target=TARGET, horizon=5, torque_limit=(1.0, 1.0))
    x_ref, _ = arm.equilibrium(TARGET)
    with pytest.raises(InputError, match="u_ref must be given with x_ref on an arm under gravity"):
        MPCProblem.create(arm, x_ref=x_ref, horizon=5)
    from flexcontrol.mpc.codegen import export_lmpc, exportable_lmpc

    mpc = exportable_lmpc(MPCProblem.create(arm, target=TARGET, horizon=5))
    with pytest.raises(InputError, match="parameters.gravity is not supported by the exported C controllers"):
        export_lmpc(mpc, "unused")
