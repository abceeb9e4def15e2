"""Benchmark: MPC of the benchmark arm, flexcontrol (OSQP / CasADi) against do-mpc (IPOPT).

Problem: rest-to-rest joint manoeuvre theta (0, 0) -> (0.5, 0.5) rad of the De Luca-Siciliano
arm, torque limits |u| <= (0.3, 0.15) N m (they bind for most of the transfer), controller at
``--rate`` Hz, the same OCP (:class:`flexcontrol.mpc.problem.MPCProblem`) for every solver. Closed loop
on the nonlinear simulator (dop853, rtol 1e-8).

Controllers: LinearMPC (horizon 50) in both QP formulations (condensed: the 2N torques only,
on DAQP and on OSQP; sparse: states and torques, OSQP), NonlinearMPC RTI (one Gauss-Newton QP
per sample, prepared between samples; the feedback phase is timed separately), NonlinearMPC
IPOPT (converged reference) and, if importable, do-mpc with the same
stage, terminal and torque-rate costs, the same RK4 discretisation (as a discrete model) and
IPOPT. Printed: closed-loop cost (the OCP's stage cost summed over the run), largest
constraint violations, median and 99th-percentile wall time per controller step, median and
largest solver iterations, and the step-time ratio to do-mpc.

Other processes may share the machine: the LinearMPC runs are repeated (``--repeat``, default 3)
and the best of the repeats' medians and 99th percentiles is printed.

Usage::

    python benchmarks/bench_mpc.py            # full run (several minutes: IPOPT and do-mpc)
    python benchmarks/bench_mpc.py --quick    # short horizons and run, < 30 s
    python benchmarks/bench_mpc.py --defaults # build() defaults over horizons and rates (~2 min)

``--defaults``: the controllers of :func:`flexcontrol.mpc.build` with their defaults (the default
DLQR's weights, its set-point transition, the deflection bound) on the command line's default
manoeuvre and plant (``exact:3``, 3 s), for horizons 10-50 at 100 Hz and rates 50-200 Hz at
N = 20, unlimited and with ``|u| <= (1, 0.5)`` N m: final joint error at 3 s, peak torques,
fallbacks and step times, with the default LQR (1 kHz) on the same run as the baseline.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _util import fmt_time, machine_info, print_header, print_table, section, write_json  # noqa: E402

from flexcontrol import Arm, simulate  # noqa: E402
from flexcontrol.mpc.metrics import closed_loop_cost, constraint_violation  # noqa: E402
from flexcontrol.mpc.problem import MPCConstraints, MPCProblem  # noqa: E402
from flexcontrol.mpc.linear import LinearMPC, rk4_step_function  # noqa: E402
from flexcontrol.mpc.nonlinear import NonlinearMPC  # noqa: E402

LIMIT = (0.3, 0.15)
TARGET = (0.5, 0.5)


class DoMPCController:
    """do-mpc (IPOPT) on the same OCP, in the simulator's controller convention."""

    def __init__(self, ocp: MPCProblem, rk4_steps: int = 1):
        import casadi as ca
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc

        self.ocp = ocp
        arm, nx, nq = ocp.arm, ocp.nx, ocp.arm.nq
        F = rk4_step_function(arm, ocp.dt, rk4_steps, jacobians=False)
        model = do_mpc.model.Model("discrete")
        x = model.set_variable("_x", "x", shape=(nx, 1))
        up = model.set_variable("_x", "u_prev", shape=(2, 1))
        u = model.set_variable("_u", "u", shape=(2, 1))
        model.set_rhs("x", F(x, u))
        model.set_rhs("u_prev", u)
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = ocp.horizon
        mpc.settings.t_step = ocp.dt
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-8}
        xr = ca.DM(ocp.x_ref[-1])
        W = ca.DM(ocp.cost_weight)
        tip = arm.casadi_function("tip_position")

        def z(v):
            y = v[:2] if ocp.output == "joints" else tip(v[:nq])
            return ca.vertcat(y, v[2:])

        e = z(x) - z(xr)
        Sd = ocp.weights.torque_rate / ocp.dt
        R = ocp.weights.torque * ocp.dt
        du = u - up
        lterm = ocp.dt * ca.bilin(W, e, e) + ca.bilin(ca.DM(R), u, u) + ca.bilin(ca.DM(Sd), du, du)
        eN = x - xr
        mterm = ca.bilin(ca.DM(ocp.terminal), eN, eN)
        # do-mpc adds lterm over k = 0..N-1 and mterm at N, and the torque cost via set_rterm only
        # as a rate penalty: both torque terms are in lterm here (on u and on u - u_prev).
        mpc.set_objective(lterm=lterm, mterm=mterm)
        mpc.bounds["lower", "_u", "u"] = -np.asarray(LIMIT)
        mpc.bounds["upper", "_u", "u"] = np.asarray(LIMIT)
        with contextlib.redirect_stdout(io.StringIO()):
            mpc.setup()
        self.mpc = mpc
        self.stats = []

    def reset(self):
        self.stats = []
        self._first = True
        self._u_prev = np.zeros(2)

    def __call__(self, t, x):
        t0 = time.perf_counter()
        s = np.concatenate([np.asarray(x, float), self._u_prev])[:, None]
        if self._first:
            self.mpc.x0 = s
            self.mpc.set_initial_guess()
            self._first = False
        with contextlib.redirect_stdout(io.StringIO()):
            u = np.asarray(self.mpc.make_step(s)).ravel()
        u = np.clip(u, -np.asarray(LIMIT), LIMIT)
        self._u_prev = u.copy()
        self.stats.append(time.perf_counter() - t0)
        return u


