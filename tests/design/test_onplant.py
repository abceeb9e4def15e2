"""The check plant and the loop of a design on it (flexcontrol.design.onplant)."""

import numpy as np
import pytest

from flexcontrol import Arm, plant_from_spec
from flexcontrol.design.estimation import design_lqg
from flexcontrol.design.lqr import design_lqr
from flexcontrol.design.onplant import (CheckModel, PlantSpread, _delayed, check_model, instantaneous_inertia,
                                        loop_matrix, on_plant, plant_margins, rest_mass_matrix, rest_model,
                                        robust_stability)
from flexcontrol.design.pd import design_pd
from flexcontrol.linear.system import linearize_matrices

TH = (0.2, 1.0)


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


@pytest.fixture(scope="module")
def designs(arm):
    return {"pd": design_pd(arm, theta_ref=TH), "lqr": design_lqr(arm, theta_ref=TH, discrete=True),
            "lqg": design_lqg(arm, theta_ref=TH)}


@pytest.mark.parametrize("theta", [(0.0, 0.0), TH, (-1.0, 2.5)])
def test_rest_mass_matrix_is_the_models(arm, theta):
    # polarisation of the kinetic energy against the model's own mass matrix; entries are O(0.01-1)
    # kg m^2 and both are sums of a few products: round-off, 1e-13 relative
    q = np.zeros(arm.nq)
    q[:2] = theta
    B = np.asarray(arm.mass_matrix(q))
    assert np.allclose(rest_mass_matrix(arm, theta), B, rtol=0, atol=1e-13 * np.abs(B).max())


def test_check_model_is_the_exact_linearisation_at_rest(arm):
    # the rest model (mass matrix by polarisation, matrix exponential) against the automatic
    # differentiation of the exact model with one more mode per link; 1e-9 relative covers the
    # different summation orders of the two matrix exponentials (observed 7e-11)
    m = check_model(arm, TH, 1000.0, extra=1)
    lm = linearize_matrices(plant_from_spec(arm, "exact-no-shortening:3"), TH, dt=1e-3)
    assert m.arm.modes[0].n == 3
    assert np.abs(m.A - lm.A).max() <= 1e-9 * np.abs(lm.A).max()
    assert np.abs(m.B - lm.B).max() <= 1e-9 * np.abs(lm.B).max()
    A, B = rest_model(m.arm, TH, None)
    lmc = linearize_matrices(plant_from_spec(arm, "exact-no-shortening:3"), TH)
    assert np.abs(A - lmc.A).max() <= 1e-9 * np.abs(lmc.A).max()


def test_check_plant_has_no_damping_and_more_modes(arm):
    import dataclasses

    damped = Arm(dataclasses.replace(arm.parameters, link1=dataclasses.replace(arm.parameters.link1, damping=(0.01, 0.01))))
    m = check_model(damped, TH, 1000.0)
    assert [md.n for md in m.arm.modes] == [5, 5]
    assert not np.any(m.arm.damping_matrix)


@pytest.mark.parametrize("name", ["pd", "lqr", "lqg"])
def test_loop_on_the_design_model_is_the_designs_loop(designs, name):
    # with no extra mode the check plant is the design model: the loop's poles must be the
    # design's own sampled closed loop (static feedback and LQG realisations alike); the poles
    # lie in |z| <= 1 and agree to round-off of a 24-state eigenproblem
    d = designs[name]
    m = check_model(d.arm, d.theta, d.rate, extra=0)
    z = np.sort_complex(np.linalg.eigvals(loop_matrix(d, m)))
    ref = np.sort_complex(np.linalg.eigvals(d.loop.closed()))
    assert np.abs(z - ref).max() < 1e-9


def test_margins_on_the_design_model_are_the_designs(designs):
    from flexcontrol.design.margins import loop_margins

    d = designs["lqr"]
    own = loop_margins(d.arm, d, disk=False, peaks=False)
    on = plant_margins(d, extra=0)
    for ch in ("tau1", "tau2"):
        assert on[ch].gain_margin_upper == pytest.approx(own[ch].gain_margin_upper, rel=1e-9)
        assert on[ch].phase_margin_deg == pytest.approx(own[ch].phase_margin_deg, rel=1e-9)


def test_gauges_on_the_check_plant_see_every_mode(designs):
    # an LQG's strain gauges read the plant's curvature: the loop matrix must couple the extra
    # modes to the estimator (observation spillover), unlike the design-coordinate projection
    d = designs["lqg"]
    m = check_model(d.arm, d.theta, d.rate)
    assert np.any(m.sensors[2:, 4:7])           # link-1 modes 3..5 (coordinates 4, 5, 6)
    Ac = loop_matrix(d, m)
    n = m.A.shape[0]
    assert np.any(Ac[n:, 4:7])


