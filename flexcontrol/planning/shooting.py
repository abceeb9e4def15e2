"""The arm under held torques on a fixed grid, with exact step sensitivities, for the planners.

One RK4 step of ``dt`` (``substeps`` classical Runge-Kutta steps, torque held) maps
``(x_k, u_k)`` to ``x_{k+1}``. Rather than differentiating an unrolled step symbolically (a large
expression that takes a minute to compile), small functions of the model are compiled once
per parameter set through the package's compile-and-load path and cached by their source hash:

* inverse-dynamics terms ``B(q)``, ``h(q, qd)`` and the Jacobians of ``B(q) a + h(q, qd)`` with
  respect to ``q`` and ``qd`` (at a given acceleration ``a``); under gravity or joint friction
  ``h`` includes them (``h = h_inertial + g(q) + f(qd)``, :mod:`flexcontrol.model.loads`), so
  the step Jacobians stay exact;
* the tip position and its Jacobian;
* one classical RK4 step on the compiled forward dynamics (a call of its code, not a copy), so
  that a rollout costs one call per RK4 step instead of four: the same arithmetic as the numpy
  stages it replaces, bit for bit.

The forward dynamics ``B qdd = Q u - h - K q - D qd`` is solved in numpy (batched), and the
exact Jacobian of a step follows by the chain rule through the RK4 stages:
``d qdd / dq = -B^-1 (d(B a + h)/dq |_(a = qdd) + K)``, ``d qdd / dqd = -B^-1 (dh/dqd + D)``,
``d qdd / du = B^-1 Q``. Every stage of every step is evaluated in one batched call.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm
>>> arm = Arm.from_preset()
>>> dm = discrete_model(arm, 1e-3, 2)
>>> x = arm.rest_state([0.3, 1.2])
>>> X, _ = dm.rollout(x[None, :], np.zeros((1, 4, 2)))
>>> float(np.max(np.abs(X[0, -1] - x))) < 1e-12
True
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

__all__ = ["DiscreteModel", "discrete_model", "model_key"]

_CACHE: dict = {}


def model_key(arm) -> str:
    """Hash of the arm's parameters and model kind (the key of compiled planning functions)."""
    text = repr(arm.parameters) + "|" + str(getattr(arm, "model", "explicit"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class _Evaluator:
    """Batched model terms for the planner: compiled through ctypes when a C compiler is available
    (:class:`flexcontrol.model.compiled.CompiledModel`), else CasADi's virtual machine."""

    def __init__(self, arm, key: str):
        import casadi as ca

        nq = self.nq = arm.nq
        q, qd, a, u = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("a", nq), ca.SX.sym("u", 2)
        B = arm.casadi_function("mass_matrix")(q)
        h = arm.casadi_function("bias_forces")(q, qd)
        if not arm.ideal_loads:     # gravity and friction: the generalised forces the ODE adds, moved left
            h = h - arm._loads(q, qd)
        r = B @ a + h
        tip = arm.casadi_function("tip_position")(q)
        idj = ca.vertcat(ca.vec(B), h, ca.vec(ca.jacobian(r, q)), ca.vec(ca.jacobian(h, qd)))
        fns = {"fd": ca.Function("fd", [q, qd, u], [arm.casadi_function("forward_dynamics")(q, qd, u)]),
               "idj": ca.Function("idj", [q, qd, a], [idj]),
               "tip": ca.Function("tip", [q], [ca.vertcat(tip, ca.vec(ca.jacobian(tip, q)))])}
        self.native = None
        try:
            from flexcontrol.model.compiled import CompiledModel
            from flexcontrol.model.native import compiler_available

            if compiler_available() is not None:
                self.native = CompiledModel(f"fc_plan_{key}", {**fns, "rk4": nq})
        except (ImportError, OSError):
            self.native = None
        self.fns, self._maps = fns, {}

    def _call(self, name, *arrays):
        if self.native is not None:
            return self.native.batch(name, *arrays)
        n = arrays[0].shape[0]
        f = self._maps.get((name, n))
        if f is None:
            f = self._maps[(name, n)] = self.fns[name].map(n)
        return np.asarray(f(*[np.asarray(a, dtype=float).T for a in arrays])).T

    def fd(self, q, qd, u):
        """Joint accelerations (n, nq)."""
        return self._call("fd", q, qd, u)

    def rk4(self, x, u, h: float):
        """One RK4 step of ``h`` s from states ``x`` (n, nx) under held ``u`` (n, 2) in one compiled
        call: ``(x_next (n, nx), inner stage points (n, 3, nx))``."""
        n, nx = x.shape
        out = self.native.batch("rk4", x, u, np.full((n, 1), float(h)))
        return out[:, :nx], out[:, nx:].reshape(n, 3, nx)

    def idj(self, q, qd, a):
        """B (n, nq, nq), h (n, nq), d(B a + h)/dq and dh/dqd (n, nq, nq)."""
        nq, n = self.nq, len(q)
        out = self._call("idj", q, qd, a)
        m = nq * nq

        def mat(k):  # column-major blocks
            return out[:, k:k + m].reshape(n, nq, nq).transpose(0, 2, 1)
        return mat(0), out[:, m:m + nq], mat(m + nq), mat(2 * m + nq)

    def tip(self, q):
        """Tip positions (n, 2) and Jacobians (n, 2, nq)."""
        n, nq = len(q), self.nq
        out = self._call("tip", q)
        return out[:, :2], out[:, 2:].reshape(n, nq, 2).transpose(0, 2, 1)


def _functions(arm):
    """The planner's model evaluator for ``arm``, cached by model hash."""
    key = model_key(arm)
    if key not in _CACHE:
        _CACHE[key] = _Evaluator(arm, key)
    return _CACHE[key]


@dataclass(frozen=True, eq=False)
class DiscreteModel:
    """Held-torque RK4 steps of an arm, batched over trajectories (see the module docstring).

    Attributes
    ----------
    nq : int
        Coordinates.
    dt : float
        Hold period, s.
    substeps : int
        RK4 steps per hold period.
    """

    nq: int
    dt: float
    substeps: int
    K: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    ev: object

    def _accel(self, X, U):
        nq = self.nq
        return np.hstack([X[:, nq:], self.ev.fd(X[:, :nq], X[:, nq:], U)])

    def rollout(self, X0, U):
        """States of trajectories from ``X0`` (m, nx) under held torques ``U`` (m, L, 2).

        Returns
        -------
        (ndarray (m, L + 1, nx), ndarray (m, L, stages, nx))
            The states at the samples and the RK4 stage points of every step (for :meth:`jacobians`).
        """
        m, L = U.shape[:2]
        nx = 2 * self.nq
        h = self.dt / self.substeps
        X = np.empty((m, L + 1, nx))
        S = np.empty((m, L, 4 * self.substeps, nx))
        X[:, 0] = X0
        compiled = self.ev.native is not None
        for j in range(L):
            x, u = X[:, j], U[:, j]
            for s in range(self.substeps):
                S[:, j, 4 * s] = x
                if compiled:      # the same arithmetic in one call (the loop below, in C)
                    x, S[:, j, 4 * s + 1:4 * s + 4] = self.ev.rk4(x, u, h)
                    continue
                k1 = self._accel(x, u)
                S[:, j, 4 * s + 1] = x + 0.5 * h * k1
                k2 = self._accel(S[:, j, 4 * s + 1], u)
                S[:, j, 4 * s + 2] = x + 0.5 * h * k2
                k3 = self._accel(S[:, j, 4 * s + 2], u)
                S[:, j, 4 * s + 3] = x + h * k3
                k4 = self._accel(S[:, j, 4 * s + 3], u)
                x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            X[:, j + 1] = x
        return X, S

    def _stage_jacobians(self, P, U):
        """Continuous Jacobians (A, Bu) of the ODE at points ``P`` (N, nx) under ``U`` (N, 2)."""
        nq, n = self.nq, len(P)
        q, qd = P[:, :nq], P[:, nq:]
        qdd = self.ev.fd(q, qd, U)
        B, _, Jq, Jqd = self.ev.idj(q, qd, qdd)
        Jq, Jqd = Jq + self.K, Jqd + self.D
        rhs = np.concatenate([-Jq, -Jqd, np.broadcast_to(self.Q, (n, nq, 2))], axis=2)
        sol = np.linalg.solve(B, rhs)
        A = np.zeros((n, 2 * nq, 2 * nq))
        A[:, :nq, nq:] = np.eye(nq)
        A[:, nq:] = sol[:, :, :2 * nq]
        Bu = np.zeros((n, 2 * nq, 2))
        Bu[:, nq:] = sol[:, :, 2 * nq:]
        return A, Bu

    def jacobians(self, S, U):
        """Exact step Jacobians ``d x_{k+1} / d x_k`` (N, nx, nx) and ``d x_{k+1} / d u_k`` (N, nx, 2)
        from the stage points ``S`` (N, stages, nx) of :meth:`rollout` and torques ``U`` (N, 2)."""
        n, ns, nx = S.shape
        A, Bu = self._stage_jacobians(S.reshape(n * ns, nx), np.repeat(U, ns, axis=0))
        A, Bu = A.reshape(n, ns, nx, nx), Bu.reshape(n, ns, nx, 2)
        h = self.dt / self.substeps
        D = np.zeros((n, nx, nx + 2))
        D[:, :, :nx] = np.eye(nx)
        for s in range(self.substeps):
            G, base = [], D
            for i, c in enumerate((0.5 * h, 0.5 * h, h, None)):
                Gi = A[:, 4 * s + i] @ D
                Gi[:, :, nx:] += Bu[:, 4 * s + i]
                G.append(Gi)
                if c is not None:
                    D = base + c * Gi
            D = base + h / 6.0 * (G[0] + 2 * G[1] + 2 * G[2] + G[3])
        return D[:, :, :nx], D[:, :, nx:]

    def tip(self, Q):
        """Tip positions (N, 2) and Jacobians (N, 2, nq) at coordinates ``Q`` (N, nq)."""
        return self.ev.tip(Q)


def discrete_model(arm, dt: float, substeps: int) -> DiscreteModel:
    """The held-torque RK4 model of ``arm`` with period ``dt`` s and ``substeps`` steps."""
    return DiscreteModel(nq=arm.nq, dt=float(dt), substeps=int(substeps), K=np.asarray(arm.stiffness_matrix),
                         D=np.asarray(arm.damping_matrix), Q=np.asarray(arm.input_matrix), ev=_functions(arm))
