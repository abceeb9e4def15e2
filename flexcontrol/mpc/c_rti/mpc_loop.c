/* Closed loop of the generated RTI controller on the design model (the generated explicit
 * dynamics fc_ode, integrated by RK4 with FC_PLANT_SUBSTEPS steps per sample; fc_loop.h) from
 * rest at zero.
 *
 *   mpc_loop [DURATION_S [TRACE.csv]]      (default 3 s)
 *
 * Prints the step-time distribution of the feedback and preparation phases and of the whole step
 * (clock_gettime, microseconds), the number of fallbacks, the tip error (final and RMS over the
 * samples, m), and last the final joint error. TRACE.csv gets one row per sample: t, x (the state
 * the controller read), u (the torque it returned). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fc_model.h"
#include "fc_plant_data.h"
#include "fc_loop.h"
#include "fc_rti.h"

int main(int argc, char **argv) {
  long n = fc_loop_samples(argc, argv, 3.0);
  if (n < 0) return 2;
  FILE *trace = argc > 2 ? fopen(argv[2], "w") : NULL;
  if (argc > 2 && !trace) {
    fprintf(stderr, "TRACE.csv %s cannot be written\n", argv[2]);
    return 2;
  }
  double *tf = malloc(sizeof(double) * (size_t)n), *tp = malloc(sizeof(double) * (size_t)n);
  double *ts = malloc(sizeof(double) * (size_t)n);
  double x[FC_PLANT_NX], u[2], tip2 = 0.0;
  long fallbacks = 0;
  if (!tf || !tp || !ts || fc_rti_init() != 0) {
    fprintf(stderr, "mpc_loop: out of memory or the QP solver could not be set up\n");
    return 1;
  }
  memset(x, 0, sizeof x);
  for (long k = 0; k < n; ++k) {
    double e = fc_loop_tip_error(x);
    tip2 += e * e;
    double t0 = fc_loop_now_us();
    fallbacks += fc_rti_feedback(k, x, u) != FC_RTI_SOLVED;
    double t1 = fc_loop_now_us();
    if (fc_rti_shift() == 0) fc_rti_prepare(k + 1);
    double t2 = fc_loop_now_us();
    tf[k] = t1 - t0;
    tp[k] = t2 - t1;
    ts[k] = t2 - t0;
    if (trace) {
      fprintf(trace, "%.17g", (double)k / FC_PLANT_RATE);
      for (int i = 0; i < FC_PLANT_NX; ++i) fprintf(trace, ",%.17g", x[i]);
      fprintf(trace, ",%.17g,%.17g\n", u[0], u[1]);
    }
    fc_loop_plant_sample(x, u);
  }
  if (trace) fclose(trace);
  fc_loop_report("feedback", tf, n);
  fc_loop_report("preparation", tp, n);
  fc_loop_report("step", ts, n);
  printf("fallbacks: %ld of %ld samples\n", fallbacks, n);
  printf("tip error: final %.6e m, RMS %.6e m\n", fc_loop_tip_error(x), sqrt(tip2 / (double)n));
  printf("final joint error %.6e rad at t = %g s\n", fc_loop_joint_error(x), (double)n / FC_PLANT_RATE);
  free(tf);
  free(tp);
  free(ts);
  return 0;
}
