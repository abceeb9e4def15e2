"""The MPC's unconstrained law as a linear design: its gain, margins and check-plant analysis."""

from __future__ import annotations

import numpy as np

import flexcontrol as fc
from flexcontrol.design import loop_margins
from flexcontrol.mpc.analysis import unconstrained_design, unconstrained_gain
from flexcontrol.studies.setup import linear_law


def test_unconstrained_linear_mpc_is_the_dlqr_at_its_rate(arm):
    """Default weights and terminal cost are the DLQR's, so with no constraint active the first
    torque is the DLQR law. Bar 1e-5 relative: the condensed Hessian carries a regularisation of
    1e-9 of its largest diagonal entry, which moves the solution by that times its condition
    number (about 1e3-1e4 here; measured 4e-7)."""
    mpc = fc.build_controller("lmpc", arm, target=(0.5, 0.5), torque_limit=(2.0, 1.0))
    dlqr = fc.build_controller("dlqr", arm, target=(0.5, 0.5), rate=mpc.rate)
    K = unconstrained_gain(mpc.design)
    ref = np.asarray(dlqr.design.gain)
    assert np.max(np.abs(K - ref)) <= 1e-5 * np.max(np.abs(ref))
    d = unconstrained_design(mpc.design)
    assert d.rate == mpc.rate and d.stable and loop_margins(arm, d).success


def test_nonlinear_mpc_gets_the_law_of_its_problem(arm):
    rti = fc.build_controller("nmpc-rti", arm, target=(0.5, 0.5), horizon=10)
    lin = linear_law(rti.design)
    assert lin is not None and lin.name == "nmpc-unconstrained" and lin.stable


def test_a_law_with_memory_is_not_modelled(arm):
    from dataclasses import replace

    from flexcontrol.mpc.linear import LinearMPC
    from flexcontrol.mpc.problem import MPCProblem

    p = MPCProblem.create(arm, target=(0.5, 0.5), horizon=10)
    p = MPCProblem.create(arm, target=(0.5, 0.5), horizon=10, weights=replace(p.weights, torque_rate=1e-3))
    assert unconstrained_design(LinearMPC(p)) is None
