"""Benchmark: cost of the finite-element plant (fem:4, fem:8) against the exact model (exact:3).

The same closed loop on every plant: the default LQR (``build_controller("lqr", arm, target=(0.1,
0.1))``, 1 kHz) designed on the benchmark arm with 1 % damping ratios on every mode of both
links, from rest at (0, 0) for ``--duration`` seconds. The arm is damped because on the
undamped preset this loop destabilises the modes above the fourth per link, which the
finite-element arm has (its linearised sampled loop grows at about 200 1/s): a diverging run
measures the solver's struggle, not the plant. With the damping (stiffness-proportional in the
finite-element arm, modal in the exact model) the loop is stable on all three plants.

Printed per plant: wall time of the run (median of ``--repeat`` runs after a warm-up), wall time
per simulated second, its ratio to exact:3, the integrator's steps and evaluations, and
the largest joint-angle difference from exact:3 (the plants are different models; the figure
says they simulate the same motion).

Usage::

    python benchmarks/bench_fem.py             # 1 s of motion, 3 repeats (about a minute)
    python benchmarks/bench_fem.py --quick     # 0.2 s, 1 repeat
    python benchmarks/bench_fem.py --json out.json
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import (CpuMonitor, fmt_time, machine_info, pkg_version, print_footer,  # noqa: E402
                   print_header, print_table, section, timed, write_json)

PLANTS = ("exact:3", "fem:4", "fem:8")
DAMPING = 0.01


def damped_arm(zeta: float):
    """The benchmark arm with damping ratio ``zeta`` on every mode of both links."""
    import flexcontrol as fc

    p = fc.Arm.from_preset().parameters
    links = {k: dataclasses.replace(getattr(p, k), damping=(zeta,) * getattr(p, k).modes) for k in ("link1", "link2")}
    return fc.Arm(dataclasses.replace(p, **links))


def run_all(duration: float, repeat: int) -> dict:
    import flexcontrol as fc

    arm = damped_arm(DAMPING)
    ctrl = fc.build_controller("lqr", arm, target=(0.1, 0.1))
    out = {}
    for spec in PLANTS:
        plant = fc.plant_from_spec(arm, spec)
        res = timed(lambda: fc.simulate(plant, np.zeros(plant.nq), duration=duration, controller=ctrl), repeat)
        out[spec] = res
        print(f"  {spec}: {fmt_time(res['median'])} ({res['tr'].status})", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="0.2 s of motion, one timed run")
    ap.add_argument("--duration", type=float, help="simulated time, s (default 1, quick 0.2)")
    ap.add_argument("--repeat", type=int, help="timed runs per plant after a warm-up (default 3, quick 1)")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    duration = args.duration or (0.2 if args.quick else 1.0)
    repeat = args.repeat or (1 if args.quick else 3)
    monitor = CpuMonitor()
    info = machine_info() | {"exudyn": pkg_version("exudyn")}
    print_header("flexcontrol finite-element plant: wall time per simulated second", info,
                 "quick" if args.quick else "full")
    print(f"  exudyn {info['exudyn']}; closed loop: default LQR at 1 kHz, target (0.1, 0.1) rad, "
          f"{duration:g} s, damping ratio {DAMPING:g}")
    section("runs")
    res = run_all(duration, repeat)
    ref = res["exact:3"]
    rows, table = [], {}
    for spec, r in res.items():
        tr = r["tr"]
        per_s = r["median"] / duration
        diff = float(np.max(np.abs(tr.q[:, :2] - ref["tr"].q[:len(tr.t), :2])))
        table[spec] = {"median_s": r["median"], "per_simulated_s": per_s, "ratio": per_s / (ref["median"] / duration),
                       "first_in_process_s": r["first_in_process"], "status": tr.status,
                       "nsteps": tr.info.get("nsteps"), "nfev": tr.info.get("nfev"), "max_joint_diff_rad": diff,
                       "runs_s": r["runs"]}
        rows.append([spec, tr.status, fmt_time(r["median"]), fmt_time(per_s), f"{table[spec]['ratio']:.0f}",
                     str(tr.info.get("nsteps")), str(tr.info.get("nfev")), f"{diff:.1e}"])
    section("wall time per simulated second (median), against exact:3")
    print_table(["plant", "status", "run", "per simulated s", "x exact:3", "steps", "nfev", "max |dtheta| rad"], rows)
    print("steps: integrator steps (exact:3 adaptive DOP853, FEM fixed generalized-alpha); nfev: right-hand-side "
          "evaluations (exact:3) or Newton iterations (FEM)")
    results = {"machine": info, "duration_s": duration, "repeat": repeat, "damping": DAMPING, "plants": table}
    print_footer(results, monitor)
    write_json(str(args.json) if args.json else None, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
