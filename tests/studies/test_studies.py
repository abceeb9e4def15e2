"""Tests of flexcontrol.studies.framework: the registered studies (quick mode) and the sweep helper."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flexcontrol import Arm
from flexcontrol.errors import InputError
from flexcontrol.studies.framework import (RESULTS_FILE, STUDIES, TIMING_FILE, case_key, dump_json, get_study, run_cases,
                                 run_study)
from flexcontrol.studies.builtin import model_validation as mv

ROOT = Path(__file__).resolve().parents[2]
TESTS = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def arm():
    return Arm.from_preset()


@pytest.fixture
def quick_results(quick_study):
    """``{name: (out_dir, result)}`` of the two quick studies on the benchmark arm."""
    return {name: quick_study(name) for name in ("model-validation", "open-loop-response")}


def _load(out, name):
    return json.loads((out / name / RESULTS_FILE).read_text())


# ---------------------------------------------------------------------------------- registry
def test_registry_lists_the_studies():
    assert {"model-validation", "open-loop-response"} <= set(STUDIES)
    assert get_study("open-loop-response").title


def test_unknown_study_names_the_known_ones():
    with pytest.raises(InputError, match="known: .*model-validation"):
        get_study("no-such-study")


# ---------------------------------------------------------------------------------- model validation
def test_published_table_at_printed_precision():
    assert mv.at_printed_precision(0.4797, "0.48") == "0.48"
    assert mv.at_printed_precision(-10.85257, "-10.853") == "-10.853"
    assert mv.at_printed_precision(-0.0004, "0.000") == "0.000"


def test_model_validation_quick(quick_results, arm):
    out, r = quick_results["model-validation"]
    assert r.success, r.message
    doc = _load(out, "model-validation")
    m = doc["metrics"]
    # every entry of the published modal table, at the printed digits
    assert m["modal_entries_compared"] == 20
    assert m["modal_entries_matched"] == 20
    # explicit model == independent derivation to round-off
    assert m["derivation_states"] >= 100
    assert m["B_max_rel_err"] < mv.MODEL_TOL
    assert m["h_max_rel_err"] < mv.MODEL_TOL
    # the list as printed is wrong by O(1): the errata matter
    assert m["h_max_rel_err_published_coefficients"] > 1e-3
    # energy conserved (u = 0, D = 0), and the power balance holds with torques
    assert m["energy_drift_rel"] < mv.ENERGY_TOL
    assert m["power_balance_residual_rel"] < mv.POWER_TOL
    # exact clamped-mass link frequencies do not depend on the mode count; the arm's converge
    assert m["link_frequency_spread_rel"] < 1e-12
    assert m["locked_f1_f2_change_last_step_rel"] < 1e-3
    titles = [t["title"] for t in doc["tables"]]
    assert any("Errata" in t for t in titles)
    errata = next(t for t in doc["tables"] if "Errata" in t["title"])
    assert len(errata["rows"]) >= 1
    conv = next(t for t in doc["tables"] if "modes per link" in t["title"])
    assert [row[0] for row in conv["rows"]] == [1, 2, 3]
    # locked-joint frequencies decrease (Rayleigh-Ritz: more modes, lower or equal bounds)
    f1 = [float(row[1]) for row in conv["rows"]]
    assert all(a >= b - 1e-9 for a, b in zip(f1, f1[1:]))
    assert doc["seeds"] == {"random_states": mv.SEED}


def test_study_writes_png_and_pdf_pairs(quick_results):
    for name, (out, r) in quick_results.items():
        d = out / name
        pngs = {Path(f).stem for f in r.figures if f.endswith(".png")}
        pdfs = {Path(f).stem for f in r.figures if f.endswith(".pdf")}
        assert pngs and pngs == pdfs
        for f in r.figures + r.data:
            assert (d / f).stat().st_size > 0
        assert (d / TIMING_FILE).exists()
        assert not list(d.rglob(".*.tmp"))


def test_open_loop_response_quick(quick_results, arm):
    out, r = quick_results["open-loop-response"]
    assert r.success, r.message
    m = r.metrics
    # deflections are physical: nonzero, within the small-deflection validity region
    assert 0 < m["peak_tip_deflection_link1_mm"] < 0.25e3 * arm.lengths[0]
    assert 0 < m["peak_tip_deflection_link2_mm"] < 0.25e3 * arm.lengths[1]
    # undamped, open loop: vibration remains after the manoeuvre
    assert m["residual_vibration_link1_mm"] > 0.1
    data = np.load(out / "open-loop-response" / "trajectory.npz", allow_pickle=False)
    t, e = data["t"], data["energy"]
    # after the torques stop (t > 2T) the energy is constant (D = 0)
    after = e[t > 2 * 0.5 + 1e-9]
    assert np.ptp(after) < 1e-8 * np.max(e)
    assert m["residual_energy_J"] > 0


def test_results_are_deterministic(quick_results, arm, tmp_path):
    # the stored runs may come from another process of the session: the same bytes
    for name in ("open-loop-response", "model-validation"):
        run_study(name, arm, tmp_path, quick=True)
        a, b = quick_results[name][0] / name, tmp_path / name
        assert (a / RESULTS_FILE).read_bytes() == (b / RESULTS_FILE).read_bytes()
        files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file() and p.name != TIMING_FILE)
        for f in files:
            assert (a / f).read_bytes() == (b / f).read_bytes(), f


def test_study_script_runs(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "studies" / "open_loop_response.py"), "--quick", "--out",
                        str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "open-loop-response" / RESULTS_FILE).read_text())
    assert doc["success"] and doc["quick"]


# ---------------------------------------------------------------------------------- sweeps
def _record(case):
    """A case function that logs each call (by file, so it works across processes)."""
    log = Path(case["log"])
    (log / f"{case['x']}.{os.getpid()}.{time.monotonic_ns()}").touch()
    if case["x"] >= 3 and Path(case["flag"]).exists():
        raise RuntimeError(f"case {case['x']} interrupted")
    time.sleep(case.get("sleep", 0.0))
    return {"x": case["x"], "square": case["x"] ** 2}


def _calls(log):
    return sorted(int(p.name.split(".")[0]) for p in Path(log).iterdir())


def _cases(tmp_path, n=6, sleep=0.0):
    log = tmp_path / "log"
    log.mkdir(exist_ok=True)
    flag = tmp_path / "fail"
    return [{"x": x, "log": str(log), "flag": str(flag), "sleep": sleep} for x in range(n)], log, flag


def _check_files(d, cases):
    """Every stored file is complete and belongs to its case; no temporary files remain."""
    keys = {case_key(c, f"{__name__}:_record"): c for c in cases}
    for p in d.iterdir():
        assert p.suffix == ".json" and not p.name.startswith("."), p.name
        doc = json.loads(p.read_text())
        assert doc["case"] == keys[p.stem]
        assert doc["result"]["square"] == doc["case"]["x"] ** 2


@pytest.mark.parametrize("executor", ["serial", "local"])
def test_interrupted_sweep_resumes(tmp_path, executor):
    cases, log, flag = _cases(tmp_path)
    d = tmp_path / "cases"
    flag.touch()
    with pytest.raises(RuntimeError, match="interrupted"):
        run_cases(cases, _record, out_dir=d, executor=executor)
    _check_files(d, cases)
    stored = {json.loads(p.read_text())["case"]["x"] for p in d.iterdir()}
    assert 3 not in stored
    if executor == "serial":
        assert stored == {0, 1, 2}
    flag.unlink()
    for p in log.iterdir():
        p.unlink()
    res = run_cases(cases, _record, out_dir=d, executor=executor)
    assert [r["square"] for r in res] == [x * x for x in range(6)]
    assert set(_calls(log)) == set(range(6)) - stored  # finished cases were not recomputed
    _check_files(d, cases)
    for p in log.iterdir():
        p.unlink()
    run_cases(cases, _record, out_dir=d, executor=executor)
    assert _calls(log) == []


def test_killed_sweep_resumes(tmp_path):
    cases, log, _ = _cases(tmp_path, n=8, sleep=0.4)
    d = tmp_path / "cases"
    script = (f"import sys; sys.path.insert(0, {str(TESTS)!r}); import json, test_studies as t; "
              f"from flexcontrol.studies.framework import run_cases; "
              f"run_cases(json.loads(sys.argv[1]), t._record, out_dir=sys.argv[2], executor='serial')")
    proc = subprocess.Popen([sys.executable, "-c", script, json.dumps(cases), str(d)], start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if d.is_dir() and len([p for p in d.iterdir() if p.suffix == ".json"]) >= 2:
                break
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    for p in d.glob(".*.tmp"):  # a write cut by SIGKILL leaves at most a temporary file
        p.unlink()
    _check_files(d, cases)
    stored = {json.loads(p.read_text())["case"]["x"] for p in d.iterdir()}
    assert 2 <= len(stored) < 8
    for p in log.iterdir():
        p.unlink()
    res = run_cases(cases, _record, out_dir=d, executor="serial")
    assert [r["x"] for r in res] == list(range(8))
    assert set(_calls(log)) == set(range(8)) - stored


def test_corrupt_case_file_is_recomputed(tmp_path):
    cases, log, _ = _cases(tmp_path, n=2)
    d = tmp_path / "cases"
    run_cases(cases, _record, out_dir=d, executor="serial")
    victim = d / f"{case_key(cases[1], f'{__name__}:_record')}.json"
    victim.write_text('{"case": ')
    for p in log.iterdir():
        p.unlink()
    run_cases(cases, _record, out_dir=d, executor="serial")
    assert _calls(log) == [1]
    _check_files(d, cases)


def test_unknown_executor_and_missing_dask(tmp_path):
    with pytest.raises(InputError, match="known: .*local"):
        run_cases([{"x": 1}], dict, out_dir=tmp_path, executor="threads")
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match="--executor"):
            run_cases([{"x": 1}], dict, out_dir=tmp_path, executor="dask")


def test_dump_json_is_canonical():
    a = dump_json({"b": np.float64(0.1), "a": [np.int64(1), float("nan")]})
    assert a == dump_json({"a": [1, None], "b": 0.1})
