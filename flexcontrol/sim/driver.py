"""C source of the compiled integrator driver (fixed-step RK4 and adaptive DOP853).

The Dormand-Prince 8(5,3) tableau and error estimator are those of SciPy's ``DOP853``
(Hairer, Norsett & Wanner, *Solving ODEs I*, II.10), taken from
``scipy.integrate._ivp.dop853_coefficients`` when the source is generated, so the compiled
integrator and SciPy's agree step for step up to round-off. Step-size control follows SciPy
(safety 0.9, factors in [0.2, 10], exponent -1/8).

The driver integrates ``xdot = f(x, u)`` over an output grid ``t_0 < ... < t_{n-1}``; on each
interval the torque is held (zero-order hold). With a gain matrix the torque of interval k is
``sat(u_ff,k - K (x(t_k) - x_ref,k))``: a sampled-data linear state feedback computed in C.
After each accepted step the state is checked: non-finite values (divergence, or an inertia
matrix that lost positive definiteness) and tip deflections beyond the validity limit end the
run with a status code and the time.
"""

from __future__ import annotations

import numpy as np

STATUS_MESSAGES = {
    0: "integration finished",
    1: "state became non-finite (divergence, or B(q) no longer positive definite)",
    2: "tip deflection left the model's validity region",
    3: "maximum number of steps reached",
    4: "step size fell below the minimum",
    5: "model evaluation failed",
}


def _arr(name: str, values) -> str:
    vals = ", ".join(repr(float(v)) for v in np.ravel(values))
    return f"static const double {name}[] = {{{vals}}};"


