"""Tip tracking: one planned tip manoeuvre, every controller, against the same desired tip(t).

The tip moves along the straight line ``START_TIP -> END_TIP`` (0.4 m at 45 degrees, septic timing
law) in ``MOVE`` s. All runs share one time origin, the start of the pre-actuation interval
``t_pre`` of the nonlinear stable inversion (:func:`flexcontrol.planning.plan_inversion`); the
desired tip rests at ``START_TIP`` until ``t_pre``, moves, and rests at ``END_TIP`` after
``t_pre + MOVE``. Every controller runs on the same nonlinear simulator (1 kHz zero-order-hold
loop, dop853) with the same torque saturation ``TORQUE_LIMIT`` (that of controller-comparison):

* joint PD, pole placement, discrete LQR and gain-scheduled LQR (gains interpolated in the
  measured elbow angle), each as state feedback ``u = -K (x - x_ref(t))`` around the rigid
  inverse-kinematics joint path (:func:`flexcontrol.planning.joint_pd_plan`, no feedforward);
* LQG from noisy joint encoders and root strain gauges around the same path: the design's
  Kalman filter and regulator, with the regulator acting on ``xhat - x_ref(t)``;
* rigid computed torque (:func:`flexcontrol.planning.computed_torque_plan`) + DLQR feedback;
* inversion (:func:`flexcontrol.planning.plan_inversion`) + DLQR feedback, started from the
  plan's initial state;
* linear MPC (LTV, linearised along the inversion reference) and NMPC by real-time iteration
  at ``MPC_RATE``, both tracking the inversion plan's reference (states and 10 ms block means of
  its torques), with the torque limits as constraints.

The feedback gain ``K`` of the trackers is the discrete LQR at the middle of the path
(:func:`flexcontrol.planning.feedback_gain`) unless the design family defines its own (PD, pole
placement, scheduled LQR, LQG). Rigid-path runs start at rest at the start of the path with no
deflection, the inversion and MPC runs at rest at the plan's initial coordinates.

Metrics per controller: tip RMS and largest tip error during the move, residual vibration
(largest tip error after the move), settling time after the move (tip error inside
``SETTLE_TOL``), peak torques, actuator energy ``int |tau . theta_dot| dt`` and the wall time of
one controller sample. Each run has a status (did it complete) and a separate verdict (did it
perform: :func:`rules`, tracking and residual errors within ``TRACKING_FRACTION`` of the path
length, no chattering between the torque limits, energy, step time against the sample period;
:mod:`flexcontrol.design.verdicts`). Checks: every run completes (a failure is recorded with its
status, not raised), inversion + feedback has a tip RMS error at least ``INVERSION_GAIN`` times
smaller than rigid computed torque + feedback, and every tracker of the tip plan
(``TIP_TRACKERS``) meets the rules other than the step time (a measurement of the machine's load,
reported in the verdict).

The MPCs use the default MPC weights (the default DLQR's at the MPC rate): the generic
``MPCWeights()`` destabilise the plant's third modes (32 and 40 Hz) at 100 Hz.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from flexcontrol.viz.plotting import PAGE_WIDTH_IN, figure_legend, pyplot, style_for
from flexcontrol.studies.framework import StudyResult, save_figure_pair, save_npz, save_table_csv
from flexcontrol.studies.setup import (MPC_RATE, PD_GAINS, PLACE_FLEXIBLE, PLANT_SPEC, SEED, SIM_RATE, TORQUE_LIMIT,
                                      HeldController)
from flexcontrol.design.verdicts import PerformanceRules

NAME = "tip-tracking"
TITLE = "Tip tracking of a planned manoeuvre by every controller"
#: Relative cost, for the order in which `study all` starts the single studies (flexcontrol.studies.batch).
COST = 2.0
TIMED = True  # real-time verdicts: runs with the machine to itself (flexcontrol.studies.batch)

_C = math.cos(math.pi / 4)
#: Tip path: start and end (m) and duration of the move (s).
START_TIP = (0.4 * _C, 0.4 * _C)
END_TIP = (0.8 * _C, 0.8 * _C)
MOVE = 1.5
#: Time simulated after the move, s: (quick, full). The quick window is long enough for a loop
#: that destabilises a mode or chatters to show it in the verdict.
POST = (1.0, 3.0)
#: Horizons (samples at MPC_RATE) of linear MPC and NMPC-RTI: (quick, full). The same in both, so
#: that the quick run checks the controllers the full run reports.
LMPC_HORIZON = (20, 20)
NMPC_HORIZON = (10, 10)
#: Elbow angles of the gain-scheduled LQR, rad (the path runs from theta2 = 2.32 to 1.29 rad).
SCHEDULE_GRID = (1.2, 1.5, 1.8, 2.1, 2.4)
#: Settling band on the tip error after the move, m.
SETTLE_TOL = 1e-3
#: Required ratio of the tip RMS errors of rigid computed torque and of inversion (both + DLQR).
INVERSION_GAIN = 20.0
#: Performance rules of a tracking run (tip errors as a fraction of the path length: 2.5 % of the
#: 0.4 m line is 10 mm, a tip tracker's usable accuracy for a pick-and-place at this scale).
TRACKING_FRACTION = 0.025
#: Controllers that track the planned tip motion (the others track the rigid joint path); the
#: study's check asks each of them to meet the performance rules.
TIP_TRACKERS = ("inversion + DLQR", "linear MPC", "NMPC-RTI")

#: Controllers in the order of tables and legends.
CONTROLLERS = ("joint PD", "pole placement", "DLQR", "scheduled LQR", "LQG", "computed torque + DLQR",
               "inversion + DLQR", "linear MPC", "NMPC-RTI")


def tip_path():
    """The desired tip path (a :class:`flexcontrol.planning.paths.TipPath`)."""
    from flexcontrol.planning import line

    return line(START_TIP, END_TIP, MOVE)


# ---------------------------------------------------------------------- plans on the common time grid
def delayed(plan, t_pre: float, duration: float):
    """``plan`` on the common time grid: rest at its start for ``t_pre`` s, then the plan, then rest
    at its end, ``duration`` s in all (sampled at the plan's period)."""
    from flexcontrol.planning import FeedforwardPlan

    dt = plan.dt
    n = int(math.ceil(duration / dt - 1e-9)) + 1
    t = np.arange(n) * dt
    s = t - t_pre
    x = plan.reference(s)
    u = plan.feedforward(s)
    u[s < 0] = plan.u_ff[0]
    tip = np.stack([np.interp(s, plan.t, plan.tip_ref[:, i]) for i in range(2)], axis=1)
    return FeedforwardPlan(t=t, u_ff=u, x_ref=x, tip_ref=tip, t_pre=t_pre + plan.t_pre,
                           t_post=duration - t_pre - plan.t_pre - plan.move_duration,
                           move_duration=plan.move_duration, method=plan.method, success=plan.success,
                           status=plan.status, message=plan.message, iterations=plan.iterations,
                           residual=plan.residual, solve_time=plan.solve_time, info=dict(plan.info))


def build_plans(arm, quick: bool) -> dict:
    """The inversion, computed-torque and joint-path plans on the common time grid, and the DLQR gain."""
    from flexcontrol.planning import computed_torque_plan, feedback_gain, joint_pd_plan, plan_inversion

    from flexcontrol import Arm

    path = tip_path()
    dt = 1.0 / SIM_RATE
    t0 = time.perf_counter()
    # the plan inverts the exact model of the design arm (the planner's default): the explicit model's
    # truncation costs several mm on this move (model-validity study)
    # fixed timing: every controller is measured against the same desired tip(t)
    inv = plan_inversion(Arm(arm.parameters, model="exact"), path, dt=dt, retime=False)
    inv_time = time.perf_counter() - t0
    t_pre = inv.t_pre
    duration = t_pre + MOVE + POST[0 if quick else 1]
    plans = {"inversion": delayed(inv, 0.0, duration),
             "computed torque": delayed(computed_torque_plan(arm, path, dt=dt), t_pre, duration),
             "joint path": delayed(joint_pd_plan(arm, path, dt=dt), t_pre, duration)}
    from flexcontrol.studies.setup import plant_for

    return {"plans": plans, "raw_inversion": inv, "inversion_time_s": inv_time, "duration": duration,
            "t_pre": t_pre, "gain": feedback_gain(arm, plans["joint path"], "lqr"), "plant": plant_for(arm)}


def embed(arm, plant, q) -> np.ndarray:
    """Design-model coordinates ``q`` as plant coordinates at rest (the least-norm state the state map sends to ``q``)."""
    from flexcontrol.model import state_map

    S = state_map(arm, plant)
    x = np.linalg.lstsq(S, np.r_[np.asarray(q, dtype=float), np.zeros(arm.nq)], rcond=None)[0]
    return x[:plant.nq]


def _mid_theta(plan):
    k = int(np.argmin(np.abs(plan.t - (plan.t_pre + 0.5 * plan.move_duration))))
    return tuple(float(v) for v in plan.x_ref[k, :2])


def mpc_reference(plan, rate: float, duration: float):
    """Reference states at ``rate`` and the block means of the plan's held torques."""
    ratio = int(round(rate ** -1 / plan.dt))
    M = int(round(duration * rate)) + 1
    tk = np.arange(M) / rate
    X = plan.reference(tk)
    U = np.array([plan.feedforward(tk[k] + np.arange(ratio) * plan.dt).mean(axis=0) for k in range(M)])
    return X, U


def build_controller(arm, name: str, P: dict, quick: bool) -> dict:
    """``dict(controller, sensor, rate, plan, q0, info[, mpc])`` of one controller."""
    from flexcontrol.design import design_lqg, design_pd, design_place, design_scheduled
    from flexcontrol.planning.tracking import LQGPlanTracker, PlanTracker, ScheduledPlanTracker

    i = 0 if quick else 1
    plans, K = P["plans"], P["gain"]
    ref = plans["joint path"]
    th_mid = _mid_theta(ref)
    rigid_q0 = ref.q0
    if name == "joint PD":
        d = design_pd(arm, kp=PD_GAINS[0], kd=PD_GAINS[1], theta_ref=th_mid, rate=SIM_RATE)
        return {"controller": PlanTracker(ref, d.gain), "sensor": None, "rate": SIM_RATE, "plan": ref, "q0": rigid_q0,
                "info": f"rigid IK path, kp = {PD_GAINS[0]}, kd = {PD_GAINS[1]}"}
    if name == "pole placement":
        d = design_place(arm, theta_ref=th_mid, flexible=PLACE_FLEXIBLE, rate=SIM_RATE)
        return {"controller": PlanTracker(ref, d.gain), "sensor": None, "rate": SIM_RATE, "plan": ref, "q0": rigid_q0,
                "info": f"rigid IK path, discrete placement at mid-path, flexible damping {PLACE_FLEXIBLE}"}
    if name == "DLQR":
        return {"controller": PlanTracker(ref, K), "sensor": None, "rate": SIM_RATE, "plan": ref, "q0": rigid_q0,
                "info": "rigid IK path, DLQR at mid-path"}
    if name == "scheduled LQR":
        s = design_scheduled(arm, SCHEDULE_GRID, theta_ref=th_mid, discrete=True, rate=SIM_RATE)
        return {"controller": ScheduledPlanTracker(ref, s.controller), "sensor": None, "rate": SIM_RATE, "plan": ref,
                "q0": rigid_q0, "info": f"rigid IK path, gains interpolated on theta2 grid {list(SCHEDULE_GRID)} rad"}
    if name == "LQG":
        d = design_lqg(arm, theta_ref=th_mid, seed=SEED, rate=SIM_RATE)
        return {"controller": LQGPlanTracker(ref, d.controller), "sensor": d.sensor, "rate": SIM_RATE, "plan": ref,
                "q0": rigid_q0, "info": "rigid IK path, encoders + strain gauges, noise std "
                + ", ".join(f"{float(v):g}" for v in d.info["noise_std"]) + f" (rad, 1/m), seed {SEED}"}
    if name == "computed torque + DLQR":
        p = plans["computed torque"]
        return {"controller": PlanTracker(p, K), "sensor": None, "rate": SIM_RATE, "plan": p, "q0": p.q0,
                "info": "rigid-arm inverse dynamics along the rigid IK path + DLQR at mid-path"}
    if name == "inversion + DLQR":
        p = plans["inversion"]
        return {"controller": PlanTracker(p, K), "sensor": None, "rate": SIM_RATE, "plan": p, "q0": p.q0,
                "info": f"nonlinear stable inversion (t_pre = {p.t_pre:.3g} s) + DLQR at mid-path"}
    if name in ("linear MPC", "NMPC-RTI"):
        from flexcontrol.mpc import MPCConstraints, MPCProblem
        from flexcontrol.mpc import LinearMPC
        from flexcontrol.mpc import NonlinearMPC

        p = plans["inversion"]
        X, U = mpc_reference(p, MPC_RATE, P["duration"])
        N = (LMPC_HORIZON if name == "linear MPC" else NMPC_HORIZON)[i]
        # default weights: the default DLQR's at the MPC rate (see the module docstring)
        ocp = MPCProblem.create(arm, x_ref=X, u_ref=U, horizon=N, rate=MPC_RATE,
                                constraints=MPCConstraints(torque=TORQUE_LIMIT))
        mpc = LinearMPC(ocp, mode="ltv") if name == "linear MPC" else NonlinearMPC(ocp, mode="rti")
        kind = "LTV along the reference" if name == "linear MPC" else "real-time iteration"
        return {"controller": HeldController(mpc, rate=MPC_RATE, sim_rate=SIM_RATE), "mpc": mpc, "sensor": None,
                "rate": MPC_RATE, "plan": p, "q0": p.q0,
                "info": f"inversion reference, {kind}, N = {N}, {MPC_RATE:g} Hz, default (DLQR) weights"}
    raise ValueError(f"unknown controller {name!r}")


def _call_times(controller, sensor, tr, S, n: int = 200) -> np.ndarray:
    """Wall times of single calls of a (re-settable) controller on recorded states (mapped by ``S``), s."""
    k = min(n, len(tr.t))
    if hasattr(controller, "reset"):
        controller.reset()
    X = tr.x[:k] @ S.T
    ys = [X[j] if sensor is None else sensor(float(tr.t[j]), X[j].copy()) for j in range(k)]
    out = np.empty(k)
    for j in range(k):
        t0 = time.perf_counter()
        controller(float(tr.t[j]), ys[j])
        out[j] = time.perf_counter() - t0
    if hasattr(controller, "reset"):
        controller.reset()
    return out


def tip_metrics(arm, tr, plan, desired) -> dict:
    """Tip errors against ``desired`` (the common desired tip plan), settling, torques and energy."""
    from flexcontrol.design import Manoeuvre, manoeuvre_metrics
    from flexcontrol.planning import tracking_errors

    e = tracking_errors(desired, tr)
    err = tip_error(tr, desired)
    t_end = desired.t_pre + desired.move_duration
    after = tr.t > t_end
    out = np.flatnonzero(after & (err > SETTLE_TOL))
    if len(out) == 0:
        settling = 0.0
    elif out[-1] == len(tr.t) - 1:
        settling = math.inf
    else:
        settling = float(tr.t[out[-1] + 1] - t_end)
    man = Manoeuvre(start=tuple(float(v) for v in plan.x_ref[0, :2]), target=tuple(float(v) for v in plan.x_ref[-1, :2]),
                    duration=float(tr.t[-1]), kind="tip")
    m = manoeuvre_metrics(arm, tr, man)
    return {"tip_rms_move_m": e["tip_rms_move"], "tip_max_move_m": e["tip_max_move"],
            "residual_vibration_m": e["residual_vibration"], "tip_max_before_m": e["tip_max_before"],
            "settling_time_s": settling, "peak_torque1_nm": m["peak_torque1_nm"],
            "peak_torque2_nm": m["peak_torque2_nm"], "energy_j": m["energy_j"], "effort_n2m2s": m["effort_n2m2s"]}


def tip_error(tr, desired) -> np.ndarray:
    """Distance of the simulated tip from the desired tip at the trajectory's times, m."""
    d = np.stack([np.interp(tr.t, desired.t, desired.tip_ref[:, i]) for i in range(2)], axis=1)
    return np.linalg.norm(np.asarray(tr.tip) - d, axis=1)


_NAN_METRICS = dict.fromkeys(("tip_rms_move_m", "tip_max_move_m", "residual_vibration_m", "tip_max_before_m",
                              "settling_time_s", "peak_torque1_nm", "peak_torque2_nm", "energy_j", "effort_n2m2s"),
                             math.nan)


def run_controller(arm, name: str, P: dict, quick: bool) -> dict:
    """Build and simulate one controller; a failure is returned as data (status and message)."""
    from types import SimpleNamespace

    from flexcontrol import simulate
    from flexcontrol.model import state_map

    plant = P["plant"]
    r = {"name": name, "trajectory": None, "metrics": dict(_NAN_METRICS), "per_sample_s": math.nan,
         "p99_sample_s": math.nan, "fallbacks": 0, "rate_hz": math.nan, "info": "", "wall_s": math.nan}
    desired = P["plans"]["inversion"]
    try:
        spec = build_controller(arm, name, P, quick)
        r["rate_hz"], r["info"] = spec["rate"], spec["info"]
        t0 = time.perf_counter()
        loop = SimpleNamespace(controller=spec["controller"], rate=SIM_RATE, sensor=spec["sensor"], arm=arm,
                               torque_limit=TORQUE_LIMIT)
        tr = simulate(plant, embed(arm, plant, spec["q0"]), duration=P["duration"], controller=loop)
        r["wall_s"] = time.perf_counter() - t0
        if "mpc" in spec:
            st = spec["mpc"].statistics()
            times = np.asarray(st.solve_time, dtype=float)
            r["fallbacks"] = int(np.sum(st.fallback))
        else:
            times = _call_times(spec["controller"], spec["sensor"], tr, state_map(arm, plant))
        if len(times):
            r["per_sample_s"], r["p99_sample_s"] = float(np.median(times)), float(np.percentile(times, 99))
        r["trajectory"] = tr
        r["metrics"] = tip_metrics(plant, tr, spec["plan"], desired)
        r.update(success=bool(tr.success), status=tr.status, message=tr.message)
    except Exception as err:  # a failing controller is a result, not a crash
        r.update(success=False, status="error", message=f"{type(err).__name__}: {err}")
    r["passed"], r["reasons"] = judge(r, P)
    r["performs"] = judge(r, P, realtime=False)[0]
    return r


def rules() -> PerformanceRules:
    """The performance rules of this study's runs (:class:`flexcontrol.design.PerformanceRules`)."""
    size = TRACKING_FRACTION * math.dist(START_TIP, END_TIP)
    return PerformanceRules(max_tip_rms_m=size, max_residual_m=size)


def judge(r: dict, P: dict, *, realtime: bool = True) -> tuple[bool, list]:
    """The verdict of one run: completed, and performed by :func:`rules` (every failed rule listed;
    ``realtime=False`` leaves out the step-time rule, a measurement of this machine's load)."""
    from dataclasses import replace

    from flexcontrol.design import performance_verdict, torque_chatter

    if not r.get("success", False):
        return False, [f"did not complete ({r['status']})"]
    tr, desired = r["trajectory"], P["plans"]["inversion"]
    end = desired.t_pre + desired.move_duration
    m = dict(r["metrics"], **torque_chatter(tr.t, tr.u, TORQUE_LIMIT, after=end),
             energy_reference_j=desired.work, step_time_p99_s=r["p99_sample_s"], period_s=1.0 / r["rate_hz"])
    r["metrics"].update(at_limit_fraction_after=m["at_limit_fraction_after"],
                        limit_switches_per_s=m["limit_switches_per_s"])
    return performance_verdict(m, replace(rules(), realtime=realtime))


# ---------------------------------------------------------------------- figures

def _done(runs):
    return [r for r in runs if r["trajectory"] is not None]


def _move_lines(ax, desired):
    for tv in (desired.t_pre, desired.t_pre + desired.move_duration):
        ax.axvline(tv, color="0.6", lw=0.8, ls=":")


def tip_path_figure(runs, desired):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(PAGE_WIDTH_IN, 3.4), layout="constrained")
    a, b = np.asarray(START_TIP), np.asarray(END_TIP)
    along = (b - a) / np.linalg.norm(b - a)
    normal = np.array([-along[1], along[0]])
    ax[0].plot(desired.tip_ref[:, 0], desired.tip_ref[:, 1], color="k", lw=2.5, alpha=0.35, label="desired")
    ax[1].axhline(0.0, color="k", lw=2.5, alpha=0.35, label="desired")
    for r in _done(runs):
        tip = r["trajectory"].tip
        st = style_for(r["name"], n=len(tip))
        ax[0].plot(tip[:, 0], tip[:, 1], label=r["name"], **st)
        ax[1].plot(1e3 * (tip - a) @ along, 1e3 * (tip - a) @ normal, label=r["name"], **st)
    ax[0].plot(*a, "o", color="k", ms=7, mfc="none", label="start")
    ax[0].plot(*b, "*", color="k", ms=11, label="end")
    ax[0].set(xlabel="x (m)", ylabel="y (m)", aspect="equal", title="tip paths in the plane")
    ax[1].set(xlabel="distance along the line (mm)", ylabel="distance across the line (mm)",
              yscale="symlog", title="deviation across the desired line")
    ax[1].set_yscale("symlog", linthresh=0.01)
    for x in ax:
        x.grid(True, alpha=0.3, which="both")
    figure_legend(fig)
    return fig


