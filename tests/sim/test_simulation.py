import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexcontrol import Arm, InputError, LinearStateFeedback, Trajectory, simulate
from flexcontrol.sim.profiles import TorqueProfile


def test_energy_conserved_without_damping_or_torque(arm):
    q0 = np.array([0.0, 0.8, 0.01, -0.002, 0.005, 0.0005])
    qd0 = np.array([0.5, -1.0, 0.0, 0.01, 0.0, 0.0])
    tr = simulate(arm, q0, qd0, duration=10.0, dt=0.01, rtol=1e-12, atol=1e-14)
    assert tr.success
    drift = np.max(np.abs(tr.energy - tr.energy[0])) / tr.energy[0]
    assert drift < 1e-8  # target of the model issue at tight tolerance


def test_power_balance_with_torque_and_damping():
    import casadi as ca
    from scipy.integrate import simpson

    base = Arm.from_preset().parameters
    p = dataclasses.replace(base, link1=dataclasses.replace(base.link1, damping=(0.02, 0.02)),
                            link2=dataclasses.replace(base.link2, damping=(0.05, 0.01)))
    arm = Arm(p)
    tr = simulate(arm, np.zeros(6), duration=2.0, dt=2e-4, torque="pulse:0.1,-0.05,0.5", rtol=1e-12, atol=1e-14)
    assert tr.success
    D = np.diag(arm.damping_matrix)
    power = np.sum(tr.qd[:, :2] * tr.u, axis=1) - np.sum(D * tr.qd**2, axis=1)
    # (a) pointwise: dE/dt = grad E . xdot (exact, CasADi) equals the supplied minus dissipated power
    x = ca.SX.sym("x", 12)
    u = ca.SX.sym("u", 2)
    E = arm.casadi_function("energy")(x[:6], x[6:])
    dE = ca.Function("dE", [x, u], [ca.dot(ca.gradient(E, x), arm.casadi_function("ode")(x, u))])
    dEdt = np.asarray(dE.map(len(tr))(tr.x.T, tr.u.T)).ravel()
    # identity up to round-off of O(1e-3 W) terms
    np.testing.assert_allclose(dEdt, power, atol=1e-12 * max(1.0, np.max(np.abs(power))) + 1e-13)
    # (b) along the trajectory: energy change over each segment of constant torque equals the
    # work done (Simpson's rule, error ~ (omega h)^4 / 180 ~ 1e-9 relative for omega = 100 rad/s)
    for t0, t1 in ((0.0, 0.5), (0.5, 1.0), (1.0, 2.0)):
        i0, i1 = np.searchsorted(tr.t, [t0, t1])
        seg = slice(i0, i1 + 1)
        p_seg = np.sum(tr.qd[seg, :2] * tr.u[i0], axis=1) - np.sum(D * tr.qd[seg] ** 2, axis=1)
        work = simpson(p_seg, x=tr.t[seg])
        assert tr.energy[i1] - tr.energy[i0] == pytest.approx(work, rel=1e-6, abs=1e-12)
    after = tr.t > 1.0
    assert np.all(np.diff(tr.energy[after]) <= 1e-15)  # damping only dissipates


