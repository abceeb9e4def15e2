"""Kinematics of the deformed arm, written once for numpy (batched) and CasADi.

Consistent with the model: link 1's frame is turned by ``theta1``; link 2's frame by ``theta1``,
then by link 1's tip slope ``alpha1 = w1'(l1)``, then by ``theta2``. The explicit model (Book's
formulation) turns by the small-angle matrix ``E(alpha1) = [[1, -alpha1], [alpha1, 1]]``, the
exact model (``exact=True``) by the rotation ``R(alpha1)``. With ``shortening=True`` (the exact
model's default) each link's points sit at ``x + u(x)`` along it, ``u(x) = -1/2 delta^T G(x) delta``
the axial shortening of the bent inextensible link
(:meth:`~flexcontrol.model.modes.LinkModes.shortening`). Positions are in metres in the base
frame.
"""

from __future__ import annotations

import numpy as np

__all__ = ["joint2_position", "tip_position", "link_points", "tip_deflections"]


def _split(q, n1, n2):
    if isinstance(q, np.ndarray):
        return q[..., 0], q[..., 1], [q[..., 2 + k] for k in range(n1)], [q[..., 2 + n1 + k] for k in range(n2)]
    return q[0], q[1], [q[2 + k] for k in range(n1)], [q[2 + n1 + k] for k in range(n2)]


def _dot(coefs, xs):
    out = 0.0
    for a, x in zip(coefs, xs):
        out = out + float(a) * x
    return out


def _shortening_at(G, d):
    """``-1/2 d^T G d`` for a constant matrix ``G`` (m)."""
    out = 0.0
    for i in range(len(d)):
        for j in range(len(d)):
            out = out - 0.5 * float(G[i, j]) * d[i] * d[j]
    return out


def joint2_position(modes, lengths, q, ns, *, shortening=False):
    """Position (x, y) of joint 2, m, as a pair of arrays/expressions."""
    th1, _, d1, _ = _split(q, modes[0].n, modes[1].n)
    w1e = _dot(modes[0].phi_e, d1)
    c1, s1 = ns.cos(th1), ns.sin(th1)
    l1 = lengths[0] + (_shortening_at(modes[0].shortening(lengths[0]), d1) if shortening else 0.0)
    return (c1 * l1 - s1 * w1e, s1 * l1 + c1 * w1e)


def tip_deflections(modes, q):
    """Tip deflections ``w_i(l_i) = phi_i,e . delta_i`` of both links, m (numpy, last axis)."""
    n1 = modes[0].n
    q = np.asarray(q, dtype=float)
    return np.stack([q[..., 2:2 + n1] @ modes[0].phi_e, q[..., 2 + n1:] @ modes[1].phi_e], axis=-1)


def _link2_point(modes, lengths, q, ns, x2, w2, exact=False, shortening=False):
    th1, th2, d1, _ = _split(q, modes[0].n, modes[1].n)
    a1 = _dot(modes[0].dphi_e, d1)
    jx, jy = joint2_position(modes, lengths, q, ns, shortening=shortening)
    if exact:  # R(alpha1 + theta2) [x2, w2]
        c2, s2 = ns.cos(th2 + a1), ns.sin(th2 + a1)
        u = c2 * x2 - s2 * w2
        v = s2 * x2 + c2 * w2
    else:  # E(alpha1) R(theta2) [x2, w2]
        c2, s2 = ns.cos(th2), ns.sin(th2)
        u = c2 * x2 - s2 * w2
        v = s2 * x2 + c2 * w2
        u, v = u - a1 * v, a1 * u + v
    c1, s1 = ns.cos(th1), ns.sin(th1)
    return (jx + c1 * u - s1 * v, jy + s1 * u + c1 * v)


def tip_position(modes, lengths, q, ns, *, exact=False, shortening=False):
    """Tip position (x, y), m, including both links' deflections (and shortening)."""
    _, _, _, d2 = _split(q, modes[0].n, modes[1].n)
    w2e = _dot(modes[1].phi_e, d2)
    x2 = lengths[1] + (_shortening_at(modes[1].shortening(lengths[1]), d2) if shortening else 0.0)
    return _link2_point(modes, lengths, q, ns, x2, w2e, exact, shortening)


def link_points(modes, lengths, q: np.ndarray, n_points: int = 41, *, exact: bool = False,
                shortening: bool = False):
    """Points along both deformed links for drawing.

    Parameters
    ----------
    q : ndarray, shape (nq,) or (N, nq)
    n_points : int
        Points per link.

    Returns
    -------
    ndarray, shape (2, n_points, 2) or (N, 2, n_points, 2)
        ``[..., link, point, (x, y)]`` in metres.
    """
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    qq = np.atleast_2d(q)
    n1 = modes[0].n
    x1 = np.linspace(0.0, lengths[0], n_points)
    x2 = np.linspace(0.0, lengths[1], n_points)
    w1 = qq[:, 2:2 + n1] @ modes[0].shape(x1)  # (N, P)
    w2 = qq[:, 2 + n1:] @ modes[1].shape(x2)
    th1 = qq[:, :1]
    c1, s1 = np.cos(th1), np.sin(th1)
    u1 = u2 = 0.0
    if shortening:  # (N, P): -1/2 delta^T G(x) delta at every point
        d1, d2 = qq[:, 2:2 + n1], qq[:, 2 + n1:]
        u1 = -0.5 * np.einsum("ni,pij,nj->np", d1, modes[0].shortening(x1), d1)
        u2 = -0.5 * np.einsum("ni,pij,nj->np", d2, modes[1].shortening(x2), d2)
    p1 = np.stack([c1 * (x1 + u1) - s1 * w1, s1 * (x1 + u1) + c1 * w1], axis=-1)
    qe = qq[:, None, :]
    p2x, p2y = _link2_point(modes, lengths, qe, np, x2[None, :] + u2, w2, exact, shortening)
    p2 = np.stack([p2x, p2y], axis=-1)
    out = np.stack([p1, p2], axis=1)
    return out[0] if single else out
