"""Controller comparison: one rest-to-rest joint manoeuvre, every controller, on equal terms.

The nonlinear arm moves from rest at ``theta = START`` to rest at ``theta = TARGET`` (rad; larger
steps drive the deflections past the model's validity limit). Every controller regulates to the
target set-point from the same initial state, on the same simulator (1 kHz zero-order-hold
loop, dop853) with the same torque saturation ``TORQUE_LIMIT``:

* joint PD (collocated, encoders only), pole placement, discrete LQR, gain-scheduled LQR (gains
  interpolated in the measured elbow angle) -- state feedback at 1 kHz;
* LQG from noisy joint encoders and root strain gauges (seeded noise) at 1 kHz;
* linear MPC (OSQP) and nonlinear MPC by real-time iteration (one Gauss-Newton SQP step per sample
  on OSQP) at ``MPC_RATE``, their torque held over the 1 kHz samples in between; the MPC problems
  carry the same torque limits as constraints.

Metrics per controller (see :mod:`flexcontrol.design.metrics`): tip RMS error, residual vibration (the
largest tip distance from the target in the final window), settling time (2 % of the joint move),
overshoot, peak torques, actuator energy and the wall time of one controller sample. A controller
passes when its run succeeds (no divergence, deflections inside the validity limit), its torques
respect the limits and its final joint error is below ``FINAL_FRACTION`` of the move.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from flexcontrol.viz.plotting import pyplot
from flexcontrol.studies.framework import StudyResult, save_figure_pair, save_npz, save_table_csv
from flexcontrol.studies.setup import (  # noqa: F401  (the shared setup of the studies)
    START, TARGET, TORQUE_LIMIT, SIM_RATE, MPC_RATE, LMPC_HORIZON, NMPC_HORIZON, DURATION, WINDOW, FINAL_FRACTION, PD_GAINS, PLACE_FLEXIBLE, SCHEDULE_GRID, SEED, CONTROLLERS, HeldController, manoeuvre, build_controllers, slug)

NAME = "controller-comparison"
TITLE = "Controller comparison on a rest-to-rest manoeuvre"

def _call_time(controller, sensor, tr, n: int = 200) -> float:
    """Mean wall time of one call of a (re-settable) controller on recorded states, s."""
    X = tr.x
    k = min(n, len(X))
    if hasattr(controller, "reset"):
        controller.reset()
    ys = [X[i] if sensor is None else sensor(float(tr.t[i]), X[i].copy()) for i in range(k)]
    t0 = time.perf_counter()
    for i in range(k):
        controller(float(tr.t[i]), ys[i])
    dt = (time.perf_counter() - t0) / max(k, 1)
    if hasattr(controller, "reset"):
        controller.reset()
    return dt


def run_controller(arm, name: str, spec: dict, man) -> dict:
    """Simulate one controller through the manoeuvre; trajectory, metrics and checks."""
    from flexcontrol.design import manoeuvre_metrics
    from flexcontrol import simulate

    q0 = np.zeros(arm.nq)
    q0[:2] = man.start
    t0 = time.perf_counter()
    tr = simulate(arm, q0, duration=man.duration, controller=spec["controller"], rate=SIM_RATE,
                  sensor=spec["sensor"], torque_limit=TORQUE_LIMIT)
    wall = time.perf_counter() - t0
    if "mpc" in spec:
        st = spec["mpc"].statistics()
        per_sample = float(np.mean(st.solve_time)) if len(st) else math.nan
        fallbacks = int(np.sum(st.fallback))
    else:
        per_sample = _call_time(spec["controller"], spec["sensor"], tr)
        fallbacks = 0
    m = manoeuvre_metrics(arm, tr, man, controller_time=per_sample)
    move = float(np.max(np.abs(np.subtract(man.target, man.start))))
    umax = np.max(np.abs(tr.u), axis=0) if len(tr.u) else np.zeros(2)
    return {"name": name, "trajectory": tr, "metrics": m, "wall_s": wall, "per_sample_s": per_sample,
            "fallbacks": fallbacks, "move_rad": move, "max_abs_u": umax,
            "within_limits": bool(np.all(umax <= np.asarray(TORQUE_LIMIT) + 1e-12)),
            "success": bool(tr.success), "status": tr.status, "message": tr.message}



def _target_tip(arm):
    q = np.zeros(arm.nq)
    q[:2] = TARGET
    return arm.tip_position(q)


def tip_path_figure(arm, runs):
    from flexcontrol.viz.plotting import color_for

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 5), layout="constrained")
    q = np.zeros(arm.nq)
    q[:2] = START
    p0, p1 = arm.tip_position(q), _target_tip(arm)
    for r in runs:
        tip = r["trajectory"].tip
        ax.plot(tip[:, 0], tip[:, 1], color=color_for(r["name"]), lw=1.1, label=r["name"])
    ax.plot(*p0, "o", color="k", ms=7, mfc="none", label="start")
    ax.plot(*p1, "*", color="k", ms=11, label="target")
    ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal", title="tip paths in the plane")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def tip_error_figure(arm, runs):
    from flexcontrol.viz.plotting import color_for

    plt = pyplot()
    p1 = _target_tip(arm)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    for r in runs:
        tr = r["trajectory"]
        e = 1e3 * np.linalg.norm(tr.tip - p1, axis=1)
        for a in ax:
            a.plot(tr.t, e, color=color_for(r["name"]), lw=1.0, label=r["name"])
    ax[0].set(ylabel="tip distance from the target (mm)", title="tip error")
    ax[1].set(ylabel="tip distance from the target (mm)", yscale="log", title="tip error (log scale)")
    for a in ax:
        a.set_xlabel("time (s)")
        a.grid(True, alpha=0.3, which="both")
    ax[0].legend(fontsize=7, loc="best")
    return fig


def deflection_figure(arm, runs):
    from flexcontrol.viz.plotting import color_for

    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(9, 5.2), layout="constrained", sharex=True)
    for r in runs:
        tr = r["trajectory"]
        w = 1e3 * arm.tip_deflections(tr.q)
        for i in range(2):
            ax[i].plot(tr.t, w[:, i], color=color_for(r["name"]), lw=0.9, label=r["name"])
    for i in range(2):
        ax[i].set(ylabel=f"tip deflection of link {i + 1} (mm)")
        ax[i].grid(True, alpha=0.3)
    ax[1].set_xlabel("time (s)")
    ax[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def torque_figure(runs):
    from flexcontrol.viz.plotting import color_for

    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(9, 5.2), layout="constrained", sharex=True)
    for r in runs:
        tr = r["trajectory"]
        for i in range(2):
            ax[i].step(tr.t, tr.u[:, i], where="post", color=color_for(r["name"]), lw=0.9, label=r["name"])
    for i in range(2):
        for s in (-1, 1):
            ax[i].axhline(s * TORQUE_LIMIT[i], color="0.4", lw=0.8, ls="--")
        ax[i].set(ylabel=rf"$\tau_{i + 1}$ (N m)")
        ax[i].grid(True, alpha=0.3)
    ax[1].set_xlabel("time (s)")
    ax[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("joint torques (dashed: limits)")
    return fig


def _g(v, fmt="{:.4g}"):
    return "not settled" if isinstance(v, float) and math.isinf(v) else fmt.format(v)


def metrics_table(runs) -> dict:
    rows = []
    for r in runs:
        m = r["metrics"]
        rows.append([r["name"], _g(1e3 * m["tip_rms_error_m"]), _g(1e3 * m["residual_vibration_m"]),
                     _g(m["settling_time_s"]), _g(m["overshoot_pct"], "{:.3g}"),
                     _g(m["peak_torque1_nm"], "{:.3g}"), _g(m["peak_torque2_nm"], "{:.3g}"), _g(m["energy_j"]),
                     _g(m["final_joint_error_rad"], "{:.2e}"), _g(1e6 * r["per_sample_s"], "{:.3g}"),
                     _g(r["rate_hz"], "{:g}"), "yes" if r["passed"] else "NO"])
    return {"title": "Metrics of the manoeuvre per controller (same start, target, simulator and torque limits)",
            "columns": ["controller", "tip RMS error (mm)", "residual vibration (mm)", "settling time (s)",
                        "overshoot (%)", "peak tau1 (N m)", "peak tau2 (N m)", "energy (J)",
                        "final joint error (rad)", "compute per sample (us)", "rate (Hz)", "passed"],
            "rows": rows}


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Run every controller through the manoeuvre and write figures, tables and data to ``out_dir``."""
    out_dir = Path(out_dir)
    man = manoeuvre(quick)
    i = 0 if quick else 1
    steps = len(CONTROLLERS) + 2
    progress(0, steps, "designs")
    specs = build_controllers(arm, quick)
    runs = []
    for k, name in enumerate(CONTROLLERS):
        progress(k + 1, steps, name)
        r = run_controller(arm, name, specs[name], man)
        r["rate_hz"] = specs[name]["rate"]
        r["design_stable"] = specs[name]["stable"]
        r["info"] = specs[name]["info"]
        tol = FINAL_FRACTION[i] * r["move_rad"]
        r["final_ok"] = bool(r["metrics"]["final_joint_error_rad"] < tol)
        r["passed"] = r["success"] and r["within_limits"] and r["final_ok"] and r["design_stable"] is not False
        runs.append(r)

    progress(len(CONTROLLERS) + 1, steps, "figures")
    figures = [*save_figure_pair(tip_path_figure(arm, runs), out_dir, "tip_paths"),
               *save_figure_pair(tip_error_figure(arm, runs), out_dir, "tip_error"),
               *save_figure_pair(deflection_figure(arm, runs), out_dir, "tip_deflections"),
               *save_figure_pair(torque_figure(runs), out_dir, "torques")]
    table = metrics_table(runs)
    setup = {"title": "Manoeuvre and controllers", "columns": ["item", "value"], "rows": [
        ["start, target (rad)", f"{START}, {TARGET}"], ["duration (s)", man.duration],
        ["torque limits (N m)", f"{TORQUE_LIMIT}"], ["simulator", f"dop853, {SIM_RATE:g} Hz zero-order hold"],
        ["pass rule", f"run succeeds, |u| within limits, final joint error < {FINAL_FRACTION[i]:g} x move "
                      f"({FINAL_FRACTION[i] * runs[0]['move_rad']:.3g} rad)"],
        *[[r["name"], f"{r['info']}; {r['status']}" + (f"; {r['fallbacks']} fallbacks" if r["fallbacks"] else "")]
          for r in runs]]}
    data = [save_table_csv(table, out_dir / "metrics.csv")]
    arrays = {}
    for r in runs:
        tr, s = r["trajectory"], slug(r["name"])
        arrays.update({f"{s}_t": tr.t, f"{s}_q": tr.q, f"{s}_qd": tr.qd, f"{s}_u": tr.u, f"{s}_tip": tr.tip})
    data.append(save_npz(out_dir / "trajectories.npz", **arrays))
    progress(steps, steps, "done")

    metrics: dict = {"duration_s": man.duration, "controllers": len(runs),
                     "controllers_passed": sum(r["passed"] for r in runs)}
    for r in runs:
        s, m = slug(r["name"]), r["metrics"]
        metrics[f"{s}_tip_rms_error_mm"] = 1e3 * m["tip_rms_error_m"]
        metrics[f"{s}_residual_vibration_mm"] = 1e3 * m["residual_vibration_m"]
        metrics[f"{s}_settling_time_s"] = m["settling_time_s"]
        metrics[f"{s}_final_joint_error_rad"] = m["final_joint_error_rad"]
        metrics[f"{s}_max_abs_torque1_nm"] = float(r["max_abs_u"][0])
        metrics[f"{s}_max_abs_torque2_nm"] = float(r["max_abs_u"][1])
        metrics[f"{s}_compute_per_sample_s"] = r["per_sample_s"]
    failed = [r["name"] for r in runs if not r["passed"]]
    best = min(runs, key=lambda r: r["metrics"]["tip_rms_error_m"])
    calm = min(runs, key=lambda r: r["metrics"]["residual_vibration_m"])
    pd = next((r for r in runs if r["name"] == "joint PD"), None)
    summary = "\n\n".join(p for p in [
        f"All {len(runs)} controllers move the arm from rest at theta = {START} rad to rest at {TARGET} rad on the "
        f"nonlinear simulator ({SIM_RATE:g} Hz loop, {man.duration:g} s), with torques saturated at "
        f"{TORQUE_LIMIT} N m; the MPC controllers run at {MPC_RATE:g} Hz with the same limits as constraints. "
        f"{metrics['controllers_passed']} of {len(runs)} pass (run succeeds, torques within the limits, final joint "
        f"error below {FINAL_FRACTION[i]:g} of the move)" + (f"; failed: {', '.join(failed)}." if failed else "."),
        f"The smallest tip RMS error is {1e3 * best['metrics']['tip_rms_error_m']:.3g} mm ({best['name']}); "
        f"the smallest residual vibration in the last {man.window:g} s is "
        f"{1e3 * calm['metrics']['residual_vibration_m']:.3g} mm ({calm['name']})."
        + (f" The collocated joint PD, which cannot damp the flexible modes, leaves "
           f"{1e3 * pd['metrics']['residual_vibration_m']:.3g} mm." if pd is not None else ""),
        "Computation times are wall times of one controller sample in this process (Python calls for the "
        "linear controllers, the full QP step for the MPC controllers); the MPC controllers compute once "
        f"every {1e3 / MPC_RATE:g} ms, the others every {1e3 / SIM_RATE:g} ms."
        + (" Quick run: shorter manoeuvre and horizons; the arm has not settled at the end." if quick else ""),
    ])
    return StudyResult(
        name=NAME, title=TITLE, summary=summary, figures=figures, tables=[table, setup], metrics=metrics,
        success=not failed, status="success" if not failed else "check-failed",
        message=f"all {len(runs)} controllers passed" if not failed else "failed: " + ", ".join(failed),
        seeds={"lqg_sensor_noise": SEED}, data=data)


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
