"""Joint drives (flexcontrol.model.actuators): rotor inertia in B, current limits as torque limits,
the current loop's torque response in every engine."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexcontrol as fc
from flexcontrol.errors import InputError, ParameterError
from flexcontrol.model.actuators import Actuator, torque_limits
from flexcontrol.sim.engine import engine_for

J_R1, J_R2, N1, N2 = 2e-5, 1e-5, 50.0, 30.0   # a small geared drive: n^2 J_r = 0.05 and 0.009 kg m^2


def _params(**kw):
    p = fc.ArmParameters.from_preset()
    a1 = kw.pop("a1", Actuator(gear_ratio=N1, rotor_inertia=J_R1))
    a2 = kw.pop("a2", Actuator(gear_ratio=N2, rotor_inertia=J_R2))
    return dataclasses.replace(p, actuator1=a1, actuator2=a2, **kw)


@pytest.mark.parametrize("model", ["explicit", "exact", "exact-no-shortening"])
def test_rotor_kinetic_energy_from_the_rotors_angular_velocities(model):
    """1/2 qd^T (B_rotors - B) qd equals the rotors' kinetic energy written from their angular
    velocities: rotor 1 at n1 theta1', rotor 2 at theta1' + alpha1' + n2 theta2' (alpha1 the tip
    slope of link 1, here from a finite difference of the mode shapes, not from phi_e'). The rotors
    do not change the modes, so the arm without them has the same coordinates."""
    p = fc.ArmParameters.from_preset()
    ar, a0 = fc.Arm(_params(), model=model), fc.Arm(p, model=model)
    assert np.array_equal(ar.modes[0].phi_e, a0.modes[0].phi_e)
    l1, h = p.link1.length, 1e-7
    slope = (ar.modes[0].shape(l1 + h) - ar.modes[0].shape(l1 - h)) / (2 * h)    # O(h^2) ~ 1e-12
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = rng.normal(size=6) * 0.02, rng.normal(size=6)
        w = qd[0] + slope @ qd[2:4]
        expected = 0.5 * J_R1 * (N1 * qd[0]) ** 2 + 0.5 * J_R2 * (w + N2 * qd[1]) ** 2
        got = 0.5 * qd @ (ar.mass_matrix(q) - a0.mass_matrix(q)) @ qd
        # the difference of two B's of size ~0.1 kg m^2 loses ~1e-16 / 1e-2 relative; the central
        # difference's round-off (1e-16 / 1e-7 ~ 1e-9) bounds the agreement
        assert got == pytest.approx(expected, rel=1e-8)


def test_rotor_inertia_is_constant_and_adds_no_bias_forces():
    """A constant inertia has no Christoffel symbols: h is unchanged (to round-off) by the rotors."""
    p = fc.ArmParameters.from_preset()
    ar, a0 = fc.Arm(_params(), model="exact"), fc.Arm(p, model="exact")
    rng = np.random.default_rng(4)
    q, qd = rng.normal(size=6) * 0.02, rng.normal(size=6)
    D = ar.mass_matrix(q) - a0.mass_matrix(q)
    assert np.allclose(ar.mass_matrix(q + 0.01) - a0.mass_matrix(q + 0.01), D, rtol=0, atol=1e-15)
    assert np.allclose(ar.bias_forces(q, qd), a0.bias_forces(q, qd), rtol=0, atol=1e-13)


def test_energy_is_conserved_with_rotors():
    """Free motion of the undamped arm with geared rotors keeps its energy (rtol 1e-10 integration:
    a drift below 1e-8 of the energy)."""
    arm = fc.Arm(_params(), model="exact")
    q0 = np.array([0.0, 0.3, 0.01, -0.002, 0.01, 0.001])
    qd0 = np.array([1.0, -2.0, 0.0, 0.0, 0.0, 0.0])
    tr = fc.simulate(arm, q0, qd0, duration=0.5, dt=1e-3, rtol=1e-10, atol=1e-12)
    E = arm.energy(tr.q, tr.qd)
    assert tr.status == "success"
    assert np.ptp(E) < 1e-8 * abs(E[0])


def test_current_limit_is_the_torque_limit():
    """n k_t i_max = 30 * 0.05 * 1.0 = 1.5 N m on joint 2; joint 1 unlimited; a [limits] torque
    smaller than the drive's wins."""
    a2 = Actuator(gear_ratio=N2, rotor_inertia=J_R2, torque_constant=0.05, current_limit=1.0)
    p = _params(a2=a2)
    assert list(torque_limits(p)) == [np.inf, 1.5]
    lim = dataclasses.replace(p, limits=dataclasses.replace(p.limits, torque=(2.0, 1.0)))
    assert list(torque_limits(lim)) == [2.0, 1.0]
    tr = fc.simulate(fc.Arm(p), np.zeros(6), duration=0.05, torque=lambda t: np.array([3.0, 3.0]), dt=1e-3)
    assert np.all(tr.u[:, 0] == 3.0) and np.all(tr.u[:, 1] == 1.5)


def _augmented(arm, command, rates, grid):
    """The reference: q, qd and the drives' torque integrated together (tau' = a (u_k - tau))."""
    x = np.zeros(2 * arm.nq + 2)
    out = [x[:2 * arm.nq].copy()]
    for k in range(len(grid) - 1):
        uk = command(grid[k])

        def f(t, y):
            nq = arm.nq
            return np.concatenate([y[nq:2 * nq], arm.forward_dynamics(y[:nq], y[nq:2 * nq], y[2 * nq:]),
                                   rates * (uk - y[2 * nq:])])
        x = solve_ivp(f, (grid[k], grid[k + 1]), x, method="DOP853", rtol=1e-11, atol=1e-13).y[:, -1]
        out.append(x[:2 * arm.nq].copy())
    return np.array(out)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_current_loop_response_matches_an_integrated_drive_state(engine, monkeypatch):
    """The exact exponential response of the held command equals integrating the drive's torque as
    a state with the arm (both at tight tolerances: agreement to 1e-9 rad, far below the 1e-2 rad
    the lag changes the response by at 20 and 50 Hz bandwidth)."""
    a1 = Actuator(gear_ratio=N1, rotor_inertia=J_R1, current_bandwidth=20.0)
    a2 = Actuator(gear_ratio=N2, rotor_inertia=J_R2, current_bandwidth=50.0)
    arm = fc.Arm(_params(a1=a1, a2=a2))
    if engine == "python":
        monkeypatch.setattr(engine_for(arm), "compiled", False)
    command = lambda t: np.array([0.3 * np.sin(5 * t), 0.1 * np.cos(3 * t)])  # noqa: E731
    tr = fc.simulate(arm, np.zeros(6), duration=0.4, torque=command, dt=1e-3, rtol=1e-10, atol=1e-12)
    ref = _augmented(arm, command, np.array([a1.lag_rate, a2.lag_rate]), tr.t)
    assert np.abs(tr.q - ref[:, :6]).max() < 1e-9
    ideal = fc.Arm(_params())
    tr0 = fc.simulate(ideal, np.zeros(6), duration=0.4, torque=command, dt=1e-3, rtol=1e-10, atol=1e-12)
    assert np.abs(tr0.q - tr.q).max() > 1e-3
    rk = fc.simulate(arm, np.zeros(6), duration=0.4, torque=command, dt=1e-3, method="rk4")
    assert np.abs(rk.q - ref[:, :6]).max() < 1e-7     # RK4 at its plant step: fourth-order error


def test_closed_loop_with_a_slow_current_loop_still_reaches_the_set_point():
    """LQR (designed for ideal drives) through 30 Hz current loops on the arm with 2 % modal
    damping: the lag costs phase, not the set-point. Without the lag the joints are within 4e-6 rad
    of it after 6 s; 1e-4 rad leaves room for the slower decay, none for an offset."""
    p = fc.ArmParameters.from_preset()
    links = {k: dataclasses.replace(getattr(p, k), damping=(0.02, 0.02)) for k in ("link1", "link2")}
    a = Actuator(current_bandwidth=30.0)
    arm = fc.Arm(dataclasses.replace(p, actuator1=a, actuator2=a, **links))
    design = fc.design_lqr(fc.Arm.from_preset(), theta_ref=(0.5, 0.5))
    tr = fc.simulate(arm, np.zeros(6), duration=6.0, controller=design)
    assert tr.status == "success"
    assert np.abs(tr.q[-1, :2] - 0.5).max() < 1e-4


def test_parameter_files_round_trip_and_bad_drives_are_refused():
    a2 = Actuator(gear_ratio=N2, rotor_inertia=J_R2, torque_constant=0.05, current_limit=1.0, current_bandwidth=500.0)
    p = _params(a2=a2)
    assert fc.ArmParameters.from_toml(p.to_toml()) == p
    assert "[actuator" not in fc.ArmParameters.from_preset().to_toml()     # the ideal arm's file is unchanged
    bad = p.to_toml().replace("current_bandwidth = 500.0", "current_bandwidth = -5.0")
    with pytest.raises(ParameterError, match=r"actuator2\.current_bandwidth must be > 0"):
        fc.ArmParameters.from_toml(bad)
    with pytest.raises(ParameterError, match=r"actuator1\.gear"):
        fc.ArmParameters.from_toml(fc.ArmParameters.from_preset().to_toml() + "\n[actuator1]\ngear = 3\n")
    with pytest.raises(ParameterError, match="current_limit needs torque_constant"):
        Actuator(current_limit=1.0)


def test_bdf_refuses_a_current_loop():
    arm = fc.Arm(_params(a1=Actuator(current_bandwidth=100.0)))
    with pytest.raises(InputError, match="current loops"):
        fc.simulate(arm, np.zeros(6), duration=0.01, torque=lambda t: np.zeros(2), dt=1e-3, method="bdf")
