import dataclasses
import json
import math

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.errors import InputError
from flexcontrol.planning.paths import line
from flexcontrol.planning import (FeedforwardPlan, computed_torque_plan, feedback_gain, joint_pd_plan, plan_inversion,
                                  plan_linear, track_plan)

C45 = math.cos(math.pi / 4)


def radial(r0, r1, T=1.5):
    return line((r0 * C45, r0 * C45), (r1 * C45, r1 * C45), T)


@pytest.fixture(scope="module")
def path():
    return radial(0.4, 0.8)


@pytest.fixture(scope="module")
def plan(arm, path):
    return plan_inversion(arm, path)


def stiffened(arm, factor):
    p = arm.parameters
    return Arm(dataclasses.replace(
        p, link1=dataclasses.replace(p.link1, flexural_rigidity=p.link1.flexural_rigidity * factor),
        link2=dataclasses.replace(p.link2, flexural_rigidity=p.link2.flexural_rigidity * factor)))


def test_converges_and_reports(plan):
    assert plan.success and plan.status == "converged" and plan.method == "inversion"
    assert 1 <= plan.iterations <= 40
    hist = plan.info["residual_history"]
    assert len(hist) == plan.iterations + 1 and plan.residual == hist[-1]
    assert plan.residual <= plan.info["tip_tol"] and plan.info["defect_history"][-1] <= plan.info["defect_tol"]


def test_tip_follows_path_on_its_model(arm, plan):
    # independent check: the simulator (DOP853, rtol 1e-8) under the plan's held torques, restarted
    # from the plan's state every 50 ms (the open-loop arm drifts); the plan's own RK4 grid matches
    # it to integration accuracy, so the tip error stays at the plan's residual (< 1e-4 m)
    nq = arm.nq
    worst = 0.0
    for k0 in range(0, len(plan.t) - 51, 50):
        t0 = plan.t[k0]
        tr = simulate(arm, plan.x_ref[k0, :nq], plan.x_ref[k0, nq:], duration=0.05,
                      torque=lambda s, t0=t0: plan.feedforward(s + t0), dt=plan.dt)
        worst = max(worst, float(np.max(np.abs(tr.tip - plan.tip_ref[k0:k0 + 51]))))
    assert worst < 1e-4
    # the plan's own state is consistent with its tip samples
    assert np.max(np.abs(arm.tip_position(plan.x_ref[:, :nq]) - plan.tip_ref)) < 1e-4


def test_pre_and_post_actuation(arm, plan, path):
    assert plan.t_pre > 0.05 and plan.t_post > 0.05
    pre = plan.t < plan.t_pre - 1e-9
    post = plan.t > plan.t_pre + plan.move_duration + 1e-9
    # torque and joint motion before the tip moves, while the tip stays put (to the plan residual)
    assert np.max(np.abs(plan.u_ff[pre])) > 1e-2
    assert np.max(np.abs(plan.x_ref[pre, :2] - plan.x_ref[0, :2])) > 1e-4
    tip = arm.tip_position(plan.x_ref[:, :arm.nq])
    assert np.max(np.abs(tip[pre] - path.start)) < 1e-4
    assert np.max(np.abs(plan.u_ff[post][:-20])) > 1e-3
    assert np.max(np.abs(tip[post] - path.end)) < 1e-4


def test_not_converged_is_reported(arm, path):
    p = plan_inversion(arm, path, max_iter=1)
    assert not p.success and p.status == "not-converged" and p.iterations == 1
    assert "not-converged after 1 iterations" in p.message


def test_rigid_limit(arm, path):
    # as EI grows the plan tends to rigid computed torque (error ~ 1/EI)
    diffs = []
    for f in (1.0, 10.0):
        a = arm if f == 1.0 else stiffened(arm, f)
        p = plan_inversion(a, path)
        ct = computed_torque_plan(a, path)
        k = int(round(p.t_pre / p.dt))
        m = len(ct.t) - 1
        diffs.append((np.max(np.abs(p.x_ref[k:k + m, :2] - ct.x_ref[:m, :2])),
                      np.max(np.abs(p.u_ff[k:k + m] - ct.u_ff[:m]))))
    (dth1, du1), (dth10, du10) = diffs
    assert dth10 < 0.15 * dth1 and du10 < 0.15 * du1
    assert dth10 < 5e-3 and du10 < 0.1 * np.max(np.abs(ct.u_ff))


@pytest.mark.slow
def test_rigid_limit_stiffer(arm, path):
    a = stiffened(arm, 30.0)
    p = plan_inversion(a, path)
    ct = computed_torque_plan(a, path)
    k = int(round(p.t_pre / p.dt))
    m = len(ct.t) - 1
    assert p.success
    assert np.max(np.abs(p.x_ref[k:k + m, :2] - ct.x_ref[:m, :2])) < 2e-3


