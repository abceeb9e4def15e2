"""The RK4 shooting map with its Jacobians over a batch of stages, in one compiled call.

:func:`rk4_batch` compiles ``(x, u) -> (x_next, dF/dx, dF/du)``, the map of
:func:`~flexcontrol.mpc.base.rk4_step_function` (``steps`` classical RK4 steps over ``dt`` s with
the torque held), as a C loop over the stages that writes straight into numpy arrays: the
real-time iteration's linearisation then costs arithmetic alone.

The generated code is the model's ODE with its Jacobian ``d(xdot)/d(x, u)`` (CasADi, dense); the
loop carries the sensitivity ``S = dx/d(x0, u)`` through each RK4 stage,
``dk_i = f_x(x_i) S_i + [0 | f_u(x_i)]`` with ``S_i`` the stage's combination of ``S`` and the
previous ``dk``, exactly as the stages combine the states: the exact derivative of the discrete
map (not of the ODE's flow), the same quantity CasADi's ``jacobian`` of the unrolled steps gives,
evaluated in a different order (agreement to round-off, ``tests/mpc/test_rti_batch.py``). For
the models here ``xdot = (qd, qdd)``: only the rows of ``qdd`` are generated, and the rows of
``qd`` are copied. The unrolled expression is about ten times larger and grows with ``steps``;
``benchmarks/bench_rk4_batch.py`` measured 17.6 s against 1.5 s to compile on the preset arm
(one step, 481 against 232 us per call of 30 stages) and 201 s against 12 s on the exact model
with two steps. One library per arm: ``dt`` and ``steps`` are arguments.
"""

from __future__ import annotations

import ctypes
import weakref

import numpy as np

__all__ = ["rk4_batch", "ode_jacobian_function", "SENSITIVITY_C", "size_macros"]

_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()

#: C of one sample of RK4 steps with the sensitivities (see the module docstring); needs
#: ``fc_ode_jac`` (:func:`ode_jacobian_function`) and :func:`size_macros`. ``S`` is column-major
#: ``FC_NX x FC_NZ``: ``A`` then ``B``.
SENSITIVITY_C = r"""
static void fc_dk(const casadi_real* J, const casadi_real* S, casadi_real* dk) {
  /* dk = J_x S + [0 | J_u] (column-major, FC_NX x FC_NZ). With FC_KIN the state is (q, qd) and
   * xdot = (qd, qdd): J holds the FC_NR = FC_NX / 2 rows of qdd, and the rows of qd are S's own
   * (the same numbers as the full product with J's zeros and ones). */
  int i, j, l;
  for (j = 0; j < FC_NZ; ++j) {
    casadi_real* d = dk + FC_NX * j + (FC_NX - FC_NR);
    const casadi_real* sj = S + FC_NX * j;
    if (FC_KIN) for (i = 0; i < FC_NX - FC_NR; ++i) dk[FC_NX * j + i] = sj[FC_NR + i];
    for (i = 0; i < FC_NR; ++i) d[i] = j >= FC_NX ? J[i + FC_NR * j] : 0.0;
    for (l = 0; l < FC_NX; ++l) {
      const casadi_real s = sj[l];
      for (i = 0; i < FC_NR; ++i) d[i] += J[i + FC_NR * l] * s;
    }
  }
}

/* steps RK4 steps of dt / steps s from x0 with u held: xn, and S = d(xn)/d(x0, u) unless S is 0 */
static int fc_rk4_sens(int steps, double dt, const casadi_real* x0, const casadi_real* u, casadi_real* xn,
                       casadi_real* S, casadi_int* iw, casadi_real* w) {
  const casadi_real* arg[2]; casadi_real* res[2];
  casadi_real xs[FC_NX], k[FC_NX], acc[FC_NX], Ss[FC_NX * FC_NZ], dk[FC_NX * FC_NZ], accS[FC_NX * FC_NZ],
      J[FC_NR * FC_NZ];
  static const double c[4] = {0.0, 0.5, 0.5, 1.0}, wt[4] = {1.0, 2.0, 2.0, 1.0};
  const double h = dt / steps;
  int s, st, i;
  for (i = 0; i < FC_NX; ++i) xn[i] = x0[i];
  if (S) {
    for (i = 0; i < FC_NX * FC_NZ; ++i) S[i] = 0.0;
    for (i = 0; i < FC_NX; ++i) S[i + FC_NX * i] = 1.0;
  }
  for (s = 0; s < steps; ++s) {
    for (st = 0; st < 4; ++st) {
      const double a = c[st] * h;
      for (i = 0; i < FC_NX; ++i) xs[i] = st ? xn[i] + a * k[i] : xn[i];
      if (S) for (i = 0; i < FC_NX * FC_NZ; ++i) Ss[i] = st ? S[i] + a * dk[i] : S[i];
      arg[0] = xs; arg[1] = u; res[0] = k; res[1] = S ? J : 0;
      if (fc_ode_jac(arg, res, iw, w, 0)) return 1;
      for (i = 0; i < FC_NX; ++i) acc[i] = st ? acc[i] + wt[st] * k[i] : k[i];
      if (S) {
        fc_dk(J, Ss, dk);
        for (i = 0; i < FC_NX * FC_NZ; ++i) accS[i] = st ? accS[i] + wt[st] * dk[i] : dk[i];
      }
    }
    for (i = 0; i < FC_NX; ++i) xn[i] = xn[i] + h / 6.0 * acc[i];
    if (S) for (i = 0; i < FC_NX * FC_NZ; ++i) S[i] = S[i] + h / 6.0 * accS[i];
  }
  return 0;
}
"""

