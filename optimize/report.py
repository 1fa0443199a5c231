"""What a study found, told against the paper's design: feasibility, objective, score, criteria.

Used by ``seattune tune``, ``status`` and ``pareto`` and by :func:`seattune.optimize.api.tune`. The paper's design is the trial the study
starts from (user attribute ``origin = "paper"``, the model defaults of the design variables:
for the semiactive seat the paper's Tables 2-4). It is reported as it is: when it violates a
constraint (for example its seat-pan stroke beyond 12 cm), the report says so and by how much.
"""

from __future__ import annotations

from typing import Sequence

from seattune.optimize._records import pulse_records
from seattune.optimize.problem import constraint_limits, constraint_names, violations
from seattune.optimize.study import StudyDefinition

UNITS = {"seatpan_stroke_cm": "cm", "seatback_rotation_deg": "deg", "capped_pulses": "pulses"}
LABELS = {"seatpan_stroke_cm": "seat-pan stroke", "seatback_rotation_deg": "seatback rotation",
          "capped_pulses": "capped pulses"}
TABLE_PULSES = ("SN16", "TR24")


def paper_trial(trials):
    """The completed trial of the paper's parameters, or None."""
    return next((t for t in trials if t.user_attrs.get("origin") == "paper" and t.values is not None), None)


def constraint_text(definition: StudyDefinition, values: Sequence[float], records: Sequence[dict] = ()) -> str:
    """Each constraint's measured value against its limit, e.g. ``seat-pan stroke 12.22 cm (limit
    12, over by 0.22)``; ``records``: the trial's pulse records (to tell whether any pulse had the
    seatback-rotation rule)."""
    from seattune.optimize.problem import rotation_sets
    from seattune.scoring.euroncap import load_protocol

    c = definition.constraints
    parts = []
    rot = rotation_sets(load_protocol(definition.protocol))
    for name, value, limit in zip(constraint_names(c), values, constraint_limits(c)):
        if name == "seatback_rotation_deg" and records and not any(r["limits"] in rot for r in records):
            parts.append(f"seatback rotation not checked (no pulse scored with the {'/'.join(sorted(rot))} set)")
            continue
        if name == "capped_pulses":
            n = int(round(value + 0.5))
            parts.append(f"{n} capped pulse{'s' if n != 1 else ''}" + (" (limit 0)" if n else ""))
            continue
        measured = value + limit
        state = f"over by {value:.3g}" if value > 0 else f"margin {-value:.3g}"
        parts.append(f"{LABELS[name]} {measured:.4g} {UNITS[name]} (limit {limit:g}, {state})")
    return "; ".join(parts)


SHORT = {"seatpan_stroke_cm": "stroke", "seatback_rotation_deg": "seatback rotation"}


def infeasible_label(definition: StudyDefinition, values: Sequence[float]) -> str | None:
    """A short label of what a design violates, for a figure, e.g. ``infeasible: stroke 12.06 cm >
    12``; None when it is feasible. ``values``: its constraint values (measured - limit)."""
    c = definition.constraints
    parts = []
    for name, value, limit in zip(constraint_names(c), values, constraint_limits(c)):
        if value <= 0:
            continue
        if name == "capped_pulses":
            n = int(round(value + 0.5))
            parts.append(f"{n} capped pulse{'s' if n != 1 else ''}")
        else:
            parts.append(f"{SHORT[name]} {value + limit:.4g} {UNITS[name]} > {limit:g}")
    return "infeasible: " + ", ".join(parts) if parts else None


def feasibility_text(definition: StudyDefinition | None, trial) -> str:
    """``feasible`` or ``INFEASIBLE``, with the constraints' values (when the definition is known)."""
    values = constraint_values(definition, trial)
    feasible = bool(trial.user_attrs.get("feasible"))
    head = "feasible" if feasible else "INFEASIBLE"
    if definition is None or values is None:
        return head
    if not feasible:
        over = violations(definition.constraints, values)
        head += " (" + ", ".join(f"{LABELS[k]} over by {v:.3g} {UNITS[k]}" if k != "capped_pulses"
                                 else f"{int(round(v))} capped pulses" for k, v in over.items()) + ")"
    return f"{head}: {constraint_text(definition, values, pulse_records(trial.user_attrs.get('pulses')))}"


