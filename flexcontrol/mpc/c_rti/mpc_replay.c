/* Torques of the generated RTI controller for a CSV of sampled states.
 *
 *   mpc_replay STATES.csv
 *
 * Each row of STATES.csv is one controller sample: t (s), then the state x (FC_NX values: q then
 * qd). The controller is called once per row, in order (fc_rti_step); one CSV row of the two
 * torques (N m) is printed per sample. Exit status 2 on a malformed file. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fc_rti.h"
#include "fc_rti_data.h"

static int parse_row(char *line, double *v, int n) {
  char *p = line, *end;
  for (int i = 0; i < n; ++i) {
    while (*p == ' ' || *p == '\t' || (i > 0 && *p == ',')) ++p;
    v[i] = strtod(p, &end);
    if (end == p) return 0;
    p = end;
  }
  return 1;
}

int main(int argc, char **argv) {
  static char line[65536];
  double row[1 + FC_NX], u[2];
  long nrow = 0;
  if (argc != 2) {
    fprintf(stderr, "usage: %s STATES.csv (rows: t, then %d state values)\n", argv[0], FC_NX);
    return 2;
  }
  FILE *f = fopen(argv[1], "r");
  if (!f) {
    fprintf(stderr, "STATES.csv %s: cannot be opened\n", argv[1]);
    return 2;
  }
  if (fc_rti_init() != 0) {
    fprintf(stderr, "fc_rti_init: the QP solver could not be set up\n");
    return 1;
  }
  while (fgets(line, sizeof line, f)) {
    ++nrow;
    if (line[0] == '#' || line[strspn(line, " \t\r\n")] == '\0') continue;
    if (!parse_row(line, row, 1 + FC_NX)) {
      fprintf(stderr, "STATES.csv row %ld: must hold t and %d state values\n", nrow, FC_NX);
      fclose(f);
      return 2;
    }
    fc_rti_step(row[0], row + 1, u);
    printf("%.17g,%.17g\n", u[0], u[1]);
  }
  fclose(f);
  return 0;
}
