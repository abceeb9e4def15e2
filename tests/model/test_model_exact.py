"""The exact model against an independent evaluation of the same kinematics.

The reference kinetic energy is computed here from scratch: the velocity of every point of the
deformed links (central differences of positions along the motion) squared and summed by
Gauss-Legendre quadrature, plus the hubs and the payload. It shares only the mode shapes with
the code under test. With the axial shortening (the default exact model) every point of a link
sits at ``x + u(x)`` along it, ``u(x) = -1/2 int_0^x w'(s)^2 ds``, computed here from the slope
field by its own quadrature.
"""

import dataclasses

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.errors import InputError
from flexcontrol.model.plant import with_modes

_XG, _WG = np.polynomial.legendre.leggauss(64)


@pytest.fixture(scope="module", params=["exact", "exact-no-shortening"])
def exact(request):
    return Arm.from_preset(model=request.param)


def _along(m, d, x, shortening):
    """x + u(x): the position along the link of the points at arc length x (m)."""
    if not shortening:
        return x
    x = np.atleast_1d(x)
    s = 0.5 * x[:, None] * (_XG + 1)                   # Gauss points on [0, x]
    slope = np.einsum("j,jkp->kp", d, m.shape(s, 1))    # w'(s), (len(x), 64)
    u = -0.5 * np.sum(0.5 * x[:, None] * _WG * slope ** 2, axis=1)
    return x + u


def _positions(arm, q):
    """Points of link 1 and link 2 (exact rotation of link 1's tip slope), joint 2, tip; and the
    absolute angles of link 2's root and tip."""
    p = arm.parameters
    m1, m2 = arm.modes
    n1 = m1.n
    l1, l2 = p.link1.length, p.link2.length
    x1, x2 = 0.5 * l1 * (_XG + 1), 0.5 * l2 * (_XG + 1)
    d1, d2 = q[2:2 + n1], q[2 + n1:]
    w1, w2 = d1 @ m1.shape(x1), d2 @ m2.shape(x2)
    sh = arm.shortening

    def rot(a, x, y):
        return np.cos(a) * x - np.sin(a) * y, np.sin(a) * x + np.cos(a) * y

    p1 = np.stack(rot(q[0], _along(m1, d1, x1, sh), w1))
    j2 = np.array(rot(q[0], _along(m1, d1, l1, sh)[0] if sh else l1, d1 @ m1.phi_e))
    phi2 = q[0] + d1 @ m1.dphi_e + q[1]
    p2 = j2[:, None] + np.stack(rot(phi2, _along(m2, d2, x2, sh), w2))
    tip = j2 + np.array(rot(phi2, _along(m2, d2, l2, sh)[0] if sh else l2, d2 @ m2.phi_e))
    return p1, p2, j2, tip, phi2, phi2 + d2 @ m2.dphi_e


def direct_kinetic_energy(arm, q, qd, h=1e-6):
    """T by quadrature of the velocity field, velocities by central differences along qd."""
    a, b = _positions(arm, q + h * qd), _positions(arm, q - h * qd)
    v = [(pa - pb) / (2 * h) for pa, pb in zip(a, b)]
    p = arm.parameters
    l1, l2 = p.link1.length, p.link2.length
    T = 0.5 * p.link1.density * 0.5 * l1 * np.sum(_WG * np.sum(v[0] ** 2, axis=0))
    T += 0.5 * p.link2.density * 0.5 * l2 * np.sum(_WG * np.sum(v[1] ** 2, axis=0))
    T += 0.5 * p.hub2.mass * v[2] @ v[2] + 0.5 * p.payload.mass * v[3] @ v[3]
    T += 0.5 * (p.hub1.inertia * qd[0] ** 2 + p.hub2.inertia * v[4] ** 2 + p.payload.inertia * v[5] ** 2)
    return T


def direct_mass_matrix(arm, q):
    """B_ij by polarisation of the (exactly quadratic) direct kinetic energy."""
    n = arm.nq
    E = np.eye(n)
    Tii = np.array([direct_kinetic_energy(arm, q, E[i]) for i in range(n)])
    B = np.diag(2 * Tii)
    for i in range(n):
        for j in range(i + 1, n):
            B[i, j] = B[j, i] = direct_kinetic_energy(arm, q, E[i] + E[j]) - Tii[i] - Tii[j]
    return B


def _large_states(rng, n, nq, deflection=0.15):
    q = np.column_stack([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-deflection, deflection, (n, nq - 2))])
    return q, rng.normal(size=(n, nq))


