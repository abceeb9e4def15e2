"""Benchmark: nonlinear simulation with flexcontrol.simulate against plain-Python baselines.

Problems (De Luca-Siciliano preset arm, zero initial state):

* open loop: 10 s under the bang-bang torque ``pulse:0.1,0,1`` (+0.1 N m on joint 1 for
  [0, 1) s, -0.1 N m for [1, 2) s, then zero), ``rtol=1e-8, atol=1e-10``, output every 1 ms;
  target <= 50 ms per run;
* closed loop: 10 s of sampled-data joint PD control at 1 kHz with
  ``LinearStateFeedback(K, x_ref=(0.5, 0.3, 0, ...))``, methods "dop853" and "rk4";
  target <= 100 ms per run.

flexcontrol figures are the median of ``--repeat`` runs after one warm-up run (the wall time of
the whole ``simulate`` call; ``info["wall_time_s"]``, the integration alone, is printed too). The
first call, which builds the compiled engine, is timed separately in fresh processes, with an
empty and with a filled cache directory.

Baselines, run once each on the same problems and compared as ``baseline time / flexcontrol
time``:

* ``solve_ivp`` (RK45, DOP853; same rtol/atol) with a right-hand side calling
  ``arm.forward_dynamics`` on one state; open loop: the torque segments [0,1), [1,2), [2,10]
  integrated separately; closed loop: one ``solve_ivp`` call per 1 ms sample with held torque;
* python-control ``input_output_response`` on a ``NonlinearIOSystem`` wrapping the same
  right-hand side; open loop: the torque as an input array on the 1 ms grid (which it
  interpolates linearly), and once per constant-torque segment; closed loop: one call per sample;
* (for orientation) ``solve_ivp`` DOP853 with the compiled CasADi model as right-hand side.

A baseline whose run is predicted (from a short pilot run, which also serves as its warm-up) to
exceed ``--budget`` seconds is run over a shorter simulated time; its time is then also shown
scaled to 10 s, and its ratio is taken against flexcontrol on the same shortened horizon. Each
result's accuracy is the maximum abs difference of q and qd from a flexcontrol reference (open
loop: DOP853 at rtol 1e-12 with steps <= 0.25 ms; closed loop: RK4 with 128 steps per sample),
checked against independent solutions, on the 1 ms grid, so ratios can be read at comparable
accuracy.

Targets of the truth-plant work, each beside a baseline measured in the same run: a 10 s
closed loop at 1 kHz with a *Python* controller callable <= 150 ms (baseline: the same loop
driving the engine one sample at a time through its generic entry point, as the simulator did
before it kept one run open across samples); the exact model as plant (open loop, built-in
feedback, Python controller) beside the explicit one.

Usage::

    python benchmarks/bench_simulate.py            # full run (about 2.5 minutes)
    python benchmarks/bench_simulate.py --quick    # shortened baselines, about 15 s
    python benchmarks/bench_simulate.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import (CpuMonitor, fmt_sci, fmt_time, machine_info, max_err, print_footer,  # noqa: E402
                   print_header, print_table, section, timed, wall, write_json)

SPEC = "pulse:0.1,0,1"
DURATION = 10.0
RTOL, ATOL = 1e-8, 1e-10
REF_RTOL, REF_ATOL = 1e-12, 1e-14
RATE = 1000.0
TARGET_OPEN = 0.050
TARGET_CLOSED = 0.100
TARGET_PY_LOOP = 0.150
X_REF = np.r_[0.5, 0.3, np.zeros(10)]
NICE = (10.0, 5.0, 4.0, 3.0, 2.5, 2.0, 1.5, 1.0, 0.5, 0.4, 0.3, 0.2, 0.1, 0.05, 0.02, 0.01)


def pd_gain() -> np.ndarray:
    K = np.zeros((2, 12))
    K[0, 0] = K[1, 1] = 1.0
    K[0, 6] = K[1, 7] = 0.05
    return K


# ---------------------------------------------------------------------- flexcontrol runs
def fc_open(arm, duration=DURATION, **kw):
    from flexcontrol import simulate

    opts = dict(rtol=RTOL, atol=ATOL)
    opts.update(kw)
    return simulate(arm, np.zeros(arm.nq), duration=duration, torque=SPEC, **opts)


def fc_closed(arm, ctrl, method, duration=DURATION, **kw):
    from flexcontrol import simulate

    return simulate(arm, np.zeros(arm.nq), duration=duration, controller=ctrl, rate=RATE, method=method, **kw)


def py_controller(t, x):
    """A joint PD written as a plain Python callable (the acceptance check's controller)."""
    x = np.asarray(x)
    return -np.diag([1.0, 0.5]) @ (x[:2] - [0.5, -0.5]) - np.diag([0.5, 0.25]) @ x[6:8]


def seed_loop(arm, ctl, duration=DURATION):
    """Baseline: the sample loop of the seed's simulator, one engine call per 1 ms sample (a new
    run set up for each interval, its state and torque copied in and out)."""
    from flexcontrol.sim.engine import engine_for

    eng = engine_for(arm)
    n = int(round(duration * RATE))
    x = np.zeros(2 * arm.nq)
    X = [x]
    for k in range(n):
        t0, t1 = k / RATE, (k + 1) / RATE
        u = np.asarray(ctl(t0, x.copy()), dtype=float).reshape(-1)
        run = eng.start(np.array([t0, t1]), x, u[None, :], rtol=RTOL, atol=ATOL)
        if run.run_all():
            break
        x = run.X[-1].copy()
        X.append(x)
    return np.array(X)


def plant_targets(repeat: int) -> dict:
    """Python-controller loop vs the per-sample baseline; explicit vs exact plant."""
    from flexcontrol import Arm, LinearStateFeedback, simulate

    section(f"Python controller, 10 s at 1 kHz (target <= {fmt_time(TARGET_PY_LOOP)}); explicit vs exact plant")
    rows, out = [], {}
    ctrl = LinearStateFeedback(pd_gain(), x_ref=X_REF)
    for model in ("explicit", "exact"):
        arm = Arm.from_preset(model=model)
        cases = {
            "open loop dop853": lambda arm=arm: fc_open(arm),
            "LinearStateFeedback (C)": lambda arm=arm: fc_closed(arm, ctrl, "dop853"),
            "Python callable": lambda arm=arm: simulate(arm, np.zeros(6), duration=DURATION, controller=py_controller,
                                                        rate=RATE, rtol=RTOL, atol=ATOL),
        }
        for name, fn in cases.items():
            r = timed(fn, repeat)
            target = TARGET_PY_LOOP if name == "Python callable" else None
            rows.append([model, name, fmt_time(r["median"]), fmt_time(r["min"]), r["tr"].status,
                         "-" if target is None else ("yes" if r["median"] <= target else "NO")])
            out[f"{model}: {name}"] = {k: v for k, v in r.items() if k != "tr"}
    arm = Arm.from_preset()
    n_base = max(1, repeat // 3)
    (X, t_base) = wall(lambda: seed_loop(arm, py_controller))
    for _ in range(n_base - 1):
        t_base = min(t_base, wall(lambda: seed_loop(arm, py_controller))[1])
    ref = simulate(arm, np.zeros(6), duration=DURATION, controller=py_controller, rate=RATE, rtol=RTOL, atol=ATOL)
    new = out["explicit: Python callable"]["median"]
    rows.append(["explicit", "baseline: one engine call per sample", fmt_time(t_base), "-",
                 f"max |dx| {np.max(np.abs(X - ref.x)):.1e}", f"{t_base / new:.1f}x slower"])
    print_table(["plant", "run", "median", "best", "status / check", "target"], rows, right={2, 3})
    out["baseline_per_sample_s"] = t_base
    return out


_FIRST_CALL_PROBE = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from flexcontrol import Arm, simulate
t1 = time.perf_counter()
arm = Arm.from_preset()
t2 = time.perf_counter()
kw = dict(duration=10.0, torque="pulse:0.1,0,1", rtol=1e-8, atol=1e-10)
tr = simulate(arm, np.zeros(6), **kw)
t3 = time.perf_counter()
tr2 = simulate(arm, np.zeros(6), **kw)
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "arm_s": t2 - t1, "first_s": t3 - t2, "second_s": t4 - t3,
                  "engine": tr.info["engine"], "success": bool(tr.success)}))
