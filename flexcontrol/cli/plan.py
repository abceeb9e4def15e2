"""Command-line command for tip-trajectory planning: ``plan``.

Every number printed comes from :mod:`flexcontrol.planning`. A plan is replayed with feedback by
``flexcontrol simulate --plan FILE``.
"""

from __future__ import annotations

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
            "duration_s": plan.duration, "samples": len(plan.t), "model": plan.info.get("model"),
            "tip_rms_m": plan.info.get("tip_rms_m"), "binding": plan.info.get("binding", []),
            "max_torque_Nm": [float(v) for v in np.max(np.abs(plan.u_ff), axis=0)],
            "high_frequency_fraction": plan.info.get("high_frequency_fraction"),
            "retimed": plan.info.get("retimed", False), "max_time_shift_s": plan.info.get("max_time_shift_s"),
            "max_path_shift_m": plan.info.get("max_path_shift_m")}


def _plot_plan(plan, path: Path) -> None:
    from flexcontrol.viz.plotting import pyplot, save_figure

    plt = pyplot()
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


def _print_plan(plan, summary) -> None:
    typer.echo(f"{plan.method}: {plan.status} ({plan.message})")
    typer.echo(f"  iterations {plan.iterations}, largest tip error on the model {plan.residual:.3g} m, "
               f"planning time {plan.solve_time:.3f} s")
    typer.echo(f"  pre-actuation {plan.t_pre:.3f} s, move {plan.move_duration:.3f} s, "
               f"post-actuation {plan.t_post:.3f} s; max |u| = {[round(v, 4) for v in summary['max_torque_Nm']]} N m")
    if summary.get("retimed"):
        typer.echo(f"  timing along the line shifted by up to {1e3 * summary['max_time_shift_s']:.2f} ms "
                   f"({1e3 * summary['max_path_shift_m']:.2f} mm along the path); --fixed-timing keeps the timing law")


def _min_time_text(arm, path, settings, failed=None) -> tuple[str, dict, object]:
    """The shortest-duration line, its summary and the result; ``failed``: the plan at
    ``--duration`` if it did not converge (the search's first trial, not planned again)."""
    from flexcontrol.planning.min_time import shortest_duration

    rel_tol = 0.03
    r = shortest_duration(arm, path, low=0.5 * path.duration, high=path.duration, rel_tol=rel_tol, failed=failed,
                          **settings)
    if not r.success:
        return (f"  shortest feasible duration: none found ({r.message})", {"success": False, "message": r.message}, r)
    below = None if math.isnan(r.infeasible_below) else r.infeasible_below
    bracket = (f"infeasible at {below:.3f} s" if below is not None else "no infeasible duration found")
    if below is not None:
        bracket += f", within {100 * rel_tol:g} %"
    return (f"  shortest feasible duration {r.duration:.3f} s ({bracket}; {len(r.trials)} plans of a search on the "
            "move time)",
            {"success": True, "duration_s": r.duration, "infeasible_below_s": below, "rel_tol": rel_tol,
             "trials": [[d, s] for d, s in r.trials]}, r)


def _check_fastest(fastest: bool, min_time: bool, method: str) -> None:
    from flexcontrol.cli.common import fail

    if fastest and method != "inversion":
        fail(f"--fastest applies to --method inversion only (got {method!r})")
    if fastest and min_time:
        fail("--min-time and --fastest: choose one (--fastest already plans at the shortest feasible duration)")


def _run(arm, path, method, settings, fastest, min_time):
    """The plan (at the shortest feasible duration with ``fastest``; None if there is none), the
    shortest-duration line and its summary (or None)."""
    from flexcontrol.planning.registry import PLANNERS

    extra, shortest = None, None
    if fastest:
        extra, shortest, r = _min_time_text(arm, path, settings)
        if not r.success:
            return None, r.message, shortest
        return r.plan, extra, shortest
    plan = PLANNERS[method](arm, path, **settings)
    if method == "inversion" and (min_time or not plan.success):
        extra, shortest, _ = _min_time_text(arm, path, settings, failed=None if plan.success else plan)
    return plan, extra, shortest


