"""Tests of flexcontrol.report.build (PDF typesetting of stored study results) and its CLI."""

import dataclasses
import re

import pytest
from pypdf import PdfReader

from flexcontrol import Arm, ArmParameters
from flexcontrol.cli.app import main
from flexcontrol.errors import InputError
from flexcontrol.report.build import ReportError, build_report, find_results

NASTY = '#panic("x") *bold* _u_ $x$ <lab> @ref [c] `code` \\ "q" // not a comment'
DESCRIPTION = '#set text(fill: red) = heading? #{1 + 1}'


@pytest.fixture
def results(quick_study):
    """Two quick studies on the benchmark arm under a name and description full of markup
    (read only: a test that changes them works on a copy)."""
    p = ArmParameters.from_preset()
    arm = Arm(dataclasses.replace(p, name=NASTY, description=DESCRIPTION))
    out, _ = quick_study(("model-validation", "open-loop-response"), arm)
    return out, arm


def _text(pdf):
    reader = PdfReader(pdf)
    return reader, re.sub(r"\s+", " ", " ".join(page.extract_text() for page in reader.pages))


def test_report_renders(results, tmp_path):
    out, arm = results
    pdf = build_report(None, out, tmp_path / "report.pdf")
    reader, text = _text(pdf)
    assert len(reader.pages) >= 2
    assert sum(len(page.images) for page in reader.pages) >= 4  # the PNG figures are embedded
    for needle in ("Model validation", "Open-loop bang-bang response", "Reproducibility", "Errata",
                   arm.parameters.digest(), "numpy", "casadi"):
        assert needle in text, needle
    assert find_results(out) == ["model-validation", "open-loop-response"]


def test_user_text_is_typeset_literally(results, tmp_path):
    out, _ = results
    title = "*not bold* #panic(\"title\") $y$"
    _, text = _text(build_report(["open-loop-response"], out, tmp_path / "r.pdf", title=title))
    for piece in ('#panic("x")', "*bold*", "_u_", "$x$", "<lab>", "@ref", "[c]", "`code`", '"q"',
                  "// not a comment", "#set text(fill: red)", "#{1 + 1}", '*not bold* #panic("title") $y$'):
        assert piece in text, piece


def test_failed_typesetting_leaves_no_file(results, tmp_path, monkeypatch):
    import typst

    def broken(*args, **kwargs):
        raise RuntimeError("simulated typesetting failure")

    monkeypatch.setattr(typst, "compile", broken)
    target = tmp_path / "report.pdf"
    with pytest.raises(ReportError, match="simulated"):
        build_report(None, results[0], target)
    assert list(tmp_path.iterdir()) == []


def test_missing_results_are_an_input_error(tmp_path):
    with pytest.raises(InputError, match="study all"):
        build_report(None, tmp_path, tmp_path / "r.pdf")
    with pytest.raises(InputError, match="study run model-validation"):
        build_report(["model-validation"], tmp_path, tmp_path / "r.pdf")
    assert not (tmp_path / "r.pdf").exists()


def test_cli_report_and_errors(results, tmp_path, capsys):
    out, _ = results
    pdf = tmp_path / "cli.pdf"
    assert main(["--quiet", "report", "--results", str(out), "-o", str(pdf)]) == 0
    assert len(PdfReader(pdf).pages) >= 2
    assert main(["report", "--results", str(out), "--study", "nope", "-o", str(tmp_path / "x.pdf")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "known: " in err[0] and "model-validation" in err[0]
    assert main(["study", "run", "nope"]) == 2
    assert "known:" in capsys.readouterr().err
    assert main(["study", "list"]) == 0
    assert "open-loop-response" in capsys.readouterr().out
    assert not (tmp_path / "x.pdf").exists()


def test_cli_study_run(tmp_path, capsys):
    assert main(["--quiet", "study", "run", "open-loop-response", "--quick", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "open-loop-response" / "results.json").exists()
    assert main(["study", "run", "open-loop-response", "--executor", "nope", "--out", str(tmp_path)]) == 2
    assert "executor" in capsys.readouterr().err


def test_report_accepts_several_names_after_one_study_option(quick_study, tmp_path):
    import subprocess
    import sys

    out, _ = quick_study("open-loop-response")
    r = subprocess.run([sys.executable, "-m", "flexcontrol.cli.app", "-q", "report", "--study", "open-loop-response",
                        "open-loop-response", "--results", str(out), "-o", str(tmp_path / "r.pdf")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "r.pdf").stat().st_size > 1000


def test_numbers_and_units_are_typeset(results, tmp_path):
    from flexcontrol.report.build import typeset

    _, text = _text(build_report(None, results[0], tmp_path / "r.pdf"))
    assert not re.search(r"(?<![\w.])\d+(\.\d+)?[eE][+-]\d", text)  # no 4.5e+03 anywhere (digests aside)
    assert "kg m²" in text and "kg m^2" not in text and "+-" not in text
    assert typeset("4.5e+03 s, 3.31e-05 mm, 1.2e+06 J, 0.0") == "4500\u00a0s, 3.31 × 10⁻⁵ mm, 1.2 × 10⁶ J, 0.0"


def test_errata_once_and_reproducibility_names_commit_machine_and_wall_times(results, tmp_path):
    import platform

    _, text = _text(build_report(None, results[0], tmp_path / "r.pdf"))
    assert text.count("h107") == 1  # the coefficient list is printed by the model-validation study only
    for needle in ("git commit", "machine", f"Python {platform.python_version()}", "CPUs", "wall time"):
        assert needle in text, needle


def test_git_commit_fails_gracefully(tmp_path):
    from flexcontrol.report.build import git_commit

    assert git_commit(tmp_path) == "unknown"
    here = git_commit()
    assert here == "unknown" or re.fullmatch(r"[0-9a-f]{4,40}( \+ local changes)?", here), here


def test_a_failed_check_opens_the_summary_and_the_conclusions(results, tmp_path):
    import json
    import shutil

    src, _ = results
    out = tmp_path / "res"
    shutil.copytree(src, out)
    path = out / "model-validation" / "results.json"
    doc = json.loads(path.read_text())
    doc.update(status="check-failed", success=False, message="failed: free undamped motion conserves energy")
    checks = next(t for t in doc["tables"] if t["id"] == "checks")
    checks["rows"][3] = [checks["rows"][3][0], "NO", "max |E - E0|/E0 = 3.1e-05 > 1e-07 over 3 s"]
    path.write_text(json.dumps(doc))
    _, text = _text(build_report(None, out, tmp_path / "r.pdf"))
    summary = text.split("Executive summary", 2)[2]  # after the outline's entry and the heading
    assert summary.lstrip().startswith("Failed check. Model validation did not succeed (check-failed): free "
                                       "undamped motion conserves energy: max |E - E0|/E0 = 3.1 × 10⁻⁵ > 10⁻⁷"), summary[:200]
    conclusions = text.split("Conclusions")[-1]
    assert "Failed check. Model validation did not succeed" in conclusions


def test_study_workers_option_is_checked(tmp_path):
    from flexcontrol.cli.app import main

    assert main(["study", "run", "open-loop-response", "--workers", "0", "--out", str(tmp_path)]) == 2
    assert not (tmp_path / "open-loop-response").exists()