def tip_error_figure(runs, desired):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(PAGE_WIDTH_IN, 3.2), layout="constrained")
    for r in _done(runs):
        tr = r["trajectory"]
        e = 1e3 * tip_error(tr, desired)
        for x in ax:
            x.plot(tr.t, e, label=r["name"], **style_for(r["name"], n=len(tr.t)))
    ax[0].set(ylabel="tip error (mm)", title="distance from the desired tip")
    ax[1].set(ylabel="tip error (mm)", yscale="log", title="tip error (log scale)")
    ax[1].axhline(1e3 * SETTLE_TOL, color="0.4", lw=0.8, ls="--")
    ax[1].set_ylim(bottom=1e-4)
    for x in ax:
        _move_lines(x, desired)
        x.set_xlabel("time (s)")
        x.grid(True, alpha=0.3, which="both")
    figure_legend(fig)
    fig.suptitle("tip error (dotted: start and end of the move; dashed: settling band)")
    return fig


def _channel_figure(runs, desired, values, ylabels, *, step=False, title=None):
    """Two stacked panels (one per link or joint) of ``values(trajectory) -> (n, 2)`` per run."""
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(PAGE_WIDTH_IN, 4.6), layout="constrained", sharex=True)
    for r in _done(runs):
        tr, v = r["trajectory"], values(r["trajectory"])
        for i in range(2):
            draw = ax[i].step if step else ax[i].plot
            draw(tr.t[:len(v)], v[:, i], label=r["name"], **style_for(r["name"], n=len(v)),
                 **({"where": "post"} if step else {}))
    for i in range(2):
        _move_lines(ax[i], desired)
        ax[i].set(ylabel=ylabels[i])
        ax[i].grid(True, alpha=0.3)
    ax[1].set_xlabel("time (s)")
    figure_legend(fig)
    if title:
        fig.suptitle(title)
    return fig


