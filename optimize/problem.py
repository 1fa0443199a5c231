"""The tuning problem: parameters in, objectives and constraints out.

What is evaluated is kept apart from how (serial, processes, a cluster: ``optimize/_runner.py``).
:class:`TuningProblem` turns a :class:`~seattune.optimize.study.StudyDefinition` into a function
of the design variables that simulates every pulse of the set and returns an
:class:`Evaluation`: the objective values (in the study's order), the constraint values
(feasible when all are <= 0, Optuna's convention) and the per-pulse criteria and scores.
Each objective kind and constraint below is defined once, in :mod:`seattune.optimize.objectives`
(this module and the smooth objective of the gradient path both evaluate those definitions).

Objectives (pulse weights w_i normalised to sum 1; points of the study's protocol, ``[scoring]``):

* ``score``: sum_i w_i points_i (Euro NCAP points, 0-3 per pulse with kaya2024, 0-1.5 with
  euroncap2026).
* ``score_margin``: the score plus ``margin_weight`` sum_i w_i m_i, m_i the pulse's margin in
  points (0 on a capped pulse): ``hpl``, the headroom below the higher performance limits
  (:func:`seattune.scoring.euroncap.hpl_margin`), or ``capping``, below the capping limits
  (:func:`~seattune.scoring.euroncap.capping_margin`). The tie-break where the score saturates.
* ``capping_percent``: sum_i w_i sum_c v_c pct_ic / sum_c v_c, pct_ic the criterion c of pulse
  i as a percentage of its capping limit (Figure 8), v_c the criterion weights (default: all
  criteria with a capping limit, weight 1).
* ``packaging``: the largest peak displacement over the pulses (cm) of the seat-pan or of the
  seatback's top edge (the paper's x_sp and x_sb).
* ``robustness``: ``worst`` = the smallest score (or largest capping percentage) over the pulses;
  ``spread`` = their weighted standard deviation.

Constraints: peak seat-pan stroke - 12 cm; peak seatback rotation - 32 degrees on the pulses
whose limit set has a seatback-rotation rule (a deduction or a capping limit on
``seatback_rot_max_deg``: the high set of kaya2024 and euroncap2026; every pulse where the
protocol has no such rule); the number of pulses with a capping limit exceeded, - 0.5.

Fault scenarios (``[faults]`` in the study): the pulse set runs under each chosen scenario
(:func:`seattune.simulation.faulted.evaluate_scenarios`); every objective and constraint above
is computed per scenario, then aggregated over the scenarios: ``worst`` = the worst value in the
objective's direction (min of a maximised one, max of a minimised one; max of each constraint),
``mean`` = the mean. :attr:`Evaluation.scenarios` keeps the per-scenario evaluations, and
:attr:`Evaluation.pulses` every (scenario, pulse) record, named ``SN16~power_loss_60ms``.

Pulse weighting ``delta_v_frequency``: weights by how often rear impacts of that severity occur.
The paper (Section 5.1) says most rear impacts are below the moderate regime and only 7 % above
25 km/h; the weights are 4 (delta-V <= 13 km/h), 2 (16 km/h), 1 (20 km/h) and 0.5 (24 km/h),
a documented assumption (halving per severity step), not a statistic.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import numpy as np

from seattune.optimize.objectives import OBJECTIVES, ExactOps, LazyTerms, active_constraints, packaging_key
from seattune.optimize.space import model_values
from seattune.optimize.study import Constraints, StudyDefinition
from seattune.pulses.io import resolve_pulses
from seattune.pulses.library import pulse_metrics
from seattune.criteria.backend import EXACT
from seattune.scoring import rules
from seattune.scoring.euroncap import capping_margin, hpl_margin, load_protocol
from seattune.simulation.batch import PulseEvaluation, evaluate_pulses
from seattune.simulation.simulator import SimulationOptions

ROTATION = "seatback_rot_max_deg"


def constraint_names(c: Constraints) -> list[str]:
    """Names of a study's constraints, in the order of :attr:`Evaluation.constraints`."""
    return [k.name for k, _ in active_constraints(c)]


def constraint_limits(c: Constraints) -> list[float]:
    """The limit of each constraint (the value c of a constraint is measured - limit)."""
    return [lim for _, lim in active_constraints(c)]


def rotation_sets(protocol) -> set[str]:
    """The limit sets on whose pulses the seatback-rotation constraint applies: those with a rule
    on ``seatback_rot_max_deg`` (a deduction or a capping limit), or all if none has one."""
    rule = {name for name, ls in protocol.limit_sets.items()
            if ROTATION in ls.criteria and ls.criteria[ROTATION].cl is not None
            or any(d.criterion == ROTATION for d in ls.deductions)}
    return rule or set(protocol.limit_sets)


def violations(c: Constraints, values) -> dict[str, float]:
    """By how much each violated constraint is exceeded: cm, degrees, or a count of capped pulses."""
    out = {}
    for name, value in zip(constraint_names(c), values):
        if value > 0:
            out[name] = float(value + 0.5) if name == "capped_pulses" else float(value)
    return out


