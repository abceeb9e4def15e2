"""Coordinates of the finite-element arm: layout, cable interpolation, modal projection.

The arm of :mod:`flexcontrol.model.fem` is a list of Exudyn nodes in a fixed order; this module
knows that order (:class:`Layout`) and works on the nodal coordinates with numpy only (no
Exudyn), so that a state can be read, projected and set up without building the system.

* Nodes (ODE2 coordinates, displacements from the straight reference configuration along the
  x axis, SI units): hub 1 (rigid, x, y, angle), the N + 1 cable nodes of link 1 (x, y and the
  slope vector r' = dr/dx), hub 2 (rigid, pinned to link 1's tip, clamped to link 2's root),
  the N + 1 cable nodes of link 2, the payload (rigid, clamped to link 2's tip).
* Along an element of length h the centre line is the cubic Hermite interpolation of the node
  positions and slopes (the ANCF cable element's own shape functions).
* A link's deflection field ``w(x)`` is the transverse coordinate, in the link's root frame, of
  the material point at reference arc length ``x``; it is projected onto clamped-mass modes with
  the kinetic-energy inner product (the projection of :func:`flexcontrol.model.plant.state_map`).

Examples
--------
>>> import numpy as np
>>> lay = Layout(4, (0.5, 0.5))
>>> lay.size, lay.hub2
(49, 23)
>>> Hp, Hs = hermite(np.array([0.0, 0.125, 0.5]), 4, 0.5)
>>> Hp.shape, float(Hp[1] @ np.arange(5.0))
((3, 5), 1.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from flexcontrol.model.modes import quadrature

__all__ = ["Layout", "hermite", "Projector", "initial_coordinates", "strain_energy"]

_GL5 = np.polynomial.legendre.leggauss(5)
_GL3 = np.polynomial.legendre.leggauss(3)
_GL8 = np.polynomial.legendre.leggauss(8)


@dataclass(frozen=True)
class Layout:
    """Where each node's coordinates sit in the ODE2 vector of the finite-element arm.

    Parameters
    ----------
    elements : int
        Cable elements per link.
    lengths : (float, float)
        Link lengths, m.
    """

    elements: int
    lengths: tuple[float, float]

    @property
    def hub1(self) -> int:
        return 0

    def cable(self, link: int) -> int:
        """First coordinate of link ``link``'s root node (1 or 2); node j starts at ``+ 4 j``."""
        return 3 if link == 1 else self.hub2 + 3

    def tip(self, link: int) -> int:
        """First coordinate of link ``link``'s tip node."""
        return self.cable(link) + 4 * self.elements

    @property
    def hub2(self) -> int:
        return 3 + 4 * (self.elements + 1)

    @property
    def payload(self) -> int:
        return self.cable(2) + 4 * (self.elements + 1)

    @property
    def size(self) -> int:
        """Number of ODE2 coordinates."""
        return self.payload + 3

    def cable_slice(self, link: int) -> slice:
        return slice(self.cable(link), self.cable(link) + 4 * (self.elements + 1))

    @cached_property
    def reference(self) -> np.ndarray:
        """Reference coordinates (the straight arm along x): absolute = reference + ODE2."""
        l1, l2 = self.lengths
        ref = np.zeros(self.size)
        for link, x0, lk in ((1, 0.0, l1), (2, l1, l2)):
            nodes = ref[self.cable_slice(link)].reshape(-1, 4)
            nodes[:, 0] = x0 + np.linspace(0.0, lk, self.elements + 1)
            nodes[:, 2] = 1.0
            ref[self.cable_slice(link)] = nodes.ravel()
        ref[self.hub2] = l1
        ref[self.payload] = l1 + l2
        return ref

    def nodes(self, x: np.ndarray, link: int):
        """Absolute node positions and slopes of link ``link``, each (N + 1, 2), from the
        ODE2 coordinates ``x`` (add the reference for positions, not for rates)."""
        a = x[self.cable_slice(link)].reshape(-1, 4)
        return a[:, :2], a[:, 2:]


