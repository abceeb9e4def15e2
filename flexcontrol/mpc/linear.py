"""Linear MPC of the flexible arm: a QP built once, updated per sample (DAQP or OSQP).

Two formulations of the same QP (:data:`FORMULATIONS`), both set up once and warm-started. The
condensed QP is solved by DAQP's dual active set (:mod:`flexcontrol.mpc.dense`; exact, and with
the default deflection bounds active OSQP needs hundreds of iterations) or by OSQP
(:mod:`flexcontrol.mpc.condensed`); the sparse one by OSQP (:mod:`flexcontrol.mpc.sparse`).

**condensed** (default for ``mode="fixed"``). The states are eliminated with the prediction
``dX = Phi dx0 + Gamma dU`` of the fixed linearisation; the decision variables are the ``2 N``
torques only (plus the slacks of soft bounds). ``H = Gamma' Qbar Gamma + Rbar + D' Sbar D``
(dense ``2N x 2N``) and the constraint matrix are built once; per sample only the linear term
(from ``dx0``, the references and the previous torque) and the bounds change. Torque bounds are
identity rows, torque-rate rows are bidiagonal, joint-range and deflection rows (dense rows of
``Gamma``) exist only when those constraints are set. Primal and dual are warm-started from the
previous solution shifted by one sample, row group by row group.

**sparse** (the only one for ``mode="ltv"``). All variables ``(dx_0..dx_N, du_0..du_(N-1),
slacks)`` are kept, in deviations from a linearisation trajectory (a fixed operating point, the
reference for the linear time-varying variant, or the previous plan in the nonlinear real-time
iteration)::

    dx_0 = x - xbar_0,   dx_(k+1) = A_k dx_k + B_k du_k + r_k,   r_k = Phi(xbar_k, ubar_k) - xbar_(k+1)

The sparsity pattern is fixed when the controller is built; every sample only ``q, l, u`` (and,
for time-varying models, the values ``Px``, ``Ax``) are updated. States are scaled by the
Cholesky factor of the terminal weight (see :class:`~flexcontrol.mpc.sparse.StructuredQP`).

Why condensed is the default (figures measured with OSQP, before DAQP). Measured on the benchmark (``benchmarks/bench_mpc.py``: preset arm,
(0, 0) -> (0.5, 0.5) rad, ``|u| <= (0.3, 0.15)`` N m, N = 50, 100 Hz, OSQP 1.1, 2 cores; best of
repeated runs): the sparse QP (712 variables, 712 rows, dense 12 x 12 dynamics blocks) takes about
55 us per OSQP iteration and 65 (median) to 400 (saturated transient) iterations, i.e. a
median step of 1.4-3 ms and p99 of 6-17 ms. The condensed QP has a 100 x 100 dense Hessian and
100 identity rows (about 20 us per iteration) and needs about 25 (median) and at most 90
iterations: median 0.6-0.8 ms, p99 1.7-2.5 ms, the same closed-loop cost and no limit violation.
At 200 Hz it needs about 55 (median) and 130 iterations: median 1.2 ms, p99 2.6 ms (sparse:
2.1 ms and 9 ms).
Its Hessian is ill-conditioned (cond ~8e5 at 100 Hz, ~2e5 at 200 Hz) but OSQP's Ruiz
equilibration copes with that, since the torque rows stay simple boxes.

Options tried and not kept:

* a pre-stabilised prediction ``du = -K dx + v`` (``K`` the problem's LQR gain) optimising
  ``v``: the Hessian becomes well conditioned (cond ~1e3), but the torque bounds turn into dense
  lower-triangular rows ``Psi dx0 + Lambda v`` and OSQP needs about 8x more iterations
  (190 median, 2300 at most): median 5 ms. (Removed.)
* OSQP settings: the duality-gap termination test of OSQP 1.x (``check_dualgap``) is switched
  off for the condensed QP (the primal and dual residual tests with ``eps_abs``/``eps_rel`` still
  decide): 25 instead of 30 median iterations. ``rho`` 0.01 or 1, a shorter adaptive-rho interval,
  fixed rho, more scaling passes or ``check_termination`` 1 or 10 did not help at 100 Hz
  (``check_termination=1`` doubles the time per iteration). Looser tolerances
  (``eps = 1e-3``) halve the step time but are the user's choice (:class:`OSQPSettings`).
* warm starts: shifting the dual with the primal matters most: 25 median iterations, against
  90 with the unshifted previous dual, 80 with a zero dual and 120 without warm start.
* LTV condensing: ``Gamma`` and ``H`` would change every sample (a dense re-factorisation per
  step), so ``mode="ltv"`` stays sparse.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm, simulate
>>> from flexcontrol.mpc.problem import MPCProblem, MPCConstraints
>>> arm = Arm.from_preset()
>>> ocp = MPCProblem.create(arm, target=(0.2, 0.1), horizon=10, rate=100.0,
...                         constraints=MPCConstraints(torque=(0.5, 0.5)))
>>> mpc = LinearMPC(ocp)
>>> tr = simulate(arm, np.zeros(6), duration=0.2, controller=mpc, rate=100.0)
>>> bool(np.all(np.abs(tr.u) <= 0.5)), mpc.setup_count
(True, 1)
"""

