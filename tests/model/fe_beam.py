"""A finite-element model of a clamped beam with tip mass and rotary inertia (test oracle).

Hermite-cubic Euler-Bernoulli elements; the tip mass and inertia are lumped on the last node's
translation and rotation. Independent of the analytic frequency equation in flexcontrol.model.modes.
"""

import numpy as np
from scipy.linalg import eigh


def fe_frequencies(length, density, EI, tip_mass, tip_inertia, n_el=80, n_modes=4):
    h = length / n_el
    ke = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                               [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    me = density * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                       [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    n = 2 * (n_el + 1)
    K = np.zeros((n, n))
    M = np.zeros((n, n))
    for e in range(n_el):
        idx = slice(2 * e, 2 * e + 4)
        K[idx, idx] += ke
        M[idx, idx] += me
    M[-2, -2] += tip_mass
    M[-1, -1] += tip_inertia
    K, M = K[2:, 2:], M[2:, 2:]
    # the inverse problem M x = lambda K x (lambda = 1 / omega^2) is well conditioned for the
    # lowest modes even with a very heavy tip, where K x = omega^2 M x loses digits
    lam = eigh(M, K, eigvals_only=True, subset_by_index=[n - 2 - n_modes, n - 3])
    return np.sort(1.0 / np.sqrt(lam))
