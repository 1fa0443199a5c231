"""Pareto fronts of two objectives and their hypervolume.

Both objectives are turned into "smaller is better" (a maximised one is negated) before the
non-dominated filter and the hypervolume; reported values keep their natural sign.
The hypervolume of a 2-D front against a reference point r is the area dominated by the front
and bounded by r (exact sweep).

A study's front of trials (:func:`feasible_front`) is Optuna's ``Study.best_trials``, checked
against the trials' own feasibility; :func:`non_dominated` is the same rule on bare points (the
hypervolume and the front comparisons), which Optuna has no public function for.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from seattune.errors import InputError


def non_dominated(points: np.ndarray) -> np.ndarray:
    """Boolean mask of the non-dominated rows of ``points`` (minimisation in every column)."""
    P = np.asarray(points, dtype=float)
    keep = np.ones(len(P), dtype=bool)
    for i in range(len(P)):
        if not keep[i]:
            continue
        dominated = np.all(P <= P[i], axis=1) & np.any(P < P[i], axis=1)
        if dominated.any():
            keep[i] = False
    # drop exact duplicates but one
    _, first = np.unique(P[keep], axis=0, return_index=True)
    mask = np.zeros(len(P), dtype=bool)
    mask[np.flatnonzero(keep)[first]] = True
    return mask


def feasible_front(study) -> list:
    """The feasible non-dominated complete trials of an Optuna ``study``, by trial number; of
    trials with exactly equal values only the first (as :func:`non_dominated` keeps one point).

    Optuna's ``Study.best_trials`` (Optuna >= 3.x: the front of the trials whose recorded
    constraints are all <= 0). Some Optuna versions ignore the constraints there (optuna #4180),
    and a trial may record its feasibility without constraints; so the result is checked: if
    ``best_trials`` holds a trial that is not feasible (user attribute ``feasible``), the front
    is taken again by ``best_trials`` of an in-memory study of the feasible trials alone. (When
    every trial ``best_trials`` gives is feasible, it is the feasible front: a feasible trial
    dominated by an infeasible one is dominated by a trial on the front too.)
    """
    import optuna

    from seattune.optimize._store import feasible_complete

    feasible = feasible_complete(study)
    numbers = {t.number for t in feasible}
    best = study.best_trials if feasible else []
    if any(t.number not in numbers for t in best):
        verbosity = optuna.logging.get_verbosity()
        optuna.logging.set_verbosity(optuna.logging.WARNING)  # no "a new study created" line
        try:
            scratch = optuna.create_study(directions=study.directions)
        finally:
            optuna.logging.set_verbosity(verbosity)
        scratch.add_trials([optuna.trial.create_trial(values=list(t.values), user_attrs={"number": t.number})
                            for t in feasible])
        keep = {t.user_attrs["number"] for t in scratch.best_trials}
        best = [t for t in feasible if t.number in keep]
    front, seen = [], set()
    for t in sorted(best, key=lambda t: t.number):
        if tuple(t.values) not in seen:
            seen.add(tuple(t.values))
            front.append(t)
    return front


def hypervolume_2d(points: np.ndarray, reference: Sequence[float]) -> float:
    """Area dominated by ``points`` (minimisation) and bounded by ``reference``."""
    P = np.asarray(points, dtype=float)
    r = np.asarray(reference, dtype=float)
    P = P[np.all(P < r, axis=1)]
    if not len(P):
        return 0.0
    P = P[non_dominated(P)]
    P = P[np.argsort(P[:, 0])]
    area, y_prev = 0.0, r[1]
    for x, y in P:
        area += (r[0] - x) * (y_prev - y)
        y_prev = y
    return float(area)


def to_minimisation(values: np.ndarray, directions: Sequence[str]) -> np.ndarray:
    """``values`` (n x m) with each maximised objective negated, so that smaller is better in every
    column."""
    sign = np.array([1.0 if d == "minimize" else -1.0 for d in directions])
    return np.asarray(values, dtype=float) * sign


# --- fixed hypervolume reference points -------------------------------------------------------
#
# The hypervolume is only comparable between runs if the reference point is the same: these are
# fixed per objective (natural units), not taken from the data. Each is worse than any feasible
# design can be, so every feasible trial counts (a point beyond the reference would add nothing):
REFERENCE_POINTS: dict[str, tuple[float, str]] = {
    "weighted_capping_percent": (
        100.0, "100 % of capping = the capping limit: a feasible design (no capping limit exceeded) "
               "has every criterion below it, so its weighted mean too"),
    "packaging_seatback_top_cm": (
        50.0, "50 cm: the seatback top edge of a feasible seat at its limits (seat-pan stroke 12 cm, "
              "seatback rotated 32 degrees from its 20-degree design angle) with the calibrated "
              "seatback (0.85 m, the longest of the parameter bounds) moves about "
              "12 + 85 (sin 52 - sin 20) = 49.9 cm; the paper's two seats move 32.3 and 36.7 cm"),
    "packaging_seatpan_cm": (12.0, "12 cm: the seat-pan stroke limit, which no feasible design exceeds"),
    "weighted_score_points": (0.0, "0 points: the lowest score a pulse can earn"),
    "robustness_worst_capping_percent": (100.0, "100 % of capping = the capping limit (as above)"),
}


def default_reference(names: Sequence[str]) -> tuple[list[float], list[str]]:
    """The fixed reference point of the objectives ``names`` (natural units) and the reason for
    each coordinate; KeyError names an objective without a default (give one with --reference)."""
    missing = [n for n in names if n not in REFERENCE_POINTS]
    if missing:
        raise KeyError(", ".join(missing))
    return [REFERENCE_POINTS[n][0] for n in names], [REFERENCE_POINTS[n][1] for n in names]


# --- a front against a front ------------------------------------------------------------------
#
# A front here is the attainment staircase of its non-dominated points (minimisation): at a level
# x of the first objective, the front attains ``min{f2_i : f1_i <= x}``, the best second objective
# of a trial that is at least as good at the first. That is what the evaluated trials actually
# reach, the boundary of the region whose area is the hypervolume. Linear interpolation between
# neighbouring front points would claim designs nobody evaluated, and on a non-convex or gappy
# front (NSGA-II's usually are) designs that may not exist; it is available
# (``interpolation="linear"``) for comparison. Both are evaluated only over the range of the first
# objective where both fronts have points (``overlap``): beyond its last point a staircase would
# stay flat, an extrapolation no trial supports.

INTERPOLATIONS = ("staircase", "linear")


def _sorted_front(points: np.ndarray) -> np.ndarray:
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    P = P[non_dominated(P)] if len(P) else P
    return P[np.argsort(P[:, 0])]


def attained(points: np.ndarray, x: np.ndarray, interpolation: str = "staircase") -> np.ndarray:
    """The second objective the front ``points`` (minimisation) attains at first-objective levels
    ``x``; NaN below the front's first point (and, for ``linear``, beyond its last)."""
    if interpolation not in INTERPOLATIONS:
        raise InputError("interpolation", f"{interpolation!r}: expected one of {INTERPOLATIONS}")
    P = _sorted_front(points)
    x = np.asarray(x, dtype=float)
    out = np.full(x.shape, np.nan)
    if not len(P):
        return out
    if interpolation == "staircase":
        i = np.searchsorted(P[:, 0], x, side="right") - 1  # last point with f1 <= x
        ok = i >= 0
        out[ok] = P[i[ok], 1]  # sorted by f1 ascending, non-dominated: f2 descending
        return out
    ok = (x >= P[0, 0]) & (x <= P[-1, 0])
    out[ok] = np.interp(x[ok], P[:, 0], P[:, 1])
    return out


def overlap(a: np.ndarray, b: np.ndarray, column: int = 0) -> tuple[float, float] | None:
    """The range of objective ``column`` that both fronts span (from the larger of their smallest
    values to the smaller of their largest), or None where they do not overlap."""
    A, B = np.asarray(a, dtype=float).reshape(-1, 2), np.asarray(b, dtype=float).reshape(-1, 2)
    if not len(A) or not len(B):
        return None
    lo = max(A[:, column].min(), B[:, column].min())
    hi = min(A[:, column].max(), B[:, column].max())
    return (float(lo), float(hi)) if lo <= hi else None


def compare_fronts(baseline: np.ndarray, candidate: np.ndarray, *, along: int = 0, levels: int = 5,
                   interpolation: str = "staircase", grid: int = 2001) -> dict:
    """How much better ``candidate`` is than ``baseline`` (both fronts in minimisation) in the
    other objective, at equal values of objective ``along``.

    ``along = 0``: at each level x of the first objective, ``baseline(x) - candidate(x)`` of the
    second (e.g. the space saved at equal protection); ``along = 1``: the same with the objectives'
    roles swapped (the protection gained at equal space). Positive: the candidate is better.
    Returns the overlap, ``levels`` evenly spaced levels across it (ends included) and the largest
    and median improvement over a fine grid, each with both fronts' values, the difference and
    the difference in percent of the baseline's value; ``overlap`` is None (and the rest empty)
    where the fronts share no range of objective ``along``.
    """
    B = _sorted_front(np.asarray(baseline, dtype=float).reshape(-1, 2)[:, [along, 1 - along]])
    C = _sorted_front(np.asarray(candidate, dtype=float).reshape(-1, 2)[:, [along, 1 - along]])
    ov = overlap(B, C)
    out = {"along": along, "interpolation": interpolation, "overlap": ov, "levels": [],
           "largest": None, "median": None,
           "baseline_range": [float(B[:, 0].min()), float(B[:, 0].max())] if len(B) else None,
           "candidate_range": [float(C[:, 0].min()), float(C[:, 0].max())] if len(C) else None}
    if ov is None:
        return out

    def row(x):
        b = float(attained(B, np.array([x]), interpolation)[0])
        c = float(attained(C, np.array([x]), interpolation)[0])
        return {"level": float(x), "baseline": b, "candidate": c, "improvement": b - c,
                "improvement_percent": 100.0 * (b - c) / abs(b) if b else float("nan")}

    out["levels"] = [row(x) for x in np.linspace(ov[0], ov[1], levels)] if ov[1] > ov[0] else [row(ov[0])]
    xs, d, _ = improvement_curve(B, C, interpolation=interpolation, grid=grid)
    out["largest"] = row(xs[int(np.nanargmax(d))])
    # the median improvement over the overlap, at the grid level where it is reached
    med = float(np.nanmedian(d))
    out["median"] = dict(row(xs[int(np.nanargmin(np.abs(d - med)))]), improvement_median=med)
    return out


def improvement_curve(baseline: np.ndarray, candidate: np.ndarray, *, along: int = 0,
                      interpolation: str = "staircase", grid: int = 2001):
    """``(levels, improvement, improvement in percent of the baseline)`` on ``grid`` evenly spaced
    levels of objective ``along`` across the fronts' overlap (empty arrays where none)."""
    B = _sorted_front(np.asarray(baseline, dtype=float).reshape(-1, 2)[:, [along, 1 - along]])
    C = _sorted_front(np.asarray(candidate, dtype=float).reshape(-1, 2)[:, [along, 1 - along]])
    ov = overlap(B, C)
    if ov is None:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    xs = np.linspace(ov[0], ov[1], grid)
    b = attained(B, xs, interpolation)
    d = b - attained(C, xs, interpolation)
    with np.errstate(divide="ignore", invalid="ignore"):
        return xs, d, 100.0 * d / np.abs(b)


def hypervolume_history(numbers: Sequence[int], values: np.ndarray, feasible: Sequence[bool],
                        reference: Sequence[float], generation_size: int) -> list[dict]:
    """Hypervolume (minimisation, fixed ``reference``) of the feasible non-dominated set of the
    trials numbered below ``k * generation_size``, for k = 1, 2, ... up to the last trial: one row
    per generation. Monotone non-decreasing: each set holds the previous one."""
    if generation_size < 1:
        raise InputError("generation_size", f"{generation_size!r}: expected a whole number >= 1")
    numbers = np.asarray(numbers, dtype=int)
    V = np.asarray(values, dtype=float).reshape(-1, 2)
    ok = np.asarray(feasible, dtype=bool)
    n_gen = int(np.ceil((numbers.max() + 1) / generation_size)) if len(numbers) else 0
    rows = []
    for k in range(1, n_gen + 1):
        sel = (numbers < k * generation_size) & ok
        P = V[sel]
        front = P[non_dominated(P)] if len(P) else P
        rows.append({"generation": k, "trials": int(min(k * generation_size, numbers.max() + 1)),
                     "feasible": int(sel.sum()), "front_size": int(len(front)),
                     "hypervolume": hypervolume_2d(front, reference) if len(front) else 0.0})
    return rows


CONVERGENCE_WINDOW = 3
CONVERGENCE_TOLERANCE = 0.005


def converged(history: Sequence[float], window: int = CONVERGENCE_WINDOW,
              tolerance: float = CONVERGENCE_TOLERANCE) -> tuple[bool, float | None, int | None]:
    """The convergence rule: the hypervolume grew by less than ``tolerance`` (relative to its last
    value; default 0.5 %) over the last ``window`` generations (default 3). Returns whether it
    holds at the end, the relative change over the last window (None if there are not
    ``window + 1`` generations yet) and the first generation (1-based) from which it held to the
    end (None if it does not hold at the end)."""
    h = np.asarray(history, dtype=float)
    if len(h) <= window or h[-1] <= 0:
        return False, None, None

    def change(i):  # relative growth over the window ending at generation index i
        return (h[i] - h[i - window]) / h[i] if h[i] > 0 else float("inf")

    last = change(len(h) - 1)
    if last >= tolerance:
        return False, float(last), None
    first = len(h) - 1
    while first - 1 >= window and change(first - 1) < tolerance:
        first -= 1
    return True, float(last), first + 1
