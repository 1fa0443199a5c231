"""``seattune pareto``: feasible non-dominated fronts of studies, compared front against front,
with hypervolumes against a fixed reference point and their history per generation."""

from __future__ import annotations

from pathlib import Path

import click

from seattune.cli.tune import RESULTS, STORAGE

OPTUNA_NSGA_POPULATION = 50  # Optuna's NSGAIISampler/NSGAIIISampler default population_size


@click.command("pareto")
@click.argument("studies", nargs=-1, required=True)
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for <study>_front.csv, fronts.png, front_comparison.{csv,png}, "
                   "hypervolume_history.{csv,png} and summary.json.")
@click.option("--reference", default=None,
              help="Hypervolume reference point 'A,B' in the objectives' natural units (default: the "
                   "fixed point of optimize/pareto.py REFERENCE_POINTS, e.g. 100 % of capping, 50 cm; "
                   "never taken from the data, so runs compare).")
@click.option("--interpolation", type=click.Choice(["staircase", "linear"]), default="staircase",
              show_default=True,
              help="How a front is read between its points when comparing fronts: the attainment "
                   "staircase (what evaluated trials reach) or linear between neighbouring points.")
@click.option("--generation-size", type=click.IntRange(min=1), default=None,
              help="Trials per generation for the hypervolume history (default: the study's "
                   f"population_size, else {OPTUNA_NSGA_POPULATION}, Optuna's NSGA default).")
@click.option("--no-paper-designs", is_flag=True,
              help="Do not evaluate the paper's two designs (default passive and semiactive seats).")