def deflection_figure(arm, runs, desired):
    return _channel_figure(runs, desired, lambda tr: 1e3 * arm.tip_deflections(tr.q),
                           [f"tip deflection of link {i} (mm)" for i in (1, 2)])


def torque_figure(runs, desired):
    return _channel_figure(runs, desired, lambda tr: tr.u, [rf"$\tau_{i}$ (N m)" for i in (1, 2)], step=True,
                           title=f"joint torques (limits {TORQUE_LIMIT} N m)")


# ---------------------------------------------------------------------- tables and run
def _slug(name: str) -> str:
    s = "".join(c if c.isalnum() else "_" for c in name.lower())
    while "__" in s:
        s = s.replace("__", "_")
    return s.strip("_")


def _g(v, fmt="{:.4g}"):
    if isinstance(v, float) and math.isnan(v):
        return "-"
    return "not settled" if isinstance(v, float) and math.isinf(v) else fmt.format(v)


def metrics_table(runs) -> dict:
    rows = []
    for r in runs:
        m = r["metrics"]
        rows.append([r["name"], _g(1e3 * m["tip_rms_move_m"]), _g(1e3 * m["tip_max_move_m"]),
                     _g(1e3 * m["residual_vibration_m"]), _g(m["settling_time_s"], "{:.3g}"),
                     _g(m["peak_torque1_nm"], "{:.3g}"), _g(m["peak_torque2_nm"], "{:.3g}"), _g(m["energy_j"]),
                     _g(1e3 * r["per_sample_s"], "{:.3g}"), _g(1e3 * r["p99_sample_s"], "{:.3g}"),
                     _g(1e3 / r["rate_hz"], "{:g}"), r["status"], "pass" if r["passed"] else "FAIL"])
    return {"title": "Tip tracking metrics per controller (same desired tip(t), simulator and torque limits)",
            "columns": ["controller", "tip RMS error (mm)", "max tip error (mm)", "residual vibration (mm)",
                        "settling time after the move (s)", "peak τ1 (N m)", "peak τ2 (N m)", "energy (J)",
                        "median step (ms)", "p99 step (ms)", "period (ms)", "status", "verdict"],
            "rows": rows,
            "note": "Status: whether the run completed; verdict: whether it performed, by the rules of the "
                    "verdict table. Step times: wall time of one controller step in this process."}


