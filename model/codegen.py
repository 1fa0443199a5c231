"""One control period of a controller component as deployable C (``seattune export-controller``).

The controller's :meth:`~seattune.model.controllers.base.Controller.update` (the same code the
simulation runs) is evaluated on CasADi symbols for its states and the sensed signals it reads,
with every parameter (``control.*`` and the damper's ``u_min``/``u_max``) and the control period
compiled in as constants, and the exact switches (no smoothing). CasADi generates plain C from
that expression graph; around it go a header and a wrapper with a fixed signature:

``int seattune_controller_step(const double state[N_STATES], const double sensed[N_SENSED], double state_next[N_STATES])``

State layout: ``SEATTUNE_STATE_NAMES`` (``u``, the voltage command in V, among them; all 0 at
T0); sensed layout: ``SEATTUNE_SENSED_NAMES`` (SI units, ``controllers.SENSED``). The work
arrays are static (no dynamic allocation, not re-entrant: one controller instance per program).
``main.c`` reads one line of sensed values per control period from standard input, chains the
state from zeros and prints ``u`` and every state; ``main bench N`` times N calls.

Guards (the wrapper, around the CasADi function; ``docs/faults.md`` section 3): the code stays
finite and bounded whatever it is fed. A non-finite sensed value (NaN, inf) is rejected and the
signal's last finite value used (0 before the first); a finite one outside its physical range
(:data:`SENSED_RANGES`) is clipped to it; each state, given and computed, is held within its
bounds (:func:`state_bounds`: stroke, velocities, force, voltage ``damper.u_min..u_max``), a
non-finite one replaced (a given state by its T0 value 0, a computed one by the given one).
The bounds lie well outside every value of the 23 library pulses' runs (the largest measured
is given beside each), so on clean inputs the code computes exactly what the model does.
Counts of each kind and the faults of the last call: ``seattune_controller_faults()``.

The control period must lie in :data:`CONTROL_PERIOD_RANGE_S` (why: there).

Operation count: the instructions of the generated function other than reading inputs, writing
outputs and loading constants (each one arithmetic operation, comparison, select or elementary
function).
"""

from __future__ import annotations

import math
import re
import tempfile
from pathlib import Path
from typing import Mapping

import casadi as ca

from seattune import _io
from seattune.errors import InputError
from seattune.model._smooth import Switches
from seattune.model.controllers import DEFAULT_CONTROL_PERIOD_S, get_controller
from seattune.model.system import model_parameters
from seattune.model.parameters import ParameterSet

PREFIX = "seattune_controller"

CONTROL_PERIOD_RANGE_S = (1e-5, 1e-2)
"""Admissible control period (s). At most 10 ms: the MR damper's response lag ``damper.tau``
(10 ms); a slower controller holds each voltage longer than the damper takes to follow it, over
a slide of about 100 ms (docs/faults.md: 4 ms, 250 Hz, already costs 2.8 points). At least
10 us: a tenth of the 0.1 ms integration step and of the 10 kHz sensor sampling the model is
built on; a faster one acts on no new sensor data. Outside the range the period is a typo, not
a design: 1e300 s gave NaN voltages on 301 of 400 periods, 1e-12 s a profile that never moves."""

V_MAX_M_S = 20.0
"""Velocity bound (m/s; desired and sensed seat-pan and floor velocities): 72 km/h, three times
the largest sled delta-V (24 km/h; measured runs: 6.9 m/s)."""
X_D_MAX_M = 20.0
"""Bound of the desired absolute seat-pan displacement x_d (m): V_MAX for 1 s, longer than a
rear impact's slide and rebound (< 0.4 s; measured 2.4 m). x_d is absolute (it moves with the
car), so it is bounded by the vehicle's travel, not by the seat-pan's stroke."""
INT_E_MAX_M = 1.0
"""Bound of the velocity-error integral int_e (m, a displacement error while the seat-pan slides):
the largest admissible stroke (``control.stroke_limit`` <= 1 m; measured 0.048 m)."""
F_MAX_N = 1.0e5
"""Force bound (N; commanded force F_c, sensed damper and seatback forces): 4.5 times the
largest commanded force measured (22 kN), beyond any seat structure's strength."""
A_MAX_M_S2 = 5000.0
"""Acceleration bound (m/s^2, about 500 g; sensed seat-pan and floor accelerations, measured
626 m/s^2 at the end stop)."""