@STORAGE
@RESULTS
def pareto(studies, out_dir, reference, interpolation, generation_size, no_paper_designs, storage, results_dir):
    """Compare the fronts of studies that share two objectives (e.g. passive vs semiactive).

    Each STUDY is a study file (.toml) or name, read from its storage, or a front file
    <study>_front.csv an earlier run wrote (results/pareto/), read with the summary.json and
    hypervolume_history.csv beside it: the committed fronts re-analysed in seconds, without
    the journals."""
    import numpy as np

    from seattune import _io
    from seattune.errors import InputError
    from seattune.optimize._store import feasible_complete, open_study
    from seattune.optimize.pareto import (
        converged,
        hypervolume_2d,
        hypervolume_history,
        non_dominated,
        to_minimisation,
    )

    from seattune.optimize.front_files import RecordedSeat, is_front_file, read_front_file

    names = None
    fronts, histories_in, recorded = {}, {}, {}
    directions = None
    for spec in studies:
        if is_front_file(spec):  # a front written by an earlier run: no journal needed
            rec = read_front_file(spec)
            study_name, obj, dirs = rec.name, rec.objectives, rec.directions
        else:
            rec = None
            ostudy, definition = open_study(spec, storage=storage, results_dir=results_dir)
            study_name, obj = ostudy.study_name, ostudy.user_attrs.get("objectives")
            if len(ostudy.directions) != 2:
                raise InputError(study_name, f"has {len(ostudy.directions)} objectives; a front needs 2")
            dirs = [d.name.lower() for d in ostudy.directions]
        if names is None:
            names, directions = obj, dirs
        elif obj != names or dirs != directions:
            raise InputError(study_name, f"objectives {obj} ({dirs}) differ from {names} ({directions})")
        if rec is not None:
            fronts[study_name] = (RecordedSeat(rec.seat), sorted(((t, t.values) for t in rec.front),
                                                                 key=lambda tv: tv[1][0]))
            recorded[study_name] = rec
            keys = list(rec.front[0].params) if rec.front else []
        else:
            feas = feasible_complete(ostudy)
            vals = np.array([t.values for t in feas]) if feas else np.zeros((0, 2))
            mask = non_dominated(to_minimisation(vals, directions)) if len(vals) else np.zeros(0, dtype=bool)
            front = sorted([(t, v) for t, v, m in zip(feas, vals, mask) if m], key=lambda tv: tv[1][0])
            fronts[study_name] = (definition, front)
            keys = sorted(front[0][0].params) if front else []
            complete = [t for t in ostudy.get_trials(deepcopy=False) if t.values is not None]
            size = generation_size or int((definition.method_options if definition else {}).get(
                "population_size", OPTUNA_NSGA_POPULATION))
            histories_in[study_name] = (complete, size)
        front = fronts[study_name][1]
        _io.write_csv(out_dir / f"{study_name}_front.csv", ["trial", *names, *keys],
                      [[t.number, *v, *[t.params[k] for k in keys]] for t, v in front])

    ref, reasons = _reference(reference, names)
    ref_min = to_minimisation(np.array(ref)[None, :], directions)[0]

    summary = {"objectives": names, "directions": directions, "reference_point": ref,
               "reference_point_reason": reasons, "studies": {}}
    history_rows, histories = [], {}
    for name, (definition, front) in fronts.items():
        pts = to_minimisation(np.array([v for _, v in front]), directions) if front else np.zeros((0, 2))
        if name in recorded:  # a front file: the history its run recorded (a front alone has no history)
            rec = recorded[name]
            hist, size = rec.history, generation_size or rec.generation_size or OPTUNA_NSGA_POPULATION
            n_trials = rec.trials if rec.trials is not None else (hist[-1]["trials"] if hist else len(front))
        else:
            complete, size = histories_in[name]
            hist = hypervolume_history([t.number for t in complete],
                                       to_minimisation(np.array([t.values for t in complete]).reshape(-1, 2),
                                                       directions),
                                       [bool(t.user_attrs.get("feasible")) for t in complete], ref_min, size)
            n_trials = len(complete)
        histories[name] = hist
        # the rule looks at complete generations only (a run stopped by --timeout ends in a partial one)
        whole = [h["hypervolume"] for h in hist if h["trials"] == h["generation"] * size]
        ok, change, since = converged(whole)
        history_rows += [[name, h["generation"], h["trials"], h["feasible"], h["front_size"], h["hypervolume"]]
                         for h in hist]
        summary["studies"][name] = {
            "seat": definition.seat if definition else None, "trials": n_trials, "front_size": len(front),
            "hypervolume": hypervolume_2d(pts, ref_min) if len(pts) else 0.0,
            "generation_size": size, "generations": len(hist), "complete_generations": len(whole),
            "converged": ok, "hypervolume_change_last_3_generations": change, "converged_since_generation": since}

    paper_points, paper_feasibility, paper_status = {}, {}, {}
    if not no_paper_designs:
        from seattune.optimize.problem import TuningProblem
        from seattune.optimize.report import constraint_text, infeasible_label

        for rec in recorded.values():  # a front file: the paper's designs as its run evaluated them
            for label, point in rec.paper_designs.items():
                if label in rec.paper_feasibility:
                    paper_points[label] = point
                    paper_feasibility[label] = rec.paper_feasibility[label]
                    paper_status[label] = rec.paper_feasibility[label].get("label")
        for seat in ("passive", "semiactive"):
            definition = next((d for n, (d, _) in fronts.items()
                               if d is not None and d.seat == seat and n not in recorded), None)
            if definition is not None:
                problem = TuningProblem(definition)
                ev = problem.evaluate({})  # the model defaults: the paper's designs
                label = f"paper {seat} seat"
                paper_points[label] = ev.values
                paper_status[label] = infeasible_label(definition, ev.constraints)
                paper_feasibility[label] = {"feasible": ev.feasible,
                                            "violations": problem.trial_attrs(ev)["violations"],
                                            "constraints": constraint_text(definition, ev.constraints,
                                                                           ev.pulse_records()),
                                            "label": paper_status[label]}
    summary["paper_designs"] = {k: list(v) for k, v in paper_points.items()}
    summary["paper_designs_feasibility"] = paper_feasibility

    pair = _baseline_and_candidate(fronts)
    comparison = None
    if pair is not None:
        base, cand = pair
        comparison = front_comparison(fronts, base, cand, names, directions, interpolation)
        summary["comparison"] = comparison
        _io.write_csv(out_dir / "front_comparison.csv", COMPARISON_HEADER, comparison_rows(comparison))
        _io.save_figure(plot_comparison(comparison, fronts, names, directions), out_dir / "front_comparison.png",
                        dpi=120)
    else:
        summary["comparison"] = None
    _io.write_json(out_dir / "summary.json", summary)
    _io.write_csv(out_dir / "hypervolume_history.csv",
                  ["study", "generation", "trials", "feasible", "front_size", "hypervolume"], history_rows)
    _io.save_figure(plot_fronts(fronts, paper_points, names, directions, paper_status, comparison),
                    out_dir / "fronts.png", dpi=120)
    _io.save_figure(plot_history(histories, ref, names), out_dir / "hypervolume_history.png", dpi=120)

    click.echo("hypervolume reference point (fixed): "
               + ", ".join(f"{n} = {r:g}" for n, r in zip(names, ref)))
    for name, s in summary["studies"].items():
        click.echo(f"{name}: {s['front_size']} non-dominated feasible trials of {s['trials']}, "
                   f"hypervolume {s['hypervolume']:.5g}; {convergence_text(s)}")
        if s["front_size"] and s["hypervolume"] == 0.0:
            click.echo(f"  note: no point of the {name} front is better than the reference point in both "
                       "objectives, so its hypervolume is 0: choose a worse --reference")
    for label, f in paper_feasibility.items():
        click.echo(f"{label} (reference point only): " + ("feasible" if f["feasible"] else "INFEASIBLE (" + ", ".join(
            f"{k} over by {v:.3g}" for k, v in f["violations"].items()) + "); not on the feasible fronts"))
    for line in comparison_lines(comparison) if comparison else ["no two fronts to compare"]:
        click.echo(line)
    click.echo(f"written to {out_dir}")