class TrialFailed(RuntimeError):
    """A pulse of the trial could not be simulated (non-finite state); the reason is the message."""


def delta_v_frequency_weight(delta_v_kmh: float) -> float:
    """The weight of a pulse by its delta-v (km/h) for the ``delta_v_frequency`` weighting: low-severity
    impacts are the common ones (4, 2, 1 below 14, 18, 22 km/h; 0.5 above)."""
    for limit, weight in ((14.0, 4.0), (18.0, 2.0), (22.0, 1.0)):
        if delta_v_kmh < limit:
            return weight
    return 0.5


@dataclass(frozen=True)
class Evaluation:
    """One design evaluated on the study's pulses: the objective values, the constraint values (<= 0 is
    met), the per-pulse evaluations and, with ``[faults]``, the evaluation under each scenario."""

    values: tuple[float, ...]
    constraints: tuple[float, ...]
    pulses: tuple[PulseEvaluation, ...] = field(repr=False)
    scenarios: Mapping[str, "Evaluation"] = field(default_factory=dict, repr=False)
    """With ``[faults]``: the evaluation under each scenario (name -> Evaluation), in study order."""

    @property
    def feasible(self) -> bool:
        return all(c <= 0 for c in self.constraints)

    def pulse_records(self) -> list[dict]:
        return [{"pulse": ev.number, "name": ev.pulse, "limits": ev.limits, "score": ev.score.get("points"),
                 "criteria": ev.criteria} for ev in self.pulses]


def base_values(study: StudyDefinition) -> dict[str, float]:
    """Every model parameter's value where the design does not set it: the study's fixed values
    over the model defaults (what step variables start from)."""
    from seattune.model.system import model_parameters

    return {**{p.name: p.default for p in model_parameters(study.seat, controller=study.controller)}, **study.fixed}


