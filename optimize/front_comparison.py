"""Fronts of two-objective studies compared front against front: what ``seattune pareto`` computes,
as one call that returns named fields.

:func:`compare_fronts` reads each study (a study file, a study name in its storage, or a front
file ``<study>_front.csv`` an earlier run wrote, :mod:`seattune.optimize.front_files`), takes its
feasible non-dominated front, its hypervolume against a fixed reference point and the hypervolume
per generation with the convergence rule (:mod:`seattune.optimize.pareto`), evaluates the paper's
two designs (or takes them from the front files' summary) and compares the passive study's front
with the semiactive one's. The result, a :class:`FrontComparison`, writes the files the command
writes (:meth:`FrontComparison.write`) and gives the lines it prints
(:meth:`FrontComparison.summary_lines`); the command line only parses, calls and prints.

Not to be confused with :func:`seattune.optimize.pareto.compare_fronts`, the comparison of two
bare point sets this module uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from seattune.errors import InputError
from seattune.optimize.front_against_front import (
    COMPARISON_HEADER,
    comparison_lines,
    comparison_rows,
    front_against_front,
)
from seattune.optimize.front_files import (
    FRONT_SUFFIX,
    FrontTrial,
    RecordedSeat,
    is_front_file,
    read_front_file,
    write_front_file,
)
from seattune.optimize.pareto import INTERPOLATIONS

OPTUNA_NSGA_POPULATION = 50  # Optuna's NSGAIISampler/NSGAIIISampler default population_size

HISTORY_HEADER = ["study", "generation", "trials", "feasible", "front_size", "hypervolume"]


@dataclass(frozen=True)
class Convergence:
    """The convergence rule (:func:`seattune.optimize.pareto.converged`) over a study's complete
    generations (a run stopped by a timeout ends in a partial one, which the rule ignores)."""

    converged: bool
    change: float | None
    """Relative hypervolume change over the last window of generations (None: too few)."""
    since_generation: int | None
    """The first generation from which the rule holds to the end (None where it does not)."""
    complete_generations: int


@dataclass(frozen=True)
class StudyFront:
    """One study's feasible non-dominated front, its hypervolume and their history."""

    name: str
    seat: str | None
    trials: int
    """Complete trials of the study (as its front file's summary records them, for a front file)."""
    variables: tuple[str, ...]
    """The design variables, in the column order of ``<study>_front.csv``."""
    front: tuple[FrontTrial, ...]
    """The feasible non-dominated trials, sorted by the first objective (natural units)."""
    hypervolume: float
    """Against :attr:`FrontComparison.reference_point` (unit: the objectives' units multiplied)."""
    generation_size: int
    history: tuple[dict, ...]
    """Per generation: ``generation``, ``trials``, ``feasible``, ``front_size``, ``hypervolume``."""
    convergence: Convergence
    source: str
    """The study file, study name or front file it was read from."""
    definition: object | None = field(default=None, repr=False, compare=False)
    """The study definition (None for a front file, or a study stored without one)."""

    @property
    def values(self) -> np.ndarray:
        """The front's objective values, shape (n, 2), natural units and signs."""
        return np.array([t.values for t in self.front], dtype=float).reshape(-1, 2)

    @property
    def params(self) -> list[dict]:
        """The front's design variables, one dict per trial."""
        return [t.params for t in self.front]


@dataclass(frozen=True)
class PaperDesign:
    """One of the paper's designs (the model defaults of a seat), a reference point only."""

    label: str
    values: tuple[float, float]
    feasibility: Mapping
    """``feasible``, ``violations`` (constraint -> amount over), ``constraints`` (text) and
    ``label`` (what it violates, None where feasible), as summary.json records them."""

    @property
    def feasible(self) -> bool:
        return bool(self.feasibility["feasible"])

    @property
    def status(self) -> str | None:
        """What it violates, e.g. ``infeasible: stroke 12.06 cm > 12``; None where feasible."""
        return self.feasibility.get("label")


