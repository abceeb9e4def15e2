"""BDF integration (SUNDIALS CVODES through CasADi), one sample interval at a time.

:class:`BdfRun` has the interface of the engine's runs (``begin``, ``interval``, ``outcome``,
``X``, ``U``) so that the simulator's sample loop drives it like the compiled engine.
"""

from __future__ import annotations

import signal
import threading
import warnings

import numpy as np

from flexcontrol.model.validity import state_defect
from flexcontrol.sim.status import DriverCode, defect_code

__all__ = ["BdfRun"]


class _SigintFlag:
    """Record SIGINT while native solvers run (CasADi turns it into a solver failure), and
    re-raise it as KeyboardInterrupt once control is back in Python."""

    def __enter__(self):
        self.hit = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        self.hit = True

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        if self.hit and exc[0] is None:
            raise KeyboardInterrupt
        return False


class BdfRun:
    """A BDF run over ``grid`` (s) with held torques ``U[k] + uff[k]``, saturated at ``umax``."""

    kind = "bdf"

    def __init__(self, arm, grid, x0, uff, umax, opts):
        import casadi as ca

        self.arm, self.grid, self.umax = arm, grid, umax
        n, nx = len(grid), 2 * arm.nq
        self.X = np.zeros((n, nx))
        self.X[0] = x0
        self.U = np.zeros((n - 1, 2))
        self.uff = uff
        f = arm.casadi_function("ode")
        xs, ps = ca.SX.sym("x", nx), ca.SX.sym("p", 3)  # p = (u1, u2, interval length)
        self._F = ca.integrator("fc_bdf", "cvodes", {"x": xs, "p": ps, "ode": ps[2] * f(xs, ps[:2])}, 0.0, 1.0,
                                {"abstol": opts["atol"], "reltol": opts["rtol"], "linear_multistep_method": "bdf",
                                 "max_num_steps": 100000, "disable_internal_warnings": True,
                                 "show_eval_warnings": False})
        self.lim = opts["max_deflection"] * np.array(arm.lengths)
        self.joint_limits = opts["joint_limits"]
        self.n_done, self.t_last, self.xfail = 1, float(grid[0]), np.array(x0, dtype=float)

    def _check(self, x) -> int:
        if not np.all(np.isfinite(x)):
            return int(DriverCode.NONFINITE)
        return defect_code(state_defect(self.arm, x[:self.arm.nq], self.lim, joint_limits=self.joint_limits))

    def _diagnose(self, k: int, u) -> tuple[int, np.ndarray]:
        """Why CVODES failed on interval k: integrate it again with SciPy's DOP853 and classify
        where that stops (model-invalid if B is no longer definite there, else diverged)."""
        from scipy.integrate import solve_ivp

        f = self.arm.casadi_function("ode")
        t0, t1 = float(self.grid[k]), float(self.grid[k + 1])
        # the failed interval overflows on purpose here: its arithmetic warnings are the status
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            sol = solve_ivp(lambda t, y: np.asarray(f(y, u)).ravel(), (t0, t1), self.X[k], method="DOP853",
                            rtol=1e-8, atol=1e-10)
        x = sol.y[:, -1]
        return (6 if self._check(x) == 6 else 1), x

    def begin(self) -> int:
        return self._check(self.X[0])

    def interval(self, k: int) -> int:
        u = self.U[k] + (0.0 if self.uff is None else self.uff[k])
        if not np.all(np.isfinite(u)):
            return 7
        if self.umax is not None:
            u = np.clip(u, -self.umax, self.umax)
        self.U[k] = u
        t0, t1 = float(self.grid[k]), float(self.grid[k + 1])
        with _SigintFlag():
            try:
                xn = np.asarray(self._F(x0=self.X[k], p=np.r_[u, t1 - t0])["xf"]).ravel()
                ok = self._F.stats().get("success", True)
            except RuntimeError:
                xn, ok = np.full(self.X.shape[1], np.nan), False
        st = self._check(xn)
        if not ok:
            st, xn = self._diagnose(k, u)
        if st:
            self.xfail, self.t_last = xn, t0
            return st
        self.X[k + 1] = xn
        self.n_done, self.t_last = k + 2, t1
        return 0

    def interval_function(self):
        return self.interval

    def run_all(self) -> int:
        st = self.begin()
        for k in range(len(self.grid) - 1):
            if st:
                break
            st = self.interval(k)
        return st

    def outcome(self) -> dict:
        return dict(n_done=self.n_done, partial=False, t_last=self.t_last, xfail=self.xfail,
                    nsteps=0, nfev=0, nrejected=0)
