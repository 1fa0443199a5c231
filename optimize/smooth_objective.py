"""The smooth objective of a study, as a CasADi function of the design variables, with exact
AD gradients through the whole simulation and over the pulse set (reverse mode).

Pipeline per pulse, all symbolic in the design variables theta (internal coordinates: log10 for
log-scale variables): the smooth model's trajectory and output channels (composed for reverse
mode, :func:`smooth_trajectory`), the CFC filters (the
recursion of ``cfc_filter`` itself, on CasADi expressions), the criteria with every maximum a log-sum-exp with
temperature ``eps * scale``, and the Euro NCAP score with smooth sliding scales, capping, joint
caps and deductions: the same definitions as the exact criteria and score
(``seattune.criteria.definitions``, ``seattune.scoring.rules``) evaluated with the smooth
backend (``seattune.criteria.backend.Smooth``). Choices: the time windows that depend on the first head-restraint contact (the NIC
window, the rebound window) and HrCt are taken from the exact model at the start point and held
fixed (their boundaries move in steps of one sample, which has no gradient).
As eps -> 0 every smooth criterion tends to the exact one on those windows.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from seattune.criteria import definitions as D
from seattune.criteria.backend import Smooth
from seattune.criteria.filters import cfc_filter, cfc_filter_function
from seattune.criteria.whiplash import criterion_windows, window_inputs
from seattune.errors import InputError
from seattune.optimize.objectives import OBJECTIVES, active_constraints, packaging_key
from seattune.optimize.problem import TuningProblem
from seattune.scoring import rules
from seattune.simulation.integrator import (build_control_step, build_flat_trajectory, build_output_step,
                                            build_trajectory)
from seattune.simulation.simulator import SimulationOptions, Simulator, floor_velocity, pulse_inputs

class SmoothStudyObjective:
    """f(theta, eps) -> objective, its gradient, constraints and their Jacobian (one call, all
    pulses). ``eps`` is an input: one compiled reverse-mode step serves every smoothing level;
    calling without ``eps`` uses the level the objective was built at (:attr:`eps`).

    The derivative functions are built on first use: the reverse graph of one direction (the
    gradient) takes about 7 s to build on the 23 pulses, that of 1 + len(g) directions
    (gradient and constraint Jacobian together, one forward pass shared) 31-35 s, and a caller
    needs one or the other (the benchmark the gradient, SLSQP the Jacobian)."""

    def __init__(self, theta: ca.MX, eps_sym: ca.MX, J: ca.MX, G: ca.MX, names: list[str],
                 problem: TuningProblem, eps: float):
        self._theta, self._eps_sym, self._J, self._G = theta, eps_sym, J, G
        self.names, self.problem, self.eps = names, problem, float(eps)
        self.value_fn = ca.Function("smooth_objective_value", [theta, eps_sym], [J, G], ["theta", "eps"], ["J", "g"])

    @functools.cached_property
    def fn(self) -> ca.Function:
        """(theta, eps) -> (J, dJ, g, dg): one reverse sweep with 1 + len(g) directions (reverse
        mode by construction: forward mode through the compiled steps, which have only their
        reverse, costs a reverse sweep per state and output of every step)."""
        JG = ca.vertcat(self._J, self._G)
        n = JG.numel()
        rows = ca.reverse([JG], [self._theta], [[ca.DM.eye(n)[:, k]] for k in range(n)])
        jacT = ca.horzcat(*[r[0] for r in rows])
        return ca.Function("smooth_objective", [self._theta, self._eps_sym], [self._J, jacT[:, 0], self._G, jacT[:, 1:].T],
                           ["theta", "eps"], ["J", "dJ", "g", "dg"])

    def oracle(self, z: ca.MX, theta: ca.MX, eps: float) -> ca.Function:
        """(z, p) -> (J, g) at ``theta`` (an expression in ``z``) and level ``eps``, for
        ``nlpsol``, with its derivatives in reverse mode (``ad_weight`` 1; see :attr:`fn`): IPOPT's
        constraint Jacobian took 137 s a call on the quickstart's 4 variables in forward mode,
        11.8 s in reverse."""
        J, G = self.value_fn(theta, eps)
        return ca.Function("smooth_nlp", [z, ca.MX.sym("p", 0)], [J, G], ["x", "p"], ["f", "g"],
                           {"ad_weight": 1, "ad_weight_sp": 1})

    @functools.cached_property
    def gradient_fn(self) -> ca.Function:
        """(theta, eps) -> (J, dJ): one reverse sweep."""
        return ca.Function("smooth_objective_gradient", [self._theta, self._eps_sym],
                           [self._J, ca.gradient(self._J, self._theta)], ["theta", "eps"], ["J", "dJ"])

    def _level(self, eps):
        return self.eps if eps is None else float(eps)

    def __call__(self, theta, eps: float | None = None):
        out = self.fn(np.asarray(theta, dtype=float), self._level(eps))
        return (float(out[0]), np.asarray(out[1]).ravel(), np.asarray(out[2]).ravel(), np.asarray(out[3]))

    def value(self, theta, eps: float | None = None) -> float:
        return float(self.value_fn(np.asarray(theta, dtype=float), self._level(eps))[0])

    def gradient(self, theta, eps: float | None = None) -> tuple[float, np.ndarray]:
        """(objective, its gradient in theta), without the constraints: what a caller of the
        objective alone needs (``gradient_fn`` takes ``eps`` as its second input, like every
        function here; this supplies the default level)."""
        J, dJ = self.gradient_fn(np.asarray(theta, dtype=float), self._level(eps))
        return float(J), np.asarray(dJ).ravel()


@functools.lru_cache(maxsize=4)
def _smooth_model(seat, controller):
    from seattune.model.system import ModelOptions, build_model

    return build_model(ModelOptions(seat=seat, smoothing_input=True, controller=controller))


@functools.lru_cache(maxsize=4)
def compiled_steps(seat: str, controller: str | None, jit: bool):
    """(output step, control) of the smooth model, compiled with their reverse derivatives for
    every smoothing level and every study of that seat: once per machine, in the compile cache
    (``simulation/_cache.py``, keyed by the model's structure), loaded by every later process."""
    from seattune.simulation import _cache

    model = _smooth_model(seat, controller)
    step, control = build_output_step(model), model.control
    if jit:
        key = model.structure_hash()
        step = _cache.compiled(f"smooth-output-step-{key}", step, reverse=True)
        control = _cache.compiled(f"smooth-control-{key}", control, reverse=True)
    return step, control


@functools.lru_cache(maxsize=4)
def compiled_control_step(seat: str, controller: str | None, jit: bool) -> ca.Function:
    """The smooth model's controller update and RK4 step as one function
    (:func:`~seattune.simulation.integrator.build_control_step`), compiled with its reverse
    derivative and cached like :func:`compiled_steps`."""
    from seattune.simulation import _cache

    model = _smooth_model(seat, controller)
    fn = build_control_step(model)
    return _cache.compiled(f"smooth-control-step-{model.structure_hash()}", fn, reverse=True) if jit else fn


def smooth_trajectory(seat: str, controller: str | None, options: SimulationOptions, jit: bool) -> ca.Function:
    """The smooth model's simulation (x0, p, U) -> (X, Y), composed for reverse mode: a flat chain
    of compiled controller-and-step functions where the control period is one step (the
    default), else :func:`~seattune.simulation.integrator.build_trajectory`."""
    if options.steps_per_control == 1:
        return build_flat_trajectory(options.n_steps, compiled_control_step(seat, controller, jit))
    step, control = compiled_steps(seat, controller, jit)
    return build_trajectory(_smooth_model(seat, controller), options.n_steps, options.steps_per_control, step, control)


def pulse_threads(n_pulses: int) -> int:
    """Threads the pulses' simulations run on: the cores this process may use, at most the pulses."""
    import os

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, n_pulses))


