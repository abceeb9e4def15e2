"""The arm about a steady rotation (flexible frequencies against the rotating-beam results)."""

import dataclasses

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.linear.modal import modal_analysis
from flexcontrol.linear.rotation import rotating_frequencies, steady_rotation


def single_link(model, modes=4):
    """The benchmark's link 1 as a clamped-free beam: link 2, hub 2 and the payload made negligible
    (a 1 mg tip load), so that the rotating-beam results of a uniform cantilever apply."""
    p = Arm.from_preset().parameters
    l1 = dataclasses.replace(p.link1, modes=modes, damping=(0.0,) * modes)
    l2 = dataclasses.replace(p.link2, length=0.01, density=1e-4, modes=1, damping=(0.0,))
    q = dataclasses.replace(p, link1=l1, link2=l2, hub2=dataclasses.replace(p.hub2, mass=0.0, inertia=1e-9),
                            payload=dataclasses.replace(p.payload, mass=0.0, inertia=0.0))
    return Arm(q, model=model)


def test_at_rest_the_frequencies_are_those_of_the_locked_joints():
    arm = Arm.from_preset(model="exact")
    r = rotating_frequencies(arm, [0.0], theta2=0.4)
    m = modal_analysis(arm, [0.4], joints="clamped")
    np.testing.assert_allclose(r.frequencies_hz[0], m.frequencies_hz[0], rtol=1e-9)
    assert np.all(r.deflection == 0.0)


def test_southwell_coefficient_of_the_spinning_cantilever():
    # In-plane bending of a uniform cantilever spinning about its root: w^2 = w0^2 + (K1 - 1) W^2
    # for small W, with Southwell's K1 = 1.1933 for the first mode (zero hub radius); the centrifugal
    # stiffening K1 W^2 comes from the axial shortening, the -W^2 from the in-plane softening. The
    # 4-mode Ritz model of the link and the 1 mg tip load leave 1 % (measured 0.7 %).
    w_rate = 5.0  # rad/s, well below w0 = 31.4 rad/s
    for model, coef, tol in (("exact", 0.1933, 0.01), ("exact-no-shortening", -1.0, 1e-4)):
        r = rotating_frequencies(single_link(model), [0.0, w_rate])
        w = 2 * np.pi * r.frequencies_hz[:, 0]
        assert (w[1] ** 2 - w[0] ** 2) / w_rate ** 2 == pytest.approx(coef, rel=tol), model


def test_the_model_without_shortening_diverges_where_the_stiffened_one_rises():
    om = [0.0, 2.0, 4.0, 6.0]
    stiff = rotating_frequencies(Arm.from_preset(model="exact"), om)
    soft = rotating_frequencies(Arm.from_preset(model="exact-no-shortening"), om)
    assert np.all(np.diff(stiff.frequencies_hz[:, 0]) > 0) and stiff.stable.all()
    assert np.all(np.diff(soft.frequencies_hz[:3, 0]) < 0) and not soft.stable[-1] and soft.growth[-1] > 1.0


def test_steady_deflection_balances_the_centrifugal_load():
    arm = Arm.from_preset(model="exact")
    x = steady_rotation(arm, 3.0, theta2=1.0)     # a bent arm: the centrifugal load deflects it
    assert np.max(np.abs(x[2:arm.nq])) > 1e-4
    # with qdd = 0 the deflection rows balance: h_d + K_d delta = 0 (Newton to 1e-13 of |K delta|)
    K = np.diag(arm.stiffness_matrix)[2:]
    r = arm.bias_forces(x[:arm.nq], x[arm.nq:])[2:] + K * x[2:arm.nq]
    assert np.max(np.abs(r)) < 1e-9 * np.max(np.abs(K * x[2:arm.nq]))
