"""Benchmark: nonlinear stable-inversion planning on the benchmark arm, against rigid computed torque.

Design model: the exact model of the De Luca-Siciliano preset (2 + 2 modes). Moves (septic law):

* ``diagonal``: the tip along the 45 deg diagonal from r = 0.4 m to r = 0.8 m in 1.5 s;
* ``line T``: the 0.41 m line from (0.5, 0.5) to (0.1, 0.6) m in T = 1.0, 1.5, 1.8, 2.0 s;
* ``line 1.5 s, fixed timing``: the same in 1.5 s with the septic law kept exactly (the others
  let the planner shift the timing along the path).

For each move: planning status, iterations, planning time (median of ``--repeat`` runs after a
warm-up), largest tip error and peak torque of the plan on its model, the torque's content above
10 Hz (fraction of its RMS), and for a converged plan the tip RMS during the move when it is
replayed with the time-varying LQR along it (same feedback design for the baseline) on: the design
model, the exact plant with 3 and 4 modes per link, payload +-0.1 kg and EI +-10 %; the same for rigid
computed torque + the same feedback design. A move that does not converge gets the shortest
feasible duration by bisection on the move time. The first plan of a fresh process (compilation
included, empty cache) is timed in a subprocess.

Targets: 1.5 s diagonal move planned in <= 1 s after the first call; first call <= 10 s; torque
content above 10 Hz <= 1 %; the feedback does not worsen the nominal replay; exact-plant RMS <= 1 mm.

Usage::

    python benchmarks/bench_planning.py            # all moves, 3 planning repeats
    python benchmarks/bench_planning.py --quick    # diagonal move only, 1 repeat, no fresh process
    python benchmarks/bench_planning.py --json out.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _util import machine_info, print_footer, print_header, print_table, section  # noqa: E402

C45 = math.cos(math.pi / 4)
MOVES = {"diagonal": ((0.4 * C45, 0.4 * C45), (0.8 * C45, 0.8 * C45), 1.5),
         "line 1.0 s": ((0.5, 0.5), (0.1, 0.6), 1.0), "line 1.5 s": ((0.5, 0.5), (0.1, 0.6), 1.5),
         "line 1.5 s, fixed timing": ((0.5, 0.5), (0.1, 0.6), 1.5),
         "line 1.8 s": ((0.5, 0.5), (0.1, 0.6), 1.8), "line 2.0 s": ((0.5, 0.5), (0.1, 0.6), 2.0)}
#: Moves planned with the timing law kept exactly (the others let the planner retime along the path).
FIXED_TIMING = ("line 1.5 s, fixed timing",)
FRESH = ("import time; t0 = time.perf_counter(); from flexcontrol import Arm; from flexcontrol.planning import line, "
         "plan_inversion; p = plan_inversion(Arm.from_preset(model='exact'), line((0.5, 0.5), (0.1, 0.6), 2.0)); "
         "print(time.perf_counter() - t0, p.status)")


def plants(arm):
    from flexcontrol.model.arm import Arm

    p = arm.parameters
    pay = p.payload
    ei = lambda f: dataclasses.replace(p, link1=dataclasses.replace(p.link1, flexural_rigidity=p.link1.flexural_rigidity * f),
                                       link2=dataclasses.replace(p.link2, flexural_rigidity=p.link2.flexural_rigidity * f))
    mk = lambda q: Arm(q, model="exact")
    from flexcontrol.model.plant import plant_from_spec

    return {"model": arm, "exact 3+3": plant_from_spec(arm, "exact:3"), "exact 4+4": plant_from_spec(arm, "exact:4"),
            "payload -0.1": mk(dataclasses.replace(p, payload=dataclasses.replace(pay, mass=max(0.0, pay.mass - 0.1)))),
            "payload +0.1": mk(dataclasses.replace(p, payload=dataclasses.replace(pay, mass=pay.mass + 0.1))),
            "EI -10%": mk(ei(0.9)), "EI +10%": mk(ei(1.1))}


def run_move(arm, name, repeat, plant_set):
    from flexcontrol.planning import computed_torque_plan, evaluate_plan, line, plan_inversion, shortest_duration

    a, b, T = MOVES[name]
    opts = {"retime": name not in FIXED_TIMING}
    path = line(a, b, T)
    plan_inversion(arm, path, max_iter=2, **opts)  # warm-up
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        plan = plan_inversion(arm, path, **opts)
        ts.append(time.perf_counter() - t0)
    row = {"status": plan.status, "iterations": plan.iterations, "planning_time_s": statistics.median(ts),
           "tip_max_model_m": plan.residual, "peak_torque_Nm": [float(v) for v in plan.peak_torque],
           "hf_fraction": plan.high_frequency_fraction(10.0), "message": plan.message}
    if plan.success:
        row["replay"] = evaluate_plan(arm, plan, plant_set, baseline=computed_torque_plan(arm, path, dt=plan.dt))
        row["open_loop_model"] = evaluate_plan(arm, plan, {"model": arm}, gain=[[0.0] * 2 * arm.nq] * 2)["model"]["plan"]
    else:
        r = shortest_duration(arm, path, low=0.5 * T, high=T, **opts)
        row["shortest_duration_s"] = r.duration
        row["shortest_message"] = r.message
    return row


def fresh_process() -> float | None:
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, FLEXCONTROL_CACHE=tmp, MPLBACKEND="Agg")
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", FRESH], env=env, capture_output=True, text=True, timeout=600)
        wall = time.perf_counter() - t0
    if out.returncode != 0:
        print(out.stderr[-2000:])
        return None
    return wall


def _fmt(v, scale=1e3, nd=4):
    return "-" if v is None else f"{v * scale:.{nd}g}"


def print_move(name, r):
    section(f"{name}: {r['status']}, {r['iterations']} iterations, planning {r['planning_time_s']:.3f} s, "
            f"tip max on the model {r['tip_max_model_m'] * 1e3:.4f} mm, peak |u| {[round(v, 3) for v in r['peak_torque_Nm']]} N m, "
            f"torque above 10 Hz {r['hf_fraction'] * 100:.2f} %")
    if "replay" not in r:
        print(f"  {r['message']}\n  {r['shortest_message']}")
        return
    rows = []
    for plant, res in r["replay"].items():
        inv, ct = res["plan"], res["baseline"]
        rows.append([plant, inv["status"], _fmt(inv.get("tip_rms_move")), _fmt(inv.get("final_tip_error")),
                     ct["status"], _fmt(ct.get("tip_rms_move"))])
    print_table(["plant", "inversion+TVLQR", "tip RMS mm", "final mm", "rigid CT+TVLQR", "tip RMS mm"], rows)
    print(f"  open loop on the model: tip RMS {_fmt(r['open_loop_model'].get('tip_rms_move'))} mm")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="diagonal move only, one planning run")
    ap.add_argument("--repeat", type=int, default=3, help="planning runs per move (median)")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    from flexcontrol import Arm

    info = machine_info()
    print_header("flexcontrol planning benchmark", info, "quick" if args.quick else "full")
    arm = Arm.from_preset(model="exact")
    plant_set = plants(arm)
    results = {"machine": info, "moves": {}}
    if not args.quick:
        results["first_call_s"] = fresh_process()
        print(f"first plan in a fresh process (empty cache, compilation included): {_fmt(results['first_call_s'], 1, 3)} s")
    for name in (["diagonal"] if args.quick else list(MOVES)):
        results["moves"][name] = r = run_move(arm, name, 1 if args.quick else args.repeat, plant_set)
        print_move(name, r)
    d = results["moves"]["diagonal"]
    rep = d.get("replay", {})
    checks = [("diagonal 1.5 s planned in <= 1 s", d["planning_time_s"] <= 1.0, f"{d['planning_time_s']:.3f} s"),
              ("torque above 10 Hz <= 1 %", d["hf_fraction"] <= 0.01, f"{d['hf_fraction'] * 100:.2f} %"),
              ("feedback does not worsen the nominal replay",
               rep.get("model", {}).get("plan", {}).get("tip_rms_move", 1.0)
               <= 1.05 * d.get("open_loop_model", {}).get("tip_rms_move", 0.0) + 1e-6, ""),
              ("exact 3+3 plant tip RMS <= 1 mm", rep.get("exact 3+3", {}).get("plan", {}).get("tip_rms_move", 1.0) <= 1e-3, "")]
    if "first_call_s" in results and results["first_call_s"] is not None:
        checks.append(("first call <= 10 s", results["first_call_s"] <= 10.0, f"{results['first_call_s']:.2f} s"))
    ok = True
    for text, passed, value in checks:
        print(f"  {'PASS' if passed else 'FAIL'}  {text} {value}")
        ok &= bool(passed)
    print_footer(results)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=float))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
