"""Command-line command ``mpc``: run an MPC closed loop on the nonlinear simulator.

Every number printed comes from :mod:`flexcontrol.mpc.problem` (:func:`~flexcontrol.mpc.problem.closed_loop_cost`,
:func:`~flexcontrol.mpc.problem.constraint_violation`, :meth:`MPCStatistics.summary`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional, Tuple

import numpy as np
import typer

from flexcontrol.errors import InputError

__all__ = ["register", "run_mpc", "CONTROLLERS"]

#: Controllers of the ``mpc`` command.
CONTROLLERS = ("lmpc", "nmpc", "nmpc-rti")


def run_mpc(arm, kind: str, *, horizon: int = 30, rate: float = 100.0, torque_limit=None, target=(0.5, 0.5),
            duration: float = 3.0) -> tuple:
    """Build the OCP and controller ``kind`` and simulate the rest-to-rest manoeuvre from rest at 0.

    Returns ``(trajectory, controller, problem, metrics)`` where ``metrics`` is a dict of final
    joint error (rad), residual tip deflection (m), max |u| and limit (N m), cost, violations,
    step-time statistics (s) and fallbacks.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> tr, c, ocp, m = run_mpc(Arm.from_preset(), "lmpc", horizon=5, duration=0.05, torque_limit=(0.3, 0.15))
    >>> m["fallbacks"], m["max_abs_u"] <= [0.3, 0.15]
    (0, True)
    """
    from flexcontrol.mpc.problem import MPCConstraints, MPCProblem, closed_loop_cost, constraint_violation
    from flexcontrol.sim.simulator import simulate

    if kind not in CONTROLLERS:
        raise InputError("CONTROLLER", kind, f"must be one of {', '.join(CONTROLLERS)}")
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) or duration <= 0:
        raise InputError("--duration", duration, "must be a finite time > 0 in s")
    cons = MPCConstraints() if torque_limit is None else MPCConstraints(torque=tuple(torque_limit))
    ocp = MPCProblem.create(arm, target=target, horizon=horizon, rate=rate, constraints=cons)
    x0 = np.zeros(2 * arm.nq)
    ocp.check_start(x0)
    if kind == "lmpc":
        from flexcontrol.mpc.linear import LinearMPC

        ctrl = LinearMPC(ocp)
    else:
        from flexcontrol.mpc.nonlinear import NonlinearMPC

        ctrl = NonlinearMPC(ocp, mode="ipopt" if kind == "nmpc" else "rti")
    lim = ocp.constraints.torque
    tr = simulate(arm, x0[:arm.nq], duration=duration, controller=ctrl, rate=rate,
                  torque_limit=False if lim is None else lim)
    st = ctrl.statistics().summary()
    err = tr.q[-1, :2] - np.asarray(target, dtype=float)
    metrics = {
        "controller": kind, "success": tr.success, "status": tr.status,
        "final_joint_error_rad": [float(v) for v in err],
        "final_tip_deflection_m": [float(v) for v in arm.tip_deflections(tr.q[-1])],
        "max_abs_u": [float(v) for v in np.max(np.abs(tr.u), axis=0)],
        "torque_limit": None if lim is None else [float(v) for v in lim],
        "cost": closed_loop_cost(ocp, tr),
        "violations": constraint_violation(ocp, tr),
        "median_step_s": st["median_step_s"], "p99_step_s": st["p99_step_s"],
        "fallbacks": st["fallbacks"], "steps": st["steps"],
    }
    return tr, ctrl, ocp, metrics


def register(app: typer.Typer) -> None:
    """Add the ``mpc`` command to ``app``."""
    from flexcontrol.cli.app import info, load_arm, to_json

    @app.command("mpc")
    def mpc_cmd(
        controller: str = typer.Argument(..., help="lmpc | nmpc | nmpc-rti"),
        horizon: int = typer.Option(30, "--horizon", help="Prediction horizon, samples."),
        rate: float = typer.Option(100.0, "--rate", help="Controller rate, Hz."),
        torque_limit: Optional[Tuple[float, float]] = typer.Option(None, "--torque-limit",
                                                                   help="|u1| |u2| limits, N m (default: the arm's)."),
        target: Tuple[float, float] = typer.Option((0.5, 0.5), "--target", help="Target theta1 theta2, rad."),
        duration: float = typer.Option(3.0, "--duration", help="Simulated time, s."),
        out: Optional[Path] = typer.Option(None, "--out", help="Write the trajectory (.npz)."),
        preset: Optional[str] = typer.Option(None, "--preset", help="Built-in arm (default deluca-siciliano-1991)."),
        params: Optional[Path] = typer.Option(None, "--params", help="TOML parameter file."),
        json_: bool = typer.Option(False, "--json", help="Print JSON."),
    ):
        """Run an MPC rest-to-rest manoeuvre on the nonlinear arm and print its metrics."""
        if controller not in CONTROLLERS:
            raise InputError("CONTROLLER", controller, f"must be one of {', '.join(CONTROLLERS)}")
        if out is not None and out.suffix != ".npz":
            raise InputError("--out", str(out), "must end in .npz")
        if torque_limit is not None and not all(math.isfinite(v) and v > 0 for v in torque_limit):
            raise InputError("--torque-limit", list(torque_limit), "must be two torques > 0 in N m")
        arm = load_arm(preset, params)
        info(f"running {controller} (N = {horizon}, {rate:g} Hz) for {duration:g} s ...")
        tr, ctrl, ocp, m = run_mpc(arm, controller, horizon=horizon, rate=rate, torque_limit=torque_limit,
                                   target=target, duration=duration)
        if out is not None:
            tr.save(out)
            m["out"] = str(out)
        if json_:
            typer.echo(to_json(m))
        else:
            e = m["final_joint_error_rad"]
            typer.echo(f"controller         {controller}  (N = {horizon}, {rate:g} Hz, {m['steps']} steps)")
            typer.echo(f"final joint error  {e[0]:+.3e} {e[1]:+.3e} rad")
            w = m["final_tip_deflection_m"]
            typer.echo(f"final deflection   {w[0]:+.3e} {w[1]:+.3e} m")
            lim = "unlimited" if m["torque_limit"] is None else f"{m['torque_limit'][0]:.4g} {m['torque_limit'][1]:.4g}"
            typer.echo(f"max |u|            {m['max_abs_u'][0]:.4g} {m['max_abs_u'][1]:.4g} N m (limit {lim})")
            typer.echo(f"closed-loop cost   {m['cost']:.6g}")
            typer.echo(f"step time          median {m['median_step_s'] * 1e3:.3f} ms, p99 {m['p99_step_s'] * 1e3:.3f} ms")
            typer.echo(f"fallbacks          {m['fallbacks']}")
        if not tr.success:
            raise typer.Exit(1)