def run(ctrl, arm, rate, duration, limit=LIMIT):
    tr = simulate(arm, np.zeros(6), duration=duration, controller=ctrl, rate=rate,
                  torque_limit=False if limit is None else limit)
    if isinstance(ctrl, DoMPCController):
        return tr, np.asarray(ctrl.stats), np.asarray(ctrl.stats), 0, np.zeros(0, int)
    st = ctrl.statistics()
    return (tr, np.asarray(st.solve_time), np.asarray(st.feedback_time), int(st.summary()["fallbacks"]),
            np.asarray(st.iterations))


def generated_c(arm, ocp, rate, duration):
    """Step time of the generated C code of the condensed LinearMPC (OSQP, fixed rho) beside the
    Python controller it was generated from, same closed loop; largest torque difference."""
    import ctypes
    import glob
    import shutil
    import subprocess
    import tempfile

    from flexcontrol.mpc.codegen import export_lmpc, exportable_lmpc

    section("generated C code (LinearMPC condensed, OSQP embedded, fixed rho)")
    if shutil.which("cc") is None:
        print("no C compiler (cc): skipped")
        return None
    py = exportable_lmpc(ocp)
    d = tempfile.mkdtemp()
    export_lmpc(py, d)
    srcs = glob.glob(d + "/src/*.c") + [d + "/fc_workspace.c", d + "/fc_mpc.c"]
    subprocess.run(["cc", "-O2", "-std=c99", "-fPIC", "-shared", "-I" + d, "-I" + d + "/inc/public",
                    "-I" + d + "/inc/private", *srcs, "-o", d + "/libfcmpc.so", "-lm"], check=True)
    lib = ctypes.CDLL(d + "/libfcmpc.so")
    P = ctypes.POINTER(ctypes.c_double)
    lib.fc_mpc_step.argtypes = [P, P, P]
    xr = np.ascontiguousarray(ocp.x_ref[-1])
    times = []

    class CStep:
        def reset(self):
            lib.fc_mpc_reset()
            times.clear()

        def __call__(self, t, x):
            x = np.ascontiguousarray(x, dtype=float)
            u = np.zeros(2)
            t0 = time.perf_counter()
            lib.fc_mpc_step(x.ctypes.data_as(P), xr.ctypes.data_as(P), u.ctypes.data_as(P))
            times.append(time.perf_counter() - t0)
            return u

    tr_c = simulate(arm, np.zeros(6), duration=duration, controller=CStep(), rate=rate, torque_limit=LIMIT)
    tr_p, st_p, _, _, _ = run(py, arm, rate, duration)
    st_c = np.asarray(times)
    du = float(np.max(np.abs(tr_c.u - tr_p.u)))
    print_table(["controller", "N", "median step", "p99 step", "max |u_C - u_Python| (N m)"],
                [["generated C", ocp.horizon, fmt_time(float(np.median(st_c))), fmt_time(float(np.percentile(st_c, 99))),
                  f"{du:.1e}"],
                 ["Python (same OSQP settings)", ocp.horizon, fmt_time(float(np.median(st_p))),
                  fmt_time(float(np.percentile(st_p, 99))), "-"]])
    return {"median": float(np.median(st_c)), "p99": float(np.percentile(st_c, 99)), "python_median": float(np.median(st_p)),
            "max_du": du}


