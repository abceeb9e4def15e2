"""Linear controller designs for the flexible arm: PD, pole placement, LQR, LQE/LQG, scheduling.

Every design linearises the arm about rest at a design configuration (by default the target),
and returns a frozen :class:`Design` holding the controller in the simulator's calling
convention (``u = controller(t, y)``), its gains, the closed-loop linear model as a
:class:`control.StateSpace`, its poles, and the closed-loop poles of the sampled loop at the
controller rate (zero-order hold) -- the check that matters on this arm, whose joint-rate
loops see a very small effective inertia: large rate gains put a fast real pole beyond what a
1 kHz loop can follow.

Static state feedback is a :class:`~flexcontrol.sim.feedback.LinearStateFeedback`, so it runs in
compiled code. Controllers with memory (integral action, LQG) have ``reset()``.

The closed-loop models take the joint set-point deviation (``theta1_ref, theta2_ref``, rad)
as input and give the outputs of :func:`flexcontrol.linear.system.linearize` plus the torques
(``u_tau1, u_tau2``, N m).

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm
>>> from flexcontrol.design.laws import design_lqr
>>> d = design_lqr(Arm.from_preset(), theta_ref=(0.5, 0.5), discrete=True)
>>> d.gain.shape, d.stable
((2, 12), True)
>>> K, S, E = d.lqr
>>> bool(np.all(np.abs(E) < 1))
True
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from flexcontrol.sim.feedback import LinearStateFeedback
from flexcontrol.errors import InputError
from flexcontrol.linear.system import (
    OUTPUT_GROUPS,
    LinearModel,
    check_configuration,
    linearize_matrices,
    modal_analysis,
    root_curvature_matrix,
)
from flexcontrol.model.arm import Arm

__all__ = [
    "Design",
    "ScheduledDesign",
    "IntegralStateFeedback",
    "LQGController",
    "ScheduledFeedback",
    "DEFAULT_Q",
    "DEFAULT_R",
    "design_pd",
    "placement_poles",
    "design_place",
    "design_lqr",
    "design_lqe",
    "design_lqg",
    "design_scheduled",
    "measurement_model",
    "loop_margins",
    "DESIGNS",
]

#: Default LQR state weights per state group: joint angles (1/rad^2), deflections (1/m^2),
#: joint rates (s^2/rad^2), deflection rates (s^2/m^2). The rate weights are small so that the
#: joint-rate gains stay moderate and the 1 kHz sampled loop stays stable.
DEFAULT_Q = (1000.0, 1000.0, 0.1, 0.1)
#: Default LQR input weights (1/(N m)^2): joint 2 is weighted more (its loop is the fast one).
DEFAULT_R = (1.0, 10.0)

_RATE = 1000.0


# ---------------------------------------------------------------------- results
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
    """

    name: str
    controller: Any
    gain: np.ndarray
    closed_loop: Any
    poles: np.ndarray
    sampled_poles: np.ndarray
    theta: np.ndarray
    x_ref: np.ndarray
    rate: float
    lqr: tuple | None = None
    estimator: tuple | None = None
    sensor: Any = None
    info: dict = field(default_factory=dict)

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
    controller: Any
    x_ref: np.ndarray
    rate: float
    name: str = "scheduled"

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


# ---------------------------------------------------------------------- controllers with memory
class IntegralStateFeedback:
    """``u = -Kx (x - x_ref) - Ki z`` with ``z[k+1] = z[k] + T e[k]`` (integral action).

    ``e`` is the joint-angle error ``theta - theta_ref`` (rad) or the tip-position error
    ``tip(q) - tip_ref`` (m, exact kinematics). Call :meth:`reset` before a run (the simulator
    does).

    Parameters
    ----------
    gain_x : array_like, shape (2, nx)
    gain_i : array_like, shape (2, 2)
        Integrator gains, N m per (rad s) or per (m s).
    x_ref : array_like, shape (nx,)
    period : float
        Sample period T, s (the rate the controller is called at).
    error : callable
        ``e = error(x)``, shape (2,).
    """

    def __init__(self, gain_x, gain_i, x_ref, *, period: float, error):
        self.gain_x = np.array(gain_x, dtype=float)
        self.gain_i = np.array(gain_i, dtype=float)
        self.x_ref = np.array(x_ref, dtype=float)
        self.period = float(period)
        self._error = error
        self._z = np.zeros(self.gain_i.shape[1])

    def reset(self) -> None:
        """Clear the integrator."""
        self._z = np.zeros(self.gain_i.shape[1])

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        x = np.asarray(y, dtype=float)
        u = -self.gain_x @ (x - self.x_ref) - self.gain_i @ self._z
        self._z = self._z + self.period * self._error(x)
        return u


