"""``flexcontrol linearize`` and ``flexcontrol design``: linear models and linear designs.

Every number printed comes from :mod:`flexcontrol.linear` and :mod:`flexcontrol.design`; the
closed loop of a design on the nonlinear arm is ``flexcontrol simulate --controller NAME``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Tuple

import numpy as np
import typer

from flexcontrol.cli.common import (JsonOpt, ParamsOpt, PresetOpt, fail, fmt, info, joint_target, load_arm,
                                    output_file, pair, print_rows, to_json)

__all__ = ["register", "DESIGN_NAMES"]

#: The linear designs of :mod:`flexcontrol.controllers`.
DESIGN_NAMES = ("pd", "place", "lqr", "dlqr", "lqg", "shaped", "redefined-output", "composite")


def register(app: typer.Typer) -> None:
    app.command("linearize")(linearize_cmd)
    app.command("design")(design_cmd)


def _cplx(z) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.ravel(z)]


def _cfmt(z) -> str:
    z = complex(z)
    return fmt(z.real) if abs(z.imag) < 1e-12 else f"{fmt(z.real)}{'+' if z.imag >= 0 else '-'}{fmt(abs(z.imag))}j"


def linearize_cmd(
    theta: Tuple[float, float] = typer.Option(..., "--theta", help="Configuration theta1 theta2, rad."),
    dt: Optional[float] = typer.Option(None, "--dt", help="ZOH sample period, s (discrete model)."),
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
    json_: bool = JsonOpt,
):
    """Linearise about rest at THETA: matrices, poles and torque-to-tip zeros."""
    from flexcontrol.linear import linearize_matrices, tip_zeros

    arm = load_arm(preset, params)
    th = pair(theta, "--theta")
    lm = linearize_matrices(arm, th, dt=dt)
    poles = np.linalg.eigvals(lm.A)
    z = tip_zeros(arm, th)
    out = {"theta": list(th), "dt": lm.dt, "states": list(lm.state_names), "inputs": list(lm.input_names),
           "outputs": list(lm.output_names), "A": lm.A.tolist(), "B": lm.B.tolist(), "C": lm.C.tolist(),
           "D": lm.D.tolist(), "poles": _cplx(poles), "tip_zeros": _cplx(z.zeros),
           "tip_rhp_zeros": _cplx(z.rhp), "tip_minimum_phase": z.minimum_phase}
    if json_:
        typer.echo(to_json(out))
        return
    unit = "" if dt is None else " (z-plane)"
    print_rows([("theta", list(th), "rad"), ("ZOH period", dt, "s"),
                ("poles" + unit, "  ".join(_cfmt(p) for p in poles), "" if dt else "1/s"),
                ("tip zeros" + unit, "  ".join(_cfmt(v) for v in np.ravel(z.zeros)), "1/s"),
                ("right-half-plane tip zeros", len(z.rhp), ""),
                ("tip minimum phase", bool(z.minimum_phase), "")])


def design_cmd(
    name: str = typer.Argument(..., help="pd, place, lqr, dlqr, lqg, shaped, redefined-output or composite."),
    target: Tuple[float, float] = typer.Option((0.0, 0.0), "--target", help="Joint set-point theta1 theta2, rad."),
    rate: Optional[float] = typer.Option(None, "--rate", help="Sample rate, Hz (default 1000)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Bode/Nyquist of each loop and singular values of S, T (.png/.pdf)."),
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
    json_: bool = JsonOpt,
):
    """Design a controller: gains, closed-loop poles, sampled-loop stability and margins."""
    from flexcontrol.controllers import build
    from flexcontrol.design import loop_margins

    if name not in DESIGN_NAMES:
        fail(f"NAME must be one of {', '.join(DESIGN_NAMES)} (got {name!r}); MPC runs with 'simulate --controller'")
    output_file("--plot", plot, (".png", ".pdf", ".svg"))  # suffix, folder, writability: before the design
    arm = load_arm(preset, params)
    d = build(name, arm, target=joint_target(arm, target), rate=rate).design
    margins = loop_margins(arm, d).as_dict()
    out = {"design": d.name, "target": d.x_ref[:2].tolist(), "rate_hz": d.rate, "gain": d.gain.tolist(),
           "closed_loop_poles": _cplx(d.poles), "sampled_spectral_radius": d.spectral_radius,
           "stable": d.stable, "margins": margins, "check_plant": _check_plant(d)}
    if plot is not None:
        from flexcontrol.viz.plotting import save_figure
        try:
            from flexcontrol.viz.design_plots import plot_loops
        except ImportError:
            fail("--plot needs flexcontrol.viz.design_plots, which this installation lacks")
        save_figure(plot_loops(arm, d), plot)
        info(f"wrote {plot}")
    if json_:
        typer.echo(to_json(out))
        return
    info_ = getattr(d, "info", {}) or {}
    print_rows([("design", d.name, ""), ("rate", d.rate, "Hz"), ("stable (sampled loop)", bool(d.stable), ""),
                ("spectral radius (max |z|)", f"{d.spectral_radius:.6f}", ""),
                ("smallest damping of controlled modes", info_.get("min_damping"), ""),
                ("modes left alone (not controllable)", info_.get("left_alone_hz") or "none", "Hz"),
                ("set-point transition", info_.get("transition_s"), "s")])
    names = [*arm.state_names, *(f"d{n}/dt" for n in arm.state_names)][: np.asarray(d.gain).shape[1]]
    typer.echo("gain (rows: tau1, tau2; columns: " + ", ".join(names) + "; N m per rad, m, rad/s, m/s)")
    typer.echo(np.array2string(np.asarray(d.gain), precision=4, max_line_width=160))
    _print_margins(margins)
    _print_check_plant(out["check_plant"])


def _check_plant(d) -> dict:
    """The design on its check plant (:mod:`flexcontrol.design.onplant`), for the output."""
    from flexcontrol.design.onplant import CHECK_EXTRA_MODES, on_plant, plant_margins

    try:
        r = on_plant(d)
    except ValueError as err:
        return {"analysed": False, "reason": str(err)}
    m = plant_margins(d)
    return {"analysed": True, "modes_per_link": r.plant_modes, "extra_modes": CHECK_EXTRA_MODES, "damping": 0.0,
            "stable": r.stable, "spectral_radius": r.radius, "growth_1_s": r.growth_1_s, "worst_hz": r.worst_hz,
            "upper_gain_margin": {k: c.gain_margin_upper for k, c in m.channels.items()},
            "phase_margin_deg": {k: c.phase_margin_deg for k, c in m.channels.items()}}


def _print_check_plant(c: dict) -> None:
    if not c.get("analysed"):
        print_rows([("not analysed", c.get("reason", ""), "")], title="on the check plant")
        return
    rows = [("stable (sampled loop)", bool(c["stable"]), ""),
            *((f"spectral radius, torques x {k}", f"{v:.6f}", "") for k, v in c["spectral_radius"].items()),
            ("fastest growth (> 0) or slowest decay (< 0)", f"{c['growth_1_s']:.4g}", "1/s"),
            ("at", f"{c['worst_hz']:.1f}", "Hz")]
    rows += [(f"upper gain margin, {k}", v, "") for k, v in c["upper_gain_margin"].items()]
    rows += [(f"phase margin, {k}", v, "deg") for k, v in c["phase_margin_deg"].items()]
    print_rows(rows, title=f"on the check plant ({c['modes_per_link']} modes per link, undamped, the design's "
                           "sensors; gain margins are factors on that torque)")


def _print_margins(margins) -> None:
    if not margins:
        return
    rest = []
    for channel, m in margins.items():
        if not isinstance(m, dict):
            rest.append((channel.replace("_", " "), m, ""))
            continue
        rows = []
        for k, v in m.items():
            unit = "deg" if k.endswith("_deg") else "s" if k.endswith("_s") else ""
            label = k.removesuffix("_deg").removesuffix("_s").replace("_", " ")
            rows.append((label, v, unit))
        print_rows(rows, title=f"margins on the design model, {channel} (loop broken at the plant input, other loop closed; gain margins "
                               "are factors on that torque)")
    if rest:
        print_rows(rest, title="multivariable")
