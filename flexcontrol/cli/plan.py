"""Command-line commands for tip-trajectory planning: ``plan`` and ``simulate-plan``.

Every number printed comes from :mod:`flexcontrol.planning.inversion`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional, Tuple

import typer

from flexcontrol.errors import InputError

__all__ = ["register"]


def _pair(values, field_name):
    if values is None or len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise InputError(field_name, values, "must be two finite numbers (x, y) in m")
    return (float(values[0]), float(values[1]))


def _summary(plan) -> dict:
    import numpy as np

    return {"method": plan.method, "success": plan.success, "status": plan.status, "message": plan.message,
            "iterations": plan.iterations, "residual_m": plan.residual, "solve_time_s": plan.solve_time,
            "t_pre_s": plan.t_pre, "t_post_s": plan.t_post, "move_duration_s": plan.move_duration,
            "duration_s": plan.duration, "samples": len(plan.t),
            "max_torque_Nm": [float(v) for v in np.max(np.abs(plan.u_ff), axis=0)]}


def _plot_plan(plan, path: Path) -> None:
    from flexcontrol.viz.plotting import _plt, save_figure

    plt = _plt()
    fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    t = plan.t - plan.t_pre
    ax[0].plot(t, plan.tip_ref[:, 0], label="x")
    ax[0].plot(t, plan.tip_ref[:, 1], label="y")
    ax[0].set_ylabel("tip, m")
    ax[0].legend()
    ax[1].step(t, plan.u_ff[:, 0], where="post", label="u1")
    ax[1].step(t, plan.u_ff[:, 1], where="post", label="u2")
    ax[1].set_ylabel("torque, N m")
    ax[1].legend()
    nq = plan.x_ref.shape[1] // 2
    for i in range(2, nq):
        ax[2].plot(t, plan.x_ref[:, i], label=f"q{i + 1}")
    ax[2].set_ylabel("deflection coord., m")
    ax[2].set_xlabel("time from move start, s")
    for a in ax:
        a.axvline(0.0, color="0.6", lw=0.8)
        a.axvline(plan.move_duration, color="0.6", lw=0.8)
    ax[0].set_title(f"{plan.method}: pre {plan.t_pre:.3f} s, post {plan.t_post:.3f} s")
    save_figure(fig, path)


def register(app: typer.Typer) -> None:
    """Add the ``plan`` and ``simulate-plan`` commands to ``app``."""
    from flexcontrol.cli.app import fail, info, load_arm, to_json

    preset_opt = typer.Option(None, "--preset", help="Built-in arm (default deluca-siciliano-1991).")
    params_opt = typer.Option(None, "--params", help="TOML parameter file.")

    @app.command("plan")
    def plan_cmd(
        start: Tuple[float, float] = typer.Option(..., "--from", help="Tip start point x y, m."),
        end: Tuple[float, float] = typer.Option(..., "--to", help="Tip end point x y, m."),
        duration: float = typer.Option(..., "--duration", help="Move duration, s."),
        method: str = typer.Option("inversion", "--method",
                                   help="inversion, linear-inversion, rigid-computed-torque or joint-pd."),
        law: str = typer.Option("septic", "--law", help="Timing law: quintic, septic or nonic."),
        elbow: str = typer.Option("positive", "--elbow", help="Elbow solution: positive or negative."),
        dt: float = typer.Option(1e-3, "--dt", help="Plan sample period (controller period), s."),
        out: Optional[Path] = typer.Option(None, "--out", help="Write the plan (.npz)."),
        plot: Optional[Path] = typer.Option(None, "--plot", help="Write a figure of the plan (.png/.pdf)."),
        preset: Optional[str] = preset_opt,
        params: Optional[Path] = params_opt,
        json_: bool = typer.Option(False, "--json", help="Print JSON."),
    ):
        """Plan torques that move the tip along a straight line, by nonlinear stable inversion."""
        from flexcontrol.planning.paths import line
        from flexcontrol.planning.inversion import PLANNERS

        if method not in PLANNERS:
            fail(f"--method {method!r} is not a planner (known: {', '.join(PLANNERS)})")
        if out is not None and out.suffix != ".npz":
            fail(f"--out {str(out)!r} must end in .npz")
        arm = load_arm(preset, params)
        path = line(_pair(start, "--from"), _pair(end, "--to"), duration, law=law)
        plan = PLANNERS[method](arm, path, dt=dt, elbow=elbow)
        if out is not None and plan.success:
            plan.save(out)
        if plot is not None and plan.success:
            _plot_plan(plan, plot)
        summary = _summary(plan)
        if json_:
            typer.echo(to_json(summary))
        else:
            typer.echo(f"{plan.method}: {plan.status} ({plan.message})")
            typer.echo(f"  iterations {plan.iterations}, tip residual on the model {plan.residual:.3g} m, "
                       f"planning time {plan.solve_time:.3f} s")
            typer.echo(f"  pre-actuation {plan.t_pre:.3f} s, move {plan.move_duration:.3f} s, "
                       f"post-actuation {plan.t_post:.3f} s; max |u| = {summary['max_torque_Nm']} N m")
        if out is not None and plan.success:
            info(f"wrote {out}")
        if not plan.success:
            raise typer.Exit(1)

    @app.command("simulate-plan")
    def simulate_plan_cmd(
        plan_file: Path = typer.Option(..., "--plan", help="Plan file written by 'flexcontrol plan'."),
        controller: str = typer.Option("lqr", "--controller", help="Feedback around the plan: lqr or pd."),
        settle: float = typer.Option(0.5, "--settle", help="Simulated time after the plan, s."),
        out: Optional[Path] = typer.Option(None, "--out", help="Write the trajectory (.npz)."),
        preset: Optional[str] = preset_opt,
        params: Optional[Path] = params_opt,
        json_: bool = typer.Option(False, "--json", help="Print JSON."),
    ):
        """Track a plan on the nonlinear arm (feedforward + feedback) and report tip errors."""
        from flexcontrol.planning.inversion import FeedforwardPlan, feedback_gain, track_plan

        if controller not in ("lqr", "pd"):
            fail(f"--controller {controller!r} must be 'lqr' or 'pd'")
        if out is not None and out.suffix != ".npz":
            fail(f"--out {str(out)!r} must end in .npz")
        arm = load_arm(preset, params)
        plan = FeedforwardPlan.load(plan_file)
        if plan.x_ref.shape[1] != 2 * arm.nq:
            fail(f"--plan {str(plan_file)!r} has {plan.x_ref.shape[1]} states; the arm has {2 * arm.nq}")
        gain = feedback_gain(arm, plan, controller)
        tr, err = track_plan(arm, plan, gain, settle=settle)
        if out is not None:
            tr.save(out)
        summary = {"plan_method": plan.method, "controller": controller, "success": tr.success,
                   "status": tr.status, **{f"{k}_m": v for k, v in err.items()}}
        if json_:
            typer.echo(to_json(summary))
        else:
            typer.echo(f"{plan.method} + {controller}: tip RMS during the move {err['tip_rms_move'] * 1e3:.4g} mm, "
                       f"max {err['tip_max_move'] * 1e3:.4g} mm; residual vibration {err['residual_vibration'] * 1e3:.4g} mm")
        if out is not None:
            info(f"wrote {out}")
        if not tr.success:
            raise typer.Exit(1)
