"""Limits, diagnosis, shortest duration, high-frequency content and feedback around plans."""

import dataclasses
import math

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.errors import InputError
from flexcontrol.planning import (FeedforwardPlan, computed_torque_plan, evaluate_plan, line, plan_inversion, plan_lqr,
                                  shortest_duration, track_plan)
from flexcontrol.planning.shooting import discrete_model

C45 = math.cos(math.pi / 4)


@pytest.fixture(scope="module")
def exact():
    return Arm.from_preset(model="exact")


@pytest.fixture(scope="module")
def diagonal():
    return line((0.4 * C45, 0.4 * C45), (0.8 * C45, 0.8 * C45), 1.5)


@pytest.fixture(scope="module")
def plan(exact, diagonal):
    return plan_inversion(exact, diagonal)


def test_step_jacobians_match_finite_differences(exact):
    dm = discrete_model(exact, 1e-3, 1)
    rng = np.random.default_rng(1)
    x = exact.rest_state([0.3, 1.2])
    x[2:6] = 0.01 * rng.normal(size=4)
    x[6:] = 0.1 * rng.normal(size=6)
    u = np.array([[0.3, -0.1]])
    _, S = dm.rollout(x[None], u[None])
    A, B = dm.jacobians(S[:, 0], u)
    step = lambda xx, uu: dm.rollout(xx[None], uu[None, None])[0][0, 1]
    eps = 1e-6
    Afd = np.stack([(step(x + eps * e, u[0]) - step(x - eps * e, u[0])) / (2 * eps) for e in np.eye(12)], axis=1)
    Bfd = np.stack([(step(x, u[0] + eps * e) - step(x, u[0] - eps * e)) / (2 * eps) for e in np.eye(2)], axis=1)
    # central differences: truncation ~ eps^2 |x'''| plus round-off ~ 1e-16 / eps, relative to |A| ~ 40
    assert np.max(np.abs(A[0] - Afd)) < 1e-6 * np.max(np.abs(A[0]))
    assert np.max(np.abs(B[0] - Bfd)) < 1e-6 * np.max(np.abs(B[0]))


def test_converges_fast_and_clean(plan):
    assert plan.success and plan.iterations <= 10
    assert plan.residual <= 1e-4
    # the high-pass penalty keeps the torque's content above 10 Hz (the zero-dynamics ripple and the
    # fast pre/post-actuation transients) at most 1 % of its RMS (the target)
    assert plan.high_frequency_fraction(10.0) <= 0.01
    assert plan.info["model"] == "exact"


def test_torque_limit_is_a_constraint(exact, diagonal, plan):
    lim = 0.8 * plan.peak_torque[0]
    # eight iterations: the plan without the limit converges in three, an infeasible one runs
    # them all
    p = plan_inversion(exact, diagonal, torque_limit=(lim, 10.0), max_iter=8)
    # either the limit is met by a converged plan or the plan reports the limit as binding
    if p.success:
        assert p.peak_torque[0] <= lim * (1 + 1e-9)
    else:
        assert p.status == "infeasible" and "torque limit of joint 1" in p.message


@pytest.mark.slow
def test_shortest_duration_brackets_the_limit(exact):
    path = line((0.5, 0.5), (0.1, 0.6), 1.0)
    lim = (0.8, 0.8)
    r = shortest_duration(exact, path, low=1.0, high=2.5, rel_tol=0.1, torque_limit=lim, max_iter=15)
    # the bracket is consistent: infeasible below, a converged plan within the limits at the duration
    assert r.success and 1.0 <= r.infeasible_below < r.duration <= 2.5
    assert r.duration - r.infeasible_below <= 0.1 * r.duration
    assert r.plan.success and np.all(r.plan.peak_torque <= np.array(lim) * (1 + 1e-9))


def test_feedback_does_not_worsen_nominal_tracking(exact, plan):
    _, open_loop = track_plan(exact, plan, np.zeros((2, 12)))
    _, closed = track_plan(exact, plan, plan_lqr(exact, plan))
    # on its design model the plan is exact up to the integration error; the tracker acts on that
    # error only, so it may not add more than 5 % (or 1 um) to it
    assert closed["tip_rms_move"] <= 1.05 * open_loop["tip_rms_move"] + 1e-6
    assert closed["tip_rms_move"] < 2e-5