from __future__ import annotations

import time

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.mpc.base import MPCBase, rk4_step_function
from flexcontrol.mpc.condensed import CondensedQP
from flexcontrol.mpc.dense import DenseQP
from flexcontrol.mpc.problem import MPCProblem, OSQPSettings
from flexcontrol.mpc.sparse import StructuredQP

__all__ = ["LinearMPC", "MODES", "FORMULATIONS", "QP_SOLVERS", "rk4_step_function", "condensed_qp"]


def condensed_qp(problem, *, qp_solver: str, settings: OSQPSettings, regularisation: float = 1e-9):
    """The condensed QP object for ``qp_solver`` (see :data:`QP_SOLVERS`)."""
    if qp_solver == "auto":
        import importlib.util

        qp_solver = "daqp" if importlib.util.find_spec("daqp") is not None else "osqp"
    if qp_solver not in QP_SOLVERS:
        raise InputError("qp_solver", qp_solver, f"must be one of auto, {', '.join(QP_SOLVERS)}")
    cls = DenseQP if qp_solver == "daqp" else CondensedQP
    return cls(problem, settings=settings, extra_settings=_CONDENSED_OSQP, regularisation=regularisation)

#: Linearisations of :class:`LinearMPC`.
MODES = ("fixed", "ltv")
#: QP formulations of :class:`LinearMPC`.
FORMULATIONS = ("condensed", "sparse")
#: Solvers of the condensed QP: DAQP (dual active set, exact; the default) or OSQP.
QP_SOLVERS = ("daqp", "osqp")
#: OSQP settings of the condensed QP beyond :class:`OSQPSettings`.
_CONDENSED_OSQP = {"check_dualgap": False}


