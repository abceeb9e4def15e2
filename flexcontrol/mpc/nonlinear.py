"""Nonlinear MPC of the flexible arm: direct multiple shooting on the design model (CasADi).

The OCP of :class:`~flexcontrol.mpc.problem.MPCProblem` is discretised by multiple shooting: states
``X_0..X_N`` and torques ``U_0..U_(N-1)`` are variables, linked by ``X_(k+1) = F(X_k, U_k)`` with
``F`` a fixed number of RK4 steps of the nonlinear model over one sample. Two solvers:

* ``mode="ipopt"``: the NLP (built once, with the state, the previous torque and the reference
  window as parameters; bounds are call arguments) solved by IPOPT to convergence, warm-started
  from the shifted previous primal-dual solution. The reference solution.
* ``mode="rti"``: the real-time iteration (:mod:`flexcontrol.mpc.rti`): per sample one
  Gauss-Newton SQP step from the shifted previous plan, prepared between samples (linearise,
  condense, factorise) so that the feedback phase only solves the QP with the new state.

IPOPT and CasADi print nothing: IPOPT runs at ``print_level`` 0 without its banner and timing
table, and whatever C code prints during a solve goes to the ``flexcontrol.mpc`` logger. A
Ctrl-C during a solve raises :class:`KeyboardInterrupt` at once (CasADi turns it into a
"user requested stop" that would otherwise let the run go on).

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm
>>> from flexcontrol.mpc.problem import MPCProblem, MPCConstraints
>>> ocp = MPCProblem.create(Arm.from_preset(), target=(0.1, 0.0), horizon=5,
...                         constraints=MPCConstraints(torque=(0.3, 0.15)))
>>> rti = NonlinearMPC(ocp, mode="rti")
>>> u = rti(0.0, np.zeros(12))
>>> bool(np.all(np.abs(u) <= (0.3, 0.15))), rti.setup_count
(True, 1)
"""

from __future__ import annotations

import math
import time

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.mpc.base import MPCBase, solver_output_to_log
from flexcontrol.mpc.nlp import build_nlp
from flexcontrol.mpc.problem import MPCProblem, OSQPSettings
from flexcontrol.mpc.rti import RealTimeIteration

__all__ = ["NonlinearMPC", "NMPC_MODES", "default_rk4_steps"]


def default_rk4_steps(problem: MPCProblem) -> int:
    """RK4 steps per sample so that ``omega_max * dt / steps <= 1`` (omega_max: highest mode, rad/s).

    RK4 is stable up to ``|lambda h| ~ 2.8`` on the imaginary axis, but its phase error there is
    large; at ``|lambda h| <= 1`` it is below 1 % per step (the preset arm at 100 Hz: 1 step).
    """
    w = 2 * math.pi * problem.arm.highest_frequency_hz
    return max(1, math.ceil(w * problem.dt - 1e-9))

#: Solvers of :class:`NonlinearMPC`.
NMPC_MODES = ("ipopt", "rti")

_IPOPT_DEFAULTS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
                   "ipopt.max_iter": 200, "ipopt.warm_start_init_point": "yes",
                   "ipopt.warm_start_bound_push": 1e-8, "ipopt.warm_start_mult_bound_push": 1e-8,
                   "ipopt.mu_init": 1e-5}
_INTERRUPTED = ("User_Requested_Stop", "SOLVER_RET_USER_INTERRUPT", "NonIpopt_Exception_Thrown")


