"""The grey-box fit: recovers the parameters of a record from its own model, and (slow) the
acceptance scenario from the exact model with three modes per link and encoder noise."""

import dataclasses

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.errors import InputError
from flexcontrol.identify import JointRecord, design_excitation, held, identify


def _truth(arm, *, ei2, payload, zeta, modes=2):
    p = arm.parameters
    l1 = dataclasses.replace(p.link1, modes=modes, damping=(zeta,) * modes)
    l2 = dataclasses.replace(p.link2, modes=modes, damping=(zeta,) * modes, flexural_rigidity=ei2)
    return dataclasses.replace(p, link1=l1, link2=l2, payload=dataclasses.replace(p.payload, mass=payload))


def _record(plant, exc, noise=0.0, seed=7):
    tr = simulate(plant, np.zeros(plant.nq), duration=exc.duration - exc.step, torque=held(exc.t, exc.u),
                  dt=exc.step)
    assert tr.success
    th = tr.q[:, :2]
    if noise:
        res = 2 * np.pi / 2 ** 16  # a 16-bit encoder
        th = np.round((th + np.random.default_rng(seed).normal(0, noise * res, th.shape)) / res) * res
    return JointRecord(tr.t, th, tr.u)


def test_recovers_its_own_model(arm):
    """A noise-free record of the explicit model is fitted by the same model: the estimates are the
    truth to within the optimiser's termination (xtol 1e-6 on the log-parameters) and the
    integration error (rtol 1e-10), both far below the 1e-4 asserted; a few per cent from the start
    (a 2 s record: one stage)."""
    truth = _truth(arm, ei2=0.97, payload=0.103, zeta=0.01)
    exc = design_excitation(arm, 2.0)
    fit = identify(_record(Arm(truth), exc), arm)
    est = fit.estimates
    assert fit.success
    assert est["link1.flexural_rigidity"] == pytest.approx(1.0, rel=1e-4)
    assert est["link2.flexural_rigidity"] == pytest.approx(0.97, rel=1e-4)
    assert est["payload.mass"] == pytest.approx(0.103, rel=1e-4)
    assert est["damping"] == pytest.approx(0.01, rel=1e-3)  # damping is the least observable unknown
    assert fit.parameters.link2.damping == (est["damping"],) * 2
    assert all(v > 0 for v in fit.standard_errors.values())


def test_per_link_damping_and_bad_options(arm):
    exc = design_excitation(arm, 2.0)
    rec = _record(arm, exc)
    fit = identify(rec, arm, damping="per-link", max_evaluations=12)
    assert len(fit.estimates["damping"]) == 2
    assert fit.info["evaluations"] <= 12 + 6 * len(fit.info["stages"])  # an iteration is 1 + 5 runs
    with pytest.raises(InputError, match="damping"):
        identify(rec, arm, damping="each")
    with pytest.raises(InputError, match="max_evaluations"):
        identify(rec, arm, max_evaluations=0)
    with pytest.raises(InputError, match="JointRecord"):
        identify(rec.theta, arm)


@pytest.mark.slow
def test_acceptance_scenario(arm):
    """Data from the exact model with 3 modes per link, 1 % damping, EI2 x0.85, payload 0.15 kg and
    16-bit encoders, fitted from the preset with the explicit 2-mode model: within 3 % on both EIs,
    5 % on the payload and 30 % on damping (the issue's tolerances)."""
    truth = _truth(arm, ei2=0.85, payload=0.15, zeta=0.01, modes=3)
    exc = design_excitation(arm, 20.0)
    fit = identify(_record(Arm(truth, model="exact"), exc, noise=0.5), arm)
    est = fit.estimates
    assert abs(est["link1.flexural_rigidity"] / 1.0 - 1) <= 0.03
    assert abs(est["link2.flexural_rigidity"] / 0.85 - 1) <= 0.03
    assert abs(est["payload.mass"] / 0.15 - 1) <= 0.05
    assert abs(est["damping"] / 0.01 - 1) <= 0.3


