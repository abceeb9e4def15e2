"""Benchmark: step times of the nonlinear MPC's real-time iteration, generated C against Python.

Problem: the default RTI controller (``flexcontrol.build_controller("nmpc-rti", arm,
target=(0.5, 0.5))``: horizon ``--horizon`` (default 30), 100 Hz, the default weights,
set-point transition and soft deflection bounds, DAQP) on the preset arm, 3 s closed loop from
rest on the design model.

* C: ``flexcontrol export mpc nmpc-rti``'s project built with its Makefile (``-O3``, the
  generated model ``-O3``), its ``mpc_loop`` (plant: the generated explicit model, RK4), which
  times each phase with ``clock_gettime``;
* Python: the same controller on :func:`flexcontrol.simulate` (the design model, dop853), timed
  with ``time.perf_counter`` by the controller itself (``statistics()``: ``feedback_time`` from
  the state in to the torque out, ``solve_time`` the whole call; preparation = the difference).

The linear MPC on the same arm and target (``flexcontrol export mpc lmpc``'s controller:
``build("lmpc", ..., horizon=20, torque_limit=(0.3, 0.15), transition=None)``, OSQP with fixed rho):

* lmpc C: the exported project's ``mpc_loop`` (10 s, its default; ``clock_gettime`` around
  ``fc_mpc_step``);
* lmpc Python: the same LinearMPC on :func:`flexcontrol.simulate`, 10 s (its ``solve_time``);
* do-mpc: do-mpc 5 (IPOPT, tolerance 1e-8) on the linear MPC's OCP (``bench_mpc.DoMPCController``:
  the same stage, terminal and torque costs, horizon, torque limits, the RK4 discretisation of
  the nonlinear model; without the soft deflection bounds), 1 s (IPOPT takes 0.2 s per step).
  If do-mpc is not importable its row says so.

Printed: median, 99th percentile and largest step time (microseconds) of the feedback and
preparation phases and of the whole step, and the fallback counts. ``--load`` runs a busy loop
on another core during the timed runs (a loaded two-core machine).

Usage::

    python benchmarks/bench_rti_c.py                 # ~3 min (the RTI project's build and do-mpc dominate)
    python benchmarks/bench_rti_c.py --load          # the same with the other core busy
    python benchmarks/bench_rti_c.py --build-dir D   # reuse (or keep) the C project in D
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _util import CpuMonitor, machine_info, print_footer, print_header, section  # noqa: E402

import flexcontrol as fc  # noqa: E402
from flexcontrol.mpc.codegen_rti import export_rti  # noqa: E402

TARGET = (0.5, 0.5)
DURATION = 3.0
# the linear MPC's torque limits bind for most of the transfer (bench_mpc's problem); with (1, 0.5) N m
# do-mpc, without the deflection bounds, drives IPOPT into NaN Jacobians and steps of 90 s
LMPC_HORIZON, LMPC_LIMIT, LMPC_DURATION, DOMPC_DURATION = 20, (0.3, 0.15), 10.0, 1.0


@contextlib.contextmanager
def busy_core(enabled: bool):
    """A process spinning on one core while the block runs (ended by its own id afterwards)."""
    if not enabled:
        yield
        return
    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        yield
    finally:
        proc.kill()
        proc.wait()


def build_c(ctrl, where: Path) -> Path:
    if not (where / "mpc_loop").exists():
        export_rti(ctrl.design, where)
        subprocess.run(["make", "-s", "-j2", "-C", str(where)], check=True)
        ctrl.design.reset()
    return where


def run_c(where: Path) -> dict:
    out = subprocess.run([str(where / "mpc_loop"), str(DURATION)], capture_output=True, text=True,
                         check=True, timeout=600).stdout
    rows = {}
    for name in ("feedback", "preparation", "step"):
        m = re.search(rf"^{name}: median ([0-9.]+) us, p99 ([0-9.]+) us, max ([0-9.]+) us", out, re.M)
        rows[name] = tuple(float(v) for v in m.groups())
    rows["fallbacks"] = int(re.search(r"fallbacks: (\d+)", out).group(1))
    rows["final_error"] = float(re.search(r"final joint error ([0-9.eE+-]+)", out).group(1))
    return rows


def _dist(v_s) -> tuple:
    v = np.asarray(v_s, float) * 1e6
    return float(np.median(v)), float(np.percentile(v, 99)), float(np.max(v))


def run_python(arm) -> dict:
    ctrl = fc.build_controller("nmpc-rti", arm, target=TARGET, horizon=HORIZON)
    tr = fc.simulate(arm, np.zeros(arm.nq), duration=DURATION, controller=ctrl)
    st = ctrl.design.statistics()
    fb, whole = np.asarray(st.feedback_time), np.asarray(st.solve_time)
    err = float(np.max(np.abs(np.asarray(tr.q)[-1, :2] - np.asarray(TARGET))))
    return {"feedback": _dist(fb), "preparation": _dist(whole - fb), "step": _dist(whole),
            "fallbacks": int(np.sum(st.fallback)), "final_error": err}


def lmpc_problem(arm):
    from flexcontrol.mpc.factory import build

    return build("lmpc", arm, target=TARGET, horizon=LMPC_HORIZON, torque_limit=LMPC_LIMIT, transition=None).problem


def build_lmpc_c(arm, where: Path) -> Path:
    from flexcontrol.mpc.codegen import export_lmpc, exportable_lmpc

    if not (where / "mpc_loop").exists():
        export_lmpc(exportable_lmpc(lmpc_problem(arm)), where)
        subprocess.run(["make", "-s", "-j2", "-C", str(where)], check=True)
    return where


def run_lmpc_c(where: Path) -> dict:
    out = subprocess.run([str(where / "mpc_loop"), str(LMPC_DURATION)], capture_output=True, text=True,
                         check=True, timeout=600).stdout
    m = re.search(r"^step: median ([0-9.]+) us, p99 ([0-9.]+) us, max ([0-9.]+) us", out, re.M)
    return {"step": tuple(float(v) for v in m.groups()), "fallbacks": int(re.search(r"fallbacks: (\d+)", out).group(1)),
            "final_error": float(re.search(r"final joint error ([0-9.eE+-]+)", out).group(1)), "duration": LMPC_DURATION}


def _final_error(tr) -> float:
    return float(np.max(np.abs(np.asarray(tr.q)[-1, :2] - np.asarray(TARGET))))


def run_lmpc_python(arm) -> dict:
    from flexcontrol.mpc.codegen import exportable_lmpc

    mpc = exportable_lmpc(lmpc_problem(arm))
    tr = fc.simulate(arm, np.zeros(arm.nq), duration=LMPC_DURATION, controller=mpc, torque_limit=False)
    st = mpc.statistics()
    return {"step": _dist(st.solve_time), "fallbacks": int(np.sum(st.fallback)), "final_error": _final_error(tr),
            "duration": LMPC_DURATION}


def run_dompc(arm) -> dict | str:
    """do-mpc on the linear MPC's OCP, or why it cannot run."""
    try:
        import bench_mpc
        import do_mpc  # noqa: F401
    except ImportError as err:
        return f"do-mpc not importable ({err}): no do-mpc row (pip install do-mpc)"
    bench_mpc.LIMIT = LMPC_LIMIT            # DoMPCController's torque bounds
    ctrl = bench_mpc.DoMPCController(lmpc_problem(arm))
    tr = fc.simulate(arm, np.zeros(arm.nq), duration=DOMPC_DURATION, controller=ctrl, rate=100.0,
                     torque_limit=LMPC_LIMIT)
    return {"step": _dist(ctrl.stats), "fallbacks": 0, "final_error": _final_error(tr), "duration": DOMPC_DURATION}