def driver_source(fn_name: str, nx: int, nu: int, sz_arg: int, sz_res: int, sz_iw: int, sz_w: int) -> str:
    """C source of the driver for CasADi function ``fn_name(x[nx], u[nu]) -> xdot[nx]``."""
    from scipy.integrate._ivp import dop853_coefficients as dc

    ns = dc.N_STAGES
    A = dc.A[:ns, :ns]
    B = dc.B
    C = dc.C[:ns]
    E3 = dc.E3
    E5 = dc.E5
    nq = nx // 2
    return f"""
/* ---- flexcontrol integrator driver ---- */
#include <math.h>
#include <string.h>
#define FC_NX {nx}
#define FC_NU {nu}
#define FC_NQ {nq}
#define FC_NS {ns}
{_arr("FC_A", A)}
{_arr("FC_B", B)}
{_arr("FC_C", C)}
{_arr("FC_E3", E3)}
{_arr("FC_E5", E5)}

typedef struct {{
  double rtol, atol, h0, hmax, hmin;
  long max_steps;
  int method;      /* 0: DOP853 adaptive, 1: RK4 fixed step */
  int substeps;    /* RK4 steps per output interval */
  int n1;          /* modes of link 1 */
  double defl_lim[2];
  double phie[FC_NQ];
}} fc_opts;

static const casadi_real* fc_arg[{max(sz_arg, 2)}];
static casadi_real* fc_res[{max(sz_res, 1)}];
static casadi_int fc_iw[{sz_iw + 1}];
static casadi_real fc_w[{sz_w + 1}];

static int fc_f(const double* x, const double* u, double* dx) {{
  fc_arg[0] = x; fc_arg[1] = u; fc_res[0] = dx;
  return {fn_name}(fc_arg, fc_res, fc_iw, fc_w, 0);
}}

static int fc_check(const double* x, const fc_opts* o) {{
  int i;
  double w1 = 0.0, w2 = 0.0;
  for (i = 0; i < FC_NX; ++i) if (!isfinite(x[i])) return 1;
  for (i = 0; i < o->n1; ++i) w1 += o->phie[i] * x[2 + i];
  for (i = o->n1; i < FC_NQ - 2; ++i) w2 += o->phie[i] * x[2 + i];
  if (fabs(w1) > o->defl_lim[0] || fabs(w2) > o->defl_lim[1]) return 2;
  return 0;
}}

/* one RK4 step */
static int fc_rk4(double* x, const double* u, double h, long* nfev) {{
  double k1[FC_NX], k2[FC_NX], k3[FC_NX], k4[FC_NX], y[FC_NX];
  int i;
  if (fc_f(x, u, k1)) return 5;
  for (i = 0; i < FC_NX; ++i) y[i] = x[i] + 0.5 * h * k1[i];
  if (fc_f(y, u, k2)) return 5;
  for (i = 0; i < FC_NX; ++i) y[i] = x[i] + 0.5 * h * k2[i];
  if (fc_f(y, u, k3)) return 5;
  for (i = 0; i < FC_NX; ++i) y[i] = x[i] + h * k3[i];
  if (fc_f(y, u, k4)) return 5;
  for (i = 0; i < FC_NX; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  *nfev += 4;
  return 0;
}}

/* adaptive DOP853 over [t0, t1] with u held; h carried across calls */
static int fc_dop853(double* x, const double* u, double t0, double t1, double* h, const fc_opts* o,
                     long* nsteps, long* nfev, long* nrej, double* tfail) {{
  double K[FC_NS + 1][FC_NX], y[FC_NX], ynew[FC_NX];
  double t = t0;
  int i, s, j, st;
  if (fc_f(x, u, K[0])) {{ *tfail = t; return 5; }}
  *nfev += 1;
  while (t < t1) {{
    double hh = *h, err5, err3, e5, e3, sc, errn, fac;
    int last = 0;
    if (hh > o->hmax) hh = o->hmax;
    if (t + hh >= t1 || t + 1.01 * hh >= t1) {{ hh = t1 - t; last = 1; }}
    if (hh < o->hmin && !last) {{ *tfail = t; return 4; }}
    if (*nsteps >= o->max_steps) {{ *tfail = t; return 3; }}
    for (s = 1; s < FC_NS; ++s) {{
      for (i = 0; i < FC_NX; ++i) {{
        double acc = 0.0;
        for (j = 0; j < s; ++j) acc += FC_A[s * FC_NS + j] * K[j][i];
        y[i] = x[i] + hh * acc;
      }}
      if (fc_f(y, u, K[s])) {{ *tfail = t; return 5; }}
    }}
    for (i = 0; i < FC_NX; ++i) {{
      double acc = 0.0;
      for (j = 0; j < FC_NS; ++j) acc += FC_B[j] * K[j][i];
      ynew[i] = x[i] + hh * acc;
    }}
    if (fc_f(ynew, u, K[FC_NS])) {{ *tfail = t; return 5; }}
    *nfev += FC_NS;
    err5 = 0.0; err3 = 0.0;
    for (i = 0; i < FC_NX; ++i) {{
      double a = fabs(x[i]), b = fabs(ynew[i]);
      sc = o->atol + (a > b ? a : b) * o->rtol;
      e5 = 0.0; e3 = 0.0;
      for (j = 0; j <= FC_NS; ++j) {{ e5 += FC_E5[j] * K[j][i]; e3 += FC_E3[j] * K[j][i]; }}
      e5 /= sc; e3 /= sc;
      err5 += e5 * e5; err3 += e3 * e3;
    }}
    if (err5 == 0.0 && err3 == 0.0) errn = 0.0;
    else errn = fabs(hh) * err5 / sqrt((err5 + 0.01 * err3) * FC_NX);
    if (!isfinite(errn)) errn = 1e300;
    if (errn < 1.0) {{
      fac = (errn == 0.0) ? 10.0 : 0.9 * pow(errn, -1.0 / 8.0);
      if (fac > 10.0) fac = 10.0;
      t = last ? t1 : t + hh;
      memcpy(x, ynew, sizeof(ynew));
      memcpy(K[0], K[FC_NS], sizeof(ynew));
      *nsteps += 1;
      if (!last || hh * fac > *h) *h = hh * fac;
      if ((st = fc_check(x, o))) {{ *tfail = t; return st; }}
    }} else {{
      fac = 0.9 * pow(errn, -1.0 / 8.0);
      if (fac < 0.2) fac = 0.2;
      *h = hh * fac;
      *nrej += 1;
      if (*h < o->hmin) {{ *tfail = t; return 4; }}
    }}
  }}
  return 0;
}}

/* Batched model evaluation: out[k] = f(x[k], u[k]) for k < n (row-major arrays). */
int fc_ode_batch(int n, const double* x, const double* u, double* out) {{
  int k;
  for (k = 0; k < n; ++k)
    if (fc_f(x + (long)k * FC_NX, u + (long)k * FC_NU, out + (long)k * FC_NX)) return 5;
  return 0;
}}

/* Integrate over the output grid. Returns the status; *n_done = number of grid points filled. */
int fc_simulate(int n_out, const double* tgrid, const double* x0, const double* uff,
                const double* gain, const double* xref, const double* umax, const fc_opts* o,
                double* X, double* U, long* stats, double* tfail, int* n_done) {{
  double x[FC_NX], u[FC_NU], h = o->h0;
  int k, i, j, st = 0;
  long nsteps = 0, nfev = 0, nrej = 0;
  memcpy(x, x0, sizeof(x));
  memcpy(X, x, sizeof(x));
  *n_done = 1;
  *tfail = tgrid[0];
  if ((st = fc_check(x, o))) {{ stats[0] = 0; stats[1] = 0; stats[2] = 0; return st; }}
  for (k = 0; k + 1 < n_out; ++k) {{
    double t0 = tgrid[k], t1 = tgrid[k + 1];
    for (j = 0; j < FC_NU; ++j) {{
      double uj = uff ? uff[k * FC_NU + j] : 0.0;
      if (gain) {{
        for (i = 0; i < FC_NX; ++i) uj -= gain[j * FC_NX + i] * (x[i] - (xref ? xref[k * FC_NX + i] : 0.0));
      }}
      if (umax) {{ if (uj > umax[j]) uj = umax[j]; if (uj < -umax[j]) uj = -umax[j]; }}
      u[j] = uj;
    }}
    memcpy(U + k * FC_NU, u, sizeof(u));
    if (o->method == 1) {{
      double hh = (t1 - t0) / o->substeps;
      for (i = 0; i < o->substeps; ++i) {{
        if ((st = fc_rk4(x, u, hh, &nfev))) {{ *tfail = t0 + i * hh; break; }}
        nsteps += 1;
        if ((st = fc_check(x, o))) {{ *tfail = t0 + (i + 1) * hh; break; }}
      }}
    }} else {{
      st = fc_dop853(x, u, t0, t1, &h, o, &nsteps, &nfev, &nrej, tfail);
    }}
    if (st) break;
    memcpy(X + (k + 1) * FC_NX, x, sizeof(x));
    *n_done = k + 2;
  }}
  stats[0] = nsteps; stats[1] = nfev; stats[2] = nrej;
  return st;
}}
"""
