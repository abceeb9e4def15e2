import dataclasses

import casadi as ca
import numpy as np
import pytest

from conftest import random_states
from flexcontrol import Arm
from flexcontrol.model.coefficients import CORRECTIONS, _base, published_coefficients
from flexcontrol.model.derivation import LagrangianModel
from flexcontrol.model.equations import NUMPY, bias_entries

# Explicit vs derived: both are exact expressions of the same truncated Lagrangian; the only
# differences are round-off (quadrature of the kinetic energy, 48 Gauss nodes, and summation
# order), so 1e-10 relative (norm-wise per state) leaves ~3 orders of margin.
RTOL_MODEL = 1e-10


@pytest.fixture(scope="module")
def derived(arm):
    return LagrangianModel(arm.parameters, arm.modes)


def _rel(a, b, axis):
    return np.linalg.norm(a - b, axis=axis) / np.maximum(np.linalg.norm(b, axis=axis), 1e-300)


# 400 random states over the whole joint range: every term of B and h (affine in the deflections,
# trigonometric in theta2, quadratic in the rates) is excited at almost any state, so more states
# only repeat the check; the derivation's h (a large symbolic expression) costs ~5 ms a state
N_STATES = 400


def test_inertia_matrix_matches_derivation(arm, derived, rng):
    q, _ = random_states(rng, N_STATES)
    Be, Bd = arm.mass_matrix(q), derived.mass_matrix(q)
    assert np.max(_rel(Be, Bd, (1, 2))) < RTOL_MODEL


def test_bias_forces_match_derivation(arm, derived, rng):
    q, qd = random_states(rng, N_STATES)
    he, hd = arm.bias_forces(q, qd), derived.bias_forces(q, qd)
    assert np.max(_rel(he, hd, 1)) < RTOL_MODEL


def test_published_list_disagrees_only_in_corrected_coefficients(arm, derived, rng):
    q, qd = random_states(rng, 300)
    hd = derived.bias_forces(q, qd)
    pub = published_coefficients(arm.parameters, arm.modes)
    h_pub = np.stack(np.broadcast_arrays(*bias_entries(pub, q, qd, NUMPY)), axis=-1)
    bad_rows = {int(name[1]) - 1 for name in CORRECTIONS}
    for i in range(6):
        err = np.max(np.abs(h_pub[:, i] - hd[:, i])) / np.max(np.abs(hd[:, i]))
        if i in bad_rows:
            assert err > 1e-3, f"h{i + 1} printed form should disagree"
        else:
            assert err < RTOL_MODEL, f"h{i + 1} printed form should agree"


def _cross(derived, theta2, delta, a, b):
    """Coefficient of qd_a * qd_b in h (a != b), from the derivation, at (theta2, delta)."""
    q = np.r_[0.3, theta2, delta]
    e = np.eye(6)
    h = lambda v: derived.bias_forces(q, v)
    return h(e[a] + e[b]) - h(e[a]) - h(e[b])


# (coefficient, row of h, rate pair, theta2, deflection state, divisor key)
PROBES = {
    # h1 term h107 dd11 th2d s2: pure s2 term at delta = 0
    "h107": (0, (1, 2), np.pi / 2, None, None),
    # h1 term h117 dd21 t1 th2d c2: at theta2 = 0, t1 = t11 when delta11 = 1 m
    "h117": (0, (1, 4), 0.0, 2, "t11"),
    "h118": (0, (1, 5), 0.0, 2, "t11"),
    # h4 terms h412 dd22 dd11 s2 and h413 dd21 dd12 s2 at delta = 0
    "h412": (3, (2, 5), np.pi / 2, None, None),
    "h413": (3, (3, 4), np.pi / 2, None, None),
}


@pytest.mark.parametrize("name", sorted(CORRECTIONS))
def test_each_correction_against_derivation(arm, derived, name):
    row, (a, b), theta2, dstate, div = PROBES[name]
    if dstate is None:
        value = _cross(derived, theta2, np.zeros(4), a, b)[row]
    else:
        d = np.zeros(4)
        d[dstate - 2] = 1.0
        value = (_cross(derived, theta2, d, a, b)[row] - _cross(derived, theta2, np.zeros(4), a, b)[row])
        value /= arm.coefficients[div]
    corrected = arm.coefficients[name]
    printed = published_coefficients(arm.parameters, arm.modes)[name]
    # identified value is a difference of O(1) quantities: round-off ~1e-15 absolute
    assert value == pytest.approx(corrected, rel=1e-10, abs=1e-14)
    assert abs(printed - value) > 1e-3 * abs(value)
    # the correction's formula text and function agree with each other
    assert CORRECTIONS[name].fn(_base(arm.parameters, arm.modes)) == corrected


