"""Linear models of the arm: exact Jacobians, modal analysis and tip transmission zeros.

:func:`linearize` returns a :class:`control.StateSpace` with labelled signals, built from the
CasADi expression of the equations of motion (exact Jacobians, no finite differences), about an
equilibrium ``q = (theta1, theta2, 0, ..., 0)``, ``qd = 0``, ``u = 0`` or about any state and
input. With ``dt`` the model is sampled with a zero-order hold (the controller's view).

States are ``x = (q, qd)`` with names ``theta1, theta2, delta11, ..., theta1_rate, ...``;
inputs ``tau1, tau2`` (N m). Output groups (``outputs=``):

* ``"joints"``: ``theta1, theta2`` (rad);
* ``"tip"``: ``tip_x, tip_y`` (m), including deflections;
* ``"deflection"``: ``w1, w2``, the tip deflections of the links (m);
* ``"joint2"``: ``joint2_x, joint2_y`` (m);
* ``"curvature"``: ``kappa1, kappa2``, root curvatures ``w_i''(0) = sum_j phi_ij''(0) delta_ij``
  (1/m), what a strain gauge at the hub measures (strain = curvature x half thickness).

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.linear.system import linearize
>>> sys = linearize(Arm.from_preset(), theta=(0.0, 0.5))
>>> sys.nstates, sys.ninputs, sys.noutputs
(12, 2, 10)
>>> sys.output_labels[:4]
['theta1', 'theta2', 'tip_x', 'tip_y']
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.model.arm import Arm

__all__ = [
    "OUTPUT_GROUPS",
    "LinearModel",
    "linearize",
    "linearize_matrices",
    "equilibrium_state",
    "check_configuration",
    "ModalResult",
    "modal_analysis",
    "ZerosResult",
    "tip_zeros",
    "invariant_zeros",
    "plot_modal",
    "plot_pole_zero",
]

#: Output groups of :func:`linearize`, in the order they are stacked.
OUTPUT_GROUPS = ("joints", "tip", "deflection", "joint2", "curvature")

_JOINT_MODES = ("pinned", "clamped")

#: CasADi Jacobian functions per arm, built once (arms are immutable).
_FUNCTIONS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


# ---------------------------------------------------------------------- validation helpers
def _check_arm(arm) -> Arm:
    if not isinstance(arm, Arm):
        raise InputError("arm", type(arm).__name__, "must be an Arm")
    return arm


def check_configuration(arm: Arm, theta, *, field_name: str = "theta") -> np.ndarray:
    """Validate a joint configuration against the arm's joint ranges.

    Parameters
    ----------
    arm : Arm
        The arm (its ``parameters.limits.theta1`` / ``theta2`` ranges, rad, are used).
    theta : array_like, shape (2,)
        Joint angles (theta1, theta2), rad.
    field_name : str
        Name used in error messages.

    Returns
    -------
    ndarray, shape (2,)
        The configuration as floats, rad.

    Raises
    ------
    InputError
        If ``theta`` is not two finite numbers or lies outside a joint range.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> check_configuration(Arm.from_preset(), (0.0, 0.5)).tolist()
    [0.0, 0.5]
    >>> check_configuration(Arm.from_preset(), (0.0, 4.0))
    Traceback (most recent call last):
    ...
    flexcontrol.errors.InputError: theta[1] must lie in the joint range [-3.142, 3.142] rad (got 4.0)
    """
    try:
        th = np.asarray(theta, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(field_name, theta, "must be two joint angles in rad") from None
    if th.shape != (2,) or not np.all(np.isfinite(th)):
        raise InputError(field_name, theta, "must be two finite joint angles in rad")
    lim = arm.parameters.limits
    for i, (lo, hi) in enumerate((lim.theta1, lim.theta2)):
        if not lo <= th[i] <= hi:
            raise InputError(f"{field_name}[{i}]", float(th[i]),
                             f"must lie in the joint range [{lo:.4g}, {hi:.4g}] rad")
    return th


def equilibrium_state(arm: Arm, theta) -> np.ndarray:
    """The rest state ``x = (theta1, theta2, 0, ..., 0)`` (rad, m, rad/s, m/s) of a configuration.

    With no gravity every undeflected configuration at rest is an equilibrium with ``u = 0``.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> equilibrium_state(Arm.from_preset(), (0.1, 0.2))[:3].tolist()
    [0.1, 0.2, 0.0]
    """
    th = check_configuration(_check_arm(arm), theta)
    x = np.zeros(2 * arm.nq)
    x[:2] = th
    return x


def _output_groups(outputs) -> tuple[str, ...]:
    if outputs is None:
        return OUTPUT_GROUPS
    if isinstance(outputs, str):
        outputs = (outputs,)
    try:
        groups = tuple(outputs)
    except TypeError:
        raise InputError("outputs", outputs, f"must be a sequence of groups from {OUTPUT_GROUPS}") from None
    if not groups:
        raise InputError("outputs", outputs, "must name at least one output group")
    for g in groups:
        if g not in OUTPUT_GROUPS:
            raise InputError("outputs", g, f"is not an output group (known: {', '.join(OUTPUT_GROUPS)})")
    if len(set(groups)) != len(groups):
        raise InputError("outputs", groups, "must not repeat a group")
    return groups


def _signal_names(arm: Arm, groups):
    states = list(arm.state_names) + [f"{n}_rate" for n in arm.state_names]
    names = {"joints": ["theta1", "theta2"], "tip": ["tip_x", "tip_y"], "deflection": ["w1", "w2"],
             "joint2": ["joint2_x", "joint2_y"], "curvature": ["kappa1", "kappa2"]}
    outputs = [n for g in groups for n in names[g]]
    return states, ["tau1", "tau2"], outputs


def root_curvature_matrix(arm: Arm) -> np.ndarray:
    """Map from q to the root curvatures ``w_i''(0)`` (1/m), shape (2, nq)."""
    n1, n2 = arm.modes[0].n, arm.modes[1].n
    Cq = np.zeros((2, arm.nq))
    Cq[0, 2:2 + n1] = np.atleast_1d(arm.modes[0].shape(0.0, 2))
    Cq[1, 2 + n1:] = np.atleast_1d(arm.modes[1].shape(0.0, 2))
    return Cq


# ---------------------------------------------------------------------- symbolic Jacobians
def _jacobian_functions(arm: Arm):
    """CasADi functions giving (f, df/dx, df/du) and (y, dy/dq) for every output group (cached)."""
    if arm in _FUNCTIONS:
        return _FUNCTIONS[arm]
    import casadi as ca

    nq = arm.nq
    x = ca.SX.sym("x", 2 * nq)
    u = ca.SX.sym("u", 2)
    xdot = arm.casadi_function("ode")(x, u)
    dyn = ca.Function("lin_dyn", [x, u], [xdot, ca.jacobian(xdot, x), ca.jacobian(xdot, u)],
                      ["x", "u"], ["f", "A", "B"])
    q = x[:nq]
    n1 = arm.modes[0].n
    phie = [np.asarray(arm.modes[0].phi_e), np.asarray(arm.modes[1].phi_e)]
    Cq = root_curvature_matrix(arm)
    exprs = {
        "joints": q[:2],
        "tip": arm.casadi_function("tip_position")(q),
        "deflection": ca.vertcat(ca.dot(ca.DM(phie[0]), q[2:2 + n1]), ca.dot(ca.DM(phie[1]), q[2 + n1:])),
        "joint2": arm.casadi_function("joint2_position")(q),
        "curvature": ca.mtimes(ca.DM(Cq), q),
    }
    outs = {g: ca.Function(f"lin_{g}", [x], [e, ca.jacobian(e, x)], ["x"], ["y", "C"]) for g, e in exprs.items()}
    _FUNCTIONS[arm] = (dyn, outs)
    return _FUNCTIONS[arm]


@dataclass(frozen=True, eq=False)
class LinearModel:
    """Matrices of a linearisation ``dx/dt ~ xdot0 + A dx + B du``, ``y ~ y0 + C dx + D du``.

    Attributes
    ----------
    A, B, C, D : ndarray
        Continuous-time (or, with ``dt``, ZOH-sampled) matrices; x in (rad, m, rad/s, m/s),
        u in N m, outputs in rad, m and 1/m.
    x, u : ndarray
        The linearisation point: state and input (N m).
    xdot : ndarray
        ``f(x, u)`` at the point (zero at an equilibrium).
    y : ndarray
        Outputs at the point.
    dt : float or None
        Sample period, s (None: continuous time).
    state_names, input_names, output_names : tuple of str
        Signal labels.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x: np.ndarray
    u: np.ndarray
    xdot: np.ndarray
    y: np.ndarray
    dt: float | None
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def __post_init__(self):
        for name in ("A", "B", "C", "D", "x", "u", "xdot", "y"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def is_equilibrium(self) -> bool:
        """True if ``f(x, u)`` vanishes (to 1e-9 of the state scale)."""
        return bool(np.max(np.abs(self.xdot), initial=0.0) <= 1e-9 * max(1.0, float(np.max(np.abs(self.x)))))

    def to_statespace(self):
        """The model as a labelled :class:`control.StateSpace`."""
        import control as ct

        kw = {} if self.dt is None else {"dt": self.dt}
        return ct.ss(self.A, self.B, self.C, self.D, states=list(self.state_names),
                     inputs=list(self.input_names), outputs=list(self.output_names), **kw)


def linearize_matrices(arm: Arm, theta=None, *, x=None, u=None, dt: float | None = None,
                       outputs: Sequence[str] | None = None) -> LinearModel:
    """Exact linearisation of the arm as a :class:`LinearModel` (see :func:`linearize`).

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> lm = linearize_matrices(Arm.from_preset(), theta=(0.0, 0.0), outputs=("joints",))
    >>> lm.A.shape, lm.C.shape, lm.is_equilibrium
    ((12, 12), (2, 12), True)
    """
    _check_arm(arm)
    nx = 2 * arm.nq
    if x is None:
        x0 = equilibrium_state(arm, (0.0, 0.0) if theta is None else theta)
    else:
        if theta is not None:
            raise InputError("theta", theta, "must not be given together with x (x sets the configuration)")
        try:
            x0 = np.asarray(x, dtype=float).ravel()
        except (TypeError, ValueError):
            raise InputError("x", x, f"must be {nx} numbers") from None
        if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
            raise InputError("x", x, f"must be {nx} finite numbers (rad, m, rad/s, m/s)")
        check_configuration(arm, x0[:2], field_name="x[0:2]")
    if u is None:
        u0 = np.zeros(2)
    else:
        try:
            u0 = np.asarray(u, dtype=float).ravel()
        except (TypeError, ValueError):
            raise InputError("u", u, "must be two torques in N m") from None
        if u0.shape != (2,) or not np.all(np.isfinite(u0)):
            raise InputError("u", u, "must be two finite torques in N m")
    if dt is not None:
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
            raise InputError("dt", dt, "must be a sample period > 0 in s")
        dt = float(dt)
    groups = _output_groups(outputs)
    dyn, outs = _jacobian_functions(arm)
    f0, A, B = (np.asarray(v, dtype=float) for v in dyn(x0, u0))
    f0 = f0.ravel()
    ys, Cs = [], []
    for g in groups:
        yv, Cv = outs[g](x0)
        ys.append(np.asarray(yv, dtype=float).ravel())
        Cs.append(np.asarray(Cv, dtype=float))
    C = np.vstack(Cs)
    y0 = np.concatenate(ys)
    D = np.zeros((C.shape[0], 2))
    if dt is not None:
        from scipy.linalg import expm

        M = np.zeros((nx + 2, nx + 2))
        M[:nx, :nx] = A
        M[:nx, nx:] = B
        E = expm(M * dt)
        A, B = E[:nx, :nx], E[:nx, nx:]
    states, inputs, outputs_ = _signal_names(arm, groups)
    return LinearModel(A=A, B=B, C=C, D=D, x=x0, u=u0, xdot=f0, y=y0, dt=dt, state_names=tuple(states),
                       input_names=tuple(inputs), output_names=tuple(outputs_))


def linearize(arm: Arm, theta=None, *, x=None, u=None, dt: float | None = None,
              outputs: Sequence[str] | None = None):
    """Linearise the nonlinear arm with exact (symbolic) Jacobians.

    Parameters
    ----------
    arm : Arm
        The arm model.
    theta : array_like, shape (2,), optional
        Joint configuration (theta1, theta2) of the equilibrium, rad; default (0, 0). Must lie in
        ``arm.parameters.limits``. Exclusive with ``x``.
    x : array_like, shape (2 nq,), optional
        Any state (rad, m, rad/s, m/s) to linearise about (then the model is a local
        approximation along a trajectory; the drift ``f(x, u)`` is in :func:`linearize_matrices`).
    u : array_like, shape (2,), optional
        Input torques at the point, N m (default 0).
    dt : float, optional
        Sample period, s. If given, the model is discretised with a zero-order hold (exact
        matrix exponential), as seen by a controller running at ``1 / dt`` Hz.
    outputs : sequence of str, optional
        Output groups from :data:`OUTPUT_GROUPS` (default: all, in that order).

    Returns
    -------
    control.StateSpace
        Labelled model of the deviations from the point; continuous-time, or discrete-time with
        sample period ``dt``.

    Raises
    ------
    InputError
        If the configuration is outside the joint range or an argument is malformed.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> arm = Arm.from_preset()
    >>> sys = linearize(arm, theta=(0.0, 0.5), outputs=("tip",))
    >>> sys.output_labels
    ['tip_x', 'tip_y']
    >>> sysd = linearize(arm, theta=(0.0, 0.5), dt=1e-3, outputs=("joints",))
    >>> sysd.dt
    0.001
    >>> bool(np.all(np.abs(np.linalg.eigvals(sysd.A)) <= 1 + 1e-9))
    True
    """
    return linearize_matrices(arm, theta, x=x, u=u, dt=dt, outputs=outputs).to_statespace()


# ---------------------------------------------------------------------- modal analysis
def _pair_modes(eigs: np.ndarray, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """Group 2 n eigenvalues into n second-order modes (natural frequency rad/s, damping ratio).

    Complex-conjugate pairs give one mode each; real eigenvalues are paired in order of
    magnitude so that ``(s - l1)(s - l2) = s^2 + 2 zeta w s + w^2``.
    """
    scale = max(1.0, float(np.max(np.abs(eigs))))
    tol = 1e-9 * scale
    cplx = eigs[eigs.imag > tol]
    real = np.sort(eigs[np.abs(eigs.imag) <= tol].real)
    real = real[np.argsort(np.abs(real))]
    wn = list(np.abs(cplx))
    zeta = list(-cplx.real / np.abs(cplx))
    for k in range(0, len(real) - 1, 2):
        a, b = real[k], real[k + 1]
        w = math.sqrt(max(a * b, 0.0))
        wn.append(w)
        zeta.append(-(a + b) / (2 * w) if w > 0 else math.inf)
    order = np.argsort(wn)
    wn, zeta = np.asarray(wn)[order], np.asarray(zeta)[order]
    if len(wn) != n_modes:
        raise InputError("joints", n_modes, f"gave {len(wn)} modes instead of the expected count")
    return wn, zeta


@dataclass(frozen=True, eq=False)
class ModalResult:
    """Natural frequencies and damping ratios of the linearised arm over a grid of elbow angles.

    Attributes
    ----------
    theta2 : ndarray, shape (n,)
        Elbow angles of the grid, rad.
    joints : str
        ``"pinned"`` (free joints, zero torque), ``"clamped"`` (joints locked) or ``"pd"``.
    frequencies_hz : ndarray, shape (n, n_modes)
        Undamped natural frequencies, Hz, ascending per configuration.
    damping : ndarray, shape (n, n_modes)
        Damping ratios (dimensionless).
    eigenvalues : ndarray, shape (n, 2 n_modes)
        The eigenvalues the modes come from, 1/s.
    gains : tuple of float or None
        (kp N m/rad, kd N m s/rad) for ``"pd"``.
    """

    theta2: np.ndarray
    joints: str
    frequencies_hz: np.ndarray
    damping: np.ndarray
    eigenvalues: np.ndarray
    gains: tuple[float, float] | None = None
    success: bool = True
    message: str = ""

    def __post_init__(self):
        for name in ("theta2", "frequencies_hz", "damping", "eigenvalues"):
            a = np.array(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)


def _joint_option(joints):
    if isinstance(joints, str):
        if joints not in _JOINT_MODES:
            raise InputError("joints", joints, "must be 'pinned', 'clamped' or ('pd', kp, kd)")
        return joints, None
    if isinstance(joints, (tuple, list)) and len(joints) == 3 and joints[0] == "pd":
        kp, kd = joints[1], joints[2]
        for nm, v in (("kp", kp), ("kd", kd)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InputError(f"joints.{nm}", v, "must be a finite gain >= 0")
        if kp <= 0:
            raise InputError("joints.kp", kp, "must be > 0 (N m/rad) for a PD joint")
        return "pd", (float(kp), float(kd))
    raise InputError("joints", joints, "must be 'pinned', 'clamped' or ('pd', kp, kd)")


def _second_order(M, Cd, K):
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ Cd]])
    return np.linalg.eigvals(A)


