"""LQG, integral LQR and gain-scheduled LQR on an arm in a vertical plane (gravity along -y).

Each design is linearised about the deflected equilibrium of the target (or of its scheduled
configurations) and adds the holding torques as a feedforward. Checked: at rest at the target
each controller applies exactly the holding torques; from rest at another configuration the
closed loop on the design model and on the exact model with three modes per link
(``exact:3``) comes to rest at the target, with the steady-state offset the linear loop predicts
from the plant's different sag.
"""

import dataclasses

import numpy as np
import pytest

import flexcontrol as fc
from flexcontrol.design import design_lqg, design_lqr, design_scheduled
from flexcontrol.linear.system import linearize_matrices
from flexcontrol.model import plant_from_spec
from flexcontrol.model.parameters import ArmParameters
from flexcontrol.model.plant import state_map

G = 9.81
TARGET = (0.4, 0.3)
START = (0.3, 0.2)
#: Rates at the end of a run that count as at rest, rad/s (the slowest closed-loop modes of the
#: designs decay to about 1e-4 rad/s within the 4 s runs; a drifting arm moves far faster).
AT_REST = 1e-3
#: Offset bound on the design model itself, rad: there the holding torques and the linearisation
#: are exact, so what is left at 4 s is the tail of the slowest closed-loop mode (measured
#: <= 6e-6 rad for all three designs).
ON_MODEL = 2e-5


@pytest.fixture(scope="module")
def arm():
    """The benchmark with stiffer links (EI 100 N m^2: a static tip sag of about 5 mm at 0.4 rad,
    within the small-deflection model) and light structural damping, in a vertical plane."""
    p = ArmParameters.from_preset()
    stiff = {"flexural_rigidity": 100.0, "damping": (0.01, 0.01)}
    return fc.Arm(dataclasses.replace(p, gravity=(0.0, -G), link1=dataclasses.replace(p.link1, **stiff),
                                      link2=dataclasses.replace(p.link2, **stiff)))


@pytest.fixture(scope="module")
def exact3(arm):
    return plant_from_spec(arm, "exact:3")


def _run(plant, design, duration=4.0):
    x0, _ = plant.equilibrium(START)
    run = fc.simulate(plant, x0[:plant.nq], x0[plant.nq:], duration=duration, controller=design)
    assert run.status == "success", run.message
    assert np.max(np.abs(run.qd[-1])) < AT_REST
    return np.abs(run.q[-1, :2] - np.asarray(TARGET))


def _predicted_offset(arm, plant, K, u_ff):
    """Static offset (rad) of ``u = u_ff - K (x - x_ref)`` on ``plant``: at the target the plant
    needs its own holding torques and feeds its own sag back through ``K``; the linear closed
    loop of the design model turns the net torque error into the joint offset."""
    x_ref, _ = arm.equilibrium(TARGET)
    xp, up = plant.equilibrium(TARGET)
    d = u_ff - K @ (state_map(arm, plant) @ xp - x_ref) - up
    lm = linearize_matrices(arm, TARGET)
    return np.abs(np.linalg.solve(lm.A - lm.B @ K, lm.B @ d)[:2])


def _hold_still(controller, arm, y, n=50):
    """Torques of ``controller`` fed the same reading ``y`` for ``n`` samples at 1 kHz."""
    controller.reset()
    return np.array([controller(k * 1e-3, y) for k in range(n)])


def test_lqg_under_gravity_holds_and_settles_at_the_target(arm, exact3):
    d = design_lqg(arm, theta_ref=TARGET)
    x_ref, u_hold = arm.equilibrium(TARGET)
    # at rest at the target the estimate stays on the equilibrium: the holding torques, no feedback
    u = _hold_still(d.controller, arm, d.sensor.C @ x_ref[:arm.nq])
    np.testing.assert_allclose(u, np.broadcast_to(u_hold, u.shape), rtol=0, atol=1e-9)
    assert np.max(_run(arm, d)) < ON_MODEL
    # exact:3 sags 0.7 % more in its first mode than the two-mode model; the filter reads that
    # through the strain gauges, which moves the rest point by about the static LQR's offset on
    # that plant (1.4e-4 rad, see the scheduled test): measured 8.6e-5 rad, bound 3e-4 rad
    assert np.max(_run(exact3, d)) < 3e-4


def test_integral_lqr_under_gravity_starts_from_the_holding_torques(arm, exact3):
    d = design_lqr(arm, theta_ref=TARGET, integral="joints", discrete=True, Qi=(1e4, 1e4))
    x_ref, u_hold = arm.equilibrium(TARGET)
    u = _hold_still(d.controller, arm, x_ref)
    np.testing.assert_allclose(u, np.broadcast_to(u_hold, u.shape), rtol=0, atol=1e-12)
    # the integrators take up the model's error, so both plants end on the target (the
    # slowest mode, an integrator's, leaves 4e-6 rad at 4 s)
    assert np.max(_run(arm, d)) < ON_MODEL
    assert np.max(_run(exact3, d)) < ON_MODEL
    assert np.max(np.abs(d.controller.gain_i @ d.controller._z)) < 1e-2 * np.max(np.abs(u_hold))


def test_scheduled_lqr_under_gravity_settles_where_the_linear_loop_predicts(arm, exact3):
    grid = [0.0, 0.5, 1.0]
    s = design_scheduled(arm, grid, theta_ref=TARGET)
    ctrl = s.controller
    x_ref, u_hold = arm.equilibrium(TARGET)
    np.testing.assert_allclose(s.x_ref, x_ref, rtol=0, atol=0)
    # one holding torque per scheduled configuration, and the target's
    assert ctrl.holding_grid.tolist() == [0.0, TARGET[1], 0.5, 1.0]
    for g, u in zip(ctrl.holding_grid, ctrl.holding):
        np.testing.assert_allclose(u, arm.equilibrium((TARGET[0], g))[1], rtol=1e-12)
    u = _hold_still(ctrl, arm, x_ref)
    np.testing.assert_allclose(u, np.broadcast_to(u_hold, u.shape), rtol=0, atol=1e-12)
    assert np.max(_run(arm, s)) < ON_MODEL
    # no integral action: on exact:3 the loop settles where the plant's holding torques balance
    # the controller's (1.4e-4 rad on theta2, from the plant's larger sag fed back through K);
    # the run ends within 1e-5 rad of that prediction
    predicted = _predicted_offset(arm, exact3, ctrl.gain_at(TARGET[1]), u_hold)
    assert np.max(np.abs(_run(exact3, s, duration=6.0) - predicted)) < 1e-5
    assert np.max(predicted) < 3e-4


def test_designs_without_gravity_carry_no_feedforward():
    arm = fc.Arm.from_preset()
    assert design_lqg(arm, theta_ref=(0.5, 0.5)).controller.u_ff is None
    assert design_lqr(arm, theta_ref=(0.5, 0.5), integral="joints").controller.u_ff is None
    assert design_scheduled(arm, [0.0, 0.5], theta_ref=(0.5, 0.5)).controller.holding is None
