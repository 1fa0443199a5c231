"""One study's front against another's, in the objectives' natural units: the comparison
``seattune pareto`` reports (``summary.json`` ``comparison``), its rows of
``front_comparison.csv`` and its words.

The comparison is :func:`seattune.optimize.pareto.compare_fronts` along each objective, on the
fronts turned to minimisation and back: at equal first objective (e.g. the space saved at equal
protection) and at equal second objective (the protection gained at equal space); positive
improvements mean the candidate front is better.
"""

from __future__ import annotations

COMPARISON_HEADER = ["comparison", "point", "level_objective", "level", "objective", "baseline", "candidate",
                     "improvement", "improvement_percent_of_baseline", "interpolation"]

_SHORT = {  # objective -> (what it is, unit), for the comparison's words
    "weighted_capping_percent": ("neck measure", "% of capping"),
    "packaging_seatback_top_cm": ("packaging", "cm"),
    "packaging_seatpan_cm": ("seat-pan stroke", "cm"),
    "weighted_score_points": ("score", "points"),
}


def short_name(name: str) -> tuple[str, str]:
    """(what the objective is, its unit) in the comparison's words; the name itself if unknown."""
    return _SHORT.get(name, (name, ""))


def front_against_front(base, cand, names, directions, interpolation) -> dict:
    """Both comparisons of the candidate's front with the baseline's, in the objectives' natural
    units (improvements positive): at equal first objective (e.g. the space saved at equal
    protection) and at equal second objective (the protection gained at equal space). ``base``
    and ``cand``: :class:`~seattune.optimize.front_comparison.StudyFront` (a ``name``, a
    ``seat`` and ``values``, shape (n, 2))."""
    from seattune.optimize.pareto import compare_fronts as compare_points, to_minimisation

    sign = [1.0 if d == "minimize" else -1.0 for d in directions]
    out = {"baseline": base.name, "candidate": cand.name, "interpolation": interpolation,
           "baseline_seat": base.seat, "candidate_seat": cand.seat}
    for key, along in (("at_equal_first", 0), ("at_equal_second", 1)):
        r = compare_points(to_minimisation(base.values, directions), to_minimisation(cand.values, directions),
                           along=along, interpolation=interpolation)
        s_lvl, s_val = sign[along], sign[1 - along]
        for row in [*r["levels"], r["largest"], r["median"]]:
            if row is None:
                continue
            row["level"] *= s_lvl
            row["baseline"] *= s_val
            row["candidate"] *= s_val
        for k in ("overlap", "baseline_range", "candidate_range"):
            if r[k] is not None:
                r[k] = sorted(x * s_lvl for x in r[k])
        r["level_objective"], r["objective"] = names[along], names[1 - along]
        out[key] = r
    return out


def _kind(r) -> str:
    what, _ = short_name(r["objective"])
    at, _ = short_name(r["level_objective"])
    return f"{what} better at equal {at}".replace(" ", "_")


def comparison_rows(c: dict) -> list[list]:
    """The rows of ``front_comparison.csv`` (:data:`COMPARISON_HEADER`) of a comparison."""
    rows = []
    for key in ("at_equal_first", "at_equal_second"):
        r = c[key]
        named = [(f"level {i + 1}", row) for i, row in enumerate(r["levels"])]
        named += [("largest", r["largest"]), ("median", r["median"])]
        for label, row in named:
            if row is not None:
                rows.append([_kind(r), label, r["level_objective"], row["level"], r["objective"], row["baseline"],
                             row["candidate"], row["improvement"], row["improvement_percent"], c["interpolation"]])
        if r["overlap"] is None:
            rows.append([_kind(r), "no overlap", r["level_objective"], None, r["objective"], None, None, None, None,
                         c["interpolation"]])
    return rows


def coverage_text(r: dict, base: str, cand: str) -> str:
    """Where the two fronts span the level objective together, and where only one does."""
    at, unit = short_name(r["level_objective"])
    b, c = r["baseline_range"], r["candidate_range"]
    if b is None or c is None:
        return f"no comparison at equal {at}: {'the ' + base if b is None else 'the ' + cand} front is empty"
    span = f"{base} front spans {at} {b[0]:.4g}-{b[1]:.4g} {unit}, {cand} front {c[0]:.4g}-{c[1]:.4g} {unit}"
    if r["overlap"] is None:
        return f"the fronts do not overlap in {at} ({span}): no comparison at equal {at}"
    lo, hi = r["overlap"]
    only = []
    for name, (x0, x1) in ((base, b), (cand, c)):
        if x0 < lo:
            only.append(f"only the {name} front below {lo:.4g} (down to {x0:.4g})")
        if x1 > hi:
            only.append(f"only the {name} front above {hi:.4g} (up to {x1:.4g})")
    return (f"compared where both fronts exist, {at} {lo:.4g}-{hi:.4g} {unit} ({span}"
            + ("; " + ", ".join(only) if only else "") + ")")


def comparison_lines(c: dict) -> list[str]:
    """The comparison in words, one line per level (what ``seattune pareto`` prints)."""
    base, cand = c["baseline"], c["candidate"]
    lines = [f"front against front: the {cand} front against the {base} front ({c['interpolation']} "
             "interpolation; positive = the " + cand + " front is better)"]
    for key in ("at_equal_first", "at_equal_second"):
        r = c[key]
        what, unit = short_name(r["objective"])
        at, at_unit = short_name(r["level_objective"])
        lines.append(f"{what} at equal {at}: " + coverage_text(r, base, cand))
        for label, row in [*[(f"  at {at} {row['level']:.4g} {at_unit}", row) for row in r["levels"]],
                           ("  largest", r["largest"]), ("  median", r["median"])]:
            if row is None:
                continue
            where = "" if label.startswith("  at") else f" (at {at} {row['level']:.4g} {at_unit})"
            d, p = row["improvement"], row["improvement_percent"]
            lines.append(f"{label}{where}: {base} {row['baseline']:.4g}, {cand} {row['candidate']:.4g} {unit}: "
                         f"{cand} {'better' if d >= 0 else 'WORSE'} by {abs(d):.3g} {unit} ({abs(p):.3g} % of "
                         f"{base}'s)")
    return lines
