"""Property-based tests over random valid arms and states."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexcontrol import Arm
from flexcontrol.model.derivation import LagrangianModel
from flexcontrol.model.parameters import HEAVY_PAYLOAD_RATIO, ArmParameters, Hub, Link, Payload

pos = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)
# a mass or inertia that may vanish: zero, or within the parameters' physical range (>= 1e-12 SI)
nonneg = lambda hi: st.one_of(st.just(0.0), pos(1e-9, hi))


@st.composite
def arms(draw):
    links = [Link(length=draw(pos(0.2, 1.5)), density=draw(pos(0.05, 3.0)),
                  flexural_rigidity=draw(pos(0.2, 50.0))) for _ in range(2)]
    return ArmParameters(link1=links[0], link2=links[1],
                         hub1=Hub(mass=0.0, inertia=draw(nonneg(0.5))),
                         hub2=Hub(mass=draw(nonneg(3.0)), inertia=draw(nonneg(0.5))),
                         # payloads up to the heavy-payload bound of the parameters (beyond it they warn that the
                         # assumed-mode model may be poor, which the test configuration turns into an error)
                         payload=Payload(mass=draw(nonneg(1.0)) * min(
                             1.0, 0.99 * HEAVY_PAYLOAD_RATIO * sum(lk.length * lk.density for lk in links)),
                                         inertia=draw(nonneg(0.01))),
                         name="random")


SETTINGS = settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _explicit_equals_derivation(p, seed, n):
    """The explicit model of arm ``p`` against an independent symbolic derivation at ``n`` random
    states (the derivation, a symbolic model of the arm, is most of the cost of one arm)."""
    arm = Arm(p)
    d = LagrangianModel(p, arm.modes)
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-0.02, 0.02, (n, 4)) * p.link1.length])
    qd = rng.normal(size=(n, 6))
    Be, Bd = arm.mass_matrix(q), d.mass_matrix(q)
    he, hd = arm.bias_forces(q, qd), d.bias_forces(q, qd)
    # same truncated Lagrangian, two independent routes: round-off only
    assert np.max(np.linalg.norm(Be - Bd, axis=(1, 2)) / np.linalg.norm(Bd, axis=(1, 2))) < 1e-10
    assert np.max(np.linalg.norm(he - hd, axis=1) / np.linalg.norm(hd, axis=1)) < 1e-10


# Five arms: a wrong or mis-scaled coefficient of the explicit model shows on any arm whose
# masses do not hide it, and 16 random states of an arm over the whole joint range excite every
# term (B is affine in the deflections and trigonometric in theta2; h quadratic in the rates).
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arms(), st.integers(0, 2**32 - 1))
def test_explicit_equals_derivation_for_random_arms(p, seed):
    _explicit_equals_derivation(p, seed, n=16)


@pytest.mark.slow
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arms(), st.integers(0, 2**32 - 1))
def test_explicit_equals_derivation_for_many_random_arms(p, seed):
    _explicit_equals_derivation(p, seed, n=64)


@SETTINGS
@given(arms())
def test_modes_orthonormal_and_B_positive_definite(p):
    arm = Arm(p)
    for m in arm.modes:
        np.testing.assert_allclose(m.gram(), m.mass * np.eye(m.n), atol=1e-11 * m.mass)
        assert np.all(m.v > 0) and np.all(np.diff(m.omega) > 0)
    q = np.zeros((5, 6))
    q[:, 1] = np.linspace(-3, 3, 5)
    assert np.all(np.linalg.eigvalsh(arm.mass_matrix(q))[:, 0] > 0)


@SETTINGS
@given(arms())
def test_parameter_file_round_trip(p):
    assert ArmParameters.from_toml(p.to_toml()) == p


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arms(), st.integers(0, 2**32 - 1))
def test_Bdot_minus_2C_skew_for_random_arms(p, seed):
    import casadi as ca

    arm = Arm(p)
    q, qd = ca.SX.sym("q", 6), ca.SX.sym("qd", 6)
    B, h, _ = arm.symbolic(q, qd)
    # C(q, qd) from the Christoffel symbols of B; N = Bdot - 2C must be skew and C qd = h
    dB = [ca.jacobian(B[:, j], q) for j in range(6)]  # dB[j][i, k] = d B_ij / d q_k
    C = ca.SX.zeros(6, 6)
    for i in range(6):
        for j in range(6):
            C[i, j] = sum(0.5 * (dB[j][i, k] + dB[k][i, j] - dB[k][j, i]) * qd[k] for k in range(6))
    Bdot = ca.reshape(ca.jtimes(ca.vec(B), q, qd), 6, 6)
    f = ca.Function("f", [q, qd], [Bdot - 2 * C, C @ qd - h, Bdot])
    rng = np.random.default_rng(seed)
    for _ in range(10):
        qq = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-0.02, 0.02, 4) * p.link1.length]
        vv = rng.normal(size=6)
        N, r, Bd = (np.asarray(v) for v in f(qq, vv))
        scale = max(np.max(np.abs(Bd)), 1e-12)
        assert np.max(np.abs(N + N.T)) <= 1e-12 * scale  # skew to round-off
        h_scale = max(np.max(np.abs(arm.bias_forces(qq, vv))), 1e-12)
        assert np.max(np.abs(r)) <= 1e-10 * h_scale  # h = C(q, qd) qd to round-off


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arms(), st.integers(0, 2**32 - 1))
def test_exact_kinetic_energy_matches_direct_quadrature_for_random_arms(p, seed):
    from test_model_exact import direct_kinetic_energy

    arm = Arm(p, model="exact")
    rng = np.random.default_rng(seed)
    for _ in range(3):
        # deflections up to 30 % of the link length: far outside the explicit model's range
        q = np.r_[rng.uniform(-np.pi, np.pi, 2), rng.uniform(-0.3, 0.3, 4) * p.link1.length]
        qd = rng.normal(size=6)
        B = arm.mass_matrix(q)
        assert np.linalg.eigvalsh(B)[0] > 0
        # central differences at h = 1e-6 in the reference: ~1e-10 relative error
        assert 0.5 * qd @ B @ qd == pytest.approx(direct_kinetic_energy(arm, q, qd), rel=1e-8)
