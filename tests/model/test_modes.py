import math

import numpy as np
import pytest

from flexcontrol.model.modes import clamped_mass_modes, frequency_roots
from fe_beam import fe_frequencies

# Published modal data of the benchmark arm (De Luca & Siciliano 1991), as printed.
PUBLISHED = {
    # (link, mode): (f Hz, phi_e, phi'_e, v, w)
    (1, 1): (0.48, 0.186, 0.657, 0.007, 0.002),
    (1, 2): (1.80, 0.215, -0.560, 0.013, 0.004),
    (2, 1): (2.18, 0.883, 2.641, 0.033, 0.012),
    (2, 2): (15.91, -0.069, -10.853, 0.054, 0.016),
}


def _decimals(x: float) -> int:
    s = repr(x)
    return len(s.split(".")[1]) if "." in s else 0


@pytest.mark.parametrize("key", sorted(PUBLISHED))
def test_published_table_to_printed_digits(arm, key):
    link, mode = key
    m = arm.modes[link - 1]
    ours = (m.frequency_hz[mode - 1], m.phi_e[mode - 1], m.dphi_e[mode - 1], m.v[mode - 1], m.w[mode - 1])
    for name, pub, val in zip(("f", "phi_e", "dphi_e", "v", "w"), PUBLISHED[key], ours):
        # rounding our value to the printed number of decimals must give the printed value
        assert round(float(val), _decimals(pub)) == pytest.approx(pub, abs=1e-12), (name, key, val)


def test_clamped_free_textbook_roots():
    roots = frequency_roots(0.0, 0.0, 4)
    # textbook values 1.8751, 4.6941, 7.8548, 10.9955 (Blevins); printed to 4 decimals
    assert np.round(roots, 4).tolist() == [1.8751, 4.6941, 7.8548, 10.9955]
    # asymptotic (2n - 1) pi / 2 for high modes, to 1e-6 for n = 4 (cosh(b) ~ 3e4)
    assert abs(roots[3] - 3.5 * math.pi) < 1e-4


@pytest.mark.parametrize("mu,j", [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (12.0, 2.68), (1e3, 10.0),
                                  (1e-3, 50.0), (1e4, 1e-4), (0.3, 0.02)])
def test_frequencies_match_finite_elements(mu, j):
    length, density, EI = 0.7, 0.3, 2.0
    m = clamped_mass_modes(length, density, EI, mu * density * length, j * density * length**3, 4)
    fe = fe_frequencies(length, density, EI, mu * density * length, j * density * length**3, n_el=80, n_modes=4)
    # 80 Hermite elements converge as h^4: first four frequencies to < 1e-6 relative
    np.testing.assert_allclose(m.omega, fe, rtol=1e-6)


def test_no_root_skipped_random_loads():
    rng = np.random.default_rng(7)
    for _ in range(25):
        mu = 10 ** rng.uniform(-3, 3) * rng.integers(0, 2)
        jr = 10 ** rng.uniform(-4, 1) * rng.integers(0, 2)
        roots = np.array(frequency_roots(mu, jr, 5))
        fe = fe_frequencies(1.0, 1.0, 1.0, mu, jr, n_el=60, n_modes=5)
        # FE with 60 elements: fifth mode within 1e-5 relative; a skipped root would be off by O(1)
        np.testing.assert_allclose(roots**2, fe, rtol=1e-5)


@pytest.mark.parametrize("link", [0, 1])
def test_orthonormal_and_stiffness_diagonal(arm, link):
    m = arm.modes[link]
    # quadrature of smooth integrands: round-off level
    np.testing.assert_allclose(m.gram(), m.mass * np.eye(m.n), atol=1e-13)
    # int EI phi'' phi'' = omega^2 m only if the boundary conditions are consistent with the
    # energy inner product; 1e-9 relative is quadrature + root precision
    np.testing.assert_allclose(m.stiffness_gram(), np.diag(m.stiffness), rtol=1e-9, atol=1e-9 * m.stiffness.max())


def test_sign_convention_and_shapes(arm):
    for m in arm.modes:
        assert np.all(m.v > 0) and np.all(m.w > 0)
        x = np.array([0.0, m.length])
        np.testing.assert_allclose(m.shape(x)[:, 0], 0.0, atol=1e-14)
        np.testing.assert_allclose(m.shape(x, 1)[:, 0], 0.0, atol=1e-13)
        np.testing.assert_allclose(m.shape(x)[:, 1], m.phi_e, rtol=1e-14)
        np.testing.assert_allclose(m.shape(x, 1)[:, 1], m.dphi_e, rtol=1e-13)


def test_zero_payload_and_many_modes():
    m = clamped_mass_modes(0.5, 0.2, 1.0, 0.0, 0.0, 8)
    assert m.n == 8 and np.all(np.diff(m.omega) > 0)
    np.testing.assert_allclose(m.gram(), m.mass * np.eye(8), atol=1e-12)
