"""The declared interfaces (flexcontrol.sim.protocols) at run time: every shipped controller and
plant satisfies them (tests/typing_protocols.py checks the same statically, with mypy)."""

import numpy as np
import pytest

from flexcontrol import simulate
from flexcontrol.controllers import CONTROLLERS, build
from flexcontrol.design import design_lqr, design_scheduled
from flexcontrol.model.plant import plant_from_spec
from flexcontrol.sim import (AffineScheduledLaw, ControlLaw, FeedforwardController, LinearStateFeedback, Plant,
                             SampledController, Sensor, StatefulControlLaw)

TARGET = (0.5, 0.5)
#: Controllers whose law is an affine state feedback over a run (computed in compiled code).
AFFINE = {"pd", "place", "lqr", "dlqr", "shaped", "redefined-output"}


@pytest.fixture(scope="module")
def built(arm):
    """Every registry controller on the benchmark arm (the MPCs on a short horizon)."""
    return {name: build(name, arm, target=TARGET, horizon=10 if "mpc" in name else None, torque_limit=(1.0, 0.5))
            for name in CONTROLLERS}


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_registry_controllers_satisfy_the_protocols(built, name):
    c = built[name]
    assert isinstance(c, SampledController)
    assert isinstance(c.design, SampledController)           # the Design or MPC object itself
    assert isinstance(c.controller, ControlLaw) and isinstance(c.controller, StatefulControlLaw)
    assert isinstance(c.controller, AffineScheduledLaw) == (name in AFFINE)
    assert c.sensor is None or isinstance(c.sensor, Sensor)
    assert isinstance(c.arm, Plant)
    # a design carries a feedforward slot (None here); an MPC does not
    assert isinstance(c.design, FeedforwardController) == ("mpc" not in name)


def test_the_lqg_sensor_is_a_sensor(built):
    sensor = built["lqg"].sensor
    assert isinstance(sensor, Sensor)
    assert np.asarray(sensor(0.0, np.zeros(12))).shape == (4,)


def test_other_shipped_laws(arm):
    lsf = LinearStateFeedback(np.zeros((2, 12)))
    assert isinstance(lsf, StatefulControlLaw) and not isinstance(lsf, AffineScheduledLaw)
    integral = design_lqr(arm, theta_ref=TARGET, integral="joints")
    assert isinstance(integral, SampledController) and isinstance(integral.controller, StatefulControlLaw)
    sched = design_scheduled(arm, [0.3, 0.5, 0.7], theta_ref=TARGET)
    assert isinstance(sched, FeedforwardController) and isinstance(sched.controller, StatefulControlLaw)


def test_plain_functions_are_control_laws_only():
    def law(t, y):
        return np.zeros(2)

    assert isinstance(law, ControlLaw)
    assert not isinstance(law, StatefulControlLaw) and not isinstance(law, AffineScheduledLaw)
    assert not isinstance(law, SampledController)
    # an object with the affine-schedule method set to None does not declare one
    lsf = LinearStateFeedback(np.zeros((2, 12)))
    lsf.affine_schedule = None
    assert not isinstance(lsf, AffineScheduledLaw)


@pytest.mark.parametrize("spec", ["explicit", "exact:3"])
def test_modal_plants_are_plants(arm, spec):
    plant = plant_from_spec(arm, spec)
    assert isinstance(plant, Plant)
    assert plant.tip_position(np.zeros(plant.nq)).shape == (2,)
    assert not isinstance(np.zeros(3), Plant) and not isinstance(LinearStateFeedback(np.zeros((2, 12))), Plant)


def test_the_finite_element_plant_is_a_plant(arm):
    pytest.importorskip("exudyn")
    plant = plant_from_spec(arm, "fem:2")
    assert isinstance(plant, Plant)
    assert plant.tip_position(np.zeros(plant.nq)).shape == (2,)


def test_the_simulator_resets_a_stateful_law_once(arm):
    class Counting:
        resets = 0

        def __call__(self, t, y):
            return np.zeros(2)

        def reset(self):
            Counting.resets += 1

    law = Counting()
    assert isinstance(law, StatefulControlLaw)
    tr = simulate(arm, np.zeros(6), duration=0.01, controller=law, rate=1000.0)
    assert tr.success and Counting.resets == 1
