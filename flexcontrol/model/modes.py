"""Assumed modes of a clamped-mass Euler-Bernoulli link.

Each link is a uniform beam ``EI w'''' + rho w_tt = 0`` on ``0 <= x <= l``, clamped at its hub
(``w(0) = w'(0) = 0``) and carrying at its tip a mass ``M`` and a rotary inertia ``J``:

    EI w''(l)  = -J w_tt'(l),        EI w'''(l) = M w_tt(l).

With ``w = phi(x) cos(omega t)`` and ``beta^4 = omega^2 rho / EI`` the mode shape is written in the
numerically stable basis

    phi(x) = a1 cos(beta x) + a2 sin(beta x) + a3 exp(-beta x) + a4 exp(-beta (l - x)),

whose coefficients are all bounded for any ``beta l`` (unlike the textbook
``cosh``/``sinh`` form, which loses ``beta l / ln 10`` digits to cancellation). The four boundary
conditions give a 4x4 matrix ``A(beta l)``; its determinant is the frequency function. Its roots
are bracketed by a scan fine enough that no two roots can share a cell (see
:func:`frequency_roots`) and refined by Brent's method to machine precision.

Modes are orthonormalised with respect to the kinetic-energy inner product of the link with
its tip load,

    int rho phi_j phi_k dx + M phi_j(l) phi_k(l) + J phi_j'(l) phi_k'(l) = m delta_jk,

and the sign of each mode is chosen so that ``v_j = int rho phi_j dx > 0``.

Examples
--------
>>> from flexcontrol.model.modes import frequency_roots
>>> [round(float(b), 4) for b in frequency_roots(0.0, 0.0, 2)]   # clamped-free beam
[1.8751, 4.6941]
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from flexcontrol.errors import ModeSolveError

__all__ = ["LinkModes", "frequency_roots", "clamped_mass_modes", "frequency_matrix"]

# Gauss-Legendre rule for the modal integrals. The integrands are smooth (trigonometric and
# exponential of beta x with beta l < 30 for 8 modes); 96 nodes integrate them to round-off.
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(96)


def frequency_matrix(b: float, mu: float, j: float) -> np.ndarray:
    """Boundary-condition matrix ``A(b)`` of the clamped-mass beam.

    Parameters
    ----------
    b : float
        Dimensionless wavenumber ``beta l`` (> 0).
    mu : float
        Tip-mass ratio ``M / (rho l)`` (>= 0).
    j : float
        Tip-inertia ratio ``J / (rho l^3)`` (>= 0).

    Returns
    -------
    ndarray, shape (4, 4)
        Rows: ``phi(0) = 0``, ``phi'(0) = 0``, moment and shear conditions at the tip, each row
        scaled to unit size so that the determinant is well conditioned for any load ratio.
    """
    c, s, e = math.cos(b), math.sin(b), math.exp(-b)
    k0 = np.array([c, s, e, 1.0])  # phi(l) / 1
    k1 = np.array([-s, c, -e, 1.0])  # phi'(l) / beta
    k2 = np.array([-c, -s, e, 1.0])  # phi''(l) / beta^2
    k3 = np.array([s, -c, -e, 1.0])  # phi'''(l) / beta^3
    jb3 = j * b**3
    mub = mu * b
    return np.array(
        [
            [1.0, 0.0, 1.0, e],
            [0.0, 1.0, -1.0, e],
            (k2 - jb3 * k1) / (1.0 + jb3),
            (k3 + mub * k0) / (1.0 + mub),
        ]
    )


def _det(b: float, mu: float, j: float) -> float:
    return float(np.linalg.det(frequency_matrix(b, mu, j)))


def _det_grid(b: np.ndarray, mu: float, j: float) -> np.ndarray:
    """``det A(b)`` on an array of ``b`` (the rows of :func:`frequency_matrix`, vectorised)."""
    c, s, e = np.cos(b), np.sin(b), np.exp(-b)
    one, zero = np.ones_like(b), np.zeros_like(b)
    k0 = np.stack([c, s, e, one], -1)
    k1 = np.stack([-s, c, -e, one], -1)
    k2 = np.stack([-c, -s, e, one], -1)
    k3 = np.stack([s, -c, -e, one], -1)
    jb3 = (j * b**3)[:, None]
    mub = (mu * b)[:, None]
    A = np.stack([np.stack([one, zero, one, e], -1), np.stack([zero, one, -one, e], -1),
                  (k2 - jb3 * k1) / (1.0 + jb3), (k3 + mub * k0) / (1.0 + mub)], axis=1)
    return np.linalg.det(A)


def frequency_roots(mu: float, j: float, n: int) -> list[float]:
    """The first ``n`` roots ``beta_k l`` of the clamped-mass frequency equation.

    The scan uses a geometric grid on (1e-6, 0.5] (a very heavy tip pushes the first root towards
    zero as ``(3 / mu)^(1/4)``) and a uniform grid of step 0.01 above. Consecutive roots are at
    least ~1.5 apart for every load ratio (they interlace with the clamped-free and
    clamped-sliding roots, whose spacing is ~pi), so no cell holds two roots and every simple root
    changes the sign of the determinant.

    Raises
    ------
    ModeSolveError
        If fewer than ``n`` roots are bracketed (names the missing mode).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1 (got {n})")
    return list(_roots(float(mu), float(j), int(n)))


