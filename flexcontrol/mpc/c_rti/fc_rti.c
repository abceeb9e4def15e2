/* Real-time iteration of the nonlinear MPC: linearisation (generated RK4 map), condensing, QP data,
 * DAQP solve, shift and fallback. The same computation as flexcontrol.mpc.rti.RealTimeIteration
 * with flexcontrol.mpc.dense.DenseQP (see README.md). Matrices are row-major unless noted. */
#include <math.h>
#include <string.h>
#include "api.h"
#include "utils.h"
#include "fc_model.h"
#include "fc_rti_data.h"
#include "fc_rti.h"

#define NX FC_NX
#define NU 2
#define N FC_N
#define NV FC_NV
#define NR FC_NROWS
#define NA (FC_NROWS - FC_NV)
#define BIG 1e30
#define SENSE_ACTIVE 1
#define SENSE_LOWER 2

/* linearisation trajectory and its sensitivities */
static double Xg[(N + 1) * NX], Ug[N * NU];
static double Am[N][NX * NX], Bm[N][NX * NU], rr[N][NX];
/* condensed prediction dX_k = Phi_k dx0 + G_k v + c_k and the QP */
static double Phi[N + 1][NX * NX], G[N + 1][NX * NV], cv[N + 1][NX], QG[N][NX * NV];
static double PG[NX * NV], Fx[NV * NX], Lx[NR * NX], xN[NX], zc[N][NX];
static double q0[NV], lo0[NR], hi0[NR];
/* DAQP's problem data (the workspace points into these) */
static double qpH[NV * NV], qpf[NV], qpA[NA > 0 ? NA * NV : 1], qpbu[NR], qpbl[NR];
static int qpsense[NR];
static DAQPWorkspace work;
static DAQPProblem qp;
static double sol_x[NV], sol_lam[NR];
static int daqp_ready = 0, daqp_solved = 0;
/* controller state */
static int have_traj, have_plan, have_sol, warm_valid, started, last_ok;
static long k_prep, plan_k, last_k, k0;
static double planU[N * NU], planX[(N + 1) * NX], Xs[(N + 1) * NX], Us[N * NU];
static double sol_y[NR], warm_y[NR], u_prev[NU], th0[2], T_tr;
/* work of the generated functions */
static casadi_int iw_rk4[FC_RK4_SZ_IW > 0 ? FC_RK4_SZ_IW : 1];
static casadi_real w_rk4[FC_RK4_SZ_W > 0 ? FC_RK4_SZ_W : 1];

int fc_rti_nx(void) { return NX; }
int fc_rti_horizon(void) { return N; }
double fc_rti_rate(void) { return FC_RATE; }

long fc_rti_sample(double t) {
  double k = nearbyint(t * FC_RATE);       /* round half to even, as Python's round */
  return k > 0.0 ? (long)k : 0;
}

/* ------------------------------------------------------------------ reference */
static double quintic(double s) {
  s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
  return pow(s, 3.0) * (10.0 - 15.0 * s + 6.0 * s * s);
}

static void start_transition(long k, const double *x) {
  started = 1;
  k0 = k;
  th0[0] = x[0];
  th0[1] = x[1];
  T_tr = fc_tr_duration;
#if FC_TR_STRETCH
  {
    double ratio = -HUGE_VAL;
    for (int j = 0; j < 2; ++j) {
      double d = fabs(fc_xref[0] - th0[0]) * fc_tr_dpr[j] + fabs(fc_xref[1] - th0[1]) * fc_tr_dpr[2 + j];
      double r = d / fc_tr_allowed[j];
      if (r > ratio) ratio = r;
    }
    T_tr = fc_tr_duration * (ratio > 1.0 ? sqrt(ratio) : 1.0);
  }
#endif
}

void fc_rti_reference(long k, double *xr) {
  memcpy(xr, fc_xref, sizeof(double) * NX);
#if FC_HAS_TRANSITION
  if (started) {
    double tau = (double)(k - k0) * FC_DT, f = 0.0;
    for (int i = 0; i < FC_TR_NIMP; ++i)
      f += fc_tr_amp[i] * (FC_TR_QUINTIC ? quintic((tau - fc_tr_delay[i]) / T_tr)
                                         : (tau - fc_tr_delay[i] >= 0.0 ? 1.0 : 0.0));
    for (int i = 0; i < 2; ++i) xr[i] = th0[i] + f * (fc_xref[i] - th0[i]);
  }
#else
  (void)k;
#endif
}