def test_compiled_integrator_agrees_with_scipy(arm):
    tr = simulate(arm, np.zeros(6), duration=1.5, dt=0.01, torque="pulse:0.1,0.02,0.5", rtol=1e-10, atol=1e-12)
    f = arm.casadi_function("ode")
    x = np.zeros(12)
    for t0, t1, u in ((0, 0.5, [0.1, 0.02]), (0.5, 1.0, [-0.1, -0.02]), (1.0, 1.5, [0, 0])):
        x = solve_ivp(lambda t, y: np.asarray(f(y, u)).ravel(), (t0, t1), x, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    # both at tolerances 1e-10 / 1e-12 or tighter; the arm's sensitivity over 1.5 s amplifies to ~1e-8
    np.testing.assert_allclose(tr.x[-1], x, atol=1e-7)


def test_rk4_and_bdf_agree_with_dop853(arm):
    ref = simulate(arm, np.zeros(6), duration=1.0, dt=1e-3, torque="pulse:0.1,0,0.5", rtol=1e-11, atol=1e-13)
    rk = simulate(arm, np.zeros(6), duration=1.0, dt=1e-3, torque="pulse:0.1,0,0.5", method="rk4", substeps=4)
    # RK4 at 0.25 ms: global error ~ (omega h)^4 with omega = 100 rad/s: ~1e-7 of the rates
    np.testing.assert_allclose(rk.x, ref.x, atol=1e-6)
    bdf = simulate(arm, np.zeros(6), duration=0.2, dt=0.01, torque="pulse:0.1,0,0.5", method="bdf", rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(bdf.x, ref.x[::10][:21], atol=1e-6)


def test_python_controller_matches_compiled_feedback(arm):
    K = np.zeros((2, 12))
    K[0, 0] = K[1, 1] = 1.0
    K[0, 6] = K[1, 7] = 0.05
    c = LinearStateFeedback(K, x_ref=np.r_[0.3, 0.2, np.zeros(10)])
    a = simulate(arm, np.zeros(6), duration=1.0, controller=c, rate=500)
    b = simulate(arm, np.zeros(6), duration=1.0, controller=lambda t, y: c(t, y), rate=500)
    assert a.info["engine"] == "compiled" and b.info["engine"] == "loop"
    # same held torques, same integrator; only the step-size history differs
    np.testing.assert_allclose(a.x, b.x, atol=1e-8)
    np.testing.assert_allclose(a.u, b.u, atol=1e-8)


def test_saturation_and_feedforward(arm):
    K = np.zeros((2, 12))
    K[0, 0] = K[1, 1] = 5.0
    c = LinearStateFeedback(K, x_ref=np.r_[1.0, -1.0, np.zeros(10)])
    tr = simulate(arm, np.zeros(6), duration=0.2, controller=c, rate=1000, torque_limit=[0.5, 0.2])
    assert np.max(np.abs(tr.u[:, 0])) == 0.5 and np.max(np.abs(tr.u[:, 1])) == 0.2


def test_divergence_is_a_status_not_nan(arm):
    K = np.zeros((2, 12))
    K[0, 0] = K[1, 1] = 1e4  # absurd gain
    tr = simulate(arm, np.zeros(6), duration=2.0, controller=LinearStateFeedback(K, x_ref=np.r_[0.5, np.zeros(11)]))
    assert not tr.success and tr.status in ("model-invalid", "diverged", "step-size")
    assert tr.t[-1] < 2.0 and "at t =" in tr.message
    for a in (tr.q, tr.qd, tr.u, tr.tip, tr.energy):
        assert np.all(np.isfinite(a))
    bad = simulate(arm, np.zeros(6), duration=0.1, controller=lambda t, y: np.array([np.nan, 0.0]))
    assert bad.status == "controller-error" and np.all(np.isfinite(bad.u))


def test_initial_state_outside_validity(arm):
    tr = simulate(arm, np.r_[0, 0, 1.0, 0, 0, 0], duration=0.1)
    assert tr.status == "model-invalid" and len(tr) == 1 and "declared range" in tr.message


@pytest.mark.parametrize("kwargs,field", [
    (dict(duration=-1.0), "duration"),
    (dict(duration=float("nan")), "duration"),
    (dict(duration=1.0, method="euler"), "method"),
    (dict(duration=1.0, torque="pulse:1,2"), "torque"),
    (dict(duration=1.0, torque=[1.0]), "torque"),
    (dict(duration=1.0, rate=100.0), "rate"),
    (dict(duration=1.0, controller=lambda t, y: np.zeros(2), rate=0.0), "rate"),
    (dict(duration=1.0, torque_limit=[-1.0, 1.0]), "torque_limit"),
    (dict(duration=1.0, dt=0.0), "dt"),
])
def test_bad_simulation_inputs(arm, kwargs, field):
    with pytest.raises(InputError, match=f"^{field} "):
        simulate(arm, np.zeros(6), **kwargs)
    with pytest.raises(InputError, match="^q0 "):
        simulate(arm, np.zeros(5), duration=1.0)


def test_trajectory_files_round_trip(arm, tmp_path):
    tr = simulate(arm, np.zeros(6), duration=0.3, torque="pulse:0.1,0,0.1")
    for suffix in (".npz", ".csv"):
        p = tr.save(tmp_path / f"t{suffix}")
        back = Trajectory.load(p)
        np.testing.assert_array_equal(back.q, tr.q)  # %.17g / binary: exact
        np.testing.assert_array_equal(back.u, tr.u)
        assert back.status == tr.status and back.names == tr.names
    with pytest.raises(InputError):
        tr.save(tmp_path / "t.txt")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["t.csv", "t.npz"]  # no temporary left


def test_profile_breakpoints_on_grid(arm):
    tr = simulate(arm, np.zeros(6), duration=1.0, dt=0.3, torque="pulse:0.1,0,0.25")
    assert 0.25 in tr.t and 0.5 in tr.t
    assert TorqueProfile.parse("step:1,2,0.5")(0.6).tolist() == [1.0, 2.0]


def test_deterministic(arm):
    a = simulate(arm, np.zeros(6), duration=0.5, torque="pulse:0.1,0,0.2")
    b = simulate(arm, np.zeros(6), duration=0.5, torque="pulse:0.1,0,0.2")
    assert np.array_equal(a.x, b.x)


def test_compiled_forward_dynamics_equals_numpy(arm, rng):
    q = np.column_stack([rng.uniform(-3, 3, (400, 2)), rng.uniform(-0.02, 0.02, (400, 4))])
    qd, u = rng.normal(size=(400, 6)), rng.normal(size=(400, 2))
    a = arm._numpy_forward_dynamics(q, qd, u)  # numpy coefficients + LAPACK Cholesky
    b = arm.forward_dynamics(q, qd, u)  # generated C, unrolled Cholesky
    # unrolled Cholesky in C vs LAPACK: round-off amplified by cond(B) ~ 1e4
    np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-10 * np.max(np.abs(a)))
    np.testing.assert_allclose(arm.forward_dynamics(q[0], qd[0], u[0]), a[0], rtol=1e-9, atol=1e-10 * np.max(np.abs(a[0])))


def test_fallback_engine_without_compiler_agrees(tmp_path):
    import json
    import os
    import subprocess
    import sys

    code = ("import json, numpy as np\nfrom flexcontrol import Arm, simulate\n"
            "tr = simulate(Arm.from_preset(), np.zeros(6), duration=0.3, dt=0.01, torque='pulse:0.1,0,0.1', rtol=1e-10, atol=1e-12)\n"
            "print(json.dumps({'engine': tr.info['engine'], 'x': tr.x[-1].tolist()}))\n")
    env = dict(os.environ, FLEXCONTROL_NO_COMPILE="1", FLEXCONTROL_CACHE=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300, check=True)
    res = json.loads(out.stdout)
    assert res["engine"] == "python"
    ref = simulate(Arm.from_preset(), np.zeros(6), duration=0.3, dt=0.01, torque="pulse:0.1,0,0.1", rtol=1e-10, atol=1e-12)
    # same method and tolerances, different step sequences: agreement at the tolerance level
    np.testing.assert_allclose(res["x"], ref.x[-1], atol=1e-8)
