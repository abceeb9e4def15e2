"""The shortest-duration search: its result is a verified bracket, and it plans no duration twice."""

import math

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.errors import InputError
from flexcontrol.planning import computed_torque_plan, line, plan_inversion, shortest_duration
from flexcontrol.planning import min_time

LIMIT = (0.8, 0.8)
#: Moves infeasible at their own duration under LIMIT (the rigid computed torque alone needs more
#: than three times it on joint 1) and the iterations each plan gets: a plan within the limits
#: converges in one or two, an infeasible one runs them all. The 7 cm line in 0.4 s is the quick
#: case (plans of about a second); the 0.41 m line in 1.0 s is the move the CLI diagnoses (plans
#: of two seconds and more).
MOVES = [pytest.param(((0.5, 0.5), (0.45, 0.55), 0.4), 8, id="7cm-line"),
         pytest.param(((0.5, 0.5), (0.1, 0.6), 1.0), 15, id="41cm-line", marks=pytest.mark.slow)]


@pytest.fixture(scope="module")
def exact():
    return Arm.from_preset(model="exact")


@pytest.mark.parametrize("move, max_iter", MOVES)
def test_search_gives_a_verified_bracket_and_plans_no_duration_twice(exact, move, max_iter, monkeypatch):
    # one test (not several sharing a module fixture): under pytest-xdist a shared fixture would be
    # planned again on each worker
    start, end, high = move
    path = line(start, end, high)
    settings = dict(torque_limit=LIMIT, max_iter=max_iter)

    # the move is infeasible at its duration, and the plan says which limit binds; the plan is
    # clipped to the limits (the exact penalty leaves at most 0.1 % excess, which the plan
    # removes), so a relative 1e-9 covers the rounding of the comparison only
    failed = plan_inversion(exact, path, **settings)
    assert not failed.success and failed.status == "infeasible" and "torque limit of joint 1" in failed.message
    assert np.all(failed.peak_torque <= np.array(LIMIT) * (1 + 1e-9))

    calls = []
    inner = min_time._plan

    def counting(arm, p, o, initial=None, gn_first=False):
        calls.append(p.duration)
        return inner(arm, p, o, initial, gn_first)

    monkeypatch.setattr(min_time, "_plan", counting)
    r = shortest_duration(exact, path, low=0.5 * high, high=high, rel_tol=0.1, failed=failed, **settings)
    monkeypatch.undo()

    # the duration found is a converged plan within the limits (clipped as above)
    assert r.success and r.plan.success and r.plan.status == "converged"
    assert r.plan.move_duration == r.duration and (r.duration, "converged") in r.trials
    assert np.all(r.plan.peak_torque <= np.array(LIMIT) * (1 + 1e-9))
    assert r.plan.residual <= 1e-4

    # the bracket is as narrow as stated, rel_tol of the duration (1e-9 relative slack: a trial at
    # exactly duration * (1 - rel_tol) closes it), and its infeasible end is honest: the planner
    # fails there from its default start when planned anew
    assert high <= r.infeasible_below < r.duration
    assert r.duration - r.infeasible_below <= 0.1 * r.duration * (1 + 1e-9)
    assert "within 10 %" in r.message
    again = plan_inversion(exact, path.retimed(r.infeasible_below), **settings)
    assert not again.success and (r.infeasible_below, again.status) in r.trials

    # the first trial is the plan handed in; no duration is planned twice; the first guess is the
    # time scaling of the move's limit ratio (at least the rigid computed torque's, which needs
    # sqrt(ratio) times the time to fit the limits; at most twice the failed duration), far above
    # the failed duration, so no plan is spent just above it
    assert r.trials[0] == (high, failed.status)
    assert high not in calls and len(calls) == len(set(calls)) == len(r.trials) - 1
    ratio = float(np.max(computed_torque_plan(exact, path).peak_torque / np.array(LIMIT)))
    assert ratio > 3.0
    assert high * math.sqrt(ratio) * (1 - 1e-9) <= calls[0] <= 2 * high


def test_failed_must_be_an_unconverged_plan_at_high(exact):
    path = line((0.5, 0.5), (0.45, 0.55), 0.4)
    failed = plan_inversion(exact, path, torque_limit=LIMIT, max_iter=1)  # one iteration: not converged
    assert not failed.success
    with pytest.raises(InputError, match="failed"):
        shortest_duration(exact, path, low=0.3, high=0.5, failed=failed, torque_limit=LIMIT, max_iter=1)
    with pytest.raises(InputError, match="rel_tol"):
        shortest_duration(exact, path, rel_tol=1.5, failed=failed, torque_limit=LIMIT, max_iter=1)