def defaults_sweep(quick: bool = False) -> int:
    """The ``--defaults`` table (see the module docstring)."""
    from flexcontrol.design.lqr import design_lqr
    from flexcontrol.model import plant_from_spec
    from flexcontrol.mpc import build

    arm = Arm.from_preset()
    plant = plant_from_spec(arm, "exact:3")
    print_header("MPC defaults: theta (0, 0) -> (0.5, 0.5) rad on exact:3, 3 s", machine_info(),
                 "quick" if quick else "full")
    cases = [(n, 100.0) for n in ((10, 20) if quick else (10, 20, 30, 50))]
    cases += [(20, r) for r in ((50.0,) if quick else (50.0, 200.0))]
    rows = []

    def row(name, n, rate, lim, ctrl, stats):
        t0 = time.perf_counter()
        tr = simulate(plant, np.zeros(plant.nq), duration=3.0, controller=ctrl)
        wall = time.perf_counter() - t0
        err = float(np.max(np.abs(tr.q[-1, :2] - TARGET)))
        umax = np.max(np.abs(tr.u), axis=0)
        if stats:
            st = ctrl.statistics()
            step = np.asarray(st.solve_time)
            fb = int(st.summary()["fallbacks"])
            t_med, t_99 = fmt_time(float(np.median(step))), fmt_time(float(np.percentile(step, 99)))
        else:
            fb, t_med, t_99 = 0, "-", "-"
        rows.append([name, n, f"{rate:g}", "none" if lim is None else f"{lim[0]:g}, {lim[1]:g}", tr.status,
                     f"{err:.2g}", f"{umax[0]:.3f}, {umax[1]:.3f}", fb, t_med, t_99, f"{wall:.1f} s"])

    for lim in (None, (1.0, 0.5)):
        d = design_lqr(arm, theta_ref=TARGET)
        d = d if lim is None else types_ns(d, lim)
        row("LQR (baseline)", "-", d.rate, lim, d, False)
        for kind in ("lmpc", "nmpc-rti"):
            for n, rate in cases:
                row(kind, n, rate, lim, build(kind, arm, target=TARGET, horizon=n, rate=rate, torque_limit=lim), True)
    print_table(["controller", "N", "rate (Hz)", "|u| limit (N m)", "status", "err at 3 s (rad)", "peak |u| (N m)",
                 "fallbacks", "median step", "p99 step", "run wall"], rows)
    print("err: max_i |theta_i - 0.5| at t = 3 s (target < 0.01 rad)")
    return 0


