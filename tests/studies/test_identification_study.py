"""The identification study (quick variant): one true arm, recorded on the exact plant through noisy
16-bit encoders and fitted from the preset; its results, its estimates and its report section."""

import json

import pytest

from flexcontrol import Arm
from flexcontrol.studies.builtin import identification as ident
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, run_study

#: Tolerances on the quick arm's estimates, relative. The fit's model (explicit, two modes per link)
#: is not the plant (exact, three): its truncation biases EI and the payload by about 1 to 2 % on a
#: 6 to 8 s record, and damping, which dissipates little energy over the record, absorbs model error
#: first. These are the study's own tolerances (ident.TOLERANCES), stated here so that a change there
#: is a change seen in the test.
TOL = {"link1.flexural_rigidity": 0.03, "link2.flexural_rigidity": 0.03, "payload.mass": 0.05, "damping": 0.30}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    res = run_study(ident.NAME, Arm.from_preset(), out, quick=True)
    return out, res, json.loads((out / ident.NAME / RESULTS_FILE).read_text())


def test_registered():
    assert ident.NAME in STUDIES and STUDIES[ident.NAME].title == ident.TITLE


def test_quick_results(quick):
    out, res, doc = quick
    assert doc["quick"] is True
    tables = {t["id"]: t for t in doc["tables"]}
    assert set(tables) == {"estimates", "fits", "validation", "checks"}
    rows = tables["estimates"]["rows"]
    assert {r[1] for r in rows} == set(TOL) and {r[0] for r in rows} == {"(a)"}
    for r in rows:   # arm, unknown, unit, true, estimate, error %, standard error, tolerance %, within
        true, est, err = float(r[3]), float(r[4]), float(r[5])
        assert abs(est / true - 1) <= TOL[r[1]], r
        assert err == pytest.approx(100 * (est / true - 1), abs=0.01 + 1e-3 * abs(err))  # printed to 4 digits
        assert float(r[7]) == pytest.approx(100 * TOL[r[1]]) and r[8] == "yes"
    fit = tables["fits"]["rows"][0]
    assert fit[2] == ident.PLANT and int(fit[4]) >= 1 and float(fit[5]) > 0
    designs = [r[1] for r in tables["validation"]["rows"]]
    assert designs == list(ident.DESIGNS) and all(r[2] == "success" for r in tables["validation"]["rows"])
    # every check is in the table, and the study's success is theirs
    checks = tables["checks"]["rows"]
    assert len(checks) == len(TOL) + 1
    assert res.success == all(r[1] == "yes" for r in checks) and res.success, res.message
    assert (out / ident.NAME / "fit.png").is_file() and (out / ident.NAME / "fit.pdf").is_file()
    assert all((out / ident.NAME / f).is_file() for f in doc["data"])
    assert doc["metrics"]["arm_a_simulations"] <= ident.MAX_EVALUATIONS[0] + 5   # an iteration is 1 + 4 runs


def test_quick_resumes_from_its_cases(quick, tmp_path):
    """A second run loads the stored fit instead of fitting again: the same tables."""
    out, _, doc = quick
    again = run_study(ident.NAME, Arm.from_preset(), out, quick=True)
    assert [t["rows"] for t in again.to_dict()["tables"]] == [t["rows"] for t in doc["tables"]]


def test_a_failed_check_shows(quick):
    """An estimate out of its tolerance is a failed check, not a hidden one."""
    _, _, doc = quick
    spec = ident.cases(Arm.from_preset(), True)[0]
    res = dict(next(iter([json.loads(p.read_text())["result"] for p in
                          (quick[0] / ident.NAME / "cases").glob("*.json")])))
    res["estimates"] = dict(res["estimates"], **{"payload.mass": 1.2 * res["truth"]["payload.mass"]})
    checks = ident.checks_of([spec], [res])
    bad = [c for c in checks if not c[1]]
    assert [c[0] for c in bad] == ["(a) payload.mass within 5 %"] and "+20.00 %" in bad[0][2]


def test_report_has_the_section(quick, tmp_path):
    from pypdf import PdfReader

    from flexcontrol.report.build import build_report

    out, _, _ = quick
    pdf = build_report([ident.NAME], out, tmp_path / "report.pdf")
    text = " ".join(" ".join(p.extract_text().split()) for p in PdfReader(pdf).pages)
    assert ident.TITLE in text and "Estimates against the true arms" in text