class NonlinearMPC(MPCBase):
    """Nonlinear MPC by multiple shooting (IPOPT or real-time iteration on OSQP).

    Parameters
    ----------
    problem : MPCProblem
        The OCP.
    mode : {"ipopt", "rti"}
        Solver (see the module docstring).
    rk4_steps : int, optional
        RK4 steps per sample in the shooting map. Default (:func:`default_rk4_steps`): enough
        that each step spans at most one radian of the highest modelled mode.
    sqp_iterations : int
        Gauss-Newton SQP steps per sample in ``"rti"`` mode (1: the real-time iteration).
    settings : OSQPSettings, optional
        QP settings of ``"rti"``.
    regularisation : float
        ``"rti"``: diagonal regularisation of the Gauss-Newton Hessian, relative to its largest
        diagonal entry.
    ipopt_options : dict, optional
        Extra CasADi/IPOPT options (``"ipopt.tol"``, ``"ipopt.max_iter"``, ...) for ``"ipopt"``.
    qp_solver : {"auto", "daqp", "osqp"}
        ``"rti"``: solver of the condensed QP (see :class:`~flexcontrol.mpc.linear.LinearMPC`).

    Notes
    -----
    Torques returned are clipped to the torque limits; a failed solve applies the shifted
    previous plan (or the saturated LQR) and sets ``fallback`` in the statistics.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> from flexcontrol.mpc.problem import MPCProblem
    >>> nmpc = NonlinearMPC(MPCProblem.create(Arm.from_preset(), target=(0.1, 0.0), horizon=5))
    >>> u = nmpc(0.0, np.zeros(12))
    >>> nmpc.statistics().status.tolist()
    ['Solve_Succeeded']
    """

    def __init__(self, problem: MPCProblem, *, mode: str = "ipopt", rk4_steps: int | None = None,
                 sqp_iterations: int = 1,
                 settings: OSQPSettings | None = None, regularisation: float = 1e-9,
                 ipopt_options: dict | None = None, qp_solver: str = "auto"):
        self._init_common(problem)
        if mode not in NMPC_MODES:
            raise InputError("mode", mode, f"must be one of {', '.join(NMPC_MODES)}")
        if rk4_steps is None:
            rk4_steps = default_rk4_steps(problem)
        for nm, v in (("rk4_steps", rk4_steps), ("sqp_iterations", sqp_iterations)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(nm, v, "must be an integer >= 1")
        settings = OSQPSettings() if settings is None else settings
        if not isinstance(settings, OSQPSettings):
            raise InputError("settings", type(settings).__name__, "must be an OSQPSettings")
        if ipopt_options is not None and not isinstance(ipopt_options, dict):
            raise InputError("ipopt_options", ipopt_options, "must be a dict of CasADi/IPOPT options")
        if isinstance(regularisation, bool) or not isinstance(regularisation, (int, float)) or not regularisation >= 0:
            raise InputError("regularisation", regularisation, "must be a number >= 0")
        self.mode, self.rk4_steps, self.sqp_iterations, self.settings = mode, rk4_steps, sqp_iterations, settings
        self._rti = self._nlp = None
        if mode == "rti":
            self._rti = RealTimeIteration(problem, rk4_steps=rk4_steps, settings=settings,
                                          regularisation=float(regularisation), qp_solver=qp_solver)
            self._qp = self._rti.qp
        else:
            self._nlp = build_nlp(problem, rk4_steps, dict(_IPOPT_DEFAULTS, **(ipopt_options or {})))
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan, the warm start and the statistics (solvers are kept)."""
        self.stats = []
        self._plan = None
        self._plan_X = None
        self._plan_k = 0
        self._u_prev = self._rest_torque()
        self._w = self._lam_g = self._lam_x = None
        self._ref_start = None
        if self._rti is not None:
            self._rti.reset()
            self._rti.window = self._window

    @property
    def setup_count(self) -> int:
        """Solver set-ups: 1 after the first sample (the QP in ``"rti"``; the NLP is built in ``__init__``)."""
        return self._rti.qp.setup_count if self._rti is not None else 1

    def __call__(self, t: float, x) -> np.ndarray:
        t0 = time.perf_counter()
        k = self._sample(t)
        x = self._state(x)
        start_issue = self._start_violation(x) if not self.stats else None
        self._window(k, 0, x)      # starts the set-point transition at the first sample
        if self.mode == "rti":
            return self._step_rti(t, k, x, start_issue, t0)
        ok, status, iters, solver_time, obj, X, U = self._ipopt(k, x)
        if ok:
            self._plan, self._plan_X, self._plan_k = U, X, k
        return self._finish_step(t=t, k=k, x=x, ok=ok, U=U, status=status, start_issue=start_issue, t0=t0,
                                 t_feedback=None, solver_time=solver_time, iterations=iters, objective=obj,
                                 clock=time.perf_counter)

    # ------------------------------------------------------------------ RTI
    def _step_rti(self, t, k, x, start_issue, t0):
        rti = self._rti
        if rti.Xg is None or rti.k_prepared != k:      # cold start or a skipped sample
            if rti.Xg is None or self._plan is None:
                rti.initial_guess(k, x)
            else:
                N = self.problem.horizon
                idx = np.minimum(np.arange(k - self._plan_k, k - self._plan_k + N + 1), N)
                rti.Xg, rti.Ug = self._plan_X[idx], self._plan[np.minimum(idx[:-1], N - 1)]
            rti.prepare(k, self._u_prev)
        iters, stime, ok, status, obj, X, U = 0, 0.0, False, "non-finite linearisation", math.nan, None, None
        for i in range(self.sqp_iterations):
            if rti.k_prepared != k:
                break
            ok, res, X, U = rti.feedback(x)
            iters += int(res.info.iter)
            stime += float(res.info.run_time)
            status, obj = res.info.status, float(res.info.obj_val)
            if not ok or i == self.sqp_iterations - 1:
                break
            rti.Xg, rti.Ug = X, U
            rti.prepare(k, self._u_prev)
        t_fb = time.perf_counter()
        if ok:
            self._plan, self._plan_X, self._plan_k = U, X, k
        u = self._finish_step(t=t, k=k, x=x, ok=ok, U=U, status=status, start_issue=start_issue, t0=t0,
                              t_feedback=t_fb, solver_time=stime, iterations=iters, objective=obj,
                              clock=time.perf_counter)
        self._prepare_next(k, ok, X, U)
        self.stats[-1]["solve_time"] = time.perf_counter() - t0
        return u

    def _prepare_next(self, k, ok, X, U):
        """Preparation phase for sample k + 1 (after the torque of sample k is out)."""
        rti = self._rti
        if ok:
            rti.shift(X, U)
        elif self._plan is not None and k + 1 - self._plan_k < self.problem.horizon:
            s = k + 1 - self._plan_k
            N = self.problem.horizon
            idx = np.minimum(np.arange(s - 1, s + N), N)
            rti.shift(self._plan_X[idx], self._plan[np.minimum(idx[:-1], N - 1)])
        else:
            rti.k_prepared = None
            rti.Xg = None
            return
        rti.prepare(k + 1, self._u_prev)

    # ------------------------------------------------------------------ IPOPT
    def _guess(self, k, x):
        N = self.problem.horizon
        if self._plan_X is not None:
            s = k - self._plan_k
            return (self._plan_X[np.minimum(np.arange(s, s + N + 1), N)].copy(),
                    self._plan[np.minimum(np.arange(s, s + N), N - 1)].copy())
        _, Ur, _ = self._window(k, N, x)
        return np.repeat(x[None], N + 1, axis=0), Ur.copy()

    def _ipopt(self, k, x):
        p, nlp = self.problem, self._nlp
        N, nx = p.horizon, p.nx
        Xr, Ur, _ = self._window(k, N, x)
        par = np.concatenate([x, self._u_prev, Xr.ravel(), Ur.ravel()])
        Xg, Ug = self._guess(k, x)
        w0 = self._w.copy() if self._w is not None else np.zeros(nlp.nw)
        w0[:nx * (N + 1)] = Xg.ravel()
        w0[nlp.iu:nlp.iu + 2 * N] = Ug.ravel()
        args = dict(x0=w0) if self._w is None else dict(x0=w0, lam_g0=self._lam_g, lam_x0=self._lam_x)
        try:
            with solver_output_to_log():
                sol = nlp.solver(p=par, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg, **args)
            st = nlp.solver.stats()
        except RuntimeError as err:
            if "KeyboardInterrupt" in str(err) or "interrupt" in str(err).lower():
                raise KeyboardInterrupt from None
            return False, f"error: {str(err).splitlines()[0]}", 0, 0.0, math.nan, None, None
        status = st.get("return_status", "unknown")
        if status in _INTERRUPTED or st.get("unified_return_status") == "SOLVER_RET_USER_INTERRUPT":
            raise KeyboardInterrupt
        w = np.asarray(sol["x"]).ravel()
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(w)))
        iters = int(st.get("iter_count", 0))
        stime = float(st.get("t_wall_total", st.get("t_wall_solver", 0.0)))
        if not ok:
            return False, status, iters, stime, math.nan, None, None
        self._w = w
        self._lam_g = np.asarray(sol["lam_g"]).ravel()
        self._lam_x = np.asarray(sol["lam_x"]).ravel()
        X = w[:nx * (N + 1)].reshape(N + 1, nx)
        U = w[nlp.iu:nlp.iu + 2 * N].reshape(N, 2)
        return True, status, iters, stime, float(sol["f"]), X, U
