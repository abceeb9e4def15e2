"""Benchmark: the RTI's shooting map with its Jacobians, compiled two ways.

Problem: ``(x, u) -> (x_next, dF/dx, dF/du)`` of ``--steps`` RK4 steps over 10 ms on the preset
arm (explicit model; ``--model`` for another kind), over ``--stages`` stages per call (the RTI's
horizon).

* baseline: CasADi's Jacobian of the unrolled RK4 steps, its generated C compiled at ``-O2``
  (the shooting map of earlier versions, measured in this run);
* sensitivities: :func:`flexcontrol.mpc.shooting_batch.rk4_batch`, the ODE's Jacobian generated
  once and the sensitivity carried through the RK4 stages in C (``-O3``).

Each library is compiled into an empty temporary cache. Printed: C source size, compile time,
median time per call (microseconds) and the largest relative difference of the Jacobians.

Usage::

    python benchmarks/bench_rk4_batch.py               # ~1 min
    python benchmarks/bench_rk4_batch.py --steps 2 --model exact
"""

from __future__ import annotations

import argparse
import ctypes
import os
import tempfile
import time

import numpy as np


def _baseline(arm, dt, steps):
    import casadi as ca

    from flexcontrol.model.native import casadi_source, load_library
    from flexcontrol.mpc.base import rk4_step_function

    F = rk4_step_function(arm, dt, steps)
    nx = 2 * arm.nq
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", 2)
    G = ca.Function("fc_rk4_stage", [x, u], [ca.densify(o) for o in F(x, u)])
    loop = (f"int fc_rk4_old(int n, const double* X, const double* U, double* xn, double* A, double* B) {{\n"
            f"  const casadi_real* arg[{max(G.sz_arg(), 2)}]; casadi_real* res[{max(G.sz_res(), 3)}];\n"
            f"  casadi_int iw[{G.sz_iw() + 1}]; casadi_real w[{G.sz_w() + 1}];\n  int k;\n"
            f"  for (k = 0; k < n; ++k) {{\n"
            f"    arg[0] = X + (long)k * {nx}; arg[1] = U + (long)k * 2;\n"
            f"    res[0] = xn + (long)k * {nx}; res[1] = A + (long)k * {nx * nx}; res[2] = B + (long)k * {2 * nx};\n"
            f"    if (fc_rk4_stage(arg, res, iw, w, 0)) return 1;\n  }}\n  return 0;\n}}\n")
    src = casadi_source(G) + loop
    t0 = time.perf_counter()
    lib = load_library("fc_rk4_old", src, ("fc_rk4_old",), opt="-O2")
    built = time.perf_counter() - t0
    c = lib.fc_rk4_old
    c.restype = ctypes.c_int
    c.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * 5

    def fn(X, U):
        n = X.shape[0]
        xn, A, B = np.empty((n, nx)), np.empty((n, nx, nx)), np.empty((n, 2, nx))
        c(n, X.ctypes.data, U.ctypes.data, xn.ctypes.data, A.ctypes.data, B.ctypes.data)
        return xn, A.transpose(0, 2, 1), B.transpose(0, 2, 1)

    return fn, len(src), built


def _per_call(fn, X, U, repeat=200):
    fn(X, U)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(X, U)
        times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1, help="RK4 steps per 10 ms sample")
    ap.add_argument("--stages", type=int, default=30, help="stages per call (the RTI's horizon)")
    ap.add_argument("--model", default="explicit", help="model kind of the preset arm")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as cache:
        os.environ["FLEXCONTROL_CACHE"] = cache
        from flexcontrol import Arm
        from flexcontrol.model.native import casadi_source
        from flexcontrol.mpc import shooting_batch

        arm = Arm.from_preset(model=args.model)
        dt = 0.01
        rng = np.random.default_rng(0)
        n, nq = args.stages, arm.nq
        X = np.c_[rng.uniform(-1, 1, (n, 2)), rng.uniform(-1e-3, 1e-3, (n, nq - 2)), rng.uniform(-1, 1, (n, nq))]
        U = rng.uniform(-0.5, 0.5, (n, 2))
        old, old_size, old_built = _baseline(arm, dt, args.steps)
        G, kinematic = shooting_batch.ode_jacobian_function(arm)
        new_size = len(casadi_source(G)) + len(shooting_batch.SENSITIVITY_C)
        t0 = time.perf_counter()
        new = shooting_batch.rk4_batch(arm, dt, args.steps)
        new_built = time.perf_counter() - t0
        a, b = old(X, U), new(X, U)
        rel = max(float(np.max(np.abs(p - q)) / np.max(np.abs(p))) for p, q in zip(a[1:], b[1:]))
        t_old, t_new = _per_call(old, X, U), _per_call(new, X, U)
    print(f"RK4 shooting map with Jacobians: {args.model} preset, {args.steps} step(s) per 10 ms, "
          f"{args.stages} stages per call (kinematic ODE: {kinematic})")
    print(f"{'library':<36}{'C source (kB)':>14}{'compile (s)':>13}{'per call (us)':>15}")
    print(f"{'baseline: unrolled Jacobian, -O2':<36}{old_size / 1024:>14.0f}{old_built:>13.1f}{t_old:>15.0f}")
    print(f"{'sensitivities on the ODE Jacobian':<36}{new_size / 1024:>14.0f}{new_built:>13.1f}{t_new:>15.0f}")
    print(f"ratios: compile {old_built / new_built:.1f}x, call {t_old / t_new:.2f}x; "
          f"largest relative Jacobian difference {rel:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
