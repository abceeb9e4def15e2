"""Tip-trajectory planning on an arm in a vertical plane (gravity along -y).

The inversion's model steps and their exact Jacobians include gravity's generalised forces; the
plan starts and ends at the deflected equilibria whose tips are at the path's ends, and holds
the end's holding torques after the move. Checked: replayed open loop on its design model the
plan follows the path and ends at rest at the target; with the time-varying LQR around it, the
exact model with three modes per link also ends at rest at the target.
"""

import dataclasses
import math

import numpy as np
import pytest

import flexcontrol as fc
from flexcontrol.model import plant_from_spec
from flexcontrol.model.parameters import ArmParameters
from flexcontrol.planning import line, plan_inversion, plan_lqr, track_plan


@pytest.fixture(scope="module")
def arm():
    """The arm of the MPC gravity tests: EI 10 N m^2, 0.1 kg elbow hub, 20 g payload (a static
    tip sag of about 3.5 cm)."""
    p = ArmParameters.from_preset()
    link = {"flexural_rigidity": 10.0, "damping": (0.01, 0.01)}
    return fc.Arm(dataclasses.replace(p, gravity=(0.0, -9.81), link1=dataclasses.replace(p.link1, **link),
                                      link2=dataclasses.replace(p.link2, **link),
                                      hub2=dataclasses.replace(p.hub2, mass=0.1),
                                      payload=dataclasses.replace(p.payload, mass=0.02)))


def test_plan_under_gravity_holds_its_rest_states_and_replays(arm):
    # one test (not two sharing a module fixture): under pytest-xdist a shared fixture would be
    # planned again on each worker
    c = math.cos(math.pi / 4)
    plan = plan_inversion(arm, line((0.4 * c, 0.4 * c), (0.6 * c, 0.6 * c), 1.5))

    # starts and ends at the held rest states
    for k, tip in ((0, plan.tip_ref[0]), (-1, plan.tip_ref[-1])):
        x, u = arm.equilibrium(plan.x_ref[k, :2])
        np.testing.assert_allclose(arm.tip_position(x[:arm.nq]), tip, rtol=0, atol=1e-9)
    np.testing.assert_allclose(plan.holding_torque, arm.equilibrium(plan.x_ref[-1, :2])[1], rtol=1e-9)
    np.testing.assert_allclose(plan.feedforward(plan.t[-1] + 1.0)[0], plan.holding_torque, rtol=0, atol=0)
    # measured 5.4e-4 m: the torque's high-pass penalty sees the step between the start's and the
    # end's holding torques in its periodic extension and bends the torque near the start
    assert plan.residual < 1e-3

    # replayed open loop and closed loop
    tr, err = track_plan(arm, plan, np.zeros((2, 2 * arm.nq)), settle=0.5)
    assert tr.success
    assert err["tip_rms_move"] < 2e-4            # measured 1.2e-4 m (the plan's own tip error)
    assert err["final_tip_error"] < 1e-6         # at rest at the target (measured 3.6e-9 m)
    assert np.max(np.abs(tr.qd[-1])) < 1e-3
    exact3 = plant_from_spec(arm, "exact:3")
    tr, err = track_plan(arm, plan, plan_lqr(arm, plan), settle=1.0, plant=exact3)
    assert tr.success
    # exact:3 sags differently (see the MPC tests): the tracking LQR has no integral action and
    # leaves 2.6e-4 m at the tip
    assert err["final_tip_error"] < 1e-3
    assert np.max(np.abs(tr.qd[-1])) < 1e-3
