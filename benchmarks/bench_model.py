"""Benchmark: evaluation cost of the arm's forward dynamics qdd = f(q, qd, u).

Three evaluation paths are timed on the same random states:

* arm       ``arm.forward_dynamics(q, qd, u)`` (the compiled model through ctypes) with arrays of
            shape (N, 6), (N, 6), (N, 2); ``numpy`` is its no-compiler path (numpy + LAPACK);
* casadi    ``arm.casadi_function("forward_dynamics")`` (CasADi's virtual machine), mapped over
            the batch with ``f.map(N)`` and called with transposed arrays (6, N), (6, N), (2, N);
* compiled  the same function through ``flexcontrol.sim.native.compile_function`` (generated C,
            ``-O3``), mapped with ``.map(N)``.

Printed: time per state for N = 1e3, 1e4, 1e5 (target <= 2 us/state), the per-call overhead of a
single-state evaluation on each path, the one-off costs (``f.map(N)`` construction, C compilation
with an empty and with a filled cache) and the agreement of the three paths.

First, the targets of both models (explicit and exact) beside their baselines measured in the
same run: single-state ``arm.forward_dynamics`` <= 10 us (baseline: the numpy/LAPACK path for
the explicit model, CasADi's generic call for the exact one) and batched exact forward dynamics
<= 3 us/state (baseline: CasADi's ``f.map(N)``).

Usage::

    python benchmarks/bench_model.py            # full run (under a minute)
    python benchmarks/bench_model.py --quick    # small sizes, a few seconds
    python benchmarks/bench_model.py --json out.json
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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import (CpuMonitor, fmt_time, machine_info, print_footer,  # noqa: E402
                   print_header, print_table, section, time_call, wall, write_json)

TARGET_PER_STATE = 2e-6  # s
TARGET_SINGLE = 10e-6  # s per call, arm.forward_dynamics on one state (both models)
TARGET_EXACT_BATCH = 3e-6  # s per state, batched exact model


def random_states(arm, n: int, seed: int = 0):
    """Valid random states: joint angles over a full turn, small modal deflections, moderate
    rates, torques of the order of the benchmark's."""
    rng = np.random.default_rng(seed)
    q = np.zeros((n, arm.nq))
    q[:, :2] = rng.uniform(-np.pi, np.pi, (n, 2))
    q[:, 2:] = rng.normal(scale=1e-3, size=(n, arm.nq - 2))
    qd = rng.normal(scale=0.5, size=(n, arm.nq))
    u = rng.normal(scale=0.1, size=(n, 2))
    arm.check_state(q)
    return q, qd, u


_COMPILE_PROBE = r"""
import json, time
t0 = time.perf_counter()
from flexcontrol import Arm
from flexcontrol.sim.native import compile_function
import numpy as np
arm = Arm.from_preset()
f = arm.casadi_function("forward_dynamics")
t1 = time.perf_counter()
fc = compile_function(f)
t2 = time.perf_counter()
fc(np.zeros(6), np.zeros(6), np.zeros(2))
t3 = time.perf_counter()
print(json.dumps({"setup_s": t1 - t0, "compile_function_s": t2 - t1, "first_eval_s": t3 - t2,
                  "kind": fc.class_name()}))
"""