_BATCH_C = r"""
int fc_rk4_batch(int n, int steps, double dt, int jac, const double* X, const double* U, double* xn, double* S) {
  casadi_int iw[FC_SZ_IW]; casadi_real w[FC_SZ_W];
  int k;
  for (k = 0; k < n; ++k)
    if (fc_rk4_sens(steps, dt, X + (long)k * FC_NX, U + (long)k * FC_NU, xn + (long)k * FC_NX,
                    jac ? S + (long)k * FC_NX * FC_NZ : 0, iw, w)) return 1;
  return 0;
}
"""


def ode_jacobian_function(arm):
    """CasADi ``fc_ode_jac(x, u) -> (xdot, J)`` of ``arm``'s ODE (SX, dense outputs) and whether
    it is kinematic.

    ``J = d(xdot)/d(x, u)``; when ``xdot``'s first half is the state's second half (``x = (q, qd)``,
    ``xdot = (qd, qdd)``: every model here) only the rows of ``qdd`` (the second half) are
    generated, and the flag is True.
    """
    import casadi as ca

    f = arm.casadi_function("ode")
    nx = 2 * arm.nq
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", 2)
    xd = f(x, u)
    z = ca.vertcat(x, u)
    top = ca.densify(ca.jacobian(xd[:nx // 2], z))
    kinematic = bool(top.is_constant()) and np.array_equal(
        np.array(ca.DM(top)), np.hstack([np.zeros((nx // 2, nx // 2)), np.eye(nx // 2), np.zeros((nx // 2, 2))]))
    rows = xd[nx // 2:] if kinematic else xd
    return ca.Function("fc_ode_jac", [x, u], [xd, ca.densify(ca.jacobian(rows, z))]), kinematic


def size_macros(nx: int, kinematic: bool, nu: int = 2) -> str:
    """The size macros of :data:`SENSITIVITY_C` (FC_NX, FC_NU, FC_NZ, FC_NR rows of J, FC_KIN)."""
    return (f"#define FC_NX {nx}\n#define FC_NU {nu}\n#define FC_NZ {nx + nu}\n"
            f"#define FC_NR {nx // 2 if kinematic else nx}\n#define FC_KIN {int(kinematic)}\n")


def rk4_batch(arm, dt: float, steps: int):
    """``f(X (n, nx), U (n, 2)) -> (Xn (n, nx), A (n, nx, nx), B (n, nx, 2))``, or None without a compiler.

    ``f(X, U, jacobians=False)`` returns ``Xn`` alone (the sensitivities are not computed).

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
    if arm not in _CACHE:
        _CACHE[arm] = _library(arm)      # one library per arm (None without a compiler)
    lib = _CACHE[arm]
    return None if lib is None else _caller(lib, 2 * arm.nq, float(dt), int(steps))


def _library(arm):
    from flexcontrol.model.native import casadi_source, load_library

    G, kinematic = ode_jacobian_function(arm)
    sizes = size_macros(2 * arm.nq, kinematic) + f"#define FC_SZ_IW {G.sz_iw() + 1}\n#define FC_SZ_W {G.sz_w() + 1}\n"
    return load_library("fc_rk4_batch", casadi_source(G) + sizes + SENSITIVITY_C + _BATCH_C, ("fc_rk4_batch",),
                        opt="-O3")


def _caller(lib, nx: int, dt: float, steps: int):
    c = lib.fc_rk4_batch
    c.restype = ctypes.c_int
    c.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_int] + [ctypes.c_void_p] * 4

    def fn(X, U, jacobians: bool = True):
        X = np.ascontiguousarray(X, dtype=float)
        U = np.ascontiguousarray(U, dtype=float)
        n = X.shape[0]
        xn = np.empty((n, nx))
        S = np.empty((n, nx + 2, nx)) if jacobians else xn
        if c(n, steps, dt, int(jacobians), X.ctypes.data, U.ctypes.data, xn.ctypes.data, S.ctypes.data):
            xn.fill(np.nan)
            S.fill(np.nan)
        if not jacobians:
            return xn
        # S[k] holds d(xn)/d(x0, u) column by column: its transpose's blocks are A and B
        return xn, S[:, :nx].transpose(0, 2, 1), S[:, nx:].transpose(0, 2, 1)

    fn.library = lib       # kept alive with the function
    return fn