"""


def first_call_costs() -> dict:
    """The 10 s open-loop run as the first call of a fresh process: with an empty cache
    (CasADi code generation + C compilation + load) and with the library already on disk.
    Uses a temporary FLEXCONTROL_CACHE (removed afterwards)."""
    tmp = tempfile.mkdtemp(prefix="fc-bench-cache-")
    env = dict(os.environ, FLEXCONTROL_CACHE=tmp)
    out = {}
    try:
        for label in ("cold", "warm"):
            r = subprocess.run([sys.executable, "-c", _FIRST_CALL_PROBE], env=env, capture_output=True,
                               text=True, timeout=900)
            if r.returncode != 0:
                out[label] = {"error": (r.stderr.strip().splitlines() or ["?"])[-1]}
            else:
                out[label] = json.loads(r.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


# ---------------------------------------------------------------------- baselines
def numpy_rhs(arm, counter):
    """xdot = (qd, qdd) from the numpy model on one state: what a user would write."""
    fd = arm.forward_dynamics
    nq = arm.nq

    def rhs(t, x, u):
        counter[0] += 1
        return np.concatenate((x[nq:], fd(x[:nq], x[nq:], u)))

    return rhs


def compiled_rhs(arm, counter):
    """xdot from the compiled CasADi ``ode`` function (one state per call)."""
    from flexcontrol.sim.native import compile_function

    fo = compile_function(arm.casadi_function("ode"))

    def rhs(t, x, u):
        counter[0] += 1
        return np.asarray(fo(x, u)).ravel()

    return rhs


def torque_segments(horizon: float):
    """[(t0, t1, u)] with constant torque, from the profile's breakpoints."""
    from flexcontrol.sim.profiles import TorqueProfile

    prof = TorqueProfile.parse(SPEC)
    pts = sorted({0.0, float(horizon)} | {b for b in prof.breakpoints if 0.0 < b < horizon})
    return [(a, b, prof(0.5 * (a + b))) for a, b in zip(pts[:-1], pts[1:])]