def hermite(xs: np.ndarray, elements: int, length: float, derivative: int = 0):
    """Cubic Hermite interpolation matrices of a link of ``elements`` equal cable elements.

    Parameters
    ----------
    xs : ndarray
        Reference arc lengths along the link, 0 <= x <= length, m.
    elements : int
        Number of elements.
    length : float
        Link length, m.
    derivative : int
        0, 1 or 2: the position, slope (d/dx) or second derivative.

    Returns
    -------
    Hp, Hs : ndarray, shape (len(xs), elements + 1)
        ``r^(k)(xs) = Hp @ node_positions + Hs @ node_slopes`` (each (N + 1, 2)).
    """
    h = length / elements
    xs = np.asarray(xs, dtype=float)
    e = np.minimum((xs / h).astype(int), elements - 1)
    s = xs / h - e
    if derivative == 0:
        n = (1 - 3 * s**2 + 2 * s**3, h * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, h * (-s**2 + s**3))
    elif derivative == 1:
        n = ((-6 * s + 6 * s**2) / h, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / h, -2 * s + 3 * s**2)
    else:
        n = ((-6 + 12 * s) / h**2, (-4 + 6 * s) / h, (6 - 12 * s) / h**2, (-2 + 6 * s) / h)
    Hp = np.zeros((len(xs), elements + 1))
    Hs = np.zeros((len(xs), elements + 1))
    rows = np.arange(len(xs))
    Hp[rows, e], Hs[rows, e], Hp[rows, e + 1], Hs[rows, e + 1] = n
    return Hp, Hs


def _to_root(vec: np.ndarray, c: float, s: float) -> tuple[float, float]:
    """Components in a frame turned by angle psi (c, s = cos, sin psi) of a base-frame vector."""
    x, y = float(vec[0]), float(vec[1])
    return (c * x + s * y, -s * x + c * y)


class Projector:
    """The state of the finite-element arm in the coordinates of an assumed-modes arm.

    Joint angles and rates come from the hubs (``theta1`` the angle of hub 1, ``theta2`` hub 2's
    angle minus that of link 1's tip tangent); each link's deflection field and its rate are projected
    onto ``modes`` (the arm's clamped-mass modes, its own tip loads) with the kinetic-energy
    inner product: ``delta = G^-1 (int rho phi w dx + M phi_e w(l) + J phi_e' w'(l))``.

    Parameters
    ----------
    layout : Layout
    modes : (LinkModes, LinkModes)
        The assumed modes to project onto (same lengths and densities as the FEM arm).
    """

    def __init__(self, layout: Layout, modes):
        self.layout = layout
        self.n = (modes[0].n, modes[1].n)
        self.nq = 2 + sum(self.n)
        self._links = []
        for md, lk in zip(modes, layout.lengths):
            xs, ws = quadrature(lk)
            Hp, Hs = hermite(xs, layout.elements, lk)
            Gi = np.linalg.inv(md.gram())
            A = Gi @ (md.density * md.shape(xs) * ws)
            self._links.append((Hp, Hs, A @ Hp, A @ Hs, Gi @ (md.tip_mass * md.phi_e),
                                Gi @ (md.tip_inertia * md.dphi_e)))

    def _link(self, link, pos, vel, psi, psid):
        lay = self.layout
        Hp, Hs, AHp, AHs, b, c = self._links[link - 1]
        R, S = lay.nodes(pos, link)
        V, Sd = lay.nodes(vel, link)
        o, od = R[0], V[0]
        cs, sn = math.cos(psi), math.sin(psi)
        # delta = A w(xs) + b w(l) + c w'(l): the transverse components in the root frame,
        # linear in the node data (the root-frame rotation applies after the interpolation)
        py = -sn * (AHp @ (R[:, 0] - o[0]) + AHs @ S[:, 0]) + cs * (AHp @ (R[:, 1] - o[1]) + AHs @ S[:, 1])
        px_int = cs * (AHp @ (R[:, 0] - o[0]) + AHs @ S[:, 0]) + sn * (AHp @ (R[:, 1] - o[1]) + AHs @ S[:, 1])
        vy = -sn * (AHp @ (V[:, 0] - od[0]) + AHs @ Sd[:, 0]) + cs * (AHp @ (V[:, 1] - od[1]) + AHs @ Sd[:, 1])
        tip, tip_s = _to_root(R[-1] - o, cs, sn), _to_root(S[-1], cs, sn)
        tipv, tipv_s = _to_root(V[-1] - od, cs, sn), _to_root(Sd[-1], cs, sn)
        delta = py + b * tip[1] + c * tip_s[1]
        # d/dt of the root-frame transverse coordinate: R(-psi) (v - v_o) minus psi' times the axial one
        rate = vy - psid * px_int + b * (tipv[1] - psid * tip[0]) + c * (tipv_s[1] - psid * tip_s[0])
        return delta, rate

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """The state ``(q, qd)`` of the assumed-modes arm, shape (2 nq,), from the FEM state
        ``(ODE2 coordinates, their rates)``, shape (2 layout.size,)."""
        lay = self.layout
        disp, vel = state[:lay.size], state[lay.size:]
        pos = disp + lay.reference
        th1, th1d = disp[lay.hub1 + 2], vel[lay.hub1 + 2]
        psi2, psi2d = disp[lay.hub2 + 2], vel[lay.hub2 + 2]
        d1, r1 = self._link(1, pos, vel, th1, th1d)
        d2, r2 = self._link(2, pos, vel, psi2, psi2d)
        s1, s1d = pos[lay.tip(1) + 2:lay.tip(1) + 4], vel[lay.tip(1) + 2:lay.tip(1) + 4]
        # link 1's tip tangent: its angle relative to hub 1 (small) added to theta1, so no wrap
        th2 = psi2 - (th1 + _angle_in(s1, th1))
        th2d = psi2d - _angle_rate(s1, s1d)
        q = np.concatenate([[th1, th2], d1, d2])
        qd = np.concatenate([[th1d, th2d], r1, r2])
        return np.concatenate([q, qd])

    def tip_deflections(self, state: np.ndarray) -> np.ndarray:
        """Transverse tip displacements ``w_i(l_i)`` of both links in their root frames, m."""
        lay = self.layout
        pos = state[:lay.size] + lay.reference
        out = []
        for link, psi in ((1, state[lay.hub1 + 2]), (2, state[lay.hub2 + 2])):
            R, _ = lay.nodes(pos, link)
            out.append(_to_root(R[-1] - R[0], math.cos(psi), math.sin(psi))[1])
        return np.array(out)


