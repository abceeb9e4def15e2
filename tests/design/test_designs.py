"""Tests of flexcontrol.design (pd, placement, lqr, estimation, scheduling, margins): stability on the linear and nonlinear models, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from flexcontrol import Arm, InputError, simulate
from flexcontrol.design import (
    design_lqe,
    design_lqg,
    design_lqr,
    design_pd,
    design_place,
    design_scheduled,
    loop_margins,
    measurement_model,
)

START = (0.0, 0.3)
TARGET = (0.2, 0.5)
DURATION = 6.0


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


def _designs(arm):
    return {
        "pd": design_pd(arm, theta_ref=TARGET),
        "place": design_place(arm, theta_ref=TARGET),
        "lqr": design_lqr(arm, theta_ref=TARGET),
        "dlqr": design_lqr(arm, theta_ref=TARGET, discrete=True),
        "dlqr+int-joints": design_lqr(arm, theta_ref=TARGET, discrete=True, integral="joints"),
        "lqg": design_lqg(arm, theta_ref=TARGET),
        "scheduled": design_scheduled(arm, [0.3, 0.4, 0.5], theta_ref=TARGET),
    }


@pytest.fixture(scope="module")
def designs(arm):
    return _designs(arm)


def test_every_design_is_stable_on_the_linear_model(designs):
    for name, d in designs.items():
        # The undamped arm gives open-loop poles on the unit circle; any strictly stable
        # closed loop has |z| < 1. The flexible modes stay lightly damped, so the margin is small.
        assert d.stable, name
        if name != "scheduled":
            if d.closed_loop.isctime():
                assert np.max(d.poles.real) < 0, name
            else:
                assert np.max(np.abs(d.poles)) < 1, name


def test_lqr_returns_what_control_returns(arm):
    d = design_lqr(arm, theta_ref=TARGET)
    K, S, E = d.lqr
    np.testing.assert_allclose(d.gain, K)
    np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(d.poles), rtol=1e-6, atol=1e-9)
    assert S.shape == (12, 12) and np.allclose(S, S.T, atol=1e-8 * np.abs(S).max())


@pytest.mark.parametrize("name", ["pd", "place", "lqr", "dlqr", "dlqr+int-joints", "lqg", "scheduled"])
def test_design_reaches_set_point_on_nonlinear_arm(arm, designs, name):
    d = designs[name]
    q0 = np.r_[START, np.zeros(4)]
    tr = simulate(arm, q0, duration=DURATION, controller=d.controller, sensor=getattr(d, "sensor", None))
    assert tr.success, tr.message
    err = np.abs(tr.q[-1, :2] - np.array(TARGET))
    # PD is the collocated baseline: it leaves the flexible modes almost undamped and is slow
    # (5 cm of the 0.2 rad left after 6 s); integral designs settle slowly; the rest are within
    # 1 mrad (0.5 % of the move) after 6 s.
    tol = {"pd": 0.08, "dlqr+int-joints": 0.03}.get(name, 1e-3)
    assert np.all(err < tol), (name, err)
    assert np.all(np.isfinite(tr.u))


def test_lqg_uses_noisy_measurements_only(arm, designs):
    d = designs["lqg"]
    assert d.sensor is not None and d.sensor.noise_std[0] > 0
    y = d.sensor(0.1, np.zeros(12))
    assert y.shape == (4,) and np.any(y != 0)  # noise present
    assert d.estimator[0].shape == (12, 4)


def test_measurement_model_is_deterministic(arm):
    s1 = measurement_model(arm, seed=5)
    s2 = measurement_model(arm, seed=5)
    x = np.r_[0.1, 0.2, 1e-3, 0, 0, 0, np.zeros(6)]
    np.testing.assert_array_equal(s1(0.25, x), s2(0.25, x))
    assert not np.array_equal(s1(0.25, x), s1(0.251, x))
    exact = measurement_model(arm, noise_std=0.0)(0.0, x)
    np.testing.assert_allclose(exact[2], arm.modes[0].shape(0.0, 2)[0] * 1e-3, rtol=1e-12)


def test_scheduled_gain_interpolates(designs):
    s = designs["scheduled"]
    c = s.controller
    np.testing.assert_allclose(c.gain_at(0.35), 0.5 * (s.gains[0] + s.gains[1]), rtol=1e-12)
    np.testing.assert_allclose(c.gain_at(-1.0), s.gains[0])


def test_margins_of_static_designs(arm, designs):
    m = loop_margins(arm, designs["dlqr"])
    assert set(m.channels) == {"tau1", "tau2"}
    assert m["tau1"].phase_margin_deg > 20  # LQR-like robustness survives sampling at 1 kHz


def test_integral_tip_design_is_stable(arm):
    d = design_lqr(arm, theta_ref=TARGET, discrete=True, integral="tip")
    assert d.stable and d.gain.shape == (2, 14)
    d.controller.reset()
    u = d.controller(0.0, np.r_[TARGET, np.zeros(10)])
    np.testing.assert_allclose(u, 0.0, atol=1e-12)  # at the set-point, integrator empty


@pytest.mark.parametrize("make, field", [
    (lambda a: design_pd(a, kp=(-1.0, 1.0), kd=0.1), "kp"),
    (lambda a: design_pd(a, kp=(1.0, 1.0)), "kd"),
    (lambda a: design_pd(a, theta_ref=(0.0, 4.0)), "theta_ref[1]"),
    (lambda a: design_lqr(a, Q=np.triu(np.ones((12, 12)))), "Q"),
    (lambda a: design_lqr(a, Q=-np.eye(12)), "Q"),
    (lambda a: design_lqr(a, R=np.diag([1.0, -1.0])), "R"),
    (lambda a: design_lqr(a, R=[[1.0, 2.0], [0.0, 1.0]]), "R"),
    (lambda a: design_lqr(a, actuators=("tau1",)), "actuators"),
    (lambda a: design_lqr(a, integral="elbow"), "integral"),
    (lambda a: design_lqr(a, tip_ref=(2.0, 0.0)), "tip_ref"),
    (lambda a: design_place(a, poles=[-1.0] * 12), "poles"),
    (lambda a: design_place(a, poles=[1.0] + [-1.0 - k for k in range(11)]), "poles"),
    (lambda a: design_place(a, poles=[-1 + 1j] + [-1.0 - k for k in range(11)]), "poles"),
    (lambda a: design_lqe(a, sensors=("curvature",)), "sensors"),
    (lambda a: design_scheduled(a, [0.0, 5.0]), "theta2_grid[1]"),
    (lambda a: design_scheduled(a, [0.5, 0.0]), "theta2_grid"),
    (lambda a: measurement_model(a, noise_std=-1.0), "noise_std"),
])
def test_bad_input_names_field(arm, make, field):
    with pytest.raises(InputError) as err:
        make(arm)
    assert err.value.field == field
    assert "\n" not in str(err.value)
