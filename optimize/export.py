"""Export a trial as a parameter file (the format ``simulate``/``evaluate --params`` read),
with provenance: study, the hash of the study definition the trial ran with, trial, package
version and git commit, objectives, per-pulse criteria and scores, date. Every model parameter
is written (not only the design variables), at full precision, so the file reproduces the trial
exactly in this or another simulator.

The format follows the file name: ``.toml`` (written with tomli-w) or ``.json``; both are read
back by ``--params``. The parameters are the ones the trial stored (every model parameter it
simulated with, :mod:`seattune.optimize._provenance`), the per-pulse results the ones it
recorded (points and limit set per pulse, the criteria of SN16 and TR24): nothing is simulated
again, and a default changed since does not reach the file. The provenance names the occupant,
controller, protocol and the model hash the trial ran with and the model hash now
(``model_changed``; ``reproduced``: the model is the one the trial ran with, so the file's
parameters simulate to the trial's results). A trial from before trials stored their parameters (an old journal) is
simulated again, with today's defaults for the parameters the study did not set
(``provenance.parameters_from`` says which; ``reproduced`` whether the recomputed objectives
equal the recorded ones).
"""

from __future__ import annotations

import datetime as _dt
import math
import subprocess
from pathlib import Path

import logging

from seattune import __version__, _io
from seattune.errors import InputError

log = logging.getLogger(__name__)

FORMATS = (".toml", ".json")


def git_commit() -> str:
    """The checked-out commit of the source tree, or ``unknown`` outside a git checkout (provenance)."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def check_format(path: Path, where: str = "--out") -> None:
    """Refuse a file name whose extension is not a parameter-file format."""
    if Path(path).suffix.lower() not in FORMATS:
        raise InputError(where, f"{path}: expected a file name ending in .toml or .json (the format written)")


def parameter_document(*, seat: str, values: dict, provenance: dict, objectives: dict, results: list[dict],
                       controller: str | None = None, occupant: str | None = None) -> dict:
    """The parameter file's content: provenance, objectives, every model parameter (value and
    unit, ``values`` overriding the defaults of ``occupant``'s model, default m50) and the
    per-pulse results. ``values`` naming parameters the model no longer has, or missing some it
    has now (a model changed since), are logged."""
    from seattune.model.system import model_parameters

    decl = model_parameters(seat, controller=controller, **({"occupant_name": occupant} if occupant else {}))
    full = {p.name: p.default for p in decl}
    full.update(values)
    gone = sorted(set(values) - set(full))
    if gone:
        log.warning("parameters the model no longer has, left out: %s", ", ".join(gone[:10]))
    prov = {**provenance, "seat": seat, **({"controller": controller} if controller else {}), "package_version": __version__, "git_commit": git_commit(),
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
    return {"provenance": prov, "objectives": dict(objectives),
            "parameters": {p.name: {"value": full[p.name], "unit": p.unit} for p in decl},
            "results": results}


def _plain(obj, *, toml: bool):
    """Numbers as Python numbers (numpy's too), no None in TOML (dropped), no NaN in JSON (null)."""
    if isinstance(obj, dict):
        out = {str(k): _plain(v, toml=toml) for k, v in obj.items()}
        return {k: v for k, v in out.items() if not (toml and v is None)}
    if isinstance(obj, (list, tuple)):
        return [_plain(v, toml=toml) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):  # numpy scalars
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj) and not toml:
        return None
    return obj


def write_parameter_file(path: Path, document: dict) -> None:
    """Write ``document`` to ``path`` atomically, as TOML or JSON after the file's extension."""
    path = Path(path)
    check_format(path)
    if path.suffix.lower() == ".json":
        _io.write_json(path, _plain(document, toml=False))
    else:
        import tomli_w

        _io.write_text(path, "# seattune parameter file (seattune simulate/evaluate --params FILE)\n"
                       + tomli_w.dumps(_plain(document, toml=True)))


def write_trial(path: Path, ostudy, t, definition) -> None:
    """Write trial ``t`` of ``ostudy`` (an ``optuna.Study``) to ``path`` from what it stored
    (every parameter it simulated with, its per-pulse results); a trial from before trials stored
    their parameters is simulated again instead. ``definition``: the study definition the trial
    ran with (:func:`seattune.optimize._definition.definition_of`)."""
    from seattune.optimize import _provenance
    from seattune.optimize._records import pulse_records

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
