"""Tests of flexcontrol.mpc: the problem, linear MPC (DAQP / OSQP) and nonlinear MPC (IPOPT, RTI)."""

import numpy as np
import pytest

from flexcontrol import Arm, InputError, simulate
from flexcontrol.mpc.metrics import closed_loop_cost, constraint_violation
from flexcontrol.mpc.problem import MPCConstraints, MPCProblem, MPCWeights, OSQPSettings
from flexcontrol.mpc.linear import LinearMPC
from flexcontrol.mpc.nonlinear import NonlinearMPC

LIMIT = (0.3, 0.15)  # N m: binds during the manoeuvres below (unconstrained LQR asks for > 1 N m)
TARGET = (0.2, 0.1)  # rad
RATE = 100.0  # Hz


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


def _ocp(arm, horizon=12, **kw):
    kw.setdefault("constraints", MPCConstraints(torque=LIMIT))
    return MPCProblem.create(arm, target=kw.pop("target", TARGET), horizon=horizon, rate=RATE, **kw)


def _run(arm, ctrl, duration):
    return simulate(arm, np.zeros(6), duration=duration, controller=ctrl, rate=RATE, torque_limit=False)


def _check_stabilised(arm, tr, target):
    assert tr.success
    # Saturation is disabled in the simulator, so the bound is the controller's own: exact up
    # to round-off of the clip (1e-9).
    assert np.all(np.abs(tr.u) <= np.asarray(LIMIT) + 1e-9)
    assert np.max(np.abs(tr.u[:, 1])) > 0.99 * LIMIT[1]  # the limit binds
    # The first flexible mode (0.48 Hz, undamped structurally) decays over seconds; after 5 s
    # the joint error is a few mrad and the tip deflection below 5 mm (link length 0.5 m).
    assert np.max(np.abs(tr.q[-1, :2] - target)) < 0.02
    assert np.max(np.abs(arm.tip_deflections(tr.q[-1]))) < 5e-3


