"""The ``flexcontrol`` command line.

Every command prints data to stdout (``--json`` where the output is data), progress and
messages to stderr. Bad input ends with one line ``error: ...`` naming the field, value and
reason, and exit status 2; Ctrl-C ends with status 130. Output files are written atomically:
a failed command leaves no new or partial file behind.
"""

from __future__ import annotations

import signal
import sys

import typer

from flexcontrol.cli.common import (  # noqa: F401  (re-exported for the command modules)
    _STATE, MAX_MESSAGE, JsonOpt, ParamsOpt, PresetOpt, error_line, fail, floats, fmt, info, load_arm, one_line, pair,
    print_rows, quiet, to_json)


def _flags_without_value_type() -> None:
    """Show a flag (a boolean option: ``--json``, ``--quick``, ``--help``) without a value type.

    Every boolean option is a flag, which takes no value; typer's rich help (0.29) nevertheless
    prints the type of its parameter (``<bool>``) beside it as though it took one. Its plain help
    and earlier versions show none, and neither does this: the help of a flag gets no type
    column. Other options keep theirs.
    """
    try:
        from typer.core import TyperOption
    except ImportError:  # pragma: no cover - a typer without the class
        return
    shown = getattr(TyperOption, "display_type_rich", None)
    if shown is None or getattr(shown, "flags_without_type", False):
        return

    def display_type_rich(self, ctx):
        if getattr(self, "is_flag", False) and not getattr(self, "count", False):
            return None
        return shown(self, ctx)

    display_type_rich.flags_without_type = True
    TyperOption.display_type_rich = display_type_rich


_flags_without_value_type()

app = typer.Typer(
    name="flexcontrol",
    help="Model, simulate and control planar two-link flexible arms (SI units throughout).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

def _version(value: bool):
    if value:
        from flexcontrol import __version__

        typer.echo(f"flexcontrol {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(quiet_: bool = typer.Option(False, "--quiet", "-q", help="Only print results and errors."),
          version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit."),
          debug: bool = typer.Option(False, "--debug", help="On an error, print the full traceback.")):
    _STATE["quiet"] = quiet_


#: The command modules, in the order of ``flexcontrol --help`` (each defines ``register(app)``).
COMMAND_MODULES = ("flexcontrol.cli.model", "flexcontrol.cli.simulate", "flexcontrol.cli.linear", "flexcontrol.cli.plan",
                   "flexcontrol.cli.study", "flexcontrol.cli.animate", "flexcontrol.cli.export",
                   "flexcontrol.cli.identify")


def _eof_safe(fn):
    """Run a command so that an ``EOFError`` (a truncated input file) becomes a one-line error, before
    the command-line layer would turn it into an abort."""
    import functools

    if getattr(fn, "_eof_safe", False):  # main() may run many times in one process: wrap once
        return fn

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except EOFError as err:
            raise ValueError(f"an input file ended early ({err or 'truncated'})") from None
    wrapped._eof_safe = True
    return wrapped


_REGISTERED: list = []


def _register_extensions() -> None:
    """Add the command groups of the design, planning and study modules (once per process:
    :func:`main` may run many times in one, e.g. from scripts and tests)."""
    from flexcontrol.cli.common import register_modules

    if _REGISTERED:
        return
    _REGISTERED.append(True)
    register_modules(app, COMMAND_MODULES)
    for group in [app, *(g.typer_instance for g in app.registered_groups)]:
        for cmd in group.registered_commands:
            cmd.callback = _eof_safe(cmd.callback)


def _terminate(signum, frame):
    """SIGTERM: unwind like Ctrl-C (workers ended, no partial file), exit status 143."""
    raise SystemExit(128 + signum)


def _warning_line(message, category, filename, lineno, file=None, line=None) -> str:
    return f"warning: {one_line(message, MAX_MESSAGE - len('warning: '))}\n"


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, mapping errors to one line and exit status 2 (``--debug``: the traceback)."""
    import warnings

    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    if _stdout_closed() and not {"--help", "-h"} & set(args):
        print("error: standard output is closed: the command's results and messages would be lost "
              "(redirect it to a file or /dev/null instead)", file=sys.stderr)
        return 2
    _register_extensions()
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _terminate)
    warnings.formatwarning = _warning_line
    from flexcontrol.errors import FlexcontrolWarning

    warnings.simplefilter("once", FlexcontrolWarning)  # a warning about the same arm says it once
    try:
        rc = app(args=args, standalone_mode=False)
    except Exception as err:
        if debug:
            raise
        return _error_status(err)
    except KeyboardInterrupt:
        if debug:
            raise
        typer.echo("interrupted", err=True)
        return 130
    if rc == 130:  # Ctrl-C, turned into an abort status by the command-line layer
        typer.echo("interrupted", err=True)
    return rc if isinstance(rc, int) else 0


def _stdout_closed() -> bool:
    """True when file descriptor 1 is closed (``>&-``): Python then sets ``sys.stdout`` to None
    and every print is silently dropped."""
    import os

    if sys.stdout is None:
        return True
    try:
        os.fstat(sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        return not hasattr(sys.stdout, "write")     # a replaced stream without a descriptor still works
    return False


def _error_status(err: Exception) -> int:
    """Print ``err`` as one line and return the exit status."""
    from flexcontrol.errors import FlexcontrolError

    if isinstance(err, typer.Exit):
        if err.exit_code == 130:
            typer.echo("interrupted", err=True)
        return err.exit_code
    if isinstance(err, typer.Abort):
        typer.echo("interrupted", err=True)
        return 130
    if isinstance(err, typer.TyperException):  # usage errors: unknown command, bad option value
        msg = err.format_message() if hasattr(err, "format_message") else str(err)
        typer.echo(error_line(msg), err=True)
        return 2
    if isinstance(err, (FlexcontrolError, ValueError, TypeError, OSError, MemoryError)):
        text = str(err).strip() or type(err).__name__
        if isinstance(err, MemoryError):
            text = "not enough memory for this request (reduce the duration, rate or horizon)"
        typer.echo(error_line(text), err=True)
        return 2
    typer.echo(f"error: internal error ({type(err).__name__}: {one_line(err, 200)}); rerun with --debug for the "
               "traceback", err=True)
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
