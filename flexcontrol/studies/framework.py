"""Studies: registered, reproducible computations whose results are written to disk.

A study is a module in :mod:`flexcontrol.studies` that defines ``NAME`` (the registry key,
e.g. ``"model-validation"``), ``TITLE`` and a function::

    run(arm, out_dir, *, quick, progress) -> StudyResult

``out_dir`` is the study's own directory (``RESULTS/NAME``); the study writes its data files
(CSV, NPZ) and figures (PNG and vector PDF, :func:`save_figure_pair`) there, and
:func:`run_study` writes ``results.json`` (everything in the :class:`StudyResult`, the arm's
parameters and digest) and ``timing.json`` (wall times; the only file that changes from run to
run). Every file is written atomically. A built-in study is one script in the top-level ``studies/``
folder (installed as ``flexcontrol.studies.builtin``, discovered by name); any other script runs
with ``flexcontrol study run PATH.py``.

Sweeps over independent cases use :func:`run_cases`: each finished case is stored as its own
JSON file keyed by a hash of the case, so an interrupted sweep resumes where it stopped.

Examples
--------
>>> "model-validation" in STUDIES and "open-loop-response" in STUDIES
True
>>> case_key({"modes": 2}, "pkg.mod:fn") == case_key({"modes": 2}, "pkg.mod:fn")
True
"""

from __future__ import annotations

import argparse
import contextvars
import hashlib
import importlib
import json
import math
import pkgutil
import sys
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from flexcontrol.checks import json_text
from flexcontrol.errors import FlexcontrolError, InputError
from flexcontrol.io import atomic_path, atomic_write_text
from flexcontrol.studies.executors import (EXECUTORS, USER_MODULES, WORKERS, check_executor,  # noqa: F401
                                           check_workers)  # (framework API)

__all__ = [
    "StudyResult", "Study", "STUDIES", "EXECUTORS", "get_study", "run_study", "run_cases", "case_key",
    "save_figure_pair", "save_table_csv", "save_npz", "dump_json", "load_results", "main", "StudyError",
    "RESULTS_FILE", "TIMING_FILE", "check_executor",
]

#: File names inside ``RESULTS/NAME``.
RESULTS_FILE = "results.json"
TIMING_FILE = "timing.json"

#: Signature of progress callbacks: ``progress(done, total, label)``.
Progress = Callable[[float, float, str], None]


class StudyError(FlexcontrolError, RuntimeError):
    """A study or a sweep case failed to compute."""


def _no_progress(done: float, total: float, label: str) -> None:
    return None


# ---------------------------------------------------------------------------------- JSON
def _plain(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and paths to JSON types; non-finite floats to None."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, Path):
        return obj.as_posix()
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"cannot store {type(obj).__name__} in a results file")


def dump_json(obj: Any) -> str:
    """Canonical JSON text (sorted keys, fixed layout): equal inputs give equal bytes."""
    return json.dumps(_plain(obj), sort_keys=True, indent=2, allow_nan=False, ensure_ascii=False) + "\n"