def lmpc_table(results: dict) -> None:
    print(f"{'path':<14}{'median us':>11}{'p99 us':>11}{'max us':>11}  fallbacks  final joint error")
    for path, r in results.items():
        if isinstance(r, str):
            print(f"{path:<14}{r}")
            continue
        med, p99, mx = r["step"]
        print(f"{path:<14}{med:>11.1f}{p99:>11.1f}{mx:>11.1f}  {r['fallbacks']:>9}  {r['final_error']:.2e} rad "
              f"at {r['duration']:g} s")


def table(results: dict) -> None:
    print(f"{'path':<8}{'phase':<13}{'median us':>11}{'p99 us':>11}{'max us':>11}")
    for path, r in results.items():
        for phase in ("feedback", "preparation", "step"):
            med, p99, mx = r[phase]
            print(f"{path:<8}{phase:<13}{med:>11.1f}{p99:>11.1f}{mx:>11.1f}")
    for path, r in results.items():
        print(f"{path}: {r['fallbacks']} fallbacks, final joint error {r['final_error']:.2e} rad at {DURATION:g} s")
    c, p = results["C"], results["Python"]
    print(f"C / Python: feedback median {c['feedback'][0] / p['feedback'][0]:.3f}, "
          f"whole step median {c['step'][0] / p['step'][0]:.3f}")


def main(argv=None) -> int:
    global HORIZON
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon", type=int, default=30)
    ap.add_argument("--load", action="store_true", help="keep another core busy during the timed runs")
    ap.add_argument("--build-dir", type=Path, default=None, help="directory of the C project (kept)")
    args = ap.parse_args(argv)
    HORIZON = args.horizon
    print_header("RTI step times: generated C vs Python", machine_info(), "loaded" if args.load else "idle")
    arm = fc.Arm.from_preset()
    ctrl = fc.build_controller("nmpc-rti", arm, target=TARGET, horizon=HORIZON)
    with tempfile.TemporaryDirectory() as tmp:
        where = args.build_dir or Path(tmp) / "rti_c"
        section(f"building the C project (N = {HORIZON}) in {where}")
        build_c(ctrl, where)
        lwhere = where.parent / (where.name + "_lmpc")
        section(f"building the linear MPC's C project (N = {LMPC_HORIZON}) in {lwhere}")
        build_lmpc_c(arm, lwhere)
        run_python(arm)                       # warm-up: compiled model functions, caches
        monitor = CpuMonitor()
        with busy_core(args.load):
            results = {"C": run_c(where), "Python": run_python(arm)}
            lmpc = {"lmpc C": run_lmpc_c(lwhere), "lmpc Python": run_lmpc_python(arm), "do-mpc": run_dompc(arm)}
    section(f"RTI step times, {DURATION:g} s closed loop at 100 Hz ({os.cpu_count()} CPUs"
            f"{', one kept busy' if args.load else ''})")
    table(results)
    section(f"linear MPC step times (N = {LMPC_HORIZON}, |u| <= {LMPC_LIMIT} N m, 100 Hz) and do-mpc on its OCP")
    lmpc_table(lmpc)
    print_footer({}, monitor)
    return 0


HORIZON = 30

if __name__ == "__main__":
    sys.exit(main())