SENSED_RANGES: Mapping[str, tuple[float, float]] = {
    "theta_r": (-math.pi, math.pi),          # rad: a rotation (measured 0.33)
    "theta_r_rate": (-100.0, 100.0),         # rad/s (measured 5.3)
    "seatpan_rear": (-1.0, 1.0),             # m: the largest admissible stroke (measured 0.12)
    "v": (-V_MAX_M_S, V_MAX_M_S), "v_floor": (-V_MAX_M_S, V_MAX_M_S),
    "a": (-A_MAX_M_S2, A_MAX_M_S2), "a_floor": (-A_MAX_M_S2, A_MAX_M_S2),
    "seatback_force": (-F_MAX_N, F_MAX_N), "F_mr": (-F_MAX_N, F_MAX_N),
}
"""Physical range of each sensed signal (SI): a finite value outside is clipped to it."""


_WHY: Mapping[str, str] = {
    "theta_r": "rad, a rotation", "theta_r_rate": "rad/s", "seatpan_rear": "m, the largest admissible stroke",
    "v": "m/s, V_MAX: 3x the largest sled delta-V", "v_floor": "m/s, V_MAX",
    "a": "m/s^2, about 500 g", "a_floor": "m/s^2, about 500 g", "seatback_force": "N, F_MAX",
    "F_mr": "N, F_MAX: 4.5x the largest commanded force", "active": "flag",
    "v_d": "m/s, V_MAX", "x_d": "m, absolute: V_MAX for 1 s", "int_e": "m, the largest admissible stroke",
    "a_d": "m/s^2, the declared range of the AKPC accelerations", "F_c": "N, F_MAX",
    "M_TE": "kg, 0 (T0) .. control.M_T", "u": "V, the damper's voltage range damper.u_min..u_max",
}
"""The unit and reason of each bound, written beside it in the C code."""


def state_bounds(p: Mapping[str, float]) -> dict[str, tuple[float, float]]:
    """Bounds of each controller state the C code holds (SI; ``p``: the compiled-in parameters).

    active: a flag (0..1); v_d, x_d, int_e, F_c: :data:`V_MAX_M_S`, :data:`X_D_MAX_M`,
    :data:`INT_E_MAX_M`, :data:`F_MAX_N`; a_d: the declared range of the AKPC accelerations
    (``control.a*``, ``control.g_lim``: +-500 m/s^2); M_TE: 0 (its T0 value) .. ``control.M_T``;
    u: the damper's voltage range ``damper.u_min..u_max`` (0..9 V).
    """
    return {"active": (0.0, 1.0), "v_d": (-V_MAX_M_S, V_MAX_M_S), "x_d": (-X_D_MAX_M, X_D_MAX_M),
            "int_e": (-INT_E_MAX_M, INT_E_MAX_M), "a_d": (-500.0, 500.0), "F_c": (-F_MAX_N, F_MAX_N),
            "M_TE": (0.0, p.get("control.M_T", 500.0)), "u": (p["damper.u_min"], p["damper.u_max"])}


def check_control_period(period_s: float, where: str = "--control-period") -> float:
    """``period_s`` if finite and in :data:`CONTROL_PERIOD_RANGE_S`, else an InputError."""
    lo, hi = CONTROL_PERIOD_RANGE_S
    if not (isinstance(period_s, (int, float)) and math.isfinite(period_s) and lo <= period_s <= hi):
        raise InputError(where, f"{period_s!r} s: expected a control period in [{lo:g}, {hi:g}] s "
                                "(at most the damper's 10 ms lag, at least 10 us; docs/faults.md section 3)")
    return float(period_s)


def control_step_function(values: Mapping[str, float] | None = None, controller: str = "paper",
                          control_period_s: float = DEFAULT_CONTROL_PERIOD_S) -> tuple[ca.Function, object, ParameterSet]:
    """(state, sensed) -> state_next of ``controller`` with ``values`` compiled in."""
    ctrl = get_controller(controller)
    pset = ParameterSet(model_parameters("semiactive", controller=controller), dict(values or {}),
                        origin="parameters")
    p = {k: float(pset[k]) for k in pset.declarations}
    c = ca.SX.sym("state", len(ctrl.states))
    s = ca.SX.sym("sensed", len(ctrl.sensed))
    new = ctrl.update(p, {k: c[i] for i, k in enumerate(ctrl.states)}, {k: s[i] for i, k in enumerate(ctrl.sensed)},
                      control_period_s, Switches(0.0))
    fn = ca.Function(f"{PREFIX}_casadi", [c, s], [ca.vertcat(*[new[k] for k in ctrl.states])],
                     ["state", "sensed"], ["state_next"])
    return fn, ctrl, pset