class LinearMPC(MPCBase):
    """Linear MPC on OSQP (condensed or sparse QP, built once, warm-started).

    Parameters
    ----------
    problem : MPCProblem
        The OCP (weights, constraints, reference, horizon, rate).
    mode : {"fixed", "ltv"}
        ``"fixed"``: one ZOH linearisation at ``theta`` (default: the final reference
        configuration at rest; under gravity its deflected equilibrium, the torques
        predicted as deviations from its holding torques); ``"ltv"``: a ZOH linearisation at every reference sample
        ``(x_ref[k], u_ref[k])`` (computed once here), with the one-step defects of the
        reference under the nonlinear model in the dynamics constraints.
    theta : (float, float), optional
        Linearisation configuration for ``"fixed"``, rad.
    settings : OSQPSettings, optional
        Solver settings (real-time defaults).
    warm_start : bool
        Warm-start each QP from the shifted previous solution (else from zero).
    formulation : {"condensed", "sparse"} or None
        QP formulation (see the module notes). None: the faster one for ``mode``, ``"condensed"``
        for ``"fixed"`` and ``"sparse"`` for ``"ltv"`` (the only one there). The formulation used
        is the attribute ``formulation``.
    qp_solver : {"auto", "daqp", "osqp"}
        Solver of the condensed QP (:data:`QP_SOLVERS`): DAQP's dual active set (exact, fast
        with active deflection bounds; ``"auto"`` where it is installed) or OSQP (ADMM;
        ``settings`` apply). The sparse QP is always solved by OSQP.

    Notes
    -----
    Torques returned are clipped to the torque limits (the QP meets them to OSQP's tolerance);
    if a QP fails, the shifted previous plan (or, beyond it, the saturated LQR) is applied and
    ``fallback`` is set in the statistics. Both formulations solve the same QP; the objective in
    the statistics is OSQP's, without the terms constant in the decision variables, so it
    differs between them by a constant.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> from flexcontrol.mpc.problem import MPCProblem
    >>> mpc = LinearMPC(MPCProblem.create(Arm.from_preset(), target=(0.1, 0.0), horizon=5))
    >>> u = mpc(0.0, np.zeros(12))
    >>> u.shape, bool(u[0] > 0), mpc.statistics().status.tolist()
    ((2,), True, ['solved'])
    """

    def __init__(self, problem: MPCProblem, *, mode: str = "fixed", theta=None,
                 settings: OSQPSettings | None = None, warm_start: bool = True,
                 formulation: str | None = None, qp_solver: str = "auto"):
        self._init_common(problem)
        if mode not in MODES:
            raise InputError("mode", mode, f"must be one of {', '.join(MODES)}")
        if formulation is None:
            formulation = "condensed" if mode == "fixed" else "sparse"
        if formulation not in FORMULATIONS:
            raise InputError("formulation", formulation, f"must be one of {', '.join(FORMULATIONS)}")
        if formulation == "condensed" and mode != "fixed":
            raise InputError("formulation", formulation, "applies to mode='fixed' only (use 'sparse' for 'ltv')")
        if theta is not None and mode != "fixed":
            raise InputError("theta", theta, "applies to mode='fixed' only")
        settings = OSQPSettings() if settings is None else settings
        if not isinstance(settings, OSQPSettings):
            raise InputError("settings", type(settings).__name__, "must be an OSQPSettings")
        if not isinstance(warm_start, bool):
            raise InputError("warm_start", warm_start, "must be True or False")
        self.formulation, self.mode, self.settings, self.warm = formulation, mode, settings, warm_start
        p = problem
        cz_mask = self._linearise_fixed(theta) if mode == "fixed" else self._linearise_reference()
        if formulation == "condensed":
            N = p.horizon
            self._qp = condensed_qp(p, qp_solver=qp_solver, settings=settings)
            xbar = np.repeat(self._xlin[None], N + 1, axis=0)
            self._qp.set_model(self._A, self._B, self._Cz, xbar, np.repeat(self._ulin[None], N, axis=0),
                               np.repeat(self._zbar[None], N, axis=0))
        else:
            self._qp = StructuredQP(p, cz_mask, settings=settings, varying=(mode == "ltv"))
        self.reset()

    def _cz(self, C):
        return np.vstack([C, np.eye(self.problem.nx)[2:]])

    def _linearise_fixed(self, theta):
        from flexcontrol.linear.system import check_configuration, linearize_matrices

        p = self.problem
        th = check_configuration(p.arm, theta) if theta is not None else p.x_ref[-1, :2]
        lm = linearize_matrices(p.arm, th, dt=p.dt, outputs=(p.output,))
        self._lin = lm
        Cz = self._cz(lm.C)
        self._A = np.repeat(lm.A[None], p.horizon, axis=0)
        self._B = np.repeat(lm.B[None], p.horizon, axis=0)
        self._Cz = np.repeat(Cz[None], p.horizon, axis=0)
        self._zbar = p.cost_outputs(lm.x[None])[0]
        self._xlin = lm.x.copy()
        self._ulin = lm.u.copy()        # the holding torques under gravity, else zero
        return np.abs(Cz) > 0

    def _linearise_reference(self):
        from flexcontrol.linear.system import linearize_matrices

        p = self.problem
        M = p.x_ref.shape[0]
        lms = [linearize_matrices(p.arm, x=p.x_ref[k], u=p.u_ref[k], dt=p.dt, outputs=(p.output,)) for k in range(M)]
        self._As = np.array([lm.A for lm in lms])
        self._Bs = np.array([lm.B for lm in lms])
        self._Cs = np.array([self._cz(lm.C) for lm in lms])
        Xn = np.asarray(rk4_step_function(p.arm, p.dt, 8).map(M)(p.x_ref.T, p.u_ref.T)[0]).T
        self._defect = Xn - p.x_ref[np.minimum(np.arange(1, M + 1), M - 1)]
        cz_mask = np.abs(self._Cs).max(axis=0) > 0
        if p.output == "tip":
            cz_mask[:2, :p.arm.nq] = True
        return cz_mask

    def reset(self) -> None:
        """Forget the previous plan and the statistics: the next run repeats a fresh controller's
        (the QP and its factorisation are kept, its solver restarted)."""
        self._qp.restart()
        self.stats = []
        self._plan = None
        self._plan_k = 0
        self._plan_X: np.ndarray | None = None
        self._prev_y: np.ndarray | None = None
        self._prev_z: np.ndarray | None = None
        self._u_prev = self._rest_torque()
        self._ref_start = None

    def __call__(self, t: float, x) -> np.ndarray:
        t0 = time.perf_counter()
        p = self.problem
        k = self._sample(t)
        x = self._state(x)
        N = p.horizon
        Xr, Ur, zref = self._window(k, N, x)
        start_issue = self._start_violation(x) if not self.stats else None
        if self.formulation == "condensed":
            ok, res, U = self._step_condensed(k, x, Xr, Ur, zref)
        else:
            ok, res, U = self._step_sparse(k, x, Xr, Ur, zref)
        info = res.info
        return self._finish_step(t=t, k=k, x=x, ok=ok, U=U, status=info.status, start_issue=start_issue, t0=t0,
                                 t_feedback=None, solver_time=info.run_time, iterations=info.iter,
                                 objective=info.obj_val, clock=time.perf_counter)

    def _step_condensed(self, k, x, Xr, Ur, zref):
        qp = self._qp
        dx0 = x - self._xlin
        warm_x = warm_y = None
        if self.warm and self._prev_z is not None:
            warm_x, warm_y = qp.shift_fixed(self._prev_z, self._prev_y, k - self._plan_k)
        elif not self.warm and qp.setup_count:
            warm_x, warm_y = np.zeros(qp.nvar), np.zeros(qp.nrows)
        qp.prepare(self._u_prev, zref, Xr, Ur)
        res = qp.feedback(dx0, warm_x, warm_y)
        ok = qp.accepted(res)
        U = None
        if ok:
            X, U = qp.split(res.x, dx0)
            self._plan, self._plan_X, self._plan_k = U, X, k
            self._prev_z = np.array(res.x, copy=True)
            self._prev_y = np.array(res.y, copy=True)
        return ok, res, U

    def _step_sparse(self, k, x, Xr, Ur, zref):
        p, N = self.problem, self.problem.horizon
        if self.mode == "fixed":
            xbar = np.repeat(self._xlin[None], N + 1, axis=0)
            ubar = np.repeat(self._ulin[None], N, axis=0)
            A, B, Cz = self._A, self._B, self._Cz
            zbar = np.repeat(self._zbar[None], N, axis=0)
            r = np.zeros((N, p.nx))
        else:
            ix = np.minimum(np.arange(k, k + N), p.x_ref.shape[0] - 1)
            xbar, ubar = Xr, Ur
            A, B, Cz = self._As[ix], self._Bs[ix], self._Cs[ix]
            zbar, r = zref, self._defect[ix]
        warm_x = warm_y = None
        if self.warm and self._plan_X is not None and self._plan is not None:
            s = k - self._plan_k
            Xs = self._plan_X[np.minimum(np.arange(s, s + N + 1), N)]
            Us = self._plan[np.minimum(np.arange(s, s + N), N - 1)]
            warm_x, warm_y = self._qp.primal(Xs - xbar, Us - ubar), self._prev_y
        elif not self.warm and self._qp.setup_count:
            warm_x, warm_y = np.zeros(self._qp.nvar), np.zeros(self._qp.nrows)
        res = self._qp.solve(x=x, u_prev=self._u_prev, xbar=xbar, ubar=ubar, A=A, B=B, r=r, zbar=zbar, Cz=Cz,
                             zref=zref, xref=Xr, uref=Ur, warm_x=warm_x, warm_y=warm_y)
        ok = self._qp.accepted(res)
        U = None
        if ok:
            dX, dU = self._qp.split(res.x)
            U = ubar + dU
            self._plan, self._plan_X, self._plan_k = U.copy(), xbar + dX, k
            self._prev_y = np.array(res.y, copy=True)
        return ok, res, U
