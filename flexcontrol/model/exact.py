"""The exact model: the assumed-modes kinematics with nothing truncated.

Kinematics (planar, SI units, angles in rad):

* link 1 point ``p1(x) = R(theta1) [x + u1(x), w1(x)]``, ``w1(x) = sum_j phi_1j(x) delta_1j``,
  with the axial shortening of the bent inextensible link ``u1(x) = -1/2 int_0^x w1'(s)^2 ds
  = -1/2 delta_1^T G_1(x) delta_1`` (second-order kinematics; ``model="exact-no-shortening"``
  sets ``u = 0``, the linear kinematics of the classic assumed-modes models, which lacks the
  centrifugal stiffening of a spinning link and diverges spuriously at speed);
* joint 2 (hub 2: mass ``mh2``) at ``p1(l1)``; link 2's frame is turned by ``theta1``, then by
  the *exact* rotation ``R(alpha1)`` of link 1's tip slope ``alpha1 = w1'(l1)``, then by
  ``theta2``: its angle is ``phi2 = theta1 + alpha1 + theta2``;
* link 2 point ``p2(x) = p1(l1) + R(phi2) [x + u2(x), w2(x)]``; payload (``mp``) at ``p2(l2)``;
* hub 1 turns with ``theta1``, hub 2 with the root of link 2 (``phi2``), the payload with the
  tip of link 2 (``phi2 + alpha2``, ``alpha2 = w2'(l2)``).

For a body whose frame turns at ``phi'`` and whose origin moves at ``v_o`` (components
``(a, b) = R(phi)^T v_o`` in the body frame), the kinetic energy of its mass distribution
``rho(x)`` over points ``[x, w(x)]`` is, with no approximation,

    2 T = m |v_o|^2 + phi'^2 (I_xx + delta^T M delta) + delta'^T M delta' + 2 phi' w^T delta'
          + 2 [ -a phi' v^T delta + b (phi' S_x + v^T delta') ],

where ``m = int rho``, ``S_x = int rho x``, ``I_xx = int rho x^2``, ``v = int rho phi``,
``w = int rho x phi`` and ``M = int rho phi phi^T`` are position-independent mode integrals
(Gauss-Legendre quadrature of the clamped-mass shapes; the payload adds its point-mass terms
to link 2's integrals). The shortening adds the terms of :func:`shortening_terms` (integrals of
``G``: up to fourth order in the deflections, among them the stiffening ``-phi'^2 delta^T Gx
delta``). Hence ``T = 1/2 qd^T B(q) qd`` with ``B`` a smooth function of
``theta2 + alpha1`` (through ``cos``, ``sin``) and polynomial in the deflections; ``B`` is the
Hessian of ``T`` in the rates and ``h = (dB/dt) qd - dT/dq`` follows from its Christoffel
symbols. The explicit model is the first-order truncation of this ``B`` with ``R(alpha1)``
replaced by ``I + alpha1 [[0, -1], [1, 0]]``; the two agree to first order in the deflections.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm
>>> arm = Arm.from_preset(model="exact")
>>> B = arm.mass_matrix(np.array([0.0, 1.5, 0.6, 0.0, 0.0, 0.0]))
>>> bool(np.all(np.linalg.eigvalsh(B) > 0))
True
"""

from __future__ import annotations

import numpy as np

from flexcontrol.model.modes import LinkModes, quadrature
from flexcontrol.model.parameters import ArmParameters

__all__ = ["mode_integrals", "kinetic_energy", "exact_functions", "exact_constants", "kinetic_energy_from"]


def mode_integrals(link, modes: LinkModes, tip_mass: float = 0.0) -> dict:
    """Position-independent mass integrals of one link, with an optional point mass at its tip.

    With ``G(x) = int_0^x phi' phi'^T`` (:meth:`~flexcontrol.model.modes.LinkModes.shortening`)
    and ``G_e = G(l)``, the integrals of the axial shortening ``u(x) = -1/2 delta^T G(x) delta``
    are ``Gbar = int rho G``, ``Gx = int rho x G``, ``H[i] = int rho phi_i G`` and
    ``Q4[(ij), (kl)] = int rho G_ij G_kl`` (all with the tip mass).

    Parameters
    ----------
    link : Link
        The link's parameters (its mass, first and second moments about the joint).
    modes : LinkModes
        Its assumed modes.
    tip_mass : float
        Point mass at ``x = l`` added to the integrals, kg.

    Returns
    -------
    dict
        ``m`` (kg), ``sx`` (kg m), ``ixx`` (kg m^2), ``v`` (kg, per mode), ``w`` (kg m, per
        mode), ``M`` (kg, n x n); ``Ge`` (1/m), ``Gbar`` (kg/m), ``Gx`` (kg), ``H`` (kg/m,
        n x n x n) and ``Q4`` (kg/m^2, n^2 x n^2).
    """
    xs, ws = quadrature(modes.length)
    p = modes.shape(xs)
    rw = modes.density * ws
    M = (p * rw) @ p.T + tip_mass * np.outer(modes.phi_e, modes.phi_e)
    lgt = modes.length
    n = modes.n
    G = modes.shortening(xs)                      # (k, n, n)
    Ge = modes.shortening(lgt)
    Gf = G.reshape(len(xs), n * n)
    return dict(m=link.mass + tip_mass, sx=link.mass * link.com + tip_mass * lgt,
                ixx=link.joint_inertia + tip_mass * lgt**2,
                v=np.asarray(modes.v) + tip_mass * modes.phi_e,
                w=np.asarray(modes.w) + tip_mass * lgt * modes.phi_e, M=M,
                Ge=Ge, Gbar=np.einsum("k,kij->ij", rw, G) + tip_mass * Ge,
                Gx=np.einsum("k,kij->ij", rw * xs, G) + tip_mass * lgt * Ge,
                H=np.einsum("k,ik,kjl->ijl", rw, p, G) + tip_mass * np.einsum("i,jl->ijl", modes.phi_e, Ge),
                Q4=(Gf.T * rw) @ Gf + tip_mass * np.outer(Ge.ravel(), Ge.ravel()))


