/* Wrapper with a fixed signature and the guards (header) around the CasADi-generated seattune_controller_casadi.c. */
#include <math.h>
#include "seattune_controller.h"
#include "seattune_controller_casadi.h"

const char *const SEATTUNE_STATE_NAMES[SEATTUNE_N_STATES] = {"active", "v_d", "x_d", "int_e", "u", "a_d", "F_c", "M_TE"};
const char *const SEATTUNE_SENSED_NAMES[SEATTUNE_N_SENSED] = {"theta_r", "theta_r_rate", "seatpan_rear", "v", "v_floor", "a", "a_floor", "seatback_force", "F_mr"};

/* Physical bounds (SI, in the layouts above; model/codegen.py says more):
   theta_r: -3.141592653589793 .. 3.141592653589793 (rad, a rotation)
   theta_r_rate: -100.0 .. 100.0 (rad/s)
   seatpan_rear: -1.0 .. 1.0 (m, the largest admissible stroke)
   v: -20.0 .. 20.0 (m/s, V_MAX: 3x the largest sled delta-V)
   v_floor: -20.0 .. 20.0 (m/s, V_MAX)
   a: -5000.0 .. 5000.0 (m/s^2, about 500 g)
   a_floor: -5000.0 .. 5000.0 (m/s^2, about 500 g)
   seatback_force: -100000.0 .. 100000.0 (N, F_MAX)
   F_mr: -100000.0 .. 100000.0 (N, F_MAX: 4.5x the largest commanded force)
   active: 0.0 .. 1.0 (flag)
   v_d: -20.0 .. 20.0 (m/s, V_MAX)
   x_d: -20.0 .. 20.0 (m, absolute: V_MAX for 1 s)
   int_e: -1.0 .. 1.0 (m, the largest admissible stroke)
   u: 0.0 .. 9.0 (V, the damper's voltage range damper.u_min..u_max)
   a_d: -500.0 .. 500.0 (m/s^2, the declared range of the AKPC accelerations)
   F_c: -100000.0 .. 100000.0 (N, F_MAX)
   M_TE: 0.0 .. 90.0 (kg, 0 (T0) .. control.M_T) */
const double SEATTUNE_SENSED_MIN[SEATTUNE_N_SENSED] = {-3.141592653589793, -100.0, -1.0, -20.0, -20.0, -5000.0, -5000.0, -100000.0, -100000.0};
const double SEATTUNE_SENSED_MAX[SEATTUNE_N_SENSED] = {3.141592653589793, 100.0, 1.0, 20.0, 20.0, 5000.0, 5000.0, 100000.0, 100000.0};
const double SEATTUNE_STATE_MIN[SEATTUNE_N_STATES] = {0.0, -20.0, -20.0, -1.0, 0.0, -500.0, -100000.0, 0.0};
const double SEATTUNE_STATE_MAX[SEATTUNE_N_STATES] = {1.0, 20.0, 20.0, 1.0, 9.0, 500.0, 100000.0, 90.0};

static casadi_int iw[0 + 1];
static casadi_real w[22 + 1];
static double held[SEATTUNE_N_SENSED];   /* last finite value of each sensed signal */
static seattune_controller_faults_t faults;

/* x within [lo, hi]; a non-finite x becomes fallback (itself within the bounds). */
static double bounded(double x, double lo, double hi, double fallback, unsigned *hit) {
  if (!isfinite(x)) { *hit = 1u; return fallback; }
  if (x < lo) { *hit = 1u; return lo; }
  if (x > hi) { *hit = 1u; return hi; }
  return x;
}

int seattune_controller_step(const double state[SEATTUNE_N_STATES], const double sensed[SEATTUNE_N_SENSED],
                  double state_next[SEATTUNE_N_STATES]) {
  const casadi_real *arg[2 + 1];
  casadi_real *res[1 + 1];
  double s[SEATTUNE_N_SENSED], c[SEATTUNE_N_STATES];
  int i, ret;
  unsigned hit, spare;
  faults.last = 0u;
  for (i = 0; i < SEATTUNE_N_SENSED; i++) {
    if (!isfinite(sensed[i])) {
      s[i] = held[i];
      faults.sensed_held++;
      faults.last |= SEATTUNE_FAULT_SENSED_HELD;
      continue;
    }
    hit = 0u;
    s[i] = bounded(sensed[i], SEATTUNE_SENSED_MIN[i], SEATTUNE_SENSED_MAX[i], held[i], &hit);
    if (hit) { faults.sensed_clipped++; faults.last |= SEATTUNE_FAULT_SENSED_CLIPPED; }
    held[i] = s[i];
  }
  for (i = 0; i < SEATTUNE_N_STATES; i++) {
    hit = 0u;
    c[i] = bounded(state[i], SEATTUNE_STATE_MIN[i], SEATTUNE_STATE_MAX[i],
                   bounded(0.0, SEATTUNE_STATE_MIN[i], SEATTUNE_STATE_MAX[i], 0.0, &spare), &hit);
    if (hit) { faults.states_bounded++; faults.last |= SEATTUNE_FAULT_STATE_BOUNDED; }
  }
  arg[0] = c;
  arg[1] = s;
  res[0] = state_next;
  ret = seattune_controller_casadi(arg, res, iw, w, 0);
  for (i = 0; i < SEATTUNE_N_STATES; i++) {
    hit = 0u;
    state_next[i] = bounded(state_next[i], SEATTUNE_STATE_MIN[i], SEATTUNE_STATE_MAX[i], c[i], &hit);
    if (hit) { faults.states_bounded++; faults.last |= SEATTUNE_FAULT_STATE_BOUNDED; }
  }
  return ret;
}

seattune_controller_faults_t seattune_controller_faults(void) { return faults; }

void seattune_controller_reset(void) {
  int i;
  for (i = 0; i < SEATTUNE_N_SENSED; i++) held[i] = 0.0;
  faults.sensed_held = faults.sensed_clipped = faults.states_bounded = 0ul;
  faults.last = 0u;
}