def ivp_open(arm, grid, method, rtol, atol, rhs_kind="numpy"):
    """solve_ivp over each constant-torque segment, output on ``grid``. Returns a function of
    the horizon -> (X, nfev, ok)."""
    from scipy.integrate import solve_ivp

    def run(horizon):
        counter = [0]
        rhs = numpy_rhs(arm, counter) if rhs_kind == "numpy" else compiled_rhs(arm, counter)
        x = np.zeros(2 * arm.nq)
        parts, ok = [], True
        for i, (a, b, u) in enumerate(torque_segments(horizon)):
            te = grid[(grid >= a - 1e-12) & (grid <= b + 1e-12)]
            sol = solve_ivp(rhs, (a, b), x, method=method, t_eval=te, rtol=rtol, atol=atol, args=(u,))
            ok &= bool(sol.success)
            if not sol.success:
                break
            y = sol.y.T
            parts.append(y if i == 0 else y[1:])
            x = y[-1]
        return np.vstack(parts), counter[0], ok

    return run


def pc_system(arm, counter):
    import control

    rhs = numpy_rhs(arm, counter)

    def updfcn(t, x, u, params):
        return rhs(t, x, u)

    return control.NonlinearIOSystem(updfcn, None, inputs=2, states=2 * arm.nq, name="arm")