def _dot(c, xs):
    """``sum c_i x_i`` for numeric ``c`` (numpy) or symbolic ``c`` (a CasADi column)."""
    out = 0.0
    if isinstance(c, np.ndarray) or not hasattr(c, "numel"):
        for a, x in zip(np.ravel(c), xs):
            out = out + float(a) * x
        return out
    for k, x in zip(range(c.numel()), xs):
        out = out + c[k] * x
    return out


def _quad(M, a, b):
    """``a^T M b``; numeric zeros of ``M`` are skipped, symbolic entries all kept."""
    out = 0.0
    n = len(a)
    numeric = isinstance(M, np.ndarray)
    for i in range(n):
        for j in range(n):
            if not numeric:
                out = out + M[i, j] * a[i] * b[j]
            elif M[i, j] != 0.0:
                out = out + float(M[i, j]) * a[i] * b[j]
    return out


def _pairs(a, b):
    """The products ``a_i b_j`` in row-major order (n^2 of them)."""
    return [x * y for x in a for y in b]


def _body(I, va, vb, vo2, phid, d, dd, shortening=False):
    """Twice the kinetic energy of one body (see the module docstring); with ``shortening`` its
    points sit at ``[x + u(x), w(x)]``, ``u = -1/2 d^T G(x) d`` (see :func:`shortening_terms`)."""
    vd = _dot(I["v"], d)
    two_t = (I["m"] * vo2 + phid**2 * (I["ixx"] + _quad(I["M"], d, d)) + _quad(I["M"], dd, dd)
             + 2 * phid * _dot(I["w"], dd) + 2 * (-va * phid * vd + vb * (phid * I["sx"] + _dot(I["v"], dd))))
    if shortening:
        two_t = two_t + shortening_terms(I, va, vb, phid, d, dd)
    return two_t


def shortening_terms(I, va, vb, phid, d, dd):
    """The terms of twice the kinetic energy that the axial shortening adds to one body.

    With ``u = -1/2 d^T G d`` and ``u' = -d^T G dd`` in the body's velocity
    ``(a - phi' w + u', b + phi' (x + u) + w')`` (``a, b = va, vb``):

        phi'^2 (-d^T Gx d + 1/4 Q4(d d, d d)) + Q4(d dd, d dd) + 2 phi' H(d, d, dd)
        - phi' H(dd, d, d) - 2 a d^T Gbar dd - b phi' d^T Gbar d,

    with ``H(a, b, c) = sum H_ijk a_i b_j c_k`` and ``Q4(z, z) = z^T Q4 z`` over the products
    ``z = (a_i b_j)``. The term ``-phi'^2 d^T Gx d`` is the centrifugal stiffening of a spinning
    link; ``-b phi' d^T Gbar d`` the stiffening by the base's acceleration along the link.
    """
    n = len(d)
    H = I["H"]
    hdd = [_quad(H[i], d, dd) for i in range(n)]      # d^T H_i dd
    hd = [_quad(H[i], d, d) for i in range(n)]        # d^T H_i d
    zdd, zd = _pairs(d, dd), _pairs(d, d)
    return (phid**2 * (-_quad(I["Gx"], d, d) + 0.25 * _quad(I["Q4"], zd, zd)) + _quad(I["Q4"], zdd, zdd)
            + 2 * phid * _dot(np.ones(n), [d[i] * hdd[i] for i in range(n)])
            - phid * _dot(np.ones(n), [dd[i] * hd[i] for i in range(n)])
            - 2 * va * _quad(I["Gbar"], d, dd) - vb * phid * _quad(I["Gbar"], d, d))