def build_smooth_objective(problem: TuningProblem, theta0: np.ndarray, eps: float, *,
                           options: SimulationOptions | None = None, jit: bool = True,
                           threads: int | None = None) -> SmoothStudyObjective:
    """The smooth objective of ``problem``; its windows and HrCt are the exact model's at
    ``theta0`` (module docstring), ``eps`` the default level (an input of every call). The
    pulses' simulations run in ``threads`` threads (default: :func:`pulse_threads`)."""
    study = problem.study
    if len(study.objectives) != 1:
        raise InputError(f"{study.path}: objectives", f"{len(study.objectives)} objectives: gradient-based tuning "
                                                     "takes one (use black-box methods for fronts)")
    objective = study.objectives[0]
    if not OBJECTIVES[objective.kind].smooth:
        raise InputError(f"{study.path}: objectives[0].kind", f"{objective.kind!r} has no smooth form (robustness): "
                                                            "use a black-box method")
    options = options or getattr(problem, "options", None) or SimulationOptions()  # [study] duration_s
    sim_exact = Simulator.for_seat(study.seat, options=options, controller=study.controller)
    model = _smooth_model(study.seat, study.controller)
    names = [p.name for p in model.parameters]
    variables = study.variables
    base = np.array(model.parameter_set(problem.parameters({})).vector())
    theta = ca.MX.sym("theta", len(variables))
    eps_sym = ca.MX.sym("eps")
    p = ca.MX(ca.DM(base))
    for j, v in enumerate(variables):
        value = 10 ** theta[j] if v.log else theta[j]
        if v.step_from is not None:  # a step variable: added to its origin (set before it, or the base)
            value = value + p[names.index(v.step_from)]
        p[names.index(v.parameter)] = value
    p[names.index("smoothing.eps")] = eps_sym
    design0 = {v.name: v.from_internal(x) for v, x in zip(variables, theta0)}
    traj = smooth_trajectory(study.seat, study.controller, options, jit)
    n_pulses = len(problem.pulses)
    threads = pulse_threads(n_pulses) if threads is None else max(1, min(int(threads), n_pulses))
    # every pulse's simulation in one map call, in threads (and so is its reverse sweep)
    U_all = ca.DM(np.hstack([pulse_inputs(pulse, options) for pulse in problem.pulses]))
    x0 = ca.DM(model.initial_state())
    X_all, Y_all = traj.map(n_pulses, "thread", threads)(x0, p, U_all)
    J, G = _objective_graph(problem, objective, model, p, X_all, Y_all, sim_exact, design0, options, eps_sym)
    return SmoothStudyObjective(theta, eps_sym, J, G, [v.name for v in variables], problem, float(eps))


