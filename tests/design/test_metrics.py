"""Tests of flexcontrol.design.metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexcontrol import Arm, InputError, simulate
from flexcontrol.design import design_lqr, design_pd
from flexcontrol.design.metrics import METRIC_KEYS, Manoeuvre, evaluate, manoeuvre_metrics, verdict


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


class _Fake:
    """A hand-made trajectory: joints at the target, tip = target + offset + a sinusoid."""

    def __init__(self, arm, target, offset, amp, f_hz=2.0, T=4.0, n=4001):
        self.t = np.linspace(0.0, T, n)
        nq = arm.nq
        self.q = np.zeros((n, nq))
        self.q[:, :2] = target
        self.qd = np.zeros((n, nq))
        self.u = np.zeros((n, 2))
        p = arm.tip_position(np.r_[target, np.zeros(nq - 2)])
        self.tip = np.tile(p, (n, 1))
        self.tip[:, 0] += offset + amp * np.sin(2 * np.pi * f_hz * self.t)
        self.info = {}


def test_residual_vibration_separates_offset_from_oscillation(arm):
    man = Manoeuvre(start=(0.0, 0.0), target=(0.2, 0.5), duration=4.0, window=1.0)
    m = manoeuvre_metrics(arm, _Fake(arm, man.target, offset=5e-3, amp=2e-3), man)
    # RMS of a sinusoid over whole periods is amp / sqrt(2); 1e-3 covers the one extra sample at the window's end
    assert math.isclose(m["residual_vibration_m"], 2e-3 / math.sqrt(2), rel_tol=1e-3)
    assert math.isclose(m["steady_offset_m"], 5e-3, rel_tol=1e-3)   # the mean of whole periods is the offset
    assert m["tip_settling_time_s"] == math.inf                     # 5 mm off never enters the 1 mm band
    ok, why = verdict(m, "success", man)
    assert not ok and why.startswith("tip not settled")


def test_verdict_reasons(arm):
    man = Manoeuvre(start=(0.0, 0.0), target=(0.2, 0.5), duration=4.0)
    m = manoeuvre_metrics(arm, _Fake(arm, man.target, offset=0.0, amp=0.0), man)
    assert m["tip_settling_time_s"] == 0.0 and verdict(m, "success", man) == (True, "pass")
    assert verdict(m, "model-invalid", man) == (False, "run did not succeed on the plant (model invalid)")
    ok, why = verdict(dict(m, tip_overshoot_pct=135.0), "success", man)
    assert not ok and "overshoot 135" in why
