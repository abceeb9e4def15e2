"""Benchmark: throughput of the robustness Monte Carlo (closed-loop runs per second) against workers.

Problem: a fixed slice of the full robustness sweep (``studies/robustness.py``): the first
``--plants`` drawn plants for each of ``--controllers`` (default joint PD, LQR and LQG: a compiled
affine feedback, and a Python observer sampled every millisecond), ``--draws`` loop draws each,
the full run length (4 s). The same cases run

* serially in this process (the baseline, measured in the same run);
* on the local process pool with 1, 2, ... up to ``--max-workers`` (default: the cores this
  process may use) workers;
* on a ``dask.distributed.LocalCluster`` with as many workers (``--dask``), if installed.

Every executor starts from an empty case directory and a warm compiled-model cache (one warm-up
sweep of the same cases first). The serial baseline runs in this process, whose designs the
warm-up cached; a pool's figure includes its start-up: spawning the workers, importing the
package and designing each controller once per worker (about 10 s per worker on a 2-core
machine), which a full sweep (thousands of runs) amortises. Printed: wall time, runs/s, speed-up
over serial and parallel efficiency (speed-up / workers), and whether the results equal the
serial ones exactly (they must: every draw comes from the case's own seed).

Usage::

    python benchmarks/bench_sweep.py                     # ~2-4 min on 2 cores
    python benchmarks/bench_sweep.py --plants 4 --dask
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _util import CpuMonitor, machine_info, print_footer, print_header, print_table, section  # noqa: E402

from flexcontrol import Arm  # noqa: E402
from flexcontrol.studies.builtin import robustness as rb  # noqa: E402
from flexcontrol.studies.executors import WORKERS, default_workers  # noqa: E402
from flexcontrol.studies.framework import run_cases  # noqa: E402


def cases(arm, controllers, plants, draws):
    out, seen = [], {}
    for c in rb.make_cases(arm, quick=False):
        n = seen.get(c["controller"], 0)
        if c["controller"] in controllers and n < plants:
            seen[c["controller"]] = n + 1
            out.append(dict(c, draws=draws))
    return out


def sweep(cs, executor, workers=None, scheduler=None):
    token = WORKERS.set(workers)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = run_cases(cs, rb.evaluate_case, out_dir=Path(tmp) / "cases", executor=executor, scheduler=scheduler)
            return time.perf_counter() - t0, res
    finally:
        WORKERS.reset(token)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=4, help="plants per controller")
    ap.add_argument("--draws", type=int, default=5, help="loop draws per plant")
    ap.add_argument("--controllers", nargs="+", default=["pd", "lqr", "lqg"])
    ap.add_argument("--max-workers", type=int, default=default_workers())
    ap.add_argument("--dask", action="store_true", help="also a dask.distributed LocalCluster")
    args = ap.parse_args(argv)
    info = machine_info()
    print_header("Monte Carlo throughput against workers", info, "full-length runs")
    arm = Arm.from_preset()
    cs = cases(arm, args.controllers, args.plants, args.draws)
    runs = len(cs) * args.draws
    monitor = CpuMonitor()
    section(f"{len(cs)} cases ({', '.join(args.controllers)}; {args.plants} plants x {args.draws} draws): {runs} runs")
    sweep(cs, "serial")                                    # warm-up: compiled plants in the cache
    t_serial, ref = sweep(cs, "serial")
    rows = [["serial (baseline)", 1, f"{t_serial:.2f}", f"{runs / t_serial:.2f}", "1.00", "-", "-"]]
    results = {"serial_s": t_serial, "runs": runs}
    for w in range(1, max(1, args.max_workers) + 1):
        t, res = sweep(cs, "local", w)
        rows.append(["local pool", w, f"{t:.2f}", f"{runs / t:.2f}", f"{t_serial / t:.2f}",
                     f"{t_serial / t / w:.2f}", "yes" if res == ref else "NO"])
        results[f"local_{w}_s"] = t
    if args.dask:
        from distributed import LocalCluster

        w = max(1, args.max_workers)
        with LocalCluster(n_workers=w, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster:
            t, res = sweep(cs, "dask", scheduler=cluster.scheduler_address)
        rows.append(["dask LocalCluster", w, f"{t:.2f}", f"{runs / t:.2f}", f"{t_serial / t:.2f}",
                     f"{t_serial / t / w:.2f}", "yes" if res == ref else "NO"])
        results["dask_s"] = t
    print_table(["executor", "workers", "wall (s)", "runs/s", "speed-up", "efficiency", "= serial"], rows,
                right={1, 2, 3, 4, 5})
    print_footer(results, monitor)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
