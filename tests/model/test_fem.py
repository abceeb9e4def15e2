"""The finite-element arm (flexcontrol.model.fem) against the assumed-modes models and a rigid arm.

Checks: rest stays rest; the coordinate maps (view state of an initial state, projection of a
mode shape); the lowest natural frequencies against the linearised exact model; a joint-1
torque pulse against the exact model; the rigid limit (very stiff links) against a rigid
two-link arm written here from scratch; closed loop under the default LQR; a failed implicit
step; the simulator's and the CLI's handling of the plant.
"""

import dataclasses
import math
from unittest import mock

import numpy as np
import pytest

pytest.importorskip("exudyn")

import flexcontrol as fc  # noqa: E402
from flexcontrol import Arm  # noqa: E402
from flexcontrol.errors import InputError  # noqa: E402
from flexcontrol.model.fem import FEMPlant, fem_plant  # noqa: E402
from flexcontrol.model.plant import plant_from_spec, with_modes  # noqa: E402


def _flexible_frequencies(arm):
    """Natural frequencies (Hz) of the linearised arm at rest, joints free, rigid modes left out."""
    lam = np.linalg.eigvals(np.asarray(fc.linearize(arm, theta=(0.0, 0.0)).A))
    return np.sort(np.abs(lam.imag[lam.imag > 1e-6])) / (2 * math.pi)


def test_spec_and_options(arm):
    fem = plant_from_spec(arm, "fem:4")
    assert isinstance(fem, FEMPlant) and fem.spec == "fem:4" and fem.elements == 4
    assert fem.nq == fem.view.nq == 8 and fem.state_names == fem.view.state_names
    with pytest.raises(InputError, match="elements"):
        fem_plant(arm, 0)
    with pytest.raises(InputError, match="not an option"):
        fem_plant(arm, 2, substeps=3)
    with pytest.raises(InputError, match="spectral_radius"):
        fem_plant(arm, 2, spectral_radius=1.5)
    with pytest.raises(InputError, match="min_step"):
        fem_plant(arm, 2, step=1e-4, min_step=1e-3)
    with mock.patch("importlib.util.find_spec", return_value=None), pytest.raises(ImportError, match="flexcontrol"):
        plant_from_spec(arm, "fem:2")  # without the extra: an ImportError (a FlexcontrolError) naming it
    # EA: first axial frequency of link 1 (carrying hub 2, link 2 and the payload) 10 x the view's band
    p = arm.parameters
    m_axial = p.hub2.mass + p.link2.mass + p.payload.mass + p.link1.mass / 3
    f_axial = math.sqrt(fem.axial_rigidities[0] / (p.link1.length * m_axial)) / (2 * math.pi)
    assert f_axial == pytest.approx(10 * fem.view.highest_frequency_hz)


def test_rest_stays_at_rest(arm):
    fem = fem_plant(arm, 2)
    q0 = fem.rest_state((0.3, -0.5))[:fem.nq]
    tr = fc.simulate(fem, q0, duration=0.05)
    assert tr.success and tr.status == "success" and tr.info["model"] == "fem:2"
    np.testing.assert_allclose(tr.q, np.broadcast_to(q0, tr.q.shape), rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.qd, 0.0, atol=1e-10)
    np.testing.assert_allclose(tr.tip, np.broadcast_to(fem.view.tip_position(q0), tr.tip.shape), atol=1e-12)
    np.testing.assert_allclose(tr.energy, 0.0, atol=1e-15)