def _reference(reference, names):
    """The hypervolume reference point (natural units) and the reason for each coordinate."""
    import numpy as np

    from seattune.errors import InputError
    from seattune.optimize.pareto import default_reference

    if reference:
        try:
            ref = [float(x) for x in reference.split(",")]
            assert len(ref) == 2 and np.all(np.isfinite(ref))
        except (ValueError, AssertionError):
            raise InputError("--reference", f"{reference!r}: expected two finite numbers 'A,B'") from None
        return ref, ["given with --reference"] * 2
    try:
        return default_reference(names)
    except KeyError as e:
        raise InputError("--reference", f"no fixed default reference for {e.args[0]}: give one, 'A,B'") from None


def convergence_text(s: dict) -> str:
    from seattune.optimize.pareto import CONVERGENCE_TOLERANCE, CONVERGENCE_WINDOW

    rule = (f"hypervolume change < {100 * CONVERGENCE_TOLERANCE:g} % over the last "
            f"{CONVERGENCE_WINDOW} generations of {s['generation_size']} trials")
    change = s["hypervolume_change_last_3_generations"]
    if change is None:
        return f"convergence unknown: {s['complete_generations']} complete generations, too few for the rule ({rule})"
    if s["converged"]:
        return (f"converged ({rule}: {100 * change:.2f} %; holds from generation "
                f"{s['converged_since_generation']} of {s['complete_generations']} complete)")
    return f"NOT converged ({rule}: {100 * change:.2f} % after {s['complete_generations']} complete generations)"


def _baseline_and_candidate(fronts):
    """The passive study's front is the baseline, the semiactive one the candidate; with two
    studies of other seats, the first named against the second."""
    by_seat = {d.seat: name for name, (d, fr) in fronts.items() if d is not None}
    if "passive" in by_seat and "semiactive" in by_seat:
        return by_seat["passive"], by_seat["semiactive"]
    if len(fronts) == 2:
        return tuple(fronts)
    return None


