"""Shared parts of the MPC controllers: the RK4 shooting map, the fallback policy, statistics,
solver output routed to a log, and Ctrl-C that ends a run at once."""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import tempfile
import weakref

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.mpc.metrics import _StatsMixin
from flexcontrol.model.arm import Arm
from flexcontrol.mpc.problem import MPCProblem
from flexcontrol.sim.protocols import Sensor, StatefulControlLaw

__all__ = ["rk4_step_function", "MPCBase", "solver_output_to_log", "LOGGER"]

#: Logger that receives the solvers' own console output (CasADi, IPOPT) at DEBUG level.
LOGGER = logging.getLogger("flexcontrol.mpc")

_RK4_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def rk4_step_function(arm, dt: float, steps: int, *, jacobians: bool = True, compiled: bool = False):
    """CasADi function ``F(x, u) -> (x_next, dF/dx, dF/du)``: ``steps`` RK4 steps over ``dt`` s.

    With ``jacobians=False`` only ``x_next``. With ``compiled=True`` the function is compiled to
    C (:func:`flexcontrol.model.native.compile_function`, cached on disk; about 20x faster than
    CasADi's virtual machine, no derivatives of its own) where a compiler is available. Built
    once per (arm, dt, steps) and cached.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> F = rk4_step_function(Arm.from_preset(), 0.01, 2)
    >>> [np.asarray(v).shape for v in F(np.zeros(12), np.zeros(2))]
    [(12, 1), (12, 12), (12, 2)]
    """
    import casadi as ca

    from flexcontrol.sim.discretize import rk4

    cache = _RK4_CACHE.setdefault(arm, {})
    key = (float(dt), int(steps), bool(jacobians), bool(compiled))
    if key in cache:
        return cache[key]
    if compiled:
        from flexcontrol.model.native import compile_function

        cache[key] = compile_function(rk4_step_function(arm, dt, steps, jacobians=jacobians), opt="-O2")
        return cache[key]
    f = arm.casadi_function("ode")
    x = ca.SX.sym("x", 2 * arm.nq)
    u = ca.SX.sym("u", 2)
    xk = rk4(f, x, u, dt, steps)
    if jacobians:
        F = ca.Function("rk4_step", [x, u], [xk, ca.jacobian(xk, x), ca.jacobian(xk, u)], ["x", "u"],
                        ["x_next", "A", "B"])
    else:
        F = ca.Function("rk4_next", [x, u], [xk], ["x", "u"], ["x_next"])
    cache[key] = F
    return F


class _OutputCapture:
    """Redirect the process's stdout/stderr file descriptors to a scratch file around a call."""

    def __init__(self):
        self._file = None

    @contextlib.contextmanager
    def __call__(self):
        if self._file is None:
            self._file = tempfile.TemporaryFile()
        for s in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                s.flush()
        saved = []
        try:
            for fd in (1, 2):
                saved.append(os.dup(fd))
                os.dup2(self._file.fileno(), fd)
        except OSError:  # no real descriptors (embedded interpreter): leave output alone
            for fd, s in zip((1, 2), saved):
                os.dup2(s, fd)
                os.close(s)
            yield
            return
        try:
            yield
        finally:
            for fd, s in zip((1, 2), saved):
                os.dup2(s, fd)
                os.close(s)
            if self._file.tell():
                self._file.seek(0)
                text = self._file.read().decode(errors="replace")
                self._file.seek(0)
                self._file.truncate()
                LOGGER.debug("solver output:\n%s", text.rstrip())


#: ``with solver_output_to_log(): ...`` sends what C code prints during the block to :data:`LOGGER`.
solver_output_to_log = _OutputCapture()