def operation_count(fn: ca.Function) -> dict:
    """Instructions of ``fn`` by kind: operations (arithmetic, comparisons, selects, functions),
    constants, inputs and outputs."""
    skip = {ca.OP_INPUT: "inputs", ca.OP_OUTPUT: "outputs", ca.OP_CONST: "constants"}
    counts = {"operations": 0, "constants": 0, "inputs": 0, "outputs": 0}
    for k in range(fn.n_instructions()):
        counts[skip.get(fn.instruction_id(k), "operations")] += 1
    return counts


_HEADER = """/* {name}: one control period of the seattune '{ctrl}' controller (generated by
   seattune export-controller; parameters and the control period compiled in as constants).
   Plain C99, no dynamic allocation, static work arrays (not re-entrant). */
#ifndef SEATTUNE_CONTROLLER_H
#define SEATTUNE_CONTROLLER_H

#define SEATTUNE_N_STATES {ns}
#define SEATTUNE_N_SENSED {nsen}
#define SEATTUNE_CONTROL_PERIOD_S {dt!r}
#define SEATTUNE_U_INDEX {iu} /* state_next[SEATTUNE_U_INDEX]: the voltage command u (V) */

/* state layout (all 0 at T0): {states} */
extern const char *const SEATTUNE_STATE_NAMES[SEATTUNE_N_STATES];
/* sensed layout (SI units): {sensed} */
extern const char *const SEATTUNE_SENSED_NAMES[SEATTUNE_N_SENSED];

/* Guards: a non-finite sensed value is rejected (the signal's last finite value used, 0 before
   the first); a finite one outside [SEATTUNE_SENSED_MIN, SEATTUNE_SENSED_MAX] is clipped to it;
   every state, given and computed, is kept finite within [SEATTUNE_STATE_MIN, SEATTUNE_STATE_MAX]
   (so u stays within the damper's voltage range). On clean inputs none of them acts. */
extern const double SEATTUNE_SENSED_MIN[SEATTUNE_N_SENSED], SEATTUNE_SENSED_MAX[SEATTUNE_N_SENSED];
extern const double SEATTUNE_STATE_MIN[SEATTUNE_N_STATES], SEATTUNE_STATE_MAX[SEATTUNE_N_STATES];

#define SEATTUNE_FAULT_SENSED_HELD 1u      /* a non-finite sensed value: its last finite value used */
#define SEATTUNE_FAULT_SENSED_CLIPPED 2u   /* a sensed value outside its range: clipped to it */
#define SEATTUNE_FAULT_STATE_BOUNDED 4u    /* a state non-finite or outside its bounds: bounded */

/* Counts since the start (or the last reset) and the faults of the last call (bits above). */
typedef struct {{
  unsigned long sensed_held, sensed_clipped, states_bounded;
  unsigned last;
}} seattune_controller_faults_t;

/* One control period: state_next from state and the period's sensed signals. Returns 0 on success. */
int {prefix}_step(const double state[SEATTUNE_N_STATES], const double sensed[SEATTUNE_N_SENSED],
                  double state_next[SEATTUNE_N_STATES]);
/* The fault counts (see above). */
seattune_controller_faults_t {prefix}_faults(void);
/* Forget the held sensed values (back to 0) and the fault counts, as at T0. */
void {prefix}_reset(void);

#endif
"""