# --- front against front -----------------------------------------------------------------------

_SHORT = {  # objective -> (what it is, unit), for the comparison's words
    "weighted_capping_percent": ("neck measure", "% of capping"),
    "packaging_seatback_top_cm": ("packaging", "cm"),
    "packaging_seatpan_cm": ("seat-pan stroke", "cm"),
    "weighted_score_points": ("score", "points"),
}


def _short(name):
    return _SHORT.get(name, (name, ""))


def front_comparison(fronts, base, cand, names, directions, interpolation) -> dict:
    """Both comparisons of the candidate's front with the baseline's, in the objectives' natural
    units (improvements positive): at equal first objective (e.g. the space saved at equal
    protection) and at equal second objective (the protection gained at equal space)."""
    import numpy as np

    from seattune.optimize.pareto import compare_fronts, to_minimisation

    def pts(name):
        fr = fronts[name][1]
        return to_minimisation(np.array([v for _, v in fr]).reshape(-1, 2), directions)

    sign = [1.0 if d == "minimize" else -1.0 for d in directions]
    out = {"baseline": base, "candidate": cand, "interpolation": interpolation,
           "baseline_seat": getattr(fronts[base][0], "seat", None),
           "candidate_seat": getattr(fronts[cand][0], "seat", None)}
    for key, along in (("at_equal_first", 0), ("at_equal_second", 1)):
        r = compare_fronts(pts(base), pts(cand), along=along, interpolation=interpolation)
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


COMPARISON_HEADER = ["comparison", "point", "level_objective", "level", "objective", "baseline", "candidate",
                     "improvement", "improvement_percent_of_baseline", "interpolation"]


def _kind(r) -> str:
    what, _ = _short(r["objective"])
    at, _ = _short(r["level_objective"])
    return f"{what} better at equal {at}".replace(" ", "_")


def comparison_rows(c: dict) -> list[list]:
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
    at, unit = _short(r["level_objective"])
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
    base, cand = c["baseline"], c["candidate"]
    lines = [f"front against front: the {cand} front against the {base} front ({c['interpolation']} "
             "interpolation; positive = the " + cand + " front is better)"]
    for key in ("at_equal_first", "at_equal_second"):
        r = c[key]
        what, unit = _short(r["objective"])
        at, at_unit = _short(r["level_objective"])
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


# --- figures -----------------------------------------------------------------------------------

_OBJECTIVE_AXES = {
    "weighted_score_points": "weighted Euro NCAP score (points per test, 0-3)",
    "weighted_capping_percent": "neck-injury measure: weighted criteria (% of capping limit)",
    "packaging_seatback_top_cm": "packaging: peak seatback top-edge displacement (cm)",
    "packaging_seatpan_cm": "packaging: peak seat-pan stroke (cm)",
    "robustness_worst_score": "worst pulse's score (points)",
    "robustness_spread_score": "spread of the score over the pulses (points)",
    "robustness_worst_capping_percent": "worst pulse's capping measure (% of capping limit)",
    "robustness_spread_capping_percent": "spread of the capping measure over the pulses (% of capping limit)",
}


def objective_axis_label(name: str, direction: str) -> str:
    """Axis label of an objective: what it is, its unit and which way is better."""
    better = "lower is better" if direction == "minimize" else "higher is better"
    return f"{_OBJECTIVE_AXES.get(name, name + ' (unit as stored)')}\n{direction}d: {better}"