def verdict_tables(runs) -> list[dict]:
    """The rules (thresholds) and every run's failed rules."""
    rule_rows = rules().table_rows()
    rows = [[r["name"], "pass" if r["passed"] else "; ".join(r["reasons"])] for r in runs]
    return [{"id": "rules", "title": "Performance rules of a run (a run passes when it completed and meets every rule)",
             "columns": ["rule", "threshold"], "rows": rule_rows},
            {"id": "verdicts", "title": "Verdict per controller, with every failed rule",
             "columns": ["controller", "verdict"], "rows": rows}]


def setup_table(P, runs) -> dict:
    inv = P["raw_inversion"]
    return {"id": "setup", "title": "Manoeuvre, plans and controllers", "columns": ["item", "value"], "rows": [
        ["tip path", f"line {tuple(round(v, 4) for v in START_TIP)} → {tuple(round(v, 4) for v in END_TIP)} m "
                     f"in {MOVE:g} s (septic)"],
        ["time origin", f"start of pre-actuation; the tip moves from t = {P['t_pre']:.3g} s to "
                        f"{P['t_pre'] + MOVE:.3g} s; simulated {P['duration']:.3g} s"],
        ["inversion plan", f"{inv.status}, {inv.iterations} iterations, model tip residual "
                           f"{1e6 * inv.residual:.3g} µm, t_pre {inv.t_pre:.3g} s, t_post {inv.t_post:.3g} s, "
                           f"{P['inversion_time_s']:.3g} s to obtain"],
        ["plant", f"{PLANT_SPEC} (designs and plans on the explicit model)"],
        ["torque limits (N m)", f"{TORQUE_LIMIT}"], ["simulator", f"dop853, {SIM_RATE:g} Hz zero-order hold"],
        ["settling band", f"tip error {1e3 * SETTLE_TOL:g} mm, time counted from the end of the move"],
        *[[r["name"], f"{r['info']}; {r['status']}" + (f" ({r['message']})" if r["status"] == "error" else "")
           + (f"; {r['fallbacks']} fallbacks" if r["fallbacks"] else "")] for r in runs]]}


