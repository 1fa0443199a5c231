"""Gradient-based tuning: SLSQP or IPOPT on the smooth objective with smoothing continuation.

Start from the paper's parameters (the model defaults) or, in hybrid mode, from the best
feasible black-box trial of the same study; run scipy's SLSQP or IPOPT (bounds and the smooth
constraints, exact gradients from CasADi's reverse mode) for each smoothing level of the
schedule (start smooth, tighten); re-evaluate the result with the exact model and add it to the
same Optuna study (``origin = "gradient"``), so one database holds every result.
"""

from __future__ import annotations

import logging
from typing import Sequence

import casadi as ca
import numpy as np
import optuna
from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

from seattune.errors import InputError
from seattune.optimize._loop import heartbeat_interval
from seattune.optimize import _definition, _signals
from seattune.optimize._records import compact_pulses
from seattune.optimize._runner import (_label, create_or_load, fail_stale_trials, open_storage, paper_design, redact,
                                      sole_run)
from seattune.optimize.problem import TuningProblem
from seattune.optimize.smooth_objective import build_smooth_objective
from seattune.optimize.study import StudyDefinition

log = logging.getLogger(__name__)

DEFAULT_SCHEDULE = (0.1,)
"""Smoothing levels. The level must be one where the AD gradient is the smooth objective's
derivative at all: at the 0.1 ms control period (issue 19) the smooth model's closed loop at
eps = 0.01 (the default before) has a tangent that grows by about 1e6 from 115 ms on (the
effective-mass hold and the profile held at the floor's velocity, switches 1e-3 m/s and
1e-2 m/s^2 wide there), so its AD gradient is no derivative one can use: on the quickstart
variables and SN16 + TR24 it is 1.3-1.9 times the central differences of the same smooth
objective and 7-9 degrees off them at every step from 1e-2 down to 1e-6 of the range. At eps =
0.1 the two agree to 0.01 degree at steps of 1e-4 to 1e-6 (benchmarks/ad_check.py,
results/gradient/README.md; tests/test_gradient.py). On all 23 pulses they agree at eps 0.1
(0.09 degrees and 0.25 % at steps of 1e-4, 0.46 degrees and 0.7 % at 1e-3) since the smooth
command u lags the sampled rule (16) by eps x damper.tau: before, SN20's loop through (14) with
a gain of 3-6 per period made AD 6e13 times the differences (docs/model.md, "Exact and smooth
variants"). That lag bounds such loops down to a gain of -(1 + 2 tau / dt), -21 at 0.1 and -3
at 0.01, one more reason for 0.1. The smooth objective is then biased
against the exact one (results/gradient/line_scans), so each level is still accepted only if
the exact objective improves. (Earlier, at the 1 ms period, on the shipped study: no level
tested gave a smooth gradient within cosine 0.9 of the exact objective's differences,
results/gradient/eps_scan.json.)"""


def _distribution(v):
    if v.kind == "choice":
        return CategoricalDistribution(list(v.choices))
    if v.kind == "int":
        return IntDistribution(int(v.lower), int(v.upper), log=v.log)
    return FloatDistribution(v.lower, v.upper, log=v.log)


GRADIENT_ORIGINS = ("gradient", "gradient-probe", "gradient-iterate")


def start_point(study: StudyDefinition, ostudy: optuna.Study, hybrid: bool) -> tuple[dict, str]:
    """Where a gradient run starts: ``hybrid``, the best feasible black-box trial; otherwise the
    last run's best accepted gradient point if the study has one (a run resumes), else the paper's
    design (the model defaults)."""
    done = ostudy.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    sign = 1 if ostudy.direction == optuna.study.StudyDirection.MINIMIZE else -1
    if hybrid:
        box = [t for t in done if t.user_attrs.get("feasible") and t.user_attrs.get("origin") not in GRADIENT_ORIGINS]
        if box:
            best = min(box, key=lambda t: sign * t.value)
            return {k: float(v) for k, v in best.params.items()}, f"best black-box trial {best.number}"
        log.warning("no feasible black-box trial yet: starting from the model defaults")
    else:
        kept = [t for t in done if t.user_attrs.get("origin") in GRADIENT_ORIGINS and t.user_attrs.get("accepted")]
        if kept:
            best = min(kept, key=lambda t: (excess(t.system_attrs.get("constraints", [])), sign * t.value))
            return {k: float(v) for k, v in best.params.items()}, f"trial {best.number}, where the last gradient run got to"
    return paper_design(study), "model defaults (paper's parameters)"