def test_bad_input_before_solving(arm):
    with pytest.raises(InputError, match=r"leaves the workspace .*t = "):
        plan_inversion(arm, radial(0.6, 1.2))
    with pytest.raises(InputError, match=r"fully-stretched singularity .*t = "):
        plan_inversion(arm, radial(0.6, 0.9998))
    with pytest.raises(InputError, match="max_iter"):
        plan_inversion(arm, radial(0.4, 0.8), max_iter=0)
    with pytest.raises(InputError, match="path"):
        plan_inversion(arm, "line")


def test_tracking_beats_rigid_baseline(arm, path, plan):
    # the same feedback design (the DLQR at the middle of the move) around both feedforwards. The
    # time-varying LQR along the rigid computed-torque plan is not used: that plan is no trajectory
    # of the flexible model (zero deflections under torques that deflect it), and the LQR along it
    # fails its spillover check on exact:4 (a real eigenvalue growing at 1.9 1/s mid-move), which
    # plan_lqr reports with a StabilityWarning (an error under the test settings)
    _, inv = track_plan(arm, plan, feedback_gain(arm, plan, "lqr"))
    ctp = computed_torque_plan(arm, path)
    _, ct = track_plan(arm, ctp, feedback_gain(arm, ctp, "lqr"))
    assert inv["tip_rms_move"] * 20 <= ct["tip_rms_move"]
    assert inv["residual_vibration"] <= 1e-3
    assert inv["tip_max_before"] < 1e-3


def test_lqr_along_the_plan_passes_its_spillover_check(arm, plan):
    # the tracker of the inversion plan is stable on its check plant (two more modes per link)
    # without raising its weights, and tracks on the design model within 1 mm after the move
    from flexcontrol.planning.tracking import plan_lqr

    K, info = plan_lqr(arm, plan, return_info=True)
    assert info["check_plant"] == "exact:4" and info["input_weight_scale"] == 1.0
    # 1/s: measured 1.4e-3; 0.1 1/s is what a damping ratio of 4e-4 removes at 40 Hz (the design
    # layer's SPILLOVER_RADIUS), far inside the check's own allowance (1e-3 damping at 231 Hz: 1.45 1/s)
    assert info["spillover_growth"] < 0.1
    _, inv = track_plan(arm, plan, K)
    assert inv["residual_vibration"] <= 1e-3


@pytest.mark.slow
def test_tracking_near_stretched_arm(arm):
    path = radial(0.55, 0.95)
    plan = plan_inversion(arm, path)
    _, inv = track_plan(arm, plan, feedback_gain(arm, plan, "lqr"))
    ctp = computed_torque_plan(arm, path)
    _, ct = track_plan(arm, ctp, feedback_gain(arm, ctp, "lqr"))
    assert plan.success and inv["tip_rms_move"] * 20 <= ct["tip_rms_move"] and inv["residual_vibration"] <= 1e-3


def test_save_load_round_trip(tmp_path, plan):
    f = plan.save(tmp_path / "p.npz")
    back = FeedforwardPlan.load(f)
    assert back.method == plan.method and back.iterations == plan.iterations
    assert np.array_equal(back.u_ff, plan.u_ff) and np.array_equal(back.x_ref, plan.x_ref)


def test_baselines_still_work(arm, path):
    lin = plan_linear(arm, path)
    ct = computed_torque_plan(arm, path)
    pd = joint_pd_plan(arm, path)
    assert lin.success and lin.t_pre > 0 and ct.t_pre == 0 and np.all(pd.u_ff == 0)


def test_cli_plan_and_replay(tmp_path, capsys):
    from flexcontrol.cli.app import main
    from flexcontrol.planning import replay_plan

    out = tmp_path / "plan.npz"
    args = ["plan", "--from", str(0.4 * C45), str(0.4 * C45), "--to", str(0.8 * C45), str(0.8 * C45),
            "--duration", "1.5", "--out", str(out), "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["success"] and summary["method"] == "inversion" and summary["model"] == "exact" and out.exists()
    plan = FeedforwardPlan.load(out)
    tr, err = replay_plan(Arm.from_preset(), plan, feedback="lqr")
    # replayed on its own (exact) design model: the plan's model residual (<= 0.1 mm tolerance)
    # bounds the tracking error; the final state is regulated to rest at the goal
    assert tr.success and err["design_model"] == "exact"
    assert err["tip_max_move"] < 1e-4 and err["final_tip_error"] < 1e-4


def test_cli_bad_input(capsys):
    from flexcontrol.cli.app import main

    rc = main(["plan", "--from", "0.3", "0.3", "--to", "0.9", "0.9", "--duration", "1.5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: path") and "workspace" in err[0]
    assert main(["plan", "--from", "0.5", "0.5", "--to", "0.1", "0.6", "--duration", "1.5", "--model", "rigid"]) == 2