def test_coordinate_maps(arm):
    """A deflected initial state reads back as itself (to the cubic interpolation of the mode
    shapes by 8 elements); the field of a design mode projects onto that mode."""
    fem = fem_plant(arm, 8)
    q0 = np.array([0.2, -0.4, 2e-3, -1e-4, 5e-5, 1.5e-3, 2e-4, -3e-5])
    qd0 = np.array([0.5, -0.3, 1e-2, 2e-3, -1e-3, -2e-2, 1e-3, 5e-4])
    x = fem.view_state(fem.initial_state(q0, qd0))
    np.testing.assert_allclose(x[:8], q0, rtol=0, atol=2e-7)
    np.testing.assert_allclose(x[8:], qd0, rtol=0, atol=2e-6)
    # the design model's first mode of link 2 alone: that mode, nothing on the others
    design = arm
    q = np.zeros(fem.nq)
    d = design.modes[1]
    state = fem.initial_state(q)
    lay = fem.layout
    xs = np.linspace(0.0, d.length, lay.elements + 1)
    nodes = state[lay.cable_slice(2)].reshape(-1, 4)
    nodes[:, 1] += 1e-3 * d.shape(xs)[0]
    nodes[:, 3] += 1e-3 * d.shape(xs, 1)[0]
    state[lay.cable_slice(2)] = nodes.ravel()
    xd = fem.design_state(design, state)
    np.testing.assert_allclose(xd[:6], [0, 0, 0, 0, 1e-3, 0], rtol=0, atol=1e-8)
    with pytest.raises(InputError, match="fem_state"):
        fem.design_state(design, np.zeros(3))


def test_rest_frequencies_converge_to_the_exact_model(arm):
    """The two lowest natural frequencies (joints free, at rest) against the linearised exact
    model of the same arm.

    Cubic Hermite elements converge in frequency like h^4; with the heavy tip loads the two
    lowest modes are close to static shapes, which cubics represent well: against the exact
    model with 6 modes per link the relative errors are 6.8e-5 (one element), 1.3e-5 (two),
    1.0e-6 (four). The tolerance is 1.5e-4 / N^4 for the elements plus the exact model's own
    truncation error at its two modes per link (its change from 2 to 4 modes) and 5e-6 for the
    round-off of the eigensolver on the stiff axial modes.
    """
    f2 = _flexible_frequencies(Arm(arm.parameters, model="exact"))[:2]
    f4 = _flexible_frequencies(Arm(with_modes(arm.parameters, 4), model="exact"))[:2]
    truncation = np.abs(f2 - f4) / f4
    errors = []
    for n in (1, 2, 4):
        f = fem_plant(arm, n).rest_frequencies(count=2)
        err = np.abs(f - f2) / f2
        assert np.all(err <= 1.5e-4 / n**4 + truncation + 5e-6), (n, f, f2)
        errors.append(np.abs(f - f4) / f4)
    assert errors[2][1] < errors[0][1]  # converging with the elements


def test_joint1_pulse_agrees_with_the_exact_model(arm):
    """A bang-bang pulse on joint 1 (0.1 N m for 0.1 s, then -0.1 N m), 0.3 s, on fem:4 and on
    the exact model with 3 modes per link (the view).

    Tolerances: theta1 5e-6 rad, theta2 2e-5 rad, tip 1e-6 m (peaks 7.7e-3 rad, 4.7e-3 rad).
    Measured against the exact model with 6 modes per link, fem:4 is within 1.4e-6 / 5.1e-6 rad
    and 0.15 um (fem:8: 2.3e-7 / 5.4e-7 rad); the exact model itself changes by 2e-8 / 1.0e-5 rad
    from 3 to 6 modes per link (theta2 sees the truncated modes). The tolerances add both with
    a factor 1.5 and round up.
    """
    exact = Arm(with_modes(arm.parameters, 3), model="exact")
    ref = fc.simulate(exact, np.zeros(exact.nq), duration=0.3, torque="pulse:0.1,0,0.1", rtol=1e-10, atol=1e-12)
    fem = fem_plant(arm, 4)
    tr = fc.simulate(fem, np.zeros(fem.nq), duration=0.3, torque="pulse:0.1,0,0.1")
    assert tr.success and len(tr.t) == len(ref.t)
    err = np.max(np.abs(tr.q[:, :2] - ref.q[:, :2]), axis=0)
    assert err[0] < 5e-6 and err[1] < 2e-5, err
    assert np.max(np.linalg.norm(tr.tip - ref.tip, axis=1)) < 1e-6
    # the deflections in the view's modes: link 1's first mode carries the motion
    assert np.max(np.abs(tr.q[:, 2] - ref.q[:, 2])) < 0.05 * np.max(np.abs(ref.q[:, 2]))


