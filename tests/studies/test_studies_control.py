"""Tests of the control studies (quick mode): configuration dependence and controller comparison."""

import json

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, TIMING_FILE
from flexcontrol.studies.builtin import configuration_dependence as cd
from flexcontrol.studies.builtin import controller_comparison as cc


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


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
def test_configuration_dependence_quick(quick_study, arm):
    out, r = quick_study(cd.NAME)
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
    # numerically zero zeros (at the stretched arm) are never counted or drawn as right-half-plane zeros
    assert all(float(z) > 1.0 for row in doc["tables"][0]["rows"] if row[-1] != "none" for z in row[-1].split(", "))
    # every finding cites a table or figure of the study
    stems = {f.rsplit(".", 1)[0] for f in doc["figures"]}
    assert doc["findings"] and all(set(f["refs"]) <= set(ids) | stems for f in doc["findings"])


def test_eigen_check_direct(arm):
    got, ref, err = cd.eigen_check(arm, [0.0, 1.0, 2.5])
    assert got.shape == ref.shape == (3, arm.nq - 2)
    assert err < cd.EIG_TOL
    assert cd.is_singular(0.0) and cd.is_singular(np.pi) and not cd.is_singular(0.5)


# ---------------------------------------------------------------------------------- controller comparison
def test_controller_comparison_quick(quick_study, arm):
    """Designed on the explicit model, run on the exact plant: files, limits, outcomes, honest verdicts."""
    out, r = quick_study(cc.NAME)
    assert r.success, r.message
    doc = _load(out, cc.NAME)
    assert doc["quick"] is True
    _files_listed_exist(out, cc.NAME, doc)
    assert {"tip_error.png", "torques.png"} <= set(doc["figures"])
    labels = [c[1] for c in cc.CONTROLLERS]
    trajs = np.load(out / cc.NAME / "trajectories.npz")
    lim = np.asarray(cc.torque_limit(arm))
    for table, (label, _start, _target) in zip(doc["tables"], cc.MANOEUVRES):
        # every controller is in one row; identical runs share a row named after all of them
        assert table["id"] == f"metrics-{label}"
        assert [name for row in table["rows"] for name in row[0].split(" = ")] == labels
        cells = [tuple(row[1:]) for row in table["rows"]]
        assert len(set(cells)) == len(cells)  # merged rows leave no two identical rows
        for row in table["rows"]:
            assert row[1] in ("settled", "not settled", "unstable", "model-invalid", "failed")
            # a verdict is "pass" only for a settled run
            assert row[-1] != "pass" or row[1] == "settled", row
        for name in labels:
            s = f"{label}_{cc.slug(name)}"
            u, q = trajs[f"{s}_u"], trajs[f"{s}_q"]
            # every controller is saturated at the same limit (the recorded torque is the applied one)
            assert np.all(np.abs(u) <= lim + 1e-12), name
            # the plant is the exact model with three modes per link: 2 + 3 + 3 coordinates
            assert q.shape[1] == 8
    # the default LQR passes both manoeuvres on the plant that is not its design model
    assert doc["metrics"]["large_lqr_tip_settling_time_s"] < cc.DURATION[0]
    assert all(set(f["refs"]) <= {t["id"] for t in doc["tables"]} | {"tip_error", "torques"} for f in doc["findings"])
    # real time: every controller has its step times against its period; none over it is recommended
    timing = next(t for t in doc["tables"] if t["id"] == "timing")
    assert [row[0] for row in timing["rows"]] == labels
    col = timing["columns"].index("p99 within the period")
    too_slow = {row[0] for row in timing["rows"] if row[col] == "NO"}
    for f in doc["findings"]:
        if f["headline"] and " use " in f["text"]:
            chosen = f["text"].split(" use ", 1)[1].split(":", 1)[0]
            assert not set(chosen.split(" = ")) & too_slow, f["text"]


def _rec(label, settle, rate, p99, vib=1e-4):
    """A passing run record of :func:`cc.choose`, with its timing."""
    return {"label": label, "metrics": {"tip_settling_time_s": settle, "residual_vibration_m": vib},
            "timing": {"period_s": 1.0 / rate, "p99_s": p99, "feasible": p99 <= 1.0 / rate}}


def test_choose_never_recommends_on_a_tie_or_a_late_controller():
    # 2.46 s against 2.47 s at 100 Hz: one sample apart, a tie; equal vibration: no choice
    pick, text = cc.choose([_rec("NMPC-RTI", 2.46, 100.0, 5e-3), _rec("linear MPC", 2.47, 100.0, 5e-3)])
    assert pick is None and "tie" in text and "2.46" in text and "2.47" in text
    # a tie on settling broken by a residual vibration clearly lower (beyond 10 % and 1 um)
    pick, text = cc.choose([_rec("A", 2.46, 100.0, 5e-3, vib=1e-4), _rec("B", 2.47, 100.0, 5e-3, vib=3e-4)])
    assert pick["label"] == "A" and "tie on tip settling" in text
    # vibrations below the 1 um floor do not break a tie
    pick, _ = cc.choose([_rec("A", 2.46, 100.0, 5e-3, vib=1e-8), _rec("B", 2.47, 100.0, 5e-3, vib=5e-7)])
    assert pick is None
    # more than one sample ahead: a choice
    pick, text = cc.choose([_rec("A", 2.40, 100.0, 5e-3), _rec("B", 2.47, 100.0, 5e-3)])
    assert pick["label"] == "A" and "settles first" in text
    # the fastest, but its p99 step time exceeds its period: not recommended, and the reason is given
    pick, text = cc.choose([_rec("fast", 2.0, 100.0, 14e-3), _rec("B", 2.47, 1000.0, 5e-5)])
    assert pick["label"] == "B" and "fast settles as fast or faster" in text and "14 ms exceeds its 10 ms" in text


def test_a_design_that_fails_its_rule_is_a_classified_result(arm, monkeypatch):
    """On an arm where a design rule finds no gains, the study records 'design failed', it does not stop."""
    import flexcontrol
    from flexcontrol.errors import InputError
    from flexcontrol.studies import setup

    def no_design(*args, **kwargs):
        raise InputError("arm", "test", "no joint PD on the search grid meets the robustness rule")

    monkeypatch.setattr(flexcontrol, "build_controller", no_design, raising=False)
    man = cc.manoeuvres(True)["small"]
    r = setup.run_closed_loop(arm, arm, "pd", man, torque_limit=(2.0, 1.0))
    assert r["outcome"] == "failed" and r["status"] == "design-failed" and not r["passed"]
    assert r["trajectory"] is None and "robustness rule" in r["reason"]