def constraint_offset(problem: TuningProblem, x: np.ndarray, g_smooth: np.ndarray) -> np.ndarray:
    """Smooth minus exact constraint values at the level's start point ``x``.

    The smooth constraints differ from the exact ones, through the smoothed model and the
    log-sum-exp maxima over samples and pulses: on the 2-pulse test study the stroke is 1.2 cm
    low at eps = 3 and 0.1 cm high at eps = 0.3. A design that meets the exact constraints can
    then look infeasible to SLSQP (which stops with "inequality constraints incompatible"), or
    the reverse. Subtracting this offset makes each constraint exact at the start point while
    keeping the smooth gradient."""
    study = problem.study
    ev = problem.evaluate({v.name: v.from_internal(xi) for v, xi in zip(study.variables, x)})
    exact = dict(zip(problem.constraint_names, ev.constraints))
    c = study.constraints
    has_high = any(p.limits == "high" for p in ev.pulses)
    names = [name for name, on in (("seatpan_stroke_cm", c.max_seatpan_stroke_cm is not None),
                                   ("seatback_rotation_deg", c.max_seatback_rotation_deg is not None and has_high),
                                   ("capped_pulses", c.no_capping)) if on]
    if len(names) != g_smooth.size:
        raise RuntimeError(f"smooth constraints {g_smooth.size} do not match {names}")
    return np.array([g - exact[name] for g, name in zip(g_smooth, names)])


def excess(constraints) -> float:
    """Total exceedance of the exact constraints, each in units of its scale (cm / 1 cm, degrees /
    1 degree, capped pulses / 1): 0 when feasible."""
    return float(sum(max(float(c), 0.0) for c in constraints))


def violation(problem: TuningProblem, constraints) -> float:
    """:func:`excess` of an evaluation's constraints (the problem names them)."""
    return excess(constraints)


def better(new: tuple[float, float], old: tuple[float, float], tol: float = 1e-9) -> bool:
    """Feasibility first: (violation, objective to minimise) pairs; a smaller violation wins,
    an equal one (both feasible: 0) is decided by the objective."""
    if new[0] < old[0] - tol:
        return True
    if new[0] > old[0] + tol:
        return False
    return new[1] < old[1] - tol


SOLVERS = ("slsqp", "ipopt")
"""The NLP solvers of a smoothing level: scipy's SLSQP (the objective, its gradient, the
constraints and their Jacobian from one call per iterate) or IPOPT through CasADi's ``nlpsol``
(interior point, limited-memory Hessian; CasADi builds its own derivative functions of the
same smooth objective)."""