def modal_analysis(arm: Arm, theta2_grid, *, joints="pinned", theta1: float = 0.0) -> ModalResult:
    """Natural frequencies and damping of the arm over elbow angles.

    The arm is linearised about rest at each ``(theta1, theta2)``; ``B(theta)`` is the inertia
    matrix there, K and D the modal stiffness and damping.

    * ``"pinned"``: joints free (zero torque). The rigid motion is condensed out, so the
      flexible modes solve ``(B_dd - B_dt B_tt^-1 B_td) ddelta + D_d ddelta + K_d delta = 0``.
    * ``"clamped"``: joints locked, ``B_dd ddelta + D_d ddelta + K_d delta = 0``: the generalised
      eigenproblem of the deflection block of B(theta) and K.
    * ``("pd", kp, kd)``: joint PD ``tau_i = -kp theta_i - kd theta_i_dot`` (N m/rad, N m s/rad);
      all ``nq`` modes, rigid ones included.

    Parameters
    ----------
    arm : Arm
        The arm.
    theta2_grid : array_like
        Elbow angles, rad, inside ``arm.parameters.limits.theta2``.
    joints : str or tuple
        Joint condition (see above).
    theta1 : float
        Shoulder angle, rad (the dynamics do not depend on it; kept for the range check).

    Returns
    -------
    ModalResult

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> r = modal_analysis(Arm.from_preset(), [0.0, 0.5], joints="clamped")
    >>> r.frequencies_hz.shape
    (2, 4)
    >>> bool(r.frequencies_hz[0, 0] > 0)
    True
    """
    _check_arm(arm)
    kind, gains = _joint_option(joints)
    try:
        grid = np.atleast_1d(np.asarray(theta2_grid, dtype=float))
    except (TypeError, ValueError):
        raise InputError("theta2_grid", theta2_grid, "must be elbow angles in rad") from None
    if grid.ndim != 1 or grid.size == 0:
        raise InputError("theta2_grid", theta2_grid, "must be a non-empty 1-D sequence of angles in rad")
    nq = arm.nq
    K = arm.stiffness_matrix
    Dm = arm.damping_matrix
    fr, zs, es = [], [], []
    for k, th2 in enumerate(grid):
        try:
            check_configuration(arm, (theta1, th2))
        except InputError as err:
            name = "theta1" if err.field == "theta[0]" else f"theta2_grid[{k}]"
            raise InputError(name, err.value, err.reason) from None
        q = np.zeros(nq)
        q[:2] = theta1, th2
        B = arm.mass_matrix(q)
        if kind == "clamped":
            M, Cd, Ks, n = B[2:, 2:], Dm[2:, 2:], K[2:, 2:], nq - 2
        elif kind == "pinned":
            M = B[2:, 2:] - B[2:, :2] @ np.linalg.solve(B[:2, :2], B[:2, 2:])
            Cd, Ks, n = Dm[2:, 2:], K[2:, 2:], nq - 2
        else:
            kp, kd = gains
            Ks = K.copy()
            Cd = Dm.copy()
            Ks[0, 0] = Ks[1, 1] = kp
            Cd[0, 0] = Cd[1, 1] = kd
            M, n = B, nq
        eig = _second_order(M, Cd, Ks)
        wn, zeta = _pair_modes(eig, n)
        fr.append(wn / (2 * math.pi))
        zs.append(zeta)
        es.append(eig[np.argsort(np.abs(eig))])
    return ModalResult(theta2=grid, joints=kind, frequencies_hz=np.array(fr), damping=np.array(zs),
                       eigenvalues=np.array(es), gains=gains, success=True,
                       message=f"{len(grid)} configurations, {kind} joints")