def register(app: typer.Typer) -> None:
    """Add the ``plan`` command to ``app``."""
    from flexcontrol.cli.common import fail, heartbeat, info, output_file, to_json

    @app.command("plan")
    def plan_cmd(
        start: Tuple[float, float] = typer.Option(..., "--from", help="Tip start point x y, m."),
        end: Tuple[float, float] = typer.Option(..., "--to", help="Tip end point x y, m."),
        duration: float = typer.Option(..., "--duration", help="Move duration, s."),
        method: str = typer.Option("inversion", "--method",
                                   help="inversion, linear-inversion, rigid-computed-torque or joint-pd."),
        law: str = typer.Option("septic", "--law", help="Timing law: quintic, septic or nonic."),
        elbow: str = typer.Option("positive", "--elbow", help="Elbow solution: positive or negative."),
        model: str = typer.Option("exact", "--model", help="Design model: exact or explicit."),
        dt: float = typer.Option(1e-3, "--dt", help="Plan sample period (controller period), s."),
        max_iter: int = typer.Option(40, "--max-iter", help="Iteration limit of the inversion."),
        tip_tol: float = typer.Option(1e-4, "--tip-tol", help="Largest accepted tip error on the model, m."),
        defect_tol: float = typer.Option(1e-5, "--defect-tol", help="Largest accepted shooting mismatch."),
        torque_limit: Optional[Tuple[float, float]] = typer.Option(
            None, "--torque-limit", help="Torque limits u1 u2, N m (default: the arm's)."),
        fixed_timing: bool = typer.Option(
            False, "--fixed-timing", help="Keep the timing law exactly (default: the planner may shift the timing "
                                          "along the line, same start and end times, to reach the tip tolerance)."),
        fastest: bool = typer.Option(
            False, "--fastest", help="Plan the fastest feasible move instead: a search on the move time from "
                                     "--duration (to within 3 %), and that plan is the result (and the --out "
                                     "file)."),
        min_time: bool = typer.Option(False, "--min-time",
                                      help="Also find the shortest feasible duration (a search on the move time, to "
                                           "within 3 %)."),
        out: Optional[Path] = typer.Option(None, "--out", help="Write the plan (.npz)."),
        plot: Optional[Path] = typer.Option(None, "--plot", help="Write a figure of the plan (.png/.pdf)."),
        preset: Optional[str] = typer.Option(None, "--preset", help="Built-in arm (default deluca-siciliano-1991)."),
        params: Optional[Path] = typer.Option(None, "--params", help="TOML parameter file."),
        json_: bool = typer.Option(False, "--json", help="Print JSON."),
    ):
        """Plan torques that move the tip along a straight line, by nonlinear stable inversion.

        A move that does not converge is diagnosed (the binding limit) together with the
        shortest feasible duration; --min-time prints that duration for any move, and --fastest
        plans the move at it.
        """
        from flexcontrol.planning.paths import line
        from flexcontrol.planning.registry import PLANNERS

        if method not in PLANNERS:
            fail(f"--method {method!r} is not a planner (known: {', '.join(PLANNERS)})")
        if model not in ("exact", "explicit"):
            fail(f"--model {model!r} must be 'exact' or 'explicit'")
        output_file("--out", out, (".npz",))                 # suffix, folder, writability: before planning
        output_file("--plot", plot, (".png", ".pdf", ".svg"))
        arm = _design_arm(preset, params, model)
        path = line(_pair(start, "--from"), _pair(end, "--to"), duration, law=law)
        settings = {}
        if method == "inversion":
            settings = dict(max_iter=max_iter, tip_tol=tip_tol, defect_tol=defect_tol, retime=not fixed_timing,
                            torque_limit=None if torque_limit is None else tuple(torque_limit))
        _check_fastest(fastest, min_time, method)
        with heartbeat("plan"):
            plan, extra, shortest = _run(arm, path, method, dict(settings, dt=dt, elbow=elbow), fastest, min_time)
        if plan is None:
            typer.echo(f"inversion: no feasible move ({extra})")
            raise typer.Exit(1)
        summary = _summary(plan)
        if shortest is not None:
            summary["shortest_duration"] = shortest
        if out is not None and plan.success:
            plan.save(out)
        if plot is not None and plan.success:
            _plot_plan(plan, plot)
        if json_:
            typer.echo(to_json(summary))
        else:
            _print_plan(plan, summary)
            if extra:
                typer.echo(extra)
        if out is not None and plan.success:
            info(f"wrote {out}")
        if not plan.success:
            raise typer.Exit(1)


def _design_arm(preset, params, model):
    from flexcontrol.cli.common import fail, load_arm
    from flexcontrol.model.arm import Arm

    base = load_arm(preset, params)
    if getattr(base, "model", "explicit") == model:
        return base
    try:
        return Arm(base.parameters, model=model)
    except TypeError:
        fail(f"--model {model!r} is not available in this version")
