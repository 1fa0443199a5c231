"""``seattune export``: a trial as a parameter file with provenance."""

from __future__ import annotations

import logging
from pathlib import Path

import click

from seattune.cli._common import check_output_file
from seattune.cli.tune import RESULTS, STORAGE

log = logging.getLogger(__name__)


@click.command("export")
@click.argument("study")
@click.option("--trial", "which", default="best", show_default=True,
              help="'best' (best feasible, single objective), a trial number, or 'pareto' (every "
                   "feasible non-dominated trial: FILE_<number>.toml).")
@click.option("--out", "out_file", required=True, callback=check_output_file, type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file to write: .toml or .json (the format follows the name), readable by "
                   "simulate/evaluate --params.")
@STORAGE
@RESULTS
def export(study, which, out_file, storage, results_dir):
    """Export a trial's parameter set, with provenance, for a prototype or another simulator.

    The trial's study definition (fixed values, pulses) is the one kept in the study's storage
    for that trial, not the study file as it is now. The parameters are the ones the trial
    stored (every model parameter it simulated with) and the results the ones it recorded:
    nothing is simulated again. The file's provenance names the occupant, controller, protocol
    and model hash; a model changed since the trial ran is warned about (model_changed). A trial
    of an old journal, which stores no parameter vector, is simulated again (with a warning)."""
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
    """Write trial ``t`` from what it stored (every parameter it simulated with, its per-pulse
    results); a trial from before trials stored their parameters is simulated again instead."""
    from seattune.optimize import _provenance
    from seattune.optimize._records import pulse_records
    from seattune.optimize.export import parameter_document, write_parameter_file

    stored = _provenance.resolved_values(ostudy, t)
    if stored is None:
        log.warning("trial %d of %s stores no parameter vector (recorded before seattune kept them): simulating "
                    "it again, with today's defaults for every parameter the study did not set", t.number,
                    ostudy.study_name)
        _write_resimulated(path, ostudy, t, definition)
        return
    values, base = stored
    now = _provenance.model_hash(base["seat"], base["controller"], base["occupant"])
    if now != base["model_hash"]:
        log.warning("trial %d of %s ran with model %s; the model is now %s (its equations or structure changed): the "
                    "file holds the trial's parameters, but simulating them now may not give the trial's results",
                    t.number, ostudy.study_name, base["model_hash"], now)
    bases = t.user_attrs[_provenance.RESOLVED_ATTR]["bases"]
    provenance = {"study": ostudy.study_name, "study_file": str(definition.path),
                  "study_file_sha256": t.user_attrs.get("study_sha256") or definition.file_sha256,
                  "trial": t.number, "seed": definition.seed, "feasible": bool(t.user_attrs.get("feasible")),
                  "parameters_from": "stored with the trial (not simulated again)",
                  "occupant": base["occupant"], **({"occupants": list(bases)} if len(bases) > 1 else {}),
                  "protocol": base["protocol"], "model_hash": base["model_hash"], "model_hash_now": now,
                  "model_changed": now != base["model_hash"],
                  # the file holds the trial's parameters exactly: simulating them reproduces the
                  # trial where the model is the one it ran with
                  "reproduced": now == base["model_hash"], "trial_package_version": base["package_version"],
                  "trial_git_commit": base["git_commit"]}
    results = [{"name": r["name"], "limits": r.get("limits"), "score": r.get("score"),
                **({"criteria": dict(r["criteria"])} if r.get("criteria") else {})}
               for r in pulse_records(t.user_attrs.get("pulses"))]
    write_parameter_file(path, parameter_document(seat=base["seat"], controller=base["controller"], values=values,
                                                  provenance=provenance, objectives=_objectives(ostudy, t),
                                                  results=results, occupant=base["occupant"]))


def _objectives(ostudy, t) -> dict:
    names = ostudy.user_attrs.get("objectives") or [f"objective_{i}" for i in range(len(ostudy.directions))]
    return dict(zip(names, t.values))


def _write_resimulated(path: Path, ostudy, t, definition) -> None:
    from seattune.optimize.export import parameter_document, write_parameter_file
    from seattune.optimize.problem import TuningProblem

    problem = TuningProblem(definition)
    values = problem.parameters(dict(t.params))  # model parameters (step variables resolved)
    ev = problem.evaluate(dict(t.params))  # the per-pulse criteria, recomputed
    reproduced = list(ev.values) == list(t.values)
    if not reproduced:
        log.warning("trial %d: recomputed objectives %s differ from the recorded %s (the model changed since?)",
                    t.number, list(ev.values), list(t.values))
    provenance = {"study": ostudy.study_name, "study_file": str(definition.path),
                  "study_file_sha256": definition.file_sha256, "trial": t.number,
                  "seed": definition.seed, "feasible": bool(t.user_attrs.get("feasible")), "reproduced": reproduced,
                  "parameters_from": "simulated again; parameters the study did not set: today's defaults"}
    results = [{"pulse": ev_p.number if ev_p.number is not None else 0, "name": ev_p.pulse, "limits": ev_p.limits,
                "score": ev_p.score.get("points"), "criteria": dict(ev_p.criteria)} for ev_p in ev.pulses]
    write_parameter_file(path, parameter_document(seat=definition.seat, controller=definition.controller,
                                                  values=values, provenance=provenance,
                                                  objectives=_objectives(ostudy, t), results=results))
