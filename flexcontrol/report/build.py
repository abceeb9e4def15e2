"""PDF reports of stored study results, typeset with Typst.

:func:`build_report` reads ``RESULTS/NAME/results.json`` of each study, writes a Typst document
and its data into a temporary directory and compiles it to PDF: a title page, the arm's
parameters and modal table, the model equation, the coefficient errata, one section per study
(summary, metrics, tables, figures), the recommendation (:mod:`flexcontrol.studies.recommend`, when
the controller comparison and the robustness study are both present), the conclusions and a reproducibility section (package
versions, git commit, machine, wall time of each study, parameter SHA-256, date). A study whose
status is not ``success`` opens the executive summary and the conclusions, with the detail of its
failed checks.

Study text reaches the page through :func:`typeset`: numbers in fixed notation where sensible
(``4.5e+03`` -> 4500; scientific only below 1e-3 or from 1e5 in magnitude, as ``3.3 × 10⁻⁵``),
units and signs typeset (``kg m^2`` -> kg m², ``um`` -> µm, ``+-`` -> ±).

All text that comes from users or results (arm name and description, titles, summaries, table
cells) reaches Typst only as strings of a JSON data file read by the document with ``json()``;
it is displayed as text and never parsed as markup, so ``#panic("x")`` or ``*bold*`` in an arm
name print literally.

The PDF is written atomically: on any failure no new or partial file is left.
"""

from __future__ import annotations

import datetime as _dt
import json
import re
import shutil
import tempfile
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Sequence

from flexcontrol.errors import FlexcontrolError, InputError
from flexcontrol.io import atomic_write_bytes
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, load_results
from flexcontrol.studies.recommend import recommendation_results

__all__ = ["build_report", "find_results", "ReportError", "template", "typeset", "format_number", "git_commit",
           "machine"]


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


