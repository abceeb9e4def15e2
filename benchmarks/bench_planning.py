"""Benchmark: nonlinear stable-inversion planning against rigid baselines on the benchmark arm.

Moves (De Luca-Siciliano preset arm, septic timing law, 1.5 s):

* ``radial``: the tip along the 45 deg diagonal from r = 0.4 m to r = 0.8 m;
* ``stretched``: the same diagonal from r = 0.55 m to r = 0.95 m (elbow near straight at the end).

For each move every planner (nonlinear inversion, linear inversion about mid-path, rigid
computed torque, joint PD = no feedforward) is tracked on the nonlinear simulator at 1 kHz with
the same feedback: the discrete LQR gain at the rigid mid-path configuration, via
``plan.tracker(K)`` from ``q0 = plan.q0``. Printed: tip RMS error during the move, largest error
during the move, residual vibration (largest tip error in the 0.5 s after the plan, after the
move), planning time (median of ``--repeat`` runs after one warm-up run that also builds the
compiled model functions), and the ratio of each baseline's RMS error to the inversion's.

Targets: RMS ratio vs rigid computed torque >= 20, residual vibration <= 1 mm, planning <= 1 s.

Usage::

    python benchmarks/bench_planning.py            # both moves, 3 planning repeats
    python benchmarks/bench_planning.py --quick    # radial move only, 1 repeat
    python benchmarks/bench_planning.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _util import machine_info, print_footer, print_header, print_table, section  # noqa: E402

C45 = math.cos(math.pi / 4)
MOVES = {"radial": (0.4, 0.8), "stretched": (0.55, 0.95)}


def run_move(arm, name, repeat):
    from flexcontrol.planning.paths import line
    from flexcontrol.planning.inversion import PLANNERS, feedback_gain, track_plan

    r0, r1 = MOVES[name]
    path = line((r0 * C45, r0 * C45), (r1 * C45, r1 * C45), 1.5)
    plans, times = {}, {}
    for method, planner in PLANNERS.items():
        planner(arm, path)  # warm-up (builds compiled functions once)
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            plans[method] = planner(arm, path)
            ts.append(time.perf_counter() - t0)
        times[method] = statistics.median(ts)
    gain = feedback_gain(arm, plans["inversion"], "lqr")
    out = {}
    for method, plan in plans.items():
        _, err = track_plan(arm, plan, gain, settle=0.5)
        out[method] = {"planning_time_s": times[method], "success": plan.success, "iterations": plan.iterations,
                       "model_residual_m": plan.residual, "t_pre_s": plan.t_pre, "t_post_s": plan.t_post, **err}
    base = out["inversion"]["tip_rms_move"]
    for method in out:
        out[method]["rms_ratio_vs_inversion"] = out[method]["tip_rms_move"] / base
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="radial move only, one planning run")
    ap.add_argument("--repeat", type=int, default=3, help="planning runs per planner (median)")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    from flexcontrol import Arm

    info = machine_info()
    print_header("flexcontrol planning benchmark", info, "quick" if args.quick else "full")
    arm = Arm.from_preset()
    results = {"machine": info, "moves": {}}
    ok = True
    for name in (["radial"] if args.quick else list(MOVES)):
        res = run_move(arm, name, 1 if args.quick else args.repeat)
        results["moves"][name] = res
        r0, r1 = MOVES[name]
        section(f"move '{name}': diagonal r = {r0} -> {r1} m in 1.5 s; feedback: discrete LQR at mid-path")
        rows = []
        for method, r in res.items():
            rows.append([method, f"{r['tip_rms_move'] * 1e3:.4f}", f"{r['tip_max_move'] * 1e3:.4f}",
                         f"{r['residual_vibration'] * 1e3:.4f}", f"{r['rms_ratio_vs_inversion']:.1f}",
                         f"{r['planning_time_s'] * 1e3:.1f}", str(r["iterations"]),
                         f"{r['t_pre_s']:.3f}/{r['t_post_s']:.3f}"])
        print_table(["planner", "tip RMS mm", "tip max mm", "residual mm", "RMS / inversion", "planning ms",
                     "iterations", "pre/post s"], rows)
        inv, ct = res["inversion"], res["rigid-computed-torque"]
        ratio = ct["tip_rms_move"] / inv["tip_rms_move"]
        checks = [("RMS ratio vs rigid computed torque >= 20", ratio >= 20, f"{ratio:.0f}"),
                  ("residual vibration <= 1 mm", inv["residual_vibration"] <= 1e-3,
                   f"{inv['residual_vibration'] * 1e3:.4f} mm"),
                  ("planning time <= 1 s", inv["planning_time_s"] <= 1.0, f"{inv['planning_time_s']:.3f} s")]
        for text, passed, value in checks:
            print(f"  {'PASS' if passed else 'FAIL'}  {text}: {value}")
            ok &= passed
    print_footer(results)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=float))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