def test_kinetic_energy_matches_direct_quadrature(exact, rng):
    q, qd = _large_states(rng, 5, 6)
    for qi, qdi in zip(q, qd):
        T = 0.5 * qdi @ exact.mass_matrix(qi) @ qdi
        # central differences at h = 1e-6: truncation ~ h^2 and round-off ~ 1e-16 / h, relative
        assert T == pytest.approx(direct_kinetic_energy(exact, qi, qdi), rel=1e-8)


@pytest.mark.parametrize("n", [1, 3])
def test_mass_matrix_matches_direct_quadrature_any_mode_count(n, rng):
    arm = Arm(with_modes(Arm.from_preset().parameters, n), model="exact")
    q, _ = _large_states(rng, 2, arm.nq)
    for qi in q:
        B = arm.mass_matrix(qi)
        # same difference error as above, relative to the largest entry (kg m^2)
        np.testing.assert_allclose(B, direct_mass_matrix(arm, qi), atol=1e-8 * np.max(np.abs(B)))
        assert np.linalg.eigvalsh(B)[0] > 0


def _christoffel(arm, q, qd, h=1e-6):
    """C(q, qd) and Bdot from central differences of B."""
    n = arm.nq
    dB = np.array([(arm.mass_matrix(q + h * e) - arm.mass_matrix(q - h * e)) / (2 * h) for e in np.eye(n)])
    # dB[k, i, j] = d B_ij / d q_k
    C = 0.5 * (np.einsum("kij,k->ij", dB, qd) + np.einsum("jik,k->ij", dB, qd) - np.einsum("ijk,k->ij", dB, qd))
    return C, np.einsum("kij,k->ij", dB, qd)


def test_bias_forces_are_christoffel_and_bdot_minus_2c_is_skew(exact, rng):
    q, qd = _large_states(rng, 4, 6)
    for qi, qdi in zip(q, qd):
        C, Bdot = _christoffel(exact, qi, qdi)
        h = exact.bias_forces(qi, qdi)
        scale = np.max(np.abs(Bdot)) * np.max(np.abs(qdi))
        # difference error of the derivatives of B (h = 1e-6) relative to |Bdot| |qd|
        np.testing.assert_allclose(h, C @ qdi, atol=1e-7 * scale)
        N = Bdot - 2 * C
        np.testing.assert_allclose(N, -N.T, atol=1e-7 * np.max(np.abs(Bdot)))


def test_energy_is_conserved_without_torque_and_damping(exact):
    from flexcontrol import simulate

    q0 = np.array([0.0, 1.5, 0.05, 0.0, 0.02, 0.0])
    qd0 = np.array([1.0, -2.0, 0.0, 0.0, 0.0, 0.0])
    tr = simulate(exact, q0, qd0, duration=2.0, rtol=1e-11, atol=1e-13)
    assert tr.success
    # DOP853 at rtol 1e-11 over 2 s: the drift is the accumulated local error (measured ~1e-10)
    assert np.max(np.abs(tr.energy - tr.energy[0])) < 1e-8 * tr.energy[0]


def test_shortening_vanishes_at_zero_deflection_only(rng):
    """The axial shortening is second order in the deflections and its rate first order: B with
    and without it is identical on the undeformed arm, and differs (by O(delta)) once it bends."""
    a, b = Arm.from_preset(model="exact"), Arm.from_preset(model="exact-no-shortening")
    q, _ = _large_states(rng, 4, 6, deflection=0.002)
    for qi in q:
        q0 = qi.copy()
        q0[2:] = 0.0
        np.testing.assert_allclose(a.mass_matrix(q0), b.mass_matrix(q0), rtol=0, atol=1e-15)
        diff = np.abs(a.mass_matrix(qi) - b.mass_matrix(qi)).max()
        # first order: |B| ~ 0.3 kg m^2 times delta / l ~ 4e-3 times the slope-field factors
        assert 1e-8 < diff < 1e-2 * np.abs(a.mass_matrix(qi)).max()