_WRAPPER = """/* Wrapper with a fixed signature and the guards (header) around the CasADi-generated {prefix}_casadi.c. */
#include <math.h>
#include "{prefix}.h"
#include "{prefix}_casadi.h"

const char *const SEATTUNE_STATE_NAMES[SEATTUNE_N_STATES] = {{{state_list}}};
const char *const SEATTUNE_SENSED_NAMES[SEATTUNE_N_SENSED] = {{{sensed_list}}};

/* Physical bounds (SI, in the layouts above; model/codegen.py says more):
{bound_notes} */
const double SEATTUNE_SENSED_MIN[SEATTUNE_N_SENSED] = {{{sensed_min}}};
const double SEATTUNE_SENSED_MAX[SEATTUNE_N_SENSED] = {{{sensed_max}}};
const double SEATTUNE_STATE_MIN[SEATTUNE_N_STATES] = {{{state_min}}};
const double SEATTUNE_STATE_MAX[SEATTUNE_N_STATES] = {{{state_max}}};

static casadi_int iw[{sz_iw} + 1];
static casadi_real w[{sz_w} + 1];
static double held[SEATTUNE_N_SENSED];   /* last finite value of each sensed signal */
static seattune_controller_faults_t faults;

/* x within [lo, hi]; a non-finite x becomes fallback (itself within the bounds). */
static double bounded(double x, double lo, double hi, double fallback, unsigned *hit) {{
  if (!isfinite(x)) {{ *hit = 1u; return fallback; }}
  if (x < lo) {{ *hit = 1u; return lo; }}
  if (x > hi) {{ *hit = 1u; return hi; }}
  return x;
}}

int {prefix}_step(const double state[SEATTUNE_N_STATES], const double sensed[SEATTUNE_N_SENSED],
                  double state_next[SEATTUNE_N_STATES]) {{
  const casadi_real *arg[{sz_arg} + 1];
  casadi_real *res[{sz_res} + 1];
  double s[SEATTUNE_N_SENSED], c[SEATTUNE_N_STATES];
  int i, ret;
  unsigned hit, spare;
  faults.last = 0u;
  for (i = 0; i < SEATTUNE_N_SENSED; i++) {{
    if (!isfinite(sensed[i])) {{
      s[i] = held[i];
      faults.sensed_held++;
      faults.last |= SEATTUNE_FAULT_SENSED_HELD;
      continue;
    }}
    hit = 0u;
    s[i] = bounded(sensed[i], SEATTUNE_SENSED_MIN[i], SEATTUNE_SENSED_MAX[i], held[i], &hit);
    if (hit) {{ faults.sensed_clipped++; faults.last |= SEATTUNE_FAULT_SENSED_CLIPPED; }}
    held[i] = s[i];
  }}
  for (i = 0; i < SEATTUNE_N_STATES; i++) {{
    hit = 0u;
    c[i] = bounded(state[i], SEATTUNE_STATE_MIN[i], SEATTUNE_STATE_MAX[i],
                   bounded(0.0, SEATTUNE_STATE_MIN[i], SEATTUNE_STATE_MAX[i], 0.0, &spare), &hit);
    if (hit) {{ faults.states_bounded++; faults.last |= SEATTUNE_FAULT_STATE_BOUNDED; }}
  }}
  arg[0] = c;
  arg[1] = s;
  res[0] = state_next;
  ret = {prefix}_casadi(arg, res, iw, w, 0);
  for (i = 0; i < SEATTUNE_N_STATES; i++) {{
    hit = 0u;
    state_next[i] = bounded(state_next[i], SEATTUNE_STATE_MIN[i], SEATTUNE_STATE_MAX[i], c[i], &hit);
    if (hit) {{ faults.states_bounded++; faults.last |= SEATTUNE_FAULT_STATE_BOUNDED; }}
  }}
  return ret;
}}

seattune_controller_faults_t {prefix}_faults(void) {{ return faults; }}

void {prefix}_reset(void) {{
  int i;
  for (i = 0; i < SEATTUNE_N_SENSED; i++) held[i] = 0.0;
  faults.sensed_held = faults.sensed_clipped = faults.states_bounded = 0ul;
  faults.last = 0u;
}}
"""

_MAIN = r"""/* Example: one line of whitespace- or comma-separated sensed values per control period on stdin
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
"""


FILES = (f"{PREFIX}.h", f"{PREFIX}.c", f"{PREFIX}_casadi.c", f"{PREFIX}_casadi.h", "main.c", "Makefile",
         "controller.json")
"""What :func:`export_controller` writes."""

_FUNCTION_DEF = re.compile(r"^(?=\S)[^;{}()\n]*?\b\w+\((?P<params>[^)]*)\)\s*\{[ \t]*$", re.M)


def _mark_unused_parameters(code: str) -> str:
    """CasADi's generated functions keep fixed signatures whose work arrays and memory index some
    of them do not use; ``(void)name;`` for each such parameter keeps ``-Wextra`` quiet without
    turning the warning off."""
    for m in reversed(list(_FUNCTION_DEF.finditer(code))):
        end = code.find("\n}", m.end())
        body = code[m.end():end if end >= 0 else len(code)]
        names = [re.findall(r"\w+", prm)[-1] for prm in m.group("params").split(",") if re.search(r"\w", prm)]
        unused = [n for n in names if n != "void" and not re.search(rf"\b{n}\b", body)]
        if unused:
            code = code[:m.end()] + "".join(f"\n  (void){n};" for n in unused) + code[m.end():]
    return code


def _c_list(values) -> str:
    return ", ".join(repr(float(v)) for v in values)