class TuningProblem:
    """Objectives and constraints of a study as a function of the design variables."""

    def __init__(self, study: StudyDefinition, n_jobs: int = 1, client=None):
        self.study = study
        self.n_jobs = n_jobs
        self.client = client  # a dask.distributed.Client: the pulses run on its cluster
        self.pulses = resolve_pulses(study.pulse_set)
        w = []
        for p in self.pulses:
            base = 1.0 if study.weighting == "uniform" else delta_v_frequency_weight(pulse_metrics(p).delta_v_kmh)
            w.append(base * float(study.pulse_weights.get(p.name, 1.0)))
        unknown = set(study.pulse_weights) - {p.name for p in self.pulses}
        if unknown:
            from seattune.errors import InputError

            raise InputError(f"{study.path}: pulses.weights", f"{sorted(unknown)} are not in the pulse set")
        w = np.asarray(w)
        if w.sum() <= 0:
            from seattune.errors import InputError

            raise InputError(f"{study.path}: pulses.weights", "all weights are zero")
        # a robust study over occupants: the pulse set once per occupant, each occupant weighing
        # equally (objectives are then means over occupants, worst/packaging/constraints over all)
        n_occ = len(study.occupants)
        self.weights = np.tile(w / w.sum(), n_occ) / n_occ
        self._base = base_values(study)
        self.options = SimulationOptions(duration_s=study.duration_s)  # [study] duration_s
        self.protocol = load_protocol(study.protocol)
        self.rotation_sets = rotation_sets(self.protocol)
        if study.faults is not None and client is not None:
            from seattune.errors import InputError

            raise InputError(f"{study.path}: faults", "a study with [faults] runs on this machine's processes "
                                                      "(--n-jobs), not on the Dask backend")

    @property
    def objective_names(self) -> list[str]:
        return [o.label for o in self.study.objectives]

    def parameters(self, design: Mapping[str, float]) -> dict[str, float]:
        """Model parameter overrides of a design (Optuna names -> values): the study's fixed
        values plus the design's model values (:func:`~seattune.optimize.space.model_values`:
        step variables added to their origins)."""
        return {**self.study.fixed, **model_values(self.study.variables, design, self._base)}

    def evaluate(self, design: Mapping[str, float]) -> Evaluation:
        if self.study.faults is not None:
            return self._evaluate_faults(design)
        where = {"client": self.client} if self.client is not None else {"n_jobs": self.n_jobs}
        evs = []
        for occupant in self.study.occupants:
            part = evaluate_pulses(self.study.seat, self.parameters(design), self.pulses, protocol=self.study.protocol,
                                   controller=self.study.controller, occupant=occupant, options=self.options,
                                   **where)
            if len(self.study.occupants) > 1:  # records name the occupant: SN16@f05
                part = [replace(ev, pulse=f"{ev.pulse}@{occupant}") for ev in part]
            evs += part
        failed = [ev for ev in evs if not ev.ok]
        if failed:
            raise TrialFailed("; ".join(f"{ev.pulse}: {ev.error}" for ev in failed))
        return self.evaluation_of(evs)

    def evaluation_of(self, evs: Sequence[PulseEvaluation]) -> Evaluation:
        values = tuple(float(self._objective(o, evs)) for o in self.study.objectives)
        return Evaluation(values, self._constraints(evs), tuple(evs))

    def _evaluate_faults(self, design: Mapping[str, float]) -> Evaluation:
        from seattune.simulation.faulted import evaluate_scenarios

        faults = self.study.faults
        by = evaluate_scenarios(self.study.seat, self.parameters(design), self.pulses, list(faults.scenarios),
                                protocol=self.study.protocol, controller=self.study.controller, n_jobs=self.n_jobs,
                                options=self.options)
        failed = [f"{ev.pulse} under {name}: {ev.error}" for name, evs in by.items() for ev in evs if not ev.ok]
        if failed:
            raise TrialFailed("; ".join(failed))
        return self.aggregate({name: self.evaluation_of(evs) for name, evs in by.items()})

    def aggregate(self, per: Mapping[str, Evaluation]) -> Evaluation:
        """One evaluation from the evaluations under each scenario, by the study's
        ``[faults] aggregate`` (``worst``: each objective's worst in its direction, each
        constraint's largest; ``mean``: the means)."""
        how = self.study.faults.aggregate if self.study.faults is not None else "worst"
        evs = list(per.values())

        def agg(xs, direction):
            if how == "mean":
                return float(np.mean(xs))
            return float(min(xs) if direction == "maximize" else max(xs))

        values = tuple(agg([e.values[i] for e in evs], o.direction) for i, o in enumerate(self.study.objectives))
        constraints = tuple(agg([e.constraints[i] for e in evs], "minimize") for i in range(len(evs[0].constraints)))
        pulses = tuple(replace(p, pulse=f"{p.pulse}~{name}") for name, e in per.items() for p in e.pulses)
        return Evaluation(values, constraints, pulses, dict(per))

    def _capping(self, o, ev: PulseEvaluation) -> float:
        return rules.capping_percent(EXACT, ev.percent_of_capping, o.criteria)

    def margin(self, o, ev: PulseEvaluation) -> float:
        """The ``score_margin`` margin of one pulse, in points (0 on a capped pulse)."""
        if ev.score["capped"]:
            return 0.0
        limits = self.protocol.limit_sets[ev.limits]
        return hpl_margin(ev.criteria, limits) if o.margin == "hpl" else capping_margin(ev.criteria, limits)

    def weighted_score(self, evs: Sequence[PulseEvaluation]) -> float:
        return float(np.dot(self.weights, [ev.score["points"] for ev in evs]))

    def trial_attrs(self, ev: Evaluation) -> dict:
        """What a trial records besides its values: the weighted score and the violations (with
        faults: the weighted score aggregated over the scenarios as a maximised objective, and
        the weighted score under each scenario)."""
        if ev.scenarios:
            scores = {name: self.weighted_score(e.pulses) for name, e in ev.scenarios.items()}
            how = self.study.faults.aggregate if self.study.faults is not None else "worst"
            total = float(np.mean(list(scores.values())) if how == "mean" else min(scores.values()))
            return {"weighted_score": total, "scenario_scores": scores,
                    "violations": violations(self.study.constraints, ev.constraints)}
        return {"weighted_score": self.weighted_score(ev.pulses),
                "violations": violations(self.study.constraints, ev.constraints)}

    def _terms(self, o, evs) -> LazyTerms:
        """The per-pulse terms of :mod:`seattune.optimize.objectives` for objective ``o``."""
        return LazyTerms({
            "points": lambda: [ev.score["points"] for ev in evs],
            "margin": lambda: [self.margin(o, ev) for ev in evs],
            "capping": lambda: [self._capping(o, ev) for ev in evs],
            "packaging": lambda: [ev.criteria[packaging_key(o)] for ev in evs],
            "xsp": lambda: [ev.criteria["xsp_max_cm"] for ev in evs],
            "rotation": lambda: [ev.criteria[ROTATION] for ev in evs if ev.limits in self.rotation_sets],
            "capped": lambda: [ev.score["capped"] for ev in evs],
        })

    def _objective(self, o, evs) -> float:
        return OBJECTIVES[o.kind].value(ExactOps(self.weights), o, self._terms(o, evs))

    @property
    def constraint_names(self) -> list[str]:
        return constraint_names(self.study.constraints)

    @staticmethod
    def constraint_names_of(study: StudyDefinition) -> list[str]:
        """The names of ``study``'s constraints, in the order of :attr:`Evaluation.constraints`."""
        return constraint_names(study.constraints)

    def _constraints(self, evs) -> tuple[float, ...]:
        ops, terms = ExactOps(self.weights), self._terms(None, evs)
        return tuple(float(k.value(ops, terms, lim)) for k, lim in active_constraints(self.study.constraints))