/* ------------------------------------------------------------------ small linear algebra */
static void matmul(const double *a, const double *b, double *c, int n, int m, int p, int pc) {
  /* c (n x pc, first p columns) = a (n x m) b (m x pc, first p columns) */
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < p; ++j) {
      double s = 0.0;
      for (int l = 0; l < m; ++l) s += a[i * m + l] * b[l * pc + j];
      c[i * pc + j] = s;
    }
}

static void rk4_map(const double *x, const double *u, double *xn, double *A, double *B) {
  const casadi_real *arg[FC_RK4_SZ_ARG];
  casadi_real *res[FC_RK4_SZ_RES];
  arg[0] = x;
  arg[1] = u;
  res[0] = xn;
  res[1] = A;
  res[2] = B;
  fc_rk4_step(arg, res, iw_rk4, w_rk4, 0);
}

static int all_finite(const double *v, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

/* ------------------------------------------------------------------ preparation */
static int linearise(void) {
  double xn[NX], Ac[NX * NX], Bc[NX * NU];
  for (int k = 0; k < N; ++k) {
    rk4_map(Xg + k * NX, Ug + k * NU, xn, Ac, Bc);      /* column-major Jacobians */
    for (int i = 0; i < NX; ++i) {
      for (int j = 0; j < NX; ++j) Am[k][i * NX + j] = Ac[j * NX + i];
      for (int j = 0; j < NU; ++j) Bm[k][i * NU + j] = Bc[j * NX + i];
      rr[k][i] = xn[i] - Xg[(k + 1) * NX + i];
    }
    if (!all_finite(Am[k], NX * NX) || !all_finite(Bm[k], NX * NU) || !all_finite(rr[k], NX)) return 0;
  }
  return 1;
}

static void predict(void) {
  memset(Phi[0], 0, sizeof Phi[0]);
  for (int i = 0; i < NX; ++i) Phi[0][i * NX + i] = 1.0;
  memset(G, 0, sizeof G);
  memset(cv[0], 0, sizeof cv[0]);
  for (int k = 0; k < N; ++k) {
    matmul(Am[k], Phi[k], Phi[k + 1], NX, NX, NX, NX);
    matmul(Am[k], G[k], G[k + 1], NX, NX, NU * k, NV);
    for (int i = 0; i < NX; ++i) {
      G[k + 1][i * NV + NU * k] = Bm[k][i * NU];
      G[k + 1][i * NV + NU * k + 1] = Bm[k][i * NU + 1];
      double s = 0.0;
      for (int j = 0; j < NX; ++j) s += Am[k][i * NX + j] * cv[k][j];
      cv[k + 1][i] = s + rr[k][i];
    }
  }
}

/* H = sum_k G_k' (dt W) G_k + G_N' P G_N + Hu (regularised), Fx, zc, xN */
static void hessian(double *H) {
  double cw[NX * NX];
  for (int i = 0; i < NX * NX; ++i) cw[i] = FC_DT * fc_W[i];
  memcpy(H, fc_Hu, sizeof(double) * NV * NV);
  memset(Fx, 0, sizeof Fx);
  for (int k = 1; k <= N; ++k) {
    const double *M = k < N ? cw : fc_P;
    double *QGk = k < N ? QG[k] : PG;
    int nc = NU * k;                                   /* columns of G_k that can be non-zero */
    matmul(M, G[k], QGk, NX, NX, nc, NV);
    for (int i = 0; i < nc; ++i) {
      for (int j = i; j < nc; ++j) {                  /* upper triangle (H is symmetric) */
        double s = 0.0;
        for (int l = 0; l < NX; ++l) s += G[k][l * NV + i] * QGk[l * NV + j];
        H[i * NV + j] += s;
      }
      for (int j = 0; j < NX; ++j) {
        double s = 0.0;
        for (int l = 0; l < NX; ++l) s += QGk[l * NV + i] * Phi[k][l * NX + j];
        Fx[i * NX + j] += s;
      }
    }
  }
  double dmax = 1.0;
  for (int i = 0; i < NV; ++i)                        /* the lower triangle: Hu's part averaged in */
    for (int j = 0; j < i; ++j) H[i * NV + j] = H[j * NV + i] = H[j * NV + i] + 0.5 * (fc_Hu[i * NV + j] - fc_Hu[j * NV + i]);
  for (int i = 0; i < NV; ++i) dmax = H[i * NV + i] > dmax ? H[i * NV + i] : dmax;
  for (int i = 0; i < NV; ++i) H[i * NV + i] += FC_REG * dmax;
  for (int i = 0; i < NV * NX; ++i) Fx[i] *= 2.0;
  for (int j = 0; j + 1 < N; ++j)
    for (int i = 0; i < NX; ++i) zc[j][i] = cv[j + 1][i] + Xg[(j + 1) * NX + i];
  for (int i = 0; i < NX; ++i) xN[i] = cv[N][i] + Xg[N * NX + i];
}

/* rows C G_k (constraint matrix, general rows) and C Phi_k (bound shift) of the bound groups */
static void constraint_rows(void) {
  memset(Lx, 0, sizeof Lx);
  for (int g = 0; g < FC_NBG; ++g) {
    int m = fc_bg_m[g];
    for (int s = 0; s < N; ++s)
      for (int i = 0; i < m; ++i) {
        const double *c = fc_Cb + (fc_bg_c0[g] + i) * NX;
        int row = fc_bg_row0[g] + s * m + i;
        double *a = qpA + (row - NV) * NV, *l = Lx + row * NX;
        /* C is sparse (selections, modal peaks): skip its zeros; G_(s+1) has 2 (s + 1) columns */
        memset(a, 0, sizeof(double) * NV);
        for (int p = 0; p < NX; ++p) {
          if (c[p] == 0.0) continue;
          for (int j = 0; j < NU * (s + 1); ++j) a[j] += c[p] * G[s + 1][p * NV + j];
          for (int j = 0; j < NX; ++j) l[j] += c[p] * Phi[s + 1][p * NX + j];
        }
      }
  }
}

/* the state-independent linear term and bounds for the reference from sample k */
static void qp_vectors(long k) {
  double Xr[(N + 1) * NX], d0[NV], e[NV], ex[NX];
  for (int j = 0; j <= N; ++j) fc_rti_reference(k + j, Xr + j * NX);
  for (int i = 0; i < NV; ++i) {
    d0[i] = Ug[i] - (i < NU ? u_prev[i] : Ug[i - NU]);
    e[i] = Ug[i] - fc_uref[i % NU];
  }
  for (int i = 0; i < NX; ++i) ex[i] = xN[i] - Xr[N * NX + i];
  for (int i = 0; i < NV; ++i) {
    double s = 0.0;
    for (int j = 0; j + 1 < N; ++j)                 /* 2 G_(j+1)' dt W (zc_j - zref_(j+1)) */
      for (int l = 0; l < NX; ++l) s += QG[j + 1][l * NV + i] * (zc[j][l] - Xr[(j + 1) * NX + l]);
    s *= 2.0;
    double t = 0.0;
    for (int l = 0; l < NX; ++l) t += PG[l * NV + i] * ex[l];
    s += 2.0 * t;
    for (int j = 0; j < NV; ++j) s += fc_Fu[i * NV + j] * e[j] + fc_Fd[i * NV + j] * d0[j];
    q0[i] = s;
  }
  for (int i = 0; i < NR; ++i) {
    lo0[i] = -BIG;
    hi0[i] = BIG;
  }
#if FC_HAS_UMAX
  for (int i = 0; i < NV; ++i) {
    lo0[i] = -fc_umax[i % NU] - Ug[i];
    hi0[i] = fc_umax[i % NU] - Ug[i];
  }
#endif
  for (int g = 0; g < FC_NBG; ++g) {
    int m = fc_bg_m[g];
    for (int s = 0; s < N; ++s)
      for (int i = 0; i < m; ++i) {
        int c = fc_bg_c0[g] + i, row = fc_bg_row0[g] + s * m + i;
        double v0 = 0.0;
        for (int p = 0; p < NX; ++p) v0 += (Xg[(s + 1) * NX + p] + cv[s + 1][p]) * fc_Cb[c * NX + p];
        double lo = fc_blo[c] - v0, hi = fc_bhi[c] - v0;
        lo0[row] = lo > -BIG ? lo : -BIG;
        hi0[row] = hi < BIG ? hi : BIG;
      }
  }
}

static void daqp_setup_once(void) {
  static double rho[NR], w[NR];
  c_float setup_time = 0.0;
  for (int i = 0; i < NV * NV; ++i) qpH[i] = (i % (NV + 1) == 0) ? 1.0 : 0.0;
  for (int i = 0; i < NR; ++i) {
    qpbu[i] = BIG;
    qpbl[i] = -BIG;
    qpsense[i] = fc_sense0[i];
    rho[i] = fc_rho_soft;
    w[i] = fc_w_soft;
  }
  memset(&work, 0, sizeof work);
  allocate_daqp_settings(&work);
  qp.n = NV;
  qp.m = NR;
  qp.ms = NV;
  qp.H = qpH;
  qp.f = qpf;
  qp.A = NA > 0 ? qpA : NULL;
  qp.bupper = qpbu;
  qp.blower = qpbl;
  qp.sense = qpsense;
  qp.break_points = NULL;
  qp.nh = 0;
  qp.problem_type = 0;
  daqp_ready = setup_daqp_main(&qp, &work, &setup_time, 0) >= 0;
  if (daqp_ready) {
    daqp_set_soft_weights(&work, rho, rho, w, w);
    work.settings->iter_limit = FC_ITER_LIMIT;
    work.settings->time_limit = FC_TIME_LIMIT;
  }
}

int fc_rti_prepare(long k) {
  if (!have_traj || !linearise()) {
    k_prep = -1;
    return 1;
  }
  predict();
  hessian(qpH);
  for (int i = 0; i < NV * NV; ++i) qpH[i] *= 2.0;
  constraint_rows();
  /* new H and A; the active set of the last solve is kept (as DAQP's Python update does) */
  qp.sense = daqp_solved ? work.sense : qpsense;
  daqp_update_ldp(DAQP_UPDATE_Rinv | DAQP_UPDATE_M | DAQP_UPDATE_sense, &work, &qp);
  qp_vectors(k);
  k_prep = k;
  return 0;
}

/* ------------------------------------------------------------------ feedback */
static void clip(double *u) {
#if FC_HAS_UMAX
  for (int i = 0; i < NU; ++i) u[i] = u[i] > fc_umax[i] ? fc_umax[i] : (u[i] < -fc_umax[i] ? -fc_umax[i] : u[i]);
#else
  (void)u;
#endif
}

static void fallback(long k, const double *x, double *u) {
  if (have_plan && k - plan_k >= 0 && k - plan_k < N && all_finite(planU + (k - plan_k) * NU, NU)) {
    u[0] = planU[(k - plan_k) * NU];
    u[1] = planU[(k - plan_k) * NU + 1];
  } else {
    double xr[NX];
    fc_rti_reference(k, xr);
    for (int i = 0; i < NU; ++i) {
      double s = 0.0;
      for (int j = 0; j < NX; ++j) s += -fc_K[i * NX + j] * (x[j] - xr[j]);
      u[i] = isfinite(s) ? s : 0.0;
    }
  }
  clip(u);
}

static int solve(const double *x) {
  double dx0[NX];
  for (int i = 0; i < NX; ++i) dx0[i] = x[i] - Xg[i];
  for (int i = 0; i < NV; ++i) {
    double s = 0.0;
    for (int j = 0; j < NX; ++j) s += Fx[i * NX + j] * dx0[j];
    qpf[i] = q0[i] + s;
  }
  for (int i = 0; i < NR; ++i) {
    double s = 0.0;
    for (int j = 0; j < NX; ++j) s += Lx[i * NX + j] * dx0[j];
    qpbl[i] = lo0[i] - s;
    qpbu[i] = hi0[i] - s;
    qpsense[i] = fc_sense0[i];
    if (warm_valid && warm_y[i] != 0.0) qpsense[i] |= SENSE_ACTIVE;
    if (warm_valid && warm_y[i] < 0.0) qpsense[i] |= SENSE_LOWER;
  }
  qp.sense = qpsense;
  daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d | DAQP_UPDATE_sense, &work, &qp);
  DAQPResult res = {sol_x, sol_lam, 0, 0, 0, 0, 0, 0, 0};
  daqp_solve(&res, &work);
  daqp_solved = 1;
  if (res.exitflag <= 0 || !all_finite(sol_x, NV)) return 0;
  for (int k = 0; k <= N; ++k)                         /* the plan: X = xbar + Phi dx0 + G v + c */
    for (int i = 0; i < NX; ++i) {
      double a = 0.0, b = 0.0;
      for (int j = 0; j < NX; ++j) a += Phi[k][i * NX + j] * dx0[j];
      for (int j = 0; j < NU * k; ++j) b += G[k][i * NV + j] * sol_x[j];
      Xs[k * NX + i] = Xg[k * NX + i] + (a + b + cv[k][i]);
    }
  for (int i = 0; i < NV; ++i) Us[i] = Ug[i] + sol_x[i];
  memcpy(sol_y, sol_lam, sizeof sol_y);
  have_sol = 1;
  return 1;
}

