"""Tests of flexcontrol.design.metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexcontrol import Arm, InputError, simulate
from flexcontrol.design import design_lqr, design_pd
from flexcontrol.design.metrics import METRIC_KEYS, Manoeuvre, evaluate, manoeuvre_metrics


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


def test_evaluate_lqr_settles(arm):
    m = Manoeuvre(start=(0.0, 0.3), target=(0.2, 0.5), duration=6.0)
    r = evaluate(arm, design_lqr(arm, theta_ref=m.target, discrete=True), m)
    assert r.success and set(r.metrics) == set(METRIC_KEYS)
    assert r.metrics["settling_time_s"] < 5.0
    assert r.metrics["final_joint_error_rad"] < 1e-3  # 0.5 % of the 0.2 rad move
    assert r.metrics["residual_vibration_m"] < 5e-3  # a few mm of a 1 m reach
    assert r.metrics["effort_n2m2s"] > 0 and r.metrics["energy_j"] > 0


def test_effort_matches_hand_computation(arm):
    # constant torque held: int u^2 dt = u^2 T exactly on the sample grid
    tr = simulate(arm, np.zeros(6), duration=1.0, torque=(0.01, 0.0))
    m = manoeuvre_metrics(arm, tr, Manoeuvre(start=(0, 0), target=(0, 0), duration=1.0, window=0.5))
    assert math.isclose(m["effort_n2m2s"], 1e-4, rel_tol=1e-9)
    assert m["peak_torque1_nm"] == 0.01


def test_pd_baseline_compares(arm):
    m = Manoeuvre(start=(0.0, 0.3), target=(0.2, 0.5), duration=3.0, window=0.5)
    r = evaluate(arm, design_pd(arm, theta_ref=m.target), m)
    assert r.name == "pd" and r.success
    assert r.metrics["residual_vibration_m"] > 0


@pytest.mark.parametrize("kwargs, field", [
    (dict(duration=-1.0), "duration"),
    (dict(kind="elbow"), "kind"),
    (dict(duration=1.0, window=2.0), "window"),
    (dict(start=(0.0,)), "start"),
])
def test_bad_manoeuvre(kwargs, field):
    with pytest.raises(InputError) as err:
        Manoeuvre(**kwargs)
    assert err.value.field == field


def test_evaluate_rejects_out_of_range(arm):
    with pytest.raises(InputError) as err:
        evaluate(arm, design_pd(arm), Manoeuvre(target=(0.0, 4.0)))
    assert err.value.field == "manoeuvre.target[1]"