# ---------------------------------------------------------------------- transmission zeros
def invariant_zeros(A, B, C, D) -> np.ndarray:
    """Finite invariant zeros of a square system from the Rosenbrock pencil (1/s).

    The zeros are the finite generalised eigenvalues ``s`` of
    ``[[A, B], [C, D]] v = s [[I, 0], [0, 0]] v``.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [-2.0, -3.0]]); B = np.array([[0.0], [1.0]])
    >>> C = np.array([[-1.0, 1.0]]); D = np.zeros((1, 1))
    >>> invariant_zeros(A, B, C, D).round(6).tolist()   # numerator s - 1
    [1.0]
    """
    from scipy.linalg import eig

    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    n, m = B.shape
    p = C.shape[0]
    if p != m:
        raise InputError("C", C.shape, f"must give a square system ({m} outputs for {m} inputs)")
    M = np.block([[A, B], [C, D]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    w = eig(M, N, right=False, homogeneous_eigvals=True)
    alpha, beta = w
    scale = max(1.0, float(np.max(np.abs(A))))
    finite = np.abs(beta) > 1e-10 * np.abs(alpha) / scale
    z = alpha[finite] / beta[finite]
    z = z[np.abs(z) < 1e8 * scale]
    z = np.where(np.abs(z.imag) < 1e-9 * np.maximum(1.0, np.abs(z)), z.real + 0j, z)
    order = np.lexsort((z.imag, z.real))
    z = z[order]
    return z.real if np.all(z.imag == 0) else z


@dataclass(frozen=True, eq=False)
class ZerosResult:
    """Transmission zeros of a square channel of the linearised arm.

    Attributes
    ----------
    theta : ndarray, shape (2,)
        Configuration, rad.
    zeros : ndarray
        Finite transmission zeros, 1/s, sorted by real part.
    rhp : ndarray
        The right-half-plane zeros (real part > 0): non-minimum-phase behaviour.
    poles : ndarray
        Open-loop poles, 1/s.
    output : str
        The output group (``"tip"``).
    """

    theta: np.ndarray
    zeros: np.ndarray
    rhp: np.ndarray
    poles: np.ndarray
    output: str = "tip"

    @property
    def minimum_phase(self) -> bool:
        """False if any zero lies in the right half plane."""
        return self.rhp.size == 0


def tip_zeros(arm: Arm, theta=(0.0, 0.0), *, output: str = "tip") -> ZerosResult:
    """Transmission zeros from the joint torques to the tip position (x, y).

    Parameters
    ----------
    arm : Arm
        The arm.
    theta : array_like, shape (2,)
        Configuration at rest, rad.
    output : str
        A two-signal output group from :data:`OUTPUT_GROUPS` (default ``"tip"``; ``"joints"``
        gives the collocated, minimum-phase channel).

    Returns
    -------
    ZerosResult
        The invariant zeros of the square 2 x 2 system; those with positive real part make the
        tip channel non-minimum-phase (a torque step first moves the tip the wrong way).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> z = tip_zeros(Arm.from_preset(), (0.0, 0.5))
    >>> z.minimum_phase, bool(z.rhp.real.min() > 0)
    (False, True)
    """
    lm = linearize_matrices(arm, theta, outputs=(output,))
    z = invariant_zeros(lm.A, lm.B, lm.C, lm.D)
    rhp = z[np.real(z) > 1e-9 * max(1.0, float(np.max(np.abs(z), initial=1.0)))]
    poles = np.linalg.eigvals(lm.A)
    return ZerosResult(theta=lm.x[:2].copy(), zeros=z, rhp=rhp, poles=poles, output=output)


# ---------------------------------------------------------------------- plots
def plot_modal(result: ModalResult, *, title: str | None = None):
    """Natural frequency (Hz) and damping ratio against the elbow angle (rad).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> fig = plot_modal(modal_analysis(Arm.from_preset(), [0.0, 1.0], joints="pinned"))
    >>> [a.get_xlabel() for a in fig.axes]
    ['elbow angle theta2 (rad)', 'elbow angle theta2 (rad)']
    """
    from flexcontrol.viz.plotting import _plt

    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8), layout="constrained")
    for j in range(result.frequencies_hz.shape[1]):
        ax[0].plot(result.theta2, result.frequencies_hz[:, j], "o-", ms=3, label=f"mode {j + 1}")
        ax[1].plot(result.theta2, result.damping[:, j], "o-", ms=3, label=f"mode {j + 1}")
    ax[0].set(xlabel="elbow angle theta2 (rad)", ylabel="natural frequency (Hz)", yscale="log")
    ax[1].set(xlabel="elbow angle theta2 (rad)", ylabel="damping ratio (-)")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.suptitle(title or f"Modes with {result.joints} joints")
    return fig


def plot_pole_zero(result: ZerosResult, *, title: str | None = None):
    """Pole-zero map (1/s) of the torque-to-tip channel; right-half-plane zeros highlighted.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> fig = plot_pole_zero(tip_zeros(Arm.from_preset(), (0.0, 0.5)))
    >>> fig.axes[0].get_xlabel()
    'real part (1/s)'
    """
    from flexcontrol.viz.plotting import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 5), layout="constrained")
    p, z = np.asarray(result.poles), np.asarray(result.zeros, dtype=complex)
    ax.plot(p.real, p.imag, "x", ms=8, label="poles")
    lhp = z[z.real <= 0]
    rhp = np.asarray(result.rhp, dtype=complex)
    ax.plot(lhp.real, lhp.imag, "o", mfc="none", ms=8, label="zeros")
    if rhp.size:
        ax.plot(rhp.real, rhp.imag, "o", color="#d62728", mfc="none", ms=9, mew=2, label="RHP zeros")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set(xlabel="real part (1/s)", ylabel="imaginary part (1/s)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    th = result.theta
    ax.set_title(title or f"torque to {result.output} at theta = ({th[0]:.3g}, {th[1]:.3g}) rad")
    return fig
