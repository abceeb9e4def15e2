/* flexcontrol integrator driver: fixed-step RK4 and adaptive Dormand-Prince 8(5,3).
 *
 * The DOP853 tableau and error estimator are those of SciPy's DOP853 (Hairer, Norsett & Wanner,
 * Solving ODEs I, II.10; scipy/integrate/_ivp/dop853_coefficients.py); step-size control follows
 * SciPy (safety 0.9, factors in [0.2, 10], exponent -1/8). fc_tableau() returns the constants so
 * that the tests can compare them with SciPy's.
 *
 * The model is reached through function pointers (the arm's compiled library): ode(x, u) ->
 * xdot and mass(q) -> B (column-major). On each interval [t_k, t_k+1] the torque is held:
 * u = sat(U[k] + uff[k] + ufb[k - d] - gain (x(t_(k-d)) - xref[k - d])) (d = delay; no feedback term
 * for k < d; ufb NULL: 0), where U[k] is the caller's controller output
 * (zero without one); the applied torque is written back to U[k]. With a current loop
 * (lag[j] = a_j > 0, 1/s) the joint torque follows that command through tau' = a (u - tau): on
 * the interval tau(t) = u + (tau_k - u) exp(-a (t - t_k)), evaluated exactly at every stage time;
 * tau_k is carried from interval to interval in the run (tau, starting from its initial value).
 *
 * A linear dynamic controller (ldc_A non-NULL; an observer-based design such as LQG) replaces
 * U[k] by its output at sample k: y = Cy x + noise_k (quantised to res where res > 0), dy = y - ylin,
 * v = Cc xi + Dc dy + f_k, xi <- Ac xi + Bc dy + e_k; the command g v is applied at once, or one
 * sample late with ldc_delay (0 before the first command), before feedforward and saturation.
 *
 * Model validity: every accepted step checks finiteness, the joint ranges (if enabled), the tip
 * deflections against their
 * limits and the positive definiteness of B(q) (a Cholesky factorisation). A trial step whose
 * stage state has a B that is not positive definite is rejected; when the step size then falls
 * below its minimum, the run ends "model invalid" (not "step size").
 */
#include <math.h>
#include <string.h>

#define FC_MAXX 64
#define FC_NS 12
/* B(q) counts as positive definite when its diagonally scaled form S B S (S = diag(B)^-1/2, unit
 * diagonal, free of the mixed units kg m^2 / kg m / kg) has its smallest eigenvalue above
 * FC_PD_TOL, tested by a Cholesky factorisation of S B S - FC_PD_TOL I. The benchmark arm has
 * 8.7e-4 at rest; at a scaled condition number above 1e8 the accelerations lose more than half
 * of a double's 16 digits and the model has broken down numerically. */
#define FC_PD_TOL 1e-8

/* @FC_STATUS_ENUM@ (generated from flexcontrol.sim.status.DriverCode) */

typedef int (*fc_ode_t)(const double* x, const double* u, const double* p, double* xdot);
typedef int (*fc_mass_t)(const double* q, const double* p, double* B);

typedef struct {
  double rtol, atol, h0, hmax, hmin;
  long max_steps;
  int nx, nq, n1, method, substeps; /* method 0: DOP853, 1: RK4 with substeps per interval */
  double defl_lim[2];
  double phie[FC_MAXX];
  fc_ode_t ode;
  fc_mass_t mass;
  int joint_limits;    /* 1: theta_i must stay in [theta_lo[i], theta_hi[i]] (0, e.g. zeroed: unchecked) */
  double theta_lo[2], theta_hi[2];
  double lag[2];       /* current-loop rate a_j = 2 pi f_c, 1/s; 0: the torque is the command */
  const double* params; /* the model's parameter vector (NULL: a model without one) */
} fc_opts;