def run_gradient(study: StudyDefinition, *, storage_url: str, hybrid: bool = False,
                 schedule: Sequence[float] = DEFAULT_SCHEDULE, max_iterations: int = 20,
                 jit: bool = True, allow_changed_problem: bool = False, solver: str = "slsqp",
                 echo=print, timeout_s: float | None = None) -> optuna.trial.FrozenTrial:
    """``solver`` (:data:`SOLVERS`) per smoothing level in the unit box (each variable scaled to
    [0, 1] by its bounds), printing each iteration.

    Every iterate is evaluated with the exact model and recorded in the study as it comes
    (``origin = "gradient-iterate"``): the smooth problem only approximates the exact one, so its
    minimiser may sit just past an exact constraint where an earlier iterate was feasible and
    better (:class:`ExactIterates`). A level's result is its best iterate on the exact model
    (feasibility first, :func:`better`; the level's start if it made none), recorded once more
    as the level's trial (``origin = "gradient"``, user attributes ``level_eps``, ``solver``,
    ``accepted`` and ``history``) and accepted only if it improves the exact objective. The next
    level starts from the last accepted point: a homotopy in eps checked on the exact model at
    every level. Returns the best recorded trial (the last accepted one, else the last level's).

    ``timeout_s``: past it, the level under way stops at its last iterate (evaluated and
    recorded as above) and no further level starts. SIGTERM or SIGINT stops the run at the next
    iterate (IPOPT's or SLSQP's, after the C++ computation under way): the level under way is
    recorded at its best checked iterate (accepted if better, so a run started again continues
    from it) and a :class:`~seattune.errors.Fault` says where the trials are."""
    if solver not in SOLVERS:
        raise InputError("--solver", f"{solver!r}: expected one of {', '.join(SOLVERS)}")
    with _signals.stops_as_fault(str(study.path), "stopped at an iterate; every iterate evaluated so far is kept in "
                                 f"{redact(storage_url)}, the level under way recorded at its best; run the same "
                                 "command to continue from the last accepted point"):
        return _run_levels(study, storage_url, hybrid, schedule, max_iterations, jit, allow_changed_problem,
                           solver, echo, timeout_s)


def _run_levels(study, storage_url, hybrid, schedule, max_iterations, jit, allow_changed_problem, solver, echo,
                timeout_s):
    import time

    from seattune.optimize.report import paper_trial

    deadline = None if timeout_s is None else time.monotonic() + timeout_s

    ostudy, design, origin = prepare(study, storage_url, hybrid, allow_changed_problem)
    problem = TuningProblem(study)
    sign = -1.0 if study.objectives[0].direction == "maximize" else 1.0
    box = UnitBox(study)
    lo, span = box.lo, box.span
    u = box.unit(design)
    inside = all(v.lower <= design[v.name] <= v.upper for v in study.variables)
    u_start = u.copy()
    # the start is the design itself, not its round trip through the unit box (a log variable's
    # 250 would come back as 249.99999999999994)
    to_design = lambda w: dict(design) if inside and np.array_equal(w, u_start) else box.design(w)
    ev = problem.evaluate(to_design(u))
    current = (violation(problem, ev.constraints), sign * ev.values[0])
    if inside and origin.startswith("model defaults") and paper_trial(ostudy.get_trials(deepcopy=False)) is None:
        # the paper's design evaluated first in a study: the trial reports compare against (as
        # the trust region and the black-box runs record it)
        record_trial(ostudy, study, problem, design, ev, {"origin": "paper", "start": origin,
                                                          "pulses": compact_pulses(ev)})
    echo(f"start ({origin}): exact objective {ev.values[0]:.6f}, violation {current[0]:.4g}")
    history, best_trial, last_trial = [], None, None
    for eps in schedule:
        _signals.check()
        if deadline is not None and time.monotonic() > deadline:
            echo(f"time limit reached: level eps {eps:g} not started")
            break
        obj = build_smooth_objective(problem, lo + span * u, eps, jit=jit)  # compiled once (eps is an input)
        level = _ipopt_level if solver == "ipopt" else _slsqp_level
        checked = ExactIterates(problem, to_design, sign, u)
        record = lambda u_i, ev_i, i, e=eps: record_trial(ostudy, study, problem, to_design(u_i), ev_i, {
            "origin": "gradient-iterate", "start": origin, "level_eps": e, "solver": solver, "iteration": i,
            "pulses": compact_pulses(ev_i)})
        on_iterate = lambda u_i, i: checked.check(u_i, i, record)
        u_end, nit, message = level(obj, problem, u, lo, span, eps, sign, max_iterations, deadline, echo,
                                    on_iterate=on_iterate)
        stopped = _signals.requested() is not None  # a stop signal: the level ends at its best checked iterate
        if not stopped:
            checked.check(u_end, nit, record)
        elif checked.best is None:
            _signals.check()  # stopped before its first iterate: nothing to record
        u_new, cand, ev_new, at = checked.best or (u.copy(), current, ev, "no iterate: the level's start")
        fun = None if stopped else float(sign * obj.value(lo + span * u_new, eps))
        accepted = better(cand, current)
        echo(f"eps {eps:g}: exact objective {ev_new.values[0]:.6f} (violation {cand[0]:.4g}, {at}) against "
             f"{sign * current[1]:.6f} (violation {current[0]:.4g}): {'accepted' if accepted else 'rejected'} "
             f"({nit} iterations, {message}; {checked.count} iterates checked on the exact model)")
        log.info("eps %.3g: exact %.6g, %s", eps, ev_new.values[0], "accepted" if accepted else "rejected")
        history.append({"eps": eps, "solver": solver, "smooth_objective": fun, "iterations": nit,
                        "message": message, "exact_objective": float(ev_new.values[0]),
                        "violation": cand[0], "accepted": accepted, "iterates_checked": checked.count,
                        "chosen": at})
        last_trial = record_trial(ostudy, study, problem, to_design(u_new), ev_new, {
            "origin": "gradient", "start": origin, "schedule": list(schedule), "history": list(history),
            "level_eps": eps, "solver": solver, "accepted": accepted, "pulses": compact_pulses(ev_new)})
        if accepted:
            u, current, ev, best_trial = u_new, cand, ev_new, last_trial
        _signals.check()  # after the level's record: a run started again continues from it
    return best_trial or last_trial


