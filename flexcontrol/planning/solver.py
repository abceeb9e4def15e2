"""Gauss-Newton (Levenberg-Marquardt) iteration for the inversion's least-squares problem.

Each iteration solves the sparse normal equations ``(H + mu diag(H)) dw = -g`` (``H = J^T J``
plus the problem's constant quadratic terms, ``g`` the gradient) by a
sparse LU factorisation and accepts the step if the cost falls; a rejected step (or one whose
rollout leaves the model's validity and turns non-finite) raises the damping ``mu`` tenfold, an
accepted one lowers it. The iteration ends converged when the tolerances hold, stalled when no
damping gives descent or the cost stops falling, or at the iteration limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["SolverResult", "solve_least_squares"]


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
            and ev.deflection_excess <= limit_tol * 1e-2)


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

    ``status`` is ``"converged"``, ``"not-converged"`` (iteration limit), ``"stalled"`` or
    ``"diverged"`` (the starting point gives non-finite residuals).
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
        if small and not _converged(ev, tip_tol, defect_tol, limit_tol):
            res.status = "stalled"
            return res
    res.status = "converged"
    return res
