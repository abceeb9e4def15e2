"""``flexcontrol excite`` and ``flexcontrol identify``: identification of an arm from a record.

``excite`` writes a torque profile for an identification run (``t,u1,u2`` rows, the ``csv:FILE``
term of ``flexcontrol simulate --torque``); ``identify`` fits EI per link, the payload mass and
modal damping to a record of joint angles and torques (``t,theta1,theta2,u1,u2``, optionally
``kappa1,kappa2`` root curvatures or ``strain1,strain2`` gauge strains with ``--gauge-offset``)
and writes the fitted parameter file; ``--start frf`` starts it from the record's resonances.
Both are thin: the numbers come from :mod:`flexcontrol.identify`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Tuple

import typer

from flexcontrol.cli.common import (JsonOpt, ParamsOpt, PresetOpt, distinct_files, fail, heartbeat, info, input_file,
                                    load_arm, nonblank, output_file, print_rows, to_json)

__all__ = ["register"]


def register(app: typer.Typer) -> None:
    app.command("excite")(excite_cmd)
    app.command("identify")(identify_cmd)


def _check_positive(option: str, value: Optional[float], unit: str) -> None:
    if value is not None and (not math.isfinite(value) or value <= 0):
        fail(f"{option} must be a finite number > 0 in {unit} (got {value})")


def excite_cmd(
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
    duration: float = typer.Option(..., "--duration", help="Length of the profile, s."),
    out: Path = typer.Option(..., "--out", help="Profile file (.csv: rows t,u1,u2 in s, N m)."),
    band: Optional[Tuple[float, float]] = typer.Option(
        None, "--band", help="Frequency band LOW HIGH, Hz (default: from the arm's modes)."),
    max_angle: float = typer.Option(0.5, "--max-angle", help="Peak joint excursion on the start arm, rad."),
    max_deflection: float = typer.Option(
        0.03, "--max-deflection", help="Peak tip deflection on the start arm, fraction of the link length."),
    step: float = typer.Option(1e-3, "--step", help="Sample interval of the held torque, s."),
    json_: bool = JsonOpt,
):
    """Write an identification torque profile: a zero-impulse multisine per joint, sized on the arm.

    Use it with 'flexcontrol simulate --torque csv:FILE' (or on the real arm); the open-loop start
    arm stays within the angle and deflection budgets, its joint ranges and its torque limits.
    """
    from flexcontrol.identify.excitation import design_excitation

    nonblank(preset=preset)
    output_file("--out", out, (".csv",))
    for opt, v, unit in (("--duration", duration, "s"), ("--max-angle", max_angle, "rad"),
                         ("--max-deflection", max_deflection, "link lengths"), ("--step", step, "s")):
        _check_positive(opt, v, unit)
    if band is not None and not (all(math.isfinite(b) for b in band) and 0 < band[0] < band[1]):
        fail(f"--band must be two frequencies 0 < LOW < HIGH in Hz (got {list(band)})")
    arm = load_arm(preset, params)
    with heartbeat("excite"):
        exc = design_excitation(arm, duration, step=step, band=band, max_angle=max_angle,
                                max_deflection=max_deflection)
    exc.to_csv(out)
    summary = {"out": str(out), "samples": len(exc.t), "duration_s": exc.duration, "band_hz": list(exc.band),
               "peak_torque_nm": exc.peaks["torque_nm"], "peak_theta_rad": exc.peaks["theta_rad"],
               "peak_deflection_ratio": exc.peaks["deflection_ratio"]}
    if json_:
        typer.echo(to_json(summary))
        return
    print_rows([("band", exc.band, "Hz"), ("peak torque", exc.peaks["torque_nm"], "N m"),
                ("peak joint excursion", exc.peaks["theta_rad"], "rad"),
                ("peak tip deflection", exc.peaks["deflection_ratio"], "of length"),
                ("samples", len(exc.t), ""), ("out", str(out), "")], title="excitation (on the start arm, open loop)")


def identify_cmd(
    data: Path = typer.Argument(..., help="Record CSV with header t,theta1,theta2,u1,u2 (s, rad, N m)."),
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
    out: Path = typer.Option(..., "--out", "-o", help="Fitted parameter file (.toml)."),
    damping: str = typer.Option("all", "--damping", help="Damping estimated: all (one ratio) or per-link."),
    friction: bool = typer.Option(False, "--friction", help="Also estimate each joint's viscous and Coulomb friction."),
    hubs: bool = typer.Option(False, "--hubs", help="Also estimate each hub's rotary inertia."),
    model: str = typer.Option("explicit", "--model", help="Fit model: explicit, exact[:N] or exact-no-shortening[:N] "
                                                          "(N modes per link), from the start parameters."),
    max_evaluations: int = typer.Option(300, "--max-evaluations", help="Most simulations of the fit."),
    start: str = typer.Option("arm", "--start", help="Start of the fit: arm (the --params values) or frf "
                                                     "(EI, payload and damping from the record's resonances)."),
    gauge_offset: Optional[Tuple[float, float]] = typer.Option(
        None, "--gauge-offset", help="Distance of each link's root strain gauge from the neutral axis, m "
                                     "(needed by strain1,strain2 columns: curvature = strain / offset)."),
    curvature_weight: float = typer.Option(
        1.0, "--curvature-weight", help="Weight of the root-curvature channels, if the record has them (0: ignore)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Fit report figure (.png/.pdf/.svg): measured, start and "
                                                             "fitted angles, the residual and its spectrum."),
    json_: bool = JsonOpt,
):
    """Fit EI per link, the payload mass, modal damping (and joint friction) to a record.

    Starts from --params/--preset (all other parameters are kept), simulates the candidate arm open
    loop under the recorded torques and fits its joint angles by least squares; prints the
    estimates with their standard errors (from the Jacobian at the solution).
    """
    from flexcontrol.identify.data import read_record
    from flexcontrol.identify.fit import DAMPING_MODES, STARTS, identify
    from flexcontrol.io import atomic_write_text

    nonblank(preset=preset, damping=damping, start=start)
    input_file("DATA", data)
    output_file("--out", out, (".toml",))
    output_file("--plot", plot, (".png", ".pdf", ".svg"))
    distinct_files([("--out", out), ("--plot", plot)], [("DATA", data), ("--params", params)])
    distinct_files([("--plot", plot)], [("--out", out)])
    if damping not in DAMPING_MODES:
        fail(f"--damping must be one of {', '.join(DAMPING_MODES)} (got {damping!r})")
    if max_evaluations < 1:
        fail(f"--max-evaluations must be a whole number >= 1 (got {max_evaluations})")
    if start not in STARTS:
        fail(f"--start must be one of {', '.join(STARTS)} (got {start!r})")
    if not (math.isfinite(curvature_weight) and curvature_weight >= 0):
        fail(f"--curvature-weight must be a finite number >= 0 (got {curvature_weight})")
    if gauge_offset is not None and not all(math.isfinite(c) and c != 0 for c in gauge_offset):
        fail(f"--gauge-offset must be two finite non-zero distances in m (got {list(gauge_offset)})")
    if model.startswith("fem") or model.endswith(".toml"):
        fail(f"--model must be explicit, exact[:N] or exact-no-shortening[:N] (got {model!r})")
    record = read_record(data, gauge_offset=gauge_offset)
    arm = load_arm(preset, params)
    arm = _fit_model(arm, model)
    info(f"identify: {len(record.t)} samples over {record.duration:g} s on the {arm.model} model "
         f"({'+'.join(str(m.n) for m in arm.modes)} modes) ...")
    with heartbeat("identify"):
        fit = identify(record, arm, damping=damping, friction=friction, max_evaluations=max_evaluations,
                       start=start, curvature_weight=curvature_weight, hubs=hubs)
    atomic_write_text(out, fit.parameters.to_toml())
    if plot is not None:
        from flexcontrol.viz.identification_plots import plot_identification
        from flexcontrol.viz.plotting import save_figure

        save_figure(plot_identification(record, fit, arm), plot)
    if not fit.success:
        info(f"warning: the fit did not converge ({fit.message})")
    if json_:
        typer.echo(to_json({**fit.to_dict(), "out": str(out)}))
        return
    _print_fit(fit, out, plot)


def _fit_model(arm, model: str):
    """The start arm on the fit model ``model`` (``explicit``, ``exact[:N]``, ...)."""
    if model == "explicit":
        return arm
    from flexcontrol.errors import InputError
    from flexcontrol.model.plant import plant_from_spec

    try:
        return plant_from_spec(arm, model)
    except InputError as err:
        fail(f"--model {err.reason} (got {model!r})")
        raise


def _print_fit(fit, out: Path, plot: Optional[Path]) -> None:
    """The estimates with their standard errors, the FRF start, residuals and cost."""
    units = fit.info["units"]
    rows = [(f"{k} (start {_number(fit.start[k])})", f"{_number(v)} +- {_number(fit.standard_errors[k])}",
             units.get(k, "")) for k, v in fit.estimates.items()]
    frf = fit.info.get("frf")
    if frf is not None and frf["used"]:
        rows += [("FRF modes", [round(f, 3) for f in frf["modes_hz"]], "Hz"),
                 ("FRF damping ratios", [round(z, 4) for z in frf["damping"]], "")]
    elif frf is not None:
        rows.append(("FRF start", "not used (see the warning)", ""))
    if "rms_curvature_per_m" in fit.info:
        rows.append(("rms curvature residual", fit.info["rms_curvature_per_m"], "1/m"))
    rows += [("rms angle residual", fit.rms_rad, "rad"), ("simulations", fit.info["evaluations"], ""),
             ("wall time", fit.info["wall_time_s"], "s"), ("out", str(out), "")]
    if plot is not None:
        rows.append(("plot", str(plot), ""))
    print_rows(rows, title=f"identified ({fit.info['model']}; +- standard error)")


def _number(v) -> str:
    from flexcontrol.cli.common import fmt

    return fmt(v)
