"""Benchmark: the cost of a new arm of a known structure, with parametric model libraries.

For ``--arms`` arms that differ in EI, payload and damping (a Monte Carlo draw, an identification
candidate), measured in the same run on an empty compile cache:

* baseline  a library of each arm (its numbers as constants of the C code): one C compilation per
            arm, as every arm had before the parametric libraries;
* parametric ``Arm(...)._native``: one library per model kind and mode count (the first arm
            compiles it), each arm passing its numbers as a parameter vector.

Printed per model (explicit 2+2, exact-no-shortening 3+3): the wall time to the first forward
dynamics of all arms on each path, the ratio, and the per-state evaluation cost of both (the
parametric code cannot fold the numbers into its constants), with their agreement.

Usage::

    python benchmarks/bench_parametric.py            # 6 arms per model
    python benchmarks/bench_parametric.py --arms 3
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time

import numpy as np


def _arms(model: str, modes: int, n: int):
    import flexcontrol as fc
    from flexcontrol.model.parameters import with_modes

    p = with_modes(fc.ArmParameters.from_preset(), modes)
    out = []
    for k in range(n):
        f = 1.0 + 0.03 * (k + 1)
        link2 = dataclasses.replace(p.link2, flexural_rigidity=p.link2.flexural_rigidity * f, damping=(0.002 * k,) * modes)
        out.append(fc.Arm(dataclasses.replace(p, link2=link2, payload=dataclasses.replace(p.payload, mass=0.1 * f)),
                          model=model))
    return out


def _baseline(arm):
    from flexcontrol.model.compiled import BoundModel, CompiledModel

    fns = {"fd": arm.casadi_function("forward_dynamics"), "ode": arm.casadi_function("ode"),
           "mass": arm.casadi_function("mass_matrix"), "bias": arm.casadi_function("bias_forces")}
    return BoundModel(CompiledModel(f"fc_bench_{arm.model.replace('-', '_')}", fns))


def _per_state(nat, nq: int, rng) -> tuple[float, np.ndarray]:
    n = 20_000
    q, qd, u = rng.normal(size=(n, nq)) * 0.02, rng.normal(size=(n, nq)), rng.normal(size=(n, 2))
    nat.batch("fd", q[:10], qd[:10], u[:10])
    t = time.perf_counter()
    out = nat.batch("fd", q, qd, u)
    return (time.perf_counter() - t) / n, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", type=int, default=6)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["FLEXCONTROL_CACHE"] = cache
        for model, modes in (("explicit", 2), ("exact-no-shortening", 3)):
            arms = _arms(model, modes, args.arms)
            t = time.perf_counter()
            base = [_baseline(a) for a in arms]
            tb = time.perf_counter() - t
            t = time.perf_counter()
            par = [a._native for a in arms]
            tp = time.perf_counter() - t
            rng = np.random.default_rng(0)
            cb, ob = _per_state(base[-1], arms[-1].nq, rng)
            rng = np.random.default_rng(0)
            cp, op = _per_state(par[-1], arms[-1].nq, rng)
            agree = float(np.max(np.abs(ob - op)) / np.max(np.abs(ob)))
            print(f"{model} {modes}+{modes}, {args.arms} arms: libraries {tb:.2f} s (one per arm) -> {tp:.2f} s "
                  f"(parametric), ratio {tb / max(tp, 1e-9):.1f}; forward dynamics {1e6 * cb:.3f} -> {1e6 * cp:.3f} "
                  f"us/state; agreement {agree:.1e} (relative)")


if __name__ == "__main__":
    main()