# ---------------------------------------------------------------------- problem validation
def test_bad_inputs_name_the_field(arm):
    with pytest.raises(InputError, match="horizon"):
        MPCProblem.create(arm, horizon=0)
    with pytest.raises(InputError, match="rate"):
        MPCProblem.create(arm, rate=-1.0)
    with pytest.raises(InputError, match="weights.output.*symmetric"):
        MPCWeights(output=[[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(InputError, match="weights.torque.*positive definite"):
        MPCWeights(torque=[[1.0, 0.0], [0.0, 0.0]])
    with pytest.raises(InputError, match="weights.deflection"):
        MPCWeights(deflection=-1.0)
    with pytest.raises(InputError, match="constraints.soft"):
        MPCConstraints(soft=("torque",))
    with pytest.raises(InputError, match="mode"):
        LinearMPC(_ocp(arm), mode="condensed")
    with pytest.raises(InputError, match="osqp.max_iter"):
        OSQPSettings(max_iter=0)
    with pytest.raises(InputError, match=r"u_ref\[0\]"):
        MPCProblem.create(arm, x_ref=np.zeros((3, 12)), u_ref=np.ones((3, 2)), constraints=MPCConstraints(torque=0.5))
    err = pytest.raises(InputError, MPCProblem.create, arm, horizon=-3)
    assert err.value.field == "horizon" and err.value.value == -3 and isinstance(err.value, ValueError)


def test_infeasible_start_is_reported(arm):
    ocp = _ocp(arm, constraints=MPCConstraints(torque=LIMIT, theta1=(0.4, 0.6)))
    with pytest.raises(InputError, match=r"x0\[theta1\]"):
        ocp.check_start(np.zeros(12))
    # the controller does not raise inside a simulation: it flags the step and falls back
    mpc = LinearMPC(ocp)
    u = mpc(0.0, np.zeros(12))
    st = mpc.statistics()
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= np.asarray(LIMIT))
    assert st.status[0].startswith("infeasible-start") and st.fallback[0]


# ---------------------------------------------------------------------- linear MPC
def test_lmpc_keeps_limits_and_stabilises(arm):
    ocp = _ocp(arm, horizon=15)
    mpc = LinearMPC(ocp)
    tr = _run(arm, mpc, 5.0)
    _check_stabilised(arm, tr, TARGET)
    st = mpc.statistics()
    assert len(st) == 500 and not np.any(st.fallback)
    assert mpc.setup_count == 1  # built once: every later step is an update
    mpc.reset()
    _run(arm, mpc, 0.1)
    assert mpc.setup_count == 1


def test_lmpc_ltv_tracks_reference_built_once(arm):
    # reference: the arm's response to a torque pulse (a dynamically consistent trajectory)
    ref = simulate(arm, np.zeros(6), duration=1.5, torque="pulse:0.1,0.05,0.3", dt=1 / RATE)
    xr = np.hstack([ref.q, ref.qd])
    ur = ref.u
    # the pulse response deflects link 1 by 7 % of its length: beyond the default modal bound
    ocp = MPCProblem.create(arm, x_ref=xr, u_ref=ur, horizon=10, rate=RATE,
                            constraints=MPCConstraints(torque=LIMIT, modal_deflection=None))
    mpc = LinearMPC(ocp, mode="ltv")
    tr = _run(arm, mpc, 1.0)
    assert mpc.setup_count == 1 and not np.any(mpc.statistics().fallback)
    # started on the reference, the LTV-MPC stays on it: the error is at the OSQP tolerance
    # level propagated through the (linearised) dynamics, well below 1 mrad.
    assert np.max(np.abs(tr.q[:, :2] - ref.q[:len(tr.q), :2])) < 1e-3


def test_formulation_choice(arm):
    ocp = _ocp(arm)
    assert LinearMPC(ocp).formulation == "condensed"
    assert LinearMPC(ocp, formulation="sparse").formulation == "sparse"
    xr = np.zeros((3, 12))
    ltv = MPCProblem.create(arm, x_ref=xr, horizon=5, rate=RATE, constraints=MPCConstraints(torque=LIMIT))
    assert LinearMPC(ltv, mode="ltv").formulation == "sparse"
    with pytest.raises(InputError, match="formulation.*fixed"):
        LinearMPC(ltv, mode="ltv", formulation="condensed")
    with pytest.raises(InputError, match="formulation"):
        LinearMPC(ocp, formulation="dense")


@pytest.mark.parametrize("cons, eps, atol, steps", [
    (MPCConstraints(torque=LIMIT), 1e-9, 2e-5, 2),
    (MPCConstraints(torque=LIMIT, torque_rate=(20.0, 10.0), theta1=(-0.05, 0.18)), 1e-9, 2e-5, 2),
    (MPCConstraints(torque=LIMIT, deflection=(2e-3, 2e-3), theta2=(-0.1, 0.3), soft=("deflection", "theta")),
     1e-7, 5e-4, 1),
], ids=["torque", "rate+theta", "soft"])
def test_condensed_matches_sparse(arm, cons, eps, atol, steps):
    # Both formulations are the same QP: on the same state and previous torque they give the
    # same first torque. With eps 1e-9 the residuals are ~1e-9 in OSQP's scaled units; through the
    # Hessian's condition number (~1e6) that leaves differences of order 1e-5 N m. With the exact
    # (linear) slack penalty ADMM converges slowly: at eps 1e-7 the torques agree to ~1e-4 N m.
    # the generic weights: the tolerances above follow from this Hessian's condition number
    ocp = _ocp(arm, horizon=20, constraints=cons, weights=MPCWeights())
    tight = OSQPSettings(eps_abs=eps, eps_rel=eps, max_iter=200000)
    rng = np.random.default_rng(3)
    states = [np.zeros(12), np.r_[0.15, 0.05, 1e-3 * rng.standard_normal(4), 0.3, -0.2, 1e-2 * rng.standard_normal(4)]]
    for x in states:
        u = {}
        for f in ("condensed", "sparse"):
            mpc = LinearMPC(ocp, formulation=f, settings=tight)
            for k in range(steps):  # a second step: the previous torque enters the rate cost
                u[f] = mpc(k / RATE, x)
            assert not np.any(mpc.statistics().fallback)
            u[f + " plan"] = mpc._plan
        np.testing.assert_allclose(u["condensed"], u["sparse"], atol=atol)
        if eps <= 1e-9:  # the whole plan too (with soft bounds its tail is weakly determined)
            np.testing.assert_allclose(u["condensed plan"], u["sparse plan"], atol=atol)


@pytest.mark.parametrize("formulation", ["condensed", "sparse"])
def test_lmpc_set_up_once(arm, formulation):
    mpc = LinearMPC(_ocp(arm, horizon=15), formulation=formulation)
    assert mpc.setup_count == 0
    solver = mpc._qp.solver
    _run(arm, mpc, 0.3)
    assert mpc.setup_count == 1 and mpc._qp.solver is solver
    mpc.reset()
    _run(arm, mpc, 0.3)
    assert mpc.setup_count == 1 and mpc._qp.solver is solver and not np.any(mpc.statistics().fallback)


def test_condensed_keeps_limits_exactly_on_nonlinear_arm(arm):
    # the benchmark's horizon and a larger move: the limits bind for most of the transfer
    ocp = _ocp(arm, horizon=50, target=(0.5, 0.5))
    mpc = LinearMPC(ocp)
    tr = _run(arm, mpc, 5.0)
    assert mpc.formulation == "condensed" and not np.any(mpc.statistics().fallback)
    # the simulator does not saturate: the controller's own clip keeps the bounds exactly
    assert np.all(np.abs(tr.u) <= np.asarray(LIMIT))
    assert np.all(np.max(np.abs(tr.u), axis=0) == np.asarray(LIMIT))  # both limits bind
    assert constraint_violation(ocp, tr)["torque"] == 0.0
    assert np.max(np.abs(tr.q[-1, :2] - np.asarray((0.5, 0.5)))) < 0.02
    assert np.max(np.abs(arm.tip_deflections(tr.q[-1]))) < 5e-3


def test_warm_start_reduces_iterations(arm):
    ocp = _ocp(arm, horizon=15)
    its = {}
    for warm in (True, False):
        # termination checked every iteration so that the counts are not quantised
        mpc = LinearMPC(ocp, warm_start=warm, settings=OSQPSettings(check_termination=1))
        _run(arm, mpc, 1.0)
        its[warm] = mpc.statistics().iterations.sum()
    # a shifted warm start saves a clear share of the iterations (about a quarter here)
    assert its[True] < 0.9 * its[False], its


def test_fallback_on_failed_solve(arm):
    ocp = _ocp(arm)
    mpc = LinearMPC(ocp, settings=OSQPSettings(max_iter=1), qp_solver="osqp")
    tr = _run(arm, mpc, 0.2)
    st = mpc.statistics()
    assert tr.success and np.all(np.isfinite(tr.u))
    assert np.all(st.fallback) and set(st.status) == {"maximum iterations reached"}
    assert np.all(np.abs(st.u) <= np.asarray(LIMIT))


def test_fallback_uses_shifted_plan(arm):
    ocp = _ocp(arm)
    mpc = LinearMPC(ocp, qp_solver="osqp")
    x = np.zeros(12)
    u0 = mpc(0.0, x)
    plan = mpc._plan.copy()
    mpc._qp.solver.update_settings(max_iter=1)  # inject a failed solve
    u1 = mpc(0.01, x)
    assert mpc.statistics().fallback[1]
    np.testing.assert_allclose(u1, np.clip(plan[1], -np.asarray(LIMIT), LIMIT))
    assert mpc.stats[1]["fallback_kind"] == "shifted-plan" and np.all(np.isfinite(u0))


def test_soft_deflection_bound(arm):
    # a tight tip-deflection bound as a soft constraint: always feasible, violations paid for
    cons = MPCConstraints(torque=LIMIT, deflection=(2e-3, 2e-3), soft=("deflection",))
    ocp = _ocp(arm, constraints=cons)
    mpc = LinearMPC(ocp)
    tr = _run(arm, mpc, 1.0)
    assert tr.success and not np.any(mpc.statistics().fallback)
    hard = LinearMPC(_ocp(arm, constraints=MPCConstraints(torque=LIMIT)))
    tr_hard = _run(arm, hard, 1.0)
    assert constraint_violation(ocp, tr)["deflection"] < constraint_violation(ocp, tr_hard)["deflection"]


# ---------------------------------------------------------------------- nonlinear MPC
def test_rti_keeps_limits_and_stabilises(arm):
    mpc = NonlinearMPC(_ocp(arm, horizon=10), mode="rti")
    tr = _run(arm, mpc, 5.0)
    _check_stabilised(arm, tr, TARGET)
    assert mpc.setup_count == 1 and not np.any(mpc.statistics().fallback)


# IPOPT's solves dominate (4 to 22 iterations a sample, each with the exact Hessians of the
# horizon's RK4 maps): the quick run is the same transfer at horizon 5, in a third of horizon 8's time
@pytest.mark.parametrize("horizon", [5, pytest.param(8, marks=pytest.mark.slow)])
def test_rti_cost_close_to_ipopt(arm, horizon):
    ocp = _ocp(arm, horizon=horizon, target=(0.3, 0.2))
    costs = {}
    for mode in ("rti", "ipopt"):
        mpc = NonlinearMPC(ocp, mode=mode)
        tr = _run(arm, mpc, 0.6)
        assert not np.any(mpc.statistics().fallback)
        assert np.all(np.abs(tr.u) <= np.asarray(LIMIT) + 1e-9)
        assert np.all(np.max(np.abs(tr.u), axis=0) > 0.99 * np.asarray(LIMIT))  # both limits bind
        costs[mode] = closed_loop_cost(ocp, tr)
    # RTI takes one Gauss-Newton step per sample from the shifted plan; at 100 Hz the plan
    # changes little, so the closed-loop cost is within 2 % of IPOPT's converged NMPC.
    assert abs(costs["rti"] - costs["ipopt"]) <= 0.02 * costs["ipopt"], costs


def test_nmpc_fallback_on_failure(arm):
    mpc = NonlinearMPC(_ocp(arm, horizon=5), mode="ipopt", ipopt_options={"ipopt.max_iter": 1})
    tr = _run(arm, mpc, 0.05)
    st = mpc.statistics()
    assert np.all(st.fallback) and np.all(np.isfinite(tr.u)) and np.all(np.abs(tr.u) <= np.asarray(LIMIT))


@pytest.mark.slow
def test_ipopt_nmpc_stabilises(arm):
    mpc = NonlinearMPC(_ocp(arm, horizon=10), mode="ipopt")
    tr = _run(arm, mpc, 5.0)
    _check_stabilised(arm, tr, TARGET)


@pytest.mark.parametrize("formulation", ["condensed", "sparse"])
def test_a_reset_controller_repeats_a_fresh_one(arm, formulation):
    """After ``reset()`` a run repeats a fresh controller's bit for bit, on a plant that is not the
    design model: OSQP keeps its last iterate and its adapted step size between solves, which a
    reset must forget (else a Monte Carlo's runs would depend on which ran before them)."""
    from flexcontrol.model.plant import plant_from_spec

    plant = plant_from_spec(arm, "exact:3")
    q0 = np.zeros(plant.nq)
    first = LinearMPC(_ocp(arm), formulation=formulation)
    ref = simulate(plant, q0, duration=0.5, controller=first, torque_limit=False)
    again = simulate(plant, q0, duration=0.5, controller=first, torque_limit=False)  # simulate resets it
    fresh = simulate(plant, q0, duration=0.5, controller=LinearMPC(_ocp(arm), formulation=formulation),
                     torque_limit=False)
    assert np.max(np.abs(ref.u)) > 0.99 * LIMIT[1]   # the limit binds: the QP's active set matters
    assert np.array_equal(ref.u, fresh.u)
    # the restarted solver refactorises its KKT matrix for the reset step size: the same numbers to
    # round-off (measured 8.5e-12 N m on the sparse form, 0 on the condensed one); without the
    # restart the sparse form's torques were 0.058 N m apart
    assert np.max(np.abs(again.u - ref.u)) <= 1e-9