def exact_constants(parameters: ArmParameters, modes: tuple[LinkModes, LinkModes]) -> dict:
    """Every number the exact kinetic energy uses: the mode integrals of both links (``I1``,
    ``I2``: :func:`mode_integrals`, link 2's with the payload), the tip deflections and slopes of the
    modes, link 1's length and the hubs' and payload's masses and inertias (SI)."""
    p = parameters
    m1, m2 = modes
    return {"I1": mode_integrals(p.link1, m1), "I2": mode_integrals(p.link2, m2, p.payload.mass),
            "phi_e1": np.asarray(m1.phi_e, float), "dphi_e1": np.asarray(m1.dphi_e, float),
            "dphi_e2": np.asarray(m2.dphi_e, float), "l1": float(p.link1.length), "Jh1": float(p.hub1.inertia),
            "mh2": float(p.hub2.mass), "Jh2": float(p.hub2.inertia), "Jp": float(p.payload.inertia)}


def kinetic_energy(parameters: ArmParameters, modes: tuple[LinkModes, LinkModes], q, qd, ns, *,
                   shortening: bool = True):
    """The exact kinetic energy ``T(q, qd)``, J, as an expression in namespace ``ns``.

    ``q``, ``qd`` are indexable by coordinate (CasADi vectors or sequences of floats/arrays);
    ``ns`` provides ``sin`` and ``cos`` (:data:`flexcontrol.model.equations.NUMPY` or ``CASADI``).
    With ``shortening`` (default) every point of a link sits at ``x + u(x)`` along it, ``u`` the
    axial shortening of the bent inextensible link (second-order kinematics): link points,
    joint 2 with hub 2, link 2 and the payload.
    """
    return kinetic_energy_from(exact_constants(parameters, modes), (modes[0].n, modes[1].n), q, qd, ns,
                               shortening=shortening)


def kinetic_energy_from(C: dict, n_modes: tuple[int, int], q, qd, ns, *, shortening: bool = True):
    """:func:`kinetic_energy` from the numbers of :func:`exact_constants` (numeric, or CasADi
    symbols of the same shapes: the parametric model of :mod:`flexcontrol.model.parametric`)."""
    n1, n2 = n_modes
    d1 = [q[2 + k] for k in range(n1)]
    d2 = [q[2 + n1 + k] for k in range(n2)]
    d1d = [qd[2 + k] for k in range(n1)]
    d2d = [qd[2 + n1 + k] for k in range(n2)]
    th1d, th2d = qd[0], qd[1]
    I1, I2 = C["I1"], C["I2"]
    two_t = C["Jh1"] * th1d**2 + _body(I1, 0.0, 0.0, 0.0, th1d, d1, d1d, shortening)
    w1e, w1ed = _dot(C["phi_e1"], d1), _dot(C["phi_e1"], d1d)
    alpha1, alpha1d = _dot(C["dphi_e1"], d1), _dot(C["dphi_e1"], d1d)
    px, py = -th1d * w1e, th1d * C["l1"] + w1ed  # joint-2 velocity in link 1's frame
    if shortening:  # joint 2 at (l1 + u1(l1), w1(l1)) in link 1's frame
        px = px - _quad(I1["Ge"], d1, d1d)
        py = py - 0.5 * th1d * _quad(I1["Ge"], d1, d1)
    gam = alpha1 + q[1]
    cg, sg = ns.cos(gam), ns.sin(gam)
    va, vb = cg * px + sg * py, -sg * px + cg * py  # ... in link 2's frame
    vo2 = px**2 + py**2
    phi2d = th1d + alpha1d + th2d
    two_t = two_t + C["mh2"] * vo2 + C["Jh2"] * phi2d**2
    two_t = two_t + _body(I2, va, vb, vo2, phi2d, d2, d2d, shortening)
    two_t = two_t + C["Jp"] * (phi2d + _dot(C["dphi_e2"], d2d)) ** 2
    return 0.5 * two_t


def exact_functions(parameters: ArmParameters, modes: tuple[LinkModes, LinkModes], *,
                    shortening: bool = True) -> dict:
    """CasADi functions ``B(q)``, ``h(q, qd)`` and ``T(q, qd)`` of the exact model (with or
    without the axial shortening of the links, :func:`kinetic_energy`).

    ``B`` is the Hessian of the kinetic energy in the rates (exact: T is quadratic in them);
    ``h = (dB/dt) qd - dT/dq`` (the Christoffel form), so ``Bdot - 2 C`` is skew and energy is
    conserved without damping and torque.
    """
    import casadi as ca

    from flexcontrol.model.equations import CASADI

    nq = 2 + modes[0].n + modes[1].n
    q = ca.SX.sym("q", nq)
    qd = ca.SX.sym("qd", nq)
    T = kinetic_energy(parameters, modes, q, qd, CASADI, shortening=shortening)
    B = ca.hessian(T, qd)[0]
    h = ca.jtimes(B @ qd, q, qd) - ca.gradient(0.5 * ca.dot(qd, B @ qd), q)
    return {
        "B": ca.Function("B", [q], [B], ["q"], ["B"]),
        "h": ca.Function("h", [q, qd], [h], ["q", "qd"], ["h"]),
        "T": ca.Function("T", [q, qd], [T], ["q", "qd"], ["T"]),
    }