def pc_open(arm, grid, method, rtol, atol):
    """python-control input_output_response with the torque sampled on the 1 ms grid."""
    import control
    from flexcontrol.sim.profiles import TorqueProfile

    prof = TorqueProfile.parse(SPEC)

    def run(horizon):
        counter = [0]
        sys_ = pc_system(arm, counter)
        T = grid[grid <= horizon + 1e-12]
        U = prof(T).T
        r = control.input_output_response(sys_, T, U, np.zeros(2 * arm.nq), solve_ivp_method=method,
                                          solve_ivp_kwargs=dict(rtol=rtol, atol=atol))
        return np.asarray(r.states).T, counter[0], bool(getattr(r, "success", True))

    return run


def pc_open_segments(arm, grid, method, rtol, atol):
    """python-control input_output_response once per constant-torque segment (exact jumps)."""
    import control

    def run(horizon):
        counter = [0]
        sys_ = pc_system(arm, counter)
        x = np.zeros(2 * arm.nq)
        parts, ok = [], True
        for i, (a, b, u) in enumerate(torque_segments(horizon)):
            T = grid[(grid >= a - 1e-12) & (grid <= b + 1e-12)]
            r = control.input_output_response(sys_, T, np.repeat(u[:, None], len(T), axis=1), x,
                                              solve_ivp_method=method, solve_ivp_kwargs=dict(rtol=rtol, atol=atol))
            ok &= bool(getattr(r, "success", True))
            y = np.asarray(r.states).T
            parts.append(y if i == 0 else y[1:])
            x = y[-1]
        return np.vstack(parts), counter[0], ok

    return run


def _held_torque(arm, ctrl, t, x):
    u = np.asarray(ctrl(t, x), dtype=float)
    lim = arm.parameters.limits.torque
    return u if lim is None else np.clip(u, -np.asarray(lim), np.asarray(lim))


def ivp_closed(arm, ctrl, grid, method, rtol, atol, rhs_kind="numpy"):
    """One solve_ivp call per sample, torque held over the sample."""
    from scipy.integrate import solve_ivp

    def run(horizon):
        counter = [0]
        rhs = numpy_rhs(arm, counter) if rhs_kind == "numpy" else compiled_rhs(arm, counter)
        T = grid[grid <= horizon + 1e-12]
        X = np.zeros((len(T), 2 * arm.nq))
        x = X[0].copy()
        for k in range(len(T) - 1):
            u = _held_torque(arm, ctrl, T[k], x)
            sol = solve_ivp(rhs, (T[k], T[k + 1]), x, method=method, rtol=rtol, atol=atol, args=(u,))
            if not sol.success:
                return X[:k + 1], counter[0], False
            x = sol.y[:, -1]
            X[k + 1] = x
        return X, counter[0], True

    return run


def pc_closed(arm, ctrl, grid, method, rtol, atol):
    """One input_output_response call per sample, torque held over the sample."""
    import control

    def run(horizon):
        counter = [0]
        sys_ = pc_system(arm, counter)
        T = grid[grid <= horizon + 1e-12]
        X = np.zeros((len(T), 2 * arm.nq))
        x = X[0].copy()
        kw = dict(rtol=rtol, atol=atol)
        for k in range(len(T) - 1):
            u = _held_torque(arm, ctrl, T[k], x)
            r = control.input_output_response(sys_, T[k:k + 2], np.column_stack([u, u]), x,
                                              solve_ivp_method=method, solve_ivp_kwargs=kw)
            x = np.asarray(r.states)[:, -1]
            X[k + 1] = x
        return X, counter[0], True

    return run


def budgeted(run, pilot: float, budget: float) -> dict:
    """Pilot run (also the warm-up), then the full 10 s or the longest NICE horizon predicted to
    fit in ``budget`` seconds."""
    _, t_pilot = wall(lambda: run(pilot))
    per_sim_s = t_pilot / pilot
    horizon = DURATION
    if per_sim_s * DURATION > budget:
        horizon = next((h for h in NICE if h < DURATION and per_sim_s * h <= budget), pilot)
    (X, nfev, ok), t = wall(lambda: run(horizon))
    return {"horizon": horizon, "time": t, "scaled_10s": t * DURATION / horizon, "X": X, "nfev": nfev,
            "ok": ok, "pilot_s": t_pilot, "predicted_10s": per_sim_s * DURATION}


