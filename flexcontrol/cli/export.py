"""``flexcontrol export``: the arm as an FMU (``export fmu``) and MPC as embedded C (``export mpc``)."""

from __future__ import annotations

import typer

export_app = typer.Typer(help="Export the arm (FMU) or a controller (C code) for other tools.", no_args_is_help=True,
                         add_completion=False)

#: Modules that add their commands to ``export_app`` (each defines ``register(export_app)``).
_COMMANDS = ("flexcontrol.cli.export_fmu", "flexcontrol.cli.export_mpc")


def register(app: typer.Typer) -> None:
    from flexcontrol.cli.common import register_modules

    register_modules(export_app, _COMMANDS)
    app.add_typer(export_app, name="export")