def test_agreement_with_the_explicit_model_by_order(arm, rng):
    # the explicit model has no axial shortening: its counterpart is the exact model without it
    exact = Arm.from_preset(model="exact-no-shortening")
    """Identical at zero deflection. The explicit model truncates B to first order in the
    deflections (an O(delta^2) difference) and turns link 2 by Book's small-angle matrix
    E(a1) = I + a1 J, which is not a rotation (det = 1 + a1^2: it stretches link 2 at the rate
    a1 a1'); that rate meets the joint-2 velocity, so the (theta1, delta1) and (delta1, delta1)
    blocks of B differ at first order. Every other entry differs at second order."""
    first = np.zeros((6, 6), bool)
    first[0, 2:4] = first[2:4, 0] = True
    first[2:4, 2:4] = True
    q, _ = _large_states(rng, 6, 6, deflection=0.002)
    for qi in q:
        q0 = qi.copy()
        q0[2:] = 0.0
        np.testing.assert_allclose(exact.mass_matrix(q0), arm.mass_matrix(q0), rtol=0, atol=1e-13)
        d = []
        for eps in (1.0, 0.5):
            qe = q0.copy()
            qe[2:] = eps * qi[2:]
            d.append(np.abs(exact.mass_matrix(qe) - arm.mass_matrix(qe)))
        seen = d[1] > 1e-13  # entries that differ at all (above round-off)
        ratio = d[0][seen] / d[1][seen]
        # halving the deflections divides an O(delta^k) difference by 2^k; at 2 mm the next order
        # moves the ratio by less than 5 %
        np.testing.assert_allclose(ratio[~first[seen]], 4.0, rtol=0.05)
        np.testing.assert_allclose(ratio[first[seen]], 2.0, rtol=0.05)


def test_explicit_model_breaks_down_where_exact_stays_definite(arm, exact):
    q = np.array([0.0, 1.5, 0.6, 0.0, 0.0, 0.0])
    assert np.linalg.eigvalsh(arm.mass_matrix(q))[0] < 0
    assert np.linalg.eigvalsh(exact.mass_matrix(q))[0] > 0


def test_compiled_casadi_and_batched_paths_agree(exact, rng):
    q, qd = _large_states(rng, 50, 6, deflection=0.05)
    u = rng.normal(size=(50, 2))
    batch = exact.forward_dynamics(q, qd, u)
    f = exact.casadi_function("forward_dynamics")
    sym = np.asarray(f.map(50)(q.T, qd.T, u.T)).T
    # same generated expressions; different evaluation order only (round-off x cond(B) ~ 1e4)
    np.testing.assert_allclose(batch, sym, rtol=1e-10, atol=1e-10 * np.max(np.abs(sym)))
    single = np.array([exact.forward_dynamics(a, b, c) for a, b, c in zip(q, qd, u)])
    np.testing.assert_allclose(single, batch, rtol=1e-12, atol=1e-12 * np.max(np.abs(batch)))
    res = np.einsum("nij,nj->ni", exact.mass_matrix(q), batch) + exact.bias_forces(q, qd) + q @ exact.stiffness_matrix
    np.testing.assert_allclose(res, u @ exact.input_matrix.T, atol=1e-9 * np.max(np.abs(res)))


def test_model_kind_is_validated_and_reported(tmp_path):
    with pytest.raises(InputError, match="model"):
        Arm.from_preset(model="truncated")
    p = tmp_path / "arm.toml"
    p.write_text(Arm.from_preset().parameters.to_toml())
    a = Arm.from_file(p, model="exact")
    assert a.model == "exact" and not a.explicit and "exact" in repr(a)
    assert Arm.from_preset().model == "explicit"
    x = a.rest_state([0.5, -0.5])
    assert x.shape == (12,) and x[:2].tolist() == [0.5, -0.5] and not x[2:].any()
    assert dataclasses.replace(a.parameters) == a.parameters


def test_linearisation_at_rest_equals_the_explicit_models(arm, exact):
    """At rest B(theta, 0), K and D are the same for both models and h is quadratic in the
    rates, so the two linearisations coincide (the models part only away from rest)."""
    import casadi as ca

    x, u = ca.SX.sym("x", 12), ca.SX.sym("u", 2)
    for th in ([0.0, 0.0], [0.3, 1.5], [-1.0, 2.8]):
        x0 = arm.rest_state(th)
        AB = []
        for a in (arm, exact):
            f = a.casadi_function("ode")
            J = ca.Function("J", [x, u], [ca.jacobian(f(x, u), x), ca.jacobian(f(x, u), u)])
            AB.append([np.asarray(m) for m in J(x0, np.zeros(2))])
        # same expressions at delta = 0 evaluated through different graphs: round-off x cond(B)
        for m_ex, m_exact in zip(*AB):
            np.testing.assert_allclose(m_exact, m_ex, rtol=1e-10, atol=1e-10 * np.max(np.abs(m_ex)))
