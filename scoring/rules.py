"""The Euro NCAP scoring rules, each defined once over the array backend
(:mod:`seattune.criteria.backend`): exact for :func:`seattune.scoring.score` and the tuning
objectives, smooth for the gradient path (``seattune.optimize.smooth_objective``).

Rules of one test (Kaya & Himmetoglu 2024, Section 5.2; Euro NCAP whiplash protocol; the
limits are the protocol file's, ``seattune.scoring.euroncap``):

* sliding scale: ``points * clip((LPL - value) / (LPL - HPL), 0, 1)``: full at or below the
  HPL, 0 at or above the LPL, linear between (smooth: clipped with width 0.1 eps);
* capping: a value strictly above its CL caps the test (smooth: a logistic of width
  0.05 eps CL); a joint cap caps it when every one of its criteria is above its limit (the
  product of those);
* deductions: each rule whose criterion is strictly above ``above`` deducts its points
  (smooth: logistic of width 0.5 eps);
* total: ``not capped x max(0, sum of points - deductions)`` (smooth floor: width 0.1 eps).

A criterion the limit set names must be in the criteria: a missing one (or, on the exact side,
``None`` / NaN) raises :class:`~seattune.errors.InputError` naming it; the smooth side has no
criterion to skip.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from seattune.errors import InputError


def value(b, criteria: Mapping[str, Any], name: str):
    """``criteria[name]``, or InputError when it is missing (or not a number on the exact side)."""
    v = criteria.get(name)
    if v is None:
        smooth = "" if b.exact else " (the smooth criteria have no definition of it)"
        raise InputError(f"criteria[{name!r}]", f"missing: the limit set scores this criterion{smooth}")
    if b.exact and (isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v)):
        raise InputError(f"criteria[{name!r}]", f"{v!r}: expected a number")
    return float(v) if b.exact else v


def sliding_points(b, v, lim):
    """Points of one sliding-scale criterion (``lim``: CriterionLimits with HPL and LPL)."""
    return lim.points * b.clip01((lim.lpl - v) / (lim.lpl - lim.hpl), 0.1)


def criterion_points(b, criteria, limits) -> dict:
    """Name -> points of each sliding-scale criterion of ``limits`` (every criterion the set
    names is looked up, so a missing one raises)."""
    values = {name: value(b, criteria, name) for name in limits.criteria}
    return {name: sliding_points(b, values[name], lim) for name, lim in limits.criteria.items() if lim.sliding}


def caps(b, criteria, limits) -> list[tuple[str, Any]]:
    """(name, exceeded) of each capping limit and joint cap, in file order: ``exceeded`` is a
    bool (exact) or its smooth indicator in [0, 1]."""
    out = [(name, b.above(value(b, criteria, name), lim.cl, 0.05 * lim.cl))
           for name, lim in limits.criteria.items() if lim.cl is not None]
    for joint in limits.joint_caps:
        f = 1
        for c, lim in zip(joint.criteria, joint.limits):
            f = f * b.above(value(b, criteria, c), lim, 0.05 * lim)
        out.append((joint.name, f))
    return out


def deduction(b, criteria, limits):
    """Sum of the points of the deduction rules triggered."""
    return sum(d.points * b.above(value(b, criteria, d.criterion), d.above, 0.5) for d in limits.deductions)


def total(b, points: Mapping[str, Any], cap_list, deducted):
    """(points of the test, the 'not capped' factor): 0 when capped, floored at 0."""
    not_capped = 1
    for _, exceeded in cap_list:
        not_capped = not_capped * (1 - exceeded)
    return not_capped * b.pos(sum(points.values()) - deducted, 0.1), not_capped


def percent_of_capping(b, criteria, limits) -> dict:
    """Each criterion with a CL as 100 x value / CL (the paper's Figure 8 measure); a joint cap
    as the smallest of its criteria's percentages (it caps only when all reach 100 %)."""
    out = {name: 100.0 * value(b, criteria, name) / lim.cl
           for name, lim in limits.criteria.items() if lim.cl is not None and lim.cl != 0}
    for joint in limits.joint_caps:
        if all(lim != 0 for lim in joint.limits):
            out[joint.name] = b.min_of([100.0 * value(b, criteria, c) / lim
                                        for c, lim in zip(joint.criteria, joint.limits)], 1.0)
    return out


def hpl_margin(b, criteria, limits):
    """Headroom below the HPLs, in points: sum of ``points * clip((HPL - value) / (LPL - HPL), 0, 1)``
    over the sliding-scale criteria (the scale continued below the HPL for one more band)."""
    return sum(lim.points * b.clip01((lim.hpl - value(b, criteria, name)) / (lim.lpl - lim.hpl), 0.1)
               for name, lim in limits.criteria.items() if lim.sliding)


def capping_margin(b, criteria, limits):
    """Headroom below the CLs, in points: ``max_points * clip(1 - p / 100, 0, 1)``, p the mean of
    :func:`percent_of_capping` (0 when the set has no capping limit)."""
    pct = percent_of_capping(b, criteria, limits)
    if not pct:
        return 0.0
    return limits.max_points * b.clip01(1.0 - sum(pct.values()) / len(pct) / 100.0, 0.1)


def capping_percent(b, pct: Mapping[str, Any], weights: Mapping[str, float] | None = None):
    """The ``capping_percent`` objective of one pulse: the ``weights``-weighted mean of the
    percentages ``pct`` (default: all, weight 1), each at most 1000 % (a criterion without a
    capping limit counts 0)."""
    weights = weights or {k: 1.0 for k in pct}
    return sum(wc * b.ceiling(pct.get(c, 0.0), 1e3) for c, wc in weights.items()) / sum(weights.values())
