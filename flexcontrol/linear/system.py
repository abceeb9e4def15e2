"""Linear models of the arm: exact Jacobians about any configuration or state.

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
from dataclasses import dataclass
from typing import Sequence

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
    "root_curvature_matrix",
]

#: Names that moved to :mod:`flexcontrol.linear.modal` and :mod:`flexcontrol.linear.zeros`;
#: still importable from here.
_MOVED = {"ModalResult": "modal", "modal_analysis": "modal", "ZerosResult": "zeros", "tip_zeros": "zeros",
          "invariant_zeros": "zeros"}

#: Output groups of :func:`linearize`, in the order they are stacked.
OUTPUT_GROUPS = ("joints", "tip", "deflection", "joint2", "curvature")

#: CasADi Jacobian functions per arm, built once (arms are immutable).
_FUNCTIONS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def __getattr__(name: str):
    if name in _MOVED:
        from importlib import import_module

        return getattr(import_module(f"flexcontrol.linear.{_MOVED[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ---------------------------------------------------------------------- validation helpers
def check_arm(arm) -> Arm:
    """Raise :class:`InputError` unless ``arm`` is an :class:`Arm`; return it."""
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
    """The rest state of a configuration (rad, m, rad/s, m/s): ``(theta1, theta2, 0, ..., 0)``
    without gravity, where every undeflected configuration at rest is an equilibrium with
    ``u = 0``; under gravity the deflected equilibrium of :meth:`flexcontrol.model.arm.Arm.equilibrium`
    (held by the torques it returns).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> equilibrium_state(Arm.from_preset(), (0.1, 0.2))[:3].tolist()
    [0.1, 0.2, 0.0]
    """
    th = check_configuration(check_arm(arm), theta)
    return arm.equilibrium(th)[0]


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
    n1 = arm.modes[0].n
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
    check_arm(arm)
    nx = 2 * arm.nq
    u_hold = np.zeros(2)
    if x is None:   # the equilibrium and the torques that hold it (zero without gravity), solved once
        x0, u_hold = arm.equilibrium(check_configuration(arm, (0.0, 0.0) if theta is None else theta))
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
        u0 = u_hold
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
        with np.errstate(all="ignore"):
            E = expm(M * dt) if np.all(np.isfinite(M * dt)) else np.full_like(M, np.nan)
        if not np.all(np.isfinite(E)):
            raise InputError("dt", dt, "gives a non-finite sampled model (the period is far beyond the model's time scales)")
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
