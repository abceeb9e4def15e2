"""The ``flexcontrol study ...`` and ``flexcontrol report`` commands.

``study list`` names the registered studies; ``study run NAME`` and ``study all`` write
``RESULTS/NAME/`` (default ``./results``); ``report`` typesets the stored results as a PDF::

    flexcontrol study all && flexcontrol report      # writes reports/report.pdf

Progress bars go to stderr on a terminal, a ``still working`` line every few seconds otherwise
(``FLEXCONTROL_HEARTBEAT``; neither with ``--quiet``); bad input ends with one ``error:`` line and
exit status 2; a study whose checks fail ends with status 1.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import List, Optional

import typer

from flexcontrol.cli.app import ParamsOpt, PresetOpt, fail, info, load_arm, quiet, to_json
from flexcontrol.cli.common import heartbeat, output_file

DEFAULT_RESULTS = Path("results")

study_app = typer.Typer(help="Run the registered studies and store their results.", no_args_is_help=True,
                        add_completion=False, pretty_exceptions_enable=False)

OutOpt = typer.Option(DEFAULT_RESULTS, "--out", help="Results directory (each study writes DIR/NAME/).")
QuickOpt = typer.Option(False, "--quick", help="Small problem sizes (seconds; for CI).")
ExecutorOpt = typer.Option("local", "--executor", help="Sweep executor: local (a process pool), dask or serial.")
WorkersOpt = typer.Option(None, "--workers", help="Processes of the local pool or workers of the built-in Dask cluster "
                                                  "(default: this machine's cores); results do not depend on it.")
SchedulerOpt = typer.Option(None, "--scheduler", help="Dask scheduler address (with --executor dask).")


@contextlib.contextmanager
def _progress():
    """A progress callback ``(done, total, label)``: rich bars with elapsed and remaining time on a
    terminal; nothing per step otherwise (each study then ends with one summary line, and
    :func:`~flexcontrol.cli.common.heartbeat` says it is still working)."""
    import sys

    if quiet() or not sys.stderr.isatty():
        yield lambda name: (lambda done, total, label: None)
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    bars = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f}"),
                    TimeElapsedColumn(), TextColumn("remaining"), TimeRemainingColumn(), console=Console(stderr=True),
                    transient=False)
    with bars:
        def for_study(name: str):
            task = bars.add_task(name, total=1)

            def cb(done, total, label):
                bars.update(task, completed=done, total=max(total, 1), description=f"{name}: {label}")
            return cb

        yield for_study


@contextlib.contextmanager
def _compile_messages():
    """Print this process's compilations (what, how big, how long) while the studies run."""
    import logging

    from flexcontrol.model.native import LOGGER

    class _Info(logging.Handler):
        def emit(self, record):
            info(record.getMessage())

    handler, level = _Info(), LOGGER.level
    LOGGER.addHandler(handler)
    LOGGER.setLevel(logging.INFO)
    try:
        yield
    finally:
        LOGGER.removeHandler(handler)
        LOGGER.setLevel(level)


def _known(name: str) -> None:
    from flexcontrol.studies.framework import STUDIES

    if name not in STUDIES:
        fail(f"unknown study {name!r} (known: {', '.join(STUDIES)})")


def _run(names: list[str], preset, params, out: Path, quick: bool, executor: str, scheduler, workers=None) -> None:
    from flexcontrol.studies.batch import run_studies
    from flexcontrol.studies.executors import default_workers
    from flexcontrol.studies.framework import check_executor, check_workers, run_study

    check_executor(executor, scheduler)
    check_workers(workers)
    arm = load_arm(preset, params)
    failed = []
    import time

    def done(name, status, success, message, wall):
        typer.echo(f"{name}\t{status}\t{out / name}")
        info(f"{name}: {status}: {message} ({wall:.1f} s)")
        if not success:
            failed.append(name)

    with _progress() as bar, _compile_messages():
        def one(name):
            with heartbeat(f"study {name}"):
                res = run_study(name, arm, out, quick=quick, progress=bar(name), executor=executor,
                                scheduler=scheduler, workers=workers)
            return res.status, res.success, res.message

        n_workers = default_workers() if workers is None else workers
        if len(names) > 1 and executor == "local" and n_workers > 1:
            run_studies(names, arm, out, quick=quick, workers=n_workers, on_done=done, run_one=one,
                        messages=not quiet(), around=heartbeat)
        else:
            for name in names:
                started = time.perf_counter()
                done(name, *one(name), time.perf_counter() - started)
    if failed:
        info(f"checks failed in: {', '.join(failed)}")
        raise typer.Exit(1)