class LQGController:
    """Kalman filter (current-estimator form) plus state feedback on the estimate.

    At each sample: ``xhat = xpred + M (y - y_lin - C xpred)``, ``u = -K (xhat - dx_ref)``,
    ``xpred = Ad xhat + Bd u`` (deviations from the linearisation point). On the first call
    after :meth:`reset` the joint-angle estimates start from the encoder readings.
    """

    def __init__(self, *, K, M, Ad, Bd, C, x_lin, y_lin, x_ref, joint_rows=(0, 1)):
        self.K, self.M, self.Ad, self.Bd, self.C = (np.array(a, dtype=float) for a in (K, M, Ad, Bd, C))
        self.x_lin = np.array(x_lin, dtype=float)
        self.y_lin = np.array(y_lin, dtype=float)
        self.x_ref = np.array(x_ref, dtype=float)
        self._dref = self.x_ref - self.x_lin
        self._joint_rows = tuple(joint_rows)
        self._xpred = None

    def reset(self) -> None:
        """Forget the estimate."""
        self._xpred = None

    @property
    def estimate(self) -> np.ndarray | None:
        """The last predicted state (absolute, rad, m, rad/s, m/s), or None before the first call."""
        return None if self._xpred is None else self._xpred + self.x_lin

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        dy = np.asarray(y, dtype=float) - self.y_lin
        if self._xpred is None:
            self._xpred = np.zeros(len(self.x_lin))
            for i, r in enumerate(self._joint_rows):
                if r is not None:
                    self._xpred[i] = dy[r]
        xhat = self._xpred + self.M @ (dy - self.C @ self._xpred)
        u = -self.K @ (xhat - self._dref)
        self._xpred = self.Ad @ xhat + self.Bd @ u
        return u


class ScheduledFeedback:
    """``u = -K(theta2) (x - x_ref)`` with K interpolated linearly in the measured elbow angle.

    Outside the grid the end gains are used.
    """

    def __init__(self, theta2_grid, gains, x_ref):
        self.grid = np.array(theta2_grid, dtype=float)
        self.gains = np.array(gains, dtype=float)
        self.x_ref = np.array(x_ref, dtype=float)

    def gain_at(self, theta2: float) -> np.ndarray:
        """The interpolated gain at elbow angle ``theta2`` (rad)."""
        g = self.grid
        if len(g) == 1 or theta2 <= g[0]:
            return self.gains[0]
        if theta2 >= g[-1]:
            return self.gains[-1]
        k = int(np.searchsorted(g, theta2) - 1)
        s = (theta2 - g[k]) / (g[k + 1] - g[k])
        return (1.0 - s) * self.gains[k] + s * self.gains[k + 1]

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        x = np.asarray(y, dtype=float)
        return -self.gain_at(float(x[1])) @ (x - self.x_ref)


# ---------------------------------------------------------------------- validation
def _check_arm(arm):
    if not isinstance(arm, Arm):
        raise InputError("arm", type(arm).__name__, "must be an Arm")