def _rigid_two_link(p, u, t_end):
    """The rigid planar two-link arm of parameters ``p`` under constant torques ``u`` from rest
    (Lagrange's equations written here): link 1 with hub 2's mass at its end; hub 2's inertia,
    link 2 and the payload (mass and inertia) turning with theta1 + theta2."""
    from scipy.integrate import solve_ivp

    l1, l2 = p.link1.length, p.link2.length
    m2, mp = p.link2.mass, p.payload.mass
    j1 = p.hub1.inertia + p.link1.joint_inertia + (p.hub2.mass + m2 + mp) * l1**2
    j2 = p.hub2.inertia + p.link2.joint_inertia + p.payload.inertia + mp * l2**2
    c = m2 * l1 * l2 / 2 + mp * l1 * l2  # coupling: first moment of the outer body about joint 2 times l1

    def rhs(_, x):
        th2, w1, w2 = x[1], x[2], x[3]
        cs, sn = math.cos(th2), math.sin(th2)
        M = np.array([[j1 + j2 + 2 * c * cs, j2 + c * cs], [j2 + c * cs, j2]])
        h = np.array([-c * sn * (2 * w1 * w2 + w2**2), c * sn * w1**2])
        return np.concatenate([x[2:], np.linalg.solve(M, np.asarray(u) - h)])

    return solve_ivp(rhs, (0.0, t_end), np.zeros(4), rtol=1e-11, atol=1e-13, dense_output=True)


def test_rigid_limit_moves_like_the_rigid_arm(arm):
    """Links 1e4 times stiffer: under constant torques the FEM arm's joints follow the rigid
    two-link arm (0.5 s, theta2 to 0.31 rad, so the elbow coupling changes). The measured
    difference, 6e-5 of the swing, does not change with the step (2e-4 or 5e-5 s): it is the
    links' remaining compliance. Tolerance 2e-4 of the swing."""
    stiff = dataclasses.replace(arm.parameters,
                                link1=dataclasses.replace(arm.parameters.link1, flexural_rigidity=1e4),
                                link2=dataclasses.replace(arm.parameters.link2, flexural_rigidity=1e4))
    fem = fem_plant(Arm(stiff), 2, step=2e-4)
    u = (0.3, 0.3)
    tr = fc.simulate(fem, np.zeros(fem.nq), duration=0.5, torque=u, dt=5e-3)
    assert tr.success
    sol = _rigid_two_link(stiff, u, 0.5)
    ref = sol.sol(tr.t)[:2].T
    swing = np.max(np.abs(ref), axis=0)
    assert swing[1] > 0.3
    np.testing.assert_allclose(tr.q[:, :2], ref, rtol=0, atol=2e-4 * swing.max())
    # the rigid arm's tip, from its joint angles
    l1, l2 = stiff.link1.length, stiff.link2.length
    tip = np.stack([l1 * np.cos(ref[:, 0]) + l2 * np.cos(ref.sum(1)), l1 * np.sin(ref[:, 0]) + l2 * np.sin(ref.sum(1))], 1)
    assert np.max(np.linalg.norm(tr.tip - tip, axis=1)) < 2e-4 * (l1 + l2) * swing.max()