@study_app.command("list")
def list_cmd(json_: bool = typer.Option(False, "--json", help="Print JSON.")):
    """List the registered studies."""
    from flexcontrol.studies.framework import STUDIES

    rows = [{"name": s.name, "title": s.title, "description": s.description} for s in STUDIES.values()]
    if json_:
        typer.echo(to_json(rows, indent=2))
        return
    for r in rows:
        typer.echo(f"{r['name']:<24} {r['description']}")


@study_app.command("run")
def run_cmd(name: str = typer.Argument(..., help="Study name (see 'flexcontrol study list') or a study script PATH.py."),
            quick: bool = QuickOpt, out: Path = OutOpt, preset: Optional[str] = PresetOpt,
            params: Optional[Path] = ParamsOpt, executor: str = ExecutorOpt, scheduler: Optional[str] = SchedulerOpt,
            workers: Optional[int] = WorkersOpt):
    """Run one study (a registered name or your own script PATH.py) and write DIR/NAME/."""
    if name.endswith(".py"):
        from flexcontrol.studies.framework import load_study_file

        name = load_study_file(name).name
    _known(name)
    _run([name], preset, params, out, quick, executor, scheduler, workers)


@study_app.command("all")
def all_cmd(quick: bool = QuickOpt, out: Path = OutOpt, preset: Optional[str] = PresetOpt,
            params: Optional[Path] = ParamsOpt, executor: str = ExecutorOpt, scheduler: Optional[str] = SchedulerOpt,
            workers: Optional[int] = WorkersOpt):
    """Run every registered study."""
    from flexcontrol.studies.framework import STUDIES

    _run(list(STUDIES), preset, params, out, quick, executor, scheduler, workers)


def report_cmd(study: Optional[List[str]] = typer.Option(None, "--study", help="Studies to include: --study A B ... or repeated (default: all in DIR)."),
               more: Optional[List[str]] = typer.Argument(None, metavar="[NAME...]", help="More study names after --study.", show_default=False),
               results: Path = typer.Option(DEFAULT_RESULTS, "--results", help="Results directory (as given to 'study run --out')."),
               out: Path = typer.Option(Path("reports") / "report.pdf", "--out", "-o", help="PDF file to write (default reports/report.pdf)."),
               title: Optional[str] = typer.Option(None, "--title", help="Report title (plain text).")):
    """Typeset the stored study results as a PDF report."""
    from flexcontrol.report.build import build_report, find_results
    from flexcontrol.studies.framework import STUDIES

    default_folder = out.parent == Path("reports") and not out.parent.exists()  # created once all checks pass
    output_file("-o", Path(out.name) if default_folder else out, (".pdf",))
    if more and not study:
        fail(f"study names must follow --study (got {' '.join(more)!r})")
    study = list(dict.fromkeys(list(study or []) + list(more or []))) or None
    found = find_results(results)
    for name in study or []:
        if name not in found:
            if name not in STUDIES:
                fail(f"unknown study {name!r} (known: {', '.join(STUDIES)})")
            fail(f"no results of study {name!r} in {str(results)!r} (run 'flexcontrol study run {name} --out {results}')")
    if not study and not found:
        fail(f"no study results in {str(results)!r} (run 'flexcontrol study all --out {results}' first)")
    if default_folder:
        out.parent.mkdir()
    build_report(study, results, out, title=title)
    info(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add the ``study`` group and the ``report`` command to the flexcontrol CLI."""
    app.add_typer(study_app, name="study")
    app.command("report")(report_cmd)