@functools.lru_cache(maxsize=256)
def _roots(mu: float, j: float, n: int) -> tuple[float, ...]:
    """:func:`frequency_roots`, remembered: an arm's links are solved again each time an arm of the
    same parameters is built (a study builds its design arm many times)."""
    upper = (n + 2) * math.pi + 2.0
    grid = np.concatenate([np.geomspace(1e-6, 0.5, 240), np.arange(0.51, upper, 0.01)])
    values = _det_grid(grid, mu, j)  # the scan, vectorised; each bracket is confirmed by _det
    roots: list[float] = []
    for i in range(len(grid) - 1):
        if values[i] * values[i + 1] > 0.0:
            continue
        d0, d1 = _det(grid[i], mu, j), _det(grid[i + 1], mu, j)
        if d0 == 0.0:
            roots.append(float(grid[i]))
        elif d0 * d1 < 0.0:
            roots.append(float(brentq(_det, grid[i], grid[i + 1], args=(mu, j), xtol=1e-14, rtol=1e-15)))
        if len(roots) == n:
            return tuple(roots)
    raise ModeSolveError(
        f"could not bracket mode {len(roots) + 1} of the clamped-mass beam "
        f"(tip mass ratio {mu:g}, tip inertia ratio {j:g}) below beta*l = {upper:.3g}"
    )


