"""The ``flexcontrol export mpc`` command: a linear MPC as self-contained C code.

::

    flexcontrol export mpc lmpc --out mpc_c --target 0.5 0.5 --horizon 20 --torque-limit 1 0.5

Writes OSQP's embedded solver (generated with the QP's matrices) with the QP data, the warm start
and the fallback behind ``int fc_mpc_step(const double *x, const double *x_ref, double *u)``, and a
README (see :mod:`flexcontrol.mpc.codegen`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Tuple

import typer

from flexcontrol.cli.app import ParamsOpt, PresetOpt, fail, info, load_arm
from flexcontrol.cli.common import joint_target

KINDS = ("lmpc", "nmpc-rti")


def export_mpc_cmd(
    kind: str = typer.Argument(..., help="lmpc (nmpc-rti: not generated yet)."),
    out: Path = typer.Option(..., "--out", "-o", help="Directory to write the C project into."),
    target: Tuple[float, float] = typer.Option((0.5, 0.5), "--target", help="Joint target theta1 theta2, rad."),
    horizon: int = typer.Option(20, "--horizon", help="Prediction horizon, samples."),
    rate: float = typer.Option(100.0, "--rate", help="Controller rate, Hz."),
    torque_limit: Optional[Tuple[float, float]] = typer.Option(None, "--torque-limit", help="|u1| |u2| limits, N m."),
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
):
    """Generate C code of an MPC controller (OSQP's embedded solver, data and a step function)."""
    from flexcontrol.errors import InputError
    from flexcontrol.mpc.codegen import export_lmpc, exportable_lmpc
    from flexcontrol.mpc.problem import MPCConstraints, MPCProblem

    if kind not in KINDS:
        fail(f"MPC kind must be one of {', '.join(KINDS)} (got {kind!r})")
    if kind == "nmpc-rti":
        fail("export mpc nmpc-rti is not available yet: export lmpc, or run nmpc-rti with 'simulate --controller'")
    if out.exists() and not out.is_dir():
        fail(f"--out {str(out)!r} exists and is not a directory")
    if torque_limit is not None and min(torque_limit) <= 0:
        fail(f"--torque-limit must be two torques > 0 in N m (got {list(torque_limit)})")
    arm = load_arm(preset, params)
    try:
        ocp = MPCProblem.create(arm, target=joint_target(arm, target), horizon=horizon, rate=rate,
                                constraints=MPCConstraints(torque=torque_limit))
        files = export_lmpc(exportable_lmpc(ocp), out)
    except InputError as err:
        fail(str(err))
    info(f"wrote {len(files)} files and OSQP's sources to {out}: N = {horizon}, {rate:g} Hz; "
         f"API int fc_mpc_step(const double *x, const double *x_ref, double *u) (see {out / 'README.md'})")


def register(export_app: typer.Typer) -> None:
    """Add ``mpc`` to the ``flexcontrol export`` group."""
    export_app.command("mpc")(export_mpc_cmd)