# ---------------------------------------------------------------------------------- results
@dataclass(frozen=True)
class StudyResult:
    """The outcome of one study.

    Attributes
    ----------
    name, title : str
        Registry name and human title.
    summary : str
        Plain text; paragraphs separated by blank lines.
    figures : tuple of str
        Figure files relative to the study directory, PNG and PDF of each figure
        (``"modes.png", "modes.pdf", ...``).
    tables : tuple of dict
        Each ``{"title": str, "columns": [str, ...], "rows": [[cell, ...], ...]}``; cells are
        strings or numbers.
    metrics : dict
        Scalar results, names carry their unit (``peak_tip_deflection_mm``).
    success : bool
        True when all of the study's checks passed.
    status, message : str
        ``"success"`` or the reason, and a one-line explanation.
    seeds : dict
        Random seeds used (recorded for reproduction).
    data : tuple of str
        Data files (CSV, NPZ) relative to the study directory.
    captions : dict
        Figure stem -> caption (a sentence saying what the figure shows).
    findings : tuple of dict
        The study's conclusions: ``{"text": str, "refs": [id, ...], "headline": bool}``; every
        ``ref`` is a table ``id`` or a figure stem of this study, so each claim cites the table or
        figure that backs it; headline findings open the report's executive summary.

    Tables are ``{"title", "columns", "rows"}`` with an optional short ``"id"`` (default
    ``table-K``) and ``"note"`` (a sentence under the table).
    """

    name: str
    title: str
    summary: str
    figures: tuple[str, ...] = ()
    tables: tuple[dict, ...] = ()
    metrics: dict = field(default_factory=dict)
    success: bool = True
    status: str = "success"
    message: str = ""
    seeds: dict = field(default_factory=dict)
    data: tuple[str, ...] = ()
    captions: dict = field(default_factory=dict)
    findings: tuple[dict, ...] = ()

    def __post_init__(self):
        tables = []
        for k, t in enumerate(self.tables):
            if not {"title", "columns", "rows"} <= set(t) or not set(t) <= {"title", "columns", "rows", "id", "note"}:
                raise InputError("tables", sorted(t), "entries must have keys title, columns, rows (and optionally id, note)")
            if any(len(r) != len(t["columns"]) for r in t["rows"]):
                raise InputError(f"tables[{t['title']!r}]", len(t["columns"]), "rows must match the columns")
            tables.append({"id": f"table-{k + 1}", **t})
        ids = [t["id"] for t in tables]
        if len(set(ids)) != len(ids):
            raise InputError("tables", ids, "ids must be unique")
        stems = {Path(f).stem for f in self.figures}
        findings = []
        for f in self.findings:
            refs = [str(r) for r in f.get("refs", ())]
            missing = [r for r in refs if r not in ids and r not in stems]
            if not f.get("text") or not refs or missing:
                raise InputError("findings", f.get("text", "")[:60], f"must have text and cite existing tables or "
                                 f"figures (unknown: {missing})" if missing else "must have text and refs")
            findings.append({"text": str(f["text"]), "refs": refs, "headline": bool(f.get("headline", False))})
        object.__setattr__(self, "figures", tuple(str(f) for f in self.figures))
        object.__setattr__(self, "data", tuple(str(f) for f in self.data))
        object.__setattr__(self, "tables", tuple(tables))
        object.__setattr__(self, "findings", tuple(findings))
        object.__setattr__(self, "captions", {str(k): str(v) for k, v in self.captions.items()})

    def to_dict(self) -> dict:
        """The result as the JSON-ready dict of ``results.json`` (without the arm, which the runner adds)."""
        return {"name": self.name, "title": self.title, "summary": self.summary,
                "figures": list(self.figures), "tables": [dict(t) for t in self.tables],
                "metrics": dict(self.metrics), "success": self.success, "status": self.status,
                "message": self.message, "seeds": dict(self.seeds), "data": list(self.data),
                "captions": dict(self.captions), "findings": [dict(f) for f in self.findings]}


@dataclass(frozen=True)
class Study:
    """A registered study: its name, title, one-line description and module."""

    name: str
    title: str
    description: str
    module: str

    def load(self):
        return importlib.import_module(self.module)

    def run(self, arm, out_dir: Path, *, quick: bool, progress: Progress) -> StudyResult:
        return self.load().run(arm, out_dir, quick=quick, progress=progress)


