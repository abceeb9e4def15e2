/* Closed loop of the generated RTI controller on the design model (the generated explicit
 * dynamics fc_ode, integrated by RK4 with FC_PLANT_SUBSTEPS steps per sample) from rest at zero.
 *
 *   mpc_loop [DURATION_S]      (default 3 s)
 *
 * Prints the step-time distribution of the feedback and preparation phases (clock_gettime,
 * microseconds), the number of fallbacks, and last the final joint error. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fc_model.h"
#include "fc_rti.h"
#include "fc_rti_data.h"

static casadi_int iw[FC_RK4_SZ_IW > 0 ? FC_RK4_SZ_IW : 1];
static casadi_real w[FC_RK4_SZ_W > 0 ? FC_RK4_SZ_W : 1];

static void ode(const double *x, const double *u, double *xdot) {
  const casadi_real *arg[FC_RK4_SZ_ARG];
  casadi_real *res[FC_RK4_SZ_RES];
  arg[0] = x;
  arg[1] = u;
  res[0] = xdot;
  fc_ode(arg, res, iw, w, 0);
}

static void plant_step(double *x, const double *u, double h) {
  double k1[FC_NX], k2[FC_NX], k3[FC_NX], k4[FC_NX], y[FC_NX];
  ode(x, u, k1);
  for (int i = 0; i < FC_NX; ++i) y[i] = x[i] + 0.5 * h * k1[i];
  ode(y, u, k2);
  for (int i = 0; i < FC_NX; ++i) y[i] = x[i] + 0.5 * h * k2[i];
  ode(y, u, k3);
  for (int i = 0; i < FC_NX; ++i) y[i] = x[i] + h * k3[i];
  ode(y, u, k4);
  for (int i = 0; i < FC_NX; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static double now_us(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return 1e6 * (double)ts.tv_sec + 1e-3 * (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
  double d = *(const double *)a - *(const double *)b;
  return (d > 0) - (d < 0);
}

static void report(const char *name, double *v, long n) {
  qsort(v, (size_t)n, sizeof(double), cmp);
  long i99 = (long)ceil(0.99 * (double)n) - 1;
  printf("%s: median %.1f us, p99 %.1f us, max %.1f us (%ld samples)\n", name, v[n / 2],
         v[i99 < 0 ? 0 : i99], v[n - 1], n);
}

int main(int argc, char **argv) {
  double duration = argc > 1 ? atof(argv[1]) : 3.0;
  long n = (long)llround(duration * FC_RATE);
  if (!(duration > 0.0) || n < 1) {
    fprintf(stderr, "DURATION_S must be > 0 s (got %s)\n", argc > 1 ? argv[1] : "?");
    return 2;
  }
  double *tf = malloc(sizeof(double) * (size_t)n), *tp = malloc(sizeof(double) * (size_t)n);
  double *ts = malloc(sizeof(double) * (size_t)n);
  double x[FC_NX], u[2], xr[FC_NX];
  long fallbacks = 0;
  if (!tf || !tp || !ts || fc_rti_init() != 0) {
    fprintf(stderr, "mpc_loop: out of memory or the QP solver could not be set up\n");
    return 1;
  }
  memset(x, 0, sizeof x);
  for (long k = 0; k < n; ++k) {
    double t0 = now_us();
    fallbacks += fc_rti_feedback(k, x, u) != FC_RTI_SOLVED;
    double t1 = now_us();
    if (fc_rti_shift() == 0) fc_rti_prepare(k + 1);
    double t2 = now_us();
    tf[k] = t1 - t0;
    tp[k] = t2 - t1;
    ts[k] = t2 - t0;
    for (int s = 0; s < FC_PLANT_SUBSTEPS; ++s) plant_step(x, u, FC_DT / FC_PLANT_SUBSTEPS);
  }
  report("feedback", tf, n);
  report("preparation", tp, n);
  report("step", ts, n);
  printf("fallbacks: %ld of %ld samples\n", fallbacks, n);
  memcpy(xr, fc_xref, sizeof xr);
  double e = fmax(fabs(x[0] - xr[0]), fabs(x[1] - xr[1]));
  printf("final joint error %.6e rad at t = %g s\n", e, (double)n / FC_RATE);
  free(tf);
  free(tp);
  free(ts);
  return 0;
}
