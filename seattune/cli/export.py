"""``seattune export``: a trial as a parameter file with provenance."""

from __future__ import annotations

import logging
from pathlib import Path

import click

from seattune.cli.tune import RESULTS, STORAGE

log = logging.getLogger(__name__)


@click.command("export")
@click.argument("study")
@click.option("--trial", "which", default="best", show_default=True,
              help="'best' (best feasible, single objective), a trial number, or 'pareto' (every "
                   "feasible non-dominated trial: FILE_<number>.toml).")
@click.option("--out", "out_file", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file to write: .toml or .json (the format follows the name), readable by "
                   "simulate/evaluate --params.")
@STORAGE
@RESULTS
def export(study, which, out_file, storage, results_dir):
    """Export a trial's parameter set, with provenance, for a prototype or another simulator.

    The trial's study definition (fixed values, pulses) is the one kept in the study's storage
    for that trial, not the study file as it is now."""
    from seattune.errors import InputError
    from seattune.optimize import _definition
    from seattune.optimize._store import open_study
    from seattune.optimize.export import check_format

    check_format(out_file)
    ostudy, definition = open_study(study, storage=storage, results_dir=results_dir)
    chosen = _choose(ostudy, which)
    written = []
    for t in chosen:
        trial_definition = _definition.definition_of(ostudy, t) or definition
        if trial_definition is None:
            raise InputError(study, "the study keeps no definition and its study file is not found; give the "
                                    "study file")
        path = out_file if len(chosen) == 1 and which != "pareto" else out_file.with_name(
            f"{out_file.stem}_{t.number}{out_file.suffix}")
        _write(path, ostudy, t, trial_definition)
        written.append(path)
    click.echo("wrote " + ", ".join(str(p) for p in written))


def _choose(ostudy, which: str) -> list:
    from seattune.errors import InputError
    from seattune.optimize._store import feasible_complete
    from seattune.optimize.pareto import feasible_front

    feas = feasible_complete(ostudy)
    if which in ("best", "pareto") and not feas:
        raise InputError("--trial", f"study {ostudy.study_name} has no feasible complete trial")
    if which == "best":
        if len(ostudy.directions) > 1:
            raise InputError("--trial", "'best' needs a single-objective study: use 'pareto' or a number")
        sign = 1 if ostudy.directions[0].name == "MINIMIZE" else -1
        return [min(feas, key=lambda t: sign * t.value)]
    if which == "pareto":
        return feasible_front(ostudy)
    try:
        number = int(which)
    except ValueError:
        raise InputError("--trial", f"{which!r}: expected 'best', 'pareto' or a trial number") from None
    match = [t for t in ostudy.get_trials(deepcopy=False) if t.number == number]
    if not match or match[0].state.name != "COMPLETE":
        raise InputError("--trial", f"trial {number} is not a complete trial of {ostudy.study_name}")
    return match


def _write(path: Path, ostudy, t, definition) -> None:
    from seattune.optimize.export import parameter_document, write_parameter_file
    from seattune.optimize.problem import TuningProblem

    names = ostudy.user_attrs.get("objectives") or [f"objective_{i}" for i in range(len(ostudy.directions))]
    problem = TuningProblem(definition)
    values = problem.parameters(dict(t.params))  # model parameters (step variables resolved)
    ev = problem.evaluate(dict(t.params))  # the per-pulse criteria, recomputed
    reproduced = list(ev.values) == list(t.values)
    if not reproduced:
        log.warning("trial %d: recomputed objectives %s differ from the recorded %s (the model changed since?)",
                    t.number, list(ev.values), list(t.values))
    provenance = {"study": ostudy.study_name, "study_file": str(definition.path),
                  "study_file_sha256": definition.file_sha256, "trial": t.number,
                  "seed": definition.seed, "feasible": bool(t.user_attrs.get("feasible")), "reproduced": reproduced}
    results = [{"pulse": ev_p.number if ev_p.number is not None else 0, "name": ev_p.pulse, "limits": ev_p.limits,
                "score": ev_p.score.get("points"), "criteria": dict(ev_p.criteria)} for ev_p in ev.pulses]
    write_parameter_file(path, parameter_document(seat=definition.seat, controller=definition.controller,
                                                  values=values, provenance=provenance,
                                                  objectives=dict(zip(names, t.values)), results=results))