def _foreshortening(w1, w1d, xs: np.ndarray):
    """u(x) = -1/2 int_0^x w'^2 and its rate -int_0^x w' w'_t at the nodes ``xs``, by an
    8-point Gauss rule per interval (w1, w1d: callables giving w' and w'_t at points)."""
    g, gw = _GL8
    u, ud = [0.0], [0.0]
    for a, b in zip(xs[:-1], xs[1:]):
        pts = 0.5 * (b - a) * (g + 1) + a
        wts = 0.5 * (b - a) * gw
        wp, wpd = w1(pts), w1d(pts)
        u.append(u[-1] - 0.5 * wts @ (wp * wp))
        ud.append(ud[-1] - wts @ (wp * wpd))
    return np.array(u), np.array(ud)


def _link_nodes(md, delta, deltad, lk, elements, origin, vo, psi, psid):
    """Absolute node positions, slopes and their rates of one link deflected by ``w = phi delta``
    in a root frame at ``origin`` (velocity ``vo``) turned by ``psi`` (rate ``psid``); the axial
    coordinate is foreshortened by ``-1/2 int w'^2`` so that the centre line keeps its length to
    second order in the slope."""
    xs = np.linspace(0.0, lk, elements + 1)
    w, wp = delta @ md.shape(xs), delta @ md.shape(xs, 1)
    wd, wpd = deltad @ md.shape(xs), deltad @ md.shape(xs, 1)
    u, ud = _foreshortening(lambda x: delta @ md.shape(x, 1), lambda x: deltad @ md.shape(x, 1), xs)
    p_loc = np.stack([xs + u, w], axis=1)
    s_loc = np.stack([1.0 - 0.5 * wp**2, wp], axis=1)
    v_loc = np.stack([ud, wd], axis=1)
    sd_loc = np.stack([-wp * wpd, wpd], axis=1)
    cs, sn = math.cos(psi), math.sin(psi)
    rot = np.array([[cs, -sn], [sn, cs]])
    spin = psid * np.array([[-sn, -cs], [cs, -sn]])  # d/dt R(psi)
    pos = origin + p_loc @ rot.T
    slope = s_loc @ rot.T
    vel = vo + p_loc @ spin.T + v_loc @ rot.T
    slope_d = s_loc @ spin.T + sd_loc @ rot.T
    return pos, slope, vel, slope_d


def initial_coordinates(layout: Layout, modes, q: np.ndarray, qd: np.ndarray):
    """ODE2 coordinates and rates of the FEM arm in the configuration ``(q, qd)`` of an
    assumed-modes arm with ``modes`` (its joint angles, its deflections ``w_i = phi_i delta_i``).

    The cable nodes take the deflected shape at the nodes (positions and slopes; between nodes
    the cubic interpolation approximates it), the hubs and the payload the joint frames:
    hub 1 turns by theta1, hub 2 and link 2's root by theta2 more than link 1's tip tangent, the
    payload with link 2's tip tangent.

    Returns
    -------
    disp, vel : ndarray, shape (layout.size,)
    """
    lay = layout
    n1 = modes[0].n
    th1, th2, d1, d2 = q[0], q[1], q[2:2 + n1], q[2 + n1:]
    th1d, th2d, d1d, d2d = qd[0], qd[1], qd[2:2 + n1], qd[2 + n1:]
    pos, vel = np.zeros(lay.size), np.zeros(lay.size)
    p1, s1, v1, sd1 = _link_nodes(modes[0], d1, d1d, lay.lengths[0], lay.elements, np.zeros(2), np.zeros(2), th1, th1d)
    phi_tip1 = th1 + _angle_in(s1[-1], th1)
    phi_tip1d = _angle_rate(s1[-1], sd1[-1])
    psi2, psi2d = phi_tip1 + th2, phi_tip1d + th2d
    p2, s2, v2, sd2 = _link_nodes(modes[1], d2, d2d, lay.lengths[1], lay.elements, p1[-1], v1[-1], psi2, psi2d)
    phi_tip2, phi_tip2d = psi2 + _angle_in(s2[-1], psi2), _angle_rate(s2[-1], sd2[-1])
    for link, (p, s, v, sd) in ((1, (p1, s1, v1, sd1)), (2, (p2, s2, v2, sd2))):
        pos[lay.cable_slice(link)] = np.hstack([p, s]).ravel()
        vel[lay.cable_slice(link)] = np.hstack([v, sd]).ravel()
    for at, p, v, ang, angd in ((lay.hub1, np.zeros(2), np.zeros(2), th1, th1d),
                                (lay.hub2, p1[-1], v1[-1], psi2, psi2d),
                                (lay.payload, p2[-1], v2[-1], phi_tip2, phi_tip2d)):
        pos[at:at + 3] = (p[0], p[1], ang)
        vel[at:at + 3] = (v[0], v[1], angd)
    return pos - lay.reference, vel


def _angle_in(slope: np.ndarray, psi: float) -> float:
    """Angle of the vector ``slope`` relative to a frame turned by ``psi`` (in (-pi, pi])."""
    loc = _to_root(slope, math.cos(psi), math.sin(psi))
    return math.atan2(loc[1], loc[0])


def _angle_rate(slope: np.ndarray, slope_d: np.ndarray) -> float:
    """d/dt of the absolute angle of a vector: (r' x r'_t) / |r'|^2."""
    return float((slope[0] * slope_d[1] - slope[1] * slope_d[0]) / (slope @ slope))


@lru_cache(maxsize=64)
def _strain_rules(elements: int, length: float):
    """Interpolation matrices of r' (axial rule) and of r', r'' (bending rule) with weights."""
    h = length / elements
    out = []
    for g, gw in (_GL5, _GL3):
        xs = (np.arange(elements)[:, None] + 0.5 * (g[None, :] + 1)).ravel() * h
        out.append((hermite(xs, elements, length, 1), hermite(xs, elements, length, 2), np.tile(0.5 * h * gw, elements)))
    return out


def strain_energy(layout: Layout, disp: np.ndarray, stiffness) -> float:
    """Elastic energy of both cables, J: ``1/2 int (EA eps^2 + EI K^2) dx`` with the cable's own
    strain measures (``eps = |r'| - 1``, ``K = (r' x r'') / |r'|^2``) and its own quadrature
    (5 Gauss points per element for the axial, 3 for the bending term).

    ``stiffness``: ((EA1, EI1), (EA2, EI2)), N and N m^2.
    """
    pos = disp + layout.reference
    total = 0.0
    for link, (EA, EI) in zip((1, 2), stiffness):
        R, S = layout.nodes(pos, link)
        (ax1, _, wa), (b1, b2, wb) = _strain_rules(layout.elements, layout.lengths[link - 1])
        d1 = ax1[0] @ R + ax1[1] @ S
        total += 0.5 * EA * wa @ (np.sqrt(np.einsum("ij,ij->i", d1, d1)) - 1.0) ** 2
        d1, d2 = b1[0] @ R + b1[1] @ S, b2[0] @ R + b2[1] @ S
        K = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.einsum("ij,ij->i", d1, d1)
        total += 0.5 * EI * wb @ K**2
    return float(total)
