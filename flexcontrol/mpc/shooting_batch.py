"""The RK4 shooting map with its Jacobians over a batch of stages, in one compiled call.

:func:`rk4_batch` compiles ``(x, u) -> (x_next, dF/dx, dF/du)`` (:func:`~flexcontrol.mpc.base.rk4_step_function`,
the same CasADi expression, outputs densified) with a C loop over the stages that writes straight
into numpy arrays: the real-time iteration's linearisation then costs the generated code's
arithmetic alone (CasADi's mapped call adds the conversion of its outputs, about a third of the
preparation on the preset arm). Same code, same compiler flags (``-O2``) as the mapped
function: the same numbers.
"""

from __future__ import annotations

import ctypes
import weakref

import numpy as np

__all__ = ["rk4_batch"]

_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def rk4_batch(arm, dt: float, steps: int):
    """``f(X (n, nx), U (n, 2)) -> (Xn (n, nx), A (n, nx, nx), B (n, nx, 2))``, or None without a compiler.

    Parameters
    ----------
    arm : Arm
        The model.
    dt : float
        Sample period, s.
    steps : int
        RK4 steps per sample.

    Returns
    -------
    callable or None
    """
    import casadi as ca

    from flexcontrol.model.native import casadi_source, load_library
    from flexcontrol.mpc.base import rk4_step_function

    cache = _CACHE.setdefault(arm, {})
    key = (float(dt), int(steps))
    if key in cache:
        return cache[key]
    F = rk4_step_function(arm, dt, steps)
    nx = 2 * arm.nq
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", 2)
    G = ca.Function("fc_rk4_stage", [x, u], [ca.densify(o) for o in F(x, u)])
    loop = (f"int fc_rk4_batch(int n, const double* X, const double* U, double* xn, double* A, double* B) {{\n"
            f"  const casadi_real* arg[{max(G.sz_arg(), 2)}]; casadi_real* res[{max(G.sz_res(), 3)}];\n"
            f"  casadi_int iw[{G.sz_iw() + 1}]; casadi_real w[{G.sz_w() + 1}];\n  int k;\n"
            f"  for (k = 0; k < n; ++k) {{\n"
            f"    arg[0] = X + (long)k * {nx}; arg[1] = U + (long)k * 2;\n"
            f"    res[0] = xn + (long)k * {nx}; res[1] = A + (long)k * {nx * nx}; res[2] = B + (long)k * {2 * nx};\n"
            f"    if (fc_rk4_stage(arg, res, iw, w, 0)) return 1;\n  }}\n  return 0;\n}}\n")
    lib = load_library("fc_rk4_batch", casadi_source(G) + loop, ("fc_rk4_batch",), opt="-O2")
    cache[key] = None if lib is None else _caller(lib, nx)
    return cache[key]


def _caller(lib, nx: int):
    c = lib.fc_rk4_batch
    c.restype = ctypes.c_int
    c.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * 5

    def fn(X, U):
        X = np.ascontiguousarray(X, dtype=float)
        U = np.ascontiguousarray(U, dtype=float)
        n = X.shape[0]
        xn, A, B = np.empty((n, nx)), np.empty((n, nx, nx)), np.empty((n, 2, nx))
        if c(n, X.ctypes.data, U.ctypes.data, xn.ctypes.data, A.ctypes.data, B.ctypes.data):
            A.fill(np.nan)
        # CasADi's dense outputs are column-major: A[k] holds dF/dx transposed
        return xn, A.transpose(0, 2, 1), B.transpose(0, 2, 1)

    fn.library = lib       # kept alive with the function
    return fn
