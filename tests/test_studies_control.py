"""Tests of the control studies (quick mode): configuration dependence and controller comparison."""

import json

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, TIMING_FILE, run_study
from flexcontrol.studies.builtin import configuration_dependence as cd
from flexcontrol.studies.builtin import controller_comparison as cc


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


@pytest.fixture(scope="module")
def results(tmp_path_factory, arm):
    out = tmp_path_factory.mktemp("results")
    res = {name: run_study(name, arm, out, quick=True) for name in (cd.NAME, cc.NAME)}
    return out, res


def _load(out, name):
    return json.loads((out / name / RESULTS_FILE).read_text())


def _files_listed_exist(out, name, doc):
    for rel in doc["figures"] + doc["data"]:
        assert (out / name / rel).is_file(), rel
    stems = {f.rsplit(".", 1)[0] for f in doc["figures"]}
    for s in stems:
        assert f"{s}.png" in doc["figures"] and f"{s}.pdf" in doc["figures"]


def test_registered():
    assert {cd.NAME, cc.NAME} <= set(STUDIES)


# ---------------------------------------------------------------------------------- configuration dependence
def test_configuration_dependence_quick(results, arm):
    out, res = results
    r = res[cd.NAME]
    assert r.success, r.message
    doc = _load(out, cd.NAME)
    assert (out / cd.NAME / TIMING_FILE).is_file()
    assert doc["quick"] is True and doc["name"] == cd.NAME
    _files_listed_exist(out, cd.NAME, doc)
    assert {"frequencies.png", "rhp_zeros.png", "pole_zero.png"} <= set(doc["figures"])
    m = doc["metrics"]
    assert m["clamped_vs_eigenproblem_max_rel"] < cd.EIG_TOL
    assert m["regular_configurations"] >= 5
    assert m["regular_configurations_with_rhp_zeros"] == m["regular_configurations"]
    assert m["smallest_rhp_zero_regular_1_s"] > 0
    sweep = np.load(out / cd.NAME / "sweep.npz")
    th2 = sweep["theta2"]
    assert th2.min() == 0.0 and np.isclose(th2.max(), np.pi) and len(th2) < 20
    # the independent eigenproblem gives the clamped frequencies
    assert np.allclose(sweep["clamped_hz"], sweep["clamped_eig_hz"], rtol=1e-9)
    # freeing the joints (removing constraints from the flexible motion) raises the first frequency
    assert np.all(sweep["pinned_hz"][:, 0] > sweep["clamped_hz"][:, 0])
    # the joint PD adds the two rigid modes; all modes are stable (damping >= 0) and the arm is undamped
    # by itself, so pinned and clamped modes are undamped
    assert sweep["pd_hz"].shape[1] == arm.nq and np.all(sweep["pd_damping"] >= -1e-9)
    assert np.allclose(sweep["pinned_damping"], 0.0, atol=1e-9)
    # every regular configuration has RHP tip zeros
    regular = np.abs(np.sin(th2)) > cd.SINGULAR_TOL
    assert np.all(sweep["rhp_count"][regular] > 0)
    ids = [t["id"] for t in doc["tables"]]
    assert "checks" in ids and "configurations" in ids
    # every finding cites a table or figure of the study
    stems = {f.rsplit(".", 1)[0] for f in doc["figures"]}
    assert doc["findings"] and all(set(f["refs"]) <= set(ids) | stems for f in doc["findings"])


def test_eigen_check_direct(arm):
    got, ref, err = cd.eigen_check(arm, [0.0, 1.0, 2.5])
    assert got.shape == ref.shape == (3, arm.nq - 2)
    assert err < cd.EIG_TOL
    assert cd.is_singular(0.0) and cd.is_singular(np.pi) and not cd.is_singular(0.5)


# ---------------------------------------------------------------------------------- controller comparison
def test_controller_comparison_quick(results, arm):
    out, res = results
    r = res[cc.NAME]
    assert r.success, r.message
    doc = _load(out, cc.NAME)
    assert doc["quick"] is True and doc["seeds"] == {"lqg_sensor_noise": cc.SEED}
    _files_listed_exist(out, cc.NAME, doc)
    assert {"tip_paths.png", "tip_error.png", "tip_deflections.png", "torques.png"} <= set(doc["figures"])
    table = doc["tables"][0]
    assert [row[0] for row in table["rows"]] == list(cc.CONTROLLERS)
    assert all(row[-1] == "yes" for row in table["rows"])
    m = doc["metrics"]
    assert m["controllers_passed"] == m["controllers"] == len(cc.CONTROLLERS)
    trajs = np.load(out / cc.NAME / "trajectories.npz")
    move = max(abs(b - a) for a, b in zip(cc.START, cc.TARGET))
    lim = np.asarray(cc.TORQUE_LIMIT)
    for name in cc.CONTROLLERS:
        s = cc.slug(name)
        t, q, u = trajs[f"{s}_t"], trajs[f"{s}_q"], trajs[f"{s}_u"]
        # the run reached the end of the manoeuvre (no divergence, deflections valid)
        assert np.isclose(t[-1], cc.DURATION[0]), name
        # torques within the limits used
        assert np.all(np.abs(u) <= lim + 1e-12), name
        assert m[f"{s}_max_abs_torque1_nm"] <= lim[0] + 1e-12
        # the joints moved towards the target: final error well below the move
        err = np.max(np.abs(q[-1, :2] - np.asarray(cc.TARGET)))
        assert err < cc.FINAL_FRACTION[0] * move, name
        assert m[f"{s}_compute_per_sample_s"] > 0
        # deflections stay small against the link lengths (the validity region)
        w = arm.tip_deflections(q)
        assert np.max(np.abs(w)) < 0.2 * min(arm.lengths), name


def test_held_controller_holds_between_samples():
    calls = []

    def ctrl(t, y):
        calls.append(t)
        return np.array([t, -t])

    h = cc.HeldController(ctrl, rate=100.0, sim_rate=1000.0)
    h.reset()
    u = [h(k / 1000.0, None) for k in range(25)]
    assert len(calls) == 3
    assert np.allclose(u[9], [0.0, 0.0]) and np.allclose(u[10], [0.01, -0.01]) and np.allclose(u[24], [0.02, -0.02])
    with pytest.raises(ValueError):
        cc.HeldController(ctrl, rate=300.0, sim_rate=1000.0)