def _objective_graph(problem, objective, model, p, X_all, Y_all, sim_exact, design0, options, eps):
    """(J, G): the study objective (to minimise) and the smooth constraints from the mapped
    trajectories of every pulse (columns ``i * n_steps ...`` of X_all, Y_all)."""
    study = problem.study
    protocol = problem.protocol
    n = options.n_steps
    scores, margins, capping, packaging, xsp, rot_high, capped = [], [], [], [], [], [], []
    exact_evs = problem.evaluate(design0).pulses
    b = Smooth(eps)
    for i, (pulse, ev) in enumerate(zip(problem.pulses, exact_evs)):
        X, Y = X_all[:, i * n:(i + 1) * n], Y_all[:, i * n:(i + 1) * n]
        t_end = options.n_steps * options.step_s
        y_end = model.output_fn(X[:, -1], p, t_end, pulse.acceleration(t_end), floor_velocity(pulse, t_end)[0])
        Y = ca.horzcat(Y, y_end)
        ch = {nm: Y[k, :] for k, nm in enumerate(model.outputs)}
        ts_exact = sim_exact.run(pulse, problem.parameters(design0)).timeseries
        crit = _smooth_criteria(ch, ts_exact, options.step_s, eps, protocol.criterion_windows)
        lim = protocol.limit_sets[ev.limits]
        pts, cap_factor = _smooth_score(crit, lim, eps)
        scores.append(pts)
        capped.append(1 - cap_factor)
        capping.append(rules.capping_percent(b, rules.percent_of_capping(b, crit, lim), objective.criteria))
        if objective.kind == "score_margin":
            margins.append(cap_factor * _smooth_margin(crit, lim, eps, objective.margin))
        xsp.append(crit["xsp_max_cm"])
        packaging.append(crit[packaging_key(objective)])
        if ev.limits in problem.rotation_sets:
            rot_high.append(crit["seatback_rot_max_deg"])
    ops = _SmoothOps(ca.DM(problem.weights), b)
    terms = {"points": scores, "margin": margins, "capping": capping, "packaging": packaging, "xsp": xsp,
             "rotation": rot_high, "capped": capped}
    J = OBJECTIVES[objective.kind].value(ops, objective, terms)
    if objective.direction == "maximize":
        J = -J  # the optimizers minimise
    g = [k.value(ops, terms, lim) for k, lim in active_constraints(study.constraints)]
    g = [x for x in g if x is not None]  # a constraint no pulse is subject to is left out
    G = ca.vertcat(*g) if g else ca.MX.zeros(0)
    return J, G