def constraint_values(definition: StudyDefinition | None, trial) -> list[float] | None:
    """The trial's constraint values in the order of the definition's constraints (recorded as a
    mapping by name, or as a list)."""
    values = trial.user_attrs.get("constraints")
    if isinstance(values, dict) and definition is not None:
        return [values[n] for n in constraint_names(definition.constraints) if n in values]
    return values


def weighted_score(trial, definition: StudyDefinition | None) -> float | None:
    """The trial's weighted Euro NCAP score (recorded, else recomputed from its pulse records)."""
    if "weighted_score" in trial.user_attrs:
        return float(trial.user_attrs["weighted_score"])
    records = pulse_records(trial.user_attrs.get("pulses"))
    if definition is None or not records:
        return None
    from seattune.optimize.problem import TuningProblem

    weights = TuningProblem(definition).weights
    return float(sum(w * r["score"] for w, r in zip(weights, records)))


def score_unit(trial) -> str:
    """What a weighted score is, so it is not read as a sum: ``(points per pulse, weighted mean
    over 23 pulses)``. ``seattune evaluate`` prints the sum over its pulses instead."""
    n = len(pulse_records(trial.user_attrs.get("pulses")))
    return f"(points per pulse, weighted mean over {n} pulses)" if n else "(points per pulse, weighted mean)"


def _change(new: float, old: float) -> str:
    pct = f", {100 * (new - old) / abs(old):+.2f} %" if old else ""
    return f"{new - old:+.4g}{pct}"


def paper_lines(ostudy, definition: StudyDefinition | None) -> list[str]:
    """The paper's design: its objective values and score, feasible or not and by how much."""
    paper = paper_trial(ostudy.get_trials(deepcopy=False))
    if paper is None:
        return []
    names = ostudy.user_attrs.get("objectives") or [f"objective_{i}" for i in range(len(paper.values))]
    line = (f"paper's parameters (trial {paper.number}): "
            + ", ".join(f"{n} = {v:.5g}" for n, v in zip(names, paper.values)))
    s = weighted_score(paper, definition)
    if s is not None and names != ["weighted_score_points"]:
        line += f", weighted score {s:.5g} {score_unit(paper)}"
    return [line, f"  {feasibility_text(definition, paper)}"]


def param_lines(definition: StudyDefinition | None, params) -> list[str]:
    """A trial's parameters, a line each; a step variable as the model value it gives and the step."""
    steps = {v.name: v for v in definition.variables if v.step_from} if definition is not None else {}
    if not steps:
        return [f"  {k} = {v:.6g}" for k, v in params.items()]
    from seattune.optimize.problem import base_values
    from seattune.optimize.space import model_values

    values = model_values(definition.variables, params, base_values(definition))
    return [f"  {steps[k].parameter} = {values[steps[k].parameter]:.6g} ({k} = {v:.6g})" if k in steps
            else f"  {k} = {v:.6g}" for k, v in params.items()]


