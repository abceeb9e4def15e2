"""Nonlinear MPC of the flexible arm: direct multiple shooting on the explicit model (CasADi).

The OCP of :class:`~flexcontrol.mpc.problem.MPCProblem` is discretised by multiple shooting: states
``X_0..X_N`` and torques ``U_0..U_(N-1)`` are variables, linked by ``X_(k+1) = F(X_k, U_k)`` with
``F`` a fixed number of RK4 steps of the nonlinear model over one sample. Two solvers:

* ``mode="ipopt"``: the NLP (built once, with the state, the previous torque and the reference
  window as parameters; bounds are call arguments) solved by IPOPT to convergence, warm-started
  from the shifted previous primal-dual solution. The reference solution.
* ``mode="rti"``: the real-time iteration: per sample one Gauss-Newton SQP step from the shifted
  previous plan. The shooting constraints are linearised with the exact CasADi Jacobians of
  ``F`` (one mapped function, built once) and the QP, with the structure of
  :mod:`flexcontrol.mpc.linear`, is solved by OSQP (set up once; values updated).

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
from flexcontrol.mpc.problem import MPCProblem, OSQPSettings
from flexcontrol.mpc.linear import _MPCBase, _StructuredQP, rk4_step_function

__all__ = ["NonlinearMPC", "NMPC_MODES"]

#: Solvers of :class:`NonlinearMPC`.
NMPC_MODES = ("ipopt", "rti")

_IPOPT_DEFAULTS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
                   "ipopt.max_iter": 200, "ipopt.warm_start_init_point": "yes",
                   "ipopt.warm_start_bound_push": 1e-8, "ipopt.warm_start_mult_bound_push": 1e-8,
                   "ipopt.mu_init": 1e-5}


class NonlinearMPC(_MPCBase):
    """Nonlinear MPC by multiple shooting (IPOPT or real-time iteration on OSQP).

    Parameters
    ----------
    problem : MPCProblem
        The OCP.
    mode : {"ipopt", "rti"}
        Solver (see the module docstring).
    rk4_steps : int
        RK4 steps per sample in the shooting map (1 or 2 suffice at 100-200 Hz).
    sqp_iterations : int
        Gauss-Newton SQP steps per sample in ``"rti"`` mode (1: the real-time iteration).
    settings : OSQPSettings, optional
        QP settings of ``"rti"``.
    ipopt_options : dict, optional
        Extra CasADi/IPOPT options (``"ipopt.tol"``, ``"ipopt.max_iter"``, ...) for ``"ipopt"``.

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

    def __init__(self, problem: MPCProblem, *, mode: str = "ipopt", rk4_steps: int = 1, sqp_iterations: int = 1,
                 settings: OSQPSettings | None = None, ipopt_options: dict | None = None):
        self._init_common(problem)
        if mode not in NMPC_MODES:
            raise InputError("mode", mode, f"must be one of {', '.join(NMPC_MODES)}")
        for nm, v in (("rk4_steps", rk4_steps), ("sqp_iterations", sqp_iterations)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(nm, v, "must be an integer >= 1")
        settings = OSQPSettings() if settings is None else settings
        if not isinstance(settings, OSQPSettings):
            raise InputError("settings", type(settings).__name__, "must be an OSQPSettings")
        if ipopt_options is not None and not isinstance(ipopt_options, dict):
            raise InputError("ipopt_options", ipopt_options, "must be a dict of CasADi/IPOPT options")
        self.mode, self.rk4_steps, self.sqp_iterations, self.settings = mode, rk4_steps, sqp_iterations, settings
        p = problem
        self._F = rk4_step_function(p.arm, p.dt, rk4_steps)
        self._Fmap = self._F.map(p.horizon)
        self._zref_all = p.cost_outputs(p.x_ref)
        self._qp = None
        self._solver = None
        if mode == "rti":
            cz_mask = np.ones((p.nx, p.nx), bool)
            self._qp = _StructuredQP(p, cz_mask, settings=settings, varying=True)
            if p.output == "tip":
                self._tipjac = p.arm.casadi_function("tip_jacobian").map(p.horizon)
        else:
            self._build_nlp(dict(_IPOPT_DEFAULTS, **(ipopt_options or {})))
        self.reset()

    # ------------------------------------------------------------------ NLP (built once)
    def _build_nlp(self, options):
        import casadi as ca

        p = self.problem
        arm, N, nx, nu, nq = p.arm, p.horizon, p.nx, 2, p.arm.nq
        c = p.constraints
        x_next = rk4_step_function(arm, p.dt, self.rk4_steps, jacobians=False)
        X = ca.MX.sym("X", nx, N + 1)
        U = ca.MX.sym("U", nu, N)
        has_th = c.theta1 is not None or c.theta2 is not None
        has_w = c.deflection is not None
        soft_th = has_th and "theta" in c.soft
        soft_w = has_w and "deflection" in c.soft
        S_th = ca.MX.sym("s_th", 2, N) if soft_th else None
        S_w = ca.MX.sym("s_w", 2, N) if soft_w else None
        x0 = ca.MX.sym("x0", nx)
        up = ca.MX.sym("u_prev", nu)
        Xr = ca.MX.sym("Xr", nx, N + 1)
        Ur = ca.MX.sym("Ur", nu, N)
        W = ca.DM(p.cost_weight)
        R = ca.DM(p.weights.torque * p.dt)
        Sd = ca.DM(p.weights.torque_rate / p.dt)
        Pt = ca.DM(p.terminal)
        tip = arm.casadi_function("tip_position")

        def z(xk):
            y = xk[:2] if p.output == "joints" else tip(xk[:nq])
            return ca.vertcat(y, xk[2:])

        J = 0
        Uprev = ca.horzcat(up, U[:, :-1])
        for k in range(N):
            e = z(X[:, k]) - z(Xr[:, k])
            eu = U[:, k] - Ur[:, k]
            du = U[:, k] - Uprev[:, k]
            J += p.dt * ca.bilin(W, e, e) + ca.bilin(R, eu, eu) + ca.bilin(Sd, du, du)
        eN = X[:, N] - Xr[:, N]
        J += ca.bilin(Pt, eN, eN)
        g = [X[:, 0] - x0, ca.vec(X[:, 1:] - x_next.map(N)(X[:, :-1], U))]
        lbg = [np.zeros(nx * (N + 1))]
        ubg = [np.zeros(nx * (N + 1))]
        inf = math.inf
        if c.torque_rate is not None:
            g.append(ca.vec(U - Uprev))
            dm = np.asarray(c.torque_rate) * p.dt
            lbg.append(np.tile(-dm, N))
            ubg.append(np.tile(dm, N))
        self._rows_rate = c.torque_rate is not None
        if has_th:
            rng = [c.theta1 or (-inf, inf), c.theta2 or (-inf, inf)]
            lo = np.array([rng[0][0], rng[1][0]])
            hi = np.array([rng[0][1], rng[1][1]])
            Th = X[:2, 1:]
            if soft_th:
                g += [ca.vec(Th + S_th), ca.vec(Th - S_th)]
                lbg += [np.tile(lo, N), np.full(2 * N, -inf)]
                ubg += [np.full(2 * N, inf), np.tile(hi, N)]
                J += c.penalty * ca.sum1(ca.vec(S_th)) + c.penalty_quadratic * ca.sumsqr(S_th)
            else:
                g.append(ca.vec(Th))
                lbg.append(np.tile(lo, N))
                ubg.append(np.tile(hi, N))
        if has_w:
            Cw = ca.DM(p.deflection_matrix())
            Wd = ca.mtimes(Cw, X[:, 1:])
            wm = np.asarray(c.deflection)
            if soft_w:
                g += [ca.vec(Wd + S_w), ca.vec(Wd - S_w)]
                lbg += [np.tile(-wm, N), np.full(2 * N, -inf)]
                ubg += [np.full(2 * N, inf), np.tile(wm, N)]
                J += c.penalty * ca.sum1(ca.vec(S_w)) + c.penalty_quadratic * ca.sumsqr(S_w)
            else:
                g.append(ca.vec(Wd))
                lbg.append(np.tile(-wm, N))
                ubg.append(np.tile(wm, N))
        wvars = [ca.vec(X), ca.vec(U)] + ([ca.vec(S_th)] if soft_th else []) + ([ca.vec(S_w)] if soft_w else [])
        w = ca.vertcat(*wvars)
        par = ca.vertcat(x0, up, ca.vec(Xr), ca.vec(Ur))
        nlp = {"x": w, "p": par, "f": J, "g": ca.vertcat(*g)}
        self._solver = ca.nlpsol("fc_nmpc", "ipopt", nlp, options)
        nw = w.shape[0]
        lbx = np.full(nw, -inf)
        ubx = np.full(nw, inf)
        iu = nx * (N + 1)
        if c.torque is not None:
            um = np.asarray(c.torque)
            lbx[iu:iu + nu * N] = np.tile(-um, N)
            ubx[iu:iu + nu * N] = np.tile(um, N)
        lbx[iu + nu * N:] = 0.0  # slacks
        self._lbx, self._ubx = lbx, ubx
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._iu = iu
        self._nw = nw
        self._lbg_fixed = self._lbg.copy()
        self._ubg_fixed = self._ubg.copy()

    # ------------------------------------------------------------------ controller
    def reset(self) -> None:
        """Forget the previous plan, the warm start and the statistics (solvers are kept)."""
        self.stats = []
        self._plan = None
        self._plan_X = None
        self._plan_k = 0
        self._u_prev = np.zeros(2)
        self._w = None
        self._lam_g = None
        self._lam_x = None
        self._prev_y = None

    @property
    def setup_count(self) -> int:
        """Solver set-ups: 1 after the first sample (the QP in ``"rti"``; the NLP is built in ``__init__``)."""
        return self._qp.setup_count if self._qp is not None else 1

    def _guess(self, k, x):
        p = self.problem
        N = p.horizon
        if self._plan_X is not None:
            s = k - self._plan_k
            Xg = self._plan_X[np.minimum(np.arange(s, s + N + 1), N)].copy()
            Ug = self._plan[np.minimum(np.arange(s, s + N), N - 1)].copy()
            return Xg, Ug
        Xr, Ur = p.reference_window(k, N)
        return np.repeat(x[None], N + 1, axis=0), Ur.copy() if np.any(Ur) else np.zeros((N, 2))

    def __call__(self, t: float, x) -> np.ndarray:
        t0 = time.perf_counter()
        k = self._sample(t)
        x = self._state(x)
        start_issue = self._start_violation(x) if not self.stats else None
        if self.mode == "rti":
            ok, status, iters, solver_time, obj, X, U = self._rti(k, x)
        else:
            ok, status, iters, solver_time, obj, X, U = self._ipopt(k, x)
        if ok:
            self._plan, self._plan_X, self._plan_k = U, X, k
            u = self._clip(U[0].copy())
            how = ""
        else:
            u, how = self._fallback(k, x)
        if start_issue is not None:
            status = f"infeasible-start: {start_issue}; {status}"
        self._u_prev = u.copy()
        self._record(t=float(t), solve_time=time.perf_counter() - t0, solver_time=solver_time, iterations=iters,
                     status=status, objective=obj if ok else math.nan, fallback=not ok, fallback_kind=how, u=u.copy())
        return u

    def _ipopt(self, k, x):
        p = self.problem
        N, nx = p.horizon, p.nx
        Xr, Ur = p.reference_window(k, N)
        par = np.concatenate([x, self._u_prev, Xr.ravel(), Ur.ravel()])
        if self._w is not None:
            Xg, Ug = self._guess(k, x)
            w0 = self._w.copy()
            w0[:nx * (N + 1)] = Xg.ravel()
            w0[self._iu:self._iu + 2 * N] = Ug.ravel()
            args = dict(x0=w0, lam_g0=self._lam_g, lam_x0=self._lam_x)
        else:
            Xg, Ug = self._guess(k, x)
            w0 = np.zeros(self._nw)
            w0[:nx * (N + 1)] = Xg.ravel()
            w0[self._iu:self._iu + 2 * N] = Ug.ravel()
            args = dict(x0=w0)
        try:
            sol = self._solver(p=par, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=self._ubg, **args)
            st = self._solver.stats()
        except RuntimeError as err:  # pragma: no cover - IPOPT internal failure
            return False, f"error: {err}", 0, 0.0, math.nan, None, None
        w = np.asarray(sol["x"]).ravel()
        status = st.get("return_status", "unknown")
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(w)))
        iters = int(st.get("iter_count", 0))
        stime = float(st.get("t_wall_total", st.get("t_wall_solver", 0.0)))
        if not ok:
            return False, status, iters, stime, math.nan, None, None
        self._w = w
        self._lam_g = np.asarray(sol["lam_g"]).ravel()
        self._lam_x = np.asarray(sol["lam_x"]).ravel()
        X = w[:nx * (N + 1)].reshape(N + 1, nx)
        U = w[self._iu:self._iu + 2 * N].reshape(N, 2)
        return True, status, iters, stime, float(sol["f"]), X, U

    def _rti(self, k, x):
        p = self.problem
        N, nx, nq = p.horizon, p.nx, p.arm.nq
        Xr, Ur = p.reference_window(k, N)
        M = p.x_ref.shape[0]
        zref = self._zref_all[np.minimum(np.arange(k, k + N), M - 1)]
        Xg, Ug = self._guess(k, x)
        iters, stime, res = 0, 0.0, None
        for _ in range(self.sqp_iterations):
            xn, A, B = (np.asarray(v) for v in self._Fmap(Xg[:-1].T, Ug.T))
            A = A.reshape(nx, N, nx).transpose(1, 0, 2)
            B = B.reshape(nx, N, 2).transpose(1, 0, 2)
            r = xn.T - Xg[1:]
            zbar = p.cost_outputs(Xg[:-1])
            Cz = np.repeat(np.eye(nx)[None], N, axis=0)
            if p.output == "tip":
                Jt = np.asarray(self._tipjac(Xg[:-1, :nq].T)).reshape(2, N, nq).transpose(1, 0, 2)
                Cz[:, :2, :] = 0.0
                Cz[:, :2, :nq] = Jt
            if not (np.all(np.isfinite(A)) and np.all(np.isfinite(r))):
                return False, "non-finite linearisation", iters, stime, math.nan, None, None
            res = self._qp.solve(x=x, u_prev=self._u_prev, xbar=Xg, ubar=Ug, A=A, B=B, r=r, zbar=zbar, Cz=Cz,
                                 zref=zref, xref=Xr, uref=Ur, warm_x=np.zeros(self._qp.nvar), warm_y=self._prev_y)
            iters += int(res.info.iter)
            stime += float(res.info.run_time)
            if not self._qp.accepted(res):
                return False, res.info.status, iters, stime, math.nan, None, None
            dX, dU = self._qp.split(res.x)
            Xg, Ug = Xg + dX, Ug + dU
            self._prev_y = np.array(res.y, copy=True)
        return True, res.info.status, iters, stime, float(res.info.obj_val), Xg, Ug
