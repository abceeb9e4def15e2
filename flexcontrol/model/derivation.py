"""Independent Lagrangian derivation of the arm's dynamics, for any number of modes per link.

This module does not use the published coefficient list. It builds the kinetic energy of the
arm from its kinematics and differentiates it symbolically (CasADi):

* link 1 (frame turned by theta1): point ``p1(x) = R(theta1) [x, w1(x)]``,
  ``w1(x) = sum_j phi_1j(x) delta_1j``;
* joint 2 / hub 2 at ``p1(l1)``; link 2's frame is turned by ``theta1``, then by the tip slope of
  link 1 in Book's small-angle form ``E(alpha1) = [[1, -alpha1], [alpha1, 1]]``,
  ``alpha1 = sum_j phi_1j'(l1) delta_1j``, then by ``theta2``;
* link 2 point ``p2(x) = p1(l1) + R(theta1) E(alpha1) R(theta2) [x, w2(x)]``;
* payload at ``p2(l2)``, rotating at ``theta1' + alpha1' + theta2' + alpha2'``; hub 2 rotates with
  link 2's root (``theta1' + alpha1' + theta2'``), hub 1 with ``theta1'``.

The links' distributed kinetic energy is integrated by Gauss-Legendre quadrature of the
mode-shape values (exact to round-off for these smooth integrands). The inertia matrix is the
Hessian of the kinetic energy in the rates, truncated as in De Luca & Siciliano to first order
in the deflections::

    B_1(q) = B(theta, 0) + sum_k delta_k dB/d delta_k (theta, 0),

and ``h`` follows from the Christoffel symbols of ``B_1``:
``h = (dB_1/dt) qd - 1/2 d(qd^T B_1 qd)/dq``.

Examples
--------
>>> import numpy as np
>>> from flexcontrol.model.arm import Arm
>>> arm = Arm.from_preset()
>>> d = LagrangianModel(arm.parameters, arm.modes)
>>> B = d.mass_matrix(np.zeros(6))
>>> bool(np.allclose(B, B.T))
True
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from flexcontrol.model.modes import LinkModes
from flexcontrol.model.parameters import ArmParameters

__all__ = ["LagrangianModel"]

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(48)


class _Lazy(dict):
    """A dict whose missing entries are made by ``make(key)`` (a ``KeyError`` for unknown keys)."""

    def __init__(self, make):
        super().__init__()
        self._make = make

    def __missing__(self, key):
        self[key] = value = self._make(key)
        return value


def _rot(a):
    return ca.vertcat(ca.horzcat(ca.cos(a), -ca.sin(a)), ca.horzcat(ca.sin(a), ca.cos(a)))


class LagrangianModel:
    """Dynamics from the Lagrangian of the arm's kinematics (truncated as the paper does).

    Parameters
    ----------
    parameters : ArmParameters
        Physical parameters (SI).
    modes : tuple of LinkModes
        Modes of link 1 and link 2 (any number each).
    truncate : bool
        If True (default), B is truncated to first order in the deflections as in the
        explicit model; if False the full kinetic energy of the kinematic model is used.
    """

    def __init__(self, parameters: ArmParameters, modes: tuple[LinkModes, LinkModes], *, truncate: bool = True):
        self.parameters = parameters
        self.modes = modes
        self.truncate = truncate
        self.n1, self.n2 = modes[0].n, modes[1].n
        self.nq = 2 + self.n1 + self.n2

    # ------------------------------------------------------------------ symbolic core
    def _kinematics(self, q):
        p = self.parameters
        m1, m2 = self.modes
        n1 = self.n1
        th1, th2 = q[0], q[1]
        d1 = q[2:2 + n1]
        d2 = q[2 + n1:]
        l1, l2 = p.link1.length, p.link2.length
        R1 = _rot(th1)
        alpha1 = ca.dot(ca.DM(m1.dphi_e), d1)
        alpha2 = ca.dot(ca.DM(m2.dphi_e), d2)
        E1 = ca.vertcat(ca.horzcat(1, -alpha1), ca.horzcat(alpha1, 1))
        R12 = R1 @ E1 @ _rot(th2)
        x1 = 0.5 * l1 * (_NODES + 1)
        x2 = 0.5 * l2 * (_NODES + 1)
        phi1 = m1.shape(x1)  # (n1, N)
        phi2 = m2.shape(x2)
        pts1 = [R1 @ ca.vertcat(x1[k], ca.dot(ca.DM(phi1[:, k]), d1)) for k in range(len(x1))]
        joint2 = R1 @ ca.vertcat(l1, ca.dot(ca.DM(m1.phi_e), d1))
        pts2 = [joint2 + R12 @ ca.vertcat(x2[k], ca.dot(ca.DM(phi2[:, k]), d2)) for k in range(len(x2))]
        tip = joint2 + R12 @ ca.vertcat(l2, ca.dot(ca.DM(m2.phi_e), d2))
        return dict(pts1=pts1, pts2=pts2, joint2=joint2, tip=tip, w1=0.5 * l1 * _WEIGHTS,
                    w2=0.5 * l2 * _WEIGHTS, ang_h1=th1, ang_h2=th1 + alpha1 + th2,
                    ang_p=th1 + alpha1 + th2 + alpha2)

    @cached_property
    def _symbolic(self) -> dict:
        """The symbols ``q, qd``, the kinematics and the inertia matrix ``B(q)`` (truncated or not)."""
        p = self.parameters
        nq = self.nq
        q = ca.SX.sym("q", nq)
        qd = ca.SX.sym("qd", nq)
        k = self._kinematics(q)

        def vel(pos):
            return ca.jtimes(pos, q, qd)

        T = 0
        for pts, ws, rho in ((k["pts1"], k["w1"], p.link1.density), (k["pts2"], k["w2"], p.link2.density)):
            for pt, w in zip(pts, ws):
                v = vel(pt)
                T += 0.5 * rho * w * ca.dot(v, v)
        vj = vel(k["joint2"])
        T += 0.5 * p.hub2.mass * ca.dot(vj, vj)
        vt = vel(k["tip"])
        T += 0.5 * p.payload.mass * ca.dot(vt, vt)
        T += 0.5 * p.hub1.inertia * vel(k["ang_h1"]) ** 2
        T += 0.5 * p.hub2.inertia * vel(k["ang_h2"]) ** 2
        T += 0.5 * p.payload.inertia * vel(k["ang_p"]) ** 2
        B_full = ca.hessian(T, qd)[0]
        if self.truncate:
            delta = q[2:]
            B0 = ca.substitute(B_full, delta, ca.DM.zeros(nq - 2))
            B_lin = B0
            for i in range(nq - 2):
                dB = ca.substitute(ca.jacobian(ca.vec(B_full), delta[i]), delta, ca.DM.zeros(nq - 2))
                B_lin = B_lin + ca.reshape(dB, nq, nq) * delta[i]
            B = B_lin
        else:
            B = B_full
        return {"q": q, "qd": qd, "k": k, "B": B}

    def _make(self, name: str) -> ca.Function:
        s = self._symbolic
        q, qd, B = s["q"], s["qd"], s["B"]
        if name == "B":
            return ca.Function("B", [q], [B], ["q"], ["B"])
        if name == "h":   # Christoffel symbols of B
            h = ca.jtimes(B @ qd, q, qd) - 0.5 * ca.gradient(ca.dot(qd, B @ qd), q)
            return ca.Function("h", [q, qd], [h], ["q", "qd"], ["h"])
        if name == "T":
            return ca.Function("T", [q, qd], [0.5 * ca.dot(qd, B @ qd)], ["q", "qd"], ["T"])
        if name in ("tip", "joint2"):
            return ca.Function(name, [q], [s["k"][name]], ["q"], [name])
        raise KeyError(name)

    @cached_property
    def _functions(self) -> dict[str, ca.Function]:
        """The model's CasADi functions by name, each built at its first use (the inertia matrix's
        structure needs B alone; the bias forces' expression is the largest)."""
        return _Lazy(self._make)

    def function(self, name: str) -> ca.Function:
        """The CasADi function ``B(q)``, ``h(q, qd)``, ``T(q, qd)``, ``tip(q)`` or ``joint2(q)``."""
        return self._functions[name]

    # ------------------------------------------------------------------ compact form
    @cached_property
    def structure(self) -> dict:
        """Exact structure of the truncated inertia matrix, identified from the derivation.

        ``B(q) = sum_a sum_b g_a(theta2) d_b M[a, b]`` with ``g = (1, cos theta2, sin theta2)``
        and ``d = (1, delta_1, ..., delta_m)``: the truncated B is affine in the deflections
        and, by the planar kinematics, a first-degree trigonometric polynomial in theta2 (and
        independent of theta1). The matrices are read off the derivation at a few exact points
        and the form is verified at random states (relative 1e-11), so evaluating it gives the
        derivation's B with a small expression for any number of modes.

        Returns
        -------
        dict
            ``M`` of shape (3, 1 + m, nq, nq) and ``max_error`` of the verification.
        """
        nq = self.nq
        m = nq - 2
        Bf = self._functions["B"]

        def B(th2, d):
            return np.asarray(Bf(np.r_[0.3, th2, d]))

        z = np.zeros(m)
        M = np.zeros((3, 1 + m, nq, nq))
        for b in range(1 + m):
            d = z.copy()
            if b:
                d[b - 1] = 1.0
            b0, bpi, bh = B(0.0, d), B(np.pi, d), B(np.pi / 2, d)
            if b:
                b0, bpi, bh = b0 - B(0.0, z), bpi - B(np.pi, z), bh - B(np.pi / 2, z)
            M[0, b] = 0.5 * (b0 + bpi)
            M[1, b] = 0.5 * (b0 - bpi)
            M[2, b] = bh - M[0, b]
        rng = np.random.default_rng(12345)
        err = 0.0
        for _ in range(8):
            q = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-0.05, 0.05, m)]
            Bq = np.asarray(Bf(q))
            g = np.array([1.0, np.cos(q[1]), np.sin(q[1])])
            dd = np.r_[1.0, q[2:]]
            Bs = np.einsum("a,b,abij->ij", g, dd, M)
            err = max(err, float(np.max(np.abs(Bs - Bq)) / np.max(np.abs(Bq))))
        if err > 1e-11:
            raise RuntimeError(f"inertia matrix does not have the expected structure (error {err:.2e})")
        return {"M": M, "max_error": err}

    def compact_inertia(self, q):
        """B(q) as a compact CasADi expression of ``q`` (see :attr:`structure`)."""
        M = self.structure["M"]
        nq = self.nq
        g = [1.0, ca.cos(q[1]), ca.sin(q[1])]
        d = [1.0] + [q[2 + k] for k in range(nq - 2)]
        B = ca.SX.zeros(nq, nq) if isinstance(q, ca.SX) else ca.MX.zeros(nq, nq)
        for a in range(3):
            for b in range(nq - 1):
                Mab = M[a, b]
                if np.max(np.abs(Mab)) == 0.0:
                    continue
                B = B + (g[a] * d[b]) * ca.DM(Mab)
        return B

    def compact_bias(self, q, qd, B=None):
        """h(q, qd) from the Christoffel symbols of the compact B (CasADi expression)."""
        B = self.compact_inertia(q) if B is None else B
        return ca.jtimes(B @ qd, q, qd) - 0.5 * ca.gradient(ca.dot(qd, B @ qd), q)

    # ------------------------------------------------------------------ numeric, batched
    def _eval(self, name, *args):
        f = self._functions[name]
        arrs = [np.atleast_2d(np.asarray(a, dtype=float)) for a in args]
        return np.asarray(f.map(arrs[0].shape[0])(*[a.T for a in arrs]))

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Truncated inertia matrix B(q); q shape (nq,) or (N, nq); returns (nq, nq) or (N, nq, nq)."""
        q = np.asarray(q, dtype=float)
        out = self._eval("B", q)  # (nq, N*nq)
        nq = self.nq
        res = out.reshape(nq, -1, nq).transpose(1, 0, 2)
        return res[0] if q.ndim == 1 else res

    def bias_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis and centrifugal forces h(q, qd); shapes as q."""
        q = np.asarray(q, dtype=float)
        out = self._eval("h", q, qd).T
        return out[0] if q.ndim == 1 else out

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """Tip position (x, y), m, of the kinematic model."""
        q = np.asarray(q, dtype=float)
        out = self._eval("tip", q).T
        return out[0] if q.ndim == 1 else out