def _discover() -> dict[str, Study]:
    from flexcontrol.studies import builtin as study_defs

    found: dict[str, Study] = {}
    for info in sorted(pkgutil.iter_modules(study_defs.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        modname = f"{study_defs.__name__}.{info.name}"
        mod = importlib.import_module(modname)
        name = getattr(mod, "NAME", None)
        if not isinstance(name, str) or not callable(getattr(mod, "run", None)):
            continue
        doc = (mod.__doc__ or "").strip().splitlines()
        found[name] = Study(name=name, title=getattr(mod, "TITLE", name), description=doc[0] if doc else "",
                            module=modname)
    # the order of the data flow (model, then open loop, then designs); other studies follow by name
    rank = {n: i for i, n in enumerate(STUDY_ORDER)}
    return dict(sorted(found.items(), key=lambda kv: (rank.get(kv[0], len(rank)), kv[0])))


#: Order in which studies are listed, run by ``study all`` and typeset in reports.
STUDY_ORDER = ("model-validation", "model-validity", "model-fidelity", "open-loop-response", "configuration-dependence", "controller-comparison",
               "tip-tracking", "robustness", "identification")


class _Registry(Mapping):
    """Name -> :class:`Study`, discovered on first use from :mod:`flexcontrol.studies`."""

    _items: dict[str, Study] | None = None

    def _get(self) -> dict[str, Study]:
        if self._items is None:
            self._items = _discover()
        return self._items

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self):
        return len(self._get())


#: Registered studies by name.
STUDIES: Mapping[str, Study] = _Registry()


def load_study_file(path: str | Path) -> Study:
    """Load a user's study script (a ``.py`` file defining ``NAME``, ``TITLE`` and ``run``) and register it.

    The script runs through the same framework as the built-in studies (resumable sweeps,
    executors, atomic results, reports); copy one of the top-level ``studies/*.py`` to start.

    Raises
    ------
    InputError
        If the file is missing, is not Python, fails to import, or lacks ``NAME``/``run``.
    """
    import importlib.util
    import sys

    path = Path(path)
    if path.suffix != ".py" or not path.is_file():
        raise InputError("study", str(path), "must be an existing .py file")
    modname = "flexcontrol_user_study_" + "".join(c if c.isalnum() else "_" for c in path.resolve().stem)
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    try:
        spec.loader.exec_module(mod)
    except Exception as err:  # the user's code: any error is reported as bad input, in one line
        del sys.modules[modname]
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise InputError("study", str(path), f"failed to import ({type(err).__name__}: {first})") from None
    USER_MODULES[modname] = str(path.resolve())   # for the workers of the pool and of Dask
    name = getattr(mod, "NAME", None)
    if not isinstance(name, str) or not name or not callable(getattr(mod, "run", None)):
        raise InputError("study", str(path), "must define NAME (a string) and run(arm, out_dir, *, quick, progress)")
    doc = (mod.__doc__ or "").strip().splitlines()
    study = Study(name=name, title=getattr(mod, "TITLE", name), description=doc[0] if doc else "", module=modname)
    STUDIES._get()[name] = study
    return study


def get_study(name: str) -> Study:
    """The study called ``name`` (or the study script at path ``name``); the error lists the known ones."""
    if str(name).endswith(".py"):
        return load_study_file(name)
    if name not in STUDIES:
        raise InputError("study", name, f"is not a known study (known: {', '.join(STUDIES)})")
    return STUDIES[name]


def run_study(name: str, arm, out_dir: str | Path, *, quick: bool = False,
              progress: Progress | None = None, executor: str = "local",
              scheduler: str | None = None, workers: int | None = None) -> StudyResult:
    """Run a registered study and write ``OUT_DIR/NAME/results.json`` and ``timing.json``.

    Parameters
    ----------
    name : str
        Registry name (see :data:`STUDIES`).
    arm : Arm
        The arm to study.
    out_dir : path
        Results directory; the study writes into ``out_dir / name``.
    quick : bool
        Smaller problem sizes (for CI); recorded in the results.
    progress : callable, optional
        ``progress(done, total, label)``.
    executor, scheduler : str
        Executor of the study's sweeps (:func:`run_cases` calls that do not name one) and the
        dask scheduler address.
    workers : int, optional
        Processes of the local pool (and workers of the built-in Dask cluster); default the
        cores this process may use. Results do not depend on it (every case is seeded by itself).

    Returns
    -------
    StudyResult
    """
    from flexcontrol import __version__

    study = get_study(name)
    name = study.name
    sdir = Path(out_dir) / name
    sdir.mkdir(parents=True, exist_ok=True)
    check_executor(executor, scheduler)
    wtoken = WORKERS.set(check_workers(workers))
    started = time.perf_counter()
    token = _SWEEP.set((executor, scheduler))
    try:
        result = study.run(arm, sdir, quick=bool(quick), progress=progress or _no_progress)
    finally:
        _SWEEP.reset(token)
        WORKERS.reset(wtoken)
    wall = time.perf_counter() - started
    if not isinstance(result, StudyResult):
        raise StudyError(f"study {name!r} returned {type(result).__name__}, not a StudyResult")
    p = arm.parameters
    doc = result.to_dict() | {
        "quick": bool(quick),
        "flexcontrol_version": __version__,
        "arm": {"name": p.name, "description": p.description, "digest": p.digest(),
                "n_modes": list(p.n_modes), "parameters": p.to_dict()},
    }
    atomic_write_text(sdir / RESULTS_FILE, dump_json(doc))
    atomic_write_text(sdir / TIMING_FILE, dump_json({
        "study": name, "wall_time_s": wall, "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")}))
    return result


