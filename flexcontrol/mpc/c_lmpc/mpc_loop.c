/* Closed loop of the generated linear MPC on the design model (the generated explicit dynamics
 * fc_ode, integrated by RK4 with FC_PLANT_SUBSTEPS steps per sample; fc_loop.h) from rest at zero
 * to the target state the controller was generated for.
 *
 *   mpc_loop [DURATION_S [TRACE.csv]]      (default 10 s)
 *
 * Prints the step-time distribution of fc_mpc_step (clock_gettime, microseconds), the number of
 * fallbacks, the tip error (final and RMS over the samples, m), and last the final joint error.
 * TRACE.csv gets one row per sample: t, x (the state the controller read), u (its torque). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fc_model.h"
#include "fc_plant_data.h"
#include "fc_loop.h"
#include "fc_mpc.h"

int main(int argc, char **argv) {
  long n = fc_loop_samples(argc, argv, 10.0);
  if (n < 0) return 2;
  FILE *trace = argc > 2 ? fopen(argv[2], "w") : NULL;
  if (argc > 2 && !trace) {
    fprintf(stderr, "TRACE.csv %s cannot be written\n", argv[2]);
    return 2;
  }
  double *ts = malloc(sizeof(double) * (size_t)n);
  double x[FC_PLANT_NX], u[2], tip2 = 0.0;
  long fallbacks = 0;
  if (!ts) {
    fprintf(stderr, "mpc_loop: out of memory\n");
    return 1;
  }
  memset(x, 0, sizeof x);
  fc_mpc_reset();
  for (long k = 0; k < n; ++k) {
    double e = fc_loop_tip_error(x);
    tip2 += e * e;
    double t0 = fc_loop_now_us();
    fallbacks += fc_mpc_step(x, fc_plant_xref, u) != 0;
    ts[k] = fc_loop_now_us() - t0;
    if (trace) {
      fprintf(trace, "%.17g", (double)k / FC_PLANT_RATE);
      for (int i = 0; i < FC_PLANT_NX; ++i) fprintf(trace, ",%.17g", x[i]);
      fprintf(trace, ",%.17g,%.17g\n", u[0], u[1]);
    }
    fc_loop_plant_sample(x, u);
  }
  if (trace) fclose(trace);
  fc_loop_report("step", ts, n);
  printf("fallbacks: %ld of %ld samples\n", fallbacks, n);
  printf("tip error: final %.6e m, RMS %.6e m\n", fc_loop_tip_error(x), sqrt(tip2 / (double)n));
  printf("final joint error %.6e rad at t = %g s\n", fc_loop_joint_error(x), (double)n / FC_PLANT_RATE);
  free(ts);
  return 0;
}
