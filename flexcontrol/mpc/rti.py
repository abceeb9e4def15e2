"""The real-time iteration (RTI) of nonlinear MPC: one Gauss-Newton SQP step per sample, split
into a preparation phase between samples and a short feedback phase.

Per sample ``k``:

* **preparation** (after the torque of sample ``k - 1`` is out, before the state of sample ``k``
  is known): shift the previous plan by one sample (primal and dual), linearise the RK4
  shooting map along it with CasADi's exact Jacobians (one mapped function), condense the
  Gauss-Newton QP (:class:`~flexcontrol.mpc.condensed.CondensedQP`: dense Hessian in the
  torques, regularised) and load it into OSQP, which factorises the KKT system; the parts of
  the linear term and of the bounds that do not depend on the state are computed too;
* **feedback** (state in, torque out): the start deviation ``dx0 = x - xbar_0`` enters the
  linear term and the bounds through two matrix-vector products, and OSQP solves the prepared
  QP warm-started from the shifted previous primal and dual solution.

The feedback-phase latency is recorded separately from the whole step
(:class:`~flexcontrol.mpc.metrics.MPCStatistics` ``feedback_time``).
"""

from __future__ import annotations

import numpy as np

from flexcontrol.mpc.base import rk4_step_function
from flexcontrol.mpc.shooting_batch import rk4_batch
from flexcontrol.mpc.problem import MPCProblem, OSQPSettings

__all__ = ["RealTimeIteration"]


class RealTimeIteration:
    """Preparation and feedback phases of the RTI for one :class:`MPCProblem`.

    Parameters
    ----------
    problem : MPCProblem
    rk4_steps : int
        RK4 steps per sample in the shooting map.
    settings : OSQPSettings
    regularisation : float
        Relative diagonal regularisation of the Gauss-Newton Hessian.
    """

    def __init__(self, problem: MPCProblem, *, rk4_steps: int, settings: OSQPSettings, regularisation: float,
                 qp_solver: str = "auto"):
        from flexcontrol.mpc.linear import condensed_qp

        p = problem
        self.problem = p
        self._rk4_steps = rk4_steps
        self._F = self._Fmap = None
        self._batch = rk4_batch(p.arm, p.dt, rk4_steps)      # the same map in one compiled call (None: Fmap)
        self.qp = condensed_qp(p, qp_solver=qp_solver, settings=settings, regularisation=regularisation)
        self._tipjac = p.arm.casadi_function("tip_jacobian").map(p.horizon) if p.output == "tip" else None
        #: ``window(k, n) -> (Xr, Ur, zref)``: the reference from sample ``k`` (the controller's,
        #: which may move a set-point; default the problem's fixed reference).
        self.window = self._fixed_window
        self._zref_all = p.cost_outputs(p.x_ref)
        self.reset()

    @property
    def F(self):
        """The RK4 step with its Jacobians as a CasADi function (compiled on first use: only
        without the batch library, whose results agree to round-off, is it needed)."""
        if self._F is None:
            p = self.problem
            self._F = rk4_step_function(p.arm, p.dt, self._rk4_steps, compiled=True)
        return self._F

    @property
    def Fmap(self):
        """:attr:`F` mapped over the horizon."""
        if self._Fmap is None:
            self._Fmap = self.F.map(self.problem.horizon)
        return self._Fmap

    def _fixed_window(self, k, n):
        p = self.problem
        Xr, Ur = p.reference_window(k, n)
        return Xr, Ur, self._zref_all[np.minimum(np.arange(k, k + n), p.x_ref.shape[0] - 1)]

    def reset(self) -> None:
        """Forget the linearisation trajectory and the warm start."""
        self.Xg = self.Ug = None
        self.k_prepared = None
        self._z = self._y = None
        self._warm = (None, None)

    # ------------------------------------------------------------------ preparation
    def initial_guess(self, k, x) -> None:
        """The linearisation trajectory of a cold start: the state held, the reference torques."""
        N = self.problem.horizon
        _, Ur, _ = self.window(k, N)
        self.Xg = np.repeat(np.asarray(x, float)[None], N + 1, axis=0)
        self.Ug = np.array(Ur, dtype=float)
        self._warm = (None, None)

    def shift(self, X, U, z=None, y=None) -> None:
        """Move the plan ``(X (N + 1, nx), U (N, nu))`` one sample on: the next linearisation
        trajectory (last torque held, last state simulated on) and the shifted primal/dual."""
        if self._batch is not None:
            xN = self._batch(np.asarray(X[-1:], float), np.asarray(U[-1:], float), jacobians=False)[0]
        else:
            xN = np.asarray(self.F(X[-1], U[-1])[0]).ravel()
        self.Xg = np.vstack([X[1:], xN[None]])
        self.Ug = np.vstack([U[1:], U[-1:]])
        if z is not None:
            self._z, self._y = z, y
        self._warm = (None, None) if self._z is None else self.qp.shift(self._z, self._y, 1)

    def prepare(self, k, u_prev) -> bool:
        """Linearise, condense and factorise along the current trajectory for sample ``k``.

        Returns False (nothing loaded) if the linearisation is not finite.
        """
        p = self.problem
        N, nx, nq = p.horizon, p.nx, p.arm.nq
        Xg, Ug = self.Xg, self.Ug
        if self._batch is not None:
            xn, A, B = self._batch(Xg[:-1], Ug)
            xn = xn.T
        else:
            xn, A, B = (np.asarray(v) for v in self.Fmap(Xg[:-1].T, Ug.T))
            A = A.reshape(nx, N, nx).transpose(1, 0, 2)
            B = B.reshape(nx, N, 2).transpose(1, 0, 2)
        r = xn.T - Xg[1:]
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(r))):
            self.k_prepared = None
            return False
        Cz = np.broadcast_to(np.eye(nx), (N, nx, nx))
        if self._tipjac is not None:
            Cz = Cz.copy()
            Cz[:, :2, :] = 0.0
            Cz[:, :2, :nq] = np.asarray(self._tipjac(Xg[:-1, :nq].T)).reshape(2, N, nq).transpose(1, 0, 2)
        self.qp.set_model(A, B, Cz, Xg, Ug, p.cost_outputs(Xg[:-1]), r)
        Xr, Ur, zref = self.window(k, N)
        self.qp.prepare(u_prev, zref, Xr, Ur)
        self.k_prepared = k
        return True

    # ------------------------------------------------------------------ feedback
    def feedback(self, x):
        """Solve the prepared QP for state ``x``: ``(ok, result, X, U)`` (plan None on failure)."""
        dx0 = np.asarray(x, float) - self.Xg[0]
        wx, wy = self._warm
        if wx is None and self.qp.setup_count:
            wx, wy = np.zeros(self.qp.nvar), np.zeros(self.qp.nrows)
        res = self.qp.feedback(dx0, wx, wy)
        if not self.qp.accepted(res):
            return False, res, None, None
        X, U = self.qp.split(res.x, dx0)
        self._z, self._y = np.array(res.x, copy=True), np.array(res.y, copy=True)
        return True, res, X, U
