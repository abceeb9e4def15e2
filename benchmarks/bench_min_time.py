"""Benchmark: diagnosing an infeasible move together with its shortest feasible duration.

The move is ``flexcontrol plan --from 0.5 0.5 --to 0.1 0.6 --duration 1.0``: the benchmark arm's
0.41 m line in 1.0 s (exact model, free timing, default limits), where the deflection bound of
link 1 binds. The diagnosis is the plan at 1.0 s plus :func:`flexcontrol.planning.shortest_duration`
to 3 %, as the command runs them. Both searches are measured in the same process, one after the
other, on the same plan at 1.0 s:

* ``plain bisection``: the search before this version (the plan at ``--duration`` planned again,
  then ``high`` raised by 1.5 until feasible and the bracket halved to 3 %, each trial from the
  default start in the default order and, if that failed, from the nearest feasible plan
  retimed); it runs on the current iterations, whose damped iteration now also stops once its
  progress stalls, so it is faster than it was;
* ``search``: the current one (the diagnosed plan reused, a first guess from time scaling of the
  move's limit ratio, trials at the tolerance below the feasible end).

The target is the whole command within 20 s on a loaded 2-core machine.

Usage::

    python benchmarks/bench_min_time.py              # both searches
    python benchmarks/bench_min_time.py --skip-old   # the current search only
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _util import machine_info, print_footer, print_header  # noqa: E402


def plain_bisection(arm, path, o, rel_tol=0.03, max_trials=12):
    """The search of the previous version (see the module docstring); (duration, infeasible end, trials)."""
    from flexcontrol.planning.inversion import _plan

    def trial(T, near):
        p = _plan(arm, path.retimed(T), o, None)
        if not p.success and near is not None:
            warm = _plan(arm, path.retimed(T), o, near)
            if warm.success:
                return warm
        return p

    hi, trials, best = path.duration, [], None
    lo = 0.5 * hi
    while len(trials) < max_trials:
        p = _plan(arm, path.retimed(hi), o, None)
        trials.append((hi, p.status))
        if p.success:
            best = p
            break
        lo, hi = hi, hi * 1.5
    while best is not None and hi - lo > rel_tol * hi and len(trials) < max_trials:
        mid = 0.5 * (lo + hi)
        p = trial(mid, best)
        trials.append((mid, p.status))
        if p.success:
            hi, best = mid, p
        else:
            lo = mid
    return hi, lo, trials


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-old", action="store_true", help="Measure the current search only.")
    args = ap.parse_args(argv)
    from flexcontrol import Arm
    from flexcontrol.planning import line, plan_inversion, shortest_duration
    from flexcontrol.planning.inversion import InversionOptions

    print_header("shortest feasible duration of an infeasible move", machine_info(),
                 "current search only" if args.skip_old else "plain bisection and current search")
    arm = Arm.from_preset(model="exact")
    path = line((0.5, 0.5), (0.1, 0.6), 1.0)
    plan_inversion(arm, path.retimed(2.0))  # compilation and caches, as in a command's first plan
    t0 = time.perf_counter()
    failed = plan_inversion(arm, path)
    t_plan = time.perf_counter() - t0
    print(f"plan at 1.0 s: {failed.status} in {t_plan:.1f} s ({failed.iterations} iterations)")
    rows = []
    if not args.skip_old:
        t0 = time.perf_counter()
        d, lo, trials = plain_bisection(arm, path, dataclasses.replace(InversionOptions(), continuation=False))
        rows.append(("plain bisection", time.perf_counter() - t0, d, lo, len(trials)))
    t0 = time.perf_counter()
    r = shortest_duration(arm, path, low=0.5, high=1.0, rel_tol=0.03, failed=failed)
    rows.append(("search", time.perf_counter() - t0, r.duration, r.infeasible_below, len(r.trials)))
    print(f"{'method':<16} {'search s':>9} {'diagnosis s':>12} {'shortest s':>11} {'infeasible s':>13} {'plans':>6}")
    for name, t, d, lo, n in rows:
        print(f"{name:<16} {t:9.1f} {t + t_plan:12.1f} {d:11.3f} {lo:13.3f} {n:6d}")
    print_footer({})
    return 0


if __name__ == "__main__":
    sys.exit(main())