def test_instantaneous_inertia_is_the_schur_complement(arm):
    q = np.zeros(arm.nq)
    q[:2] = TH
    B = np.asarray(arm.mass_matrix(q))
    J = instantaneous_inertia(arm, TH)
    for i in (0, 1):
        rest = [k for k in range(arm.nq) if k != i]
        schur = B[i, i] - B[i, rest] @ np.linalg.solve(B[np.ix_(rest, rest)], B[rest, i])
        assert J[i] == pytest.approx(schur, rel=1e-10)


def _assert_elbow_inertia_falls(arm, J):
    elbow = [j[1] for j in J]
    assert all(a > 2 * b for a, b in zip(elbow, elbow[1:]))
    assert all(abs(j[0] - arm.parameters.hub1.inertia) < 0.01 * arm.parameters.hub1.inertia for j in J)


def test_elbow_instantaneous_inertia_falls_with_modes(arm):
    # the elbow drives the bare tip of link 1 (no stator inertia in the model): the inertia it
    # sees at an impulse falls as modes are added, the shoulder's stays at its hub's. At rest the
    # check plants' mass matrix is the exact model's (no deflection, nothing truncated), whose
    # symbolic model costs a fraction of the general derivation's with 3 to 5 modes per link
    plants = [check_model(arm, TH, 1000.0, extra=e).arm for e in (0, 1, 2, 3)]
    assert [p.modes[0].n for p in plants] == [2, 3, 4, 5]
    _assert_elbow_inertia_falls(arm, [instantaneous_inertia(Arm(p.parameters, model="exact-no-shortening"), TH)
                                      for p in plants])


@pytest.mark.slow
def test_elbow_instantaneous_inertia_of_the_check_plants_falls_with_modes(arm):
    J = [instantaneous_inertia(check_model(arm, TH, 1000.0, extra=e).arm, TH) for e in (0, 1, 2, 3)]
    _assert_elbow_inertia_falls(arm, J)


def test_on_plant_reports_every_gain_pair(designs):
    r = on_plant(designs["lqr"])
    assert set(r.radius) == {"1x1", "1.5x1", "1x1.5"}
    assert r.stable == (max(r.radius.values()) < 1 + 1e-9)
    assert np.isfinite(r.growth_1_s)


def test_delayed_loop_matches_the_characteristic_polynomial():
    # x+ = a x + b u, u[k] = -k x[k - d]: z^(d+1) - a z^d + b k = 0
    a, b, k = 0.9, 0.5, 0.7
    A, B, C = np.array([[a]]), np.array([[b]]), np.array([[k]])
    for d in (0, 1, 2):
        z = np.sort_complex(np.linalg.eigvals(_delayed(A, B, C, d)))
        poly = [1.0, b * k - a] if d == 0 else np.r_[1.0, -a, np.zeros(d - 1), b * k]
        ref = np.sort_complex(np.roots(poly))
        assert np.allclose(z, ref, atol=1e-12)


def test_robust_stability_of_the_nominal_set_is_the_nominal_loop(designs):
    # a spread with no spread at all: every draw is the design model, on which the design is stable
    d = designs["lqr"]
    none = PlantSpread(payload=(1.0, 1.0), stiffness=(1.0, 1.0), modes=(2, 2), damping=(0.0, 0.0), delay=(0, 0))
    r = robust_stability(d, spread=none, samples=3)
    assert r.fraction_stable == 1.0
    assert r.worst_radius == pytest.approx(d.spectral_radius, abs=1e-12)


def test_robust_stability_is_reproducible(designs):
    a = robust_stability(designs["pd"], samples=6, seed=3)
    b = robust_stability(designs["pd"], samples=6, seed=3)
    assert a == b
    assert isinstance(CheckModel, type)


def test_damping_needed_is_the_first_stable_step(designs):
    from flexcontrol.design.onplant import DAMPING_STEPS, damping_needed

    d = designs["lqr"]
    z = damping_needed(d)
    assert z in DAMPING_STEPS
    assert on_plant(d, damping=z).stable
    k = DAMPING_STEPS.index(z)
    assert k == 0 or not on_plant(d, damping=DAMPING_STEPS[k - 1]).stable


def test_damping_stabilises_what_spills_over(designs):
    # modal damping on the check plant's modes can only help a loop that spills over into them:
    # the largest |z| of the default LQR does not grow with the damping ratio
    d = designs["lqr"]
    r = [max(on_plant(d, damping=z).radius.values()) for z in (0.0, 0.005, 0.02, 0.05)]
    assert all(a >= b - 1e-12 for a, b in zip(r, r[1:]))