def test_closed_loop_default_lqr(arm):
    """The default LQR (designed on the explicit 2+2 model) on the two-element arm for 0.2 s.

    On fem:2 the linearised sampled loop's fastest mode grows at 0.04 1/s, as on exact:3 (a
    lightly destabilised undamped mode, harmless over 0.2 s); with four or more elements per
    link the arm has modes above the fourth per link, which this LQR destabilises at 1 kHz as it
    does the exact model with 5 or more modes per link (next test)."""
    ctrl = fc.build_controller("lqr", arm, target=(0.1, 0.1))
    fem = fem_plant(arm, 2)
    tr = fc.simulate(fem, np.zeros(fem.nq), duration=0.2, controller=ctrl, joint_limits=True)
    assert tr.success and tr.status == "success", tr.message
    assert tr.info["rate_hz"] == 1000.0 and tr.info["view"] == "exact:3"
    assert np.max(np.abs(tr.u)) < 0.1 and 0.0 < tr.q[-1, 0] < 0.1
    exact = plant_from_spec(arm, "exact:3")
    ref = fc.simulate(exact, np.zeros(exact.nq), duration=0.2, controller=ctrl)
    assert np.max(np.abs(tr.q[:, :2] - ref.q[:, :2])) < 1e-3 * 0.1


def _sampled_loop_growth(arm, n, gain, rate):
    """Growth rate (1/s) of the fastest mode of the FEM arm at rest, linearised by Exudyn (its
    constraints eliminated), under the state feedback ``u = -gain x_design`` sampled at ``rate``
    with zero-order hold: the design state of the FEM state by central differences of the
    plant's own projection."""
    from scipy.linalg import expm

    from flexcontrol.model.fem_build import build_system

    fem = fem_plant(arm, n)
    sys_ = build_system(fem)
    M, K, D, _, N = sys_.mbs.ComputeLinearizedSystem(sys_.settings, projectIntoConstraintNullspace=True,
                                                      returnConstraintNullspace=True)
    N, m, lay = np.asarray(N), M.shape[0], fem.layout
    Bq = np.zeros((lay.size, 2))
    Bq[lay.hub1 + 2, 0] = 1.0  # u1 on hub 1; u2 on hub 2 and, reversed, on link 1's tip slope
    Bq[lay.hub2 + 2, 1], Bq[lay.tip(1) + 3, 1] = 1.0, -1.0
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((m, m)), np.eye(m)], [-Mi @ K, -Mi @ D]])
    B = np.vstack([np.zeros((m, 2)), Mi @ N @ Bq])
    P = np.zeros((gain.shape[1], 2 * m))
    for i in range(2 * m):
        z = np.zeros(2 * m)
        z[i] = 1e-7
        x = np.concatenate([N.T @ z[:m], N.T @ z[m:]])
        P[:, i] = (fem.design_state(arm, x) - fem.design_state(arm, -x)) / 2e-7
    F = expm(np.block([[A, B], [np.zeros((2, 2 * m + 2))]]) / rate)
    z = np.linalg.eigvals(F[:2 * m, :2 * m] - F[:2 * m, 2 * m:] @ gain @ P)
    return float(np.log(np.max(np.abs(z))) * rate)


def test_default_lqr_destabilises_the_undamped_fem_arm(arm):
    """The default LQR's sampled loop on fem:4, linearised at rest: unstable without damping
    (growth about 200 1/s, a mode aliased to the Nyquist frequency; the exact model with 5 to 8
    modes per link gives 210 to 600 1/s), stable with damping ratios of 0.1 % (stiffness-
    proportional in the finite-element arm: the high modes are strongly damped)."""
    ctrl = fc.build_controller("lqr", arm, target=(0.1, 0.1))
    assert _sampled_loop_growth(arm, 4, ctrl.controller.gain, ctrl.rate) > 100.0
    assert abs(_sampled_loop_growth(arm, 2, ctrl.controller.gain, ctrl.rate)) < 0.1
    p = arm.parameters
    damped = Arm(dataclasses.replace(p, link1=dataclasses.replace(p.link1, damping=(1e-3, 1e-3)),
                                     link2=dataclasses.replace(p.link2, damping=(1e-3, 1e-3))))
    ctrl = fc.build_controller("lqr", damped, target=(0.1, 0.1))
    assert _sampled_loop_growth(damped, 4, ctrl.controller.gain, ctrl.rate) < 0.0