@dataclass(frozen=True)
class FrontComparison:
    """What :func:`compare_fronts` found: the fronts, their hypervolumes, histories and the front
    against front comparison, in the objectives' natural units."""

    objectives: tuple[str, str]
    directions: tuple[str, str]
    reference_point: tuple[float, float]
    """The hypervolume reference point (natural units): fixed, never taken from the data."""
    reference_point_reason: tuple[str, str]
    interpolation: str
    studies: Mapping[str, StudyFront]
    """By study name, in the order given."""
    paper_designs: Mapping[str, PaperDesign]
    comparison: dict | None
    """The candidate front against the baseline's (:func:`~seattune.optimize.front_against_front.front_against_front`); None where there
    are not two fronts to compare."""

    def summary(self) -> dict:
        """The content of ``summary.json``."""
        out = {"objectives": list(self.objectives), "directions": list(self.directions),
               "reference_point": list(self.reference_point),
               "reference_point_reason": list(self.reference_point_reason), "studies": {}}
        for name, s in self.studies.items():
            c = s.convergence
            out["studies"][name] = {
                "seat": s.seat, "trials": s.trials, "front_size": len(s.front), "hypervolume": s.hypervolume,
                "generation_size": s.generation_size, "generations": len(s.history),
                "complete_generations": c.complete_generations, "converged": c.converged,
                "hypervolume_change_last_3_generations": c.change, "converged_since_generation": c.since_generation}
        out["paper_designs"] = {k: list(p.values) for k, p in self.paper_designs.items()}
        out["paper_designs_feasibility"] = {k: p.feasibility for k, p in self.paper_designs.items()}
        out["comparison"] = self.comparison
        return out

    def summary_lines(self) -> list[str]:
        """The lines ``seattune pareto`` prints (all but the closing ``written to``)."""
        lines = ["hypervolume reference point (fixed): "
                 + ", ".join(f"{n} = {r:g}" for n, r in zip(self.objectives, self.reference_point))]
        for name, s in self.summary()["studies"].items():
            lines.append(f"{name}: {s['front_size']} non-dominated feasible trials of {s['trials']}, "
                         f"hypervolume {s['hypervolume']:.5g}; {convergence_text(s)}")
            if s["front_size"] and s["hypervolume"] == 0.0:
                lines.append(f"  note: no point of the {name} front is better than the reference point in both "
                             "objectives, so its hypervolume is 0: choose a worse --reference")
        for label, p in self.paper_designs.items():
            f = p.feasibility
            lines.append(f"{label} (reference point only): " + ("feasible" if f["feasible"] else "INFEASIBLE (" + ", ".join(
                f"{k} over by {v:.3g}" for k, v in f["violations"].items()) + "); not on the feasible fronts"))
        lines += comparison_lines(self.comparison) if self.comparison else ["no two fronts to compare"]
        return lines

    def history_rows(self) -> list[list]:
        """The rows of ``hypervolume_history.csv`` (:data:`HISTORY_HEADER`)."""
        return [[name, h["generation"], h["trials"], h["feasible"], h["front_size"], h["hypervolume"]]
                for name, s in self.studies.items() for h in s.history]

    def write(self, out_dir: str | Path) -> None:
        """Write into ``out_dir`` what ``seattune pareto --out`` writes: ``<study>_front.csv``,
        ``fronts.png``, ``front_comparison.{csv,png}`` (where there are two fronts to compare),
        ``hypervolume_history.{csv,png}`` and ``summary.json``, each file atomically."""
        from seattune import _io
        from seattune.optimize.front_plots import plot_comparison, plot_fronts, plot_history

        out_dir = Path(out_dir)
        names, directions = list(self.objectives), list(self.directions)
        for name, s in self.studies.items():
            write_front_file(out_dir / f"{name}{FRONT_SUFFIX}", names, s.front, s.variables)
        fronts = self.plot_fronts_input()
        if self.comparison is not None:
            _io.write_csv(out_dir / "front_comparison.csv", COMPARISON_HEADER, comparison_rows(self.comparison))
            _io.save_figure(plot_comparison(self.comparison, fronts, names, directions),
                            out_dir / "front_comparison.png", dpi=120)
        _io.write_json(out_dir / "summary.json", self.summary())
        _io.write_csv(out_dir / "hypervolume_history.csv", HISTORY_HEADER, self.history_rows())
        _io.save_figure(plot_fronts(fronts, {k: p.values for k, p in self.paper_designs.items()}, names, directions,
                                    {k: p.status for k, p in self.paper_designs.items()}, self.comparison),
                        out_dir / "fronts.png", dpi=120)
        _io.save_figure(plot_history({n: list(s.history) for n, s in self.studies.items()},
                                     list(self.reference_point), names),
                        out_dir / "hypervolume_history.png", dpi=120)

    def plot_fronts_input(self) -> dict:
        """The fronts as the figures of :mod:`seattune.optimize.front_plots` take them:
        name -> (an object with the seat, [(trial, values), ...])."""
        return {n: (RecordedSeat(s.seat), [(t, t.values) for t in s.front]) for n, s in self.studies.items()}


