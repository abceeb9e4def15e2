"""Iterations for the inversion's problem: Gauss-Newton SQP (default) and Levenberg-Marquardt.

:func:`solve_constrained` (``"sqp"``) keeps the segment joins and the boundary conditions as
equality constraints: each iteration solves the KKT system of the Gauss-Newton model of the
objective rows (tip, high-pass, limit penalties) with the constraint rows linearised, by a sparse
LU factorisation, and backtracks on an l1 merit function. It ends ``"stationary"`` when the
constraints hold and the tip error stops falling above the tolerance: the best tip error of
the constrained problem is then known, and the move is not feasible at that tolerance.

:func:`solve_least_squares` (``"gauss-newton"``) treats every block as a weighted residual:

each iteration solves the sparse normal equations ``(H + mu diag(H)) dw = -g`` (``H = J^T J``
plus the problem's constant quadratic terms, ``g`` the gradient) by a
sparse LU factorisation and accepts the step if the cost falls; a rejected step (or one whose
rollout leaves the model's validity and turns non-finite) raises the damping ``mu`` tenfold, an
accepted one lowers it. The iteration ends converged when the tolerances hold, stalled when no
damping gives descent, the cost stops falling, or the tip error and the segment mismatch stop
falling by the rule that ends the SQP ``"stationary"`` (:func:`_stalled`), or at the iteration
limit. The last rule matters for the shortest-duration search
(:func:`flexcontrol.planning.min_time.shortest_duration`): a move faster than the arm can follow
leaves the damped iteration creeping at a tip error several times the tolerance for all its
remaining iterations.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["SolverResult", "solve_least_squares", "solve_constrained", "SOLVERS"]


@dataclass
class SolverResult:
    """Outcome of :func:`solve_least_squares`."""

    status: str
    iterations: int
    ev: object
    tip_history: list = field(default_factory=list)
    defect_history: list = field(default_factory=list)


def _converged(ev, tip_tol, defect_tol, limit_tol) -> bool:
    return (ev.tip_error <= tip_tol and ev.defect <= defect_tol and ev.torque_excess <= limit_tol
            and ev.deflection_excess <= limit_tol * 1e-2 and ev.rate_excess <= 1e-3)


def _step(problem, ev, mu):
    """A descent step by damped normal equations, or None; returns (evaluation, mu)."""
    from scipy.sparse.linalg import splu

    J = problem.jacobian(ev)
    H = (J.T @ J + problem.extra_hessian).tocsc()
    g = J.T @ ev.r + problem.extra_hessian @ ev.w
    dH = sp.diags(H.diagonal() + 1e-30)
    for _ in range(12):
        try:
            dw = splu((H + mu * dH).tocsc()).solve(-g)
        except RuntimeError:
            mu *= 10.0
            continue
        ev2 = problem.evaluate(ev.w + dw)
        if np.isfinite(ev2.cost) and ev2.cost < ev.cost:
            return ev2, max(mu / 10.0, 1e-12)
        mu *= 10.0
    return None, mu


def solve_least_squares(problem, w0, *, max_iter: int, tip_tol: float, defect_tol: float,
                        limit_tol: float) -> SolverResult:
    """Minimise ``problem``'s residuals from ``w0`` (see the module docstring).

    ``status`` is ``"converged"``, ``"not-converged"`` (iteration limit), ``"stalled"`` (no
    descent, or no progress: see the module docstring) or ``"diverged"`` (the starting point
    gives non-finite residuals).
    """
    ev = problem.evaluate(w0)
    res = SolverResult("not-converged", 0, ev, [ev.tip_error], [ev.defect])
    if not np.isfinite(ev.cost):
        res.status = "diverged"
        return res
    mu = 1e-8
    while not (_converged(ev, tip_tol, defect_tol, limit_tol) and res.iterations > 0):
        if res.iterations >= max_iter:
            return res
        res.iterations += 1
        ev2, mu = _step(problem, ev, mu)
        if ev2 is None:
            res.status = "stalled"
            return res
        small = ev2.cost > ev.cost * (1 - 1e-6)
        ev = res.ev = ev2
        res.tip_history.append(ev.tip_error)
        res.defect_history.append(ev.defect)
        if not _converged(ev, tip_tol, defect_tol, limit_tol) and (small or _stalled(res, ev, defect_tol)):
            res.status = "stalled"
            return res
    res.status = "converged"
    return res


def _kkt_step(problem, ev, mu):
    """Gauss-Newton SQP step: the objective rows linearised in least squares, the constraint rows
    (start, segment joins, end) linearised as equalities; returns (step, multipliers)."""
    from scipy.sparse.linalg import splu

    J = problem.jacobian(ev).tocsr()
    con = problem.constraint_rows
    obj = np.setdiff1d(np.arange(J.shape[0]), con)
    Jo, A = J[obj], J[con] / problem.w_con
    ro, c = ev.r[obj], ev.r[con] / problem.w_con
    H = (Jo.T @ Jo + problem.extra_hessian).tocsc()
    H = H + mu * sp.diags(H.diagonal() + 1e-12)
    g = Jo.T @ ro + problem.extra_hessian @ ev.w
    K = sp.bmat([[H, A.T], [A, -1e-14 * sp.eye(A.shape[0])]]).tocsc()
    rhs = -np.concatenate([g, c])
    lu = splu(K)
    sol = lu.solve(rhs)
    sol += lu.solve(rhs - K @ sol)  # one step of iterative refinement (the KKT matrix is badly scaled)
    return sol[:len(g)], sol[len(g):], c


def _merit(problem, ev, rho):
    con = problem.constraint_rows
    obj = np.setdiff1d(np.arange(len(ev.r)), con)
    f = 0.5 * float(np.sum(ev.r[obj] ** 2)) + 0.5 * float(ev.w @ (problem.extra_hessian @ ev.w))
    return f + rho * float(np.sum(np.abs(ev.r[con]))) / problem.w_con


def _stalled(res, ev, defect_tol) -> bool:
    """The largest tip error has changed by less than 1 % over the last five iterations, and the
    constraints hold or their violation has stalled too (by 1 %): the constrained problem's optimum
    is above the tip tolerance, or a limit's exact penalty holds the joins open (the limit binds)."""
    h, d = res.tip_history, res.defect_history
    if len(h) < 8 or max(h[-5:]) - min(h[-5:]) >= 0.01 * h[-1]:
        return False
    return ev.defect <= defect_tol or max(d[-5:]) - min(d[-5:]) < 0.01 * d[-1]


