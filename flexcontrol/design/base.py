"""Design objects and the helpers every linear design shares.

Every design linearises the arm about rest at a design configuration (by default the target)
and returns a frozen :class:`Design`: the controller in the simulator's calling convention
(``u = controller(t, y)``), its gains, the closed-loop linear model as a :class:`control.StateSpace`,
its poles, the poles of the loop sampled at the controller rate (zero-order hold) and the loop
broken at the plant input (for :func:`flexcontrol.design.margins.loop_margins`).

A :class:`Design` follows the sampled-controller protocol of :func:`flexcontrol.simulate`
(:class:`~flexcontrol.sim.protocols.SampledController`, with a feedforward): it has
``controller``, ``rate`` (Hz), ``sensor`` (or None for full state), ``arm`` (the design model),
``feedforward`` (or None) and ``torque_limit`` (or None), so ``simulate(plant, q0,
controller=design)`` runs it, on its design model or on another plant.

The closed-loop models take the joint set-point deviation (``theta1_ref, theta2_ref``, rad) as
input and give the outputs of :func:`flexcontrol.linear.system.linearize` plus the torques
(``u_tau1, u_tau2``, N m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flexcontrol.checks import positive as _positive
from flexcontrol.errors import InputError
from flexcontrol.linear.system import LinearModel, check_arm, check_configuration, linearize_matrices
from flexcontrol.model.arm import Arm
from flexcontrol.sim.feedback import LinearStateFeedback
from flexcontrol.sim.protocols import ControlLaw, Sensor, StatefulControlLaw

__all__ = ["Design", "ScheduledDesign", "LoopModel", "DEFAULT_RATE"]

#: Default controller rate of the linear designs, Hz.
DEFAULT_RATE = 1000.0


@dataclass(frozen=True, eq=False)
class LoopModel:
    """The sampled loop broken at the plant input: ``x+ = A x + B v``, ``w = C x``.

    ``v`` is the torque entering the plant (N m), ``w`` the torque the controller asks for in
    reply with the sign reversed (negative-feedback convention), so the nominal loop closes with
    ``v = -w`` and its loop transfer matrix is ``L(z) = C (zI - A)^-1 B`` (2 x 2).
    The states are the plant's (ZOH model at ``dt``) followed by the controller's.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: float

    def __post_init__(self):
        for name in ("A", "B", "C"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def closed(self, gains=(1.0, 1.0)) -> np.ndarray:
        """State matrix of the loop closed with the torque factors ``gains`` on each channel."""
        return self.A - self.B @ np.diag(np.asarray(gains, dtype=float)) @ self.C

@dataclass(frozen=True, eq=False)
class Design:
    """A linear controller design and its closed-loop linear model.

    Attributes
    ----------
    name : str
        Design family (``"pd"``, ``"place"``, ``"lqr"``, ``"dlqr"``, ``"lqg"``, ...).
    controller : callable
        ``u = controller(t, y)`` (N m), for :func:`flexcontrol.simulate`.
    gain : ndarray, shape (2, n)
        State feedback gain on ``x - x_ref`` (N m per rad, m, rad/s, m/s); with integral action
        the integrator gains follow as extra columns.
    closed_loop : control.StateSpace
        Closed-loop linear model (continuous, or discrete at ``1 / rate`` for discrete designs).
    poles : ndarray
        Poles of ``closed_loop`` (1/s, or dimensionless z for discrete models).
    sampled_poles : ndarray
        Closed-loop poles of the loop sampled at ``rate`` with a zero-order hold (z-plane).
    theta : ndarray, shape (2,)
        Design configuration, rad.
    x_ref : ndarray
        Reference state the controller drives to.
    rate : float
        Controller rate, Hz.
    lqr : tuple or None
        ``(K, S, E)`` as returned by :func:`control.lqr` / :func:`control.dlqr`.
    estimator : tuple or None
        ``(L, P, E)`` as returned by :func:`control.lqe` / :func:`control.dlqe`.
    sensor : callable or None
        The sensor model the controller expects (``y = sensor(t, x)``), or None for full state.
    info : dict
        Design options (weights, poles asked for, ...).
    arm : Arm or None
        The design model (the simulator maps another plant's state onto it).
    loop : LoopModel or None
        The sampled loop broken at the plant input (None when the design has no linear loop).
    feedforward : callable or None
        ``u_ff = feedforward(t)`` (N m) added to the feedback, or None.
    torque_limit : tuple of float or None
        Saturation ``(|u1|, |u2|)``, N m, or None.
    """

    name: str
    controller: ControlLaw
    gain: np.ndarray
    closed_loop: Any
    poles: np.ndarray
    sampled_poles: np.ndarray
    theta: np.ndarray
    x_ref: np.ndarray
    rate: float
    lqr: tuple | None = None
    estimator: tuple | None = None
    sensor: Sensor | None = None
    info: dict = field(default_factory=dict)
    arm: Arm | None = None
    loop: Any = None
    feedforward: Any = None
    torque_limit: tuple | None = None

    def __post_init__(self):
        for name in ("gain", "poles", "sampled_poles", "theta", "x_ref"):
            a = np.array(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def stable(self) -> bool:
        """True if the sampled closed loop is asymptotically stable (all |z| < 1)."""
        return bool(np.max(np.abs(self.sampled_poles)) < 1.0)

    @property
    def spectral_radius(self) -> float:
        """Largest |z| of the sampled closed loop."""
        return float(np.max(np.abs(self.sampled_poles)))


@dataclass(frozen=True, eq=False)
class ScheduledDesign:
    """LQR designs on a grid of elbow angles and the gain-scheduled controller built from them.

    Attributes
    ----------
    theta2_grid : ndarray, shape (n,)
        Elbow angles of the designs, rad.
    gains : ndarray, shape (n, 2, 2 nq)
        Gains at the grid points.
    designs : tuple of Design
        The local designs (closed-loop models and poles at each grid point).
    controller : ScheduledFeedback
        Controller interpolating the gains linearly in the measured elbow angle.
    x_ref : ndarray
        Reference state.
    rate : float
        Controller rate, Hz.
    """

    theta2_grid: np.ndarray
    gains: np.ndarray
    designs: tuple
    controller: ControlLaw
    x_ref: np.ndarray
    rate: float
    name: str = "scheduled"
    arm: Arm | None = None
    sensor: Sensor | None = None
    feedforward: Any = None
    torque_limit: tuple | None = None

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop poles at each grid point, shape (n, 2 nq)."""
        return np.array([d.poles for d in self.designs])

    @property
    def closed_loop(self) -> tuple:
        """Closed-loop linear models at the grid points."""
        return tuple(d.closed_loop for d in self.designs)

    @property
    def stable(self) -> bool:
        """True if every local sampled closed loop is stable."""
        return all(d.stable for d in self.designs)


# ---------------------------------------------------------------------- validation
def _gain_pair(name, v):
    try:
        a = np.broadcast_to(np.asarray(v, dtype=float), (2,)).copy()
    except (TypeError, ValueError):
        raise InputError(name, v, "must be one or two finite gains") from None
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise InputError(name, v, "must be finite gains >= 0")
    return a


def _weight(name, W, n, *, definite: bool):
    """A symmetric weight matrix from a matrix, a diagonal or per-group values."""
    try:
        M = np.asarray(W, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, W, f"must be a {n} x {n} matrix or {n} diagonal weights") from None
    if M.ndim == 1 and M.shape == (n,):
        M = np.diag(M)
    if M.shape != (n, n):
        raise InputError(name, M.shape, f"must be a {n} x {n} matrix or {n} diagonal weights")
    if not np.all(np.isfinite(M)):
        raise InputError(name, "non-finite", "must be finite")
    if not np.allclose(M, M.T, rtol=1e-10, atol=1e-12 * max(1.0, float(np.max(np.abs(M))))):
        raise InputError(name, f"max |{name} - {name}^T| = {np.max(np.abs(M - M.T)):.3g}", "must be symmetric")
    M = 0.5 * (M + M.T)
    ev = np.linalg.eigvalsh(M)
    tol = 1e-12 * max(1.0, float(np.max(np.abs(ev))))
    if definite and ev.min() <= tol:
        raise InputError(name, f"min eigenvalue {ev.min():.3g}", "must be positive definite")
    if not definite and ev.min() < -tol:
        raise InputError(name, f"min eigenvalue {ev.min():.3g}", "must be positive semidefinite")
    return M


def _rank_test(A, M, *, right: bool):
    """PBH test: smallest relative singular value of [A - l I, M] (or stacked) over eigenvalues."""
    n = A.shape[0]
    worst = math.inf
    scale = max(1.0, np.linalg.norm(A, 2))
    for lam in np.linalg.eigvals(A):
        P = np.hstack([A - lam * np.eye(n), M]) if right else np.vstack([A - lam * np.eye(n), M])
        s = np.linalg.svd(P, compute_uv=False)
        worst = min(worst, s[n - 1] / scale)
    return worst


_PBH_TOL = 1e-13


def _check_controllable(A, B, field_name, value):
    r = _rank_test(A, B, right=True)
    if r < _PBH_TOL:
        raise InputError(field_name, value, f"leaves a mode uncontrollable (PBH margin {r:.2g})")


def _check_observable(A, C, field_name, value):
    r = _rank_test(A, C, right=False)
    if r < _PBH_TOL:
        raise InputError(field_name, value, f"leaves a mode unobservable (PBH margin {r:.2g})")


def _setup(arm, theta, theta_ref, rate):
    check_arm(arm)
    th_ref = check_configuration(arm, theta_ref, field_name="theta_ref")
    th = th_ref if theta is None else check_configuration(arm, theta, field_name="theta")
    rate = _positive("rate", rate)
    return th, th_ref, rate


def _x_ref(arm, th_ref):
    """The state a design regulates to: at rest at ``th_ref``, deflected under gravity."""
    return arm.equilibrium(th_ref)[0]


def _u_ff(arm, th_ref):
    """Gravity compensation of a design about ``th_ref``: the torques that hold the arm there
    (N m), or None without gravity."""
    if arm.parameters.gravity == (0.0, 0.0):
        return None
    return arm.equilibrium(th_ref)[1]


def _closed_loop(lm: LinearModel, Acl, Kr, K, *, dt, extra_states=()):
    """Closed-loop StateSpace: input r (joint set-points), outputs y and u = -K xa + Kr_u r.

    ``Kr`` stacks the state input matrix (n rows) over the torque feedthrough (2 rows).
    """
    import control as ct

    n = Acl.shape[0]
    nx, ny = lm.A.shape[0], lm.C.shape[0]
    C = np.zeros((ny, n))
    C[:, :nx] = lm.C
    Cfull = np.vstack([C, -K])
    Dfull = np.vstack([np.zeros((ny, 2)), Kr[n:]])
    kw = {} if dt is None else {"dt": dt}
    return ct.ss(Acl, Kr[:n], Cfull, Dfull, states=list(lm.state_names) + list(extra_states),
                 inputs=["theta1_ref", "theta2_ref"], outputs=list(lm.output_names) + ["u_tau1", "u_tau2"], **kw)


def _static_design(name, arm, th, th_ref, rate, K, *, discrete, info, lqr=None, transition=None):
    """Package a static state feedback u = -K (x - x_ref), on a moving set-point with ``transition``."""
    lmc = linearize_matrices(arm, th)
    lmd = linearize_matrices(arm, th, dt=1.0 / rate)
    nx = lmc.A.shape[0]
    Nx = np.zeros((nx, 2))
    Nx[0, 0] = Nx[1, 1] = 1.0
    lm = lmd if discrete else lmc
    Acl = lm.A - lm.B @ K
    # reference input: u = -K x + K Nx r
    Kr = np.vstack([lm.B @ K @ Nx, K @ Nx])
    cl = _closed_loop(lm, Acl, Kr, K, dt=lm.dt)
    sampled = np.linalg.eigvals(lmd.A - lmd.B @ K)
    ctrl: StatefulControlLaw
    if transition is None:
        ctrl = LinearStateFeedback(K, x_ref=_x_ref(arm, th_ref), u_ff=_u_ff(arm, th_ref))
    else:
        from flexcontrol.design.setpoint import SetpointFeedback

        ctrl = SetpointFeedback(K, _x_ref(arm, th_ref), transition, u_ff=_u_ff(arm, th_ref))
    loop = LoopModel(A=lmd.A, B=lmd.B, C=K, dt=1.0 / rate)
    return Design(name=name, controller=ctrl, gain=K, closed_loop=cl, poles=np.linalg.eigvals(Acl),
                  sampled_poles=sampled, theta=th, x_ref=_x_ref(arm, th_ref), rate=rate, lqr=lqr, info=info,
                  arm=arm, loop=loop)


# ---------------------------------------------------------------------- truncation robustness
#: Largest spectral radius accepted on the model with one more mode per link: a growth rate of
#: 0.1 1/s at 1 kHz, which a structural damping ratio of 4e-4 covers at 40 Hz (the undamped
#: extra modes sit on the unit circle and any state feedback nudges them).
SPILLOVER_RADIUS = 1.0 + 1e-4


_REFINED: dict = {}
_FINE: dict = {}


def refined_model(arm, theta, rate):
    """``(A, B, index)`` of the sampled model with one more mode per link, and the positions of
    the design model's states in its state vector (the clamped-mass modes of a link are the
    same functions whatever their number, so the first ones are the design model's)."""
    import dataclasses

    from flexcontrol.model.arm import Arm

    key = (arm.parameters, arm.model, float(theta[0]), float(theta[1]), float(rate))
    if key in _REFINED:
        return _REFINED[key]
    p = arm.parameters
    fine = _FINE.get((p, arm.model))
    if fine is None:      # one refined arm per design arm: its symbolic model is derived once
        links = []
        for link in (p.link1, p.link2):
            damping = tuple(link.damping) + ((link.damping[-1],) if link.damping else ())
            links.append(dataclasses.replace(link, modes=link.modes + 1, damping=damping if link.damping else ()))
        fine = Arm(dataclasses.replace(p, link1=links[0], link2=links[1]), model=arm.model)
        if len(_FINE) > 8:
            _FINE.clear()
        _FINE[(p, arm.model)] = fine
    lm = linearize_matrices(fine, theta, dt=1.0 / rate)
    n1, n2 = arm.modes[0].n, arm.modes[1].n
    q = [0, 1] + [2 + j for j in range(n1)] + [3 + n1 + j for j in range(n2)]
    if len(_REFINED) > 32:
        _REFINED.clear()
    _REFINED[key] = (lm.A, lm.B, np.array(q + [fine.nq + i for i in q]))
    return _REFINED[key]


def spillover_radius(refined, K) -> float:
    """Spectral radius of the refined model closed by the design gain ``K`` (zero on the extra modes)."""
    A, B, index = refined
    Kf = np.zeros((K.shape[0], A.shape[0]))
    Kf[:, index] = K[:, :len(index)]
    return float(np.max(np.abs(np.linalg.eigvals(A - B @ Kf))))