typedef struct {
  const fc_opts* o;
  int n_out;
  const double* tgrid; /* n_out */
  double* X;           /* n_out x nx, row-major; X[0] = initial state */
  double* U;           /* (n_out - 1) x 2: controller output in, applied torque out */
  const double* uff;   /* (n_out - 1) x 2 or NULL */
  const double* gain;  /* 2 x nx or NULL */
  const double* xref;  /* (n_out - 1) x nx or NULL */
  const double* umax;  /* 2 or NULL */
  double h;            /* current step size (DOP853) */
  long stats[3];       /* steps, function evaluations, rejected steps */
  double t_last;       /* time of the last accepted state (on failure) */
  double xfail[FC_MAXX]; /* state at which the failure was found */
  int n_done;          /* rows of X filled */
  int partial;         /* 1 if the last row of X is the state at t_last inside an interval */
  const double* ufb;   /* (n_out - 1) x 2 or NULL: affine part of the feedback, delayed with it */
  int delay;           /* samples between a state and the feedback torque computed from it */
  double tau[2];       /* joint torque of the drives at the start of the current interval (lag) */
  double tk;           /* start time of the current interval */
  int lagged;          /* 1 if a drive has a current loop (o->lag) */
  int nc, ny;          /* linear dynamic controller: state and measurement sizes */
  const double* ldc_A; /* nc x nc (NULL: no such controller) */
  const double* ldc_B; /* nc x ny */
  const double* ldc_C; /* 2 x nc */
  const double* ldc_D; /* 2 x ny */
  const double* ldc_e; /* (n_out - 1) x nc */
  const double* ldc_f; /* (n_out - 1) x 2 */
  const double* ldc_Cy;    /* ny x nx */
  const double* ldc_noise; /* (n_out - 1) x ny or NULL */
  const double* ldc_res;   /* ny quantisation steps (0: none) */
  const double* ldc_ylin;  /* ny */
  const double* ldc_g;     /* 2 torque gains */
  double* ldc_xi;          /* nc: the controller's state, updated */
  int ldc_delay;
  double ldc_prev[2];
} fc_run;

static const double FC_A[] = {
  0.0, 0.0, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.05260015195876773, 0.0, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.0197250569845379, 0.0591751709536137, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.02958758547680685, 0.0, 0.08876275643042054, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792,
  0.0, 0.0, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.037037037037037035, 0.0, 0.0, 0.17082860872947386,
  0.12546768756682242, 0.0, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.037109375, 0.0, 0.0, 0.17025221101954405,
  0.06021653898045596, -0.017578125, 0.0, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.03709200011850479, 0.0, 0.0, 0.17038392571223998,
  0.10726203044637328, -0.015319437748624402, 0.008273789163814023, 0.0,
  0.0, 0.0, 0.0, 0.0,
  0.6241109587160757, 0.0, 0.0, -3.3608926294469414,
  -0.868219346841726, 27.59209969944671, 20.154067550477894, -43.48988418106996,
  0.0, 0.0, 0.0, 0.0,
  0.47766253643826434, 0.0, 0.0, -2.4881146199716677,
  -0.590290826836843, 21.230051448181193, 15.279233632882423, -33.28821096898486,
  -0.020331201708508627, 0.0, 0.0, 0.0,
  -0.9371424300859873, 0.0, 0.0, 5.186372428844064,
  1.0914373489967295, -8.149787010746927, -18.52006565999696, 22.739487099350505,
  2.4936055526796523, -3.0467644718982196, 0.0, 0.0,
  2.273310147516538, 0.0, 0.0, -10.53449546673725,
  -2.0008720582248625, -17.9589318631188, 27.94888452941996, -2.8589982771350235,
  -8.87285693353063, 12.360567175794303, 0.6433927460157636, 0.0};
static const double FC_B[] = {
  0.054293734116568765, 0.0, 0.0, 0.0,
  0.0, 4.450312892752409, 1.8915178993145003, -5.801203960010585,
  0.3111643669578199, -0.1521609496625161, 0.20136540080403034, 0.04471061572777259};
static const double FC_C[] = {
  0.0, 0.05260015195876773, 0.0789002279381516, 0.1183503419072274,
  0.2816496580927726, 0.3333333333333333, 0.25, 0.3076923076923077,
  0.6512820512820513, 0.6, 0.8571428571428571, 1.0};
static const double FC_E3[] = {
  -0.18980075407240762, 0.0, 0.0, 0.0,
  0.0, 4.450312892752409, 1.8915178993145003, -5.801203960010585,
  -0.4226823213237919, -0.1521609496625161, 0.20136540080403034, 0.02265179219836082,
  0.0};