def first_call_section() -> dict:
    """First simulate() call in fresh processes, cold and warm cache."""
    section("First call in a fresh process (10 s open loop; temporary cache directory)")
    fc_costs = first_call_costs()
    rows = []
    for label, text in (("cold", "empty cache: CasADi codegen + cc -O3 + load + run"),
                        ("warm", "engine library on disk: codegen + hash + load + run")):
        r = fc_costs.get(label, {})
        if "error" in r:
            rows.append([label, text, "failed: " + r["error"], "", "", ""])
        else:
            rows.append([label, text, fmt_time(r["first_s"]), fmt_time(r["second_s"]), fmt_time(r["import_s"]),
                         fmt_time(r["arm_s"])])
    print_table(["cache", "first simulate() call includes", "first call", "second call", "import", "Arm()"],
                rows, right={2, 3, 4, 5})
    return fc_costs


def timings_section(c) -> dict:
    """flexcontrol.simulate on the three problems (sets c.fct)."""
    section("flexcontrol.simulate, 10 s simulated")
    runs = {
        "open loop, dop853": (lambda: fc_open(c.arm), TARGET_OPEN),
        "closed loop 1 kHz, dop853": (lambda: fc_closed(c.arm, c.ctrl, "dop853"), TARGET_CLOSED),
        "closed loop 1 kHz, rk4 (4 substeps)": (lambda: fc_closed(c.arm, c.ctrl, "rk4"), TARGET_CLOSED),
    }
    fct = {}
    rows = []
    for name, (fn, target) in runs.items():
        r = timed(fn, c.repeat)
        fct[name] = r
        tr = r["tr"]
        rows.append([name, fmt_time(r["median"]), fmt_time(r["min"]), fmt_time(r["engine_median"]),
                     fmt_time(r["first_in_process"]), str(tr.info["nsteps"]), str(tr.info["nfev"]),
                     f"{tr.success} ({tr.status})", f"<= {fmt_time(target)}: {'yes' if r['median'] <= target else 'NO'}"])
    print_table(["run", "median", "best", "integration", "1st in process", "steps", "f evals", "success",
                 "target"], rows, right={1, 2, 3, 4, 5, 6})
    trc = fct["closed loop 1 kHz, dop853"]["tr"]
    print(f"closed loop at t = 10 s: theta = ({trc.q[-1, 0]:.4f}, {trc.q[-1, 1]:.4f}) rad "
          f"(x_ref (0.5, 0.3)), tip deflections {np.round(c.arm.tip_deflections(trc.q[-1]), 5).tolist()} m")
    c.fct = fct
    return {k: {kk: vv for kk, vv in v.items() if kk != "tr"} | {
        "nsteps": v["tr"].info["nsteps"], "nfev": v["tr"].info["nfev"], "success": bool(v["tr"].success),
        "status": v["tr"].status} for k, v in fct.items()}


