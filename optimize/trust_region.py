"""Gradient-based tuning on the exact model: a trust region whose steps are accepted on it.

Why not the smooth model's AD gradient: measured on the shipped study (17 variables, 23 pulses;
``results/gradient/eps_scan.json``) it does not point where the exact objective goes at any
smoothing width tried (cosine with exact central differences -0.65 to 0.53): the semiactive
controller's decisions (release, end-stop hold, M_TE hold) are switches that the smoothing moves.
Here the gradient and the constraint Jacobian are the exact model's own, by central differences
at a step the switches do not hide (:data:`STEP`, in the unit box where each variable spans
[0, 1] between its bounds; one-sided at a bound), and no step is kept unless the exact model
confirms it.

One iteration, from the unit-box point u (merit phi = f + mu * violation, f the objective to
minimise, violation the total exceedance of the exact constraints, :func:`gradient.excess`):

1. g = grad f and J = the constraints' Jacobian at u: 2 n exact evaluations of the pulse set
   (the pulses spread over ``n_jobs`` processes), each recorded in the study
   (``origin = "gradient-probe"``: they are exact evaluations of designs like any trial).
2. the step d minimises the model g.d + sigma/2 |d|^2 + mu sum_i max(c_i + J_i d, 0) over
   |d_j| <= radius, 0 <= u + d <= 1 (:func:`_step`; the constraints elastic, so an infeasible
   start such as the paper's design gets a step towards feasibility).
3. the exact merit at u + d (recorded, ``origin = "gradient"``) against the model's prediction:
   rho = actual / predicted reduction. Accepted if rho > 0.1 (the next iteration starts there);
   the radius doubles (to at most 0.5) when rho > 0.75 and the step reached the region's edge,
   halves when the step is rejected. Where a probe of step 1 has a lower exact merit than the
   point the step leads to, the iteration moves to that probe instead (the exact model's word
   over the model's).

When the radius falls below the difference step (a change the differences cannot resolve), the
step halves and the region restarts at four steps, down to :data:`MIN_STEP`; it stops there,
after ``max_iterations`` or at ``timeout_s``; a killed run keeps every recorded trial.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import optuna

from seattune.errors import InputError, SimulationError
from seattune.optimize._records import compact_pulses
from seattune.optimize.gradient import OutOfTime, UnitBox, excess, prepare, record_trial
from seattune.optimize.problem import TrialFailed, TuningProblem
from seattune.optimize.study import StudyDefinition

log = logging.getLogger(__name__)

STEP = 0.02
"""Central-difference step in the unit box (2 % of each variable's range). On the small test
problem (Kv and K_MR, SN16) differences at 2 % and 5 % agree in direction (cosine > 0.99); at
0.5 % single controller decisions flip between the probes and the differences are noise."""

MIN_STEP = 0.005
"""When the radius falls below the difference step, the step halves (the region restarts at 4
steps) down to this; below it single decisions of the controller flip between probes."""

PENALTY = 10.0
"""mu, objective units per unit of violation (cm of stroke, degrees of rotation, capped pulses):
the objectives move by tenths of a point between designs, so 0.1 cm of excess stroke outweighs
any gain the objective could offer (an exact penalty: its minimiser is feasible)."""

RADIUS0, RADIUS_MAX = 0.1, 0.5
ACCEPT, EXPAND = 0.1, 0.75


def run_trust_region(study: StudyDefinition, *, storage_url: str, hybrid: bool = False, n_jobs: int = 1,
                     max_iterations: int = 20, step: float = STEP, penalty: float = PENALTY,
                     radius: float = RADIUS0, allow_changed_problem: bool = False, echo=print,
                     timeout_s: float | None = None) -> optuna.trial.FrozenTrial:
    """Run the trust region on a study from the paper's design (``hybrid``: from the best
    feasible black-box trial of the study), recording every exact evaluation in the study, and
    return the trial of the last accepted point (feasibility first, then the objective)."""
    from seattune.optimize import _signals
    from seattune.optimize._runner import redact

    with _signals.stops_as_fault(str(study.path), "stopped after the evaluation under way; every finished "
                                 f"evaluation is kept in {redact(storage_url)}; run the same command to continue "
                                 "from the last accepted point"):
        return _run(study, storage_url, hybrid, n_jobs, max_iterations, step, penalty, radius,
                    allow_changed_problem, echo, timeout_s)


def _run(study, storage_url, hybrid, n_jobs, max_iterations, step, penalty, radius, allow_changed_problem, echo,
         timeout_s):
    from seattune.optimize import _signals
    from seattune.optimize.report import paper_trial

    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    ostudy, design, origin = prepare(study, storage_url, hybrid, allow_changed_problem)
    # the paper's design evaluated first in a study: its trial is the one reports compare against
    as_paper = origin.startswith("model defaults") and paper_trial(ostudy.get_trials(deepcopy=False)) is None
    problem = TuningProblem(study, n_jobs=n_jobs)
    sign = -1.0 if study.objectives[0].direction == "maximize" else 1.0
    box = UnitBox(study)
    trials, pending = {}, {}

    def exact(u, kind, attrs):
        _signals.check()  # between evaluations: a stop signal never cuts one short
        if deadline is not None and time.monotonic() > deadline:
            raise OutOfTime
        try:
            ev = problem.evaluate(box.design(u))
        except TrialFailed as exc:
            log.warning("%s at %s: %s", kind, np.round(u, 4).tolist(), exc)
            return None
        if kind == "probe":
            trials[tuple(u)] = record_trial(ostudy, study, problem, box.design(u), ev, {
                "origin": "gradient-probe", "start": origin, **attrs, "pulses": compact_pulses(ev)})
        else:  # recorded when its acceptance is known (report)
            pending[tuple(u)] = (ev, attrs)
        return sign * ev.values[0], np.array(ev.constraints)

    def report(it, u, f, c, accepted, line):
        if tuple(u) in pending:
            ev, attrs = pending.pop(tuple(u))
            kind = "paper" if as_paper and attrs.get("iteration") == 0 else "gradient"
            trials[tuple(u)] = record_trial(ostudy, study, problem, box.design(u), ev, {
                "origin": kind, "start": origin, **attrs, "accepted": accepted, "pulses": compact_pulses(ev)})
        echo(line.replace("{objective}", f"{sign * f:.6f}" if np.isfinite(f) else "nan"))

    result = minimise(exact, box.unit(design), step=step, penalty=penalty, radius=radius,
                      max_iterations=max_iterations, echo=report, start=origin,
                      names=[v.name for v in study.variables])
    best = trials.get(tuple(result.u))
    if best is None:
        raise InputError(f"{study.path}: budget.timeout_s (or --timeout)", f"{timeout_s!r} s ran out before the start "
                         "was evaluated: expected a limit longer than one evaluation of the pulse set")
    return ostudy.trials[best.number]


@dataclass
class Result:
    """What the trust region returns: the last accepted point in the unit box, its objective,
    constraints and merit, and the iteration and evaluation counts."""

    u: np.ndarray
    """The last accepted point (the unit box)."""
    f: float
    constraints: np.ndarray
    merit: float
    iterations: int
    evaluations: int
    message: str


def minimise(fun, u0, *, step: float = STEP, penalty: float = PENALTY, radius: float = RADIUS0,
             max_iterations: int = 20, echo=None, start: str = "start", names=None) -> Result:
    """The trust region on ``fun(u, kind, attrs) -> (f, c) | None`` over the unit box (``None``: the
    point cannot be evaluated; ``kind`` is "point" or "probe"; ``attrs`` what to record with it).
    Minimises f subject to c <= 0 from ``u0`` (which may violate c). ``echo(it, u, f, c, accepted,
    line)`` hears of each iteration. :class:`OutOfTime` raised by ``fun`` ends the run at the last
    accepted point."""
    echo = echo or (lambda *a: None)
    u = np.clip(np.asarray(u0, dtype=float), 0.0, 1.0)
    n = u.size
    names = names or [f"u{j}" for j in range(n)]
    count = [0]

    def evaluate(p, kind, attrs):
        count[0] += 1
        out = fun(p, kind, attrs)
        if out is None:
            return np.inf, np.inf, None
        f, c = float(out[0]), np.asarray(out[1], dtype=float)
        return f + penalty * excess(c), f, c

    try:
        phi, f, c = evaluate(u, "point", {"iteration": 0, "radius": radius})
    except OutOfTime:
        return Result(u, np.nan, np.zeros(0), np.inf, 0, count[0], "time limit before the start was evaluated")
    if c is None:
        raise SimulationError(f"the start ({start}) cannot be evaluated: its simulation failed (the trial's error "
                              "is recorded in the study)")
    echo(0, u, f, c, True, f"start ({start}): exact objective {{objective}}, violation {excess(c):.4g}")
    it, message = 0, f"{max_iterations} iterations"
    try:
        for it in range(1, max_iterations + 1):
            if radius < step:
                if step / 2 < MIN_STEP:
                    message = f"radius {radius:.3g} below the difference step {step:g}"
                    break
                step, radius = step / 2, 2 * step  # finer differences, a region of 4 new steps
                echo(it, u, f, c, True, f"iteration {it}: radius below the difference step: step {step:g}, "
                                        f"radius {radius:g} from here")
            g, J = np.zeros(n), np.zeros((c.size, n))
            best_probe = (np.inf, None, None, None)  # merit, f, c, u
            for j in range(n):
                lo_u, hi_u = u.copy(), u.copy()
                lo_u[j], hi_u[j] = max(u[j] - step, 0.0), min(u[j] + step, 1.0)
                attrs = {"iteration": it, "variable": names[j]}
                if lo_u[j] == u[j]:
                    lo_u = u
                if hi_u[j] == u[j]:
                    hi_u = u
                m_lo, f_lo, c_lo = evaluate(lo_u, "probe", attrs) if lo_u is not u else (phi, f, c)
                m_hi, f_hi, c_hi = evaluate(hi_u, "probe", attrs) if hi_u is not u else (phi, f, c)
                for m_p, f_p, c_p, u_p in ((m_lo, f_lo, c_lo, lo_u), (m_hi, f_hi, c_hi, hi_u)):
                    if c_p is not None and m_p < best_probe[0] and u_p is not u:
                        best_probe = (m_p, f_p, c_p, u_p.copy())
                if c_lo is None:  # a blow-up on one side: the other side's one-sided difference
                    f_lo, c_lo, lo_u = f, c, u
                if c_hi is None:
                    f_hi, c_hi, hi_u = f, c, u
                width = hi_u[j] - lo_u[j]
                if width > 0:
                    g[j], J[:, j] = (f_hi - f_lo) / width, (c_hi - c_lo) / width
            d, predicted = _step(g, J, f, c, phi, u, radius, penalty)
            if d is None:
                message = "the step's subproblem failed"
                break
            if predicted <= 1e-12 and best_probe[0] >= phi:
                message = f"no predicted decrease within radius {radius:.3g} (a stationary point)"
                break
            u_new = np.clip(u + d, 0.0, 1.0)
            phi_new, f_new, c_new = evaluate(u_new, "point", {"iteration": it, "radius": radius})
            rho = (phi - phi_new) / predicted if predicted > 1e-12 else -np.inf
            good = bool(rho > ACCEPT)
            # a probe better than where the step leads: go there (an exact evaluation like the step)
            to_probe = best_probe[0] < (phi_new if good else phi)
            echo(it, u_new, f_new, c_new, good and not to_probe,
                 f"iteration {it}: radius {radius:.3g}, exact objective {{objective}}, violation "
                 f"{excess(c_new) if c_new is not None else float('nan'):.4g}, merit {phi_new:.6g} (was "
                 f"{phi:.6g}, predicted {phi - predicted:.6g}): "
                 + ("accepted" if good and not to_probe else "a probe is better" if good else "rejected"))
            if good and rho > EXPAND and np.max(np.abs(d)) > 0.99 * radius:
                radius = min(2 * radius, RADIUS_MAX)
            elif not good:
                radius /= 2
            if to_probe:
                phi, f, c, u = best_probe[0], best_probe[1], best_probe[2], best_probe[3]
                echo(it, u, f, c, True, f"iteration {it}: moved to the best probe, exact objective "
                                        f"{{objective}}, violation {excess(c):.4g}, merit {phi:.6g}")
            elif good:
                u, phi, f, c = u_new, phi_new, f_new, c_new
    except OutOfTime:
        message = "time limit"
    echo(it, u, f, c, True, f"stopped ({message}): exact objective {{objective}}, violation {excess(c):.4g}")
    return Result(u, f, c, phi, it, count[0], message)


def _step(g, J, f, c, phi, u, radius, penalty):
    """The step d and the decrease of the merit's model it predicts: d minimises
    g.d + sigma/2 |d|^2 + mu sum_i max(c_i + J_i d, 0) over |d_j| <= radius, 0 <= u + d <= 1,
    sigma = max|g| / radius (unconstrained, the largest component of -g/sigma is the radius:
    each variable moves in proportion to its slope, a flat or noisy one hardly at all, unlike a
    linear programme's vertex that moves every variable by the radius). Solved as a QP in
    (d, s) with elastic slacks s >= c + J d (SLSQP; n + m variables)."""
    from scipy.optimize import minimize

    n, m = u.size, c.size
    sigma = max(float(np.max(np.abs(g))), 1e-12) / radius

    def model(z):
        d, s = z[:n], z[n:]
        return g @ d + 0.5 * sigma * d @ d + penalty * np.sum(s)

    def model_grad(z):
        return np.concatenate([g + sigma * z[:n], np.full(m, penalty)])

    cons = [{"type": "ineq", "fun": lambda z: z[n:] - (c + J @ z[:n]),
             "jac": lambda z: np.hstack([-J, np.eye(m)])}] if m else []
    z0 = np.concatenate([np.zeros(n), np.maximum(c, 0.0)])
    bounds = [(max(-radius, -ui), min(radius, 1.0 - ui)) for ui in u] + [(0.0, None)] * m
    res = minimize(model, z0, jac=model_grad, bounds=bounds, constraints=cons, method="SLSQP",
                   options={"maxiter": 200, "ftol": 1e-12})
    if not np.all(np.isfinite(res.x)):
        return None, 0.0
    d = np.clip(res.x[:n], [b[0] for b in bounds[:n]], [b[1] for b in bounds[:n]])
    predicted = phi - (f + g @ d + 0.5 * sigma * d @ d + penalty * excess(c + J @ d))
    return d, predicted
