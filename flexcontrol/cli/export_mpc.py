"""The ``flexcontrol export mpc`` command: an MPC controller as self-contained C code.

::

    flexcontrol export mpc lmpc --out mpc_c --target 0.5 0.5 --horizon 20 --torque-limit 1 0.5
    flexcontrol export mpc nmpc-rti --out rti_c --target 0.5 0.5

``lmpc`` writes OSQP's embedded solver (generated with the QP's matrices) with the QP data, the
warm start and the fallback behind ``int fc_mpc_step(const double *x, const double *x_ref, double *u)``
(see :mod:`flexcontrol.mpc.codegen`). ``nmpc-rti`` writes the real-time iteration of the default
nonlinear MPC (``flexcontrol.build_controller("nmpc-rti", ...)``): CasADi-generated RK4 map and
model, condensing and DAQP's sources, a Makefile building ``mpc_loop`` and ``mpc_replay`` (see
:mod:`flexcontrol.mpc.codegen_rti`). ``lmpc`` is the default linear MPC
(``flexcontrol.mpc.factory.build("lmpc", ..., transition=None)``, horizon 20) on OSQP with fixed rho
(:data:`~flexcontrol.mpc.codegen.EXPORT_RHO`); its Makefile builds ``mpc_loop``, the controller on
the arm's generated model for 10 s. The project is written into a temporary sibling directory and
moved to ``--out`` when complete, so a failure leaves no partial project behind.
"""

from __future__ import annotations

import os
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
    """Generate C code of an MPC controller (the solver's sources, data, step function, closed loop)."""
    if kind not in KINDS:
        fail(f"MPC kind must be one of {', '.join(KINDS)} (got {kind!r})")
    if out.exists() and not out.is_dir():
        fail(f"--out {str(out)!r} exists and is not a directory")
    folder = out.absolute().parent
    if not folder.is_dir():
        fail(f"--out folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK):
        fail(f"--out {str(out)!r} is not writable (its folder {str(folder)!r} is not)")
    if horizon is not None and horizon < 1:
        fail(f"--horizon must be an integer >= 1 sample (got {horizon})")
    if torque_limit is not None and min(torque_limit) <= 0:
        fail(f"--torque-limit must be two torques > 0 in N m (got {list(torque_limit)})")
    arm = load_arm(preset, params)
    write = _write_rti if kind == "nmpc-rti" else _write_lmpc
    _export(write, arm, out, joint_target(arm, target), horizon, rate, torque_limit)


def _write_lmpc(arm, target, horizon, rate, torque_limit):
    """``export mpc lmpc``: the default linear MPC without a set-point transition, on OSQP."""
    from flexcontrol.mpc.codegen import export_lmpc, exportable_lmpc
    from flexcontrol.mpc.factory import build

    horizon = 20 if horizon is None else horizon
    design = build("lmpc", arm, target=target, horizon=horizon, rate=rate, torque_limit=torque_limit, transition=None)
    mpc = exportable_lmpc(design.problem)

    def write(tmp: Path):
        files = export_lmpc(mpc, tmp)
        return files, (f"OSQP's sources: N = {horizon}, {rate:g} Hz; API int fc_mpc_step(const double *x, "
                       f"const double *x_ref, double *u); closed loop: make, then mpc_loop")
    return write


def _write_rti(arm, target, horizon, rate, torque_limit):
    """``export mpc nmpc-rti``: the default RTI controller."""
    from flexcontrol.controllers import build
    from flexcontrol.mpc.codegen_rti import export_rti

    ctrl = build("nmpc-rti", arm, target=target, horizon=horizon, rate=rate, torque_limit=torque_limit)

    def write(tmp: Path):
        files = export_rti(ctrl.design, tmp)
        p = ctrl.design.problem
        return files, (f"DAQP's sources: N = {p.horizon}, {p.rate:g} Hz, {ctrl.design.rk4_steps} RK4 steps "
                       f"per sample; build with make")
    return write


def _export(make_writer, arm, out: Path, target, horizon, rate, torque_limit) -> None:
    """Build the controller and write its project into a temporary sibling of ``out``, moved there
    when complete (a failure leaves no partial project behind)."""
    from flexcontrol.errors import FlexcontrolError
    from flexcontrol.mpc.codegen_common import write_atomically

    note = []

    def write(tmp: Path):
        files, msg = make_writer(arm, target, horizon, rate, torque_limit)(tmp)
        note.append(msg)
        return files
    try:
        files = write_atomically(out, write)
    except FlexcontrolError as err:
        fail(str(err))
    except OSError as err:  # a full disk, a quota: nothing of the new project is left behind
        fail(f"--out {str(out)!r} could not be written ({_reason(err)}); "
             f"{'the existing project is unchanged' if out.exists() else 'nothing was written'}")
    info(f"wrote {len(files)} files and {note[0]} (see {out.absolute() / 'README.md'})")


def _reason(err: OSError) -> str:
    """The operating system's reason in a few words (a copy of many files reports a list)."""
    import re
    import shutil

    if isinstance(err, shutil.Error) and err.args and isinstance(err.args[0], list) and err.args[0]:
        text = str(err.args[0][0][-1])
        m = re.match(r"\[Errno \d+\] ([^:]+)", text)
        return m.group(1) if m else text[:80]
    return err.strerror or type(err).__name__


def register(export_app: typer.Typer) -> None:
    """Add ``mpc`` to the ``flexcontrol export`` group."""
    export_app.command("mpc")(export_mpc_cmd)
