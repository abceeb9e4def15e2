"""Tests of the tip-tracking study (quick mode): every controller on one planned tip manoeuvre."""

import csv
import json
import math

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, TIMING_FILE
from flexcontrol.studies.builtin import tip_tracking as tt


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


@pytest.fixture
def quick_run(quick_study):
    out, res = quick_study(tt.NAME)
    return out, res, json.loads((out / tt.NAME / RESULTS_FILE).read_text())


def test_registered():
    assert tt.NAME in STUDIES and STUDIES[tt.NAME].title == tt.TITLE


def test_files(quick_run):
    out, res, doc = quick_run
    sdir = out / tt.NAME
    assert (sdir / TIMING_FILE).is_file()
    assert doc["quick"] is True and doc["name"] == tt.NAME and doc["seeds"] == {"lqg_sensor_noise": tt.SEED}
    for rel in doc["figures"] + doc["data"]:
        assert (sdir / rel).is_file(), rel
    for stem in ("tip_paths", "tip_error", "tip_deflections", "torques"):
        assert {f"{stem}.png", f"{stem}.pdf"} <= set(doc["figures"])
    assert {"metrics.csv", "trajectories.npz"} <= set(doc["data"])
    with open(sdir / "metrics.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][0] == "controller" and [r[0] for r in rows[1:]] == list(tt.CONTROLLERS)


def test_physical_checks(quick_run, arm):
    out, res, doc = quick_run
    assert res.success, res.message
    table = doc["tables"][0]
    status, verdict = table["columns"].index("status"), table["columns"].index("verdict")
    assert [r[0] for r in table["rows"]] == list(tt.CONTROLLERS)
    assert all(r[status] == "success" for r in table["rows"])
    # status and verdict differ: joint PD completes but chatters between the torque limits and
    # leaves the tip 0.1 m off its path; the trackers of the tip plan meet every rule but the step time
    verdicts = {r[0]: r[1] for r in next(t for t in doc["tables"] if t["id"] == "verdicts")["rows"]}
    assert table["rows"][0][verdict] == "FAIL" and "chattering" in verdicts["joint PD"]
    assert "tracking: RMS tip error" in verdicts["joint PD"]
    for name in tt.TIP_TRACKERS:
        assert all(x.startswith("real time") for x in verdicts[name].split("; ")) or verdicts[name] == "pass", name
    rules = next(t for t in doc["tables"] if t["id"] == "rules")["rows"]
    assert ["tracking", "RMS tip error during the move <= 10 mm"] in rules
    m = doc["metrics"]
    assert m["controllers_completed"] == m["controllers"] == len(tt.CONTROLLERS)
    inv, ct = m["inversion_dlqr_tip_rms_error_mm"], m["computed_torque_dlqr_tip_rms_error_mm"]
    assert inv * tt.INVERSION_GAIN <= ct
    assert m["computed_torque_over_inversion_tip_rms"] >= tt.INVERSION_GAIN
    # inversion + feedback: sub-0.1 mm tip tracking and settled at the end of the move
    assert inv < 0.1 and m["inversion_dlqr_settling_time_s"] == 0.0
    checks = next(t for t in doc["tables"] if t["id"] == "checks")
    assert all(r[1] == "yes" for r in checks["rows"])

    trajs = np.load(out / tt.NAME / "trajectories.npz")
    lim = np.asarray(tt.TORQUE_LIMIT)
    t_des, tip_des = trajs["desired_t"], trajs["desired_tip"]
    # common time origin: the desired tip rests at the start of the path until t_pre
    assert np.allclose(tip_des[t_des < m["t_pre_s"]], tt.START_TIP, atol=1e-12)
    assert np.allclose(tip_des[-1], tt.END_TIP, atol=1e-9)
    for name in tt.CONTROLLERS:
        s = tt._slug(name)
        t, u, tip = trajs[f"{s}_t"], trajs[f"{s}_u"], trajs[f"{s}_tip"]
        assert np.isclose(t[0], 0.0) and np.isclose(t[-1], m["duration_s"])
        assert np.all(np.abs(u) <= lim + 1e-9), name
        # every run starts at rest with the tip at the start of the path
        assert np.linalg.norm(tip[0] - tt.START_TIP) < 1e-4, name
        assert math.isfinite(m[f"{s}_compute_per_sample_s"]) and m[f"{s}_compute_per_sample_s"] > 0
        assert m[f"{s}_energy_j"] > 0


def test_failure_is_data(arm, monkeypatch):
    """A controller that raises is recorded with its status, not propagated."""
    P = tt.build_plans(arm, quick=True)

    def broken(*a, **k):
        raise RuntimeError("design failed")

    monkeypatch.setattr(tt, "build_controller", broken)
    r = tt.run_controller(arm, "DLQR", P, True)
    assert r["success"] is False and r["status"] == "error" and "design failed" in r["message"]
    assert r["trajectory"] is None and math.isnan(r["metrics"]["tip_rms_move_m"])
    table = tt.metrics_table([r])
    row = table["rows"][0]
    assert row[0] == "DLQR" and row[table["columns"].index("status")] == "error" and row[-1] == "FAIL"
    assert r["reasons"] == ["did not complete (error)"]


def test_delayed_plan_keeps_the_path(arm):
    from flexcontrol.planning import computed_torque_plan

    p = computed_torque_plan(arm, tt.tip_path(), dt=1e-3)
    d = tt.delayed(p, 0.1, 2.0)
    assert np.isclose(d.t_pre, 0.1) and np.isclose(d.duration, 2.0)
    k = np.searchsorted(d.t, 0.1 + 0.75 - 1e-9)
    assert np.allclose(d.tip_ref[k], p.tip_ref[np.searchsorted(p.t, 0.75 - 1e-9)], atol=1e-9)
    assert np.allclose(d.x_ref[0], p.x_ref[0]) and np.allclose(d.x_ref[-1], p.x_ref[-1])