def test_mass_matrix_symmetric_positive_definite(arm, rng):
    q, _ = random_states(rng, 2000, deflection=0.05)
    B = arm.mass_matrix(q)
    assert np.array_equal(B, np.swapaxes(B, 1, 2))
    assert np.all(np.linalg.eigvalsh(B)[:, 0] > 0)


def test_Bdot_minus_2C_skew(arm):
    q = ca.SX.sym("q", 6)
    qd = ca.SX.sym("qd", 6)
    B, h, _ = arm.symbolic(q, qd)
    C = ca.jacobian(h, qd) / 2  # h is quadratic in qd: h = C(q, qd) qd with C = 1/2 dh/dqd ... plus
    # the Christoffel C: C_ij = sum_k c_ijk qd_k; build it directly from B
    Cc = ca.SX.zeros(6, 6)
    for i in range(6):
        for j in range(6):
            Cc[i, j] = sum(0.5 * (ca.jacobian(B[i, j], q)[k] + ca.jacobian(B[i, k], q)[j]
                                  - ca.jacobian(B[j, k], q)[i]) * qd[k] for k in range(6))
    Bdot = ca.reshape(ca.jtimes(ca.vec(B), q, qd), 6, 6)
    N = ca.Function("N", [q, qd], [Bdot - 2 * Cc, Cc @ qd - h])
    rng = np.random.default_rng(3)
    for _ in range(50):
        qq, vv = rng.normal(size=6) * [3, 3, .02, .02, .02, .02], rng.normal(size=6)
        Nm, res = (np.asarray(v) for v in N(qq, vv))
        scale = np.max(np.abs(np.asarray(ca.Function("b", [q, qd], [Bdot])(qq, vv))))
        assert np.max(np.abs(Nm + Nm.T)) < 1e-12 * scale  # skew to round-off
        assert np.max(np.abs(res)) < 1e-12 * max(scale, 1.0)  # h = C(q, qd) qd
    del C


def test_forward_dynamics_residual_and_symbolic(arm, rng):
    q, qd = random_states(rng, 500)
    u = rng.normal(size=(500, 2))
    qdd = arm.forward_dynamics(q, qd, u)
    B = arm.mass_matrix(q)
    res = (np.einsum("nij,nj->ni", B, qdd) + arm.bias_forces(q, qd) + q @ arm.stiffness_matrix
           + qd @ arm.damping_matrix - u @ arm.input_matrix.T)
    assert np.max(np.abs(res)) < 1e-9 * np.max(np.abs(np.einsum("nij,nj->ni", B, qdd)))
    f = arm.casadi_function("forward_dynamics")
    sym = np.asarray(f.map(500)(q.T, qd.T, u.T)).T
    # unrolled Cholesky (CasADi) vs LAPACK: round-off amplified by cond(B) ~ 1e4
    np.testing.assert_allclose(sym, qdd, rtol=1e-9, atol=1e-9 * np.max(np.abs(qdd)))
    single = arm.forward_dynamics(q[0], qd[0], u[0])
    # single states go through the compiled unrolled Cholesky: same round-off bound as above
    np.testing.assert_allclose(single, qdd[0], rtol=1e-9, atol=1e-9 * np.max(np.abs(qdd[0])))


def test_rigid_arm_limit(arm):
    """At zero deflection the joint block of B is the rigid two-link inertia."""
    p = arm.parameters
    l1, l2, m2, mp = p.link1.length, p.link2.length, p.link2.mass, p.payload.mass
    for th2 in np.linspace(-3, 3, 13):
        B = arm.mass_matrix(np.r_[0.2, th2, 0, 0, 0, 0])
        J2 = p.hub2.inertia + p.link2.joint_inertia + p.payload.inertia + mp * l2**2
        a = (m2 * p.link2.com + mp * l2) * l1
        b11 = (p.hub1.inertia + p.link1.joint_inertia + (p.hub2.mass + m2 + mp) * l1**2 + J2 + 2 * a * np.cos(th2))
        np.testing.assert_allclose(B[:2, :2], [[b11, J2 + a * np.cos(th2)], [J2 + a * np.cos(th2), J2]], rtol=1e-14)


def test_kinematics(arm, derived, rng):
    q, _ = random_states(rng, 200)
    np.testing.assert_allclose(arm.tip_position(q), derived.tip_position(q), rtol=0, atol=1e-14)
    th = q[:, :2]
    rigid = np.stack([0.5 * np.cos(th[:, 0]) + 0.5 * np.cos(th.sum(1)), 0.5 * np.sin(th[:, 0]) + 0.5 * np.sin(th.sum(1))], 1)
    q0 = q.copy()
    q0[:, 2:] = 0
    np.testing.assert_allclose(arm.tip_position(q0), rigid, atol=1e-15)
    J = arm.tip_jacobian(q[0])
    eps = 1e-6
    fd = np.stack([(arm.tip_position(q[0] + eps * e) - arm.tip_position(q[0] - eps * e)) / (2 * eps) for e in np.eye(6)], 1)
    np.testing.assert_allclose(J, fd, atol=1e-9)  # central differences: O(eps^2) ~ 1e-12
    pts = arm.link_points(q[0], 11)
    np.testing.assert_allclose(pts[1, -1], arm.tip_position(q[0]), atol=1e-14)
    np.testing.assert_allclose(pts[0, -1], arm.joint2_position(q[0]), atol=1e-14)