def _positive(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise InputError(name, v, "must be a finite number > 0")
    return float(v)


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


def _state_weights(arm, Q):
    nq = arm.nq
    if Q is None:
        Q = DEFAULT_Q
    a = np.asarray(Q, dtype=float) if not isinstance(Q, str) else None
    if a is not None and a.shape == (4,):
        qt, qd, qv, qw = a
        return _weight("Q", np.diag([qt, qt] + [qd] * (nq - 2) + [qv, qv] + [qw] * (nq - 2)), 2 * nq,
                       definite=False)
    return _weight("Q", Q, 2 * nq, definite=False)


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


_PBH_TOL = 1e-10


def _check_controllable(A, B, field_name, value):
    r = _rank_test(A, B, right=True)
    if r < _PBH_TOL:
        raise InputError(field_name, value, f"leaves a mode uncontrollable (PBH margin {r:.2g})")


def _check_observable(A, C, field_name, value):
    r = _rank_test(A, C, right=False)
    if r < _PBH_TOL:
        raise InputError(field_name, value, f"leaves a mode unobservable (PBH margin {r:.2g})")


def _setup(arm, theta, theta_ref, rate):
    _check_arm(arm)
    th_ref = check_configuration(arm, theta_ref, field_name="theta_ref")
    th = th_ref if theta is None else check_configuration(arm, theta, field_name="theta")
    rate = _positive("rate", rate)
    return th, th_ref, rate


def _x_ref(arm, th_ref):
    x = np.zeros(2 * arm.nq)
    x[:2] = th_ref
    return x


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


def _static_design(name, arm, th, th_ref, rate, K, *, discrete, info, lqr=None):
    """Package a static state feedback u = -K (x - x_ref)."""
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
    ctrl = LinearStateFeedback(K, x_ref=_x_ref(arm, th_ref))
    return Design(name=name, controller=ctrl, gain=K, closed_loop=cl, poles=np.linalg.eigvals(Acl),
                  sampled_poles=sampled, theta=th, x_ref=_x_ref(arm, th_ref), rate=rate, lqr=lqr, info=info)


# ---------------------------------------------------------------------- PD
def design_pd(arm: Arm, *, kp=(2.0, 1.0), kd=(0.3, 0.05), theta_ref=(0.0, 0.0), theta=None,
              rate: float = _RATE) -> Design:
    """Collocated joint PD: ``tau_i = kp_i (theta_ref_i - theta_i) - kd_i theta_i_dot``.

    Parameters
    ----------
    arm : Arm
        The arm.
    kp : float or (float, float)
        Proportional gains, N m/rad.
    kd : float or (float, float)
        Rate gains, N m s/rad. Keep them moderate: the elbow loop sees a very small effective
        inertia, and a large ``kd[1]`` makes the 1 kHz sampled loop unstable
        (check :attr:`Design.stable`).
    theta_ref : (float, float)
        Joint set-point, rad.
    theta : (float, float), optional
        Configuration of the closed-loop linear model, rad (default ``theta_ref``).
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> d = design_pd(Arm.from_preset(), theta_ref=(0.2, 0.0))
    >>> float(d.gain[0, 0]), float(d.gain[0, 6]), d.stable
    (2.0, 0.3, True)
    """
    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    kp = _gain_pair("kp", kp)
    kd = _gain_pair("kd", kd)
    if np.any(kp <= 0):
        raise InputError("kp", kp.tolist(), "must be > 0 N m/rad (a rigid mode stays unstable otherwise)")
    nq = arm.nq
    K = np.zeros((2, 2 * nq))
    K[0, 0], K[1, 1] = kp
    K[0, nq], K[1, nq + 1] = kd
    return _static_design("pd", arm, th, th_ref, rate, K, discrete=False,
                          info={"kp": kp.tolist(), "kd": kd.tolist()})


# ---------------------------------------------------------------------- pole placement
def placement_poles(arm: Arm, theta=(0.0, 0.0), *, rigid=((2.0, 0.7), (3.0, 0.7)), flexible=(0.2, 0.1, 0.02, 0.02)):
    """Desired closed-loop poles from natural frequencies and damping ratios per mode.

    Parameters
    ----------
    arm : Arm
        The arm.
    theta : (float, float)
        Configuration, rad (the open-loop flexible frequencies are taken there).
    rigid : sequence of (wn, zeta)
        One (natural frequency rad/s, damping ratio) per rigid (joint) mode.
    flexible : float, sequence of float or sequence of (wn, zeta)
        One damping ratio for every flexible mode, or one per mode, applied at the open-loop
        (pinned) frequencies; or one (wn rad/s, zeta) per flexible mode.

    Returns
    -------
    ndarray, shape (2 nq,)
        Poles, 1/s, in conjugate pairs.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> p = placement_poles(Arm.from_preset(), (0.0, 0.5))
    >>> p.shape, bool(p.real.max() < 0)
    ((12,), True)
    """
    _check_arm(arm)
    th = check_configuration(arm, theta)
    nf = arm.nq - 2

    def pair(name, wz):
        try:
            wn, z = (float(v) for v in wz)
        except (TypeError, ValueError):
            raise InputError(name, wz, "must be a pair (wn rad/s, zeta)") from None
        if not (math.isfinite(wn) and wn > 0) or not (math.isfinite(z) and z > 0):
            raise InputError(name, wz, "must have wn > 0 rad/s and zeta > 0 (stable poles)")
        if z < 1:
            s = complex(-z * wn, wn * math.sqrt(1 - z * z))
            return [s, s.conjugate()]
        r = wn * math.sqrt(z * z - 1)
        return [complex(-z * wn + r), complex(-z * wn - r)]

    rigid = list(rigid)
    if len(rigid) != 2:
        raise InputError("rigid", rigid, "must give (wn, zeta) for each of the 2 rigid modes")
    poles = []
    for i, wz in enumerate(rigid):
        poles += pair(f"rigid[{i}]", wz)
    if isinstance(flexible, (int, float)) and not isinstance(flexible, bool):
        flexible = [flexible] * nf
    flexible = list(flexible)
    if flexible and all(isinstance(z, (int, float)) and not isinstance(z, bool) for z in flexible):
        wn = 2 * math.pi * modal_analysis(arm, [th[1]], joints="pinned", theta1=th[0]).frequencies_hz[0]
        if len(flexible) == nf:
            flexible = [(w, z) for w, z in zip(wn, flexible)]
    if len(flexible) != nf:
        raise InputError("flexible", flexible, f"must give (wn, zeta) for each of the {nf} flexible modes")
    for i, wz in enumerate(flexible):
        poles += pair(f"flexible[{i}]", wz)
    return np.array(poles)


def design_place(arm: Arm, *, theta_ref=(0.0, 0.0), theta=None, poles=None,
                 rigid=((2.0, 0.7), (3.0, 0.7)), flexible=(0.2, 0.1, 0.02, 0.02), discrete: bool = True,
                 rate: float = _RATE) -> Design:
    """State feedback placing the closed-loop poles (:func:`control.place`).

    With ``discrete=True`` (default) the poles ``p`` (given in the s-plane) are placed at
    ``z = exp(p / rate)`` on the ZOH model, so the sampled loop has exactly the poles asked for;
    a continuous placement of the lightly damped high modes needs rate gains that a 1 kHz loop
    cannot realise.

    Parameters
    ----------
    arm : Arm
        The arm.
    theta_ref : (float, float)
        Joint set-point, rad.
    theta : (float, float), optional
        Design configuration, rad (default ``theta_ref``).
    poles : array_like, optional
        The 2 nq desired poles, 1/s (conjugate pairs; each pole at most twice, the number of
        inputs). Default: :func:`placement_poles` from ``rigid`` and ``flexible``.
    rigid, flexible
        See :func:`placement_poles`.
    discrete : bool
        Place on the ZOH model at ``rate`` (default) or on the continuous model.
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design

    Raises
    ------
    InputError
        If the pole set cannot be placed (wrong count, unpaired complex poles, multiplicity
        above 2, or unstable poles).

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> d = design_place(Arm.from_preset(), theta_ref=(0.0, 0.5))
    >>> z = np.exp(np.array(d.info["poles"]) / d.rate)
    >>> bool(np.allclose(np.sort_complex(d.poles), np.sort_complex(z), rtol=1e-6)), d.stable
    (True, True)
    """
    import control as ct

    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    nx = 2 * arm.nq
    if poles is None:
        p = placement_poles(arm, th, rigid=rigid, flexible=flexible)
    else:
        try:
            p = np.asarray(poles, dtype=complex).ravel()
        except (TypeError, ValueError):
            raise InputError("poles", poles, f"must be {nx} numbers (1/s)") from None
        if p.shape != (nx,) or not np.all(np.isfinite(p)):
            raise InputError("poles", poles, f"must be {nx} finite poles (1/s)")
        if np.any(p.real >= 0):
            raise InputError("poles", p.tolist(), "must all have negative real part")
        cp = np.sort_complex(p[np.abs(p.imag) > 0])
        if not np.allclose(np.sort_complex(cp.conj()), cp):
            raise InputError("poles", p.tolist(), "must come in complex-conjugate pairs")
        for v in p:
            if np.sum(np.isclose(p, v, rtol=1e-9, atol=1e-12)) > 2:
                raise InputError("poles", complex(v), "is repeated more than twice (2 inputs)")
    lm = linearize_matrices(arm, th, dt=1.0 / rate if discrete else None)
    target = np.exp(p / rate) if discrete else p
    try:
        with warnings.catch_warnings():
            # place_poles' robustness iteration may stop early; accuracy is checked below
            warnings.filterwarnings("ignore", message="Convergence was not reached")
            K = np.asarray(ct.place(lm.A, lm.B, target))
    except (ValueError, np.linalg.LinAlgError) as err:
        raise InputError("poles", np.round(p, 4).tolist(), f"cannot be placed ({str(err).splitlines()[0]})") from None
    got = np.sort_complex(np.linalg.eigvals(lm.A - lm.B @ K))
    if not np.allclose(got, np.sort_complex(target), rtol=1e-4, atol=1e-6):
        raise InputError("poles", np.round(p, 4).tolist(), "could not be placed accurately (ill-conditioned)")
    return _static_design("place", arm, th, th_ref, rate, K, discrete=discrete,
                          info={"poles": p.tolist(), "discrete": discrete})


# ---------------------------------------------------------------------- LQR
_ACTUATORS = ("tau1", "tau2")


def _tip_target_to_theta(arm, tip_ref, elbow_hint):
    """Rigid (undeflected) inverse kinematics: joint angles putting the tip at tip_ref (m)."""
    try:
        p = np.asarray(tip_ref, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError("tip_ref", tip_ref, "must be a tip position (x, y) in m") from None
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise InputError("tip_ref", tip_ref, "must be a finite tip position (x, y) in m")
    l1, l2 = arm.lengths
    c2 = (p @ p - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        raise InputError("tip_ref", p.tolist(), f"is out of reach (|p| must lie in [{abs(l1 - l2):g}, {l1 + l2:g}] m)")
    th2 = math.acos(c2) * (1.0 if elbow_hint >= 0 else -1.0)
    th1 = math.atan2(p[1], p[0]) - math.atan2(l2 * math.sin(th2), l1 + l2 * math.cos(th2))
    return check_configuration(arm, (th1, th2), field_name="tip_ref (joint solution)")


def design_lqr(arm: Arm, *, theta_ref=(0.0, 0.0), tip_ref=None, theta=None, Q=None, R=None,
               discrete: bool = False, integral: str | None = None, Qi=(100.0, 100.0),
               actuators: Sequence[str] = _ACTUATORS, rate: float = _RATE) -> Design:
    """Linear-quadratic regulator, continuous or discrete at the controller rate.

    Minimises ``int (dx^T Q dx + du^T R du) dt`` (or the sum over samples for
    ``discrete=True``, with the ZOH-sampled model and weights scaled by the period).

    Parameters
    ----------
    arm : Arm
        The arm.
    theta_ref : (float, float)
        Joint set-point, rad.
    tip_ref : (float, float), optional
        Tip set-point (x, y), m, instead of ``theta_ref`` (the undeflected joint solution on the
        elbow side of ``theta_ref[1]`` is used).
    theta : (float, float), optional
        Design configuration, rad (default: the set-point).
    Q : array_like, optional
        State weights: a (2 nq, 2 nq) matrix, 2 nq diagonal entries, or 4 group values
        (angles 1/rad^2, deflections 1/m^2, joint rates, deflection rates); default
        :data:`DEFAULT_Q`. Symmetric positive semidefinite.
    R : array_like, optional
        Input weights (1/(N m)^2), symmetric positive definite; default :data:`DEFAULT_R`.
    discrete : bool
        Design on the ZOH model at ``rate`` with :func:`control.dlqr`.
    integral : {None, "joints", "tip"}
        Integral action on the joint-angle or tip-position error (a controller with memory).
    Qi : array_like
        Weights of the integrated errors (1/(rad^2 s^2) or 1/(m^2 s^2)).
    actuators : sequence of str
        Torques the regulator may use (``"tau1"``, ``"tau2"``); an unused torque is held at 0.
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design
        ``lqr`` holds ``(K, S, E)`` as returned by python-control (for the augmented system
        with integral action).

    Raises
    ------
    InputError
        For non-symmetric or indefinite weights, an uncontrollable request (e.g. one actuator
        only) or a set-point outside the joint ranges.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> d = design_lqr(Arm.from_preset(), theta_ref=(0.5, 0.5))
    >>> d.name, d.stable, d.closed_loop.isctime()
    ('lqr', True, True)
    """
    import control as ct

    _check_arm(arm)
    if tip_ref is not None:
        hint = check_configuration(arm, theta_ref, field_name="theta_ref")[1]
        theta_ref = _tip_target_to_theta(arm, tip_ref, hint if hint != 0 else 1.0)
    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    nq, nx = arm.nq, 2 * arm.nq
    dt = 1.0 / rate
    acts = tuple(actuators) if not isinstance(actuators, str) else (actuators,)
    if not acts or any(a not in _ACTUATORS for a in acts) or len(set(acts)) != len(acts):
        raise InputError("actuators", actuators, "must be a non-empty subset of ('tau1', 'tau2')")
    cols = [_ACTUATORS.index(a) for a in acts]
    Qm = _state_weights(arm, Q)
    Rm = _weight("R", DEFAULT_R if R is None else R, 2, definite=True)[np.ix_(cols, cols)]
    if integral not in (None, "joints", "tip"):
        raise InputError("integral", integral, "must be None, 'joints' or 'tip'")
    lm = linearize_matrices(arm, th, dt=dt if discrete else None, outputs=("joints", "tip"))
    A, B = lm.A, lm.B[:, cols]
    Ac = linearize_matrices(arm, th).A
    _check_controllable(Ac, linearize_matrices(arm, th).B[:, cols], "actuators", list(acts))
    x_ref = _x_ref(arm, th_ref)
    ni = 0
    if integral is not None:
        ni = 2
        Ci = lm.C[:2] if integral == "joints" else lm.C[2:4]
        Qim = _weight("Qi", Qi, 2, definite=False)
        if discrete:
            Aa = np.block([[A, np.zeros((nx, 2))], [dt * Ci, np.eye(2)]])
        else:
            Aa = np.block([[A, np.zeros((nx, 2))], [Ci, np.zeros((2, 2))]])
        Ba = np.vstack([B, np.zeros((2, B.shape[1]))])
        Qa = np.block([[Qm, np.zeros((nx, 2))], [np.zeros((2, nx)), Qim]])
    else:
        Aa, Ba, Qa = A, B, Qm
    try:
        if discrete:
            Kc, S, E = ct.dlqr(Aa, Ba, Qa * dt, Rm * dt)
        else:
            Kc, S, E = ct.lqr(Aa, Ba, Qa, Rm)
    except (ValueError, np.linalg.LinAlgError, ct.ControlArgument) as err:
        raise InputError("Q", "weights", f"give no stabilising Riccati solution ({str(err).splitlines()[0]})") from None
    Kc = np.asarray(Kc)
    Kfull = np.zeros((2, nx + ni))
    Kfull[cols] = Kc
    lmd = linearize_matrices(arm, th, dt=dt, outputs=("joints", "tip"))
    lmall = linearize_matrices(arm, th, dt=dt if discrete else None)
    name = "dlqr" if discrete else "lqr"
    info = {"Q": np.diag(Qm).tolist(), "R": np.diag(Rm).tolist(), "discrete": discrete,
            "integral": integral, "actuators": list(acts)}
    if tip_ref is not None:
        info["tip_ref"] = [float(v) for v in np.ravel(tip_ref)]
    if integral is None:
        d = _static_design(name, arm, th, th_ref, rate, Kfull, discrete=discrete, info=info, lqr=(Kc, S, E))
        return d
    Kx, Ki = Kfull[:, :nx], Kfull[:, nx:]
    # closed loop with integrator states z: dz = Ci (x - Nx r)
    Nx = np.zeros((nx, 2))
    Nx[0, 0] = Nx[1, 1] = 1.0
    Ba_full = np.vstack([lmall.B, np.zeros((2, 2))])
    Ci_full = Ci
    if discrete:
        Aa_full = np.block([[lmall.A, np.zeros((nx, 2))], [dt * Ci_full, np.eye(2)]])
        Er = np.vstack([np.zeros((nx, 2)), -dt * Ci_full @ Nx])
    else:
        Aa_full = np.block([[lmall.A, np.zeros((nx, 2))], [Ci_full, np.zeros((2, 2))]])
        Er = np.vstack([np.zeros((nx, 2)), -Ci_full @ Nx])
    Acl = Aa_full - Ba_full @ Kfull
    Kr = np.vstack([Ba_full @ Kx @ Nx + Er, Kx @ Nx])
    cl = _closed_loop(lmall, Acl, Kr, Kfull, dt=lmall.dt, extra_states=("z1", "z2"))
    Cid = lmd.C[:2] if integral == "joints" else lmd.C[2:4]
    Aad = np.block([[lmd.A, np.zeros((nx, 2))], [dt * Cid, np.eye(2)]])
    Bad = np.vstack([lmd.B, np.zeros((2, 2))])
    sampled = np.linalg.eigvals(Aad - Bad @ Kfull)
    if integral == "joints":
        def err(x, _r=th_ref):
            return x[:2] - _r
    else:
        tip_target = arm.tip_position(x_ref[:nq])

        def err(x, _arm=arm, _p=tip_target, _nq=nq):
            return _arm.tip_position(x[:_nq]) - _p
    ctrl = IntegralStateFeedback(Kx, Ki, x_ref, period=dt, error=err)
    return Design(name=f"{name}+int-{integral}", controller=ctrl, gain=Kfull, closed_loop=cl, poles=np.linalg.eigvals(Acl),
                  sampled_poles=sampled, theta=th, x_ref=x_ref, rate=rate, lqr=(Kc, S, E), info=info)


# ---------------------------------------------------------------------- estimation
_SENSOR_GROUPS = ("joints", "curvature")


def _noise_vector(noise_std, n, field_name="noise_std"):
    try:
        s = np.broadcast_to(np.asarray(noise_std, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise InputError(field_name, noise_std, f"must be one or {n} standard deviations") from None
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise InputError(field_name, noise_std, "must be finite standard deviations >= 0")
    return s


#: Default sensor noise (standard deviations): encoders 1e-4 rad, root curvature 1e-3 1/m.
DEFAULT_NOISE = (1e-4, 1e-4, 1e-3, 1e-3)


def measurement_model(arm: Arm, *, noise_std=DEFAULT_NOISE, seed: int = 0):
    """Joint encoders and root strain gauges: ``y = (theta1, theta2, kappa1, kappa2) + noise``.

    The noise is Gaussian, white, and deterministic: sample ``k = round(t * 1e9)`` (t in s)
    always gets the same draw for a given seed, however often the sensor is called.

    Parameters
    ----------
    arm : Arm
        The arm.
    noise_std : float or sequence of 4 floats
        Standard deviations: encoders (rad), root curvatures (1/m).
    seed : int
        Seed of the noise.

    Returns
    -------
    callable
        ``y = sensor(t, x)``, shape (4,).

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> sensor = measurement_model(Arm.from_preset(), noise_std=0.0)
    >>> sensor(0.0, np.r_[0.1, 0.2, np.zeros(10)]).tolist()
    [0.1, 0.2, 0.0, 0.0]
    >>> noisy = measurement_model(Arm.from_preset(), seed=3)
    >>> bool(np.array_equal(noisy(0.5, np.zeros(12)), noisy(0.5, np.zeros(12))))
    True
    """
    _check_arm(arm)
    s = _noise_vector(noise_std, 4)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError("seed", seed, "must be an integer >= 0")
    nq = arm.nq
    Cq = np.vstack([np.eye(2, nq), root_curvature_matrix(arm)])
    seed = int(seed)

    def sensor(t, x, _C=Cq, _s=s, _seed=seed, _nq=nq):
        y = _C @ np.asarray(x, dtype=float)[:_nq]
        if np.any(_s > 0):
            k = int(round(float(t) * 1e9))
            y = y + _s * np.random.default_rng([_seed, abs(k), int(k < 0)]).standard_normal(4)
        return y

    sensor.noise_std = tuple(float(v) for v in s)
    sensor.outputs = ("theta1", "theta2", "kappa1", "kappa2")
    return sensor


def _sensor_groups(sensors):
    groups = (sensors,) if isinstance(sensors, str) else tuple(sensors)
    if not groups or any(g not in OUTPUT_GROUPS for g in groups):
        raise InputError("sensors", sensors, f"must be a non-empty subset of {OUTPUT_GROUPS}")
    return groups


def design_lqe(arm: Arm, *, theta=(0.0, 0.0), sensors=_SENSOR_GROUPS, process_noise: float = 0.05,
               state_noise: float = 1e-6, noise_std=DEFAULT_NOISE, discrete: bool = True,
               rate: float = _RATE):
    """Kalman filter gain for the linearised arm (:func:`control.lqe` / :func:`control.dlqe`).

    Process noise: torque disturbances of standard deviation ``process_noise`` (N m) on both
    joints plus ``state_noise`` on every state (keeps the filter responsive to model error).

    Parameters
    ----------
    arm : Arm
        The arm.
    theta : (float, float)
        Configuration, rad.
    sensors : sequence of str
        Output groups measured (default joint encoders and root curvatures).
    process_noise, state_noise : float
        Standard deviations, N m and state units.
    noise_std : float or sequence
        Measurement noise standard deviations, one per measured signal.
    discrete : bool
        Design on the ZOH model at ``rate`` (default) or in continuous time.
    rate : float
        Sample rate, Hz.

    Returns
    -------
    tuple
        ``(L, P, E)`` as returned by python-control, and the :class:`LinearModel` used, as
        ``((L, P, E), model)``.

    Raises
    ------
    InputError
        If the sensors leave a mode unobservable (e.g. root curvature only: the shoulder
        angle is invisible).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> (L, P, E), model = design_lqe(Arm.from_preset(), theta=(0.0, 0.5))
    >>> L.shape, model.output_names
    ((12, 4), ('theta1', 'theta2', 'kappa1', 'kappa2'))
    """
    import control as ct

    _check_arm(arm)
    th = check_configuration(arm, theta)
    rate = _positive("rate", rate)
    groups = _sensor_groups(sensors)
    lm = linearize_matrices(arm, th, dt=1.0 / rate if discrete else None, outputs=groups)
    lmc = linearize_matrices(arm, th, outputs=groups)
    _check_observable(lmc.A, lmc.C, "sensors", list(groups))
    ny = lm.C.shape[0]
    sv = _noise_vector(noise_std, ny)
    sv = np.maximum(sv, 1e-9)  # a noiseless channel still needs a positive definite RN
    pn = _positive("process_noise", process_noise)
    sn = float(state_noise)
    if not math.isfinite(sn) or sn < 0:
        raise InputError("state_noise", state_noise, "must be >= 0")
    nx = lm.A.shape[0]
    dt = 1.0 / rate
    if discrete:
        QN = (pn ** 2) * lm.B @ lm.B.T / dt * dt ** 2 + (sn ** 2) * np.eye(nx)
        QN = 0.5 * (QN + QN.T)
        L, P, E = ct.dlqe(lm.A, np.eye(nx), lm.C, QN, np.diag(sv ** 2))
    else:
        QN = (pn ** 2) * np.eye(2)
        G = np.hstack([lm.B, sn * np.eye(nx)]) if sn > 0 else lm.B
        QN = np.block([[QN, np.zeros((2, G.shape[1] - 2))], [np.zeros((G.shape[1] - 2, 2)), np.eye(G.shape[1] - 2)]])
        L, P, E = ct.lqe(lm.A, G, lm.C, QN, np.diag(sv ** 2) * dt)
    return (np.asarray(L), np.asarray(P), np.asarray(E)), lm


def design_lqg(arm: Arm, *, theta_ref=(0.0, 0.0), theta=None, Q=None, R=None,
               process_noise: float = 0.05, state_noise: float = 1e-6, noise_std=DEFAULT_NOISE,
               seed: int = 0, rate: float = _RATE) -> Design:
    """LQG output feedback from joint encoders and root strain gauges, discrete at ``rate``.

    A discrete LQR (as :func:`design_lqr` with ``discrete=True``) acts on the estimate of a
    discrete Kalman filter (:func:`design_lqe`); the controller consumes
    ``y = (theta1, theta2, kappa1, kappa2)`` from :func:`measurement_model` (returned as
    :attr:`Design.sensor`, with the same noise level and ``seed``).

    Returns
    -------
    Design
        ``lqr = (K, S, E)``, ``estimator = (L, P, E)``; the closed loop has the plant states and
        the predicted estimates as states (separation principle: its poles are the regulator's
        and the estimator's).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> d = design_lqg(Arm.from_preset(), theta_ref=(0.5, 0.5))
    >>> d.stable, d.closed_loop.nstates
    (True, 24)
    """
    import control as ct

    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    dt = 1.0 / rate
    reg = design_lqr(arm, theta_ref=th_ref, theta=th, Q=Q, R=R, discrete=True, rate=rate)
    K = reg.gain
    (L, P, E), lm = design_lqe(arm, theta=th, process_noise=process_noise, state_noise=state_noise,
                               noise_std=noise_std, discrete=True, rate=rate)
    C = lm.C
    S = C @ P @ C.T + np.diag(np.maximum(_noise_vector(noise_std, C.shape[0]), 1e-9) ** 2)
    M = P @ C.T @ np.linalg.inv(S)
    Ad, Bd = lm.A, lm.B
    nx = Ad.shape[0]
    x_ref = _x_ref(arm, th_ref)
    ctrl = LQGController(K=K, M=M, Ad=Ad, Bd=Bd, C=C, x_lin=lm.x, y_lin=lm.y, x_ref=x_ref)
    # closed loop, states (x, xpred) as deviations from the linearisation point
    I = np.eye(nx)
    MC = M @ C
    Nx = np.zeros((nx, 2))
    Nx[0, 0] = Nx[1, 1] = 1.0
    # u = -K (MC x + (I - MC) xp) + K Nx r
    Ku_x, Ku_p = -K @ MC, -K @ (I - MC)
    Acl = np.block([[Ad + Bd @ Ku_x, Bd @ Ku_p],
                    [Ad @ MC + Bd @ Ku_x, Ad @ (I - MC) + Bd @ Ku_p]])
    Br = np.vstack([Bd @ K @ Nx, Bd @ K @ Nx])
    lmall = linearize_matrices(arm, th, dt=dt)
    Cy = np.hstack([lmall.C, np.zeros((lmall.C.shape[0], nx))])
    Cu = np.hstack([Ku_x, Ku_p])
    cl = ct.ss(Acl, Br, np.vstack([Cy, Cu]), np.vstack([np.zeros((Cy.shape[0], 2)), K @ Nx]), dt=dt,
               states=list(lmall.state_names) + [f"{n}_est" for n in lmall.state_names],
               inputs=["theta1_ref", "theta2_ref"], outputs=list(lmall.output_names) + ["u_tau1", "u_tau2"])
    poles = np.linalg.eigvals(Acl)
    sensor = measurement_model(arm, noise_std=noise_std, seed=seed)
    info = dict(reg.info, process_noise=process_noise, state_noise=state_noise,
                noise_std=list(_noise_vector(noise_std, 4)), seed=seed, sensors=list(_SENSOR_GROUPS))
    return Design(name="lqg", controller=ctrl, gain=K, closed_loop=cl, poles=poles, sampled_poles=poles,
                  theta=th, x_ref=x_ref, rate=rate, lqr=reg.lqr, estimator=(L, P, E), sensor=sensor,
                  info=info)


# ---------------------------------------------------------------------- scheduling
def design_scheduled(arm: Arm, theta2_grid, *, theta_ref=(0.0, 0.0), Q=None, R=None,
                     discrete: bool = True, rate: float = _RATE) -> ScheduledDesign:
    """Gain-scheduled LQR: designs on a grid of elbow angles, gains interpolated in theta2.

    The dynamics do not depend on the shoulder angle, so one grid in theta2 covers the
    workspace. Each local design regulates to the same set-point ``theta_ref``.

    Parameters
    ----------
    arm : Arm
        The arm.
    theta2_grid : array_like
        Increasing elbow angles, rad, inside the joint range.
    theta_ref : (float, float)
        Joint set-point, rad.
    Q, R, discrete, rate
        As for :func:`design_lqr`.

    Returns
    -------
    ScheduledDesign

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> s = design_scheduled(Arm.from_preset(), [0.0, 0.5], theta_ref=(0.5, 0.5))
    >>> s.gains.shape, s.stable
    ((2, 2, 12), True)
    """
    _check_arm(arm)
    th_ref = check_configuration(arm, theta_ref, field_name="theta_ref")
    try:
        grid = np.atleast_1d(np.asarray(theta2_grid, dtype=float))
    except (TypeError, ValueError):
        raise InputError("theta2_grid", theta2_grid, "must be elbow angles in rad") from None
    if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)):
        raise InputError("theta2_grid", theta2_grid, "must be a non-empty 1-D sequence of finite angles (rad)")
    if np.any(np.diff(grid) <= 0):
        raise InputError("theta2_grid", grid.tolist(), "must be strictly increasing")
    lo, hi = arm.parameters.limits.theta2
    for k, g in enumerate(grid):
        if not lo <= g <= hi:
            raise InputError(f"theta2_grid[{k}]", float(g), f"must lie in the joint range [{lo:.4g}, {hi:.4g}] rad")
    designs = tuple(design_lqr(arm, theta_ref=th_ref, theta=(th_ref[0], g), Q=Q, R=R, discrete=discrete,
                               rate=rate) for g in grid)
    gains = np.array([d.gain for d in designs])
    x_ref = _x_ref(arm, th_ref)
    ctrl = ScheduledFeedback(grid, gains, x_ref)
    return ScheduledDesign(theta2_grid=grid, gains=gains, designs=designs, controller=ctrl, x_ref=x_ref,
                           rate=float(rate))


# ---------------------------------------------------------------------- margins
def loop_margins(arm: Arm, design: Design) -> dict:
    """Gain and phase margins at each plant input, the other loop closed (sampled at the rate).

    For static state feedback the loop is broken at torque ``i`` of the ZOH model at
    ``design.rate``; the margins come from :func:`control.stability_margins`.

    Returns
    -------
    dict
        ``{"tau1": {"gain_margin": ..., "phase_margin_deg": ..., "crossover_hz": ...}, ...}``
        (gain margin as a factor; inf when the phase never crosses -180 deg).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> arm = Arm.from_preset()
    >>> m = loop_margins(arm, design_pd(arm))
    >>> sorted(m)
    ['tau1', 'tau2']
    """
    import control as ct

    _check_arm(arm)
    if not isinstance(design, Design):
        raise InputError("design", type(design).__name__, "must be a Design")
    if isinstance(design.controller, LinearStateFeedback):
        lm = linearize_matrices(arm, design.theta, dt=1.0 / design.rate)
        Ag, Bg = lm.A, lm.B
        Cg = -design.gain
        Dg = np.zeros((2, 2))
    else:
        raise InputError("design", design.name, "margins are available for static state feedback only")
    dt = 1.0 / design.rate
    out = {}
    for i, name in enumerate(("tau1", "tau2")):
        j = 1 - i
        # close loop j positively (u_j = y_j), inject v at input i, loop transfer L = -y_i / v
        a = 1.0 - Dg[j, j]
        A = Ag + np.outer(Bg[:, j], Cg[j]) / a
        B = Bg[:, i] + Bg[:, j] * Dg[j, i] / a
        Cr = Cg[i] + Dg[i, j] * Cg[j] / a
        Dr = Dg[i, i] + Dg[i, j] * Dg[j, i] / a
        L = ct.ss(A, B[:, None], -Cr[None, :], np.array([[-Dr]]), dt=dt)
        if np.allclose(Cr, 0) and abs(Dr) == 0:
            out[name] = {"gain_margin": math.inf, "phase_margin_deg": math.inf, "crossover_hz": math.nan}
            continue
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="stability_margins: Falling back")
            gm, pm, sm, wpc, wgc, wms = ct.stability_margins(L)
        out[name] = {"gain_margin": float(gm), "phase_margin_deg": float(pm),
                     "crossover_hz": float(wgc) / (2 * math.pi)}
    return out


#: Design functions by name (for the command line and studies).
DESIGNS = {"pd": design_pd, "place": design_place, "lqr": design_lqr, "lqg": design_lqg}