static const double FC_E5[] = {
  0.01312004499419488, 0.0, 0.0, 0.0,
  0.0, -1.2251564463762044, -0.4957589496572502, 1.6643771824549864,
  -0.35032884874997366, 0.3341791187130175, 0.08192320648511571, -0.022355307863886294,
  0.0};

void fc_tableau(double* A, double* B, double* C, double* E3, double* E5) {
  memcpy(A, FC_A, sizeof(FC_A)); memcpy(B, FC_B, sizeof(FC_B)); memcpy(C, FC_C, sizeof(FC_C));
  memcpy(E3, FC_E3, sizeof(FC_E3)); memcpy(E5, FC_E5, sizeof(FC_E5));
}

/* 1 if B(q) is positive definite in the sense of FC_PD_TOL */
static int fc_pd(const fc_opts* o, const double* x) {
  double B[FC_MAXX * FC_MAXX], sc[FC_MAXX];
  int n = o->nq, i, j, k;
  if (o->mass == 0) return 1;
  if (o->mass(x, o->params, B)) return 0;
  for (j = 0; j < n; ++j) {
    if (!(B[j * n + j] > 0.0)) return 0;
    sc[j] = 1.0 / sqrt(B[j * n + j]);
  }
  for (j = 0; j < n; ++j)
    for (i = 0; i < n; ++i) B[j * n + i] *= sc[i] * sc[j];
  for (j = 0; j < n; ++j) {
    double s = B[j * n + j] - FC_PD_TOL;
    for (k = 0; k < j; ++k) s -= B[j * n + k] * B[j * n + k];
    if (!(s > 0.0)) return 0;
    s = sqrt(s);
    B[j * n + j] = s;
    for (i = j + 1; i < n; ++i) {
      double r = B[i * n + j];
      for (k = 0; k < j; ++k) r -= B[i * n + k] * B[j * n + k];
      B[i * n + j] = r / s;
    }
  }
  return 1;
}

static int fc_finite(const double* x, int n) {
  int i;
  for (i = 0; i < n; ++i) if (!isfinite(x[i])) return 0;
  return 1;
}

static int fc_check(const double* x, const fc_opts* o) {
  int i;
  double w1 = 0.0, w2 = 0.0;
  if (!fc_finite(x, o->nx)) return FC_NONFINITE;
  if (o->joint_limits)
    for (i = 0; i < 2; ++i) if (x[i] < o->theta_lo[i] || x[i] > o->theta_hi[i]) return FC_JOINT_LIMIT;
  for (i = 0; i < o->n1; ++i) w1 += o->phie[i] * x[2 + i];
  for (i = o->n1; i < o->nq - 2; ++i) w2 += o->phie[i] * x[2 + i];
  if (fabs(w1) > o->defl_lim[0] || fabs(w2) > o->defl_lim[1]) return FC_DEFLECTION;
  if (!fc_pd(o, x)) return FC_NOT_PD;
  return FC_OK;
}

/* the joint torque at time t of the interval whose held command is u (see the header) */
static const double* fc_input(const fc_run* r, const double* u, double t, double* buf) {
  int j;
  if (!r->lagged) return u;
  for (j = 0; j < 2; ++j)
    buf[j] = r->o->lag[j] > 0.0 ? u[j] + (r->tau[j] - u[j]) * exp(-r->o->lag[j] * (t - r->tk)) : u[j];
  return buf;
}

/* derivative at a stage; FC_NOT_PD if it is non-finite because B(y) is not positive definite */
static int fc_stage(const fc_run* r, const double* y, const double* u, double t, double* k, double* xfail) {
  const fc_opts* o = r->o;
  double buf[2];
  if (o->ode(y, fc_input(r, u, t, buf), o->params, k)) return FC_MODEL_ERROR;
  if (!fc_finite(k, o->nx) && fc_finite(y, o->nx) && !fc_pd(o, y)) {
    memcpy(xfail, y, sizeof(double) * o->nx);
    return FC_NOT_PD;
  }
  return FC_OK;
}