@dataclass(frozen=True)
class LinkModes:
    """Orthonormal clamped-mass modes of one link.

    All arrays have one entry per mode. Mode shapes are dimensionless; deflection variables
    ``delta_j`` are in metres, so ``w(x) = sum_j phi_j(x) delta_j``.

    Attributes
    ----------
    length : float
        Link length l, m.
    density : float
        Linear density rho, kg/m.
    flexural_rigidity : float
        EI, N m^2.
    tip_mass, tip_inertia : float
        Tip load used in the eigenproblem, kg and kg m^2.
    beta_l : ndarray
        Dimensionless roots ``beta_j l``.
    omega : ndarray
        Natural angular frequencies, rad/s.
    coefficients : ndarray, shape (n, 4)
        Coefficients of ``cos, sin, exp(-beta x), exp(-beta (l - x))`` (normalised).
    phi_e, dphi_e : ndarray
        ``phi_j(l)`` (dimensionless) and ``phi_j'(l)`` (1/m).
    v, w : ndarray
        ``int rho phi_j dx`` (kg) and ``int rho phi_j x dx`` (kg m).
    """

    length: float
    density: float
    flexural_rigidity: float
    tip_mass: float
    tip_inertia: float
    beta_l: np.ndarray
    omega: np.ndarray
    coefficients: np.ndarray
    phi_e: np.ndarray
    dphi_e: np.ndarray
    v: np.ndarray
    w: np.ndarray

    def __post_init__(self):
        # a value object: its arrays are read-only copies (``modes.omega[0] = ...`` raises)
        for name in ("beta_l", "omega", "coefficients", "phi_e", "dphi_e", "v", "w"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n(self) -> int:
        """Number of modes."""
        return len(self.omega)

    @property
    def frequency_hz(self) -> np.ndarray:
        """Natural frequencies, Hz."""
        return self.omega / (2.0 * math.pi)

    @property
    def mass(self) -> float:
        """Link mass rho l, kg (the modal mass of every mode)."""
        return self.density * self.length

    @property
    def stiffness(self) -> np.ndarray:
        """Modal stiffnesses ``omega_j^2 m``, N/m."""
        return self.omega**2 * self.mass

    def shape(self, x: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """Mode shapes or their spatial derivatives at positions ``x`` (m).

        Parameters
        ----------
        x : array_like
            Positions along the undeformed link, 0 <= x <= l, m.
        derivative : int
            0 to 4: ``phi``, ``phi'`` (1/m), ``phi''`` (1/m^2), ...

        Returns
        -------
        ndarray, shape (n,) + shape(x)
        """
        x = np.asarray(x, dtype=float)
        return _evaluate(self.coefficients, self.beta_l / self.length, self.length, x, derivative)

    def shortening(self, x: np.ndarray | float) -> np.ndarray:
        """``G(x) = int_0^x phi'(s) phi'(s)^T ds`` (1/m): the axial shortening of the bent,
        inextensible link at ``x`` is ``u(x) = -1/2 delta^T G(x) delta`` (m, second order in the
        deflections).

        Parameters
        ----------
        x : float or array_like, shape (k,)
            Positions along the undeformed link, 0 <= x <= l, m.

        Returns
        -------
        ndarray, shape (n, n) or (k, n, n)

        Examples
        --------
        >>> from flexcontrol import Arm
        >>> m = Arm.from_preset().modes[0]
        >>> G = m.shortening(m.length)
        >>> bool(np.allclose(G, G.T)), bool(np.all(np.linalg.eigvalsh(G) > 0))
        (True, True)
        """
        xa = np.atleast_1d(np.asarray(x, dtype=float))
        s = 0.5 * xa[:, None] * (_GL_NODES + 1.0)        # Gauss-Legendre nodes on [0, x]
        wts = 0.5 * xa[:, None] * _GL_WEIGHTS
        d = self.shape(s, 1)                              # (n, k, nodes)
        G = np.einsum("ixk,jxk,xk->xij", d, d, wts)
        return G[0] if np.ndim(x) == 0 else G

    def gram(self) -> np.ndarray:
        """The kinetic-energy Gram matrix of the modes (kg); equals ``m I`` by construction."""
        xs, ws = quadrature(self.length)
        p = self.shape(xs)
        g = self.density * (p * ws) @ p.T
        g += self.tip_mass * np.outer(self.phi_e, self.phi_e)
        g += self.tip_inertia * np.outer(self.dphi_e, self.dphi_e)
        return g

    def stiffness_gram(self) -> np.ndarray:
        """``int EI phi_j'' phi_k'' dx`` (N/m); equals ``diag(omega^2 m)`` for exact modes."""
        xs, ws = quadrature(self.length)
        p2 = self.shape(xs, 2)
        return self.flexural_rigidity * (p2 * ws) @ p2.T


def quadrature(length: float) -> tuple[np.ndarray, np.ndarray]:
    return 0.5 * length * (_GL_NODES + 1.0), 0.5 * length * _GL_WEIGHTS


def _evaluate(coef: np.ndarray, beta: np.ndarray, length: float, x: np.ndarray, k: int) -> np.ndarray:
    if not 0 <= k <= 4:
        raise ValueError(f"derivative must be 0..4 (got {k})")
    bx = beta.reshape((-1,) + (1,) * x.ndim) * x
    bl = beta.reshape((-1,) + (1,) * x.ndim) * length
    scale = beta.reshape((-1,) + (1,) * x.ndim) ** k
    shift = k * math.pi / 2.0
    a = [coef[:, i].reshape((-1,) + (1,) * x.ndim) for i in range(4)]
    val = (a[0] * np.cos(bx + shift) + a[1] * np.sin(bx + shift)
           + a[2] * (-1.0) ** k * np.exp(-bx) + a[3] * np.exp(bx - bl))
    return scale * val


def clamped_mass_modes(
    length: float,
    density: float,
    flexural_rigidity: float,
    tip_mass: float,
    tip_inertia: float,
    n: int,
) -> LinkModes:
    """Solve and orthonormalise the first ``n`` clamped-mass modes of a uniform link.

    Parameters
    ----------
    length : float
        Link length l, m.
    density : float
        Linear mass density rho, kg/m.
    flexural_rigidity : float
        EI, N m^2.
    tip_mass : float
        Mass M at the tip, kg (>= 0).
    tip_inertia : float
        Rotary inertia J at the tip, kg m^2 (>= 0).
    n : int
        Number of modes.

    Returns
    -------
    LinkModes

    Examples
    --------
    >>> m = clamped_mass_modes(0.5, 0.2, 1.0, 0.1, 0.0005, 2)
    >>> [round(float(f), 2) for f in m.frequency_hz]
    [2.18, 15.91]
    """
    mu = tip_mass / (density * length)
    jr = tip_inertia / (density * length**3)
    roots = np.array(frequency_roots(mu, jr, n))
    beta = roots / length
    omega = beta**2 * math.sqrt(flexural_rigidity / density)
    coef = np.empty((n, 4))
    for k, b in enumerate(roots):
        a = frequency_matrix(float(b), mu, jr)
        _, sv, vt = np.linalg.svd(a)
        if not sv[-1] <= 1e-9 * sv[0]:
            raise ModeSolveError(
                f"mode {k + 1}: boundary matrix not singular at its root (sigma_min/sigma_max = {sv[-1] / sv[0]:.2e})"
            )
        coef[k] = vt[-1]
    xs, ws = quadrature(length)
    shapes = _evaluate(coef, beta, length, xs, 0)
    ends = _evaluate(coef, beta, length, np.array(length), 0)
    slopes = _evaluate(coef, beta, length, np.array(length), 1)
    norm = density * (shapes**2) @ ws + tip_mass * ends**2 + tip_inertia * slopes**2
    scale = np.sqrt(density * length / norm)
    v = density * shapes @ ws
    sign = np.where(v * scale >= 0.0, 1.0, -1.0)
    scale = scale * sign
    coef = coef * scale[:, None]
    shapes = shapes * scale[:, None]
    return LinkModes(
        length=float(length),
        density=float(density),
        flexural_rigidity=float(flexural_rigidity),
        tip_mass=float(tip_mass),
        tip_inertia=float(tip_inertia),
        beta_l=roots,
        omega=omega,
        coefficients=coef,
        phi_e=ends * scale,
        dphi_e=slopes * scale,
        v=density * shapes @ ws,
        w=density * shapes @ (ws * xs),
    )
