"""``flexcontrol params`` and ``flexcontrol modes``: the parameter file and the modal table."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from flexcontrol.cli.common import JsonOpt, ParamsOpt, PresetOpt, load_arm, to_json

__all__ = ["register"]


def register(app: typer.Typer) -> None:
    app.command("params")(params_cmd)
    app.command("modes")(modes_cmd)


def params_cmd(preset: Optional[str] = PresetOpt):
    """Print a preset as a TOML parameter file that --params accepts."""
    from flexcontrol.model.parameters import ArmParameters

    typer.echo(ArmParameters.from_preset(preset or "deluca-siciliano-1991").to_toml(), nl=False)


def modes_cmd(preset: Optional[str] = PresetOpt, params: Optional[Path] = ParamsOpt,
              json_: bool = JsonOpt):
    """Print the modal table: frequencies, tip values and integrals of each link's modes."""
    arm = load_arm(preset, params)
    links = []
    for i, m in enumerate(arm.modes, start=1):
        links.append({"link": i, "modes": [
            {"mode": j + 1, "frequency_hz": float(m.frequency_hz[j]), "omega_rad_s": float(m.omega[j]),
             "phi_e": float(m.phi_e[j]), "dphi_e": float(m.dphi_e[j]), "v": float(m.v[j]), "w": float(m.w[j])}
            for j in range(m.n)]})
    if json_:
        typer.echo(to_json({"links": links}, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"Clamped-mass modes of {arm.parameters.name}")
    for col in ("link", "mode", "f (Hz)", "omega (rad/s)", "phi_e (-)", "phi'_e (1/m)", "v (kg)", "w (kg m)"):
        t.add_column(col, justify="right")
    for lk in links:
        for md in lk["modes"]:
            t.add_row(str(lk["link"]), str(md["mode"]), f"{md['frequency_hz']:.4f}", f"{md['omega_rad_s']:.4f}",
                      f"{md['phi_e']:.4f}", f"{md['dphi_e']:.4f}", f"{md['v']:.5f}", f"{md['w']:.5f}")
    Console().print(t)


