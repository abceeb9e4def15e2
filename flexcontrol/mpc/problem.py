"""Model predictive control of the flexible arm: the optimal control problem and its controllers.

One :class:`MPCProblem` describes the optimal control problem (OCP) shared by every solver:

* sample period ``dt = 1 / rate`` (s), horizon ``N`` samples, zero-order-hold torques;
* stage cost (per second, summed as ``dt * l``)::

      l(x, u) = (z(x) - z(x_ref))' W (z(x) - z(x_ref)) + (u - u_ref)' R (u - u_ref)
                + (du / dt)' S (du / dt),       du = u_k - u_(k-1)

  with the cost outputs ``z = (y, delta, qd)``: ``y`` the joint angles (rad) or the tip position
  (m) (``output=``), ``delta`` the modal deflections (m), ``qd`` the joint and deflection rates,
  and ``W = blkdiag(Q_output, diag(Q_deflection), diag(Q_rates))``;
* terminal cost ``(x_N - x_ref)' P (x_N - x_ref)`` with ``P`` the discrete LQR Riccati solution of
  the ZOH linearisation at the end of the reference (so the horizon is a truncated infinite one);
* constraints: torques (N m), torque rates (N m/s), joint ranges (rad) and tip deflections (m);
  joint and deflection bounds may be soft (slack with an exact linear penalty).

Controllers built on it (imported lazily from :mod:`flexcontrol.mpc.linear` and
:mod:`flexcontrol.mpc.nonlinear`):

* :class:`LinearMPC`: QP on OSQP, linearised at a fixed point (condensed in the torques, the
  default) or along the reference (LTV, sparse in states and torques);
* :class:`NonlinearMPC`: multiple shooting with RK4 on the nonlinear model, IPOPT to convergence
  (``mode="ipopt"``) or one Gauss-Newton SQP step per sample solved by OSQP (``mode="rti"``).

All are built once; per sample only the state, references and bounds change. They follow the
simulator's controller convention ``u = controller(t, x)`` with ``reset()`` and keep per-step
statistics (:meth:`statistics`).

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.mpc.problem import MPCProblem, MPCConstraints
>>> ocp = MPCProblem.create(Arm.from_preset(), target=(0.5, 0.5), horizon=10, rate=100.0,
...                         constraints=MPCConstraints(torque=(0.5, 0.2)))
>>> ocp.dt, ocp.nx, ocp.constraints.torque
(0.01, 12, (0.5, 0.2))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.model.arm import Arm

__all__ = [
    "OUTPUTS",
    "SOFT_GROUPS",
    "DEFAULT_DEFLECTION_FRACTION",
    "MPCWeights",
    "MPCConstraints",
    "OSQPSettings",
    "MPCProblem",
]

#: Cost outputs ``y``: joint angles (rad) or tip position (m).
OUTPUTS = ("joints", "tip")
#: Constraint groups that may be softened.
SOFT_GROUPS = ("theta", "deflection", "modal_deflection", "deflection_rate")
#: Default tip-deflection bound of the predictions, as a fraction of each link's length.
DEFAULT_DEFLECTION_FRACTION = 0.05

from flexcontrol.mpc._checks import _pair_or_none, _positive, _range_or_none  # noqa: E402
from flexcontrol.mpc.settings import OSQPSettings  # noqa: E402,F401 (re-exported)
from flexcontrol.mpc.weights import MPCWeights, _stage_weight  # noqa: E402,F401 (re-exported)
from flexcontrol.mpc._reference import (_check_transition, _default_weights, _reference,  # noqa: E402
                                        _terminal_weight)


# ---------------------------------------------------------------------- value objects
@dataclass(frozen=True)
class MPCConstraints:
    """Constraints of the OCP.

    Parameters
    ----------
    torque : (float, float) or None
        ``|u_i| <= torque_i``, N m. Default (``"arm"``): the arm's ``limits.torque``.
    torque_rate : (float, float) or None
        ``|u_i,k - u_i,k-1| / dt <= torque_rate_i``, N m/s.
    theta1, theta2 : (float, float) or None
        Joint ranges (min, max), rad, imposed on the predicted states. Default (``"arm"``): the
        arm's finite joint ranges.
    deflection : (float, float) or None
        ``|w_i| <= deflection_i``: tip-deflection bounds of the links, m, on the predicted states.
    modal_deflection : (float, float), None or "model"
        ``max_x |phi_ij(x)| |delta_ij| <= modal_deflection_i`` for every assumed mode j of link
        i: the peak deflection each mode contributes along the link, m, on the predicted states.
        Default (``"model"``): :data:`DEFAULT_DEFLECTION_FRACTION` of each link's length, the
        region where the small-deflection design model holds (see the notes). It bounds the
        tip deflection too (by the number of modes times the bound).
    deflection_rate : (float, float) or None
        ``|dw_i/dt| <= deflection_rate_i``, m/s, on the predicted states.
    soft : tuple of str
        Groups from :data:`SOFT_GROUPS` relaxed by slacks ``s >= 0`` with cost
        ``penalty * s + penalty_quadratic * s^2`` (an exact penalty when ``penalty`` exceeds the
        constraint's multiplier). Default: the deflection bounds (always feasible, met exactly
        whenever they can be).
    penalty, penalty_quadratic : float
        Slack weights, per unit of violation (1/rad or 1/m) and its square, summed over the
        horizon.

    Notes
    -----
    Without a deflection bound an optimiser with large torques drives the prediction of the
    explicit (small-deflection) model to deflections of 10-15 % of the link length, where its
    mass matrix loses definiteness (preset arm: B(q) singular near 0.15 m = 0.3 L) and the
    prediction, not the arm, diverges. A bound on the tip deflection alone is not enough: two
    modes of opposite sign cancel at the tip while each deflects the link by 8 % of its length
    (seen with IPOPT on the preset arm), hence the bound on every mode's peak. 5 % of the length
    keeps the neglected terms of the Euler-Bernoulli kinematics (relative size (w/L)^2) at
    0.25 % and is a fifth of the simulator's validity limit (0.25 L).

    Examples
    --------
    >>> MPCConstraints(torque=0.2, deflection=(0.02, 0.02)).torque
    (0.2, 0.2)
    >>> from flexcontrol import Arm
    >>> MPCConstraints().resolved(Arm.from_preset()).modal_deflection
    (0.025, 0.025)
    """

    torque: Any = "arm"
    torque_rate: Any = None
    theta1: Any = "arm"
    theta2: Any = "arm"
    deflection: Any = None
    modal_deflection: Any = "model"
    deflection_rate: Any = None
    soft: tuple[str, ...] = ("deflection", "modal_deflection", "deflection_rate")
    penalty: float = 1e4
    penalty_quadratic: float = 1e2

    def __post_init__(self):
        if not (isinstance(self.torque, str) and self.torque == "arm"):
            object.__setattr__(self, "torque", _pair_or_none("constraints.torque", self.torque))
        object.__setattr__(self, "torque_rate", _pair_or_none("constraints.torque_rate", self.torque_rate))
        for nm in ("theta1", "theta2"):
            v = getattr(self, nm)
            if not (isinstance(v, str) and v == "arm"):
                object.__setattr__(self, nm, _range_or_none(f"constraints.{nm}", v))
        object.__setattr__(self, "deflection", _pair_or_none("constraints.deflection", self.deflection))
        if not (isinstance(self.modal_deflection, str) and self.modal_deflection == "model"):
            object.__setattr__(self, "modal_deflection",
                               _pair_or_none("constraints.modal_deflection", self.modal_deflection))
        object.__setattr__(self, "deflection_rate",
                           _pair_or_none("constraints.deflection_rate", self.deflection_rate))
        soft = (self.soft,) if isinstance(self.soft, str) else tuple(self.soft)
        for s in soft:
            if s not in SOFT_GROUPS:
                raise InputError("constraints.soft", s, f"is not a soft group (known: {', '.join(SOFT_GROUPS)})")
        object.__setattr__(self, "soft", soft)
        _positive("constraints.penalty", self.penalty)
        if not (isinstance(self.penalty_quadratic, (int, float)) and math.isfinite(self.penalty_quadratic)
                and self.penalty_quadratic >= 0):
            raise InputError("constraints.penalty_quadratic", self.penalty_quadratic, "must be a finite number >= 0")

    def resolved(self, arm: Arm) -> "MPCConstraints":
        """The constraints with ``"arm"`` and ``"model"`` defaults replaced by the arm's values."""
        lim = arm.parameters.limits
        out: dict[str, Any] = {}
        if isinstance(self.torque, str):
            out["torque"] = lim.torque
        for nm in ("theta1", "theta2"):
            if isinstance(getattr(self, nm), str):
                lo, hi = getattr(lim, nm)
                out[nm] = None if (math.isinf(lo) and math.isinf(hi)) else (lo, hi)
        if isinstance(self.modal_deflection, str):
            out["modal_deflection"] = tuple(float(DEFAULT_DEFLECTION_FRACTION * length) for length in arm.lengths)
        return replace(self, **out) if out else self

    def output_bounds(self) -> list[tuple[str, tuple, tuple, bool]]:
        """The state-output bound groups ``(name, lower (2,), upper (2,), soft)`` that are set.

        ``name`` is ``"theta"`` (joint angles, rad), ``"deflection"`` (tip deflections, m),
        ``"modal_deflection"`` (per link; m) or ``"deflection_rate"`` (m/s); unbounded sides are
        +-inf. See :meth:`MPCProblem.bound_matrix` for the rows of each group.
        """
        inf = math.inf
        out = []
        if self.theta1 is not None or self.theta2 is not None:
            r = [self.theta1 or (-inf, inf), self.theta2 or (-inf, inf)]
            out.append(("theta", (r[0][0], r[1][0]), (r[0][1], r[1][1]), "theta" in self.soft))
        for nm in ("deflection", "modal_deflection", "deflection_rate"):
            b = getattr(self, nm)
            if b is not None and not isinstance(b, str):
                out.append((nm, (-b[0], -b[1]), (b[0], b[1]), nm in self.soft))
        return out