def test_failed_step_has_its_own_status(arm):
    """An absurd fixed step (50 ms, no reduction allowed) under a large torque: Newton's method
    fails, the run ends with status fem-step-failed naming the time, the samples before are kept."""
    fem = fem_plant(arm, 2, step=0.05, min_step=0.05)
    tr = fc.simulate(fem, np.zeros(fem.nq), duration=1.0, torque=(5.0, 5.0), dt=0.05)
    assert not tr.success and tr.status == "fem-step-failed"
    assert "t = " in tr.message and tr.info["t_fail"] is not None and tr.info["t_fail"] < 1.0
    assert 1 <= len(tr.t) < 21 and np.all(np.isfinite(tr.q))


def test_simulator_options(arm):
    fem = fem_plant(arm, 1)
    with pytest.raises(InputError, match="method"):
        fc.simulate(fem, np.zeros(fem.nq), duration=0.01, method="rk4")
    with pytest.raises(InputError, match="q0"):
        fc.simulate(fem, np.zeros(6), duration=0.01)

    def broken(t, y):
        raise RuntimeError("sensor unplugged")

    tr = fc.simulate(fem, np.zeros(fem.nq), duration=0.01, controller=broken, rate=1000.0)
    assert tr.status == "controller-error" and "sensor unplugged" in tr.message
    with pytest.raises(InputError, match="two torques"):
        fc.simulate(fem, np.zeros(fem.nq), duration=0.01, controller=lambda t, y: np.zeros(3), rate=1000.0)


def test_energy_conserved_without_damping_and_dissipated_with_it(arm):
    """Free vibration from link 1's first mode deflected by 2 mm, 0.5 s. Undamped, the FEM arm's
    energy (kinetic plus elastic, computed here from the nodes) starts at the exact model's and
    stays within 1e-4 of it: generalized-alpha at spectral radius 0.99 dissipates only the modes
    far above the view's band that the initial shape excites (measured 1.3e-5). With damping
    ratios 0.02 the energy left at 0.5 s is within 5 % of the exact model's (measured 3 %: the
    FEM's damping is stiffness-proportional, the exact model's modal)."""
    q0 = np.zeros(8)
    q0[2] = 2e-3
    left = {}
    for zeta in (0.0, 0.02):
        p = arm.parameters
        p = dataclasses.replace(p, link1=dataclasses.replace(p.link1, damping=(zeta, zeta)),
                                link2=dataclasses.replace(p.link2, damping=(zeta, zeta)))
        tr = fc.simulate(fem_plant(Arm(p), 4), q0, duration=0.5, dt=5e-3)
        exact = Arm(with_modes(p, 3), model="exact")
        ref = fc.simulate(exact, q0, duration=0.5, dt=5e-3)
        assert tr.energy[0] == pytest.approx(ref.energy[0], rel=1e-5)
        left[zeta] = (tr.energy[-1] / tr.energy[0], ref.energy[-1] / ref.energy[0])
    assert abs(left[0.0][0] - 1.0) < 1e-4
    assert left[0.02][0] == pytest.approx(left[0.02][1], rel=0.05) and left[0.02][0] < 0.7


def test_cli_open_loop(tmp_path, capsys):
    import json

    from flexcontrol.cli.app import main

    out = tmp_path / "f.npz"
    code = main(["simulate", "--plant", "fem:2", "--duration", "0.05", "--torque", "pulse:0.1,0,0.02",
                 "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "success" and summary["plant"].startswith("fem:2")
    tr = fc.Trajectory.load(out)
    assert tr.info["model"] == "fem:2" and tr.q.shape == (51, 8)