def test_replay_on_other_plants_beats_rigid_computed_torque(exact, diagonal, plan):
    from flexcontrol.model.plant import plant_from_spec

    p = exact.parameters
    soft = Arm(dataclasses.replace(p, link1=dataclasses.replace(p.link1, flexural_rigidity=0.9),
                                   link2=dataclasses.replace(p.link2, flexural_rigidity=0.9)), model="exact")
    res = evaluate_plan(exact, plan, {"3+3": plant_from_spec(exact, "exact:3"), "EI-10%": soft},
                        baseline=computed_torque_plan(exact, diagonal))
    for name, row in res.items():
        assert row["plan"]["success"] and row["baseline"]["success"], name
        assert row["plan"]["tip_rms_move"] * 5 <= row["baseline"]["tip_rms_move"], name
        # the LQR along the plan passes its spillover check; along the rigid plan (no trajectory of
        # the flexible arm) no raise of its weights does, and the result says so instead of warning
        assert row["plan"]["feedback_check"]["check_passed"] is True
        assert row["baseline"]["feedback_check"]["check_passed"] is False
    # an unmodelled third mode per link changes the replay by less than 1 mm RMS (the target)
    assert res["3+3"]["plan"]["tip_rms_move"] < 1e-3


def test_tracker_protocol(exact, plan):
    from flexcontrol.planning.tracking import PlanTracker

    t = PlanTracker(plan, arm=exact)
    assert t.rate == plan.rate and t.sensor is None and t.arm is exact
    loop = t.loop()
    assert not callable(loop) and loop.arm is exact and loop.rate == plan.rate
    assert np.allclose(t(0.0, plan.x_ref[0]), plan.u_ff[0])
    assert np.allclose(t.feedforward(plan.t[:5]), plan.u_ff[:5])
    assert np.allclose(t.controller(0.0, plan.x_ref[0]), 0.0)
    with pytest.raises(InputError, match="gain"):
        t.__class__(plan, np.zeros((3, 12)))


def test_paths_elbows_and_arcs(exact):
    from flexcontrol.planning import arc

    neg = plan_inversion(exact, line((0.6, -0.2), (0.6, 0.2), 2.0), elbow="negative")
    assert neg.success and np.all(neg.x_ref[:, 1] < 0)
    a = plan_inversion(exact, arc((0.0, 0.0), 0.6, 0.2, 0.8, 2.0))
    assert a.success and a.residual <= 1e-4
    with pytest.raises(InputError, match="singularity"):
        plan_inversion(exact, line((0.6, 0.0), (0.9999, 0.0), 1.5))


def test_retimed_sampled_path():
    from flexcontrol.planning import sampled

    t = np.linspace(0.0, 1.0, 11)
    p = sampled(t, np.stack([0.5 + 0.1 * t ** 3, 0.2 * t], axis=1))
    q = p.retimed(2.0)
    assert q.duration == 2.0
    assert np.allclose(q.position([1.0, 2.0]), p.position([0.5, 1.0]), atol=1e-12)


def test_unknown_option():
    with pytest.raises(InputError, match="unknown option"):
        plan_inversion(Arm.from_preset(), line((0.5, 0.5), (0.1, 0.6), 2.0), knots=3)


@pytest.mark.slow
def test_cli_diagnoses_an_infeasible_move(capsys):
    from flexcontrol.cli.app import main

    rc = main(["plan", "--from", "0.5", "0.5", "--to", "0.1", "0.6", "--duration", "1.0", "--torque-limit", "0.8", "0.8",
               "--max-iter", "15"])
    out = capsys.readouterr().out
    assert rc == 1 and "infeasible" in out and "torque limit of joint" in out
    assert "shortest feasible duration" in out


@pytest.mark.slow
def test_shortest_duration_checks_its_lower_end(exact, diagonal):
    # both given ends are feasible here: the lower one must be planned, not assumed infeasible
    r = shortest_duration(exact, diagonal, low=2.2, high=2.5, rel_tol=0.1, torque_limit=(0.3, 1.0))
    assert (2.2, "converged") in r.trials
    assert r.success and r.infeasible_below < r.duration < 2.2
    assert any(d == r.infeasible_below and s != "converged" for d, s in r.trials)


def test_cli_fastest_is_for_the_inversion_only(capsys):
    from flexcontrol.cli.app import main

    rc = main(["plan", "--from", "0.5", "0.5", "--to", "0.1", "0.6", "--duration", "2.0", "--fastest",
               "--method", "rigid-computed-torque"])
    assert rc == 2 and "--fastest applies to --method inversion only" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_fastest_writes_the_plan_at_the_shortest_duration(tmp_path, capsys):
    from flexcontrol.cli.app import main
    from flexcontrol.planning import FeedforwardPlan

    out = tmp_path / "p.npz"
    rc = main(["plan", "--from", "0.5", "0.5", "--to", "0.1", "0.6", "--duration", "2.0", "--fastest", "--json",
               "--out", str(out)])
    import json

    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["success"]
    plan = FeedforwardPlan.load(out)
    assert plan.move_duration == pytest.approx(summary["shortest_duration"]["duration_s"], abs=1e-12)
    assert summary["shortest_duration"]["infeasible_below_s"] < plan.move_duration < 2.0