def references_section(c) -> list:
    """Reference solutions and their independent checks (sets c.rox, c.rcx and the grids)."""
    section("Reference solutions and their checks (differences on the 1 ms grid)")
    # open loop: DOP853 at rtol 1e-12 with steps <= 0.25 ms (output every 0.25 ms, taken every 4th)
    ref_open = fc_open(c.arm, rtol=REF_RTOL, atol=REF_ATOL, dt=2.5e-4)
    # closed loop: RK4 with 128 steps per 1 ms sample (a different integrator from the one timed)
    ref_closed = fc_closed(c.arm, c.ctrl, "rk4", substeps=128)
    grid_open = np.asarray(c.fct["open loop, dop853"]["tr"].t)
    grid_closed = np.asarray(ref_closed.t)
    assert len(grid_open) == 10001 and len(grid_closed) == 10001
    assert np.allclose(np.asarray(ref_open.t)[::4], grid_open, rtol=0, atol=1e-12)
    rox, rcx = np.asarray(ref_open.x)[::4], np.asarray(ref_closed.x)
    rows = [["open loop", f"REFERENCE: flexcontrol dop853 rtol={REF_RTOL:g}, atol={REF_ATOL:g}, steps <= 0.25 ms",
             "10 s", "", "", str(ref_open.success)]]
    chk = fc_open(c.arm, rtol=1e-13, atol=1e-15, dt=1e-4)
    rows.append(["open loop", "flexcontrol dop853 rtol=1e-13, atol=1e-15, steps <= 0.1 ms", "10 s",
                 *map(fmt_sci, max_err(np.asarray(chk.x)[::10], rox)), str(chk.success)])
    chk = fc_open(c.arm, method="rk4", substeps=128)
    rows.append(["open loop", "flexcontrol rk4, 128 steps per ms", "10 s", *map(fmt_sci, max_err(chk.x, rox)),
                 str(chk.success)])
    h_chk = 1.0 if c.args.quick else DURATION
    (Xs, _, ok), t_s = wall(lambda: ivp_open(c.arm, grid_open, "DOP853", REF_RTOL, REF_ATOL, "compiled")(h_chk))
    rows.append(["open loop", f"scipy DOP853 rtol={REF_RTOL:g}, atol={REF_ATOL:g}, compiled RHS, 3 segments",
                 f"{h_chk:g} s", *map(fmt_sci, max_err(Xs, rox)), str(ok)])
    rows.append(["closed loop", "REFERENCE: flexcontrol rk4, 128 steps per 1 ms sample", "10 s", "", "",
                 str(ref_closed.success)])
    chk = fc_closed(c.arm, c.ctrl, "dop853", rtol=1e-13, atol=1e-15)
    rows.append(["closed loop", "flexcontrol dop853 rtol=1e-13, atol=1e-15", "10 s", *map(fmt_sci, max_err(chk.x, rcx)),
                 str(chk.success)])
    h_chk = 0.2 if c.args.quick else 2.0
    (Xs, _, ok), t_s = wall(lambda: ivp_closed(c.arm, c.ctrl, grid_closed, "DOP853", REF_RTOL, REF_ATOL, "compiled")(h_chk))
    rows.append(["closed loop", f"scipy DOP853 rtol={REF_RTOL:g} per sample, compiled RHS", f"{h_chk:g} s",
                 *map(fmt_sci, max_err(Xs, rcx)), str(ok)])
    print_table(["problem", "solution", "horizon", "max|dq|", "max|dqd|", "success"], rows, right={2, 3, 4})
    print("max|dq|: largest abs difference over the six coordinates (rad, m); max|dqd|: over their rates "
          "(rad/s, m/s)")
    c.rox, c.rcx, c.grid_open, c.grid_closed = rox, rcx, grid_open, grid_closed
    return [dict(zip(["problem", "solution", "horizon", "max_dq", "max_dqd", "success"], r)) for r in rows]


class FcTimes:
    """flexcontrol median times per problem and horizon (the 10 s ones from the timings)."""

    def __init__(self, c):
        self.c, self.cache = c, {}

    def __call__(self, kind: str, horizon: float) -> float:
        c, key = self.c, (kind, horizon)
        if key not in self.cache:
            if horizon == DURATION:
                self.cache[key] = c.fct[kind]["median"]
            elif kind.startswith("open"):
                self.cache[key] = timed(lambda: fc_open(c.arm, duration=horizon), c.repeat)["median"]
            else:
                meth = "rk4" if "rk4" in kind else "dop853"
                self.cache[key] = timed(lambda: fc_closed(c.arm, c.ctrl, meth, duration=horizon), c.repeat)["median"]
        return self.cache[key]


