"""Each objective kind and each constraint of a study defined once, over a pulse set's per-pulse
terms and a small set of reductions (``ops``): the exact evaluation
(:class:`seattune.optimize.problem.TuningProblem`, :data:`EXACT_OPS`, numpy) and the smooth
objective of the gradient path (``seattune.optimize.smooth_objective``, CasADi) both read
:data:`OBJECTIVES` and :data:`CONSTRAINTS` instead of dispatching on the kind themselves.

Per-pulse terms (a mapping name -> one value per pulse, in the problem's pulse order):
``points`` (Euro NCAP points), ``margin`` (the ``score_margin`` margin in points, 0 on a capped
pulse), ``capping`` (the ``capping_percent`` of the pulse), ``packaging`` (the objective's
peak seat displacement, cm), ``xsp`` (peak seat-pan stroke, cm), ``rotation`` (peak seatback
rotation of the pulses with a rotation rule, degrees) and ``capped`` (capped: a bool, or the
smooth indicator). Each side computes only the terms it is asked for.

``ops`` (:class:`ExactOps`, or the smooth side's): ``weighted(xs)`` = sum_i w_i x_i,
``largest(xs, scale)`` = the maximum (smooth: log-sum-exp at that scale), ``count(xs)`` = how
many are true (smooth: the sum of the indicators), ``none_applies`` = the value of a constraint
no pulse of the set is subject to (exact: -1.0, satisfied; smooth: ``None``, the constraint is
left out). The definitions of every kind: :mod:`seattune.optimize.problem`'s docstring.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np


@dataclass(frozen=True)
class ObjectiveKind:
    """One ``kind`` of study objective: its natural direction, whether it has a smooth form (the
    gradient path), and ``value(ops, objective, terms)``."""

    name: str
    direction: str
    smooth: bool
    value: Callable[[Any, Any, Mapping[str, Sequence]], Any]


def packaging_key(objective) -> str:
    """The criterion a ``packaging`` objective takes the largest of: the seat-pan's or the
    seatback top's peak displacement."""
    return "xsp_max_cm" if objective.quantity == "seatpan" else "xsb_max_cm"


def _robustness(ops, o, t):
    per = np.array(t["points"] if o.of == "score" else t["capping"])
    if o.measure == "worst":
        return float(per.min() if o.of == "score" else per.max())
    mean = float(np.dot(ops.w, per))
    return float(np.sqrt(np.dot(ops.w, (per - mean) ** 2)))


OBJECTIVES: dict[str, ObjectiveKind] = {k.name: k for k in (
    ObjectiveKind("score_margin", "maximize", True,
                  lambda ops, o, t: ops.weighted(t["points"]) + o.margin_weight * ops.weighted(t["margin"])),
    ObjectiveKind("score", "maximize", True, lambda ops, o, t: ops.weighted(t["points"])),
    ObjectiveKind("capping_percent", "minimize", True, lambda ops, o, t: ops.weighted(t["capping"])),
    ObjectiveKind("packaging", "minimize", True, lambda ops, o, t: ops.largest(t["packaging"], 0.1)),
    ObjectiveKind("robustness", "minimize", False, _robustness),  # its direction: study._ROBUSTNESS_DIRECTION
)}
"""Every objective kind of a study file (``[[objectives]] kind``), by name."""


@dataclass(frozen=True)
class ConstraintKind:
    """One constraint: its name, ``limit(constraints)`` (``None``: the study does not set it) and
    ``value(ops, terms, limit)`` (feasible when <= 0)."""

    name: str
    limit: Callable[[Any], float | None]
    value: Callable[[Any, Mapping[str, Sequence], float], Any]


def _rotation(ops, t, limit):
    high = t["rotation"]
    return (ops.largest(high, 0.2) - limit) if high else ops.none_applies


CONSTRAINTS: tuple[ConstraintKind, ...] = (
    ConstraintKind("seatpan_stroke_cm", lambda c: c.max_seatpan_stroke_cm,
                   lambda ops, t, limit: ops.largest(t["xsp"], 0.1) - limit),
    ConstraintKind("seatback_rotation_deg", lambda c: c.max_seatback_rotation_deg, _rotation),
    ConstraintKind("capped_pulses", lambda c: 0.0 if c.no_capping else None,
                   lambda ops, t, limit: ops.count(t["capped"]) - 0.5),
)
"""The constraints of a study (``[constraints]``), in the order of ``Evaluation.constraints``."""


def active_constraints(c) -> list[tuple[ConstraintKind, float]]:
    """(constraint, limit) of each constraint the study's ``[constraints]`` ``c`` sets, in order."""
    return [(k, lim) for k in CONSTRAINTS if (lim := k.limit(c)) is not None]


class ExactOps:
    """The reductions of the exact evaluation, with pulse weights ``w``."""

    none_applies = -1.0

    def __init__(self, w):
        self.w = w

    def weighted(self, xs) -> float:
        return float(np.dot(self.w, xs))

    @staticmethod
    def largest(xs, scale):
        return max(xs)

    @staticmethod
    def count(xs) -> float:
        return float(sum(1 for x in xs if x))


class LazyTerms(Mapping):
    """Per-pulse terms computed on first use (``factories``: name -> function giving the list)."""

    def __init__(self, factories: Mapping[str, Callable[[], Sequence]]):
        self._factories, self._done = factories, {}

    def __getitem__(self, name):
        if name not in self._done:
            self._done[name] = self._factories[name]()
        return self._done[name]

    def __iter__(self):
        return iter(self._factories)

    def __len__(self):
        return len(self._factories)
