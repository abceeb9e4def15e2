"""Command-line commands for linear models and designs: ``linearize``, ``design``, ``run-design``.

Every number printed comes from :mod:`flexcontrol.linear.system`, :mod:`flexcontrol.design.laws` and
:mod:`flexcontrol.design.metrics`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional, Tuple

import numpy as np
import typer

from flexcontrol.errors import InputError

__all__ = ["register"]

_DESIGN_NAMES = ("pd", "place", "lqr", "dlqr", "lqg")


def _cplx(z) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.ravel(z)]


def _pair(values, field_name):
    if values is None or len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise InputError(field_name, values, "must be two finite numbers")
    return (float(values[0]), float(values[1]))


def _make_design(arm, name, target, kp, kd, integral):
    from flexcontrol.design import laws as designs

    if name not in _DESIGN_NAMES:
        raise InputError("NAME", name, f"is not a design (known: {', '.join(_DESIGN_NAMES)})")
    if name == "pd":
        return designs.design_pd(arm, theta_ref=target, kp=kp, kd=kd)
    if name == "place":
        return designs.design_place(arm, theta_ref=target)
    if name == "lqr":
        return designs.design_lqr(arm, theta_ref=target, integral=integral)
    if name == "dlqr":
        return designs.design_lqr(arm, theta_ref=target, discrete=True, integral=integral)
    return designs.design_lqg(arm, theta_ref=target)


def register(app: typer.Typer) -> None:
    """Add the ``linearize``, ``design`` and ``run-design`` commands to ``app``."""
    from flexcontrol.cli.app import info, load_arm, to_json

    preset_opt = typer.Option(None, "--preset", help="Built-in arm (default deluca-siciliano-1991).")
    params_opt = typer.Option(None, "--params", help="TOML parameter file.")

    @app.command("linearize")
    def linearize_cmd(
        theta: Tuple[float, float] = typer.Option(..., "--theta", help="Configuration theta1 theta2, rad."),
        dt: Optional[float] = typer.Option(None, "--dt", help="ZOH sample period, s (discrete model)."),
        preset: Optional[str] = preset_opt,
        params: Optional[Path] = params_opt,
        json_: bool = typer.Option(False, "--json", help="Print JSON."),
    ):
        """Linearise about rest at THETA: matrices, poles and torque-to-tip zeros."""
        from flexcontrol.linear.system import linearize_matrices, tip_zeros

        arm = load_arm(preset, params)
        th = _pair(theta, "--theta")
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
        typer.echo(f"linearised at theta = {th} rad" + ("" if dt is None else f", ZOH dt = {dt} s"))
        typer.echo("poles: " + ", ".join(f"{p:.4g}" for p in poles))
        typer.echo("tip zeros (1/s): " + ", ".join(f"{v:.4g}" for v in np.ravel(z.zeros)))
        typer.echo(f"right-half-plane tip zeros: {len(z.rhp)}")

    @app.command("design")
    def design_cmd(
        name: str = typer.Argument(..., help="pd, place, lqr, dlqr or lqg."),
        target: Tuple[float, float] = typer.Option((0.0, 0.0), "--target", help="Joint set-point theta1 theta2, rad."),
        kp: Tuple[float, float] = typer.Option((2.0, 1.0), "--kp", help="PD stiffness per joint, N m/rad."),
        kd: Tuple[float, float] = typer.Option((0.3, 0.05), "--kd", help="PD rate gain per joint, N m s/rad."),
        integral: Optional[str] = typer.Option(None, "--integral", help="LQR integral action: joints or tip."),
        preset: Optional[str] = preset_opt,
        params: Optional[Path] = params_opt,
        json_: bool = typer.Option(False, "--json", help="Print JSON."),
    ):
        """Design a controller: gains, closed-loop poles, sampled-loop stability and margins."""
        from flexcontrol.design.laws import loop_margins, LinearStateFeedback

        arm = load_arm(preset, params)
        d = _make_design(arm, name, _pair(target, "--target"), _pair(kp, "--kp"), _pair(kd, "--kd"), integral)
        margins = loop_margins(arm, d) if isinstance(d.controller, LinearStateFeedback) else None
        out = {"design": d.name, "target": d.x_ref[:2].tolist(), "rate_hz": d.rate, "gain": d.gain.tolist(),
               "closed_loop_poles": _cplx(d.poles), "sampled_spectral_radius": d.spectral_radius,
               "stable": d.stable, "margins": margins}
        if json_:
            typer.echo(to_json(out))
            return
        typer.echo(f"{d.name}: stable={d.stable}, max |z| = {d.spectral_radius:.8f} at {d.rate:g} Hz")
        typer.echo("gain:\n" + np.array2string(d.gain, precision=4, max_line_width=160))
        if margins:
            for k, v in margins.items():
                typer.echo(f"{k}: gain margin {v['gain_margin']:.3g}, phase margin {v['phase_margin_deg']:.3g} deg")

    @app.command("run-design")
    def run_design_cmd(
        name: str = typer.Argument(..., help="pd, place, lqr, dlqr or lqg."),
        target: Tuple[float, float] = typer.Option(..., "--target", help="Joint set-point theta1 theta2, rad."),
        start: Tuple[float, float] = typer.Option((0.0, 0.0), "--start", help="Initial joint angles, rad."),
        duration: float = typer.Option(..., "--duration", help="Simulated time, s."),
        out: Path = typer.Option(..., "--out", help="Trajectory file (.npz or .csv)."),
        integral: Optional[str] = typer.Option(None, "--integral", help="LQR integral action: joints or tip."),
        preset: Optional[str] = preset_opt,
        params: Optional[Path] = params_opt,
        json_: bool = typer.Option(False, "--json", help="Print the metrics as JSON."),
    ):
        """Simulate the nonlinear arm under a designed controller and report the metrics."""
        from flexcontrol.design.metrics import Manoeuvre, evaluate

        arm = load_arm(preset, params)
        if out.suffix not in (".npz", ".csv"):
            raise InputError("--out", str(out), "must end in .npz or .csv")
        tgt = _pair(target, "--target")
        d = _make_design(arm, name, tgt, (2.0, 1.0), (0.3, 0.05), integral)
        man = Manoeuvre(start=_pair(start, "--start"), target=tgt, duration=duration, window=min(1.0, duration / 2))
        r = evaluate(arm, d, man)
        r.trajectory.save(out)
        summary = {"design": r.name, "success": r.success, "status": r.status, "message": r.message,
                   "out": str(out), "metrics": r.metrics}
        if json_:
            typer.echo(to_json(summary))
        else:
            info(f"{r.status}: {r.message}; wrote {out}")
            for k, v in r.metrics.items():
                typer.echo(f"{k}: {v:.4g}")
        if not r.success:
            raise typer.Exit(1)