def load_results(results_dir: str | Path, name: str) -> dict:
    """The stored ``results.json`` of study ``name`` in ``results_dir``, checked: a JSON object
    with the types :meth:`StudyResult.to_dict` writes (strings, lists of figure names, tables of
    ``title``/``columns``/``rows``, findings with ``text``); a defect is one InputError line naming
    the file and the field."""
    path = Path(results_dir) / name / RESULTS_FILE
    if path.is_dir() or (path.exists() and path.stat().st_size == 0):
        raise InputError(f"results file {str(path)!r}", "a folder" if path.is_dir() else "0 bytes",
                         "must be a study's results JSON")
    try:
        data = json_text(f"results file {str(path)!r}", path.read_text("utf-8"), kind=None)
    except FileNotFoundError:
        raise InputError("results", str(path.parent), f"has no results of study {name!r} "
                         f"(run 'flexcontrol study run {name}')") from None
    except InputError:
        raise
    except (OSError, ValueError) as err:  # ValueError: JSONDecodeError and UnicodeDecodeError
        raise InputError(f"results file {str(path)!r}", f"{type(err).__name__}: {err}",
                         "is not readable JSON") from None
    defect = _results_defect(data)
    if defect:
        raise InputError(f"results file {str(path)!r}", defect[1], f"is not a study's results: {defect[0]}")
    return data


_RESULT_TYPES = {"name": str, "title": str, "summary": str, "status": str, "message": str, "success": bool,
                 "quick": bool, "figures": list, "tables": list, "findings": list, "data": list,
                 "captions": dict, "seeds": dict, "metrics": dict, "arm": dict}


def _results_defect(data) -> tuple[str, str] | None:
    """``(what is wrong, what was found)`` for a results document, or None if it is well formed."""
    if not isinstance(data, dict):
        return "the top level must be a JSON object", type(data).__name__
    for key in ("name", "title", "status"):
        if key not in data:
            return f"field {key!r} is missing", "absent"
    for key, kind in _RESULT_TYPES.items():
        if key in data and not isinstance(data[key], kind):
            return f"field {key!r} must be a {kind.__name__}", type(data[key]).__name__
    for key in ("figures", "data"):
        bad = [v for v in data.get(key, []) if not isinstance(v, str)]
        if bad:
            return f"{key} must be file names", repr(bad[0])[:40]
    for k, t in enumerate(data.get("tables", [])):
        if not (isinstance(t, dict) and isinstance(t.get("title"), str) and isinstance(t.get("columns"), list)
                and isinstance(t.get("rows"), list) and all(isinstance(r, list) for r in t["rows"])):
            return f"tables[{k}] must have a title, a list of columns and a list of rows", repr(t)[:40]
        if any(len(r) != len(t["columns"]) for r in t["rows"]):
            return f"tables[{k}] rows must have {len(t['columns'])} cells", "a row of another length"
    for k, f in enumerate(data.get("findings", [])):
        if not (isinstance(f, dict) and isinstance(f.get("text"), str) and isinstance(f.get("refs", []), list)):
            return f"findings[{k}] must have a text and a list of refs", repr(f)[:40]
    return None