class MPCBase(_StatsMixin):
    """Sample bookkeeping, fallback policy, statistics and the sampled-controller attributes.

    The attributes ``controller``, ``rate``, ``sensor``, ``arm`` and ``torque_limit`` let
    :func:`flexcontrol.simulate` run the object at its own rate on its design model (it is a
    :class:`~flexcontrol.sim.protocols.SampledController`, and its own control law: a
    :class:`~flexcontrol.sim.protocols.StatefulControlLaw`).
    """

    sensor: Sensor | None = None
    # set by the subclasses' reset() and solves: the last plan (torques from sample _plan_k on)
    _plan: np.ndarray | None
    _plan_k: int
    _u_prev: np.ndarray

    def __call__(self, t: float, x) -> np.ndarray:
        """The torque (2,) in N m at sample time ``t`` (s) for the full state ``x``."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget the previous run (plans, warm starts, statistics)."""
        raise NotImplementedError

    def _init_common(self, problem):
        if not isinstance(problem, MPCProblem):
            raise InputError("problem", type(problem).__name__, "must be an MPCProblem (see MPCProblem.create)")
        self.problem = problem
        self.stats: list[dict] = []
        lim = problem.constraints.torque
        self._umax = None if lim is None else np.asarray(lim, dtype=float)
        self._zref_all = problem.cost_outputs(problem.x_ref)
        self._ref_start = None

    def _rest_torque(self) -> np.ndarray:
        """The torque taken as applied before the first sample (the torque-rate cost and limit
        start from it), N m: zero, or under gravity the reference's first holding torque."""
        if self.problem.arm.parameters.gravity == (0.0, 0.0):
            return np.zeros(2)
        return np.array(self.problem.u_ref[0], dtype=float)

    def _window(self, k, n, x=None):
        """Reference states (n + 1), torques (n) and cost outputs (n) from sample ``k``.

        With a set-point transition, the first call with a state ``x`` starts it from ``x``'s
        joint angles at sample ``k`` (until :meth:`reset`).
        """
        p = self.problem
        if self._ref_start is None and p.transition is not None and x is not None:
            self._ref_start = p.transition_start(k, x[:2])
        Xr, Ur = p.reference_window(k, n, self._ref_start)
        if self._ref_start is None:
            return Xr, Ur, self._zref_all[np.minimum(np.arange(k, k + n), p.x_ref.shape[0] - 1)]
        return Xr, Ur, p.cost_outputs(Xr[:n])

    # ------------------------------------------------------------------ sampled-controller protocol
    @property
    def rate(self) -> float:
        """Controller rate, Hz."""
        return self.problem.rate

    @property
    def arm(self) -> Arm:
        """The design model."""
        return self.problem.arm

    @property
    def torque_limit(self) -> tuple[float, float] | None:
        """Torque limits (2,) in N m, or None."""
        return self.problem.constraints.torque

    @property
    def controller(self) -> StatefulControlLaw:
        """The control law ``u = controller(t, x)``: this object (callable, with ``reset``)."""
        return self

    # ------------------------------------------------------------------ helpers
    def _sample(self, t):
        if not (isinstance(t, (int, float, np.floating)) and math.isfinite(t)):
            raise InputError("t", t, "must be a finite time in s")
        return max(0, int(round(float(t) * self.problem.rate)))

    def _state(self, x):
        x = np.asarray(x, dtype=float).ravel()
        if x.shape != (self.problem.nx,):
            raise InputError("x", x.shape, f"must be the full state ({self.problem.nx} values)")
        return x

    def _clip(self, u):
        return u if self._umax is None else np.clip(u, -self._umax, self._umax)

    def _fallback(self, k, x):
        """Shifted previous plan if it covers sample k, else the saturated LQR."""
        if self._plan is not None:
            j = k - self._plan_k
            if 0 <= j < len(self._plan):
                u = self._plan[j]
                if np.all(np.isfinite(u)):
                    return self._clip(u.copy()), "shifted-plan"
        Xr, Ur, _ = self._window(k, 0, x)
        u = Ur[0] - self.problem.lqr_gain @ (x - Xr[0]) if len(Ur) else -self.problem.lqr_gain @ (x - Xr[0])
        u = np.where(np.isfinite(u), u, 0.0)
        return self._clip(u), "lqr"

    def _start_violation(self, x) -> str | None:
        try:
            self.problem.check_start(x)
        except InputError as err:
            return str(err)
        return None

    def _finish_step(self, *, t, k, x, ok, U, status, start_issue, t0, t_feedback, solver_time, iterations,
                     objective, clock):
        """Torque of this step (first planned torque, or the fallback) and its statistics row."""
        if ok:
            u, how = self._clip(np.array(U[0], dtype=float)), ""
        else:
            u, how = self._fallback(k, x)
        if start_issue is not None:
            status = f"infeasible-start: {start_issue}; {status}"
        self._u_prev = u.copy()
        self._record(t=float(t), solve_time=clock() - t0, feedback_time=(t_feedback or clock()) - t0,
                     solver_time=float(solver_time), iterations=int(iterations), status=status,
                     objective=float(objective) if ok else math.nan, fallback=not ok, fallback_kind=how, u=u.copy())
        return u

    @property
    def setup_count(self) -> int:
        """How many times the underlying solver was set up (1 after the first sample)."""
        qp = getattr(self, "_qp", None)
        return qp.setup_count if qp is not None else 0