def best_lines(ostudy, definition: StudyDefinition | None, best) -> list[str]:
    """The best feasible trial against the paper's design: objective and score, and per criterion
    on SN16 and TR24 (a table)."""
    names = ostudy.user_attrs.get("objectives") or ["objective_0"]
    lines = [f"best feasible: trial {best.number}, {names[0]} = {best.value:.5g}"]
    lines += param_lines(definition, best.params)
    if definition is not None:
        lines.append(f"  {constraint_text(definition, constraint_values(definition, best) or [], pulse_records(best.user_attrs.get('pulses')))}")
    paper = paper_trial(ostudy.get_trials(deepcopy=False))
    if paper is None or paper.number == best.number:
        if paper is not None:
            lines.append("the paper's design is the best feasible trial: no trial beats it")
        return lines
    sign = 1 if ostudy.directions[0].name == "MAXIMIZE" else -1
    better = sign * (best.value - paper.value) > 0
    lines.append(f"best against the paper's: {names[0]} {best.value:.5g} against {paper.value:.5g} "
                 f"({_change(best.value, paper.value)}; {'better' if better else 'not better'})")
    s_best, s_paper = weighted_score(best, definition), weighted_score(paper, definition)
    if s_best is not None and s_paper is not None and names[0] != "weighted_score_points":
        lines.append(f"  weighted Euro NCAP score {s_best:.5g} against {s_paper:.5g} {score_unit(best)[:-1]}; "
                     f"{_change(s_best, s_paper)}" + ("; lower" if s_best < s_paper else "") + ")")
    if not paper.user_attrs.get("feasible"):
        lines.append("  (the paper's design itself is infeasible, see above)")
    if definition is not None:
        occupants = definition.occupants
        pulses = TABLE_PULSES if len(occupants) == 1 else [f"{p}@{o}" for o in occupants for p in TABLE_PULSES]
        lines += criterion_table(paper, best, definition.protocol, pulses)  # robust studies: SN16@f05
    return lines


def criterion_table(paper, best, protocol: str, pulses: Sequence[str] = TABLE_PULSES) -> list[str]:
    """Per criterion of each pulse's limit set: the paper's design, the best, the change."""
    from seattune.scoring.euroncap import load_protocol, score

    proto = load_protocol(protocol)
    by_name = {"paper": {r["name"]: r for r in pulse_records(paper.user_attrs.get("pulses")) if "criteria" in r},
               "best": {r["name"]: r for r in pulse_records(best.user_attrs.get("pulses")) if "criteria" in r}}
    rows = []
    for pulse in pulses:
        p, b = by_name["paper"].get(pulse), by_name["best"].get(pulse)
        if p is None or b is None:
            continue
        limits = proto.limit_sets[p["limits"]]
        pts_p, pts_b = score(p["criteria"], limits), score(b["criteria"], limits)
        rows.append((pulse, "score", "points", f"max {limits.max_points:g}", pts_p.points, pts_b.points))
        for name, lim in limits.criteria.items():
            if lim.hpl is None and lim.cl is None:
                continue
            ref = (f"HPL {lim.hpl:g} LPL {lim.lpl:g}" if lim.sliding else "") + (f" CL {lim.cl:g}" if lim.cl else "")
            rows.append((pulse, name, lim.unit, ref.strip(), p["criteria"][name], b["criteria"][name]))
        for joint in limits.joint_caps:
            ref = " & ".join(f"{c} {v:g}" for c, v in zip(joint.criteria, joint.limits))
            for c in joint.criteria:
                rows.append((pulse, c, limits.criteria[c].unit if c in limits.criteria else "", f"joint: {ref}",
                             p["criteria"][c], b["criteria"][c]))
        rows.append((pulse, "xsp_max_cm", "cm", "stroke", p["criteria"]["xsp_max_cm"], b["criteria"]["xsp_max_cm"]))
    if not rows:
        return []
    out = [f"per criterion, best (trial {best.number}) against the paper's (trial {paper.number}):",
           f"  {'pulse':9s} {'criterion':22s} {'unit':8s} {'limits':24s} {'paper':>9s} {'best':>9s} {'change':>9s}"]
    for pulse, name, unit, ref, a, b in rows:
        out.append(f"  {pulse:9s} {name:22s} {unit:8s} {ref:24s} {a:9.4g} {b:9.4g} {b - a:+9.3g}")
    return out