def compile_costs() -> dict:
    """``compile_function`` in fresh processes with an empty, then a filled, cache directory
    (a temporary ``FLEXCONTROL_CACHE``, removed afterwards; the user's cache is not touched)."""
    tmp = tempfile.mkdtemp(prefix="fc-bench-cache-")
    env = dict(os.environ, FLEXCONTROL_CACHE=tmp)
    out = {}
    try:
        for label in ("cold", "warm"):
            r = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, capture_output=True,
                               text=True, timeout=600)
            if r.returncode != 0:
                out[label] = {"error": r.stderr.strip().splitlines()[-1:]}
            else:
                out[label] = json.loads(r.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def model_targets(repeat: int, min_time: float, n: int) -> dict:
    """Single-state and batched forward dynamics of both models beside their baselines."""
    from flexcontrol import Arm

    section(f"Targets: single state <= {TARGET_SINGLE * 1e6:.0f} us (both models), batched exact "
            f"<= {TARGET_EXACT_BATCH * 1e6:.0f} us/state; baselines in the same run")
    rows, out = [], {}
    for model in ("explicit", "exact"):
        arm = Arm.from_preset(model=model)
        f = arm.casadi_function("forward_dynamics")
        q, qd, u = random_states(arm, n, seed=7)
        q1, qd1, u1 = q[0].copy(), qd[0].copy(), u[0].copy()
        arm.forward_dynamics(q1, qd1, u1)  # builds (or loads) the compiled model
        if model == "explicit":
            base_call, base = "numpy + LAPACK (seed path)", lambda: arm._numpy_forward_dynamics(q1, qd1, u1)
        else:
            base_call, base = "np.asarray(f(q, qd, u)) CasADi", lambda: np.asarray(f(q1, qd1, u1))
        t_new = time_call(lambda: arm.forward_dynamics(q1, qd1, u1), repeat=repeat, min_time=min_time)["median"]
        t_base = time_call(base, repeat=repeat, min_time=min_time)["median"]
        rows.append([model, "single", base_call, fmt_time(t_base), fmt_time(t_new), f"{t_base / t_new:.1f}x",
                     "yes" if t_new <= TARGET_SINGLE else "NO"])
        fm = f.map(n)
        b_new = time_call(lambda: arm.forward_dynamics(q, qd, u), repeat=repeat, min_time=min_time)["median"] / n
        b_base = time_call(lambda: np.asarray(fm(q.T, qd.T, u.T)), repeat=repeat, min_time=min_time)["median"] / n
        ok = "yes" if (model != "exact" or b_new <= TARGET_EXACT_BATCH) else "NO"
        rows.append([model, f"batch N={n}", "f.map(N) CasADi", f"{b_base * 1e6:.3f} us", f"{b_new * 1e6:.3f} us",
                     f"{b_base / b_new:.1f}x", ok])
        out[model] = {"single_s": t_new, "single_baseline_s": t_base, "batch_per_state_s": b_new,
                      "batch_baseline_per_state_s": b_base}
    print_table(["model", "case", "baseline", "baseline time", "arm.forward_dynamics", "speed-up", "target"], rows,
                right={3, 4, 5})
    return out


def agreement(arm, f, fc) -> dict:
    """The three evaluation paths on the same states."""
    section("Agreement of the three paths (N = 1000 random valid states)")
    q, qd, u = random_states(arm, 1000)
    a = arm._numpy_forward_dynamics(q, qd, u)
    b = np.asarray(f.map(1000)(q.T, qd.T, u.T)).T
    c = np.asarray(fc.map(1000)(q.T, qd.T, u.T)).T
    scale = np.max(np.abs(a), axis=0)
    rel_b = float(np.max(np.abs(b - a) / scale))
    rel_c = float(np.max(np.abs(c - a) / scale))
    print(f"max |casadi - numpy| / max|qdd_i| = {rel_b:.1e};  max |compiled - numpy| / max|qdd_i| = {rel_c:.1e}")
    return {"casadi_vs_numpy_rel": rel_b, "compiled_vs_numpy_rel": rel_c}


def single_state(arm, f, fc, repeat: int, min_time: float) -> list:
    """Per-call cost of one-state evaluations on every path."""
    q, qd, u = random_states(arm, 1)
    section("Single-state evaluation: per-call overhead (one state per call)")
    q1, qd1, u1 = q[0].copy(), qd[0].copy(), u[0].copy()
    single = [
        ("arm", "arm.forward_dynamics(q, qd, u), q.shape == (6,)", lambda: arm.forward_dynamics(q1, qd1, u1)),
        ("numpy", "arm._numpy_forward_dynamics(q, qd, u)", lambda: arm._numpy_forward_dynamics(q1, qd1, u1)),
        ("casadi", "f(q, qd, u) -> DM", lambda: f(q1, qd1, u1)),
        ("casadi", "np.asarray(f(q, qd, u))", lambda: np.asarray(f(q1, qd1, u1))),
        ("compiled", "fc(q, qd, u) -> DM", lambda: fc(q1, qd1, u1)),
        ("compiled", "np.asarray(fc(q, qd, u))", lambda: np.asarray(fc(q1, qd1, u1))),
    ]
    rows, res_single = [], []
    base = None
    for path, call, fn in single:
        t = time_call(fn, repeat=repeat, min_time=min_time)
        base = t["median"] if base is None else base
        rows.append([path, call, fmt_time(t["median"]), fmt_time(t["min"]), f"{base / t['median']:.1f}x"])
        res_single.append({"path": path, "call": call, **t})
    print_table(["path", "call", "median/call", "best/call", "speed-up vs arm"], rows, right={2, 3, 4})
    return res_single


def batched(arm, f, fc, sizes, repeat: int, min_time: float, compiled: bool) -> list:
    """Time per state of batched evaluations on every path."""
    import casadi as ca

    section(f"Batched evaluation: time per state (target <= {TARGET_PER_STATE * 1e6:.0f} us/state)")
    print("numpy->CasADi conversion of the inputs and DM->numpy of the output are included unless the\n"
          "row says 'kernel only' (pre-converted DM inputs, DM output); map(N) construction is one-off.")
    rows, res_batch = [], []
    for n in sizes:
        q, qd, u = random_states(arm, n, seed=n)
        qT, qdT, uT = q.T, qd.T, u.T
        dq, dqd, du = ca.DM(qT), ca.DM(qdT), ca.DM(uT)
        cases = []
        cases.append(("arm", "arm.forward_dynamics(q, qd, u)", None, lambda: arm.forward_dynamics(q, qd, u)))
        cases.append(("numpy", "arm._numpy_forward_dynamics(q, qd, u)", None,
                      lambda: arm._numpy_forward_dynamics(q, qd, u)))
        fm, t_map = wall(lambda: f.map(n))
        cases.append(("casadi", "f.map(N)(q.T, qd.T, u.T)", t_map,
                      lambda fm=fm: np.asarray(fm(qT, qdT, uT))))
        fcm, t_cmap = wall(lambda: fc.map(n))
        cases.append(("compiled", "fc.map(N)(q.T, qd.T, u.T)", t_cmap,
                      lambda fcm=fcm: np.asarray(fcm(qT, qdT, uT))))
        fct, t_tmap = wall(lambda: fc.map(n, "thread", 2))
        cases.append(("compiled", "fc.map(N, 'thread', 2)(...)", t_tmap,
                      lambda fct=fct: np.asarray(fct(qT, qdT, uT))))
        cases.append(("casadi", "f.map(N)(DM...) kernel only", None, lambda fm=fm: fm(dq, dqd, du)))
        cases.append(("compiled", "fc.map(N)(DM...) kernel only", None, lambda fcm=fcm: fcm(dq, dqd, du)))
        base = None
        for path, call, t_build, fn in cases:
            t = time_call(fn, repeat=repeat, min_time=min_time)
            per = t["median"] / n
            base = per if base is None else base
            kernel = "kernel only" in call
            verdict = "-" if kernel else ("yes" if per <= TARGET_PER_STATE else "NO")
            rows.append([f"{n:.0e}".replace("e+0", "e"), path, call, f"{per * 1e6:.3f}", f"{t['min'] / n * 1e6:.3f}",
                         fmt_time(t["median"]), f"{base / per:.2f}x", fmt_time(t_build), verdict])
            res_batch.append({"n": n, "path": path, "call": call, "per_state_s": per, "per_state_best_s": t["min"] / n,
                              "batch_s": t["median"], "map_construction_s": t_build, "meets_target": per <= TARGET_PER_STATE})
        rows.append([""] * 9)
    rows.pop()
    print_table(["N", "path", "call", "us/state", "best", "per batch", "vs arm", "map(N) build", "<=2us"], rows,
                right={3, 4, 5, 6, 7})

    def per(call):
        return {r["n"]: r["per_state_s"] for r in res_batch if r["call"] == call}

    if compiled:
        vm, cc = per("f.map(N)(q.T, qd.T, u.T)"), per("fc.map(N)(q.T, qd.T, u.T)")
        vmk, cck = per("f.map(N)(DM...) kernel only"), per("fc.map(N)(DM...) kernel only")
        print("compiled C vs CasADi virtual machine, with conversions: "
              + ", ".join(f"N={n:g}: {vm[n] / cc[n]:.1f}x" for n in sizes)
              + ";  kernel only: " + ", ".join(f"N={n:g}: {vmk[n] / cck[n]:.1f}x" for n in sizes))
    return res_batch


def one_off_costs() -> dict:
    """compile_function in fresh processes, cold and warm cache."""
    section("One-off cost of compile_function (fresh process, temporary cache directory)")
    costs = compile_costs()
    rows = []
    for label, text in (("cold", "empty cache: generate C + cc -O3 + load"), ("warm", "library on disk: generate C + load")):
        r = costs.get(label, {})
        if "error" in r:
            rows.append([label, text, "failed: " + " ".join(r["error"]), "", ""])
        else:
            rows.append([label, text, fmt_time(r.get("compile_function_s")), fmt_time(r.get("first_eval_s")),
                         fmt_time(r.get("setup_s"))])
    print_table(["cache", "what", "compile_function", "first call", "import + Arm + casadi fns"], rows, right={2, 3, 4})
    return costs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes and few repeats (a few seconds)")
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    args = ap.parse_args(argv)

    from flexcontrol import Arm
    from flexcontrol.sim.native import compile_function

    sizes = (1_000, 10_000) if args.quick else (1_000, 10_000, 100_000)
    repeat = 3 if args.quick else 7
    min_time = 0.03 if args.quick else 0.15

    monitor = CpuMonitor()
    info = machine_info()
    print_header("flexcontrol benchmark: forward dynamics evaluation", info, "quick" if args.quick else "full")

    arm, t_arm = wall(Arm.from_preset)
    f, t_fn = wall(lambda: arm.casadi_function("forward_dynamics"))
    fc, t_cc = wall(lambda: compile_function(f))
    compiled = fc.class_name() != f.class_name()
    print(f"model: {arm!r}")
    print(f"Arm.from_preset(): {fmt_time(t_arm)};  casadi_function('forward_dynamics') (first, builds all "
          f"CasADi functions): {fmt_time(t_fn)};  compile_function in this process: {fmt_time(t_cc)} "
          f"({'C library' if compiled else 'no compiler: CasADi virtual machine'})")
    results: dict = {"machine": info, "mode": "quick" if args.quick else "full", "sizes": list(sizes)}
    results["targets"] = model_targets(repeat, min_time, sizes[-1])
    results["agreement"] = agreement(arm, f, fc)
    results["single_state"] = single_state(arm, f, fc, repeat, min_time)
    results["batched"] = batched(arm, f, fc, sizes, repeat, min_time, compiled)
    results["compile_costs"] = one_off_costs()
    print_footer(results, monitor)
    write_json(args.json, results)
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
