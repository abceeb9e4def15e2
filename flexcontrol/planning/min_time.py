"""Continuation in the move time and the shortest feasible duration of a move.

A fast move is a harder inversion than a slow one (deflections and torques grow with the square
of the speed). :func:`~flexcontrol.planning.inversion.continuation` reaches it from a slower move of the same path: it solves
the path at longer durations until one converges, then walks back to the requested one,
starting each solve from the previous plan retimed. :func:`shortest_duration` searches the move
time between an infeasible and a feasible duration.

How the search saves plans. A plan that rides a limit is the expensive kind (the iterations
creep along the limit; an infeasible one runs them all), so the search spends as few of them
as it can:

* The first guess above an infeasible duration ``T`` comes from time scaling: at ``T / s`` the
  rigid-body torques and the quasi-static deflections of the same move shrink by ``s^2``, so
  ``T * sqrt(ratio)`` brings the largest limit ratio of the move's cheap estimates (rigid
  computed torque against the torque limits, the linear stable inversion's deflections against
  the deflection bound) to one. Below a feasible plan the same scaling of that plan's own limit
  ratio gives the next guess.
* Once both ends are known the next trial is the duration just within the tolerance of the
  feasible end (``hi * (1 - rel_tol)``): if it fails the search is done, if it converges the
  next step down is twice as long (never past the bracket's midpoint, which is plain bisection).
* Each trial is :func:`~flexcontrol.planning.inversion.plan_inversion`'s default start with the
  damped iteration first and the SQP only if that fails (a plan that rides a limit converges in
  the damped iteration, which the default order runs only after forty SQP iterations); a trial
  fails only if both iterations fail, so ``plan_inversion`` fails at an infeasible end too.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.planning.paths import line
>>> path = line((0.5, 0.5), (0.45, 0.55), 0.6)   # a 7 cm move: needs 1.2 N m on joint 1 in 0.6 s
>>> r = shortest_duration(Arm.from_preset(model="exact"), path, rel_tol=0.5, torque_limit=(0.8, 0.8),
...                       max_iter=15)      # a coarse bracket: two plans
>>> r.success, 0.6 <= r.infeasible_below < r.duration <= 1.2
(True, True)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.planning._checks import positive
from flexcontrol.planning.inversion import _plan, continuation  # noqa: F401 (continuation re-exported: it lived here)
from flexcontrol.planning.paths import TipPath
from flexcontrol.planning.plan import FeedforwardPlan

__all__ = ["shortest_duration", "MinTimeResult"]

#: Slack on the bracket width test (a trial at exactly ``hi * (1 - rel_tol)`` closes the bracket).
_WIDTH_SLACK = 1e-9


@dataclass(frozen=True)
class MinTimeResult:
    """Outcome of :func:`shortest_duration`.

    Attributes
    ----------
    success : bool
        A feasible duration was found.
    duration : float
        Shortest move time found feasible, s (nan without success).
    infeasible_below : float
        Longest move time found infeasible below ``duration``, s (the true shortest lies between
        the two; nan if ``max_trials`` ran out before an infeasible one was found).
    plan : FeedforwardPlan or None
        The plan at ``duration`` (converged within the limits).
    trials : list of (float, str)
        Every duration tried, s, and its status, in order.
    message : str
        One line stating the result, the bracket's relative width and the number of plans.
    """

    success: bool
    duration: float
    infeasible_below: float
    plan: object
    trials: list = field(default_factory=list)
    message: str = ""


def _limits(arm, o):
    """Torque limits (2,) N m or None, and the deflection bound of each link (2,) m, as the planner
    applies them."""
    from flexcontrol.model.arm import DEFAULT_MAX_DEFLECTION
    from flexcontrol.planning.inversion import DEFLECTION_MARGIN

    ulim = o.torque_limit if o.torque_limit is not None else arm.parameters.limits.torque
    frac = DEFLECTION_MARGIN * DEFAULT_MAX_DEFLECTION if o.max_deflection is None else o.max_deflection
    return (None if ulim is None else np.asarray(ulim, dtype=float)), frac * np.asarray(arm.lengths, dtype=float)


def _demand_ratio(arm, path: TipPath, o) -> float:
    """Largest limit ratio of two cheap estimates of the move (the rigid computed torque against the
    torque limits, the linear stable inversion's link deflections against the deflection bound);
    both scale as ``1 / T^2`` with the move time. nan if neither is available."""
    from flexcontrol.planning.baselines import computed_torque_plan
    from flexcontrol.planning.inversion import deflection_matrix
    from flexcontrol.planning.linear_inversion import plan_linear

    ulim, wmax = _limits(arm, o)
    ratios = []
    if ulim is not None:
        ratios.append(float(np.max(computed_torque_plan(arm, path, dt=o.dt, elbow=o.elbow).peak_torque / ulim)))
    try:
        lin = plan_linear(arm, path, dt=o.dt, tol=o.tol, elbow=o.elbow)
    except InputError:
        lin = None
    if lin is not None:
        defl = np.max(np.abs(lin.x_ref[:, 2:arm.nq] @ deflection_matrix(arm)), axis=0)
        ratios.append(float(np.max(defl / wmax)))
    ratios = [r for r in ratios if math.isfinite(r)]
    return max(ratios) if ratios else float("nan")


def _usage_ratio(arm, plan: FeedforwardPlan, o) -> float:
    """Largest ratio of a converged plan's peak torque and deflection to their limits (<= 1)."""
    ulim, wmax = _limits(arm, o)
    ratios = [float(np.max(np.asarray(plan.info["peak_deflection_m"]) / wmax))]
    if ulim is not None:
        ratios.append(float(np.max(plan.peak_torque / ulim)))
    return max(ratios)


class _Search:
    """State of :func:`shortest_duration`: the bracket, the best plan and the trials."""

    def __init__(self, arm, path, o, low, rel_tol, max_trials):
        self.arm, self.path, self.o, self.low = arm, path, o, low
        self.rel_tol, self.max_trials = rel_tol, max_trials
        self.lo = self.hi = self.best = None
        self.trials, self.low_tried, self.streak = [], False, 0  # streak: feasible trials in a row

    def record(self, T, plan):
        self.trials.append((T, plan.status))
        self.low_tried = self.low_tried or T <= self.low * (1 + _WIDTH_SLACK)
        if plan.success:
            self.hi, self.best, self.streak = T, plan, self.streak + 1
        else:
            self.lo, self.streak = T, 0

    def trial(self, T, gn_first):
        self.record(T, _plan(self.arm, self.path.retimed(T), self.o, None, gn_first=gn_first))

    def done(self) -> bool:
        if len(self.trials) >= self.max_trials:
            return True
        return (self.lo is not None and self.hi is not None
                and self.hi - self.lo <= self.rel_tol * self.hi * (1 + _WIDTH_SLACK))

    def _up(self) -> float:
        """Next duration above the longest infeasible one (no feasible plan yet)."""
        lo, tol = self.lo, self.rel_tol
        if len(self.trials) == 1:  # the first step: time scaling of the move's limit ratio
            r = _demand_ratio(self.arm, self.path.retimed(lo), self.o)
            if math.isfinite(r) and r > 1.0:
                return min(max(lo * math.sqrt(r), lo * (1 + 2 * tol)), 2.0 * lo)
        return lo * 1.5

    def _down(self) -> float:
        """Next duration below the shortest feasible one (no infeasible plan below it yet): the time
        scaling of its limit ratio (or a step), at most a factor 1.5 lower, never below an untried
        ``low``."""
        hi, tol = self.hi, self.rel_tol
        r = _usage_ratio(self.arm, self.best, self.o)
        x = hi * math.sqrt(r) if r < (1 - tol) ** 2 else hi * (1 - tol * 2 ** max(self.streak - 1, 0))
        x = max(x, hi / 1.5)
        if not self.low_tried and x < self.low:
            x = self.low
        return x

    def next_duration(self) -> tuple[float, bool]:
        """The next trial's duration, s, and whether it runs the damped iteration first (a guess
        expected to converge) or the default order (a trial that closes the bracket, where an
        infeasible move often ends the SQP stationary early)."""
        if self.hi is None:
            return self._up(), True
        if self.lo is None:
            return self._down(), True
        hi, tol = self.hi, self.rel_tol
        r = _usage_ratio(self.arm, self.best, self.o)
        x = hi * math.sqrt(r) if r < (1 - tol) ** 2 else hi * (1 - tol)
        return max(x, 0.5 * (self.lo + hi)), False


def _result(S: _Search) -> MinTimeResult:
    n, pct = len(S.trials), f"{100 * S.rel_tol:.3g} %"
    if S.best is None:
        return MinTimeResult(False, float("nan"), S.lo, None, S.trials,
                             f"no feasible duration up to {S.lo:.4g} s in {n} trials")
    if S.lo is None:
        return MinTimeResult(True, S.hi, float("nan"), S.best, S.trials,
                             f"feasible down to {S.hi:.4g} s; no infeasible duration found in {n} trials")
    return MinTimeResult(True, S.hi, S.lo, S.best, S.trials,
                         f"shortest feasible duration {S.hi:.3f} s (infeasible at {S.lo:.3f} s, within {pct}; "
                         f"{n} plans)")


def shortest_duration(arm, path: TipPath, *, low: float | None = None, high: float | None = None,
                      rel_tol: float = 0.03, max_trials: int = 12, failed: FeedforwardPlan | None = None,
                      **settings) -> MinTimeResult:
    """Shortest move time of ``path``'s geometry and timing law for which the inversion converges
    within the limits (see the module docstring for the search). Every end of the bracket is
    planned, none assumed: the duration returned is that of a converged plan within the limits,
    and at ``infeasible_below`` the planner fails from its default start. The problem is not
    convex, so the result is the shortest duration the planner reaches.

    Parameters
    ----------
    arm : Arm
    path : TipPath
        The geometry; its duration is the first candidate unless ``high`` is given.
    low, high : float, optional
        First bracket, s (default: ``path.duration / 2`` and ``path.duration``). ``high`` is
        planned first; above an infeasible ``high`` the search goes up (time scaling, then
        factors of 1.5), below a feasible one down, and ``low`` is planned before any shorter
        duration is.
    rel_tol : float
        Largest relative width of the final bracket, ``(duration - infeasible_below) / duration``.
    max_trials : int
        Largest number of plans in ``trials`` (``failed`` included).
    failed : FeedforwardPlan, optional
        A plan of ``path`` at ``high`` that did not converge (e.g. the one being diagnosed), with
        the same settings: the first trial, not planned again.
    settings
        Options of :func:`~flexcontrol.planning.inversion.plan_inversion`.

    Returns
    -------
    MinTimeResult

    Raises
    ------
    InputError
        For a bad bracket, tolerance or ``failed`` plan.
    """
    from flexcontrol.planning.inversion import InversionOptions

    o = dataclasses.replace(InversionOptions(), **settings)
    hi = positive("high", high if high is not None else path.duration)
    lo = positive("low", low if low is not None else 0.5 * hi)
    if lo >= hi:
        raise InputError("low", lo, f"must be below high ({hi:g} s)")
    if not 0 < positive("rel_tol", rel_tol) < 1:
        raise InputError("rel_tol", rel_tol, "must lie in (0, 1)")
    S = _Search(arm, path, o, lo, rel_tol, max_trials)
    if failed is not None:
        if not isinstance(failed, FeedforwardPlan) or failed.success or abs(failed.move_duration - hi) > 1e-9 * hi:
            raise InputError("failed", getattr(failed, "move_duration", failed),
                             f"must be a plan of the path at high ({hi:g} s) that did not converge")
        S.record(hi, failed)
    else:
        S.trial(hi, False)
    while not S.done():
        S.trial(*S.next_duration())
    return _result(S)
