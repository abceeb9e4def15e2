"""PDF reports of stored study results, typeset with Typst.

:func:`build_report` reads ``RESULTS/NAME/results.json`` of each study, writes a Typst document
and its data into a temporary directory and compiles it to PDF: a title page, the arm's
parameters and modal table, the model equation, the coefficient errata, one section per study
(summary, metrics, tables, figures) and a reproducibility section (package versions, parameter
SHA-256, date).

All text that comes from users or results (arm name and description, titles, summaries, table
cells) reaches Typst only as strings of a JSON data file read by the document with ``json()``;
it is displayed as text and never parsed as markup, so ``#panic("x")`` or ``*bold*`` in an arm
name print literally.

The PDF is written atomically: on any failure no new or partial file is left.
"""

from __future__ import annotations

import datetime as _dt
import json
import shutil
import tempfile
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Sequence

from flexcontrol.errors import FlexcontrolError, InputError
from flexcontrol.io import atomic_write_bytes
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, load_results

__all__ = ["build_report", "find_results", "ReportError", "template"]


class ReportError(FlexcontrolError, RuntimeError):
    """The report could not be typeset."""


def template() -> str:
    """The Typst document (``reports/report.typ``, installed as ``flexcontrol.report.templates``)."""
    from importlib.resources import files

    return files("flexcontrol.report.templates").joinpath("report.typ").read_text("utf-8")


def _pkg_version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "not installed"


def _cell(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "-"
    return str(v)


def _table(title: str, columns, rows, label: str = "tab:report:other") -> dict:
    return {"title": str(title), "columns": [str(c) for c in columns],
            "rows": [[_cell(c) for c in r] for r in rows], "label": label}


def find_results(results_dir: str | Path) -> list[str]:
    """Names of the studies with stored results in ``results_dir`` (registry order first)."""
    d = Path(results_dir)
    if not d.is_dir():
        return []
    found = sorted(p.parent.name for p in d.glob(f"*/{RESULTS_FILE}"))
    known = [n for n in STUDIES if n in found]
    return known + [n for n in found if n not in known]


def _parameter_table(p) -> dict:
    rows = []
    for i, lk in enumerate(p.links, start=1):
        rows += [[f"l{i}", f"length of link {i}", lk.length, "m"],
                 [f"rho{i}", f"linear density of link {i}", lk.density, "kg/m"],
                 [f"m{i}", f"mass of link {i}", lk.mass, "kg"],
                 [f"EI{i}", f"flexural rigidity of link {i}", lk.flexural_rigidity, "N m^2"],
                 [f"Jo{i}", f"inertia of link {i} about its joint", lk.joint_inertia, "kg m^2"],
                 [f"n{i}", f"assumed modes of link {i}", lk.modes, "-"],
                 [f"zeta{i}", f"modal damping ratios of link {i}", ", ".join(f"{z:g}" for z in lk.damping) or "-", "-"]]
    rows += [["Jh1", "inertia of hub 1", p.hub1.inertia, "kg m^2"],
             ["mh2", "mass of hub 2", p.hub2.mass, "kg"],
             ["Jh2", "inertia of hub 2", p.hub2.inertia, "kg m^2"],
             ["mp", "payload mass", p.payload.mass, "kg"],
             ["Jp", "payload inertia", p.payload.inertia, "kg m^2"]]
    if p.limits.torque is not None:
        rows.append(["u_max", "torque limits", ", ".join(f"{u:g}" for u in p.limits.torque), "N m"])
    return _table("Arm parameters (SI)", ["symbol", "meaning", "value", "unit"], rows, "tab:report:parameters")


def _modal_table(arm) -> dict:
    rows = []
    for i, m in enumerate(arm.modes, start=1):
        for j in range(m.n):
            rows.append([i, j + 1, f"{m.frequency_hz[j]:.4f}", f"{m.omega[j]:.4f}", f"{m.phi_e[j]:.4f}",
                         f"{m.dphi_e[j]:.4f}", f"{m.v[j]:.5f}", f"{m.w[j]:.5f}"])
    return _table("Clamped-mass modes", ["link", "mode", "f (Hz)", "omega (rad/s)", "phi_e (-)", "phi'_e (1/m)",
                                         "v (kg)", "w (kg m)"], rows, "tab:report:modes")


def _errata_table() -> dict:
    from flexcontrol.model.coefficients import CORRECTIONS

    return _table("Corrections to the published coefficient list (checked against an independent derivation)",
                  ["coefficient", "as published", "corrected"],
                  [[n, c.published, c.corrected] for n, c in CORRECTIONS.items()], "tab:report:errata")


def _label(study: str, kind: str, ident: str) -> str:
    return f"{kind}:{''.join(c if c.isalnum() else '-' for c in study)}:{''.join(c if c.isalnum() else '-' for c in ident)}"


def _figure_entry(name: str, res: dict, src: Path, build: Path, results_dir: Path) -> dict:
    try:
        src.resolve().relative_to(results_dir.resolve())
    except ValueError:
        raise InputError("results", str(src), "names a figure outside the results folder") from None
    if not src.is_file():
        raise InputError("results", str(src), "is listed as a figure but is missing")
    dst = Path("figures") / name / src.name
    (build / dst).parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, build / dst)
    caption = res.get("captions", {}).get(src.stem) or f"{src.stem.replace('_', ' ')} ({res.get('title', name)})."
    return {"path": dst.as_posix(), "caption": str(caption), "label": _label(name, "fig", src.stem), "width": 1.0}