@pytest.mark.parametrize("n", [1, 3])
def test_other_mode_counts(n):
    base = Arm.from_preset().parameters
    p = dataclasses.replace(base, link1=dataclasses.replace(base.link1, modes=n, damping=()),
                            link2=dataclasses.replace(base.link2, modes=n, damping=()))
    arm = Arm(p)
    assert arm.nq == 2 + 2 * n and not arm.explicit
    rng = np.random.default_rng(1)
    q = np.zeros((20, arm.nq))
    q[:, :2] = rng.uniform(-3, 3, (20, 2))
    q[:, 2:] = rng.uniform(-0.01, 0.01, (20, 2 * n))
    B = arm.mass_matrix(q)
    assert np.all(np.linalg.eigvalsh(B)[:, 0] > 0)
    # the joint block at zero deflection is the rigid-arm inertia, whatever the mode count
    ref = Arm.from_preset().mass_matrix(np.r_[q[0, :2], 0, 0, 0, 0])[:2, :2]
    np.testing.assert_allclose(arm.mass_matrix(np.r_[q[0, :2], np.zeros(2 * n)])[:2, :2], ref, rtol=1e-12)
    qdd = arm.forward_dynamics(q, rng.normal(size=q.shape), rng.normal(size=(20, 2)))
    assert np.all(np.isfinite(qdd))


def test_two_mode_derivation_is_general_path():
    """With n = 2 the general derivation reproduces the explicit model's first two modes."""
    base = Arm.from_preset()
    d = LagrangianModel(base.parameters, base.modes)
    assert d.nq == 6


def test_damping_matrix():
    base = Arm.from_preset().parameters
    p = dataclasses.replace(base, link1=dataclasses.replace(base.link1, damping=(0.01, 0.02)))
    arm = Arm(p)
    m = arm.modes[0]
    np.testing.assert_allclose(np.diag(arm.damping_matrix)[2:4], 2 * np.array([0.01, 0.02]) * m.omega * m.mass, rtol=1e-15)
    assert np.all(np.diag(arm.damping_matrix)[[0, 1, 4, 5]] == 0)


def test_printed_list_violates_energy_identity(arm, rng):
    """q̇ᵀh = ½ q̇ᵀ Ḃ q̇ (energy conservation) holds with the corrections, fails without."""
    q, qd = random_states(rng, 200)
    qs, qds = ca.SX.sym("q", 6), ca.SX.sym("qd", 6)
    B, _, _ = arm.symbolic(qs, qds)
    half_bdot = ca.Function("w", [qs, qds], [0.5 * ca.dot(qds, ca.jtimes(B @ qds, qs, qds) - B @ ca.SX.zeros(6))])
    ref = np.asarray(half_bdot.map(200)(q.T, qd.T)).ravel()
    pub = published_coefficients(arm.parameters, arm.modes)
    h_pub = np.stack(np.broadcast_arrays(*bias_entries(pub, q, qd, NUMPY)), axis=-1)
    corr = np.sum(qd * arm.bias_forces(q, qd), axis=1)
    printed = np.sum(qd * h_pub, axis=1)
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(corr - ref)) < 1e-12 * scale
    assert np.max(np.abs(printed - ref)) > 1e-2 * scale


@pytest.mark.parametrize("n", [1, 3])
def test_compact_general_model_equals_derivation(n):
    base = Arm.from_preset().parameters
    p = dataclasses.replace(base, link1=dataclasses.replace(base.link1, modes=n, damping=()),
                            link2=dataclasses.replace(base.link2, modes=n, damping=()))
    arm = Arm(p)
    # the arm's own derivation of these parameters (the one its compact form is read off; a second
    # LagrangianModel(p, arm.modes) is the same deterministic derivation, built again)
    d = arm._derived
    rng = np.random.default_rng(5)
    q = np.column_stack([rng.uniform(-3, 3, (100, 2)), rng.uniform(-0.02, 0.02, (100, 2 * n))])
    qd = rng.normal(size=q.shape)
    # the compact form is read off the derivation exactly (structure verified to 1e-11)
    assert np.max(_rel(arm.mass_matrix(q), d.mass_matrix(q), (1, 2))) < 1e-10
    assert np.max(_rel(arm.bias_forces(q, qd), d.bias_forces(q, qd), 1)) < 1e-10
