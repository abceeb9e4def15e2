"""The explicit model's equations, written once for numpy (batched) and CasADi (symbolic).

Every function takes a namespace ``ns`` (:data:`NUMPY` or :data:`CASADI`) providing ``sin``,
``cos``, ``sqrt``, ``exp``, ``tanh``; states are indexed along the *last* axis for numpy (``q[..., i]``) and as
column entries for CasADi. Coefficients come from :func:`flexcontrol.model.coefficients.model_coefficients`.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

__all__ = ["NUMPY", "CASADI", "inertia_entries", "bias_entries", "cholesky_solve"]

NUMPY = SimpleNamespace(name="numpy", sin=np.sin, cos=np.cos, sqrt=np.sqrt, exp=np.exp, tanh=np.tanh)


def _casadi_ns():
    import casadi as ca

    return SimpleNamespace(name="casadi", sin=ca.sin, cos=ca.cos, sqrt=ca.sqrt, exp=ca.exp, tanh=ca.tanh)


class _Lazy:
    def __getattr__(self, item):
        ns = _casadi_ns()
        return getattr(ns, item)


CASADI = _Lazy()


def _get(q, i):
    return q[..., i] if isinstance(q, np.ndarray) else q[i]


def inertia_entries(c: dict, q, ns) -> dict[tuple[int, int], object]:
    """Upper-triangular entries ``(i, j) -> B_ij`` (0-based) of the inertia matrix.

    Units: kg m^2 (joint-joint), kg m (joint-deflection), kg (deflection-deflection).
    """
    th2, d11, d12, d21, d22 = (_get(q, i) for i in range(1, 6))
    s2, c2 = ns.sin(th2), ns.cos(th2)
    t1 = c["t11"] * d11 + c["t12"] * d12
    t2 = c["t21"] * d21 + c["t22"] * d22
    t3 = c["t31"] * d11 + c["t32"] * d12
    one = 0.0 * th2 + 1.0
    B = {}
    B[0, 0] = c["b111"] + c["b112"] * c2 + (c["b113"] * t1 + c["b114"] * t2) * s2
    B[0, 1] = c["b121"] + c["b122"] * c2 + (c["b123"] * t1 + c["b124"] * t2) * s2
    B[0, 2] = c["b131"] + c["b132"] * c2 + (c["b133"] * t2 + c["b134"] * d12) * s2
    B[0, 3] = c["b141"] + c["b142"] * c2 + (c["b143"] * t2 + c["b144"] * d11) * s2
    B[0, 4] = c["b151"] + c["b152"] * c2 + c["b153"] * t1 * s2
    B[0, 5] = c["b161"] + c["b162"] * c2 + c["b163"] * t1 * s2
    B[1, 1] = c["b221"] * one
    B[1, 2] = c["b231"] + c["b232"] * c2 + (c["b233"] * t2 + c["b234"] * t3) * s2
    B[1, 3] = c["b241"] + c["b242"] * c2 + (c["b243"] * t2 + c["b244"] * t3) * s2
    B[1, 4] = c["b251"] * one
    B[1, 5] = c["b261"] * one
    B[2, 2] = c["b331"] + c["b332"] * c2 + c["b333"] * t2 * s2
    B[2, 3] = c["b341"] + c["b342"] * c2 + c["b343"] * t2 * s2
    B[2, 4] = c["b351"] + c["b352"] * c2 + c["b353"] * t3 * s2
    B[2, 5] = c["b361"] + c["b362"] * c2 + c["b363"] * t3 * s2
    B[3, 3] = c["b441"] + c["b442"] * c2 + c["b443"] * t2 * s2
    B[3, 4] = c["b451"] + c["b452"] * c2 + c["b453"] * t3 * s2
    B[3, 5] = c["b461"] + c["b462"] * c2 + c["b463"] * t3 * s2
    B[4, 4] = c["b551"] * one
    B[4, 5] = c["b561"] * one
    B[5, 5] = c["b661"] * one
    return B


def bias_entries(c: dict, q, qd, ns) -> list:
    """The six Coriolis/centrifugal components ``h_i`` (N m for joints, N for deflections)."""
    th2, d11, d12, d21, d22 = (_get(q, i) for i in range(1, 6))
    a1, a2, e11, e12, e21, e22 = (_get(qd, i) for i in range(6))
    s2, c2 = ns.sin(th2), ns.cos(th2)
    t1 = c["t11"] * d11 + c["t12"] * d12
    t2 = c["t21"] * d21 + c["t22"] * d22
    t3 = c["t31"] * d11 + c["t32"] * d12
    h = [None] * 6
    h[0] = ((c["h101"] * a2 + c["h102"] * e11 + c["h103"] * e12 + c["h104"] * e21 + c["h105"] * e22) * a1
            + (c["h106"] * a2 + c["h107"] * e11 + c["h108"] * e12 + c["h109"] * e21 + c["h110"] * e22) * a2
            + (c["h111"] * e21 + c["h112"] * e22) * e11 + (c["h113"] * e21 + c["h114"] * e22) * e12) * s2 \
        + ((c["h115"] * a1 + c["h116"] * a2 + c["h117"] * e21 + c["h118"] * e22) * t1
           + (c["h119"] * a1 + c["h120"] * a2 + c["h121"] * e11 + c["h122"] * e12) * t2
           + c["h123"] * d12 * e11 + c["h124"] * d11 * e12) * a2 * c2
    h[1] = (c["h201"] * a1 + c["h202"] * e11 + c["h203"] * e12) * a1 * s2 \
        + (((c["h204"] * a1 + c["h205"] * e21 + c["h206"] * e22) * t1
            + (c["h207"] * a1 + c["h208"] * e11 + c["h209"] * e12) * t2
            + c["h210"] * d12 * e11 + c["h211"] * d11 * e12) * a1
           + ((c["h212"] * e11 + c["h213"] * e12) * t2 + (c["h214"] * e21 + c["h215"] * e22) * t3) * e11
           + (c["h216"] * e12 * t2 + (c["h217"] * e21 + c["h218"] * e22) * t3) * e12) * c2
    for r, (k, dk) in ((2, ("3", d12)), (3, ("4", d11))):
        P = f"h{k}"
        h[r] = ((c[P + "01"] * a1 + c[P + "02"] * a2 + c[P + "03"] * (e12 if k == "3" else e11)
                 + c[P + "04"] * e21 + c[P + "05"] * e22) * a1
                + (c[P + "06"] * a2 + c[P + "07"] * e11 + c[P + "08"] * e12 + c[P + "09"] * e21 + c[P + "10"] * e22) * a2
                + (c[P + "11"] * e21 + c[P + "12"] * e22) * e11 + (c[P + "13"] * e21 + c[P + "14"] * e22) * e12) * s2 \
            + ((c[P + "15"] * a1 + c[P + "16"] * a2 + c[P + "17"] * e11 + c[P + "18"] * e12) * t2
               + (c[P + "19"] * a2 + c[P + "20"] * e21 + c[P + "21"] * e22) * t3
               + c[P + "22"] * dk * a1) * a2 * c2
    for r, k in ((4, "5"), (5, "6")):
        P = f"h{k}"
        h[r] = (c[P + "01"] * a1 + c[P + "02"] * e11 + c[P + "03"] * e12) * a1 * s2 \
            + (c[P + "04"] * t1 * a1 + (c[P + "05"] * e11 + c[P + "06"] * e12) * t3) * a2 * c2
    return h


def cholesky_solve(Bent: dict, rhs: list, n: int, ns) -> list:
    """Solve ``B x = rhs`` by an unrolled Cholesky factorisation (B symmetric positive definite).

    Works elementwise on numpy arrays (batched) and on CasADi expressions (generated code).
    """
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = Bent[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        L[j][j] = ns.sqrt(s)
        inv = 1.0 / L[j][j]
        for i in range(j + 1, n):
            s = Bent[j, i]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s * inv
    y = [None] * n
    for i in range(n):
        s = rhs[i]
        for k in range(i):
            s = s - L[i][k] * y[k]
        y[i] = s / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k][i] * x[k]
        x[i] = s / L[i][i]
    return x