def compare_fronts(studies: Sequence[str | Path], *, reference: Sequence[float] | None = None,
                   interpolation: str = "staircase", generation_size: int | None = None,
                   paper_designs: bool = True, storage: str | None = None,
                   results_dir: str | Path | None = None,
                   max_trials: int | Sequence[int] | None = None) -> FrontComparison:
    """Compare the fronts of ``studies`` that share two objectives (e.g. passive vs semiactive).

    Each study is a study file (``.toml``) or a study name, read from its storage (``storage``,
    else the journal under ``results_dir``), or a front file ``<study>_front.csv`` an earlier run
    wrote, read with the ``summary.json`` and ``hypervolume_history.csv`` beside it (the run's
    seat, trial count, history and paper designs). ``reference``: the hypervolume reference point
    (natural units; default the fixed ``REFERENCE_POINTS`` of :mod:`seattune.optimize.pareto`).
    ``interpolation``: how a front is read between its points, ``"staircase"`` (what evaluated
    trials attain) or ``"linear"``. ``generation_size``: trials per generation of the history
    (default the study's population_size, else :data:`OPTUNA_NSGA_POPULATION`).
    ``paper_designs``: evaluate the paper's designs of the studies' seats (a simulation per seat),
    or take them from front files. The passive study's front is the baseline and the semiactive
    one's the candidate; with two studies of other seats, the first given against the second.
    ``max_trials``: read only each study's trials numbered below it (equal budgets for studies
    that ran longer; with one worker a study's first N trials are a run of N trials), or one such
    number per study; studies read from their storage only.

    Raises :class:`~seattune.errors.InputError` naming the study whose objectives are not two or
    differ from the first study's, or ``reference`` where it is not two finite numbers or the
    objectives have no fixed default.

    The committed fronts, re-analysed without the journals (run from the repository root):

    >>> from seattune.optimize import compare_fronts
    >>> fc = compare_fronts(["results/pareto/pareto-passive_front.csv",
    ...                      "results/pareto/pareto-semiactive_front.csv"], paper_designs=False)
    >>> fc.objectives, fc.directions
    (('weighted_capping_percent', 'packaging_seatback_top_cm'), ('minimize', 'minimize'))
    >>> fc.reference_point
    (100.0, 50.0)
    >>> {name: (len(s.front), s.trials, round(s.hypervolume, 1)) for name, s in fc.studies.items()}
    {'pareto-passive': (83, 2880, 2086.6), 'pareto-semiactive': (52, 2880, 1242.2)}
    >>> c = fc.studies["pareto-passive"].convergence  # the hypervolume grew 0.006 % over the last 3 generations
    >>> c.converged, round(100 * c.change, 4), c.since_generation, c.complete_generations
    (True, 0.0062, 54, 120)
    >>> fc.comparison["baseline"], fc.comparison["candidate"]
    ('pareto-passive', 'pareto-semiactive')
    >>> round(fc.comparison["at_equal_first"]["median"]["improvement"], 2)  # cm, < 0: the semiactive is worse
    -11.88
    >>> print(fc.summary_lines()[0])
    hypervolume reference point (fixed): weighted_capping_percent = 100, packaging_seatback_top_cm = 50
    """
    if isinstance(studies, (str, Path)) or not len(studies):
        raise InputError("studies", f"{studies!r}: expected a list of one or more study files, names or front files")
    if interpolation not in INTERPOLATIONS:
        raise InputError("interpolation", f"{interpolation!r}: expected one of {', '.join(INTERPOLATIONS)}")
    if generation_size is not None and (isinstance(generation_size, bool) or not isinstance(generation_size, int)
                                        or generation_size < 1):
        raise InputError("generation_size", f"{generation_size!r}: expected a whole number >= 1")
    budgets = list(max_trials) if isinstance(max_trials, (list, tuple)) else [max_trials] * len(studies)
    if len(budgets) != len(studies) or any(
            m is not None and (isinstance(m, bool) or not isinstance(m, int) or m < 1) for m in budgets):
        raise InputError("max_trials", f"{max_trials!r}: expected a whole number >= 1, or one per study "
                                       f"({len(studies)})")
    read = [_read(str(spec), storage, results_dir, m) for spec, m in zip(studies, budgets)]
    names, directions = read[0]["objectives"], read[0]["directions"]
    for r in read[1:]:
        if r["objectives"] != names or r["directions"] != directions:
            raise InputError(r["name"], f"objectives {r['objectives']} ({r['directions']}) differ from {names} "
                                        f"({directions})")
    ref, reasons = _reference(reference, names)
    fronts = {r["name"]: _study_front(r, ref, directions, generation_size) for r in read}
    papers = _paper_designs(read, fronts) if paper_designs else {}
    pair = _baseline_and_candidate(fronts)
    comparison = None
    if pair is not None:
        comparison = front_against_front(fronts[pair[0]], fronts[pair[1]], names, directions, interpolation)
    return FrontComparison(objectives=tuple(names), directions=tuple(directions), reference_point=tuple(ref),
                           reference_point_reason=tuple(reasons), interpolation=interpolation, studies=fronts,
                           paper_designs=papers, comparison=comparison)


