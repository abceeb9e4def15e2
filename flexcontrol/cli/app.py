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
    _STATE, JsonOpt, ParamsOpt, PresetOpt, fail, floats, fmt, info, load_arm, pair, print_rows, quiet, to_json)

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
                                       help="Print the version and exit.")):
    _STATE["quiet"] = quiet_


def _register_extensions() -> None:
    """Add the command groups of the design, planning and study modules."""
    import importlib

    for mod in ("flexcontrol.cli.model", "flexcontrol.cli.simulate", "flexcontrol.cli.linear", "flexcontrol.cli.plan", "flexcontrol.cli.animate", "flexcontrol.cli.study",
                "flexcontrol.cli.export"):
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name == mod:
                continue
            raise
        m.register(app)


def _terminate(signum, frame):
    """SIGTERM: unwind like Ctrl-C (workers ended, no partial file), exit status 143."""
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, mapping errors to one line and exit status 2."""
    from flexcontrol.errors import FlexcontrolError

    _register_extensions()
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        rc = app(args=argv, standalone_mode=False)
    except typer.Exit as e:
        if e.exit_code == 130:  # the command line layer turned Ctrl-C into an abort
            typer.echo("interrupted", err=True)
        return e.exit_code
    except typer.Abort:
        typer.echo("interrupted", err=True)
        return 130
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        return 130
    except FlexcontrolError as err:
        typer.echo(f"error: {err}", err=True)
        return 2
    except (ValueError, TypeError) as err:
        typer.echo(f"error: {str(err).splitlines()[0] if str(err) else type(err).__name__}", err=True)
        return 2
    except OSError as err:
        typer.echo(f"error: {err}", err=True)
        return 2
    except typer.TyperException as err:  # usage errors: unknown command, bad option value
        msg = err.format_message() if hasattr(err, "format_message") else str(err)
        typer.echo(f"error: {' '.join(msg.split())}", err=True)
        return 2
    if rc == 130:  # Ctrl-C, turned into an abort status by the command-line layer
        typer.echo("interrupted", err=True)
    return rc if isinstance(rc, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