def test_spillover_check_keeps_a_plant_with_more_modes_stable(exact, plan):
    from flexcontrol import simulate
    from flexcontrol.model.plant import plant_from_spec
    from flexcontrol.planning.tracking import PLAN_LQR_MIN_DAMPING, PlanTracker, spillover_growth, tracking_errors

    four = plant_from_spec(exact, "exact:4")
    raw = plan_lqr(exact, plan, input_rate=None, extra_modes=None)
    # the static-gain LQR destabilises the 4th modes (growth far above what damping 1e-3 removes) ...
    g_raw, w_max = spillover_growth(exact, plan, raw, four)
    assert g_raw > 100 * PLAN_LQR_MIN_DAMPING * w_max
    # the unstable 4th modes grow from the start (an e-fold in about 1.5 ms) until the geometric
    # stiffening of the shortened links bounds them (or the run leaves the model's range): the
    # tip is centimetres off within the first 0.3 s of the move (measured 17 mm at most; 0.1 um at
    # 10 ms, 1 mm when the move starts; 27 mm over the whole run). The loop of track_plan, run for
    # that part of the plan only: the rest of the run (the stiff, bounded oscillation) is what makes
    # a whole run slow
    n = int(round((plan.t_pre + 0.3) * plan.rate))
    q0 = np.zeros(four.nq)
    q0[:2] = plan.q0[:2]
    tr_raw = simulate(four, q0, duration=n / plan.rate, controller=PlanTracker(plan, raw, arm=exact).loop())
    assert not tr_raw.success or tracking_errors(plan, tr_raw)["tip_max_move"] > 1e-2
    # ... the check makes it gentler until they are stable ...
    K_static, info = plan_lqr(exact, plan, input_rate=None, return_info=True)
    assert info["check_plant"] == "exact:4" and info["input_weight_scale"] > 1.0
    assert info["spillover_growth"] <= PLAN_LQR_MIN_DAMPING * w_max
    # ... and the default, which penalises the feedback's increments, is stable as designed
    K, info = plan_lqr(exact, plan, return_info=True)
    assert K.shape == (len(plan.t), 2, 14) and info["input_weight_scale"] == 1.0
    assert info["spillover_growth"] <= PLAN_LQR_MIN_DAMPING * w_max
    for gain in (K_static, K):
        tr, err = track_plan(exact, plan, gain, plant=four)
        assert tr.success and err["tip_rms_move"] < 1e-4


def test_tracker_with_input_rate_state(exact, plan):
    from flexcontrol.planning import PlanTracker

    K = plan_lqr(exact, plan, extra_modes=None)
    t = PlanTracker(plan, K, arm=exact)
    dx = np.zeros(12)
    dx[0] = 1e-3
    du, out = np.zeros(2), []
    for k in range(3):
        du = du - K[k] @ np.concatenate([dx, du])
        out.append(t.controller(k / plan.rate, plan.x_ref[k] + dx))
    assert np.allclose(out[-1], du, rtol=0, atol=1e-15)
    t.reset()
    assert np.allclose(t.controller(0.0, plan.x_ref[0] + dx), -K[0] @ np.concatenate([dx, np.zeros(2)]), rtol=0, atol=1e-15)


def test_a_move_within_the_limits_is_planned_under_them(exact):
    """A 7 cm move in 1.09 s needs 0.21 N m: under limits of 0.8 N m it is feasible and must be
    planned so. The limit rows rank the starts by their torque spikes (the linear inversion's
    reach several N m) and stall the limited iteration; the planner then solves without them and
    keeps that plan, whose torques stay within the limits."""
    path = line((0.5, 0.5), (0.45, 0.55), 1.09)
    lim = np.array([0.8, 0.8])
    free = plan_inversion(exact, path, torque_limit=(1e3, 1e3), max_iter=8)
    assert free.success and np.all(free.peak_torque < 0.5 * lim)   # the premise: far inside the limits
    p = plan_inversion(exact, path, torque_limit=tuple(lim), max_iter=8)
    assert p.success and p.status == "converged" and np.all(p.peak_torque <= lim)
    assert p.residual <= 1e-4
