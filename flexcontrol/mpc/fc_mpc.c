/* Linear MPC step: QP data from the state, warm start, OSQP solve, fallback. */
#include <math.h>
#include <string.h>
#include "osqp.h"
#include "fc_workspace.h"
#include "fc_mpc.h"
#include "fc_mpc_data.h"

static double fc_uprev[2];
static double fc_xs[FC_NVAR], fc_ys[FC_NROWS], fc_plan[2 * FC_N];
static int fc_have_prev = 0, fc_plan_age = -1;

void fc_mpc_reset(void) {
  fc_uprev[0] = fc_uprev[1] = 0.0;
  fc_have_prev = 0;
  fc_plan_age = -1;
  osqp_cold_start(&fc_solver);
}

int fc_mpc_nx(void) { return FC_NX; }
int fc_mpc_horizon(void) { return FC_N; }

/* v = v0 + M w, M row-major (n x FC_NIN), w = (x, x_ref, u_prev) */
static void affine(const double *v0, const double *M, const double *w, double *v, int n) {
  for (int i = 0; i < n; ++i) {
    double s = v0[i];
    const double *row = M + (long)i * FC_NIN;
    for (int j = 0; j < FC_NIN; ++j) s += row[j] * w[j];
    v[i] = s;
  }
}

static double clip(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

int fc_mpc_step(const double *x, const double *x_ref, double *u) {
  double w[FC_NIN], q[FC_NVAR], l[FC_NROWS], up[FC_NROWS];
  memcpy(w, x, sizeof(double) * FC_NX);
  memcpy(w + FC_NX, x_ref, sizeof(double) * FC_NX);
  w[2 * FC_NX] = fc_uprev[0];
  w[2 * FC_NX + 1] = fc_uprev[1];
  affine(fc_q0, fc_Q, w, q, FC_NVAR);
  affine(fc_l0, fc_L, w, l, FC_NROWS);
  affine(fc_u0, fc_U, w, up, FC_NROWS);
  osqp_update_data_vec(&fc_solver, q, l, up);
  if (fc_have_prev) {
    /* the previous solution shifted by the samples since it was found (the one-sample shift
       applied that many times: the last stage is held) */
    double xw[FC_NVAR], yw[FC_NROWS], tx[FC_NVAR], ty[FC_NROWS];
    memcpy(xw, fc_xs, sizeof xw);
    memcpy(yw, fc_ys, sizeof yw);
    for (int s = 0; s <= fc_plan_age && s < FC_N; ++s) {
      for (int i = 0; i < FC_NVAR; ++i) tx[i] = xw[fc_ix[i]];
      for (int i = 0; i < FC_NROWS; ++i) ty[i] = yw[fc_iy[i]];
      memcpy(xw, tx, sizeof xw);
      memcpy(yw, ty, sizeof yw);
    }
    osqp_warm_start(&fc_solver, xw, yw);
  }
  osqp_solve(&fc_solver);
  OSQPInt st = fc_solver.info->status_val;
  int ok = (st == OSQP_SOLVED || st == OSQP_SOLVED_INACCURATE);
  const OSQPFloat *sx = fc_solver.solution->x;
  for (int i = 0; ok && i < FC_NVAR; ++i) ok = isfinite(sx[i]);
  if (ok) {
    memcpy(fc_xs, sx, sizeof(double) * FC_NVAR);
    memcpy(fc_ys, fc_solver.solution->y, sizeof(double) * FC_NROWS);
    memcpy(fc_plan, sx, sizeof(double) * 2 * FC_N);
    fc_have_prev = 1;
    fc_plan_age = 0;
    u[0] = fc_plan[0];
    u[1] = fc_plan[1];
  } else if (fc_plan_age >= 0 && fc_plan_age + 1 < FC_N) {
    fc_plan_age += 1;
    u[0] = fc_plan[2 * fc_plan_age];
    u[1] = fc_plan[2 * fc_plan_age + 1];
  } else {
    if (fc_plan_age >= 0) fc_plan_age += 1;
    for (int i = 0; i < 2; ++i) {
      double s = 0.0;
      for (int j = 0; j < FC_NX; ++j) s -= fc_K[i * FC_NX + j] * (x[j] - x_ref[j]);
      u[i] = isfinite(s) ? s : 0.0;
    }
  }
  if (FC_HAS_UMAX) {
    u[0] = clip(u[0], fc_umax[0]);
    u[1] = clip(u[1], fc_umax[1]);
  }
  fc_uprev[0] = u[0];
  fc_uprev[1] = u[1];
  return ok ? 0 : 1;
}
