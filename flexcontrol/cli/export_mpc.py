"""The ``flexcontrol export mpc`` command: an MPC controller as self-contained C code.

::

    flexcontrol export mpc lmpc --out mpc_c --target 0.5 0.5 --horizon 20 --torque-limit 1 0.5
    flexcontrol export mpc nmpc-rti --out rti_c --target 0.5 0.5

``lmpc`` writes OSQP's embedded solver (generated with the QP's matrices) with the QP data, the
warm start and the fallback behind ``int fc_mpc_step(const double *x, const double *x_ref, double *u)``
(see :mod:`flexcontrol.mpc.codegen`). ``nmpc-rti`` writes the real-time iteration of the default
nonlinear MPC (``flexcontrol.build_controller("nmpc-rti", ...)``): CasADi-generated RK4 map and
model, condensing and DAQP's sources, a Makefile building ``mpc_loop`` and ``mpc_replay`` (see
:mod:`flexcontrol.mpc.codegen_rti`). The project is written into a temporary sibling directory
and moved to ``--out`` when complete, so a failure leaves no partial project behind.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Optional, Tuple

import typer

from flexcontrol.cli.app import ParamsOpt, PresetOpt, fail, info, load_arm
from flexcontrol.cli.common import joint_target

KINDS = ("lmpc", "nmpc-rti")


def export_mpc_cmd(
    kind: str = typer.Argument(..., help="lmpc (linear MPC on OSQP) or nmpc-rti (real-time iteration on DAQP)."),
    out: Path = typer.Option(..., "--out", "-o", help="Directory to write the C project into."),
    target: Tuple[float, float] = typer.Option((0.5, 0.5), "--target", help="Joint target theta1 theta2, rad."),
    horizon: Optional[int] = typer.Option(None, "--horizon",
                                          help="Prediction horizon, samples (default: lmpc 20, nmpc-rti 30)."),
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
    if out.exists() and not out.is_dir():
        fail(f"--out {str(out)!r} exists and is not a directory")
    if horizon is not None and horizon < 1:
        fail(f"--horizon must be an integer >= 1 sample (got {horizon})")
    if torque_limit is not None and min(torque_limit) <= 0:
        fail(f"--torque-limit must be two torques > 0 in N m (got {list(torque_limit)})")
    arm = load_arm(preset, params)
    if kind == "nmpc-rti":
        _export_rti(arm, out, target, horizon, rate, torque_limit)
        return
    horizon = 20 if horizon is None else horizon
    try:
        ocp = MPCProblem.create(arm, target=joint_target(arm, target), horizon=horizon, rate=rate,
                                constraints=MPCConstraints(torque=torque_limit))
        files = export_lmpc(exportable_lmpc(ocp), out)
    except InputError as err:
        fail(str(err))
    info(f"wrote {len(files)} files and OSQP's sources to {out}: N = {horizon}, {rate:g} Hz; "
         f"API int fc_mpc_step(const double *x, const double *x_ref, double *u) (see {out / 'README.md'})")


def _export_rti(arm, out: Path, target, horizon, rate, torque_limit) -> None:
    """``export mpc nmpc-rti``: the default RTI controller's C project, written atomically to ``out``."""
    from flexcontrol.controllers import build
    from flexcontrol.errors import FlexcontrolError
    from flexcontrol.mpc.codegen_rti import export_rti

    out = out.absolute()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        ctrl = build("nmpc-rti", arm, target=joint_target(arm, target), horizon=horizon, rate=rate, torque_limit=torque_limit)
        files = export_rti(ctrl.design, tmp)
        if out.exists():
            shutil.copytree(tmp, out, dirs_exist_ok=True)
            shutil.rmtree(tmp)
        else:
            tmp.rename(out)
    except FlexcontrolError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        fail(str(err))
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    p = ctrl.design.problem
    info(f"wrote {len(files)} files and DAQP's sources to {out}: N = {p.horizon}, {p.rate:g} Hz, "
         f"{ctrl.design.rk4_steps} RK4 steps per sample; build with 'make -C {out}' (see {out / 'README.md'})")


def register(export_app: typer.Typer) -> None:
    """Add ``mpc`` to the ``flexcontrol export`` group."""
    export_app.command("mpc")(export_mpc_cmd)
