"""The identification study: its quick variant (one true arm, recorded on the exact plant through noisy
16-bit encoders and fitted from the preset), its results, estimates and report section; and a fit
starved of simulations, whose failed checks must show."""

import json

import pytest

from flexcontrol import Arm
from flexcontrol.studies.builtin import identification as ident
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, run_study

#: Tolerances on the quick arm's estimates, relative. The fit's model (explicit, two modes per link)
#: is not the plant (exact, three): its truncation biases EI and the payload by 1 to 2 % on the quick
#: variant's 6 s record (measured: EI2 +1.4 %, payload -1.2 %), and damping, which dissipates little
#: energy over the record, absorbs model error first. These are the study's own tolerances
#: (ident.TOLERANCES), written out so that a change there is a change seen here.
TOL = {"link1.flexural_rigidity": 0.03, "link2.flexural_rigidity": 0.03, "payload.mass": 0.05, "damping": 0.30}
TABLES = {"estimates", "fits", "validation", "checks"}


def _doc(out):
    return json.loads((out / ident.NAME / RESULTS_FILE).read_text())


def _tables(doc):
    return {t["id"]: t for t in doc["tables"]}


def _report_text(out, tmp_path):
    from pypdf import PdfReader

    from flexcontrol.report.build import build_report

    pdf = build_report([ident.NAME], out, tmp_path / "report.pdf")
    return " ".join(" ".join(p.extract_text().split()) for p in PdfReader(pdf).pages)


def test_registered():
    assert ident.NAME in STUDIES and STUDIES[ident.NAME].title == ident.TITLE


@pytest.fixture(scope="module")
def starved(tmp_path_factory):
    """The quick variant with a fit of at most 3 simulations (one iteration per stage): about 10 s."""
    mp = pytest.MonkeyPatch()
    mp.setattr(ident, "MAX_EVALUATIONS", (3, 3))
    out = tmp_path_factory.mktemp("starved")
    try:
        res = run_study(ident.NAME, Arm.from_preset(), out, quick=True, executor="serial")
    finally:
        mp.undo()
    return out, res, _doc(out)


def test_a_starved_fit_fails_its_checks_visibly(starved, tmp_path):
    out, res, doc = starved
    tables = _tables(doc)
    assert set(tables) == TABLES and doc["quick"] is True
    checks = tables["checks"]["rows"]
    assert len(checks) == len(TOL) + 1          # each judged estimate, and the design
    failed = [r[0] for r in checks if r[1] == "NO"]
    assert failed and not res.success and res.status == "check-failed"
    assert doc["summary"].startswith("Failed checks: ") and all(c in res.message for c in failed)
    within = {r[1]: r[8] for r in tables["estimates"]["rows"]}
    assert {k for k, v in within.items() if v == "NO"} == {c.split()[1] for c in failed if "within" in c}
    assert int(tables["fits"]["rows"][0][4]) <= 3 + 5 * 3   # at most one iteration (1 + 4 runs) per stage
    assert (out / ident.NAME / "fit.png").is_file() and all((out / ident.NAME / f).is_file() for f in doc["data"])
    text = _report_text(out, tmp_path)
    assert ident.TITLE in text and "Estimates against the true arms" in text and "Failed checks" in text


def test_a_failed_estimate_is_a_failed_check(quick):
    """An estimate out of its tolerance is a failed check, named with its error."""
    spec = ident.cases(Arm.from_preset(), True)[0]
    res = json.loads(next((quick[0] / ident.NAME / "cases").glob("*.json")).read_text())["result"]
    good = dict(res, estimates=dict(res["truth"]))
    assert all(c[1] for c in ident.checks_of([spec], [good])[:-1])
    bad = dict(good, estimates=dict(good["estimates"], **{"payload.mass": 1.2 * res["truth"]["payload.mass"]}))
    failed = [c for c in ident.checks_of([spec], [bad]) if not c[1]]
    assert [c[0] for c in failed[:1]] == ["(a) payload.mass within 5 %"] and "+20.00 %" in failed[0][2]
    # an arm on a plant that is not checked adds no check, but its rows still show
    fem = dict(spec, plant="fem:4")
    assert ident.checks_of([fem], [bad]) == [] and {r["name"]: r["within"] for r in ident.error_rows(fem, bad)}["payload.mass"] is False


@pytest.fixture
def quick(quick_study):
    out, res = quick_study(ident.NAME)
    return out, res, _doc(out)


def test_quick_estimates_within_tolerance(quick, tmp_path):
    """The quick variant: about 55 simulations of the parametric explicit model (12 s measured on 2
    busy cores)."""
    out, res, doc = quick
    tables = _tables(doc)
    assert set(tables) == TABLES
    rows = tables["estimates"]["rows"]
    assert {r[1] for r in rows} == set(TOL) and {r[0] for r in rows} == {"(a)"}
    for r in rows:   # arm, unknown, unit, true, estimate, error %, standard error, tolerance %, within
        true, est, err = float(r[3]), float(r[4]), float(r[5])
        assert abs(est / true - 1) <= TOL[r[1]], r
        exact = doc["metrics"][f"arm_a_{r[1].replace('.', '_')}_error_pct"]
        assert err == pytest.approx(exact, abs=0.0051)   # the table's error, printed to two decimals
        assert exact == pytest.approx(100 * (est / true - 1), abs=0.05)   # the estimate is printed to 4 digits
        assert float(r[7]) == pytest.approx(100 * TOL[r[1]]) and r[8] == "yes"
    assert tables["fits"]["rows"][0][2] == ident.PLANT
    designs = [r[1] for r in tables["validation"]["rows"]]
    assert designs == list(ident.DESIGNS) and all(r[2] == "success" for r in tables["validation"]["rows"])
    assert res.success and all(r[1] == "yes" for r in tables["checks"]["rows"]), res.message
    assert doc["metrics"]["arm_a_simulations"] <= ident.MAX_EVALUATIONS[0] + 5   # an iteration is 1 + 4 runs
    assert ident.TITLE in _report_text(out, tmp_path)


def test_quick_resumes_from_its_cases(quick, tmp_path):
    """A second run loads the stored fit instead of fitting again: the same tables."""
    import shutil

    src, _, doc = quick
    out = tmp_path / "res"
    shutil.copytree(src, out)   # the session's run stays as it was
    again = run_study(ident.NAME, Arm.from_preset(), out, quick=True)
    assert [t["rows"] for t in again.to_dict()["tables"]] == [t["rows"] for t in doc["tables"]]