def types_ns(design, lim):
    """``design`` seen by the simulator with the torque limit ``lim`` (N m)."""
    import types

    return types.SimpleNamespace(controller=design.controller, rate=design.rate, sensor=design.sensor,
                                 arm=design.arm, torque_limit=lim)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short run (< 30 s)")
    ap.add_argument("--rate", type=float, default=100.0, help="controller rate, Hz")
    ap.add_argument("--json", default=None, help="write results to this file")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each LinearMPC (best median and p99 kept)")
    ap.add_argument("--defaults", action="store_true", help="sweep the build() defaults over horizons and rates")
    args = ap.parse_args(argv)
    quick = args.quick
    if args.defaults:
        return defaults_sweep(quick)
    rate = args.rate
    arm = Arm.from_preset()
    print_header("MPC benchmark: theta (0, 0) -> (0.5, 0.5) rad, |u| <= (0.3, 0.15) N m", machine_info(),
                 "quick" if quick else "full")
    n_lin = 50
    n_nl = 20
    duration = 1.0 if quick else 3.0
    # torque limits only (no deflection bounds): the OCP that do-mpc solves too
    cons = MPCConstraints(torque=LIMIT, modal_deflection=None)
    ocp_lin = MPCProblem.create(arm, target=TARGET, horizon=n_lin, rate=rate, constraints=cons)
    ocp_nl = MPCProblem.create(arm, target=TARGET, horizon=n_nl, rate=rate, constraints=cons)
    rows, results = [], {}

    def add(name, ocp, make, repeat=1, limit=LIMIT, dur=None):
        meds, p99s, fmeds, fp99s = [], [], [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            ctrl = make()
            build = time.perf_counter() - t0
            tr, st, ft, fb, its = run(ctrl, arm, rate, dur or duration, limit)
            meds.append(float(np.median(st)))
            p99s.append(float(np.percentile(st, 99)))
            fmeds.append(float(np.median(ft)))
            fp99s.append(float(np.percentile(ft, 99)))
        viol = constraint_violation(ocp, tr)
        cost = closed_loop_cost(ocp, tr)
        results[name] = dict(cost=cost, median=min(meds), p99=min(p99s), medians=meds, p99s=p99s, repeats=repeat,
                             feedback_median=min(fmeds), feedback_p99=min(fp99s),
                             build=build, violation_torque=viol["torque"], fallbacks=fb, N=ocp.horizon,
                             iterations_median=float(np.median(its)) if its.size else math.nan,
                             iterations_max=int(np.max(its)) if its.size else -1,
                             final_error=float(np.max(np.abs(tr.q[-1, :2] - TARGET))))
        r = results[name]
        it = f"{r['iterations_median']:.0f} / {r['iterations_max']}" if its.size else "-"
        rows.append([name, ocp.horizon, f"{cost:.5g}", f"{viol['torque']:.1e}", fb, fmt_time(r["median"]),
                     fmt_time(r["p99"]), fmt_time(r["feedback_median"]), fmt_time(r["feedback_p99"]), it, repeat,
                     fmt_time(build), f"{r['final_error']:.3g}"])

    section(f"closed loop, {duration:g} s at {rate:g} Hz")
    rep = max(1, args.repeat)
    add("LinearMPC condensed", ocp_lin, lambda: LinearMPC(ocp_lin, formulation="condensed"), rep)
    add("LinearMPC condensed (OSQP)", ocp_lin, lambda: LinearMPC(ocp_lin, formulation="condensed",
                                                                  qp_solver="osqp"), rep)
    add("LinearMPC sparse", ocp_lin, lambda: LinearMPC(ocp_lin, formulation="sparse"), rep)
    add("NMPC-RTI", ocp_nl, lambda: NonlinearMPC(ocp_nl, mode="rti"), rep)
    add("NMPC (IPOPT)", ocp_nl, lambda: NonlinearMPC(ocp_nl, mode="ipopt"))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc  # noqa: F401
        have_dompc = True
    except ImportError:
        have_dompc = False
        print("do-mpc not importable: its row is skipped (pip install do-mpc)")
    if have_dompc:
        add("do-mpc (IPOPT)", ocp_nl, lambda: DoMPCController(ocp_nl))
    # the default OCP: deflection bounds on, no torque limit (the command line's default manoeuvre)
    ocp_dl = MPCProblem.create(arm, target=TARGET, horizon=n_lin, rate=rate, constraints=MPCConstraints(torque=None))
    ocp_dn = MPCProblem.create(arm, target=TARGET, horizon=n_nl, rate=rate, constraints=MPCConstraints(torque=None))
    add("default OCP: LinearMPC condensed", ocp_dl, lambda: LinearMPC(ocp_dl), rep, limit=None)
    add("default OCP: NMPC-RTI", ocp_dn, lambda: NonlinearMPC(ocp_dn, mode="rti"), rep, limit=None)
    print_table(["controller", "N", "cost", "max u viol (N m)", "fallbacks", "median step", "p99 step",
                 "median feedback", "p99 feedback", "iters med / max", "runs", "build", "final |err| (rad)"], rows)
    print(f"median and p99 step: best of {rep} runs for the LinearMPC rows (other processes may share the "
          "machine), one run otherwise")
    section("targets")
    lin, sp = results["LinearMPC condensed"], results["LinearMPC sparse"]
    rti, ip = results["NMPC-RTI"], results["NMPC (IPOPT)"]
    drti = results["default OCP: NMPC-RTI"]
    period = 1.0 / rate
    worst = max(r["p99"] for k, r in results.items() if "IPOPT" not in k)
    lines = [
        ("LinearMPC N=50 median <= 1 ms (condensed)", fmt_time(lin["median"]), lin["median"] <= 1e-3),
        ("LinearMPC N=50 p99 <= 3 ms (condensed)", fmt_time(lin["p99"]), lin["p99"] <= 3e-3),
        ("LinearMPC N=50 median <= 1 ms (sparse)", fmt_time(sp["median"]), sp["median"] <= 1e-3),
        ("LinearMPC N=50 p99 <= 3 ms (sparse)", fmt_time(sp["p99"]), sp["p99"] <= 3e-3),
        ("condensed vs sparse median step", f"{sp['median'] / lin['median']:.2f}x faster", None),
        ("condensed vs sparse closed-loop cost", f"{100 * (lin['cost'] / sp['cost'] - 1):+.3f} %", None),
        ("NMPC-RTI N=20 feedback median <= 0.5 ms", fmt_time(rti["feedback_median"]), rti["feedback_median"] <= 5e-4),
        ("NMPC-RTI N=20 step median <= 2 ms", fmt_time(rti["median"]), rti["median"] <= 2e-3),
        ("NMPC-RTI N=20 step p99 <= 4 ms", fmt_time(rti["p99"]), rti["p99"] <= 4e-3),
        ("default OCP: NMPC-RTI feedback median <= 0.5 ms", fmt_time(drti["feedback_median"]),
         drti["feedback_median"] <= 5e-4),
        ("default OCP: NMPC-RTI step median <= 2 ms", fmt_time(drti["median"]), drti["median"] <= 2e-3),
        ("default OCP: NMPC-RTI step p99 <= 4 ms", fmt_time(drti["p99"]), drti["p99"] <= 4e-3),
        ("largest p99 step (all but IPOPT) < sample period", fmt_time(worst), worst < period),
        ("NMPC-RTI cost within 2 % of IPOPT", f"{100 * (rti['cost'] / ip['cost'] - 1):+.3f} %",
         abs(rti["cost"] / ip["cost"] - 1) <= 0.02),
    ]
    if have_dompc:
        dm = results["do-mpc (IPOPT)"]
        lines.append(("RTI >= 10x faster per step than do-mpc", f"{dm['median'] / rti['median']:.1f}x",
                      dm["median"] / rti["median"] >= 10))
        lines.append(("  at equal closed-loop cost (+-1 %)", f"{100 * (rti['cost'] / dm['cost'] - 1):+.3f} %",
                      abs(rti["cost"] / dm["cost"] - 1) <= 0.01))
        lines.append(("IPOPT NMPC vs do-mpc cost (same OCP)", f"{100 * (ip['cost'] / dm['cost'] - 1):+.3f} %", None))
        lines.append(("IPOPT NMPC vs do-mpc step time", f"{dm['median'] / ip['median']:.2f}x", None))
        for nm, r in (("condensed", lin), ("sparse", sp)):
            lines.append((f"LinearMPC {nm} (N={r['N']}) vs do-mpc (N={dm['N']}) step time",
                          f"{dm['median'] / r['median']:.1f}x faster", None))
    print_table(["check", "measured", "met"], [[a, b, "-" if c is None else ("yes" if c else "NO")] for a, b, c in lines])
    results["generated C"] = generated_c(arm, ocp_lin, rate, duration)
    write_json(args.json, {"rate": rate, "duration": duration, "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