static void initial_guess(long k, const double *x) {
  (void)k;
  for (int j = 0; j <= N; ++j) memcpy(Xg + j * NX, x, sizeof(double) * NX);
  for (int j = 0; j < N; ++j) memcpy(Ug + j * NU, fc_uref, sizeof(double) * NU);
  warm_valid = 0;
  have_traj = 1;
}

/* the previous plan from sample k on (last state and torque held) */
static void traj_from_plan(long k) {
  for (int j = 0; j <= N; ++j) {
    long i = k - plan_k + j;
    i = i < N ? i : N;
    memcpy(Xg + j * NX, planX + i * NX, sizeof(double) * NX);
    if (j < N) memcpy(Ug + j * NU, planU + (i < N - 1 ? i : N - 1) * NU, sizeof(double) * NU);
  }
}

fc_rti_status fc_rti_feedback(long k, const double *x, double *u) {
  if (!started) start_transition(k, x);
  if (!have_traj || k_prep != k) {
    if (!have_traj || !have_plan) initial_guess(k, x);
    else traj_from_plan(k);
    fc_rti_prepare(k);
  }
  int ok = (k_prep == k) && daqp_ready && solve(x);
  if (ok) {
    memcpy(planU, Us, sizeof planU);
    memcpy(planX, Xs, sizeof planX);
    have_plan = 1;
    plan_k = k;
    u[0] = Us[0];
    u[1] = Us[1];
    clip(u);
  } else {
    fallback(k, x, u);
  }
  u_prev[0] = u[0];
  u_prev[1] = u[1];
  last_ok = ok;
  last_k = k;
  return ok ? FC_RTI_SOLVED : FC_RTI_FALLBACK;
}