def _study_section(name: str, res: dict, results_dir: Path, build: Path, timing: dict | None) -> dict:
    sdir = results_dir / name
    figures = [_figure_entry(name, res, sdir / rel, build, results_dir) for rel in res.get("figures", [])
               if Path(rel).suffix.lower() in (".png", ".svg", ".jpg", ".jpeg")]
    arm = res.get("arm", {})
    wall = "" if not timing or "wall_time_s" not in timing else f"; ran in {float(timing['wall_time_s']):.3g} s"
    status = (f"status: {res.get('status', '?')} ({res.get('message', '')}); "
              f"{'quick' if res.get('quick') else 'full'} run{wall}; arm {arm.get('name', '?')} "
              f"(parameters SHA-256 {str(arm.get('digest', '?'))[:12]}...)")
    if res.get("seeds"):
        status += "; seeds " + ", ".join(f"{k} = {v}" for k, v in sorted(res["seeds"].items()))
    tables = []
    for k, t in enumerate(res.get("tables", [])):
        entry = _table(t["title"], t["columns"], t["rows"])
        entry["label"] = _label(name, "tab", str(t.get("id", f"table-{k + 1}")))
        if t.get("note"):
            entry["note"] = str(t["note"])
        tables.append(entry)
    ids = {str(t.get("id", f"table-{k + 1}")): "tab" for k, t in enumerate(res.get("tables", []))}
    findings = [{"text": str(f["text"]), "headline": bool(f.get("headline")),
                 "refs": [_label(name, ids.get(r, "fig"), r) for r in f.get("refs", [])]}
                for f in res.get("findings", [])]
    return {"name": str(name), "title": str(res.get("title", name)), "summary": str(res.get("summary", "")),
            "status_line": status, "tables": tables, "figures": figures, "findings": findings}


def _timing(results_dir: Path, name: str) -> dict | None:
    from flexcontrol.studies.framework import TIMING_FILE

    try:
        return json.loads((results_dir / name / TIMING_FILE).read_text("utf-8"))
    except (OSError, ValueError):
        return None


def _executive_intro(names, results: dict) -> str:
    runs = sorted({"quick" if results[n].get("quick") else "full" for n in names})
    return (f"This report collects {len(names)} studies of the arm ({' and '.join(runs)} runs). Controllers are "
            "designed on the explicit model and evaluated on a plant that is not their design model, as each study "
            "states. The main findings follow, each with the table or figure that supports it; the Conclusions "
            "section lists all of them.")