def export_controller(out_dir: str | Path, values: Mapping[str, float] | None = None, controller: str = "paper",
                      control_period_s: float = DEFAULT_CONTROL_PERIOD_S, source: str = "", *, force: bool = False) -> dict:
    """Write the C files of one control period (:data:`FILES`) to ``out_dir``; returns the
    description (also written as ``controller.json``).

    An existing file of :data:`FILES` in ``out_dir`` is an InputError unless ``force``; the
    control period must lie in :data:`CONTROL_PERIOD_RANGE_S`. Each file is written atomically.
    """
    out = Path(out_dir)
    control_period_s = check_control_period(control_period_s)
    if not force:
        existing = [out / f for f in FILES if (out / f).exists()]
        if existing:
            raise InputError(str(existing[0]), f"exists ({len(existing)} of the {len(FILES)} files to write "
                                               "are there): not overwritten; give --force to replace them")
    fn, ctrl, pset = control_step_function(values, controller, control_period_s)
    p = {k: float(pset[k]) for k in pset.declarations}
    bounds = state_bounds(p)
    unbounded = [k for k in ctrl.states if k not in bounds] + [k for k in ctrl.sensed if k not in SENSED_RANGES]
    if unbounded:
        raise InputError(f"controller {ctrl.name!r}", f"states/signals {unbounded} have no bounds for the C "
                                                      "guards: add them to model/codegen.py")
    cg = ca.CodeGenerator(f"{PREFIX}_casadi.c", {"with_header": True, "casadi_real": "double"})
    cg.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + "/")
        casadi_c = _mark_unused_parameters((Path(tmp) / f"{PREFIX}_casadi.c").read_text())
        casadi_h = (Path(tmp) / f"{PREFIX}_casadi.h").read_text()
    out.mkdir(parents=True, exist_ok=True)
    _io.write_text(out / f"{PREFIX}_casadi.c", casadi_c)
    _io.write_text(out / f"{PREFIX}_casadi.h", casadi_h)
    names = lambda xs: ", ".join(f'"{x}"' for x in xs)
    _io.write_text(out / f"{PREFIX}.h", _HEADER.format(
        name=f"{PREFIX}.h", ctrl=ctrl.name, ns=len(ctrl.states), nsen=len(ctrl.sensed), dt=control_period_s,
        iu=ctrl.states.index("u"), states=", ".join(ctrl.states), sensed=", ".join(ctrl.sensed), prefix=PREFIX))
    notes = "\n".join(f"   {k}: {lo!r} .. {hi!r} ({_WHY.get(k, '')})" for k, (lo, hi) in
                      [(k, SENSED_RANGES[k]) for k in ctrl.sensed] + [(k, bounds[k]) for k in ctrl.states])
    _io.write_text(out / f"{PREFIX}.c", _WRAPPER.format(
        prefix=PREFIX, state_list=names(ctrl.states), sensed_list=names(ctrl.sensed), sz_iw=fn.sz_iw(),
        sz_w=fn.sz_w(), sz_arg=fn.sz_arg(), sz_res=fn.sz_res(), bound_notes=notes,
        sensed_min=_c_list(SENSED_RANGES[k][0] for k in ctrl.sensed),
        sensed_max=_c_list(SENSED_RANGES[k][1] for k in ctrl.sensed),
        state_min=_c_list(bounds[k][0] for k in ctrl.states), state_max=_c_list(bounds[k][1] for k in ctrl.states)))
    _io.write_text(out / "main.c", _MAIN)
    _io.write_text(out / "Makefile", "CC ?= cc\nCFLAGS ?= -std=c99 -O2 -Wall -Wextra\n\nmain: main.c seattune_controller.c "
                   "seattune_controller_casadi.c\n\t$(CC) $(CFLAGS) -o $@ $^ -lm\n")
    changed = {k: float(pset[k]) for k in pset.declarations if pset[k] != pset.declarations[k].default}
    info = {"controller": ctrl.name, "control_period_s": control_period_s, "states": list(ctrl.states),
            "sensed": list(ctrl.sensed), "u_index": ctrl.states.index("u"), "operations": operation_count(fn),
            "work": {"iw": fn.sz_iw(), "w": fn.sz_w()}, "parameters_source": source or "model defaults",
            "parameters_changed": changed,
            "parameters": {k: float(pset[k]) for k in pset.declarations if k.startswith(("control.", "damper.u_"))},
            "bounds": {"sensed": {k: list(SENSED_RANGES[k]) for k in ctrl.sensed},
                       "states": {k: list(bounds[k]) for k in ctrl.states}}}
    _io.write_json(out / "controller.json", info)
    return info
