"""The identification excitation: zero impulse, within the budgets on the start arm and on a richer
plant, within torque limits, and written in the format ``simulate --torque csv:FILE`` reads."""

import dataclasses

import numpy as np
import pytest

from flexcontrol import Arm, TorqueProfile, plant_from_spec, simulate
from flexcontrol.errors import InputError
from flexcontrol.identify import design_excitation, held
from flexcontrol.identify.excitation import MARGIN


@pytest.fixture(scope="module")
def exc(arm):
    return design_excitation(arm, 6.0)


def _peaks(plant, exc):
    tr = simulate(plant, np.zeros(plant.nq), duration=exc.duration, torque=held(exc.t, exc.u), dt=exc.step,
                  joint_limits=True)
    return tr, np.max(np.abs(tr.q[:, :2]), axis=0), np.max(np.abs(plant.tip_deflections(tr.q)), axis=0) / 0.5


def test_zero_impulse_and_moment(exc):
    """The held torque's impulse and the moment that sets the final rigid angle vanish (to round-off)."""
    dt, T = exc.step, exc.duration
    assert np.all(np.abs(exc.u.sum(axis=0) * dt) < 1e-12)
    assert np.all(np.abs((T - exc.t - dt / 2) @ exc.u * dt) < 1e-12)
    assert np.all(np.abs(exc.u.mean(axis=0)) < 1e-12)


def test_start_arm_within_budgets(arm, exc):
    tr, theta, defl = _peaks(arm, exc)
    assert tr.success
    assert np.all(theta <= MARGIN * 0.5 + 1e-9) and np.all(defl <= MARGIN * 0.03 + 1e-9)
    assert np.all(np.abs(tr.q[-1, :2]) < 0.2 * theta)  # the rigid motion comes back


def test_richer_plant_within_limits(arm, exc):
    """The exact model with three modes per link (another plant) also stays in range."""
    tr, theta, defl = _peaks(plant_from_spec(arm, "exact:3"), exc)
    assert tr.success and np.all(theta < 0.5) and np.all(defl < 0.03)


def test_torque_limits_respected(arm):
    p = arm.parameters
    small = Arm(dataclasses.replace(p, limits=dataclasses.replace(p.limits, torque=(0.005, 0.004))))
    e = design_excitation(small, 4.0)
    assert np.all(np.max(np.abs(e.u), axis=0) <= np.array([0.005, 0.004]))


def test_csv_is_the_simulator_profile(tmp_path, exc):
    path = tmp_path / "exc.csv"
    exc.to_csv(path)
    prof = TorqueProfile.parse(f"csv:{path}")
    assert np.array_equal(prof(exc.t), exc.u)
    assert set(prof.breakpoints) == set(exc.t.tolist())


@pytest.mark.parametrize("kw", [dict(duration=-1.0), dict(duration=0.2), dict(duration=4.0, band=(5.0, 1.0)),
                                dict(duration=4.0, band=(1.0, 900.0))])
def test_bad_requests_refused(arm, kw):
    with pytest.raises(InputError):
        design_excitation(arm, **kw)