def solve_constrained(problem, w0, *, max_iter: int, tip_tol: float, defect_tol: float,
                      limit_tol: float) -> SolverResult:
    """Minimise the objective rows subject to the constraint rows (Gauss-Newton SQP with an l1
    merit function and backtracking); statuses as :func:`solve_least_squares`, plus
    ``"stationary"`` when the steps vanish with the tip tolerance unmet (the best tip error of the
    constrained problem is above it)."""
    ev = problem.evaluate(w0)
    res = SolverResult("not-converged", 0, ev, [ev.tip_error], [ev.defect])
    if not np.isfinite(ev.cost):
        res.status = "diverged"
        return res
    rho, mu = 1.0, 1e-10
    while not (_converged(ev, tip_tol, defect_tol, limit_tol) and res.iterations > 0):
        if res.iterations >= max_iter:
            return res
        res.iterations += 1
        try:
            d, lam, c = _kkt_step(problem, ev, mu)
        except RuntimeError:
            mu = mu * 100 + 1e-8
            continue
        rho = max(rho, 2.0 * float(np.max(np.abs(lam))))
        m0 = _merit(problem, ev, rho)
        pred = float(np.sum(np.abs(c)))
        alpha, ev2 = 1.0, None
        for _ in range(12):
            trial = problem.evaluate(ev.w + alpha * d)
            if np.isfinite(trial.cost) and _merit(problem, trial, rho) < m0 - 1e-4 * alpha * rho * pred:
                ev2 = trial
                break
            alpha *= 0.5
        if ev2 is None:
            if np.max(np.abs(d)) < 1e-9 * (1 + np.max(np.abs(ev.w))):
                res.status = "stationary"
                return res
            mu = mu * 100 + 1e-8
            continue
        ev = res.ev = ev2
        res.tip_history.append(ev.tip_error)
        res.defect_history.append(ev.defect)
        if not _converged(ev, tip_tol, defect_tol, limit_tol) and _stalled(res, ev, defect_tol):
            res.status = "stationary"
            return res
    res.status = "converged"
    return res


#: Iterations by name.
SOLVERS = {"sqp": solve_constrained, "gauss-newton": solve_least_squares}