class _SmoothOps:
    """The reductions of :mod:`seattune.optimize.objectives` on CasADi expressions: weighted sums
    with the pulse weights ``w`` (a DM), maxima by ``b``'s log-sum-exp."""

    none_applies = None

    def __init__(self, w, b):
        self.w, self.b = w, b

    def weighted(self, xs):
        return ca.dot(self.w, ca.vertcat(*xs))

    def largest(self, xs, scale):
        return self.b.max(ca.horzcat(*xs), scale)

    @staticmethod
    def count(xs):
        return ca.sum1(ca.vertcat(*xs))


def _jit_with_reverse(step: ca.Function) -> ca.Function:
    from seattune.simulation import _cache

    # the folder is removed at exit (``jit_directory``): CasADi is told not to remove its files
    # itself, which it would try after that and warn about each one
    jo = {"flags": ["-O1"], "verbose": False, "directory": _cache.jit_directory(), "cleanup": False}
    opts = {"jit": True, "compiler": "shell", "jit_options": jo, "jit_cleanup": False, "cse": True}
    sx_in = [ca.SX.sym(step.name_in(i), step.sparsity_in(i)) for i in range(step.n_in())]
    return ca.Function(step.name(), sx_in, step.call(sx_in), step.name_in(), step.name_out(),
                       {**opts, "reverse_options": dict(opts)})


def _smooth_criteria(ch, ts_exact, dt: float, eps, windows=None) -> dict:
    """Every criterion (seattune.criteria.definitions) of the output channels ``ch`` (1 x n rows)
    with the smooth backend; the windows and HrCt are the exact run ``ts_exact``'s."""
    n = ch["head_ax_m_s2"].size2()
    signal = D.filtered_signals(ch, lambda name, x, cfc: cfc_filter_function(n, dt, cfc)(x))
    win, contact = criterion_windows(ts_exact.time, ts_exact["hr_force_n"],
                                     cfc_filter(ts_exact["head_vx_rel_m_s"], dt, D.CFC_ACCEL), windows)
    return D.evaluate(Smooth(eps), window_inputs(signal, win, contact, ts_exact.time, dt, ch))


def _smooth_margin(crit, lim, eps, kind: str):
    """Smooth ``score_margin`` margin of one pulse (seattune.scoring.rules.hpl_margin or
    capping_margin), before the 'not capped' factor."""
    margin = rules.hpl_margin if kind == "hpl" else rules.capping_margin
    return margin(Smooth(eps), crit, lim)


def _smooth_score(crit, lim, eps):
    """Smooth Euro NCAP points of one pulse and the smooth 'not capped' factor
    (seattune.scoring.rules); a criterion the limit set names that ``crit`` lacks raises."""
    b = Smooth(eps)
    return rules.total(b, rules.criterion_points(b, crit, lim), rules.caps(b, crit, lim), rules.deduction(b, crit, lim))
