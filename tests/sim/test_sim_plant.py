"""Plant != design model: protocol objects, the state map, plant specs, validity statuses."""

from types import SimpleNamespace

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.errors import InputError
from flexcontrol.model.plant import plant_from_spec, state_map
from flexcontrol.sim.feedback import LinearStateFeedback

PULSE = "pulse:0.4,0,0.3"


@pytest.fixture(scope="module")
def exact():
    return Arm.from_preset(model="exact")


@pytest.fixture(scope="module")
def exact3(arm):
    return plant_from_spec(arm, "exact:3")


def _pd_gain(nx):
    K = np.zeros((2, nx))
    K[0, 0], K[1, 1], K[0, nx // 2], K[1, nx // 2 + 1] = 2.0, 1.0, 0.3, 0.15
    return K


def test_pulse_breaks_the_explicit_model_not_the_exact_one(arm, exact):
    q0 = np.array([0, 1.5, 0, 0, 0, 0.0])
    ex = simulate(arm, q0, duration=3.0, torque=PULSE)
    tr = simulate(exact, q0, duration=3.0, torque=PULSE)
    assert ex.status == "model-invalid" and not ex.success
    assert "t = 0.62" in ex.message and "mm (link 1)" in ex.message and "smallest eigenvalue" in ex.message
    # the last row is the last valid state, inside the failing interval
    assert 0.622 < ex.t[-1] < 0.623 and np.all(np.isfinite(ex.q))
    assert tr.status == "success" and tr.t[-1] == 3.0


@pytest.mark.parametrize("method", ["rk4", "bdf"])
def test_breakdown_is_model_invalid_with_every_integrator(arm, method):
    q0 = np.array([0, 1.5, 0, 0, 0, 0.0])
    tr = simulate(arm, q0, duration=0.7, torque=PULSE, method=method)
    assert tr.status == "model-invalid" and 0.62 < tr.t[-1] < 0.623, tr.message


def test_fixed_step_follows_the_plant_not_the_controller_rate(arm):
    K = np.zeros((2, 12))
    K[0, 0] = K[1, 1] = 1.0
    # one RK4 step of 0.1 s would be unstable for the 100 rad/s mode (|lambda h| = 10 > 2.8):
    # the requested single substep is raised to the plant's need and the run matches DOP853
    # (1e-5: DOP853's default tolerance accumulated over the run is about 1e-6)
    runs = {}
    for method in ("rk4", "dop853"):
        with pytest.warns(UserWarning, match="cannot resolve"):
            runs[method] = simulate(arm, np.r_[0, 0, 0, 0, 0, 1e-3], duration=1.0, controller=LinearStateFeedback(K),
                                    rate=10.0, method=method, substeps=1)
    tr = runs["rk4"]
    assert tr.status == "success" and tr.info["substeps"] * 0.25 >= 0.1 * 2 * np.pi * arm.highest_frequency_hz
    assert np.abs(np.asarray(tr.q) - np.asarray(runs["dop853"].q)).max() < 1e-5


def test_plant_specs():
    arm = Arm.from_preset()
    for spec, kind, n in (("exact", "exact", 2), ("explicit:3", "explicit", 3), ("exact:1", "exact", 1)):
        p = plant_from_spec(arm, spec)
        assert p.model == kind and p.parameters.n_modes == (n, n)
    for bad in ("exakt", "exact:0", "exact:x", "", "exact:99"):
        with pytest.raises(InputError, match="plant"):
            plant_from_spec(arm, bad)


def test_state_map(arm, exact, exact3):
    assert np.allclose(state_map(arm, exact), np.eye(12), atol=1e-12)
    S = state_map(arm, exact3)
    # same tip loads: the design modes are the plant's first two, orthogonal to the third
    keep = [0, 1, 2, 3, 5, 6, 8, 9, 10, 11, 13, 14]
    np.testing.assert_allclose(S, np.eye(16)[keep], atol=1e-9)


def test_protocol_object_runs_design_controller_on_another_plant(arm, exact3):
    K = _pd_gain(12)
    lsf = LinearStateFeedback(K, x_ref=np.r_[0.4, -0.3, np.zeros(10)])
    design = SimpleNamespace(controller=lsf, rate=500.0, sensor=None, arm=arm, torque_limit=(0.3, 0.2))
    a = simulate(exact3, np.zeros(8), duration=1.0, controller=design)
    py = SimpleNamespace(controller=lambda t, y: lsf(t, y), rate=500.0, sensor=None, arm=arm,
                         torque_limit=(0.3, 0.2))
    b = simulate(exact3, np.zeros(8), duration=1.0, controller=py)
    assert a.info["engine"] == "compiled" and b.info["engine"] == "loop" and a.success and b.success
    # the same sampled loop computed in C and in Python: integration tolerance (rtol 1e-8)
    np.testing.assert_allclose(a.q, b.q, atol=1e-7)
    # the protocol's torque limit saturates the compiled feedback too
    assert np.max(np.abs(a.u[:, 0])) == 0.3 and np.max(np.abs(a.u[:, 1])) == 0.2
    # an explicit keyword overrides the object's attribute
    c = simulate(exact3, np.zeros(8), duration=1.0, controller=design, torque_limit=False)
    assert np.max(np.abs(c.u[:, 0])) > 0.3


def test_callable_protocol_object_brings_its_rate_and_limit(arm):
    class Law:  # callable and carrying the protocol, like the MPC objects (controller is itself)
        rate, sensor, torque_limit = 250.0, None, (0.05, 0.05)

        def __init__(self, arm):
            self.arm, self.controller = arm, self

        def __call__(self, t, y):
            return np.array([1.0, -1.0])

    tr = simulate(arm, np.zeros(6), duration=0.1, controller=Law(arm))
    assert tr.info["rate_hz"] == 250.0 and len(tr) == 26 and np.all(np.abs(tr.u) == 0.05)


def test_feedforward_attribute_is_added(arm):
    obj = SimpleNamespace(controller=lambda t, y: np.zeros(2), rate=1000.0, sensor=None, arm=arm,
                          feedforward=lambda t: np.broadcast_to([0.1, 0.0], np.shape(t) + (2,)))
    tr = simulate(arm, np.zeros(6), duration=0.1, controller=obj)
    assert np.all(tr.u[:, 0] == 0.1) and np.all(tr.u[:, 1] == 0.0)


def test_torque_callable_is_not_reinterpreted(arm):
    # vectorised over an array of times this returns shape (2, n): it must be sampled per time
    f = lambda t: np.array([0.1 * np.cos(t), 0.05 * np.sin(t)])
    tr = simulate(arm, np.zeros(6), duration=0.05, dt=0.01, torque=f)
    np.testing.assert_allclose(tr.u[:-1], np.column_stack([0.1 * np.cos(tr.t[:-1]), 0.05 * np.sin(tr.t[:-1])]))


def test_feedforward_only_object_runs_open_loop_at_its_rate(arm):
    obj = SimpleNamespace(controller=None, rate=200.0, sensor=None, arm=arm, feedforward=lambda t: np.array([0.1, 0.0]))
    tr = simulate(arm, np.zeros(6), duration=0.1, controller=obj)
    assert tr.success and len(tr) == 21 and np.all(tr.u == [0.1, 0.0])


def test_failed_run_records_the_applied_torques(arm):
    sent = []
    K = 1e4 * np.eye(2, 12)

    def ctl(t, y):
        u = -K @ (y - np.r_[0.5, np.zeros(11)])
        sent.append(u)
        return u

    tr = simulate(arm, np.zeros(6), duration=2.0, controller=ctl, torque_limit=False)
    assert not tr.success and tr.status in ("model-invalid", "diverged", "step-size")
    # row k holds the torque applied from t[k]: the controller's outputs, the last one included;
    # the final row is the last valid state inside the failing interval, under the same torque
    assert len(sent) == len(tr) - 1 and tr.t[-1] < len(sent) * 1e-3
    np.testing.assert_array_equal(tr.u, np.array(sent + sent[-1:]))


def test_duration_must_fit_the_rate_and_substeps_are_bounded(arm):
    with pytest.raises(InputError, match="duration"):
        simulate(arm, np.zeros(6), duration=0.1005, controller=lambda t, y: np.zeros(2), rate=1000.0)
    with pytest.raises(InputError, match="substeps"):
        simulate(arm, np.zeros(6), duration=0.1, method="rk4", substeps=10**6)
    with pytest.raises(InputError, match="controller"):
        simulate(arm, np.zeros(6), duration=0.01, controller=lambda t, y: np.zeros(3))


@pytest.mark.parametrize("method", ["dop853", "rk4"])
def test_joint_limits_end_the_run_when_asked(arm, method):
    q0, qd0 = np.array([0.0, 3.0, 0, 0, 0, 0]), np.array([0.0, 1.0, 0, 0, 0, 0])
    tr = simulate(arm, q0, qd0, duration=1.0, joint_limits=True, method=method)
    # theta2 = 3 rad turning at about 1 rad/s reaches pi (the default range) after ~0.14 s
    assert tr.status == "joint-limit" and 0.1 < tr.t[-1] < 0.2 and "theta2" in tr.message
    assert tr.q[-1, 1] <= np.pi
    assert simulate(arm, q0, qd0, duration=1.0, method=method).success


def test_nyquist_warning_refers_to_the_design_model(arm, exact3):
    import warnings

    from flexcontrol.errors import FlexcontrolWarning

    zero = lambda t, y: np.zeros(2)
    # design model: highest pinned mode 29 Hz, resolved at 100 Hz; the plant's 105 Hz mode is
    # unmodelled dynamics for this controller, not a sampling error
    with warnings.catch_warnings():
        warnings.simplefilter("error", FlexcontrolWarning)
        simulate(exact3, np.zeros(8), duration=0.1, controller=SimpleNamespace(controller=zero, rate=100.0, sensor=None,
                                                                                 arm=arm))
    with pytest.warns(FlexcontrolWarning, match="105"):
        simulate(exact3, np.zeros(8), duration=0.1, controller=zero, rate=100.0)


class _PythonLoop:
    """The same controller behind a plain callable: forces the per-sample Python loop."""

    def __init__(self, controller):
        self.controller = controller

    def reset(self):
        self.controller.reset()

    def __call__(self, t, y):
        return self.controller(t, y)


@pytest.mark.parametrize("name", ["lqr", "shaped"])
def test_affine_schedule_runs_in_compiled_code_and_matches_the_python_loop(name, monkeypatch):
    """A set-point transition on a static gain (with an elbow-dependent shaper for "shaped") runs
    without Python between samples, on a richer plant (state map) and with saturation, and gives
    the per-sample loop's trajectory: the two paths differ only in the order of the floating-point
    sums of ``K (x - r)`` (1e-12 rad: round-off on O(1) torques, integrated over 2000 samples)."""
    import dataclasses

    from flexcontrol import build_controller

    arm = Arm.from_preset()
    plant = plant_from_spec(arm, "exact:3")
    c = build_controller(name, arm, target=(0.2, 0.5), torque_limit=(0.1, 0.05))
    assert hasattr(c.controller, "affine_schedule")
    q0 = np.zeros(plant.nq)
    q0[:2] = (0.0, 0.3)
    calls = []
    cls = type(c.controller)
    original = cls.__call__
    monkeypatch.setattr(cls, "__call__", lambda self, t, y: calls.append(t) or original(self, t, y))
    fast = simulate(plant, q0, duration=2.0, controller=c, method="rk4")
    assert calls == []                                          # no Python between samples
    slow = simulate(plant, q0, duration=2.0, controller=dataclasses.replace(c, controller=_PythonLoop(c.controller)),
                    method="rk4")
    assert len(calls) == 2000 and fast.status == slow.status == "success"
    assert np.max(np.abs(fast.u)) == pytest.approx(0.1)       # the saturation is reached: it is exercised
    assert np.max(np.abs(fast.q - slow.q)) < 1e-12
    assert np.max(np.abs(fast.u - slow.u)) < 1e-12
