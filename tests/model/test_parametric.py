"""Parametric compiled libraries (flexcontrol.model.parametric): one library per model kind and
mode count, each arm's numbers as its parameter vector."""

import dataclasses

import numpy as np
import pytest

import flexcontrol as fc
from flexcontrol.model import native
from flexcontrol.model.actuators import Actuator
from flexcontrol.model.parameters import with_modes

pytestmark = pytest.mark.skipif(native.compiler_available() is None, reason="needs a C compiler")


def _variant(p, ei2=1.0, payload=0.1, zeta=0.0):
    n = p.link1.modes
    link2 = dataclasses.replace(p.link2, flexural_rigidity=p.link2.flexural_rigidity * ei2, damping=(zeta,) * n)
    return dataclasses.replace(p, link2=link2, payload=dataclasses.replace(p.payload, mass=payload))


@pytest.mark.parametrize("model,modes", [("explicit", 2), ("exact", 3), ("exact-no-shortening", 4)])
def test_arms_of_one_structure_share_a_library_and_keep_their_own_numbers(model, modes):
    """Two arms with different EI, payload, damping and rotors: one library, and each arm's
    compiled forward dynamics and B equal its own CasADi functions (built from its numbers as
    constants) to round-off (1e-13 relative: the same expressions, evaluated in another order)."""
    p = with_modes(fc.ArmParameters.from_preset(), modes)
    arms = [fc.Arm(_variant(p), model=model),
            fc.Arm(dataclasses.replace(_variant(p, 0.8, 0.2, 0.01), actuator1=Actuator(gear_ratio=40, rotor_inertia=1e-5)),
                   model=model)]
    assert arms[0]._native.model is arms[1]._native.model
    rng = np.random.default_rng(7)
    for a in arms:
        q, qd, u = rng.normal(size=a.nq) * 0.02, rng.normal(size=a.nq), rng.normal(size=2)
        ref = np.asarray(a.casadi_function("forward_dynamics")(q, qd, u)).ravel()
        assert np.allclose(a.forward_dynamics(q, qd, u), ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())
        assert np.allclose(a.mass_matrix(q), np.asarray(a.casadi_function("mass_matrix")(q)), rtol=1e-14, atol=1e-16)
    a, b = arms
    q = np.zeros(a.nq)
    assert not np.allclose(a.forward_dynamics(q, q + 0.1, np.ones(2)), b.forward_dynamics(q, q + 0.1, np.ones(2)))


def test_a_new_arm_of_a_known_structure_compiles_nothing(monkeypatch):
    """After the first arm, a new explicit arm (an identification candidate) makes no new library
    (neither compiled nor loaded from the disk cache)."""
    from flexcontrol.model import compiled

    p = fc.ArmParameters.from_preset()
    assert fc.Arm(_variant(p, 0.9))._native is not None
    made = []
    init = compiled.CompiledModel.__init__
    monkeypatch.setattr(compiled.CompiledModel, "__init__", lambda self, *a, **k: made.append(a[0]) or init(self, *a, **k))
    tr = fc.simulate(fc.Arm(_variant(p, 0.77, 0.13)), np.zeros(6), duration=0.1,
                     torque=lambda t: np.array([0.1, 0.0]), dt=1e-3)
    assert tr.status == "success" and made == []
    assert fc.Arm(dataclasses.replace(p, gravity=(0.0, -9.123)))._native is not None   # a library is made
    assert len(made) == 1


def test_friction_shares_the_library_and_gravity_keeps_its_own():
    """Joint friction is part of the parameter vector (a friction fit compiles nothing per
    candidate) and matches the arm's own functions to round-off; gravity's potential is not."""
    from flexcontrol.model.loads import JointFriction

    p = fc.ArmParameters.from_preset()
    rough = fc.Arm(dataclasses.replace(p, joint1=JointFriction(viscous=0.004, coulomb=0.003),
                                       joint2=JointFriction(viscous=0.001, coulomb=0.001, stiction=0.002)))
    plain, heavy = fc.Arm(p), fc.Arm(dataclasses.replace(p, gravity=(0.0, -9.81)))
    assert rough._native.model is plain._native.model
    rng = np.random.default_rng(2)
    q, qd, u = rng.normal(size=6) * 0.02, rng.normal(size=6) * 0.01, rng.normal(size=2)
    ref = np.asarray(rough.casadi_function("forward_dynamics")(q, qd, u)).ravel()
    assert np.allclose(rough.forward_dynamics(q, qd, u), ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())
    assert not np.allclose(rough.forward_dynamics(q, qd, u), plain.forward_dynamics(q, qd, u))
    assert plain._native.model is not heavy._native.model
    assert heavy._native.model.n_params == 0


def test_the_explicit_model_with_other_mode_counts_keeps_its_own_dynamics_when_compiled():
    """The explicit model with three modes per link is its Lagrangian derivation (B truncated to
    first order): compiling it must not swap in another model. Before and after its compiled form
    exists, B, h and the forward dynamics are the derivation's, to round-off (1e-12 relative: the
    same expressions, evaluated by generated C instead of CasADi's virtual machine)."""
    import dataclasses

    import numpy as np

    from flexcontrol import Arm, ArmParameters
    from flexcontrol.model import parametric

    p = ArmParameters.from_preset()
    p = dataclasses.replace(p, link1=dataclasses.replace(p.link1, modes=3, damping=()),
                            link2=dataclasses.replace(p.link2, modes=3, damping=()))
    arm = Arm(p)
    assert not parametric.supports(arm)
    rng = np.random.default_rng(3)
    # deflections of 5 % of the link length: the truncated and the exact kinetic energy differ
    # there by about 1e-3 relative, a thousand times the tolerance
    q = np.column_stack([rng.uniform(-3, 3, (20, 2)), 0.05 * rng.uniform(-1, 1, (20, 6))])
    qd, u = rng.normal(size=q.shape), rng.normal(size=(20, 2))
    before = arm.mass_matrix(q), arm.bias_forces(q, qd)
    fd = np.asarray(arm.casadi_function("forward_dynamics").map(20)(q.T, qd.T, u.T)).T
    assert arm._native is not None   # the compiled form, built here
    after = arm.mass_matrix(q), arm.bias_forces(q, qd)
    for a, b in zip(before, after):
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))
    got = np.array([arm.forward_dynamics(q[k], qd[k], u[k]) for k in range(20)])
    assert np.max(np.abs(got - fd)) <= 1e-12 * np.max(np.abs(fd))