def plot_fronts(fronts, paper_points, names, directions, paper_status=None, comparison=None):
    """Feasible non-dominated fronts of the studies (attainment staircases) and the paper's designs
    (stars: filled where feasible, hollow and labelled with what they violate where not), with
    the front comparison drawn at its levels (arrows from the baseline front to the candidate's).

    Returns the Figure; the axes name each objective with its unit and direction.
    """
    from matplotlib.figure import Figure

    paper_status = paper_status or {}
    fig = Figure(figsize=(8, 7.5), constrained_layout=True)
    ax = fig.add_subplot()
    for name, (definition, front) in fronts.items():
        if front:
            v = [val for _, val in front]
            seat = (definition.seat if definition else None) or "?"
            ax.step([a for a, _ in v], [b for _, b in v], where="post", marker="o", ms=3,
                    label=f"{seat} seat: best feasible trade-offs found ({len(front)} trials of {name})")
    for label, (a, b) in paper_points.items():
        bad = paper_status.get(label)
        ax.plot([a], [b], "*", ms=14, linestyle="none", markerfacecolor="none" if bad else None,
                markeredgewidth=1.5, label=f"{label} (reference only){': ' + bad if bad else ': feasible'}")
    labels = None
    if comparison is not None:
        labels = _draw_comparison(ax, comparison)
        gaps = [f"no comparison at equal {_short(r['level_objective'])[0]}: the fronts do not overlap in it"
                for r in (comparison["at_equal_first"], comparison["at_equal_second"]) if r["overlap"] is None]
        if gaps:
            ax.text(0.02, 0.02, "\n".join(gaps), transform=ax.transAxes, fontsize=8, va="bottom")
    ax.set_xlabel(objective_axis_label(names[0], directions[0]), fontsize=9)
    ax.set_ylabel(objective_axis_label(names[1], directions[1]), fontsize=9)
    ax.set_title("Feasible non-dominated trials of " + ", ".join(fronts)
                 + (f"\narrows from the {comparison['baseline']} front to the {comparison['candidate']} front; "
                    "grey: at equal x (y saved),\nred: at equal y (x saved); negative: the "
                    f"{comparison['candidate']} front is worse" if comparison is not None else ""), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16))  # below: keeps the points clear
    if labels:
        _place_labels(ax, *labels)  # last: the layout is final
    return fig


def _draw_comparison(ax, c):
    """Arrows from the baseline front to the candidate front: vertical at equal first objective
    (labelled with what is saved in the second), horizontal at equal second objective. Returns
    the labels and arrows for :func:`_place_labels`, which places them once the figure is complete."""
    _, unit1 = _short(c["at_equal_first"]["objective"])
    _, unit0 = _short(c["at_equal_second"]["objective"])
    labels, arrows = [], []
    for row in c["at_equal_first"]["levels"]:
        x, y0, y1 = row["level"], row["baseline"], row["candidate"]
        ax.annotate("", xy=(x, y1), xytext=(x, y0), arrowprops={"arrowstyle": "->", "color": "0.3", "lw": 1})
        arrows.append(((x, y0), (x, y1)))
        labels.append((f"{row['improvement']:+.2g} {unit1} ({row['improvement_percent']:+.2g} %)",
                       (x, (y0 + y1) / 2), "0.3"))
    for row in c["at_equal_second"]["levels"]:
        y, x0, x1 = row["level"], row["baseline"], row["candidate"]
        ax.annotate("", xy=(x1, y), xytext=(x0, y), arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 1})
        arrows.append(((x0, y), (x1, y)))
        labels.append((f"{row['improvement']:+.2g} {unit0} ({row['improvement_percent']:+.2g} %)",
                       (max(x0, x1), y), "tab:red"))
    return labels, arrows


LABEL_STEPS_PT = (0, 9, -9, 18, -18, 27, -27, 36, -36, 48, -48, 60, -60, 75, -75)
"""Vertical offsets (points) a comparison label tries from its arrow, nearest first, each right
then left of its anchor."""