/* ------------------------------------------------------------------ shift */
static void shift_plan(const double *X, const double *U) {
  double xn[NX], A[NX * NX], B[NX * NU];
  rk4_map(X + N * NX, U + (N - 1) * NU, xn, A, B);
  memmove(Xg, X + NX, sizeof(double) * N * NX);
  memcpy(Xg + N * NX, xn, sizeof xn);
  memmove(Ug, U + NU, sizeof(double) * (N - 1) * NU);
  memcpy(Ug + (N - 1) * NU, U + (N - 1) * NU, sizeof(double) * NU);
  have_traj = 1;
  warm_valid = have_sol;
  if (!have_sol) return;
  memcpy(warm_y, sol_y, sizeof warm_y);                /* each stage's multipliers one stage on */
  for (int g = 0; g < FC_NGROUP; ++g) {
    int r0 = fc_grp_row0[g], m = fc_grp_m[g];
    for (int s = 0; s < N; ++s) {
      int from = s + 1 < N ? s + 1 : N - 1;
      for (int i = 0; i < m; ++i) warm_y[r0 + s * m + i] = sol_y[r0 + from * m + i];
    }
  }
}

int fc_rti_shift(void) {
  static double X[(N + 1) * NX], U[N * NU];
  if (last_ok) {
    memcpy(X, Xs, sizeof X);
    memcpy(U, Us, sizeof U);
  } else if (have_plan && last_k + 1 - plan_k < N) {
    long s = last_k + 1 - plan_k;
    for (int j = 0; j <= N; ++j) {
      long i = s - 1 + j < N ? s - 1 + j : N;
      memcpy(X + j * NX, planX + i * NX, sizeof(double) * NX);
      if (j < N) memcpy(U + j * NU, planU + (i < N - 1 ? i : N - 1) * NU, sizeof(double) * NU);
    }
  } else {
    k_prep = -1;
    have_traj = 0;
    return 1;
  }
  shift_plan(X, U);
  return 0;
}

fc_rti_status fc_rti_step(double t, const double *x, double *u) {
  long k = fc_rti_sample(t);
  fc_rti_status st = fc_rti_feedback(k, x, u);
  if (fc_rti_shift() == 0) fc_rti_prepare(k + 1);
  return st;
}

int fc_rti_init(void) {
  if (!daqp_ready) daqp_setup_once();
  have_traj = have_plan = have_sol = warm_valid = started = last_ok = 0;
  k_prep = plan_k = last_k = -1;
  k0 = 0;
  u_prev[0] = u_prev[1] = 0.0;
  return daqp_ready ? 0 : -1;
}
