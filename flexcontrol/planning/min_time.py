"""Continuation in the move time and the shortest feasible duration of a move.

A fast move is a harder inversion than a slow one (deflections and torques grow with the square
of the speed). :func:`~flexcontrol.planning.inversion.continuation` reaches it from a slower move of the same path: it solves
the path at longer durations until one converges, then walks back to the requested one,
starting each solve from the previous plan retimed. :func:`shortest_duration` bisects the move
time between an infeasible and a feasible duration.

Examples
--------
>>> import math
>>> from flexcontrol import Arm
>>> from flexcontrol.planning.paths import line
>>> c = math.cos(math.pi / 4)
>>> path = line((0.4 * c, 0.4 * c), (0.8 * c, 0.8 * c), 1.5)   # needs 0.47 N m on joint 1 in 1.5 s
>>> r = shortest_duration(Arm.from_preset(model="exact"), path, low=1.5, high=2.5, rel_tol=0.2,
...                       torque_limit=(0.3, 1.0))
>>> r.success, 1.5 <= r.infeasible_below < r.duration <= 2.5
(True, True)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from flexcontrol.errors import InputError
from flexcontrol.planning._checks import positive
from flexcontrol.planning.inversion import _plan, continuation  # noqa: F401 (continuation re-exported: it lived here)
from flexcontrol.planning.paths import TipPath

__all__ = ["shortest_duration", "MinTimeResult"]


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
        Longest move time found infeasible, s (the true shortest lies between the two; nan if
        ``max_trials`` ran out before an infeasible one was found).
    plan : FeedforwardPlan or None
        The plan at ``duration``.
    trials : list of (float, str)
        Every duration tried and its status.
    message : str
    """

    success: bool
    duration: float
    infeasible_below: float
    plan: object
    trials: list = field(default_factory=list)
    message: str = ""


def _trial(arm, path, o, near):
    """A plan of ``path`` from the default starting points and, if that fails, from ``near`` (a
    neighbouring duration's plan, retimed): the problem is not convex, and either can end at a
    local optimum above the tolerance where the other does not. The default start comes first:
    a neighbour's plan, scaled to a faster move, starts far outside the limits it was riding."""
    p = _plan(arm, path, o, None)
    if not p.success and near is not None:
        warm = _plan(arm, path, o, near)
        if warm.success:
            return warm
    return p


def shortest_duration(arm, path: TipPath, *, low: float | None = None, high: float | None = None,
                      rel_tol: float = 0.03, max_trials: int = 12, **settings) -> MinTimeResult:
    """Shortest move time of ``path``'s geometry and timing law for which the inversion converges
    within the limits, by bisection (each trial starts from the default starting points, and from
    the nearest feasible plan if that fails). The problem is not convex: "infeasible" means that
    neither start converged, so the result is the shortest duration the planner reaches.

    Parameters
    ----------
    arm : Arm
    path : TipPath
        The geometry; its duration is the first feasible candidate unless ``high`` is given.
    low, high : float, optional
        Bracket, s (default: ``path.duration / 2`` and ``path.duration``; ``high`` is increased
        by factors of 1.5 until feasible, ``low`` is planned too and lowered by factors of 1.5
        until infeasible: neither end is assumed).
    rel_tol : float
        Relative width of the final bracket.
    max_trials : int
        Largest number of plans computed.
    settings
        Options of :func:`~flexcontrol.planning.inversion.plan_inversion`.
    """
    from flexcontrol.planning.inversion import InversionOptions

    o = dataclasses.replace(InversionOptions(), **settings)
    hi = positive("high", high if high is not None else path.duration)
    lo = positive("low", low if low is not None else 0.5 * hi)
    if lo >= hi:
        raise InputError("low", lo, f"must be below high ({hi:g} s)")
    trials, best, lo_known = [], None, False
    while len(trials) < max_trials:
        p = _plan(arm, path.retimed(hi), o, None)
        trials.append((hi, p.status))
        if p.success:
            best = p
            break
        lo, hi, lo_known = hi, hi * 1.5, True
    if best is None:
        return MinTimeResult(False, float("nan"), hi, None, trials,
                             f"no feasible duration up to {hi:.4g} s in {len(trials)} trials")
    while not lo_known and len(trials) < max_trials:  # the lower end must be shown infeasible, not assumed
        p = _trial(arm, path.retimed(lo), o, best)
        trials.append((lo, p.status))
        if not p.success:
            lo_known = True
            break
        hi, best, lo = lo, p, lo / 1.5
    if not lo_known:
        return MinTimeResult(True, hi, float("nan"), best, trials,
                             f"feasible down to {hi:.4g} s; no infeasible duration found in {len(trials)} trials")
    while hi - lo > rel_tol * hi and len(trials) < max_trials:
        mid = 0.5 * (lo + hi)
        p = _trial(arm, path.retimed(mid), o, best)
        trials.append((mid, p.status))
        if p.success:
            hi, best = mid, p
        else:
            lo = mid
    return MinTimeResult(True, hi, lo, best, trials,
                         f"shortest feasible duration {hi:.3f} s (infeasible at {lo:.3f} s; {len(trials)} plans)")