def _slsqp_level(obj, problem, u, lo, span, eps, sign, max_iterations, deadline, echo, on_iterate=None):
    """One smoothing level by SLSQP from ``u``: (end point, iterations, message).
    ``on_iterate(u, k)``, if given, is called with each iterate ``u`` (iteration ``k``) and
    returns a text that ends the iteration's line."""
    import time

    from scipy.optimize import minimize

    cache: dict = {}

    def evaluate(z):
        key = tuple(np.round(z, 14))
        if key not in cache:
            _signals.check()
            if deadline is not None and time.monotonic() > deadline:
                raise OutOfTime
            cache.clear()
            J, dJ, g, dg = obj(lo + span * np.asarray(z), eps)
            cache[key] = (J, dJ * span, g, dg * span[None, :])
        return cache[key]

    cons, offset = [], None
    if evaluate(u)[2].size:
        offset = constraint_offset(problem, lo + span * u, evaluate(u)[2])
        cons = [{"type": "ineq", "fun": lambda z, o=offset: -(evaluate(z)[2] - o),
                 "jac": lambda z: -evaluate(z)[3]}]
    iteration = [0]
    last = [u.copy()]

    def progress(z):
        iteration[0] += 1
        last[0] = np.array(z)
        J, _, g, _ = evaluate(z)
        worst = float(np.max(g - offset)) if offset is not None else float("nan")
        tail = "" if on_iterate is None else f"; {on_iterate(last[0], iteration[0])}"
        echo(f"eps {eps:g} iteration {iteration[0]}: smooth objective {sign * J:.6f}, "
             f"largest smooth constraint {worst:.4g}{tail}")

    try:
        res = minimize(lambda z: evaluate(z)[0], u, jac=lambda z: evaluate(z)[1], method="SLSQP",
                       bounds=[(0.0, 1.0)] * u.size, constraints=cons, callback=progress,
                       options={"maxiter": max_iterations, "ftol": 1e-7})
        return np.clip(res.x, 0.0, 1.0), int(res.nit), str(res.message)
    except OutOfTime:
        return np.clip(last[0], 0.0, 1.0), iteration[0], "time limit: last iterate"
    except _signals.Interrupted as exc:
        return np.clip(last[0], 0.0, 1.0), iteration[0], f"{exc}: last iterate"


