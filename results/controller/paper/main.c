/* Example: one line of whitespace- or comma-separated sensed values per control period on stdin
   (layout SEATTUNE_SENSED_NAMES); prints per period u and every state (%.17g), the state chained
   from zeros as on a seat ECU. "main bench N" instead times N calls over the periods read. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "seattune_controller.h"

#define MAX_PERIODS 100000
static double sensed[MAX_PERIODS][SEATTUNE_N_SENSED];

int main(int argc, char **argv) {
  long n = 0, i, k, reps = 0;
  double state[SEATTUNE_N_STATES] = {0}, next[SEATTUNE_N_STATES];
  char line[4096];
  if (argc == 3 && strcmp(argv[1], "bench") == 0) reps = atol(argv[2]);
  while (n < MAX_PERIODS && fgets(line, sizeof line, stdin)) {
    char *p = line, *end;
    for (i = 0; i < SEATTUNE_N_SENSED; i++) {
      while (*p == ',' || *p == ' ' || *p == '\t') p++;
      sensed[n][i] = strtod(p, &end);
      if (end == p) break;
      p = end;
    }
    if (i == SEATTUNE_N_SENSED) n++;
  }
  if (n == 0) { fprintf(stderr, "no complete line of %d sensed values on stdin\n", SEATTUNE_N_SENSED); return 2; }
  if (reps > 0) {
    struct timespec t0, t1;
    double sink = 0;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < reps; k++) {
      if (seattune_controller_step(state, sensed[k % n], next)) return 1;
      memcpy(state, next, sizeof state);
      sink += state[SEATTUNE_U_INDEX];
      if (k % n == n - 1) memset(state, 0, sizeof state);
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.4f us per control period (%ld calls, sum of u %.6g)\n",
           ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / 1e3 / reps, reps, sink);
    return 0;
  }
  for (k = 0; k < n; k++) {
    if (seattune_controller_step(state, sensed[k], next)) return 1;
    memcpy(state, next, sizeof state);
    printf("%.17g", state[SEATTUNE_U_INDEX]);
    for (i = 0; i < SEATTUNE_N_STATES; i++) printf(" %.17g", state[i]);
    printf("\n");
  }
  {
    seattune_controller_faults_t f = seattune_controller_faults();
    if (f.sensed_held || f.sensed_clipped || f.states_bounded)
      fprintf(stderr, "guards: %lu non-finite sensed values held, %lu clipped to range, %lu states bounded\n",
              f.sensed_held, f.sensed_clipped, f.states_bounded);
  }
  return 0;
}