@pytest.mark.slow
def test_friction_is_recovered_from_its_own_model():
    """A noise-free record of the explicit model with joint friction (viscous, Coulomb), fitted
    from the frictionless preset: the estimates are the truth (the fit's own model, so only the
    optimiser's tolerance and the 1e-10 integration remain)."""
    from flexcontrol.model.loads import JointFriction

    p = Arm.from_preset().parameters
    truth = dataclasses.replace(p, link1=dataclasses.replace(p.link1, damping=(0.01, 0.01)),
                                link2=dataclasses.replace(p.link2, damping=(0.01, 0.01)),
                                joint1=JointFriction(viscous=0.004, coulomb=0.003),
                                joint2=JointFriction(viscous=0.001, coulomb=0.001))
    start = Arm(p)
    exc = design_excitation(start, 6.0)
    tr = simulate(Arm(truth), np.zeros(6), duration=exc.duration, torque=held(exc.t, exc.u), dt=exc.step,
                  rtol=1e-11, atol=1e-13)
    rec = JointRecord(tr.t, tr.q[:, :2], tr.u[:len(tr.t)])
    fit = identify(rec, start, friction=True, max_evaluations=400)  # converges in about 260 (100 s)
    est = fit.estimates
    for key, value in (("joint1.viscous", 0.004), ("joint1.coulomb", 0.003), ("joint2.viscous", 0.001),
                       ("joint2.coulomb", 0.001), ("link2.flexural_rigidity", 1.0), ("payload.mass", 0.1)):
        assert est[key] == pytest.approx(value, rel=1e-4), key  # measured within 2e-8
    assert fit.parameters.joint1.coulomb == est["joint1.coulomb"] and fit.info["units"]["joint1.coulomb"] == "N m"
    corr = np.array(fit.correlations["matrix"])
    assert fit.correlations["names"] == list(est) and corr.shape == (len(est), len(est))
    np.testing.assert_allclose(np.diag(corr), 1.0, atol=1e-6)
    np.testing.assert_allclose(corr, corr.T, atol=1e-6)


def test_the_unknowns_write_into_the_parameters_they_name():
    from flexcontrol.identify.unknowns import unknowns_for

    p = Arm.from_preset().parameters
    unknowns = unknowns_for(p, damping="per-link", friction=True)
    assert [u.name for u in unknowns] == [
        "link1.flexural_rigidity", "link2.flexural_rigidity", "payload.mass", "damping.link1", "damping.link2",
        "joint1.viscous", "joint1.coulomb", "joint2.viscous", "joint2.coulomb"]
    for k, u in enumerate(unknowns):
        q = u.set(p, 0.0123 + 0.001 * k)
        obj, _, attr = u.name.partition(".")
        target = getattr(q, obj if obj != "damping" else attr)
        got = target.damping[0] if obj == "damping" else getattr(target, attr)
        assert got == 0.0123 + 0.001 * k and u.value(u.scaled(0.5)) == pytest.approx(0.5, rel=1e-15)


def test_recovers_its_own_model_with_root_curvatures(arm):
    """The noise-free record of the explicit model with its root curvatures (the model's
    sum_j phi_ij''(0) delta_ij): the fit of angles and curvatures returns the truth, as the fit
    of angles alone does (same 1e-4 argument), and reports the curvature residual and scale."""
    from flexcontrol.linear.system import root_curvature_matrix

    truth = Arm(_truth(arm, ei2=0.97, payload=0.103, zeta=0.01))
    exc = design_excitation(arm, 2.0)
    tr = simulate(truth, np.zeros(6), duration=exc.duration - exc.step, torque=held(exc.t, exc.u), dt=exc.step)
    rec = JointRecord(tr.t, tr.q[:, :2], tr.u, kappa=tr.q @ root_curvature_matrix(truth).T)
    fit = identify(rec, arm)
    est = fit.estimates
    assert est["link2.flexural_rigidity"] == pytest.approx(0.97, rel=1e-4)
    assert est["payload.mass"] == pytest.approx(0.103, rel=1e-4)
    assert est["damping"] == pytest.approx(0.01, rel=1e-3)
    assert len(fit.info["rms_curvature_per_m"]) == 2 and all(s > 0 for s in fit.info["curvature_scale_rad_m"])
    assert max(fit.info["rms_curvature_per_m"]) < 1e-4 * np.max(np.abs(rec.kappa))