def _ipopt_level(obj, problem, u, lo, span, eps, sign, max_iterations, deadline, echo, on_iterate=None):
    """One smoothing level by IPOPT from ``u`` (``nlpsol``, limited-memory Hessian, the smooth
    constraints offset to the exact ones at ``u`` as for SLSQP; past ``deadline`` its iteration
    callback stops it at the iterate it has): (end point, iterations, IPOPT's return status).
    ``on_iterate`` as for :func:`_slsqp_level` (not called for IPOPT's iteration 0, the start)."""
    import time

    z = ca.MX.sym("z", u.size)
    nlp = obj.oracle(z, ca.DM(lo) + ca.DM(span) * z, eps)
    n_g = nlp.numel_out(1)
    offset = None
    if n_g:
        offset = constraint_offset(problem, lo + span * u, np.asarray(obj.value_fn(lo + span * u, eps)[1]).ravel())
    opts = {"ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": int(max_iterations),
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
    watch = _IpoptIterations(u.size, n_g, offset, deadline, eps, sign, echo, on_iterate)  # alive through the solve
    opts["iteration_callback"] = watch
    nlpsolver = ca.nlpsol("smooth_level", "ipopt", nlp, opts)  # builds IPOPT's derivative functions
    if deadline is not None and time.monotonic() > deadline:
        echo(f"eps {eps:g} IPOPT: time limit reached while building its derivative functions: not started")
        return u.copy(), 0, "time limit: not started"
    bounds = {"lbg": -np.inf, "ubg": offset} if offset is not None else {}  # g - offset <= 0
    res = nlpsolver(x0=u, lbx=0.0, ubx=1.0, **bounds)
    stats = nlpsolver.stats()
    u_new = np.clip(np.asarray(res["x"]).ravel(), 0.0, 1.0)
    worst = float(np.max(np.asarray(res["g"]).ravel() - offset)) if offset is not None else float("nan")
    echo(f"eps {eps:g} IPOPT: smooth objective {sign * float(res['f']):.6f}, largest smooth constraint {worst:.4g}")
    return u_new, int(stats.get("iter_count", 0)), str(stats.get("return_status", "unknown"))


class _IpoptIterations(ca.Callback):
    """IPOPT's iteration callback: prints each iterate as the SLSQP path does (the largest smooth
    constraint less its ``offset``) and asks IPOPT to stop (``User_Requested_Stop``) once
    ``deadline`` (time.monotonic) has passed or a stop signal has come."""

    def __init__(self, nx, ng, offset, deadline, eps, sign, echo, on_iterate=None):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.offset, self.deadline = nx, ng, offset, deadline
        self.eps, self.sign, self.echo, self.on_iterate = eps, sign, echo, on_iterate
        self.iteration = -1  # IPOPT reports its start as iteration 0
        self.construct("ipopt_iterations", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        import time

        self.iteration += 1
        if _signals.requested():  # never raise through IPOPT: ask it to stop
            return [1]
        out = dict(zip(ca.nlpsol_out(), arg))
        worst = float(np.max(np.asarray(out["g"]).ravel() - self.offset)) if self.ng else float("nan")
        tail = ""
        if self.on_iterate is not None and self.iteration > 0:
            tail = f"; {self.on_iterate(np.clip(np.asarray(out['x']).ravel(), 0.0, 1.0), self.iteration)}"
        self.echo(f"eps {self.eps:g} IPOPT iteration {self.iteration}: smooth objective "
                  f"{self.sign * float(out['f']):.6f}, largest smooth constraint {worst:.4g}{tail}")
        late = self.deadline is not None and time.monotonic() > self.deadline
        return [1 if late or _signals.requested() else 0]


class ExactIterates:
    """A level's iterates on the exact model: each new point evaluated once, recorded (through
    the ``record(u, ev, iteration)`` it is handed) and compared with the best so far (feasibility
    first, :func:`better`). ``best`` is (u, (violation, objective to minimise), evaluation,
    which iterate), None until an iterate other than the level's start ``u0`` is checked."""

    def __init__(self, problem: TuningProblem, to_design, sign: float, u0):
        self.problem, self.to_design, self.sign = problem, to_design, sign
        self.best = None
        self.seen = {self._key(u0)}

    @property
    def count(self) -> int:
        """How many iterates were evaluated (the start is not one)."""
        return len(self.seen) - 1

    @staticmethod
    def _key(u):
        return tuple(np.round(np.asarray(u, dtype=float), 12))

    def check(self, u, iteration, record) -> str:
        """Evaluate and record iterate ``u`` (unless already seen): the text for its line."""
        key = self._key(u)
        if key in self.seen:
            return "exact: as before"
        self.seen.add(key)
        ev = self.problem.evaluate(self.to_design(u))
        record(np.array(u), ev, iteration)
        cand = (violation(self.problem, ev.constraints), self.sign * ev.values[0])
        if self.best is None or better(cand, self.best[1]):
            self.best = (np.array(u), cand, ev, f"iterate {iteration}")
        return f"exact {ev.values[0]:.6f} (violation {cand[0]:.4g})"


class OutOfTime(Exception):
    """The time budget is spent (raised where an evaluation would start)."""


def prepare(study: StudyDefinition, storage_url: str, hybrid: bool, allow_changed: bool):
    """The study in its storage (definition recorded, stale trials failed) and the start:
    (optuna study, start design, what the start is)."""
    other = [f"{v.name} ({v.kind})" for v in study.variables if v.kind != "float"]
    if other:
        raise InputError(f"{study.path}: parameters", f"{', '.join(other)}: gradient-based tuning needs "
                                                      "continuous (float) design variables")
    if len(study.objectives) != 1:
        raise InputError(f"{study.path}: objectives", f"{len(study.objectives)} objectives: gradient-based "
                                                     "tuning needs one")
    storage = open_storage(storage_url)
    ostudy = create_or_load(study, storage)
    _definition.record(ostudy, study, allow_changed=allow_changed)
    _label(ostudy, study)
    if heartbeat_interval(storage) is None:  # with a heartbeat, live workers' trials must stay RUNNING
        with sole_run(storage_url):
            fail_stale_trials(ostudy)
    design, origin = start_point(study, ostudy, hybrid)
    return ostudy, design, origin


def record_trial(ostudy, study, problem, design, ev, attrs: dict):
    """Add one exact evaluation to the study now (a killed run keeps what it recorded), with the
    user attributes ``attrs`` beside the constraints, feasibility, the study's definition hash and
    the parameters it simulated with (:mod:`seattune.optimize._provenance`)."""
    from seattune.optimize import _provenance

    resolved = _provenance.recorder_for(study).attrs(ostudy, problem.parameters(design))
    trial = optuna.trial.create_trial(
        params=design, distributions={v.name: _distribution(v) for v in study.variables},
        values=list(ev.values), system_attrs={"constraints": list(ev.constraints)},  # as record_constraints
        user_attrs={**attrs, **resolved, "constraints": dict(zip(problem.constraint_names, ev.constraints)),
                    "feasible": ev.feasible, _definition.TRIAL_ATTR: study.file_sha256})
    ostudy.add_trial(trial)
    return ostudy.trials[-1]


class UnitBox:
    """The design variables scaled to [0, 1] between their bounds (in internal coordinates: log10
    for log-scale variables)."""

    def __init__(self, study: StudyDefinition):
        if any(v.kind != "float" for v in study.variables):
            raise InputError(f"{study.path}: parameters", "gradient-based tuning needs continuous (float) design "
                                                          "variables")
        self.variables = study.variables
        self.lo = np.array([v.internal_bounds[0] for v in study.variables])
        self.span = np.array([v.internal_bounds[1] - v.internal_bounds[0] for v in study.variables])

    def unit(self, design) -> np.ndarray:
        x = np.array([v.to_internal(min(max(design[v.name], v.lower), v.upper)) for v in self.variables])
        return np.clip((x - self.lo) / self.span, 0.0, 1.0)

    def design(self, u) -> dict[str, float]:
        return {v.name: min(max(v.from_internal(xi), v.lower), v.upper)  # no rounding past a bound
                for v, xi in zip(self.variables, self.lo + self.span * np.asarray(u))}
