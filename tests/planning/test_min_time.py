"""The shortest-duration search: its result is a verified bracket, and it plans no duration twice."""

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.errors import InputError
from flexcontrol.planning import line, plan_inversion, shortest_duration
from flexcontrol.planning import min_time

#: The torque-limited 0.41 m line of tests/planning/test_planning_robust.py: infeasible in 1.0 s
#: (the rigid computed torque alone needs 2.6 N m on joint 1), cheap to plan with 15 iterations.
LIMIT = (0.8, 0.8)
SETTINGS = dict(torque_limit=LIMIT, max_iter=15)


@pytest.fixture(scope="module")
def exact():
    return Arm.from_preset(model="exact")


@pytest.fixture(scope="module")
def path():
    return line((0.5, 0.5), (0.1, 0.6), 1.0)


@pytest.fixture(scope="module")
def failed(exact, path):
    p = plan_inversion(exact, path, **SETTINGS)
    assert not p.success
    return p


def test_search_gives_a_verified_bracket_and_plans_no_duration_twice(exact, path, failed, monkeypatch):
    # one test (not three sharing a module fixture): under pytest-xdist a shared fixture would be
    # planned again on each worker
    calls = []
    inner = min_time._plan

    def counting(arm, p, o, initial=None, gn_first=False):
        calls.append(p.duration)
        return inner(arm, p, o, initial, gn_first)

    monkeypatch.setattr(min_time, "_plan", counting)
    r = shortest_duration(exact, path, low=0.5, high=1.0, rel_tol=0.1, failed=failed, **SETTINGS)
    monkeypatch.undo()

    # the duration found is a converged plan within the limits: the plan is clipped to them (the
    # exact penalty leaves at most 0.1 % excess, which the plan removes), so a relative 1e-9
    # covers the rounding of the comparison only
    assert r.success and r.plan.success and r.plan.status == "converged"
    assert r.plan.move_duration == r.duration and (r.duration, "converged") in r.trials
    assert np.all(r.plan.peak_torque <= np.array(LIMIT) * (1 + 1e-9))
    assert r.plan.residual <= 1e-4

    # the bracket is as narrow as stated, rel_tol of the duration (1e-9 relative slack: a trial at
    # exactly duration * (1 - rel_tol) closes it), and its infeasible end is honest: the planner
    # fails there from its default start when planned anew
    assert 1.0 <= r.infeasible_below < r.duration
    assert r.duration - r.infeasible_below <= 0.1 * r.duration * (1 + 1e-9)
    assert "within 10 %" in r.message
    again = plan_inversion(exact, path.retimed(r.infeasible_below), **SETTINGS)
    assert not again.success and (r.infeasible_below, again.status) in r.trials

    # the first trial is the plan handed in; no duration is planned twice; the time scaling of the
    # move's limit ratio puts the first guess far above 1.0 s (the rigid-body torque needs about
    # sqrt(2.6 / 0.8) = 1.8 times the time), so no plan is spent just above it
    assert r.trials[0] == (1.0, failed.status)
    assert 1.0 not in calls and len(calls) == len(set(calls)) == len(r.trials) - 1
    assert calls[0] > 1.5


def test_failed_must_be_an_unconverged_plan_at_high(exact, path, failed):
    with pytest.raises(InputError, match="failed"):
        shortest_duration(exact, path, low=0.5, high=1.2, failed=failed, **SETTINGS)
    with pytest.raises(InputError, match="rel_tol"):
        shortest_duration(exact, path, rel_tol=1.5, failed=failed, **SETTINGS)
