"""Fixed-step RK4 takes its step from the plant, not from the controller rate alone."""

import math

import numpy as np
import pytest

import flexcontrol as fc
from flexcontrol.sim.simulator import RK4_OMEGA_H, rk4_substeps


def test_substeps_follow_the_plants_highest_frequency():
    arm = fc.Arm.from_preset()
    w = 2 * math.pi * arm.highest_frequency_hz
    for interval in (1e-3, 1e-2):
        n = rk4_substeps(arm, interval)
        assert interval / n * w <= RK4_OMEGA_H + 1e-12            # every step within the bound
        assert n == 1 or interval / (n - 1) * w > RK4_OMEGA_H     # and no more steps than needed
    assert rk4_substeps(arm, 1e-3, 500) == 500                   # a larger request is kept


def test_rk4_records_its_substeps_and_matches_dop853_on_a_richer_plant():
    # a 100 Hz sampled loop on exact:3 (highest mode far above 50 Hz): with the controller's
    # 4 substeps, RK4 at 2.5 ms would be unstable on that mode; with the plant's step the two
    # integrators agree to 1e-5 (rad, m): ten times the 2e-6 observed, which is DOP853's default
    # relative tolerance (1e-8) accumulated over the run, and far below a diverging step
    arm = fc.Arm.from_preset()
    plant = fc.plant_from_spec(arm, "exact:3")
    d = fc.design_lqr(arm, theta_ref=(0.3, 0.3), discrete=True, rate=100.0)
    a = fc.simulate(plant, np.zeros(plant.nq), duration=1.0, controller=d, method="dop853")
    b = fc.simulate(plant, np.zeros(plant.nq), duration=1.0, controller=d, method="rk4", substeps=4)
    assert a.status == b.status == "success"
    assert b.info["substeps"] > 4
    assert np.abs(np.asarray(a.q) - np.asarray(b.q)).max() < 1e-5


@pytest.mark.slow
def test_linear_mpc_at_100_hz_on_exact4_ends_alike_with_both_integrators():
    arm = fc.Arm.from_preset()
    plant = fc.plant_from_spec(arm, "exact:4")
    ctrl = fc.build_controller("lmpc", arm, target=(0.5, 0.5))
    end = {}
    for m in ("dop853", "rk4"):
        tr = fc.simulate(plant, np.zeros(plant.nq), duration=4.0, controller=ctrl, method=m)
        assert tr.status == "success"
        end[m] = np.asarray(tr.q)[-1, :2]
    # the MPC's decisions amplify integration differences; 1e-4 rad is 100x below the
    # 1e-2 rad at which the outcome (settled or not) could change
    assert np.abs(end["dop853"] - end["rk4"]).max() < 1e-4