def open_baselines(c) -> list:
    """Open-loop baselines beside flexcontrol on the same horizon."""
    section("Open loop: baselines vs flexcontrol (ratio = baseline time / flexcontrol time, same horizon)")
    base_open = [
        ("solve_ivp RK45, numpy RHS, 3 segments", ivp_open(c.arm, c.grid_open, "RK45", RTOL, ATOL)),
        ("solve_ivp DOP853, numpy RHS, 3 segments", ivp_open(c.arm, c.grid_open, "DOP853", RTOL, ATOL)),
        ("python-control RK45, u on 1 ms grid", pc_open(c.arm, c.grid_open, "RK45", RTOL, ATOL)),
        ("python-control DOP853, u on 1 ms grid", pc_open(c.arm, c.grid_open, "DOP853", RTOL, ATOL)),
        ("python-control RK45, 3 segments", pc_open_segments(c.arm, c.grid_open, "RK45", RTOL, ATOL)),
        ("python-control DOP853, 3 segments", pc_open_segments(c.arm, c.grid_open, "DOP853", RTOL, ATOL)),
        ("(extra) solve_ivp DOP853, compiled RHS", ivp_open(c.arm, c.grid_open, "DOP853", RTOL, ATOL, "compiled")),
    ]
    kind = "open loop, dop853"
    tr = c.fct[kind]["tr"]
    rows = [["flexcontrol simulate dop853 (rtol 1e-8)", "10 s", fmt_time(c.fct[kind]["median"]), "", "1", str(tr.info["nfev"]),
             *map(fmt_sci, max_err(tr.x, c.rox)), "True"]]
    res_open = []
    for name, run in base_open:
        r = budgeted(run, c.pilot_open, c.budget)
        ratio = r["time"] / c.fc_time(kind, r["horizon"])
        scaled = r["horizon"] != DURATION
        eq, eqd = max_err(r["X"], c.rox)
        rows.append([name, f"{r['horizon']:g} s", fmt_time(r["time"]), fmt_time(r["scaled_10s"]) + (" *" if scaled else ""),
                     f"{ratio:.0f}", str(r["nfev"]), fmt_sci(eq), fmt_sci(eqd), str(r["ok"])])
        res_open.append({"baseline": name, **{k: v for k, v in r.items() if k != "X"}, "ratio": ratio,
                         "max_dq": eq, "max_dqd": eqd})
    print_table(["solution", "horizon", "time", "time for 10 s", "ratio", "f evals", "max|dq|", "max|dqd|", "ok"],
                rows, right={1, 2, 3, 4, 5, 6, 7})
    return res_open


