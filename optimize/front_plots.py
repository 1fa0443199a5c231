"""The figures of a front comparison (``seattune pareto``): the fronts with the comparison's
arrows (``fronts.png``), the improvement along the overlaps (``front_comparison.png``) and the
hypervolume per generation (``hypervolume_history.png``).

A front here is ``name -> (an object with the study's seat, [(trial, (f1, f2)), ...])``
(:meth:`seattune.optimize.front_comparison.FrontComparison.plot_fronts_input`), values in the
objectives' natural units; the comparison is
:attr:`seattune.optimize.front_comparison.FrontComparison.comparison`. Each function returns a
matplotlib ``Figure`` (no pyplot state).
"""

from __future__ import annotations

from seattune.optimize.front_against_front import coverage_text, short_name as _short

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