# ---------------------------------------------------------------------------------- files
def save_figure_pair(fig, out_dir: str | Path, stem: str) -> tuple[str, str]:
    """Save ``fig`` as ``STEM.png`` (150 dpi) and vector ``STEM.pdf``, atomically, and close it.

    No timestamps are embedded, so equal figures give equal bytes. Returns the two file names
    relative to ``out_dir``.
    """
    import matplotlib
    import matplotlib.pyplot as plt

    from flexcontrol.viz.plotting import fit_to_page

    out = Path(out_dir)
    names = (f"{stem}.png", f"{stem}.pdf")
    fit_to_page(fig)
    try:
        with atomic_path(out / names[0]) as tmp:
            fig.savefig(tmp, format="png", dpi=150, metadata={"Software": None})
        # the PDF keeps the layout just computed for the PNG (positions are fractions of the
        # figure, from the same type sizes in points): without its engine the figure is drawn
        # once, not laid out and drawn twice more
        if fig.get_layout_engine() is not None:
            with matplotlib.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
                fig.set_layout_engine(None)
        with atomic_path(out / names[1]) as tmp:
            fig.savefig(tmp, format="pdf", dpi=150, metadata={"CreationDate": None, "Producer": None, "Creator": None})
    finally:
        plt.close(fig)
    return names


def save_table_csv(table: Mapping, path: str | Path) -> str:
    """Write a ``{title, columns, rows}`` table as CSV (atomically); returns the file name."""
    import csv
    import io as _io

    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(table["columns"])
    for r in table["rows"]:
        w.writerow([repr(float(c)) if isinstance(c, (float, np.floating)) else c for c in r])
    atomic_write_text(path, buf.getvalue())
    return Path(path).name


def save_npz(path: str | Path, **arrays: np.ndarray) -> str:
    """Write arrays to an NPZ file with fixed zip timestamps (bit-identical for equal data)."""
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for key in sorted(arrays):
                info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                with zf.open(info, "w") as fh:
                    np.lib.format.write_array(fh, np.ascontiguousarray(arrays[key]), allow_pickle=False)
    return Path(path).name


