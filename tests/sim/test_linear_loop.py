"""Observer-based designs (LQG) on a linear sensor run their samples in the compiled driver
(``linear_schedule`` of the controller and the sensor): the same loop as the Python sample loop."""

import numpy as np
import pytest

import flexcontrol as fc
import flexcontrol.sim.simulator as simulator
from flexcontrol.design.estimation import measurement_model
from flexcontrol.model import native
from flexcontrol.studies.loops import loop_controller

pytestmark = pytest.mark.skipif(native.compiler_available() is None, reason="needs a C compiler")


@pytest.fixture(scope="module")
def setup():
    arm = fc.Arm.from_preset()
    return arm, fc.plant_from_spec(arm, "exact:3"), fc.build_controller("lqg", arm, target=(0.5, 0.5))


def _both(monkeypatch, plant, ctrl, duration=3.0):
    q0 = np.zeros(plant.nq)
    fast = fc.simulate(plant, q0, duration=duration, controller=ctrl)
    with monkeypatch.context() as m:
        m.setattr(simulator, "_linear_loop", lambda arm, loop: False)
        slow = fc.simulate(plant, q0, duration=duration, controller=ctrl)
    return fast, slow


def test_lqg_in_the_driver_equals_the_python_loop(setup, monkeypatch):
    """Same noise draws, same filter: the states agree to round-off accumulated over 3000 samples
    (measured 4e-12 rad; 1e-9 rad would still be far below the 1e-4 rad encoder noise)."""
    _, plant, ctrl = setup
    fast, slow = _both(monkeypatch, plant, ctrl)
    assert fast.info["engine"] == "compiled" and slow.info["engine"] == "loop"
    assert fast.status == slow.status == "success"
    assert np.abs(fast.q - slow.q).max() < 1e-9
    assert np.abs(fast.u - slow.u).max() < 1e-8


def test_perturbed_loop_gain_and_delay_in_the_driver(setup, monkeypatch):
    """The Monte Carlo's loop (torque gains 0.93 / 1.06, one sample of delay) in C and in Python."""
    _, plant, ctrl = setup
    looped, loop = loop_controller(ctrl, np.array([0.93, 1.06]), True)
    fast, slow = _both(monkeypatch, plant, looped)
    assert fast.info["engine"] == "compiled"
    assert np.abs(fast.q - slow.q).max() < 1e-9
    assert np.all(fast.u[0] == 0.0)          # nothing is applied before the first command arrives


def test_quantised_encoders_in_the_driver(setup, monkeypatch):
    """16-bit encoders: readings are whole counts in both loops (a count flipped by round-off
    would show as a 1e-4 rad step; none occurs here)."""
    arm, plant, ctrl = setup
    import dataclasses

    sensor = measurement_model(arm, encoder_resolution=2 * np.pi / 2**16, rate=ctrl.rate, seed=3)
    ctrl_q = dataclasses.replace(ctrl, sensor=sensor)
    fast, slow = _both(monkeypatch, plant, ctrl_q, duration=2.0)
    assert np.abs(fast.q - slow.q).max() < 1e-9


def test_reference_over_times_equals_successive_calls(setup):
    """The vectorised reference of the schedule equals the per-sample reference (to 1 ulp of the
    quintic's evaluation: 1e-15 rad)."""
    _, _, ctrl = setup
    ref = ctrl.controller.reference
    ref.reset()
    ref.start(0.0, np.array([0.1, -0.2]))
    t = np.arange(3000) * 1e-3
    vec = ref.over(t)
    seq = np.array([ref(float(s)) for s in t])
    assert np.abs(vec - seq).max() < 1e-15