_SUPERSCRIPT = str.maketrans("0123456789-+", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁺")
_SUBSCRIPT = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")
#: A number in e-notation standing alone (not inside a word or a hex digest), optionally followed by "x".
_ENOTATION = re.compile(r"(?<![\w.])([-+]?\d+(?:\.\d*)?)[eE]([-+]?\d+)(x?)(?!\w|\.\d)")
#: Magnitudes printed in fixed notation; outside, scientific notation (the house rule for numbers).
FIXED_RANGE = (1e-3, 1e5)


def format_number(mantissa: str, exponent: int) -> str:
    """``mantissa x 10^exponent`` in fixed notation within :data:`FIXED_RANGE`, else typeset scientific.

    The significant digits of the mantissa are kept; none are invented.

    Examples
    --------
    >>> format_number("4.5", 3), format_number("2.5", -3), format_number("3.31", -5), format_number("1", -10)
    ('4500', '0.0025', '3.31 × 10⁻⁵', '10⁻¹⁰')
    """
    from decimal import Decimal

    d = Decimal(mantissa).scaleb(int(exponent))
    if d == 0 or FIXED_RANGE[0] <= abs(d) < FIXED_RANGE[1]:
        text = format(d, "f")
        return text if d != 0 else "0"
    m = Decimal(mantissa)
    shift = m.adjusted()  # normalise the mantissa to one digit before the point
    m, e = m.scaleb(-shift), int(exponent) + shift
    power = "10" + str(e).translate(_SUPERSCRIPT)
    mtext = format(m, "f")
    return power if mtext in ("1", "1.") else (f"-{power}" if mtext in ("-1", "-1.") else f"{mtext} × {power}")


_TEXT_RULES = (
    (re.compile(r"(?<=[A-Za-z])\^(-?\d+)"), lambda m: m.group(1).translate(_SUPERSCRIPT)),  # m^2 -> m²
    (re.compile(r"(?<![\w.])um(?![\w])"), lambda m: "µm"),
    (re.compile(r"\+-"), lambda m: "±"),
    (re.compile(r"(?<=\s)->(?=\s)"), lambda m: "→"),
    (re.compile(r"(?<=\s)>=(?=\s)"), lambda m: "≥"),
    (re.compile(r"(?<=\s)<=(?=\s)"), lambda m: "≤"),
    (re.compile(r"\btheta([12])?\b"), lambda m: "θ" + (m.group(1) or "").translate(_SUBSCRIPT)),
    # a number keeps its unit on its line (no-break space)
    (re.compile(r"(?<=\d) (?=(?:%|mm|µm|ms|mJ|Hz|kg|rad|deg|1/s|N m|J|m|s)(?![A-Za-z/]))"), lambda m: "\u00a0"),
    (re.compile(r"\bzeta\b"), lambda m: "ζ"),
)


def typeset(text: str) -> str:
    """Study text as printed: numbers by :func:`format_number`, units and signs typeset.

    Examples
    --------
    >>> typeset("ran in 4.5e+03 s; J = 0.0001 kg m^2; 1.91e+03x smaller; +-0.1 kg; 0.1 um; theta2 >= 0")
    'ran in 4500\xa0s; J = 0.0001\xa0kg m²; 1910× smaller; ±0.1\xa0kg; 0.1\xa0µm; θ₂ ≥ 0'
    >>> typeset("digest 9a94f026e3f3, rtol 1e-10, to 6.0e-14.")
    'digest 9a94f026e3f3, rtol 10⁻¹⁰, to 6.0 × 10⁻¹⁴.'
    """
    def number(m):
        return format_number(m.group(1), int(m.group(2))) + ("×" if m.group(3) else "")

    text = _ENOTATION.sub(number, str(text))
    for pattern, repl in _TEXT_RULES:
        text = pattern.sub(repl, text)
    return text


def _cell(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return typeset(f"{v:.4g}")
    if v is None:
        return "-"
    return typeset(str(v))


def _table(title: str, columns, rows, label: str = "tab:report:other") -> dict:
    return {"title": typeset(title), "columns": [typeset(c) for c in columns],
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
        k = str(i).translate(_SUBSCRIPT)
        rows += [[f"l{k}", f"length of link {i}", lk.length, "m"],
                 [f"ρ{k}", f"linear density of link {i}", lk.density, "kg/m"],
                 [f"m{k}", f"mass of link {i}", lk.mass, "kg"],
                 [f"EI{k}", f"flexural rigidity of link {i}", lk.flexural_rigidity, "N m²"],
                 [f"J₀{k}", f"inertia of link {i} about its joint", lk.joint_inertia, "kg m²"],
                 [f"n{k}", f"assumed modes of link {i}", lk.modes, "-"],
                 [f"ζ{k}", f"modal damping ratios of link {i}", ", ".join(f"{z:g}" for z in lk.damping) or "-", "-"]]
    rows += [["Jh₁", "inertia of hub 1", p.hub1.inertia, "kg m²"],
             ["mh₂", "mass of hub 2", p.hub2.mass, "kg"],
             ["Jh₂", "inertia of hub 2", p.hub2.inertia, "kg m²"],
             ["mₚ", "payload mass", p.payload.mass, "kg"],
             ["Jₚ", "payload inertia", p.payload.inertia, "kg m²"]]
    if p.limits.torque is not None:
        rows.append(["u_max", "torque limits", ", ".join(f"{u:g}" for u in p.limits.torque), "N m"])
    return _table("Arm parameters (SI)", ["symbol", "meaning", "value", "unit"], rows, "tab:report:parameters")


def _modal_table(arm) -> dict:
    rows = []
    for i, m in enumerate(arm.modes, start=1):
        for j in range(m.n):
            rows.append([i, j + 1, f"{m.frequency_hz[j]:.4f}", f"{m.omega[j]:.4f}", f"{m.phi_e[j]:.4f}",
                         f"{m.dphi_e[j]:.4f}", f"{m.v[j]:.5f}", f"{m.w[j]:.5f}"])
    return _table("Clamped-mass modes", ["link", "mode", "f (Hz)", "ω (rad/s)", "φₑ (-)", "φ′ₑ (1/m)",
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
    return {"path": dst.as_posix(), "caption": typeset(caption), "label": _label(name, "fig", src.stem), "width": 1.0}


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
        entry["id"] = str(t.get("id", f"table-{k + 1}"))
        entry["label"] = _label(name, "tab", entry["id"])
        if t.get("note"):
            entry["note"] = typeset(t["note"])
        tables.append(entry)
    ids = {t["id"]: "tab" for t in tables}
    findings = [{"text": typeset(f["text"]), "headline": bool(f.get("headline")),
                 "refs": [_label(name, ids.get(r, "fig"), r) for r in f.get("refs", [])]}
                for f in res.get("findings", [])]
    failure = _failure(res, tables)
    return {"name": str(name), "title": typeset(res.get("title", name)), "summary": typeset(res.get("summary", "")),
            "status_line": typeset(status), "tables": tables, "figures": figures, "findings": findings,
            "failure": failure}


def _failure(res: dict, tables: list) -> dict | None:
    """A study whose status is not success: ``{"text", "refs"}`` naming the study and its failed checks.

    The detail comes from the rows of the study's checks table (a table with "passed" and "detail"
    columns) whose "passed" cell is "no"; without such rows, from the study's message.
    """
    status = str(res.get("status", "?"))
    if status == "success":
        return None
    details, refs = [], []
    for t in tables:
        cols = [c.lower() for c in t["columns"]]
        if "passed" not in cols:
            continue
        ip, idt = cols.index("passed"), cols.index("detail") if "detail" in cols else None
        bad = [r for r in t["rows"] if str(r[ip]).strip().lower() in ("no", "false")]
        details += [f"{r[0]}: {r[idt]}" if idt is not None else str(r[0]) for r in bad]
        refs += [t["label"]] if bad else []
    detail = "; ".join(details) if details else typeset(res.get("message", "")) or "no detail recorded"
    return {"text": f"{typeset(res.get('title', res.get('name', '?')))} did not succeed ({status}): {detail}",
            "refs": refs}


def _timing(results_dir: Path, name: str) -> dict | None:
    from flexcontrol.studies.framework import TIMING_FILE

    from flexcontrol.checks import json_text

    path = results_dir / name / TIMING_FILE
    try:
        text = path.read_text("utf-8")
    except (OSError, ValueError):  # no timing recorded (or unreadable): the report says so
        return None
    field = f"timing file {str(path)!r}"
    doc = json_text(field, text)
    wall = doc.get("wall_time_s")
    if wall is not None and (isinstance(wall, bool) or not isinstance(wall, (int, float)) or not wall >= 0
                             or wall == float("inf")):
        raise InputError(f"{field} wall_time_s", wall, "must be a wall time >= 0 in s")
    if not isinstance(doc.get("finished", ""), str):
        raise InputError(f"{field} finished", doc["finished"], "must be a date and time (ISO 8601 text)")
    return doc


def _executive_intro(names, results: dict) -> str:
    runs = sorted({"quick" if results[n].get("quick") else "full" for n in names})
    return (f"This report collects {len(names)} studies of the arm ({' and '.join(runs)} runs). Controllers are "
            "designed on the explicit model and evaluated on a plant that is not their design model, as each study "
            "states. The main findings follow, each with the table or figure that supports it; the Conclusions "
            "section lists all of them.")


def git_commit(directory: str | Path | None = None) -> str:
    """Short hash of the checkout ``directory`` (default: the one holding this package), with
    "+ local changes" when its tree differs from the commit; "unknown" outside a git checkout.

    Examples
    --------
    >>> import tempfile
    >>> git_commit(tempfile.gettempdir())
    'unknown'
    """
    import subprocess

    here = Path(__file__).resolve()
    d = Path(directory) if directory is not None else here.parents[2]

    def git(*args) -> str | None:
        try:
            r = subprocess.run(["git", *args], cwd=d, capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.SubprocessError):
            return None
        return r.stdout.strip() if r.returncode == 0 else None

    top = git("rev-parse", "--show-toplevel")
    if not top or (directory is None and not (Path(top) / "flexcontrol" / "report" / here.name).resolve() == here):
        return "unknown"  # not a checkout, or this package is an installed copy inside some other checkout
    head, changes = git("rev-parse", "--short", "HEAD"), git("status", "--porcelain")
    if not head:
        return "unknown"
    return head + (" + local changes" if changes else "") + ("" if changes is not None else " (status unknown)")


def machine() -> str:
    """Platform, CPU count and Python version of this machine, in one line."""
    import os
    import platform

    return (f"{platform.system()} {platform.release()} ({platform.machine()}), {os.cpu_count() or '?'} CPUs, "
            f"Python {platform.python_version()}")


def _reproducibility(names, results: dict, params, today: str, timings: dict) -> list:
    """Rows of the reproducibility table: package versions, commit, machine, parameter digest, date,
    and per study its run kind, wall time and seeds."""
    from flexcontrol import __version__

    first = results[names[0]]
    digests = sorted({r.get("arm", {}).get("digest", "?") for r in results.values()})
    versions = [["flexcontrol", first.get("flexcontrol_version", __version__)]] + [
        [pkg, _pkg_version(pkg)] for pkg in ("numpy", "scipy", "casadi", "control", "matplotlib", "typst")]
    repro = versions + [["git commit (when the report was built)", git_commit()],
                        ["machine (that built the report)", machine()],
                        ["parameter file SHA-256", params.digest()], ["report date", today]]
    if len(digests) > 1:
        repro.append(["note", "the studies used different arms: " + ", ".join(d[:12] for d in digests)])
    for n in names:
        r, t = results[n], timings.get(n) or {}
        wall = t.get("wall_time_s")
        when = str(t.get("finished", ""))[:16].replace("T", " ")
        repro.append([f"{n}", f"{'quick' if r.get('quick') else 'full'} run, flexcontrol "
                               f"{r.get('flexcontrol_version', '?')}"
                      + (f", wall time {float(wall):.3g} s" if wall is not None else ", wall time not recorded")
                      + (f", finished {when}" if when else "")
                      + (", seeds " + ", ".join(f"{k} = {v}" for k, v in sorted(r["seeds"].items()))
                         if r.get("seeds") else "")])
    return repro


def _document(names, results: dict, params, arm, sections: list, today: str, title, repro: list) -> dict:
    """The content of ``data.json``: everything the template prints."""
    from flexcontrol import __version__

    # the model-validation study tabulates the errata with their values: the arm section then cites it
    errata_ref = next((t["label"] for s in sections for t in s["tables"] if t["id"] == "errata"), None)
    return {
        "title": str(title) if title else f"flexcontrol report: {params.name}",
        "subtitle": "Planar two-link flexible arm: studies and model checks",
        "date": today,
        "arm": {"name": params.name, "description": params.description},
        "study_titles": [s["title"] for s in sections],
        "parameters": _parameter_table(params),
        "modal": _modal_table(arm),
        "errata": None if errata_ref else _errata_table(),
        "errata_ref": errata_ref,
        "studies": sections,
        "executive_intro": _executive_intro(names, results),
        "failures": [s["failure"] for s in sections if s["failure"]],
        "headlines": [f for s in sections for f in s["findings"] if f["headline"]],
        "reproducibility": _table("Software, machine and data", ["item", "value"], repro, "tab:report:software"),
        "footer": f"flexcontrol {__version__}  |  {params.name}  |  parameters SHA-256 {params.digest()[:16]}...",
    }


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
    timings = {n: _timing(results_dir, n) for n in names}
    repro = _reproducibility(names, results, params, today, timings)
    with tempfile.TemporaryDirectory(prefix="flexcontrol-report-") as tmp:
        build = Path(tmp)
        sections = [_study_section(n, results[n], results_dir, build, timings[n]) for n in names]
        rec = recommendation_results(results)
        if rec is not None:      # nominal figures weighed by the Monte Carlo, after the studies it draws on
            sections.append(_study_section(rec["name"], rec, results_dir, build, None))
        data = _document(names, results, params, arm, sections, today, title, repro)
        (build / "data.json").write_text(json.dumps(data, ensure_ascii=False), "utf-8")
        (build / "report.typ").write_text(template(), "utf-8")
        try:
            pdf = typst.compile(str(build / "report.typ"), root=str(build), ignore_system_fonts=True)
        except Exception as err:  # typst.TypstError and friends
            first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ReportError(f"typesetting the report failed: {first_line}") from None
    atomic_write_bytes(out_pdf, pdf)
    return out_pdf