# ---------------------------------------------------------------------------------- sweeps
def case_key(case: Mapping, fn_name: str = "") -> str:
    """SHA-256 (first 20 hex digits) of the canonical JSON of ``case`` and the function name."""
    text = json.dumps({"case": _plain(case), "fn": fn_name}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _fn_name(fn: Callable) -> str:
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


def _load_case(path: Path, case: Any) -> tuple[bool, Any]:
    try:
        doc = json_text(str(path), path.read_text("utf-8"))
    except (OSError, ValueError):  # InputError is a ValueError: a damaged case is computed again
        return False, None
    if not isinstance(doc, dict) or doc.get("case") != _plain(case) or "result" not in doc:
        return False, None
    return True, doc["result"]


#: Executor and scheduler for sweeps that do not name one (set by :func:`run_study` for the
#: duration of a study, so the study functions keep the plain ``run(arm, out_dir, ...)`` form).
_SWEEP: contextvars.ContextVar[tuple[str, str | None]] = contextvars.ContextVar(
    "flexcontrol_sweep_executor", default=("local", None))


def run_cases(cases: Sequence[Mapping], fn: Callable[[Mapping], Any], *, out_dir: str | Path,
              executor: str | None = None, scheduler: str | None = None,
              progress: Progress | None = None, label: str = "cases") -> list:
    """Evaluate ``fn(case)`` for every case, storing each result as ``out_dir/KEY.json``.

    Cases already stored (same case, same function) are loaded instead of recomputed, so an
    interrupted sweep resumes. Each file is written atomically by this process as soon as its
    case finishes; a file is either complete or absent.

    Parameters
    ----------
    cases : sequence of dict
        JSON-serialisable case descriptions (they are the key).
    fn : callable
        Module-level function ``fn(case) -> JSON-serialisable result`` (picklable for the
        process executors).
    out_dir : path
        Directory of the case files.
    executor : {"local", "dask", "serial"}, optional
        Default: the one :func:`run_study` was given (``local`` outside a study). ``local``: a process pool of
        :data:`~flexcontrol.studies.executors.WORKERS` processes (default: the cores available); ``dask``: a dask.distributed cluster
        (``scheduler`` address, or a local cluster); ``serial``: in this process.
    scheduler : str, optional
        Address of a dask scheduler (``tcp://host:8786``).
    progress : callable, optional
        ``progress(done, total, label)``.

    Returns
    -------
    list
        Results in the order of ``cases``.

    Examples
    --------
    >>> import tempfile
    >>> d = tempfile.mkdtemp()
    >>> run_cases([{"x": 1}, {"x": 2}], dict, out_dir=d, executor="serial")
    [{'x': 1}, {'x': 2}]
    """
    if executor is None:
        executor, default_scheduler = _SWEEP.get()
        scheduler = scheduler if scheduler is not None else default_scheduler
    check_executor(executor, scheduler)
    progress = progress or _no_progress
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = _fn_name(fn)
    cases = [_plain(c) for c in cases]
    keys = [case_key(c, name) for c in cases]
    if len(set(keys)) != len(keys):
        raise InputError("cases", len(cases), "must be distinct")
    results: list = [None] * len(cases)
    pending = []
    for i, (c, k) in enumerate(zip(cases, keys)):
        ok, res = _load_case(out / f"{k}.json", c)
        if ok:
            results[i] = res
        else:
            pending.append((i, c))
    done = [len(cases) - len(pending)]
    progress(done[0], len(cases), label)

    def on_done(i, res):
        res = _plain(res)
        atomic_write_text(out / f"{keys[i]}.json", dump_json({"case": cases[i], "fn": name, "result": res}))
        results[i] = res
        done[0] += 1
        progress(done[0], len(cases), label)

    if pending:
        EXECUTORS[executor](fn, pending, scheduler, on_done)
    return results


# ---------------------------------------------------------------------------------- scripts
def main(name: str, argv: Sequence[str] | None = None) -> int:
    """Command-line entry of a study script: ``python studies/NAME.py [--quick] [--out DIR]``."""
    ap = argparse.ArgumentParser(description=f"Run the study {name!r} and write RESULTS/{name}/.")
    ap.add_argument("--quick", action="store_true", help="small problem sizes (CI)")
    ap.add_argument("--out", default="results", help="results directory (default ./results)")
    ap.add_argument("--params", default=None, help="TOML parameter file (default: benchmark arm)")
    ap.add_argument("--executor", default="local", help="sweep executor: local, dask or serial")
    ap.add_argument("--scheduler", default=None, help="dask scheduler address (with --executor dask)")
    ap.add_argument("--workers", type=int, default=None, help="processes of the local pool (default: the cores)")
    args = ap.parse_args(argv)
    from flexcontrol.model.arm import Arm

    try:
        arm = Arm.from_file(args.params) if args.params else Arm.from_preset()
        res = run_study(name, arm, args.out, quick=args.quick, executor=args.executor, scheduler=args.scheduler,
                        workers=args.workers)
    except FlexcontrolError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"{res.name}: {res.status}: {res.message}; wrote {Path(args.out) / name}", file=sys.stderr)
    return 0 if res.success else 1