def _place_labels(ax, labels, arrows, fontsize=7):
    """Annotate each (text, anchor (data), colour) at the first offset of :data:`LABEL_STEPS_PT`
    where its box (renderer extent) overlaps no label placed before, no line drawn on ``ax`` (the
    fronts, sampled along their steps), no arrow of ``arrows`` and stays inside the axes; where
    none is free, the offset with the fewest such overlaps (labels counted first). A label away
    from its anchor gets a thin leader line. The figure's layout is settled first (labels are kept
    out of it), so the boxes are the ones drawn."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    fig = ax.figure
    canvas = fig.canvas if hasattr(fig.canvas, "get_renderer") else FigureCanvasAgg(fig)
    fig.draw_without_rendering()
    renderer = canvas.get_renderer()
    obstacles = _line_points(ax, arrows)
    frame = ax.get_window_extent(renderer)
    placed = []
    for text, anchor, color in labels:
        best = None
        for dy in LABEL_STEPS_PT:
            for dx, ha in ((5, "left"), (-5, "right")):
                note = ax.annotate(text, xy=anchor, xytext=(dx, dy), textcoords="offset points", fontsize=fontsize,
                                   color=color, ha=ha, va="center", gid="comparison label")
                note.set_in_layout(False)
                note.update_positions(renderer)  # where it is drawn (an annotation places itself at draw time)
                box = Text.get_window_extent(note, renderer)  # the text alone
                hits = sum(box.overlaps(b) for b in placed)
                inside = ((obstacles[:, 0] >= box.x0) & (obstacles[:, 0] <= box.x1)
                          & (obstacles[:, 1] >= box.y0) & (obstacles[:, 1] <= box.y1))
                out = not (frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1)
                score = (hits, int(inside.sum()) + 1000 * out)
                if best is None or score < best[0]:
                    if best is not None:
                        best[1].remove()
                    best = (score, note, box, dy)
                else:
                    note.remove()
                if score == (0, 0):
                    break
            if best[0] == (0, 0):
                break
        _, note, box, dy = best
        if dy:  # away from its anchor: the same label with a leader line
            note.remove()
            note = ax.annotate(text, xy=anchor, xytext=note.xyann, textcoords="offset points", fontsize=fontsize,
                               color=color, ha=note.get_ha(), va="center", gid="comparison label",
                               arrowprops={"arrowstyle": "-", "lw": 0.5, "color": color, "shrinkA": 0, "shrinkB": 0})
            note.set_in_layout(False)
        placed.append(box)


def _line_points(ax, arrows, step_px=2.0):
    """Display points every ``step_px`` pixels along the lines on ``ax`` (a ``steps-post`` line
    along its steps), around their markers and along ``arrows`` ((x0, y0), (x1, y1) in data):
    what labels must not cover."""
    import numpy as np

    paths, marks = [], [np.zeros((0, 2))]
    ring = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0.0, 2.0 * np.pi, 9)] + [[0.0, 0.0]])
    for line in ax.get_lines():
        xy = np.asarray(line.get_xydata(), dtype=float)
        if line.get_marker() not in (None, "None", "", " "):  # the markers' extent, not only their centres
            r = 0.5 * line.get_markersize() * ax.figure.dpi / 72.0
            marks += [p + r * ring for p in ax.transData.transform(xy)]
        if len(xy) > 1 and line.get_drawstyle().startswith("steps"):
            corners = np.column_stack([xy[1:, 0], xy[:-1, 1]])
            xy = np.insert(xy, np.arange(1, len(xy)), corners, axis=0)
        paths.append(xy)
    paths += [np.array(a, dtype=float) for a in arrows]
    out = [np.zeros((0, 2))]
    for xy in paths:
        d = ax.transData.transform(xy)
        for p, q in zip(d[:-1], d[1:]):
            n = max(int(np.hypot(*(q - p)) / step_px), 1)
            out.append(p + (q - p) * np.linspace(0.0, 1.0, n + 1)[:, None])
        out.append(d)
    return np.concatenate(out + marks)


def plot_comparison(c, fronts, names, directions):
    """The two comparisons along their overlaps: what the candidate front saves against the
    baseline at equal first objective (left) and at equal second objective (right), in the
    objective's unit (top) and in percent of the baseline front's value (bottom)."""
    import numpy as np
    from matplotlib.figure import Figure

    from seattune.optimize.pareto import improvement_curve, to_minimisation

    fig = Figure(figsize=(11, 6.5), constrained_layout=True)
    axes = fig.subplots(2, 2, sharex="col")
    base, cand = c["baseline"], c["candidate"]
    for i, key in enumerate(("at_equal_first", "at_equal_second")):
        top, bottom = axes[0, i], axes[1, i]
        r = c[key]
        what, unit = _short(r["objective"])
        at, at_unit = _short(r["level_objective"])
        along = 0 if key == "at_equal_first" else 1
        top.set_title(f"{what} saved at equal {at}\n(> 0: the {cand} front is better; {c['interpolation']} fronts)",
                      fontsize=9)
        top.set_ylabel(f"{base} - {cand} ({unit})", fontsize=8)
        bottom.set_ylabel(f"in % of the {base} front's {what}", fontsize=8)
        bottom.set_xlabel(objective_axis_label(names[along], directions[along]), fontsize=8)
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
            ax.axhline(0, color="k", lw=0.6)
        if r["overlap"] is None:
            import textwrap

            top.text(0.5, 0.5, textwrap.fill(coverage_text(r, base, cand), 60), transform=top.transAxes,
                     ha="center", va="center", fontsize=8)
            bottom.set_axis_off()
            continue
        pts = [to_minimisation(np.array([v for _, v in fronts[n][1]]).reshape(-1, 2), directions) for n in (base, cand)]
        xs, d, pct = improvement_curve(*pts, along=along, interpolation=c["interpolation"])
        xs = xs * (1.0 if directions[along] == "minimize" else -1.0)
        top.plot(xs, d, color="tab:blue", label=f"{what} saved ({unit})")
        bottom.plot(xs, pct, color="tab:orange", label=f"{what} saved (% of {base})")
        for row in r["levels"]:
            top.plot([row["level"]], [row["improvement"]], "o", color="tab:blue", ms=4)
            bottom.plot([row["level"]], [row["improvement_percent"]], "o", color="tab:orange", ms=4)
        lg = r["largest"]
        top.plot([lg["level"]], [lg["improvement"]], "v", color="tab:green", ms=7, linestyle="none",
                 label=f"largest: {lg['improvement']:.3g} {unit} ({lg['improvement_percent']:.3g} %) at {at} "
                       f"{lg['level']:.4g} {at_unit}")
        top.axhline(r["median"]["improvement_median"], color="tab:green", ls=":", lw=1,
                    label=f"median over the overlap: {r['median']['improvement_median']:.3g} {unit}")
        top.legend(fontsize=7)
        bottom.legend(fontsize=7)
    fig.suptitle(f"the {cand} front against the {base} front, where both exist (dots: the reported levels)",
                 fontsize=10)
    return fig


def plot_history(histories, reference, names):
    """Hypervolume of each study's feasible non-dominated set after each generation (fixed
    reference point), so its convergence shows."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4.5), constrained_layout=True)
    ax = fig.add_subplot()
    for name, hist in histories.items():
        ax.plot([h["trials"] for h in hist], [h["hypervolume"] for h in hist], marker=".", label=name)
    ax.set_xlabel("trials evaluated (one point per generation)", fontsize=9)
    units = " x ".join(_short(n)[1] or n for n in names)
    ax.set_ylabel(f"hypervolume of the feasible front ({units})\n(area dominated up to the reference; "
                  "higher is better)", fontsize=9)
    ax.set_title("reference point (fixed): " + ", ".join(f"{_short(n)[0]} {r:g} {_short(n)[1]}"
                                                         for n, r in zip(names, reference)), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig
