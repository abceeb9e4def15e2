"""Joint friction and gravity: the generalised forces beyond inertia, elasticity and the torques.

With them the equations of motion read

    B(q) q'' + h(q, q') + K q + D q' + g(q) + f(q') = Q u,

**Gravity** (``gravity``, a vector ``g`` in the base frame, m/s^2; ``[0, -9.81]`` for an arm moving
in a vertical plane with the base's y axis up, ``[0, 0]`` by default: the horizontal arm of the
benchmark). Its potential is ``U(q) = -g . c(q)`` with ``c(q)`` the first moment of mass of the
deformed arm, from the model's own kinematics (:mod:`flexcontrol.model.kinematics`): link 1,
``int rho1 p1(x) dx = R(theta1) [rho1 int (x + u1) dx, sum_j v1j delta1j]``; the hub at joint 2
and all of link 2 at the joint's position, link 2's distributed part turned like link 2's frame;
the payload at the tip. ``u_i`` is the axial shortening (in the ``exact`` model only), so
``int rho (x + u) dx = rho l^2 / 2 - 1/2 delta^T (rho int_0^l G(x) dx) delta``. The generalised
force is ``g(q) = dU/dq``, obtained by differentiating ``U`` symbolically (CasADi): the weight
couples the joints, bends the links (static deflection) and, through the shortening, softens or
stiffens them (the geometric effect of an axial load). The hub at joint 1 does not move.

**Joint friction** (``[joint1]``, ``[joint2]``), on the joint rates ``theta_i'`` (rad/s; joint 2's
is the relative rate, so its friction acts between link 1 and link 2):

    f_i(w) = b w + (F_c + (F_s - F_c) exp(-(w / w_s)^2)) tanh(w / w_e),

viscous ``b`` (N m s/rad), Coulomb ``F_c`` and stiction (breakaway) ``F_s >= F_c`` (N m), the
Stribeck velocity ``w_s`` (rad/s), and the smoothing velocity ``w_e`` (rad/s) of the sign
function: a smooth law, so that the integrators, the planner's Newton iterations and the MPC's
derivatives see a differentiable model. Below ``w_e`` the law is a steep viscous one (slope
``F_s / w_e``); its time constant ``J / (F_s / w_e)`` with the joint's inertia ``J`` must stay
above the integrator's step (the default ``w_e = 1e-3`` rad/s with ``F_s = 0.01`` N m on the
benchmark's 0.1 kg m^2 hub gives 10 ms). The default is frictionless joints.

Both terms are written once (:func:`potential`, :func:`friction_torque`) for numpy and CasADi.

Examples
--------
>>> import numpy as np
>>> from flexcontrol.model.equations import NUMPY
>>> f = JointFriction(viscous=0.01, coulomb=0.02)
>>> round(float(friction_torque(f, np.array(1.0), NUMPY)), 6)       # b w + F_c at 1 rad/s
0.03
>>> JointFriction(coulomb=0.02, stiction=0.01)
Traceback (most recent call last):
...
flexcontrol.errors.ParameterError: stiction must be >= coulomb (0.02 N m) (got 0.01)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from flexcontrol.errors import ParameterError

__all__ = ["JointFriction", "friction_torque", "mass_moment", "potential", "friction_from", "gravity_from",
           "MAX_GRAVITY"]

#: Largest magnitude of the gravity vector accepted, m/s^2 (ten times the Earth's; a typing error
#: beyond, and the static deflection would leave the model's small-deflection range).
MAX_GRAVITY = 100.0

_FRICTION_KEYS = {"viscous", "coulomb", "stiction", "stribeck_velocity", "smoothing_velocity"}


def _value(name: str, v: Any, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(name, v, "must be a finite number")
    if v < 0 or (positive and v == 0):
        raise ParameterError(name, v, "must be > 0" if positive else "must be >= 0")
    if v != 0 and not 1e-12 <= abs(v) <= 1e12:
        raise ParameterError(name, v, "must lie between 1e-12 and 1e+12 in SI units")
    return float(v)


@dataclass(frozen=True)
class JointFriction:
    """Friction of one joint (smooth viscous, Coulomb and Stribeck law; see the module).

    Parameters
    ----------
    viscous : float
        Viscous coefficient b, N m s/rad (>= 0).
    coulomb : float
        Coulomb (sliding) friction F_c, N m (>= 0).
    stiction : float or None
        Breakaway friction F_s >= F_c, N m; None: equal to ``coulomb`` (no Stribeck dip).
    stribeck_velocity : float
        Rate w_s at which friction falls from F_s to F_c, rad/s (> 0).
    smoothing_velocity : float
        Rate w_e of the smooth sign function, rad/s (> 0).
    """

    viscous: float = 0.0
    coulomb: float = 0.0
    stiction: float | None = None
    stribeck_velocity: float = 0.01
    smoothing_velocity: float = 1e-3

    def __post_init__(self) -> None:
        object.__setattr__(self, "viscous", _value("viscous", self.viscous))
        object.__setattr__(self, "coulomb", _value("coulomb", self.coulomb))
        s = self.coulomb if self.stiction is None else _value("stiction", self.stiction)
        if s < self.coulomb:
            raise ParameterError("stiction", self.stiction, f"must be >= coulomb ({self.coulomb:g} N m)")
        object.__setattr__(self, "stiction", s)
        object.__setattr__(self, "stribeck_velocity", _value("stribeck_velocity", self.stribeck_velocity,
                                                             positive=True))
        object.__setattr__(self, "smoothing_velocity", _value("smoothing_velocity", self.smoothing_velocity,
                                                              positive=True))

    @property
    def ideal(self) -> bool:
        """True for a frictionless joint."""
        return self.viscous == 0.0 and self.coulomb == 0.0 and self.stiction == 0.0

    def to_dict(self) -> dict[str, float]:
        """The ``[jointN]`` table of a parameter file."""
        return {"viscous": self.viscous, "coulomb": self.coulomb, "stiction": self.stiction,
                "stribeck_velocity": self.stribeck_velocity, "smoothing_velocity": self.smoothing_velocity}


def friction_from(data: Any, key: str) -> JointFriction:
    """The :class:`JointFriction` of table ``key`` of a parameter file (absent: frictionless)."""
    return table_from(data, key, JointFriction, _FRICTION_KEYS)


def table_from(data: Any, key: str, cls: type, keys: set[str]):
    """``cls(**data)`` from table ``key`` of a parameter file with the keys ``keys`` (absent:
    ``cls()``); an error names ``key.field``."""
    if data is None:
        return cls()
    if not isinstance(data, Mapping):
        raise ParameterError(key, data, "must be a table")
    unknown = sorted(set(data) - keys)
    if unknown:
        raise ParameterError(f"{key}.{unknown[0]}"[:80], "unknown key",
                             f"is not a parameter (known: {', '.join(sorted(keys))})")
    try:
        return cls(**dict(data))
    except ParameterError as err:
        raise ParameterError(f"{key}.{err.field}", err.value, err.reason) from None


def gravity_from(value: Any) -> tuple[float, float]:
    """The gravity vector of a parameter file (``gravity = [gx, gy]``, m/s^2; absent: none)."""
    if value is None:
        return (0.0, 0.0)
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ParameterError("gravity", value, "must be a vector [gx, gy] in m/s^2 (base frame)")
    g = tuple(_signed("gravity", v) for v in value)
    if math.hypot(*g) > MAX_GRAVITY:
        raise ParameterError("gravity", list(value), f"must have a magnitude of at most {MAX_GRAVITY:g} m/s^2")
    return (g[0], g[1])


def _signed(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(name, v, "must hold finite numbers in m/s^2")
    return float(v)


def friction_torque(f: JointFriction, w, ns):
    """Friction torque of joint law ``f`` at rate ``w`` (rad/s), N m (numpy or CasADi ``ns``)."""
    sliding = f.coulomb + (f.stiction - f.coulomb) * ns.exp(-(w / f.stribeck_velocity) ** 2)
    return f.viscous * w + sliding * ns.tanh(w / f.smoothing_velocity)


def _moment_integral(modes) -> np.ndarray:
    """``rho int_0^l G(x) dx`` (kg), the mass-weighted shortening matrix of one link."""
    nodes, weights = np.polynomial.legendre.leggauss(24)
    x = 0.5 * modes.length * (nodes + 1.0)
    G = modes.shortening(x)                                  # (k, n, n)
    return modes.density * 0.5 * modes.length * np.einsum("k,kij->ij", weights, G)


def mass_moment(parameters, modes, q, ns, *, exact: bool, shortening: bool):
    """First moment of mass ``c(q) = sum m p`` of the deformed arm (kg m, base frame), a pair.

    From the same kinematics as the model (:mod:`flexcontrol.model.kinematics`), so that the
    potential of gravity is consistent with the kinetic energy.
    """
    from flexcontrol.model.kinematics import _link2_point, _shortening_at, _split, joint2_position

    lengths = (parameters.link1.length, parameters.link2.length)
    th1, _, d1, d2 = _split(q, modes[0].n, modes[1].n)
    m1, m2 = parameters.link1.mass, parameters.link2.mass
    mh, mp = parameters.hub2.mass, parameters.payload.mass
    # link 1: R(theta1) [rho1 int (x + u1) dx, sum v1j d1j]
    ax1 = m1 * lengths[0] / 2 + (_shortening_at(_moment_integral(modes[0]), d1) if shortening else 0.0)
    tr1 = sum(float(v) * d for v, d in zip(modes[0].v, d1))
    c1, s1 = ns.cos(th1), ns.sin(th1)
    cx, cy = c1 * ax1 - s1 * tr1, s1 * ax1 + c1 * tr1
    # hub 2 and link 2: m2 p(X / m2, W / m2) = m2 j + Rot [X, W], p affine in (x2, w2)
    ax2 = m2 * lengths[1] / 2 + (_shortening_at(_moment_integral(modes[1]), d2) if shortening else 0.0)
    tr2 = sum(float(v) * d for v, d in zip(modes[1].v, d2))
    px, py = _link2_point(modes, lengths, q, ns, ax2 / m2, tr2 / m2, exact, shortening)
    jx, jy = joint2_position(modes, lengths, q, ns, shortening=shortening)
    cx, cy = cx + mh * jx + m2 * px, cy + mh * jy + m2 * py
    if mp:
        from flexcontrol.model.kinematics import tip_position

        tx, ty = tip_position(modes, lengths, q, ns, exact=exact, shortening=shortening)
        cx, cy = cx + mp * tx, cy + mp * ty
    return cx, cy


def potential(parameters, modes, q, ns, *, exact: bool, shortening: bool):
    """Potential of gravity ``U(q) = -g . c(q)``, J (0 without gravity)."""
    gx, gy = parameters.gravity
    if gx == 0.0 and gy == 0.0:
        return 0.0 * q[0] if not isinstance(q, np.ndarray) else np.zeros(q.shape[:-1])
    cx, cy = mass_moment(parameters, modes, q, ns, exact=exact, shortening=shortening)
    return -(gx * cx + gy * cy)


def static_equilibrium(arm, theta, *, max_iter: int = 50):
    """The state and joint torques of the arm held still at joint angles ``theta`` under gravity.

    Solves ``K_d delta + dU/d delta (theta, delta) = 0`` for the deflections by Newton's method
    on the exact derivatives (CasADi), to round-off (a step below 1e-14 m relative); the torques
    are then ``u = dU/d theta``, what the joints must apply to hold the arm (the gravity
    compensation of a design about ``theta``). Without gravity: undeformed links and no torque.

    Parameters
    ----------
    arm : Arm
        The arm (any model kind).
    theta : array_like, shape (2,)
        Joint angles, rad.
    max_iter : int
        Newton iterations allowed.

    Returns
    -------
    x : ndarray, shape (2 nq,)
        ``(q, 0)`` at the equilibrium (rad, m).
    u : ndarray, shape (2,)
        Holding torques, N m.

    Raises
    ------
    ModelValidityError
        When Newton's method does not converge (a load beyond the model's range) or the
        deflections leave the model's validity range.
    """
    import casadi as ca

    from flexcontrol.errors import ModelValidityError
    from flexcontrol.model.equations import CASADI

    x = arm.rest_state(theta)
    if arm.parameters.gravity == (0.0, 0.0):
        return x, np.zeros(2)
    nq = arm.nq
    q = ca.SX.sym("q", nq)
    dU = ca.gradient(potential(arm.parameters, arm.modes, q, CASADI, exact=arm.exact, shortening=arm.shortening), q)
    k = np.diag(arm.stiffness_matrix)[2:]
    r = k * q[2:] + dU[2:]
    fn = ca.Function("equilibrium", [q], [r, ca.jacobian(r, q[2:]), dU[:2]])
    qv = x[:nq].copy()
    for _ in range(max_iter):
        res, jac, _ = fn(qv)
        step = np.linalg.solve(np.asarray(jac), -np.asarray(res).ravel())
        qv[2:] += step
        if np.max(np.abs(step)) <= 1e-14 * max(1.0, np.max(np.abs(qv[2:]))):
            break
    else:
        raise ModelValidityError(f"no static equilibrium found under gravity {list(arm.parameters.gravity)} m/s^2 at "
                                 f"theta = {list(np.round(x[:2], 6))} rad (Newton's method did not converge)")
    arm.check_state(qv)
    x[:nq] = qv
    return x, np.asarray(fn(qv)[2]).ravel()