/* one RK4 step; its stages are not classified (a fixed step cannot be retried): the state it
 * reaches is checked by the caller */
static int fc_rk4(fc_run* r, double* x, const double* u, double t, double h) {
  const fc_opts* o = r->o;
  double k1[FC_MAXX], k2[FC_MAXX], k3[FC_MAXX], k4[FC_MAXX], y[FC_MAXX], b[2];
  int i, n = o->nx;
  if (o->ode(x, fc_input(r, u, t, b), o->params, k1)) return FC_MODEL_ERROR;
  for (i = 0; i < n; ++i) y[i] = x[i] + 0.5 * h * k1[i];
  if (o->ode(y, fc_input(r, u, t + 0.5 * h, b), o->params, k2)) return FC_MODEL_ERROR;
  for (i = 0; i < n; ++i) y[i] = x[i] + 0.5 * h * k2[i];
  if (o->ode(y, fc_input(r, u, t + 0.5 * h, b), o->params, k3)) return FC_MODEL_ERROR;
  for (i = 0; i < n; ++i) y[i] = x[i] + h * k3[i];
  if (o->ode(y, fc_input(r, u, t + h, b), o->params, k4)) return FC_MODEL_ERROR;
  for (i = 0; i < n; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  r->stats[1] += 4;
  return FC_OK;
}

/* one DOP853 trial step of size hh from x: ynew, K, error norm; FC_NOT_PD flags a stage */
static int fc_trial(fc_run* r, const double* x, const double* u, double t, double hh, double K[][FC_MAXX],
                    double* ynew, double* errn) {
  const fc_opts* o = r->o;
  double y[FC_MAXX], err5 = 0.0, err3 = 0.0;
  int i, s, j, n = o->nx, st;
  for (s = 1; s < FC_NS; ++s) {
    for (i = 0; i < n; ++i) {
      double acc = 0.0;
      for (j = 0; j < s; ++j) acc += FC_A[s * FC_NS + j] * K[j][i];
      y[i] = x[i] + hh * acc;
    }
    if ((st = fc_stage(r, y, u, t + FC_C[s] * hh, K[s], r->xfail))) return st;
  }
  for (i = 0; i < n; ++i) {
    double acc = 0.0;
    for (j = 0; j < FC_NS; ++j) acc += FC_B[j] * K[j][i];
    ynew[i] = x[i] + hh * acc;
  }
  if ((st = fc_stage(r, ynew, u, t + hh, K[FC_NS], r->xfail))) return st;
  r->stats[1] += FC_NS;
  for (i = 0; i < n; ++i) {
    double a = fabs(x[i]), b = fabs(ynew[i]), sc = o->atol + (a > b ? a : b) * o->rtol, e5 = 0.0, e3 = 0.0;
    for (j = 0; j <= FC_NS; ++j) { e5 += FC_E5[j] * K[j][i]; e3 += FC_E3[j] * K[j][i]; }
    e5 /= sc; e3 /= sc;
    err5 += e5 * e5; err3 += e3 * e3;
  }
  *errn = (err5 == 0.0 && err3 == 0.0) ? 0.0 : fabs(hh) * err5 / sqrt((err5 + 0.01 * err3) * n);
  if (!isfinite(*errn)) *errn = 1e300;
  return FC_OK;
}

/* adaptive DOP853 over [t0, t1] with u held; r->h carried across intervals */
static int fc_dop853(fc_run* r, double* x, const double* u, double t0, double t1) {
  const fc_opts* o = r->o;
  double K[FC_NS + 1][FC_MAXX], ynew[FC_MAXX];
  double t = t0;
  int st, not_pd = 0;
  if ((st = fc_stage(r, x, u, t, K[0], r->xfail))) { r->t_last = t; return st; }
  r->stats[1] += 1;
  while (t < t1) {
    double hh = r->h, errn, fac;
    int last = 0;
    if (hh > o->hmax) hh = o->hmax;
    if (t + hh >= t1 || t + 1.01 * hh >= t1) { hh = t1 - t; last = 1; }
    if (r->stats[0] >= o->max_steps) { r->t_last = t; return FC_MAXSTEPS; }
    st = fc_trial(r, x, u, t, hh, K, ynew, &errn);
    if (st == FC_NOT_PD) { not_pd = 1; errn = 1e300; }
    else if (st) { r->t_last = t; return st; }
    if (errn < 1.0) {
      if ((st = fc_check(ynew, o))) { r->t_last = t; memcpy(r->xfail, ynew, sizeof(double) * o->nx); return st; }
      fac = (errn == 0.0) ? 10.0 : 0.9 * pow(errn, -1.0 / 8.0);
      if (fac > 10.0) fac = 10.0;
      t = last ? t1 : t + hh;
      memcpy(x, ynew, sizeof(double) * o->nx);
      memcpy(K[0], K[FC_NS], sizeof(double) * o->nx);
      r->stats[0] += 1;
      not_pd = 0;
      if (!last || hh * fac > r->h) r->h = hh * fac;
    } else {
      fac = 0.9 * pow(errn, -1.0 / 8.0);
      if (fac < 0.2) fac = 0.2;
      r->h = hh * fac;
      r->stats[2] += 1;
      if (r->h < o->hmin) { r->t_last = t; return not_pd ? FC_NOT_PD : FC_STEPSIZE; }
    }
  }
  return FC_OK;
}

/* A fixed RK4 step from x failed its check: the same step by adaptive DOP853 (from a copy) tells
 * the model's breakdown (FC_NOT_PD, FC_DEFLECTION, ...) from a step too large (FC_RK4_STEP). */
static int fc_classify_rk4(fc_run* r, const double* x, const double* u, double t, double hh) {
  double y[FC_MAXX], h_saved = r->h, t_saved = r->t_last, xf[FC_MAXX];
  long stats[3];
  int st;
  memcpy(y, x, sizeof(double) * r->o->nx);
  memcpy(stats, r->stats, sizeof(stats));
  memcpy(xf, r->xfail, sizeof(xf));
  r->h = hh;
  st = fc_dop853(r, y, u, t, t + hh);
  r->h = h_saved;
  memcpy(r->stats, stats, sizeof(stats));
  if (st == FC_OK || st == FC_STEPSIZE || st == FC_MAXSTEPS) {
    r->t_last = t_saved;
    memcpy(r->xfail, xf, sizeof(xf));
    return st == FC_OK ? FC_RK4_STEP : FC_NONFINITE;
  }
  r->t_last = t_saved;
  return st;
}

/* the linear dynamic controller at sample k from state x: its command into U[k] (see the header) */
static int fc_ldc(fc_run* r, int k, const double* x) {
  const fc_opts* o = r->o;
  double dy[FC_MAXX], xn[FC_MAXX], v[2];
  int i, j;
  for (i = 0; i < r->ny; ++i) {
    double y = r->ldc_noise ? r->ldc_noise[(long)k * r->ny + i] : 0.0;
    for (j = 0; j < o->nx; ++j) y += r->ldc_Cy[i * o->nx + j] * x[j];
    if (r->ldc_res[i] > 0.0) y = r->ldc_res[i] * nearbyint(y / r->ldc_res[i]);
    dy[i] = y - r->ldc_ylin[i];
  }
  for (j = 0; j < 2; ++j) {
    double s = r->ldc_f[(long)k * 2 + j];
    for (i = 0; i < r->nc; ++i) s += r->ldc_C[j * r->nc + i] * r->ldc_xi[i];
    for (i = 0; i < r->ny; ++i) s += r->ldc_D[j * r->ny + i] * dy[i];
    v[j] = s;
  }
  for (i = 0; i < r->nc; ++i) {
    double s = r->ldc_e[(long)k * r->nc + i];
    for (j = 0; j < r->nc; ++j) s += r->ldc_A[i * r->nc + j] * r->ldc_xi[j];
    for (j = 0; j < r->ny; ++j) s += r->ldc_B[i * r->ny + j] * dy[j];
    xn[i] = s;
  }
  memcpy(r->ldc_xi, xn, sizeof(double) * r->nc);
  for (j = 0; j < 2; ++j) {
    double c = r->ldc_g[j] * v[j];
    if (!isfinite(c)) return FC_BAD_TORQUE;
    r->U[k * 2 + j] = r->ldc_delay ? r->ldc_prev[j] : c;
    r->ldc_prev[j] = c;
  }
  return FC_OK;
}

static int fc_torque(fc_run* r, int k, const double* x, double* u) {
  const fc_opts* o = r->o;
  int i, j;
  if (r->ldc_A) { int st = fc_ldc(r, k, x); if (st) return st; }
  for (j = 0; j < 2; ++j) {
    double uj = r->U[k * 2 + j] + (r->uff ? r->uff[k * 2 + j] : 0.0);
    int kk = k - r->delay;   /* the sample whose state the feedback acts on (none yet: no feedback) */
    if (r->gain && kk >= 0) {
      const double* xs = r->delay ? r->X + (long)kk * o->nx : x;
      double fb = r->ufb ? r->ufb[kk * 2 + j] : 0.0;
      for (i = 0; i < o->nx; ++i) fb -= r->gain[j * o->nx + i] * (xs[i] - (r->xref ? r->xref[kk * o->nx + i] : 0.0));
      uj += fb;
    }
    if (!isfinite(uj)) return FC_BAD_TORQUE;
    if (r->umax) { if (uj > r->umax[j]) uj = r->umax[j]; if (uj < -r->umax[j]) uj = -r->umax[j]; }
    u[j] = uj;
  }
  r->U[k * 2] = u[0]; r->U[k * 2 + 1] = u[1];
  return FC_OK;
}

/* Integrate interval k (t_k -> t_k+1) from X[k]; fills X[k + 1]. On a failure inside the
 * interval, X[k + 1] is the last valid state (at r->t_last, r->partial = 1). Returns the status. */
int fc_interval(fc_run* r, int k) {
  const fc_opts* o = r->o;
  double x[FC_MAXX], xprev[FC_MAXX], u[2];
  double t0 = r->tgrid[k], t1 = r->tgrid[k + 1];
  int i, st = FC_OK, n = o->nx;
  memcpy(x, r->X + (long)k * n, sizeof(double) * n);
  r->t_last = t0;
  if ((st = fc_torque(r, k, x, u))) return st;
  r->tk = t0;
  if (o->method == 1) {
    double hh = (t1 - t0) / o->substeps;
    for (i = 0; i < o->substeps; ++i) {
      memcpy(xprev, x, sizeof(double) * n);
      if (!(st = fc_rk4(r, x, u, t0 + i * hh, hh))) {
        r->stats[0] += 1;
        if ((st = fc_check(x, o))) memcpy(r->xfail, x, sizeof(double) * n);
      }
      if (st) {
        memcpy(x, xprev, sizeof(double) * n);
        if (st == FC_NONFINITE || st == FC_NOT_PD || st == FC_DEFLECTION) st = fc_classify_rk4(r, x, u, t0 + i * hh, hh);
        break;
      }
      r->t_last = t0 + (i + 1) * hh;
    }
  } else {
    st = fc_dop853(r, x, u, t0, t1);
  }
  if (st && !(r->t_last > t0)) return st;
  memcpy(r->X + (long)(k + 1) * n, x, sizeof(double) * n);
  if (!st && r->lagged) {
    double b[2];
    const double* tau = fc_input(r, u, t1, b);
    r->tau[0] = tau[0]; r->tau[1] = tau[1];
  }
  r->n_done = k + 2;
  r->partial = st ? 1 : 0;
  return st;
}

/* Check the initial state X[0]; call before the first interval. Returns the status. */
int fc_begin(fc_run* r) {
  int st;
  r->n_done = 1;
  r->partial = 0;
  r->t_last = r->tgrid[0];
  if ((st = fc_check(r->X, r->o))) memcpy(r->xfail, r->X, sizeof(double) * r->o->nx);
  return st;
}

/* Integrate the whole grid. Returns the status. */
int fc_simulate(fc_run* r) {
  int k, st;
  if ((st = fc_begin(r))) return st;
  for (k = 0; k + 1 < r->n_out; ++k)
    if ((st = fc_interval(r, k))) return st;
  return FC_OK;
}
