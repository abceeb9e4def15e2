"""Tests of the MPC defaults (deflection bounds), the real-time iteration's split, DAQP against
OSQP on the same condensed QP, fallback reporting, quiet solvers and Ctrl-C."""

import subprocess
import sys
import textwrap
import types

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.mpc import build
from flexcontrol.mpc.linear import LinearMPC
from flexcontrol.mpc.nonlinear import NonlinearMPC
from flexcontrol.mpc.problem import DEFAULT_DEFLECTION_FRACTION, MPCConstraints, MPCProblem, MPCWeights, OSQPSettings

RATE = 100.0


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


@pytest.fixture(scope="module")
def plant():
    return Arm.from_preset(model="exact")


def _on(plant, ctrl, duration):
    """Run ``ctrl`` at its own rate on ``plant`` through the sampled-controller protocol."""
    obj = types.SimpleNamespace(controller=ctrl, rate=ctrl.rate, arm=ctrl.arm, torque_limit=ctrl.torque_limit)
    return simulate(plant, np.zeros(plant.nq), duration=duration, controller=obj)


def test_default_bound_is_a_fraction_of_each_link(arm):
    c = MPCConstraints().resolved(arm)
    assert c.modal_deflection == tuple(DEFAULT_DEFLECTION_FRACTION * L for L in arm.lengths)
    assert "modal_deflection" in c.soft
    ocp = MPCProblem.create(arm, horizon=5)
    C = ocp.modal_peak_matrix()
    # the peak of a mode along the link is at least its tip value (both from the mode shapes)
    tips = np.concatenate([m.phi_e for m in arm.modes])
    assert np.all(np.diag(C[:, 2:arm.nq]) >= np.abs(tips) - 1e-12)


def test_rti_defaults_stay_valid_on_the_exact_plant(arm, plant):
    # unlimited torque, a bound on each mode's peak deflection of 5 % of the link (2.5 cm here),
    # which binds on this move (the default, 15 %, is the deflection the set-point transition
    # is calibrated for)
    rti = build("nmpc-rti", arm, target=(0.5, 0.5), horizon=20, modal_deflection=(0.025, 0.025))
    tr = _on(plant, rti, 1.5)
    st = rti.statistics().summary()
    assert tr.success and st["fallbacks"] == 0 and st["message"] == "ok"
    C = rti.problem.modal_peak_matrix()
    bound = rti.problem.constraints.modal_deflection[0]
    peak = np.max(np.abs(np.hstack([tr.q, tr.qd]) @ C.T))
    # the exact penalty keeps the prediction on the bound; the plant (exact model, same modes)
    # follows it to within a few per cent
    assert peak <= 1.05 * bound
    free = build("nmpc-rti", arm, target=(0.5, 0.5), horizon=20, modal_deflection=None)
    tr_free = _on(plant, free, 1.5)
    # without the bound the same move deflects link 1 about three times as much (15 % of L1)
    assert np.max(np.abs(np.hstack([tr_free.q, tr_free.qd]) @ C.T)) > 2.5 * bound


def test_rti_feedback_is_a_part_of_the_step(arm):
    rti = build("nmpc-rti", arm, target=(0.3, 0.2), horizon=15, torque_limit=(1.0, 0.5))
    simulate(arm, np.zeros(6), duration=0.3, controller=rti, rate=RATE)
    st = rti.statistics()
    assert rti.setup_count == 1 and not np.any(st.fallback)
    # after the first sample the preparation of the next one runs after the torque is out
    assert np.all(st.feedback_time[1:] < st.solve_time[1:])


