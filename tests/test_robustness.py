"""Tests of the robustness study (quick mode) and its plant/controller plumbing."""

import json

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, run_study
from flexcontrol.studies.builtin import controller_comparison as cc
from flexcontrol.studies.builtin import robustness as rb

OUTCOMES = {"settled", "converging", "not converging", "growing", "saturated", "diverged", "error"}


@pytest.fixture(scope="module")
def study(tmp_path_factory, arm):
    out = tmp_path_factory.mktemp("results")
    res = run_study(rb.NAME, arm, out, quick=True)
    return out, res


@pytest.fixture(scope="module")
def cases(study, arm):
    from flexcontrol.studies.framework import run_cases

    out, _ = study
    cs = rb.make_cases(arm, True)
    # everything is stored: a serial executor would compute nothing new
    res = run_cases(cs, rb.evaluate_case, out_dir=out / rb.NAME / "cases", executor="serial")
    return list(zip(cs, res))


def _pick(cases, family, controller, **plant):
    hits = [r for c, r in cases if c["family"] == family and c["controller"] == controller
            and all(c["plant"][k] == v for k, v in plant.items())]
    assert len(hits) == 1
    return hits[0]


# ---------------------------------------------------------------------------------- plumbing
def test_state_map_is_truncation_for_more_modes(arm):
    plant = Arm(rb.plant_parameters(arm.parameters, extra_modes=1))
    S = rb.design_state_map(arm, plant)
    keep = [0, 1, 2, 3, 5, 6]
    E = np.zeros((12, 16))
    for i, j in enumerate(keep + [8 + k for k in keep]):
        E[i, j] = 1.0
    # the clamped-mass modes are exact: the first two of the 3-mode link are the 2-mode link's
    assert np.allclose(S, E, atol=1e-9)
    assert np.allclose(rb.design_state_map(arm, arm), np.eye(12), atol=1e-12)


def test_state_map_keeps_the_deflection_field(arm):
    # a payload change alters the shapes; the mapped amplitudes reproduce the plant's deflection
    # field in the design modes (least squares in the kinetic-energy norm): tip deflections agree
    plant = Arm(rb.plant_parameters(arm.parameters, payload_kg=0.3))
    S = rb.design_state_map(arm, plant)
    q = np.r_[0.1, 0.4, 0.01, -0.002, 0.004, 0.001]
    qd = S[:6, :6] @ q
    assert np.allclose(qd[:2], q[:2])
    assert np.allclose(arm.tip_deflections(qd), plant.tip_deflections(q), rtol=0.05)


def test_embedded_feedback_equals_view(arm, rng):
    from flexcontrol.design.laws import design_lqr

    plant = Arm(rb.plant_parameters(arm.parameters, payload_kg=0.2, extra_modes=1))
    S = rb.design_state_map(arm, plant)
    ctrl = design_lqr(arm, theta_ref=cc.TARGET, discrete=True).controller
    view, fast = rb.DesignStateView(ctrl, S), rb.embed_state_feedback(ctrl, S)
    for x in rng.normal(size=(5, 16)):
        assert np.allclose(view(0.0, x), fast(0.0, x), rtol=1e-12, atol=1e-12)


def test_perturbations_cover_the_brief(arm):
    fams = {f for f, _, _ in rb.perturbations(arm, quick=False)}
    assert fams == {"nominal", "payload", "stiffness", "modes", "noise", "torque"}
    pay = [v for f, v, _ in rb.perturbations(arm, quick=False) if f == "payload"]
    assert min(pay) == 0.0 and max(pay) == 0.5
    # noise cases only for the controller that has a sensor model
    assert {c["controller"] for c in rb.make_cases(arm, True) if c["family"] == "noise"} == {"LQG"}


# ---------------------------------------------------------------------------------- the study
def test_quick_study_records_every_case(study, cases):
    out, res = study
    assert rb.NAME in STUDIES
    assert res.success, res.message
    doc = json.loads((out / rb.NAME / RESULTS_FILE).read_text())
    for rel in doc["figures"] + doc["data"]:
        assert (out / rb.NAME / rel).is_file(), rel
    assert {"robustness.png", "robustness.pdf"} <= set(doc["figures"])
    assert doc["metrics"]["cases"] == len(cases) and doc["metrics"]["cases_error"] == 0
    for c, r in cases:
        assert r["outcome"] in OUTCOMES and r["stable"] == (r["outcome"] in rb.STABLE)
        if r["outcome"] == "diverged":  # the run stopped early; the reason is recorded
            assert r["sim_status"] != "success" and r["simulated_s"] < c["duration"]
    matrix = next(t for t in doc["tables"] if t["title"].startswith("Outcome"))
    assert matrix["columns"][1:] == list(rb.CONTROLLERS)


def test_nominal_case_is_the_comparison_run(arm, cases):
    """Same designs, plant, manoeuvre and simulator as controller-comparison: same numbers and verdict."""
    man = cc.manoeuvre(True)
    specs = cc.build_controllers(arm, True)
    for name in rb.CONTROLLERS:
        ref = cc.run_controller(arm, name, specs[name], man)
        passed = ref["success"] and ref["within_limits"] and \
            ref["metrics"]["final_joint_error_rad"] < cc.FINAL_FRACTION[0] * ref["move_rad"]
        got = _pick(cases, "nominal", name)
        assert got["stable"] == passed, name
        for key in ("tip_rms_error_m", "residual_vibration_m", "peak_torque1_nm", "final_joint_error_rad"):
            assert got["metrics"][key] == pytest.approx(ref["metrics"][key], rel=1e-12, abs=1e-15), (name, key)
        if got["linear_spectral_radius"] is not None:  # the linear check agrees with the design's
            assert (got["linear_spectral_radius"] < 1.0) == bool(specs[name]["stable"])


def test_heavier_payload_slows_the_manoeuvre(arm, cases):
    """More payload inertia with the same torque limits: the tip lags more (larger tip RMS error)."""
    masses = sorted({0.0, arm.parameters.payload.mass, *rb.PAYLOAD_KG[0]})
    checked = 0
    for name in rb.CONTROLLERS:
        runs = [_pick(cases, "nominal", name) if m == arm.parameters.payload.mass
                else _pick(cases, "payload", name, payload_kg=m) for m in masses]
        if all(r["stable"] for r in runs):
            rms = [r["metrics"]["tip_rms_error_m"] for r in runs]
            assert np.all(np.diff(rms) > 0), (name, rms)
            checked += 1
    assert checked >= 1
    # the plant's frequencies fall with the payload (what makes the fixed designs mismatched)
    f = [Arm(rb.plant_parameters(arm.parameters, payload_kg=m)).modes[1].frequency_hz[0] for m in masses]
    assert np.all(np.diff(f) < 0)


def test_rerun_resumes_from_the_stored_cases(study, arm):
    out, _ = study
    files = sorted((out / rb.NAME / "cases").glob("*.json"))
    stamps = [f.stat().st_mtime_ns for f in files]
    before = (out / rb.NAME / RESULTS_FILE).read_bytes()
    run_study(rb.NAME, arm, out, quick=True, executor="serial")
    assert [f.stat().st_mtime_ns for f in files] == stamps
    assert (out / rb.NAME / RESULTS_FILE).read_bytes() == before
