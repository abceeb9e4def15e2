"""Retiming along the path: the warp's end conditions, its exact Jacobian, and the fast move it
makes feasible (the 0.41 m line in 1.25 s, where the fixed septic law is not: on the exact model
with the links' axial shortening the fixed law still converges in 1.5 s)."""

import numpy as np
import pytest
from scipy.interpolate import BSpline

from flexcontrol import Arm
from flexcontrol.planning import line, plan_inversion
from flexcontrol.planning.retiming import TimeWarp

START, END = (0.5, 0.5), (0.1, 0.6)
#: Move time, s, at which the fixed septic law is infeasible (0.6 mm at best) and retiming converges.
FAST = 1.25


@pytest.fixture(scope="module")
def exact():
    return Arm.from_preset(model="exact")




def test_warp_vanishes_with_three_derivatives_at_both_ends():
    path = line(START, END, 1.5)
    w = TimeWarp(path, np.linspace(-0.1, 1.7, 1801))
    knots = np.concatenate([[0.0] * 5, np.linspace(0.0, 1.5, 16), [1.5] * 5])
    c = np.zeros(len(knots) - 6)
    c[4:-4] = np.random.default_rng(0).normal(size=w.n)
    spl = BSpline(knots, c, 5)
    for t in (0.0, 1.5):
        for order in range(4):
            # exact zeros up to round-off of the B-spline recursion (|c| ~ 1)
            assert abs(spl.derivative(order)(t) if order else spl(t)) < 1e-9, (t, order)
    # samples outside the move are never shifted
    d = w.shift(c[4:-4])
    assert np.all(d[(w.t_move <= 0) | (w.t_move >= 1.5)] == 0.0)


def test_rate_is_the_derivative_of_the_shift():
    w = TimeWarp(line(START, END, 1.5), np.arange(0, 1501) * 1e-3)
    c = 0.01 * np.random.default_rng(1).normal(size=w.n)
    d, r = w.shift(c), w.rate(c)
    # central differences on a 1 ms grid: truncation h^2 |d'''| / 6 ~ 1e-6 for |c| ~ 0.01 s
    assert np.max(np.abs(np.gradient(d, 1e-3)[1:-1] + 1.0 - r[1:-1])) < 1e-5


def test_problem_jacobian_includes_the_warp_columns(exact):
    from flexcontrol.planning.inversion import InversionOptions, _guess, _setup
    from flexcontrol.planning.baselines import computed_torque_plan

    path = line(START, END, 1.5)
    s = _setup(exact, path, InversionOptions())
    pb = s.problem
    w = _guess(s, computed_torque_plan(exact, path), 1.5)
    w[-pb.nw:] = 0.004 * np.random.default_rng(2).normal(size=pb.nw)
    J = pb.jacobian(pb.evaluate(w)).tocsc()
    eps = 1e-6
    for j in range(pb.n_var - pb.nw, pb.n_var):
        e = np.zeros(pb.n_var)
        e[j] = eps
        fd = (pb.evaluate(w + e).r - pb.evaluate(w - e).r) / (2 * eps)
        # central differences: truncation eps^2 |r'''| ~ 1e-12 relative to entries of size |v| ~ 0.5 m/s
        assert np.max(np.abs(J[:, j].toarray().ravel() - fd)) < 1e-6 * max(1.0, np.max(np.abs(fd)))


def test_retiming_makes_the_fast_move_feasible_and_replays(exact):
    # one test (not two sharing a module fixture): under pytest-xdist a shared fixture would be
    # planned again on each worker
    from flexcontrol.model.plant import plant_from_spec
    from flexcontrol.planning.tracking import replay_plan

    path = line(START, END, FAST)
    # the fixed septic law: the constrained optimum misses the 0.1 mm tolerance (it is diagnosed).
    # The damped iteration alone reaches it: it stops when the tip error no longer falls, with the
    # segment joins closed (the SQP of the default order runs its 40 iterations without
    # converging and hands over to the same damped iteration)
    fixed = plan_inversion(exact, path, retime=False, solver="gauss-newton")
    assert not fixed.success and fixed.residual > 1e-4
    assert fixed.status == "infeasible" and fixed.iterations < 40
    assert fixed.info["defect_history"][-1] <= fixed.info["defect_tol"]
    # retimed, in the default order: the SQP does not converge (in 15 iterations, as in the
    # default 40) and the damped iteration from the same start converges in 9, so this is the plan
    # of the default settings (test_default_settings_plan_the_fast_move, slow, checks that)
    retimed = plan_inversion(exact, path, max_iter=15)
    assert retimed.success and retimed.residual <= 1e-4
    info = retimed.info
    assert info["retimed"] and 0 < info["max_time_shift_s"] < 0.05 * path.duration
    # the reference stays on the line's trace: its distance from the line is round-off
    a, b = np.array(START), np.array(END)
    d = retimed.tip_ref - a
    u = (b - a) / np.linalg.norm(b - a)
    assert np.max(np.abs(d[:, 0] * u[1] - d[:, 1] * u[0])) < 1e-12
    # same start and end, at rest, at the same times
    assert np.allclose(retimed.tip_ref[0], a, atol=1e-15) and np.allclose(retimed.tip_ref[-1], b, atol=1e-15)
    k0, k1 = np.searchsorted(retimed.t, [retimed.t_pre, retimed.t_pre + path.duration])
    assert np.allclose(retimed.tip_ref[:k0 + 1], a, atol=1e-12)
    assert np.allclose(retimed.tip_ref[k1:], b, atol=1e-12)
    # a cleaner torque than the fixed law's best attempt, well inside the 1 % high-band target
    assert retimed.peak_torque[0] < fixed.peak_torque[0]
    assert retimed.high_frequency_fraction(10.0) <= 0.01

    # the replay of the retimed plan on the exact plant with a third mode per link
    tr, err = replay_plan(exact, retimed, plant=plant_from_spec(exact, "exact:3"))
    # an unmodelled third mode per link: the target is 1 mm RMS during the move
    assert tr.success and err["tip_rms_move"] < 1e-3 and err["final_tip_error"] < 1e-3


@pytest.mark.slow
def test_default_settings_plan_the_fast_move(exact):
    path = line(START, END, FAST)
    fixed = plan_inversion(exact, path, retime=False)
    assert not fixed.success and fixed.residual > 1e-4
    retimed = plan_inversion(exact, path)
    assert retimed.success and retimed.residual <= 1e-4
    # the plan of the quick test (15 iterations) is this one
    quick = plan_inversion(exact, path, max_iter=15)
    assert quick.iterations == retimed.iterations
    assert np.array_equal(quick.u_ff, retimed.u_ff) and np.array_equal(quick.x_ref, retimed.x_ref)
