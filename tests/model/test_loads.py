"""Gravity and joint friction (flexcontrol.model.loads), checked against independent results:
Euler-Bernoulli cantilever deflections, rigid-body holding torques, conservation of energy
with gravity's potential, and the work of friction."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import simpson

import flexcontrol as fc
from flexcontrol.errors import ParameterError
from flexcontrol.model.equations import NUMPY
from flexcontrol.model.loads import JointFriction, friction_torque
from flexcontrol.model.parameters import ArmParameters, with_modes

G = 9.81
#: a stiff variant of the benchmark (EI 1000 N m^2): static slopes of about 2e-3 rad, so that the
#: geometric effects of the deflection (second order in the slope, ~2e-6) stay below the
#: tolerances of the linear beam theory compared with
STIFF = 1000.0


def _arm(model="explicit", n=2, **changes):
    p = ArmParameters.from_preset()
    p = dataclasses.replace(p, link1=dataclasses.replace(p.link1, flexural_rigidity=STIFF),
                            link2=dataclasses.replace(p.link2, flexural_rigidity=STIFF), **changes)
    return fc.Arm(with_modes(p, n), model=model)


def _cantilever(p):
    """Tip deflections (m) of both links held horizontal with gravity along -y, by linear
    Euler-Bernoulli theory: uniform load rho g, and at link 1's tip the weight of hub 2, link 2
    and the payload with the moment of link 2 and the payload about joint 2."""
    l1, l2 = p.link1.length, p.link2.length
    ei1, ei2 = p.link1.flexural_rigidity, p.link2.flexural_rigidity
    m2, mh, mp = p.link2.mass, p.hub2.mass, p.payload.mass
    w2 = p.link2.density * G * l2 ** 4 / (8 * ei2) + mp * G * l2 ** 3 / (3 * ei2)
    force, moment = (mh + m2 + mp) * G, (m2 * l2 / 2 + mp * l2) * G
    w1 = p.link1.density * G * l1 ** 4 / (8 * ei1) + force * l1 ** 3 / (3 * ei1) + moment * l1 ** 2 / (2 * ei1)
    return -w1, -w2


#: measured convergence of the assumed-modes static shape to the cantilever's (link 2, the worse):
#: 1.8e-4 with two modes, 2.5e-5 with three, 1.6e-6 with four; each tolerance is about 1.5 times it
@pytest.mark.parametrize("model, n, rtol", [
    ("explicit", 2, 2.5e-4), ("exact-no-shortening", 3, 4e-5),
    pytest.param("exact", 4, 3e-6, marks=pytest.mark.slow)])
def test_static_deflection_under_gravity_is_the_cantilevers(model, n, rtol):
    arm = _arm(model, n, gravity=(0.0, -G))
    x, u = arm.equilibrium((0.0, 0.0))
    from flexcontrol.model.kinematics import tip_deflections

    w = tip_deflections(arm.modes, x[:arm.nq])
    np.testing.assert_allclose(w, _cantilever(arm.parameters), rtol=rtol)
    # the holding torques are the rigid arm's gravity moments, less the deflection's shortening of
    # the moment arms (relative 1e-5 here)
    p = arm.parameters
    l1, l2 = p.link1.length, p.link2.length
    m1, m2, mh, mp = p.link1.mass, p.link2.mass, p.hub2.mass, p.payload.mass
    rigid = [G * (m1 * l1 / 2 + (mh + m2 + mp) * l1 + m2 * l2 / 2 + mp * l2), G * (m2 * l2 / 2 + mp * l2)]
    np.testing.assert_allclose(u, rigid, rtol=1e-4)


def test_equilibrium_holds_the_arm_still():
    arm = _arm(gravity=(3.0, -G))
    x, u = arm.equilibrium((0.4, -0.7))
    nq = arm.nq
    qdd = arm.forward_dynamics(x[:nq], x[nq:], u)
    assert np.max(np.abs(qdd)) < 1e-9  # round-off of a residual solved to 1e-14 m


def test_without_gravity_the_equilibrium_is_the_rest_state():
    arm = fc.Arm.from_preset()
    x, u = arm.equilibrium((0.2, 0.3))
    np.testing.assert_array_equal(x, arm.rest_state((0.2, 0.3)))
    np.testing.assert_array_equal(u, [0.0, 0.0])


def test_energy_with_gravity_is_conserved():
    arm = _arm(gravity=(0.0, -G))
    nq = arm.nq
    traj = fc.simulate(arm, arm.rest_state((0.3, 0.5))[:nq], np.zeros(nq), duration=0.5, rtol=1e-11, atol=1e-13)
    assert traj.status == "success"
    E = arm.energy(traj.q, traj.qd)
    swing = np.ptp(arm.potential_energy(traj.q))
    assert swing > 0.1  # the arm falls: gravity's potential changes by more than 0.1 J
    assert np.max(np.abs(E - E[0])) < 1e-10 * swing  # the integrator's tolerance, 1e-11


def test_friction_dissipates_exactly_its_work():
    p = ArmParameters.from_preset()
    f1 = JointFriction(viscous=0.005, coulomb=0.01, stiction=0.015, stribeck_velocity=0.05)
    f2 = JointFriction(viscous=0.002, coulomb=0.005)
    arm = fc.Arm(dataclasses.replace(p, joint1=f1, joint2=f2))
    nq = arm.nq
    traj = fc.simulate(arm, np.zeros(nq), np.r_[1.0, -2.0, 0, 0, 0, 0], duration=1.0, dt=1e-4, rtol=1e-11,
                       atol=1e-13)
    E = arm.energy(traj.q, traj.qd)
    w1, w2 = traj.qd[:, 0], traj.qd[:, 1]
    work = simpson(friction_torque(f1, w1, NUMPY) * w1 + friction_torque(f2, w2, NUMPY) * w2, x=traj.t)
    assert work > 0.01
    # Simpson's rule on a 0.1 ms grid of a smooth power: error ~1e-12 relative
    assert abs((E[0] - E[-1]) - work) < 1e-8 * work


def test_the_friction_law_limits():
    f = JointFriction(viscous=0.01, coulomb=0.02, stiction=0.05, stribeck_velocity=0.1, smoothing_velocity=1e-4)
    w = np.array([-10.0, -1e-2, 0.0, 1e-2, 10.0])
    t = friction_torque(f, w, NUMPY)
    assert t[2] == 0.0 and np.allclose(t, -t[::-1])            # odd, zero at rest
    assert t[-1] == pytest.approx(0.01 * 10 + 0.02, rel=1e-12)  # b w + F_c far beyond w_s
    assert t[3] == pytest.approx(0.01 * 1e-2 + 0.02 + 0.03 * np.exp(-1e-2), rel=1e-9)  # near breakaway


def test_compiled_and_numpy_dynamics_agree_with_loads():
    arm = _arm(gravity=(1.0, -G), joint1=JointFriction(viscous=0.01, coulomb=0.02),
               joint2=JointFriction(coulomb=0.01))
    rng = np.random.default_rng(1)
    q = np.c_[rng.uniform(-1, 1, (5, 2)), rng.uniform(-1e-3, 1e-3, (5, 4))]
    qd = rng.uniform(-1, 1, (5, 6))
    u = rng.uniform(-1, 1, (5, 2))
    np.testing.assert_allclose(arm.forward_dynamics(q, qd, u), arm._numpy_forward_dynamics(q, qd, u),
                               rtol=1e-10, atol=1e-9)
    E = np.array(arm.casadi_function("energy")(q.T, qd.T)).ravel()
    np.testing.assert_allclose(E, arm.energy(q, qd), rtol=1e-12)


def test_parameters_round_trip_and_the_ideal_file_is_unchanged():
    p = ArmParameters.from_preset()
    assert "gravity" not in p.to_toml() and "joint1" not in p.to_toml()
    q = dataclasses.replace(p, gravity=(0.0, -G), joint2=JointFriction(viscous=0.01, coulomb=0.02, stiction=0.03))
    assert ArmParameters.from_toml(q.to_toml()) == q
    assert ArmParameters.from_dict(q.to_dict()) == q


@pytest.mark.parametrize("changes, expected", [
    ({"gravity": [0.0, -1e3]}, "gravity must have a magnitude of at most 100 m/s^2"),
    ({"gravity": [0.0]}, "gravity must be a vector [gx, gy]"),
    ({"gravity": [0.0, float("nan")]}, "gravity must hold finite numbers"),
    ({"joint1": {"coulomb": 0.02, "stiction": 0.01}}, "joint1.stiction must be >= coulomb"),
    ({"joint2": {"viscous": -1.0}}, "joint2.viscous must be >= 0"),
    ({"joint1": {"smoothing_velocity": 0.0}}, "joint1.smoothing_velocity must be > 0"),
    ({"joint1": {"damping": 1.0}}, "joint1.damping is not a parameter"),
])
def test_bad_loads_are_parameter_errors_naming_the_field(changes, expected):
    data = ArmParameters.from_preset().to_dict()
    data.update(changes)
    with pytest.raises(ParameterError, match=expected.replace("[", r"\[").replace("^", r"\^")):
        ArmParameters.from_dict(data)


@pytest.mark.slow
def test_the_finite_element_arm_sags_as_the_exact_model_under_gravity():
    pytest.importorskip("exudyn")
    from flexcontrol.model import plant_from_spec

    p = ArmParameters.from_preset()
    p = dataclasses.replace(p, link1=dataclasses.replace(p.link1, flexural_rigidity=100.0),
                            link2=dataclasses.replace(p.link2, flexural_rigidity=100.0), gravity=(0.0, -G))
    arm = fc.Arm(p)
    _, u = arm.equilibrium((0.0, 0.0))
    tips = {}
    for spec in ("exact:3", "fem:6"):
        plant = plant_from_spec(arm, spec)
        traj = fc.simulate(plant, plant.rest_state((0.0, 0.0))[:plant.nq], np.zeros(plant.nq), duration=0.3,
                           torque=lambda t: u)
        tips[spec] = traj.tip
    sag = np.ptp(tips["exact:3"][:, 1])
    assert sag > 3e-3  # released undeformed, the links fall into their sag and swing about it
    # measured 0.54 % of the swing: the finite-element arm's own differences (axial compliance, a
    # minimum payload inertia); both are converged (exact:4 and fem:12 move them by < 1e-7 m)
    assert np.max(np.abs(tips["exact:3"] - tips["fem:6"])) < 1.5e-2 * sag


def test_the_finite_element_arm_refuses_joint_friction():
    pytest.importorskip("exudyn")
    from flexcontrol.errors import InputError
    from flexcontrol.model import plant_from_spec

    arm = fc.Arm(dataclasses.replace(ArmParameters.from_preset(), joint1=JointFriction(coulomb=0.01)))
    with pytest.raises(InputError, match="parameters.joint1 is not modelled by the finite-element arm"):
        plant_from_spec(arm, "fem:4")


@pytest.mark.parametrize("name", ["lqr", "pd"])
def test_designs_under_gravity_hold_the_deflected_target(name):
    """In a vertical plane a static state feedback designed about the target's deflected
    equilibrium, with its holding torques as feedforward, brings the exact plant (three modes per
    link) to the target without a steady-state error; the same gain without the feedforward sags."""
    import dataclasses as dc

    from flexcontrol.controllers import build
    from flexcontrol.model import plant_from_spec
    from flexcontrol.sim.feedback import LinearStateFeedback

    p = ArmParameters.from_preset()
    p = dc.replace(p, gravity=(0.0, -G), link1=dc.replace(p.link1, flexural_rigidity=100.0, damping=(0.01, 0.01)),
                   link2=dc.replace(p.link2, flexural_rigidity=100.0, damping=(0.01, 0.01)))
    arm = fc.Arm(p)
    target = (0.4, 0.3)
    ctrl = build(name, arm, target=target)
    plant = plant_from_spec(arm, "exact:3")
    x0, _ = plant.equilibrium((0.3, 0.2))
    run = fc.simulate(plant, x0[:plant.nq], x0[plant.nq:], duration=3.0, controller=ctrl)
    assert run.status == "success"
    err = np.abs(run.q[-1, :2] - target)
    assert np.max(err) < 1e-4, err  # settled to 1e-4 rad; the plant's extra modes shift it by ~1e-6
    d = ctrl.design
    plain = dc.replace(ctrl, controller=LinearStateFeedback(d.gain, x_ref=d.x_ref))
    sag = fc.simulate(plant, x0[:plant.nq], x0[plant.nq:], duration=3.0, controller=plain)
    assert np.max(np.abs(sag.q[-1, :2] - target)) > 10 * np.max(err)