@pytest.mark.parametrize("soft", [("modal_deflection",), ()], ids=["soft", "hard"])
def test_daqp_and_osqp_solve_the_same_condensed_qp(arm, soft):
    # A state deep in a transfer, where the deflection bounds bind. DAQP's active-set solution
    # is exact; OSQP at eps 1e-9 agrees to ~1e-5 N m (residuals through cond(H) ~ 1e5).
    pytest.importorskip("daqp")
    cons = MPCConstraints(torque=(1.0, 0.5), modal_deflection=(0.01, 0.01), soft=soft)
    # the generic weights: the tolerance above follows from this Hessian's condition number
    ocp = MPCProblem.create(arm, target=(0.5, 0.5), horizon=15, rate=RATE, constraints=cons, weights=MPCWeights())
    x = np.zeros(12)
    x[6:8] = (0.3, 0.2)
    tight = OSQPSettings(eps_abs=1e-9, eps_rel=1e-9, max_iter=400000)
    u = {s: LinearMPC(ocp, qp_solver=s, settings=tight)(0.0, x) for s in ("daqp", "osqp")}
    np.testing.assert_allclose(u["daqp"], u["osqp"], atol=2e-4)


def test_failures_are_counted_with_a_message(arm):
    mpc = NonlinearMPC(MPCProblem.create(arm, target=(0.2, 0.1), horizon=5, rate=RATE),
                       mode="ipopt", ipopt_options={"ipopt.max_iter": 1})
    simulate(arm, np.zeros(6), duration=0.03, controller=mpc, rate=RATE)
    s = mpc.statistics().summary()
    assert s["fallbacks"] == 3 and "3 of 3 steps used the fallback" in s["message"]
    assert set(mpc.statistics().fallback_kind) <= {"lqr", "shifted-plan"}


def test_solvers_print_nothing(arm, capfd):
    ocp = MPCProblem.create(arm, target=(0.2, 0.1), horizon=5, rate=RATE)
    NonlinearMPC(ocp, mode="ipopt", ipopt_options={"ipopt.max_iter": 2})(0.0, np.zeros(12))
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_ctrl_c_ends_an_nmpc_run_at_once(tmp_path):
    script = textwrap.dedent("""
        import os, signal, threading, time
        import numpy as np
        from flexcontrol import Arm, simulate
        from flexcontrol.mpc.nonlinear import NonlinearMPC
        from flexcontrol.mpc.problem import MPCProblem, MPCWeights
        arm = Arm.from_preset()
        # the generic weights: the factory's defaults (the DLQR's) add seconds of start-up
        # (python-control's import) and nothing to the interrupt's path through IPOPT
        c = NonlinearMPC(MPCProblem.create(arm, target=(0.5, 0.5), horizon=10, weights=MPCWeights()), mode="ipopt")
        c(0.0, np.zeros(12))
        threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        t0 = time.time()
        try:
            simulate(arm, np.zeros(6), duration=30.0, controller=c, rate=100.0)
            print("finished")
        except KeyboardInterrupt:
            print("interrupted", time.time() - t0)
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    words = r.stdout.split()
    assert words and words[0] == "interrupted", r.stdout + r.stderr
    # one NMPC step takes well under a second here; a swallowed interrupt would run for minutes
    assert float(words[1]) < 5.0


@pytest.mark.parametrize("kind", ["lmpc", "nmpc-rti"])
def test_torque_rate_limit_and_tip_output(arm, kind):
    rate_lim = np.array([10.0, 5.0])  # N m/s: binds (on a step reference the unconstrained first step asks for > 40 N m/s)
    c = build(kind, arm, target=(0.5, 0.5), horizon=15, torque_limit=(1.0, 0.5), torque_rate_limit=rate_lim,
              transition=None)
    tr = simulate(arm, np.zeros(6), duration=0.5, controller=c, rate=RATE)
    du = np.abs(np.diff(np.vstack([np.zeros(2), tr.u]), axis=0)) * RATE
    # DAQP meets rows to its primal tolerance 1e-6 N m per sample, i.e. 1e-4 N m/s at 100 Hz
    assert np.all(du <= rate_lim + 1e-4) and np.allclose(du.max(axis=0), rate_lim, rtol=1e-6)
    tip = build(kind, arm, target=(0.5, 0.5), horizon=15, output="tip")
    tr_tip = simulate(arm, np.zeros(6), duration=0.5, controller=tip, rate=RATE)
    assert tr_tip.success and tip.statistics().summary()["fallbacks"] == 0