def test_cli_writes_the_fit_report_and_refuses_outputs_onto_inputs(tmp_path, monkeypatch, capsys):
    """``identify --plot`` writes the figure beside the fitted file; an output onto the record or
    onto the other output is refused with status 2 before any fitting. (The command's entry point
    in this process: what is checked is its files, status and message, not the interpreter.)"""
    from types import SimpleNamespace

    import flexcontrol as fc
    from flexcontrol.cli.app import main
    from flexcontrol.identify import design_excitation
    from flexcontrol.identify.data import held

    arm = fc.Arm.from_preset()
    exc = design_excitation(arm, 2.0)
    tr = fc.simulate(arm, np.zeros(6), duration=2.0, torque=held(exc.t, exc.u), dt=exc.step)
    rec = tmp_path / "rec.csv"
    np.savetxt(rec, np.column_stack([tr.t, tr.q[:, :2], tr.u]), delimiter=",",
               header="t,theta1,theta2,u1,u2", comments="")
    monkeypatch.chdir(tmp_path)

    def run(*a):
        capsys.readouterr()
        code = main(["identify", str(rec), *a])
        return SimpleNamespace(returncode=code, stderr=capsys.readouterr().err)

    ok = run("-o", "fit.toml", "--plot", "fit.png", "--max-evaluations", "2")
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "fit.png").stat().st_size > 0 and (tmp_path / "fit.toml").exists()
    bad = run("-o", "a.toml", "--plot", "a.toml")
    assert bad.returncode == 2 and "--plot must end in" in bad.stderr
    start = tmp_path / "start.toml"
    start.write_text(arm.parameters.to_toml())
    before = start.read_text()
    same = run("-o", str(start), "--params", str(start))
    assert same.returncode == 2 and "is the --params input file" in same.stderr and "Traceback" not in same.stderr
    assert start.read_text() == before


def test_hub_inertias_are_identified_with_the_rest():
    """A record of the explicit arm (no model error) with hub inertias x0.8 and x1.25 besides EI2
    x0.85 and a 0.15 kg payload, with 1e-4 rad encoder noise: every unknown within 1 % (measured
    0.01 to 0.8 %; the noise and the record's length set the scatter)."""
    import flexcontrol as fc
    from flexcontrol.design import measurement_model
    from flexcontrol.identify import design_excitation
    from flexcontrol.identify.data import held

    start = fc.Arm.from_preset()
    p = start.parameters
    truth = dataclasses.replace(p, link2=dataclasses.replace(p.link2, flexural_rigidity=0.85, damping=(0.01, 0.01)),
                                link1=dataclasses.replace(p.link1, damping=(0.01, 0.01)),
                                payload=dataclasses.replace(p.payload, mass=0.15),
                                hub1=dataclasses.replace(p.hub1, inertia=0.8 * p.hub1.inertia),
                                hub2=dataclasses.replace(p.hub2, inertia=1.25 * p.hub2.inertia))
    exc = design_excitation(start, 8.0)
    tr = fc.simulate(fc.Arm(truth), np.zeros(6), duration=exc.duration - exc.step, torque=held(exc.t, exc.u), dt=exc.step)
    sensor = measurement_model(start, noise_std=(1e-4, 1e-4, 0.0, 0.0), seed=5, rate=1.0 / exc.step)
    theta = np.array([sensor(t, np.r_[q, qd])[:2] for t, q, qd in zip(tr.t, tr.q, tr.qd)])
    fit = identify(JointRecord(tr.t, theta, tr.u[:len(tr.t)]), start, hubs=True, max_evaluations=200)
    true = {"link1.flexural_rigidity": 1.0, "link2.flexural_rigidity": 0.85, "payload.mass": 0.15, "damping": 0.01,
            "hub1.inertia": truth.hub1.inertia, "hub2.inertia": truth.hub2.inertia}
    for k, v in true.items():
        assert fit.estimates[k] == pytest.approx(v, rel=0.01), k