# --- reading the studies ---------------------------------------------------------------------

def _read(spec: str, storage, results_dir, max_trials: int | None = None) -> dict:
    """A study's name, objectives, directions and feasible non-dominated front, from a front
    file or from its storage (its trials numbered below ``max_trials``, if given)."""
    from seattune.optimize.pareto import non_dominated, to_minimisation

    if is_front_file(spec):  # a front written by an earlier run: no journal needed
        if max_trials is not None:
            raise InputError(spec, "is a front file, which keeps only its front: a trial budget (max_trials) "
                                   "needs the study's storage")
        rec = read_front_file(spec)
        front = sorted(rec.front, key=lambda t: t.values[0])
        return {"name": rec.name, "objectives": rec.objectives, "directions": rec.directions, "recorded": rec,
                "definition": None, "seat": rec.seat, "front": front,
                "variables": list(rec.front[0].params) if rec.front else [], "source": spec}
    from seattune.optimize._store import feasible_complete, open_study

    ostudy, definition = open_study(spec, storage=storage, results_dir=Path(results_dir) if results_dir else None)
    name = ostudy.study_name
    if len(ostudy.directions) != 2:
        raise InputError(name, f"has {len(ostudy.directions)} objectives; a front needs 2")
    directions = [d.name.lower() for d in ostudy.directions]
    feas = feasible_complete(ostudy)
    kept = (lambda t: True) if max_trials is None else (lambda t: t.number < max_trials)
    feas = [t for t in feas if kept(t)]
    vals = np.array([t.values for t in feas]) if feas else np.zeros((0, 2))
    mask = non_dominated(to_minimisation(vals, directions)) if len(vals) else np.zeros(0, dtype=bool)
    front = sorted([FrontTrial(t.number, (v[0], v[1]), t.params, t.user_attrs)
                    for t, v, m in zip(feas, vals, mask) if m], key=lambda t: t.values[0])
    return {"name": name, "objectives": ostudy.user_attrs.get("objectives"), "directions": directions,
            "recorded": None, "definition": definition, "seat": definition.seat if definition else None,
            "front": front, "variables": sorted(front[0].params) if front else [], "source": spec,
            "complete": [t for t in ostudy.get_trials(deepcopy=False) if t.values is not None and kept(t)]}


def _reference(reference, names) -> tuple[list[float], list[str]]:
    """The hypervolume reference point (natural units) and the reason for each coordinate."""
    from seattune.optimize.pareto import default_reference

    if reference is not None:
        try:
            ref = [float(x) for x in reference]
            assert len(ref) == 2 and np.all(np.isfinite(ref))
        except (TypeError, ValueError, AssertionError):
            raise InputError("reference", f"{reference!r}: expected two finite numbers 'A,B'") from None
        return ref, ["given with --reference"] * 2
    try:
        return default_reference(names)
    except KeyError as e:
        raise InputError("reference", f"no fixed default reference for {e.args[0]}: give one, 'A,B'") from None