def _ro(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class MPCProblem:
    """The optimal control problem shared by all MPC solvers (build with :meth:`create`).

    Attributes
    ----------
    arm : Arm
        The model.
    horizon : int
        Prediction horizon N, samples.
    rate : float
        Controller rate, Hz.
    output : str
        ``"joints"`` or ``"tip"`` (see :data:`OUTPUTS`).
    weights : MPCWeights
    constraints : MPCConstraints
        With the arm's defaults resolved.
    x_ref : ndarray, shape (M, 2 nq)
        Reference states at the samples ``t = k dt`` (the last one is held).
    u_ref : ndarray, shape (M, 2)
        Reference torques, N m.
    terminal : ndarray, shape (2 nq, 2 nq)
        Terminal weight P (discrete Riccati solution), 1/rad^2, 1/m^2, ...
    lqr_gain : ndarray, shape (2, 2 nq)
        The matching discrete LQR gain (used as the saturated fallback).
    transition : SetpointTransition or None
        Set-point motion (:mod:`flexcontrol.design.setpoint`): the joint reference moves from
        where the arm is at the controller's first sample to the target (see
        :meth:`reference_window`); None: the target from the start.
    """

    arm: Arm
    horizon: int
    rate: float
    output: str
    weights: MPCWeights
    constraints: MPCConstraints
    x_ref: np.ndarray
    u_ref: np.ndarray
    terminal: np.ndarray
    lqr_gain: np.ndarray
    terminal_time_constant: float | None = None
    transition: Any = None

    @classmethod
    def create(cls, arm: Arm, *, target=None, x_ref=None, u_ref=None, horizon: int = 30,
               rate: float = 100.0, output: str = "joints", weights: MPCWeights | None = None,
               constraints: MPCConstraints | None = None,
               terminal_time_constant: float | None = None, transition=None) -> "MPCProblem":
        """Validate and build an OCP.

        Parameters
        ----------
        arm : Arm
            The model.
        target : (float, float), optional
            Rest configuration (theta1, theta2) to reach, rad (default (0, 0)). Exclusive with
            ``x_ref``.
        x_ref : array_like, shape (M, 2 nq) or (2 nq,), optional
            Reference states sampled at ``rate`` from t = 0 (rad, m, rad/s, m/s).
        u_ref : array_like, shape (M, 2) or (2,), optional
            Reference torques at the same samples, N m (default: the target's holding torques,
            zero without gravity; under gravity it must be given with ``x_ref``).
        horizon : int
            Samples of prediction (> 0).
        rate : float
            Controller rate, Hz (> 0).
        output : {"joints", "tip"}
            Output whose error is weighted.
        weights : MPCWeights, optional
            Default (``output="joints"``): the default DLQR's weights at ``rate`` at the target or
            the middle of ``x_ref`` (:func:`~flexcontrol.mpc.defaults.lqr_defaults`). The generic
            ``MPCWeights()`` (``output="tip"``'s default) are a high-gain loop: at 100 Hz on the
            benchmark arm it leaves the model with one more mode per link at spectral radius 1.034.
        constraints : MPCConstraints, optional
        terminal_time_constant : float or None
            The terminal weight is the Riccati solution discounted by ``exp(-dt / tau)`` per
            sample (s; None: undiscounted). The undamped, barely controllable flexible modes make
            the undiscounted one ill-conditioned (~1e8), which slows first-order QP solvers; a
            discount over a few tenths of a second leaves the closed loop unchanged in practice.
        transition : SetpointTransition, optional
            Move the joint reference from the first sample's joint angles to ``target`` along
            this profile (with ``target`` only), as the linear designs do.

        Returns
        -------
        MPCProblem

        Raises
        ------
        InputError
            Malformed argument, reference outside the joint ranges, or no stabilising Riccati solution.

        Examples
        --------
        >>> from flexcontrol import Arm
        >>> ocp = MPCProblem.create(Arm.from_preset(), target=(0.2, 0.0), horizon=5)
        >>> ocp.x_ref.shape, ocp.terminal.shape
        ((1, 12), (12, 12))
        """
        if not isinstance(arm, Arm):
            raise InputError("arm", type(arm).__name__, "must be an Arm")
        horizon = _positive("horizon", horizon, integer=True)
        rate = _positive("rate", rate)
        if output not in OUTPUTS:
            raise InputError("output", output, f"must be one of {', '.join(OUTPUTS)}")
        constraints = MPCConstraints() if constraints is None else constraints
        if not isinstance(constraints, MPCConstraints):
            raise InputError("constraints", type(constraints).__name__, "must be an MPCConstraints")
        constraints = constraints.resolved(arm)
        X, Ur = _reference(arm, target, x_ref, u_ref, constraints.torque)
        weights = _check_weights(_default_weights(arm, X, rate, output, weights), arm.nq)
        if terminal_time_constant is not None:
            terminal_time_constant = _positive("terminal_time_constant", terminal_time_constant)
        _check_transition(transition, x_ref is not None or u_ref is not None)
        P, K = _terminal_weight(arm, X[-1], Ur[-1], rate, output, weights, terminal_time_constant)
        return cls(arm=arm, horizon=horizon, rate=rate, output=output, weights=weights, constraints=constraints,
                   x_ref=_ro(X), u_ref=_ro(Ur), terminal=_ro(P), lqr_gain=_ro(K),
                   terminal_time_constant=terminal_time_constant, transition=transition)

    # ------------------------------------------------------------------ derived quantities
    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate

    @property
    def nx(self) -> int:
        return 2 * self.arm.nq

    @property
    def cost_weight(self) -> np.ndarray:
        """W = blkdiag(Q_output, diag(Q_deflection), diag(Q_rates)) of the cost outputs z."""
        return _stage_weight(self.weights)

    def transition_start(self, k: int, theta) -> tuple | None:
        """Start ``(k0, theta0, duration)`` of the transition from joint angles ``theta`` (rad) at
        sample ``k`` (None without a transition); pass it to :meth:`reference_window`."""
        if self.transition is None:
            return None
        th0 = np.array(theta, dtype=float)[:2]
        return int(k), th0, float(self.transition.duration_for(self.x_ref[-1, :2] - th0))

    def reference_window(self, k: int, n: int, start: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Reference states (n + 1) and torques (n) from sample ``k`` on, the last one held.

        With a transition ``start`` (:meth:`transition_start`) the joint angles of the reference
        follow ``theta0 + (theta_target - theta0) f((j - k0) dt)`` at samples ``j``, ``f`` the
        transition's fraction (rates and deflections as in the target).
        """
        if start is not None and self.transition is not None:
            k0, th0, T = start
            tr = self.transition
            f = tr.fraction((np.arange(k, k + n + 1) - k0) * self.dt, T,
                            None if tr.delay_table is None else float(th0[1]))
            X = np.repeat(self.x_ref[-1:], n + 1, axis=0)
            X[:, :2] = th0 + np.outer(f, self.x_ref[-1, :2] - th0)
            return X, np.repeat(self.u_ref[-1:], n, axis=0)
        M = self.x_ref.shape[0]
        ix = np.minimum(np.arange(k, k + n + 1), M - 1)
        return self.x_ref[ix], self.u_ref[np.minimum(ix[:-1], M - 1)]

    def deflection_matrix(self) -> np.ndarray:
        """Map from x to the tip deflections (w1, w2), m, shape (2, 2 nq)."""
        arm = self.arm
        n1 = arm.modes[0].n
        Cw = np.zeros((2, self.nx))
        Cw[0, 2:2 + n1] = arm.modes[0].phi_e
        Cw[1, 2 + n1:arm.nq] = arm.modes[1].phi_e
        return Cw

    def bound_matrix(self, name: str) -> np.ndarray:
        """Map from x to a bounded output group of :meth:`MPCConstraints.output_bounds`, (m, 2 nq).

        Two rows (one per link) for all groups but ``"modal_deflection"``, which has one row per
        assumed mode (peak of the mode shape along the link times the modal coordinate).
        """
        if name == "theta":
            return np.eye(self.nx)[:2].copy()
        if name == "modal_deflection":
            return self.modal_peak_matrix()
        Cw = self.deflection_matrix()
        if name == "deflection":
            return Cw
        if name == "deflection_rate":
            return np.roll(Cw, self.arm.nq, axis=1)
        raise InputError("name", name, f"is not a bound group (known: {', '.join(SOFT_GROUPS)})")

    def modal_peak_matrix(self) -> np.ndarray:
        """Map from x to each mode's peak deflection along its link, m, shape (nq - 2, 2 nq)."""
        arm = self.arm
        C = np.zeros((arm.nq - 2, self.nx))
        j = 0
        for m in arm.modes:
            x = np.linspace(0.0, m.length, 401)
            peak = np.max(np.abs(np.asarray(m.shape(x)).reshape(m.n, -1)), axis=1)
            C[j:j + m.n, 2 + j:2 + j + m.n] = np.diag(peak)
            j += m.n
        return C

    def bound_limits(self, name: str, lo, hi) -> tuple[np.ndarray, np.ndarray]:
        """Per-row lower and upper bounds of a group from its per-link (or per-joint) values."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        if name != "modal_deflection":
            return lo, hi
        link = np.repeat([0, 1], [m.n for m in self.arm.modes])
        return lo[link], hi[link]

    def cost_outputs(self, X: np.ndarray) -> np.ndarray:
        """z(x) = (y, delta, qd) for states X, shape (n, 2 nq) -> (n, 2 nq)."""
        X = np.atleast_2d(X)
        nq = self.arm.nq
        y = X[:, :2] if self.output == "joints" else self.arm.tip_position(X[:, :nq])
        return np.hstack([y, X[:, 2:]])

    def stage_costs(self, X, U, U_prev, k0: int = 0) -> np.ndarray:
        """Stage costs ``dt * l(x_k, u_k)`` for states X (n, 2 nq), torques U (n, 2) from sample k0."""
        X, U = np.atleast_2d(X), np.atleast_2d(U)
        n = X.shape[0]
        Xr, Ur = self.reference_window(k0, n)
        e = self.cost_outputs(X) - self.cost_outputs(Xr[:n])
        W = self.cost_weight
        du = np.diff(np.vstack([np.asarray(U_prev, dtype=float).reshape(1, 2), U]), axis=0) * self.rate
        eu = U - Ur[:n]
        return self.dt * (np.einsum("ij,jk,ik->i", e, W, e) + np.einsum("ij,jk,ik->i", eu, self.weights.torque, eu)
                          + np.einsum("ij,jk,ik->i", du, self.weights.torque_rate, du))

    def check_start(self, x0) -> None:
        """Raise :class:`InputError` if the hard state constraints cannot hold from ``x0``.

        The joint ranges and deflection bounds are imposed from the first predicted state on;
        a start state outside a hard bound (or a start state that is not finite) cannot be
        repaired by any torque within one sample, so it is reported here.

        Examples
        --------
        >>> from flexcontrol import Arm
        >>> ocp = MPCProblem.create(Arm.from_preset(), horizon=5,
        ...                         constraints=MPCConstraints(theta1=(-0.1, 0.1)))
        >>> ocp.check_start([0.3] + [0.0] * 11)
        Traceback (most recent call last):
        ...
        flexcontrol.errors.InputError: x0[theta1] must lie in the hard joint range [-0.1, 0.1] rad (got 0.3)
        """
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape != (self.nx,) or not np.all(np.isfinite(x0)):
            raise InputError("x0", x0.tolist(), f"must be {self.nx} finite numbers")
        units = {"theta": "rad", "deflection": "m", "deflection_rate": "m/s"}
        for name, lo, hi, soft in self.constraints.output_bounds():
            if soft:
                continue
            v = self.bound_matrix(name) @ x0
            low, high = self.bound_limits(name, lo, hi)
            for i in range(len(v)):
                if not low[i] <= v[i] <= high[i]:
                    label = ("theta1", "theta2")[i] if name == "theta" else f"{name}{i + 1}"
                    what = "joint" if name == "theta" else name.replace("_", " ")
                    raise InputError(f"x0[{label}]", float(v[i]),
                                     f"must lie in the hard {what} range [{low[i]:g}, {high[i]:g}] {units[name]}")


def _check_weights(weights, nq) -> MPCWeights:
    """The weights with scalar deflection and rate weights expanded to the arm's coordinates."""
    weights = MPCWeights() if weights is None else weights
    if not isinstance(weights, MPCWeights):
        raise InputError("weights", type(weights).__name__, "must be an MPCWeights")
    if weights.state is not None and weights.state.shape != (2 * nq, 2 * nq):
        raise InputError("weights.state", weights.state.shape, f"must be a {2 * nq} x {2 * nq} matrix for this arm")
    for nm, n in (("deflection", nq - 2), ("rates", nq)):
        v = getattr(weights, nm)
        if v.shape == (1,):
            weights = replace(weights, **{nm: np.full(n, v[0])})
        elif v.shape != (n,):
            raise InputError(f"weights.{nm}", v.tolist(), f"must be one or {n} weights")
    return weights
