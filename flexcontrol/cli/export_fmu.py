"""The ``flexcontrol export fmu`` command: the arm as an FMI 2.0 FMU for Simulink, Modelica tools, fmpy.

::

    flexcontrol export fmu --out arm.fmu
    flexcontrol export fmu --params my_arm.toml --model exact --modes 3 --out my_arm.fmu

The FMU (model exchange and co-simulation) is compiled for this host with the system C compiler;
it runs without Python. See docs/fmu.md for loading it in an FMI host.
"""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path
from typing import Optional

import typer

from flexcontrol.cli.app import ParamsOpt, PresetOpt, fail, info, load_arm
from flexcontrol.cli.common import output_file


def fmu_arm(preset: Optional[str], params: Optional[Path], model: str, modes: Optional[int]):
    """The arm to export: --preset/--params, with --modes per link and the --model kind."""
    from flexcontrol.model import arm as arm_module
    from flexcontrol.model.arm import Arm
    from flexcontrol.model.parameters import MAX_MODES

    base = load_arm(preset, params).parameters
    if modes is not None:
        if not 1 <= modes <= MAX_MODES:
            fail(f"--modes must be between 1 and {MAX_MODES} (got {modes})")
        links = []
        for i, lk in enumerate(base.links, start=1):
            damping = set(lk.damping)
            if len(damping) > 1:
                fail(f"link{i}.damping has different ratios per mode {list(lk.damping)}: with --modes give a file "
                     "with one ratio per mode")
            links.append(dataclasses.replace(lk, modes=modes, damping=damping.pop() if damping else 0.0))
        base = dataclasses.replace(base, link1=links[0], link2=links[1])
    kinds = getattr(arm_module, "MODELS", ("explicit",))
    if model not in kinds:
        fail(f"--model {model!r} is not available (this version has: {', '.join(kinds)})")
    if "model" in inspect.signature(Arm).parameters:
        return Arm(base, model=model)
    return Arm(base)


def export_fmu_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="FMU file to write (.fmu)."),
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
    model: str = typer.Option("explicit", "--model", help="Model kind: explicit (truncated B) or exact."),
    modes: Optional[int] = typer.Option(None, "--modes",
                                        help="Assumed modes per link (default: the parameter file's)."),
    identifier: str = typer.Option("flexarm", "--identifier", help="FMI model identifier (a C identifier)."),
):
    """Build an FMI 2.0 FMU (model exchange + co-simulation) of the arm, compiled for this host."""
    from flexcontrol.errors import InputError
    from flexcontrol.export.fmu import FMUBuildError, build_fmu

    output_file("--out", out, (".fmu",))
    arm = fmu_arm(preset, params, model, modes)
    try:
        res = build_fmu(arm, out, model_identifier=identifier)
    except (FMUBuildError, InputError) as err:
        fail(str(err))
    info(f"wrote {res.path}: FMI 2.0 ME+CS, {res.platform}, {res.size_bytes / 1024:.1f} KiB, "
         f"built in {res.build_seconds:.2f} s; inputs {', '.join(res.inputs)}; outputs {', '.join(res.outputs)}")


def register(export_app: typer.Typer) -> None:
    """Add ``fmu`` to the ``flexcontrol export`` group."""
    export_app.command("fmu")(export_fmu_cmd)
