"""MPC run statistics and closed-loop metrics: step times, fallbacks, cost, constraint violations."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexcontrol.mpc.problem import MPCConstraints, MPCProblem  # noqa: F401 (doctests)

__all__ = ["MPCStatistics", "closed_loop_cost", "constraint_violation"]


# ---------------------------------------------------------------------- statistics
@dataclass(frozen=True, eq=False)
class MPCStatistics:
    """Per-step statistics of an MPC run.

    Attributes
    ----------
    t : ndarray
        Sample times, s.
    solve_time : ndarray
        Wall time of the whole controller step (state in, torque out, and the preparation of
        the next step where the controller splits them), s.
    feedback_time : ndarray
        Latency: wall time from the state in to the torque out, s (equal to ``solve_time``
        for controllers without a preparation phase).
    solver_time : ndarray
        Time reported by the QP/NLP solver itself, s.
    iterations : ndarray of int
        Solver iterations.
    status : ndarray of str
        Solver status per step.
    objective : ndarray
        Optimal value (NaN when the solve failed).
    fallback : ndarray of bool
        True where the shifted previous plan or the saturated LQR was applied.
    fallback_kind : ndarray of str
        ``"shifted-plan"``, ``"lqr"`` or ``""``.
    u : ndarray, shape (n, 2)
        Torques returned, N m.
    period : float
        Sample period, s (a step is late when its feedback time exceeds it).
    """

    t: np.ndarray
    solve_time: np.ndarray
    solver_time: np.ndarray
    iterations: np.ndarray
    status: np.ndarray
    objective: np.ndarray
    fallback: np.ndarray
    u: np.ndarray
    feedback_time: np.ndarray | None = None
    fallback_kind: np.ndarray | None = None
    period: float = math.inf

    def __len__(self) -> int:
        return len(self.t)

    def summary(self) -> dict:
        """Median / 99th percentile step and feedback times (s), iterations, fallbacks, late steps.

        ``message`` is one line: the fallback count and the last failure's status, or "ok".
        """
        st = self.solve_time
        fb = st if self.feedback_time is None else self.feedback_time
        n = len(st)

        def q(a, f):
            return float(f(a)) if n else math.nan

        bad = [s for s, f in zip(self.status, self.fallback) if f]
        nfb = int(np.sum(self.fallback))
        return {
            "steps": int(n),
            "median_step_s": q(st, np.median), "p99_step_s": q(st, lambda a: np.percentile(a, 99)),
            "max_step_s": q(st, np.max),
            "median_feedback_s": q(fb, np.median), "p99_feedback_s": q(fb, lambda a: np.percentile(a, 99)),
            "median_iterations": q(self.iterations, np.median),
            "fallbacks": nfb,
            "late": int(np.sum(fb > self.period)),
            "message": "ok" if not nfb else f"{nfb} of {n} steps used the fallback (last: {bad[-1]})",
        }


class _StatsMixin:
    """Per-step statistics kept by the controllers (``stats``: list of dicts)."""

    stats: list[dict]
    problem: MPCProblem

    def _record(self, **row):
        self.stats.append(row)

    def statistics(self) -> MPCStatistics:
        """The statistics of the steps since the last :meth:`reset` as arrays."""
        s = self.stats

        def col(key, dtype=float):
            return np.array([r.get(key, r.get("solve_time")) for r in s], dtype=dtype)

        return MPCStatistics(t=col("t"), solve_time=col("solve_time"), solver_time=col("solver_time"),
                             iterations=col("iterations", int), status=np.array([r["status"] for r in s], dtype=str),
                             objective=col("objective"), fallback=col("fallback", bool),
                             u=np.array([r["u"] for r in s], dtype=float).reshape(-1, 2),
                             feedback_time=col("feedback_time"),
                             fallback_kind=np.array([r.get("fallback_kind", "") for r in s], dtype=str),
                             period=float(self.problem.dt))


# ---------------------------------------------------------------------- closed-loop metrics
def closed_loop_cost(problem: MPCProblem, trajectory, *, rate: float | None = None) -> float:
    """The OCP's stage cost summed over a closed-loop run at the controller samples.

    Parameters
    ----------
    problem : MPCProblem
    trajectory : Trajectory
        From :func:`flexcontrol.simulate` with a controller at ``problem.rate`` (or ``rate``).

    Returns
    -------
    float
        ``sum_k dt l(x_k, u_k)`` (dimensionless), the first previous torque taken as zero.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm, simulate
    >>> arm = Arm.from_preset()
    >>> ocp = MPCProblem.create(arm, horizon=5)
    >>> tr = simulate(arm, np.zeros(6), duration=0.05, controller=lambda t, x: np.zeros(2), rate=100.0)
    >>> closed_loop_cost(ocp, tr)
    0.0
    """
    rate = problem.rate if rate is None else rate
    t = np.asarray(trajectory.t)
    X = np.hstack([trajectory.q, trajectory.qd])
    step = max(1, int(round((t[1] - t[0]) ** -1 / rate))) if len(t) > 1 else 1
    idx = np.arange(0, len(t) - 1, step)
    if len(idx) == 0:
        return 0.0
    return float(np.sum(problem.stage_costs(X[idx], trajectory.u[idx], np.zeros(2), 0)))


def constraint_violation(problem: MPCProblem, trajectory) -> dict:
    """Largest violations (>= 0) of the OCP's constraints along a trajectory.

    Returns a dict with ``torque`` (N m), ``torque_rate`` (N m/s), ``theta`` (rad) and
    ``deflection`` (m); zero where a constraint is absent or met.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm, simulate
    >>> arm = Arm.from_preset()
    >>> ocp = MPCProblem.create(arm, horizon=5, constraints=MPCConstraints(torque=0.1))
    >>> tr = simulate(arm, np.zeros(6), duration=0.05, controller=lambda t, x: np.r_[0.1, 0.0], rate=100.0)
    >>> constraint_violation(ocp, tr)["torque"]
    0.0
    """
    c = problem.constraints
    U = np.asarray(trajectory.u)
    q = np.asarray(trajectory.q)
    out = {"torque": 0.0, "torque_rate": 0.0, "theta": 0.0, "deflection": 0.0}
    if c.torque is not None:
        out["torque"] = float(max(0.0, np.max(np.abs(U) - np.asarray(c.torque))))
    if c.torque_rate is not None and len(U) > 1:
        du = np.abs(np.diff(U, axis=0)) * problem.rate
        out["torque_rate"] = float(max(0.0, np.max(du - np.asarray(c.torque_rate))))
    for i, nm in enumerate(("theta1", "theta2")):
        r = getattr(c, nm)
        if r is not None:
            out["theta"] = max(out["theta"], float(max(0.0, np.max(q[:, i] - r[1]), np.max(r[0] - q[:, i]))))
    if c.deflection is not None:
        w = np.abs(problem.arm.tip_deflections(q))
        out["deflection"] = float(max(0.0, np.max(w - np.asarray(c.deflection))))
    return out