def _reproducibility(names, results: dict, params, today: str) -> list:
    """Rows of the reproducibility table: package versions, parameter digest, date, run kinds, seeds."""
    from flexcontrol import __version__

    first = results[names[0]]
    digests = sorted({r.get("arm", {}).get("digest", "?") for r in results.values()})
    versions = [["flexcontrol", first.get("flexcontrol_version", __version__)]] + [
        [pkg, _pkg_version(pkg)] for pkg in ("numpy", "scipy", "casadi", "control", "matplotlib", "typst")]
    repro = versions + [["parameter file SHA-256", params.digest()], ["report date", today]]
    if len(digests) > 1:
        repro.append(["note", "the studies used different arms: " + ", ".join(d[:12] for d in digests)])
    for n in names:
        r = results[n]
        repro.append([f"{n}", f"{'quick' if r.get('quick') else 'full'} run, flexcontrol "
                               f"{r.get('flexcontrol_version', '?')}"
                      + (", seeds " + ", ".join(f"{k} = {v}" for k, v in sorted(r["seeds"].items()))
                         if r.get("seeds") else "")])
    return repro


def build_report(study_names: Sequence[str] | None, results_dir: str | Path, out_pdf: str | Path, *,
                 title: str | None = None) -> Path:
    """Typeset a PDF report of stored study results.

    Parameters
    ----------
    study_names : sequence of str or None
        Studies to include, in this order; None or empty: all found in ``results_dir``.
    results_dir : path
        Directory holding ``NAME/results.json`` (as written by :func:`flexcontrol.studies.framework.run_study`).
    out_pdf : path
        The PDF to write (atomically).
    title : str, optional
        Report title (plain text; default names the arm).

    Returns
    -------
    Path
        ``out_pdf``.

    Raises
    ------
    InputError
        If a study has no results, or none are found.
    ReportError
        If typesetting fails.
    """
    import typst

    from flexcontrol import __version__
    from flexcontrol.model.arm import Arm
    from flexcontrol.model.parameters import ArmParameters

    results_dir = Path(results_dir)
    out_pdf = Path(out_pdf)
    names = list(study_names or []) or find_results(results_dir)
    if not names:
        raise InputError("results", str(results_dir), "has no study results (run 'flexcontrol study all' first)")
    results = {n: load_results(results_dir, n) for n in names}
    first = results[names[0]]
    try:
        params = ArmParameters.from_dict(first["arm"]["parameters"])
    except (KeyError, TypeError) as err:
        raise InputError("results", str(results_dir / names[0] / RESULTS_FILE), f"has no arm parameters ({err})") from None
    arm = Arm(params)
    today = _dt.date.today().isoformat()
    repro = _reproducibility(names, results, params, today)
    with tempfile.TemporaryDirectory(prefix="flexcontrol-report-") as tmp:
        build = Path(tmp)
        sections = [_study_section(n, results[n], results_dir, build, _timing(results_dir, n)) for n in names]
        data = {
            "title": str(title) if title else f"flexcontrol report: {params.name}",
            "subtitle": "Planar two-link flexible arm: studies and model checks",
            "date": today,
            "arm": {"name": params.name, "description": params.description},
            "study_titles": [str(results[n].get("title", n)) for n in names],
            "parameters": _parameter_table(params),
            "modal": _modal_table(arm),
            "errata": _errata_table(),
            "studies": sections,
            "executive_intro": _executive_intro(names, results),
            "headlines": [f for s in sections for f in s["findings"] if f["headline"]],
            "reproducibility": _table("Software and data", ["item", "value"], repro, "tab:report:software"),
            "footer": f"flexcontrol {__version__}  |  {params.name}  |  parameters SHA-256 {params.digest()[:16]}...",
        }
        (build / "data.json").write_text(json.dumps(data, ensure_ascii=False), "utf-8")
        (build / "report.typ").write_text(template(), "utf-8")
        try:
            pdf = typst.compile(str(build / "report.typ"), root=str(build), ignore_system_fonts=True)
        except Exception as err:  # typst.TypstError and friends
            first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ReportError(f"typesetting the report failed: {first_line}") from None
    atomic_write_bytes(out_pdf, pdf)
    return out_pdf