def summary_lines(ostudy, definition: StudyDefinition | None) -> list[str]:
    """The paper's design and, for a single objective, the best feasible trial against it."""
    lines = paper_lines(ostudy, definition)
    best = best_feasible(ostudy)
    if best is not None:
        lines += best_lines(ostudy, definition, best)
    return lines


def best_feasible(ostudy):
    """The best feasible complete trial of a single-objective study (the lowest value where it
    is minimised, the highest where maximised; of equal ones the first in trial order), or None
    when no trial is feasible or the study has several objectives (it has a front instead:
    :func:`seattune.optimize.pareto.feasible_front`). The one choice of ``tune``, ``status``,
    ``export --trial best`` and :func:`seattune.optimize.api.tune`."""
    from seattune.optimize._store import feasible_complete

    feas = feasible_complete(ostudy)
    if not feas or len(ostudy.directions) != 1:
        return None
    sign = 1 if ostudy.directions[0].name == "MINIMIZE" else -1
    return min(feas, key=lambda t: sign * t.value)


def status_text(ostudy, definition: StudyDefinition | None) -> str:
    """What ``seattune tune`` and ``status`` print about a study: its trials by state, the
    feasible ones, the paper's design and the best against it (or the Pareto set), the criteria
    warnings, and why trials failed (the first five)."""
    import collections

    from seattune.optimize._store import feasible_complete

    trials = ostudy.get_trials(deepcopy=False)
    states = collections.Counter(t.state.name for t in trials)
    lines = [f"study {ostudy.study_name}: {len(trials)} trials ("
             + ", ".join(f"{k.lower()} {v}" for k, v in sorted(states.items())) + ")"]
    feas = feasible_complete(ostudy)
    lines.append(f"feasible complete trials: {len(feas)}")
    lines += summary_lines(ostudy, definition)
    if feas and len(ostudy.directions) > 1:
        from seattune.optimize.pareto import feasible_front

        front = feasible_front(ostudy)
        lines.append(f"Pareto set: {len(front)} trials: " + ", ".join(str(t.number) for t in front))
    lines += warning_lines(trials, definition)
    failed = [t for t in trials if t.state.name == "FAIL"][:5]
    for t in failed:
        lines.append(f"failed trial {t.number}: {fail_reason(t, trials)}")
    return "\n".join(lines)


def warning_lines(trials, definition: StudyDefinition | None) -> list[str]:
    """The criteria warnings of the study's trials, told once (each trial keeps its own in the
    user attribute ``criteria_warnings``); where the record was too short, how to lengthen it."""
    warned = [t for t in trials if t.user_attrs.get("criteria_warnings")]
    if not warned:
        return []
    first = warned[0]
    lines = [f"criteria warnings in {len(warned)} of {len(trials)} trials (each trial's are its user attribute "
             f"criteria_warnings); first, trial {first.number}: {first.user_attrs['criteria_warnings'][0]}"]
    if any("no rebound peak" in w for t in warned for w in t.user_attrs["criteria_warnings"]):
        now = f"{definition.duration_s:g} s" if definition is not None else "0.4 s"
        where = f" in {definition.path}" if definition is not None else ""
        lines.append(f"  to simulate longer, set [study] duration_s (now {now}){where}, e.g. duration_s = 0.6: a "
                     "changed problem, so under a new study name (or resume with --allow-changed-problem)")
    return lines


def fail_reason(trial, trials) -> str:
    """Why ``trial`` failed: its ``error`` attribute (seattune records one for every failure it
    makes), else it was failed by another process's heartbeat check (PostgreSQL, MySQL: Optuna
    records no reason), which names its retry where there is one."""
    reason = trial.user_attrs.get("error") or trial.system_attrs.get("fail_reason")
    if reason:
        return reason
    retry = next((t.number for t in trials if (t.system_attrs.get("retry_history") or [None])[-1] == trial.number),
                 None)
    return ("no heartbeat within the grace period: its worker was lost (failed by the heartbeat check"
            + (f"; retried as trial {retry})" if retry is not None else ")"))