def run_metrics(P, runs, ratio) -> dict:
    inv = P["raw_inversion"]
    failed = [r for r in runs if not r["success"]]
    metrics: dict = {"duration_s": P["duration"], "t_pre_s": P["t_pre"], "controllers": len(runs),
                     "controllers_completed": len(runs) - len(failed), "inversion_plan_time_s": P["inversion_time_s"],
                     "inversion_plan_residual_m": float(inv.residual), "computed_torque_over_inversion_tip_rms": ratio}
    for r in runs:
        s, m = _slug(r["name"]), r["metrics"]
        metrics.update({f"{s}_tip_rms_error_mm": 1e3 * m["tip_rms_move_m"], f"{s}_tip_max_error_mm": 1e3 * m["tip_max_move_m"],
                        f"{s}_residual_vibration_mm": 1e3 * m["residual_vibration_m"],
                        f"{s}_settling_time_s": m["settling_time_s"], f"{s}_peak_torque1_nm": m["peak_torque1_nm"],
                        f"{s}_peak_torque2_nm": m["peak_torque2_nm"], f"{s}_energy_j": m["energy_j"],
                        f"{s}_compute_per_sample_s": r["per_sample_s"], f"{s}_passed": bool(r["passed"])})
    return metrics


def _text(P, runs, ratio, rms_inv, rms_ct, quick, checks) -> tuple[str, list]:
    failed = [r["name"] for r in runs if not r["success"]]
    done = [r for r in runs if r["success"]]
    passed = [r["name"] for r in runs if r["passed"]]
    best = min(done, key=lambda r: r["metrics"]["tip_rms_move_m"]) if done else None
    bad_checks = [f"{c}: {d}" for c, ok, d in checks if not ok]
    summary = "\n\n".join(p for p in [
        ("Failed check: " + "; ".join(bad_checks) + ".") if bad_checks else "",
        f"The tip moves {1e3 * math.dist(START_TIP, END_TIP):.0f} mm along a straight line in {MOVE:g} s. All "
        f"{len(runs)} controllers, designed on the explicit model, run on the {PLANT_SPEC} plant ({SIM_RATE:g} Hz "
        f"loop, torques saturated at {TORQUE_LIMIT} N m) against the same desired tip(t), with the time origin at "
        f"the start of the inversion's pre-actuation ({P['t_pre']:.3g} s before the tip moves). "
        f"{len(runs) - len(failed)} of {len(runs)} runs complete" + (f"; failed: {', '.join(failed)}." if failed else ".")
        + f" {len(passed)} of {len(runs)} also perform by the rules of the verdict table"
        + (f" ({', '.join(passed)})." if passed else "."),
        "The trackers around the rigid inverse-kinematics path (joint PD, pole placement, DLQR, scheduled LQR, "
        "LQG) follow the joint path, not the tip; their tip error is the deflection plus the lag of feedback "
        f"alone. The MPC controllers track the inversion reference at {MPC_RATE:g} Hz with the reference torques "
        "averaged over each sample. Computation times are wall times of one controller sample in this process.",
        "Quick run: shorter window after the move (the same controllers and horizons)." if quick else "",
    ])
    findings = [{"text": f"Inversion + DLQR tracks the tip with an RMS error {ratio:.3g} times smaller than rigid "
                         f"computed torque + the same DLQR ({1e3 * rms_inv:.3g} mm against {1e3 * rms_ct:.3g} mm) on "
                         "the exact plant: the rigid plan ignores the deflections the move itself causes",
                 "refs": ["metrics", "tip_error"], "headline": True}]
    if best:
        findings.append({"text": f"The smallest tip RMS error during the move is {1e3 * best['metrics']['tip_rms_move_m']:.3g}"
                                 f" mm ({best['name']})", "refs": ["metrics"]})
    failing = [r for r in runs if r["success"] and not r["passed"]]
    if failing:
        findings.append({"text": f"{len(failing)} of the runs that complete do not perform: " + "; ".join(
            f"{r['name']} ({r['reasons'][0]})" for r in failing), "refs": ["verdicts", "rules"]})
    return summary, findings


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Plan the tip manoeuvre, run every controller on it and write figures, tables and data."""
    out_dir = Path(out_dir)
    steps = len(CONTROLLERS) + 2
    progress(0, steps, "plans")
    P = build_plans(arm, quick)
    desired = P["plans"]["inversion"]
    runs = []
    for k, name in enumerate(CONTROLLERS):
        progress(k + 1, steps, name)
        runs.append(run_controller(arm, name, P, quick))
    progress(len(CONTROLLERS) + 1, steps, "figures")
    figures = [*save_figure_pair(tip_path_figure(runs, desired), out_dir, "tip_paths"),
               *save_figure_pair(tip_error_figure(runs, desired), out_dir, "tip_error"),
               *save_figure_pair(deflection_figure(P["plant"], runs, desired), out_dir, "tip_deflections"),
               *save_figure_pair(torque_figure(runs, desired), out_dir, "torques")]
    table = dict(metrics_table(runs), id="metrics")
    by = {r["name"]: r for r in runs}
    rms_inv = by["inversion + DLQR"]["metrics"]["tip_rms_move_m"]
    rms_ct = by["computed torque + DLQR"]["metrics"]["tip_rms_move_m"]
    ratio = rms_ct / rms_inv if rms_inv > 0 else math.nan
    failed = [r["name"] for r in runs if not r["success"]]
    # the step-time rule is reported in the verdicts, not checked: it measures this machine's load
    weak = [f"{n} ({by[n]['reasons'][0]})" for n in TIP_TRACKERS if not by[n]["performs"]]
    checks = [["every run completes", not failed, "failed: " + ", ".join(failed) if failed else f"{len(runs)} runs"],
              [f"inversion tip RMS >= {INVERSION_GAIN:g}x smaller than computed torque", bool(ratio >= INVERSION_GAIN),
               f"ratio {ratio:.3g}"],
              ["every tracker of the tip plan performs (step time aside)", not weak,
               "; ".join(weak) if weak else ", ".join(TIP_TRACKERS) + " pass"]]
    check_table = {"id": "checks", "title": "Checks of the tip-tracking study", "columns": ["check", "passed", "detail"],
                   "rows": [[c, "yes" if ok else "NO", d] for c, ok, d in checks]}
    data = [save_table_csv(table, out_dir / "metrics.csv")]
    arrays = {"desired_t": desired.t, "desired_tip": desired.tip_ref, "inversion_x_ref": desired.x_ref,
              "inversion_u_ff": desired.u_ff}
    for r in _done(runs):
        tr, s = r["trajectory"], _slug(r["name"])
        arrays.update({f"{s}_t": tr.t, f"{s}_q": tr.q, f"{s}_qd": tr.qd, f"{s}_u": tr.u, f"{s}_tip": tr.tip})
    data.append(save_npz(out_dir / "trajectories.npz", **arrays))
    progress(steps, steps, "done")
    ok = all(c[1] for c in checks)
    summary, findings = _text(P, runs, ratio, rms_inv, rms_ct, quick, checks)
    captions = {"tip_paths": "Tip paths of every controller against the planned straight line.",
                "tip_error": "Tip distance to the desired tip(t) (the move lies between the dotted lines).",
                "tip_deflections": "Link tip deflections during the manoeuvre.",
                "torques": f"Joint torques (limits {TORQUE_LIMIT} N m)."}
    return StudyResult(
        name=NAME, title=TITLE, summary=summary, figures=figures,
        tables=[table, *verdict_tables(runs), check_table, setup_table(P, runs)],
        metrics=run_metrics(P, runs, ratio), success=ok, status="success" if ok else "check-failed",
        message=(f"all runs completed, {sum(r['passed'] for r in runs)} of {len(runs)} perform; inversion tip RMS "
                 f"error {ratio:.3g}x smaller than computed torque") if ok else
                "; ".join(f"{c}: {d}" for c, passed, d in checks if not passed),
        seeds={"lqg_sensor_noise": SEED}, data=data, captions=captions, findings=findings)


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