def _study_front(r: dict, ref, directions, generation_size) -> StudyFront:
    """The front, hypervolume, history and convergence of one study as :func:`_read` gave it."""
    from seattune.optimize.pareto import converged, hypervolume_2d, hypervolume_history, to_minimisation

    front = r["front"]
    ref_min = to_minimisation(np.array(ref)[None, :], directions)[0]
    rec = r["recorded"]
    if rec is not None:  # a front file: the history its run recorded (a front alone has no history)
        hist, size = rec.history, generation_size or rec.generation_size or OPTUNA_NSGA_POPULATION
        n_trials = rec.trials if rec.trials is not None else (hist[-1]["trials"] if hist else len(front))
    else:
        complete, definition = r["complete"], r["definition"]
        size = generation_size or int((definition.method_options if definition else {}).get(
            "population_size", OPTUNA_NSGA_POPULATION))
        hist = hypervolume_history([t.number for t in complete],
                                   to_minimisation(np.array([t.values for t in complete]).reshape(-1, 2), directions),
                                   [bool(t.user_attrs.get("feasible")) for t in complete], ref_min, size)
        n_trials = len(complete)
    # the rule looks at complete generations only (a run stopped by --timeout ends in a partial one)
    whole = [h["hypervolume"] for h in hist if h["trials"] == h["generation"] * size]
    ok, change, since = converged(whole)
    pts = to_minimisation(np.array([t.values for t in front]), directions) if front else np.zeros((0, 2))
    return StudyFront(name=r["name"], seat=r["seat"], trials=n_trials, variables=tuple(r["variables"]),
                      front=tuple(front), hypervolume=hypervolume_2d(pts, ref_min) if len(pts) else 0.0,
                      generation_size=size, history=tuple(hist),
                      convergence=Convergence(ok, change, since, len(whole)), source=r["source"],
                      definition=r["definition"])


def _paper_designs(read: list[dict], fronts: Mapping[str, StudyFront]) -> dict[str, PaperDesign]:
    """The paper's designs: as front files' runs evaluated them, and evaluated (the model
    defaults) for the seat of each study read from its storage."""
    from seattune.optimize.problem import TuningProblem
    from seattune.optimize.report import constraint_text, infeasible_label

    out = {}
    for r in read:
        rec = r["recorded"]
        for label, point in (rec.paper_designs.items() if rec is not None else ()):
            if label in rec.paper_feasibility:
                out[label] = PaperDesign(label, point, rec.paper_feasibility[label])
    from seattune.model.seats import PAPER_SEATS

    for seat in PAPER_SEATS:  # the paper's designs: its passive and semiactive seats' defaults
        definition = next((r["definition"] for r in read if r["recorded"] is None and r["definition"] is not None
                           and r["definition"].seat == seat), None)
        if definition is not None:
            problem = TuningProblem(definition)
            ev = problem.evaluate({})  # the model defaults: the paper's designs
            label = f"paper {seat} seat"
            out[label] = PaperDesign(label, ev.values, {
                "feasible": ev.feasible, "violations": problem.trial_attrs(ev)["violations"],
                "constraints": constraint_text(definition, ev.constraints, ev.pulse_records()),
                "label": infeasible_label(definition, ev.constraints)})
    return out


def _baseline_and_candidate(fronts: Mapping[str, StudyFront]) -> tuple[str, str] | None:
    """The passive study's front is the baseline, the semiactive one the candidate; with two
    studies of other seats, the first named against the second."""
    from seattune.model.seats import PAPER_SEATS

    by_seat = {s.seat: name for name, s in fronts.items()}
    base, candidate = PAPER_SEATS
    if base in by_seat and candidate in by_seat:
        return by_seat[base], by_seat[candidate]
    if len(fronts) == 2:
        return tuple(fronts)
    return None


def convergence_text(s: Mapping) -> str:
    """The convergence rule's verdict on a study, from its summary.json entry."""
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