def closed_baselines(c) -> list:
    """Closed-loop baselines beside flexcontrol on the same horizon."""
    section("Closed loop 1 kHz: baselines vs flexcontrol (ratio = baseline time / flexcontrol time, same horizon)")
    base_closed = [
        ("solve_ivp RK45 per sample, numpy RHS", ivp_closed(c.arm, c.ctrl, c.grid_closed, "RK45", RTOL, ATOL)),
        ("solve_ivp DOP853 per sample, numpy RHS", ivp_closed(c.arm, c.ctrl, c.grid_closed, "DOP853", RTOL, ATOL)),
        ("python-control RK45 per sample", pc_closed(c.arm, c.ctrl, c.grid_closed, "RK45", RTOL, ATOL)),
        ("(extra) solve_ivp DOP853/sample, compiled RHS",
         ivp_closed(c.arm, c.ctrl, c.grid_closed, "DOP853", RTOL, ATOL, "compiled")),
    ]
    kd, kr = "closed loop 1 kHz, dop853", "closed loop 1 kHz, rk4 (4 substeps)"
    rows = []
    for k in (kd, kr):
        tr = c.fct[k]["tr"]
        rows.append([f"flexcontrol simulate {k.split(', ')[1]}", "10 s", fmt_time(c.fct[k]["median"]), "",
                     f"{c.fct[k]['median'] / c.fct[kd]['median']:.2f}", f"{c.fct[k]['median'] / c.fct[kr]['median']:.2f}",
                     str(tr.info["nfev"]), *map(fmt_sci, max_err(tr.x, c.rcx)), str(tr.success)])
    res_closed = []
    for name, run in base_closed:
        r = budgeted(run, c.pilot_closed, c.budget)
        rd = r["time"] / c.fc_time(kd, r["horizon"])
        rr = r["time"] / c.fc_time(kr, r["horizon"])
        scaled = r["horizon"] != DURATION
        eq, eqd = max_err(r["X"], c.rcx)
        rows.append([name, f"{r['horizon']:g} s", fmt_time(r["time"]), fmt_time(r["scaled_10s"]) + (" *" if scaled else ""),
                     f"{rd:.0f}", f"{rr:.0f}", str(r["nfev"]), fmt_sci(eq), fmt_sci(eqd), str(r["ok"])])
        res_closed.append({"baseline": name, **{k: v for k, v in r.items() if k != "X"}, "ratio_vs_dop853": rd,
                           "ratio_vs_rk4": rr, "max_dq": eq, "max_dqd": eqd})
    print_table(["solution", "horizon", "time", "time for 10 s", "ratio/dop853", "ratio/rk4", "f evals", "max|dq|",
                 "max|dqd|", "ok"], rows, right={1, 2, 3, 4, 5, 6, 7, 8})
    return res_closed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="baselines over shortened horizons, few repeats")
    ap.add_argument("--repeat", type=int, default=None, help="timed flexcontrol runs (default 15, quick 5)")
    ap.add_argument("--budget", type=float, default=None,
                    help="seconds allowed per baseline run before its horizon is shortened (default 60, quick 0.8)")
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    args = ap.parse_args(argv)
    repeat = args.repeat or (5 if args.quick else 15)
    budget = args.budget or (0.8 if args.quick else 60.0)
    pilot_open, pilot_closed = (0.1, 0.02) if args.quick else (0.5, 0.1)

    from flexcontrol import Arm, LinearStateFeedback

    monitor = CpuMonitor()
    info = machine_info()
    mode = "quick" if args.quick else "full"
    print_header("flexcontrol benchmark: simulation", info, mode)
    arm = Arm.from_preset()
    ctrl = LinearStateFeedback(pd_gain(), x_ref=X_REF)
    print(f"model: {arm!r};  open loop: torque={SPEC!r}, {DURATION:g} s, rtol={RTOL:g}, atol={ATOL:g};  "
          f"closed loop: joint PD K[0,0]=K[1,1]=1, K[0,6]=K[1,7]=0.05, x_ref=(0.5, 0.3, 0...), {RATE:g} Hz")
    print(f"flexcontrol figures: median of {repeat} runs after one warm-up; baselines: one run each "
          f"(after a pilot run), budget {budget:g} s per run")
    results: dict = {"machine": info, "mode": mode, "repeat": repeat, "budget_s": budget}
    c = SimpleNamespace(arm=arm, ctrl=ctrl, repeat=repeat, budget=budget, args=args, pilot_open=pilot_open,
                        pilot_closed=pilot_closed)
    c.fc_time = FcTimes(c)
    results["first_call"] = first_call_section()
    results["flexcontrol"] = timings_section(c)
    results["plant_targets"] = plant_targets(repeat)
    results["reference_checks"] = references_section(c)
    res_open, res_closed = open_baselines(c), closed_baselines(c)
    results["baselines_open"], results["baselines_closed"] = res_open, res_closed
    if any(r["horizon"] != DURATION for r in res_open + res_closed):
        print("\n* baseline run over a shortened horizon (predicted > budget): 'time for 10 s' is scaled linearly;\n"
              "  its ratio and errors are against flexcontrol / the reference over the same shortened horizon.")
    results["flexcontrol_same_horizon"] = {f"{k[0]} @ {k[1]:g} s": v for k, v in c.fc_time.cache.items()}
    print_footer(results, monitor)
    write_json(args.json, results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
