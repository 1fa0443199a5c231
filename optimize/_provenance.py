"""What a trial ran with, recorded so ``export`` writes it without simulating again.

Each trial stores (user attribute ``resolved``) the model-parameter overrides it simulated with
(the study's fixed values and the design's model values, step variables resolved) and, per
occupant, the key of the **base** it applied them to. A base is every model parameter's value
before the overrides (the model defaults of that seat, controller and occupant, calibrated),
with the seat, controller, occupant, protocol, model hash, seattune version and git commit; it
is stored once per study (user attribute ``resolved_base_<key>``), not once per trial, so a
trial record grows by a few hundred bytes only. The resolved parameter vector of a trial is the
base updated by the overrides (:func:`resolved_values`): exactly what it simulated, whatever the
defaults are today.

The model hash (:func:`model_hash`) is a SHA-256 of the model's structure (the compile cache's
``structure_hash``: options, states, parameter names, occupant geometry) and of its compiled
equations (the serialized CasADi graphs of the state derivative, outputs and controller).
Parameter defaults are not part of it: the stored vector makes them irrelevant to reproducing
the trial. A different hash now means the equations changed since the trial ran.
"""

from __future__ import annotations

import functools
import hashlib
import json

RESOLVED_ATTR = "resolved"
BASE_ATTR_PREFIX = "resolved_base_"


@functools.lru_cache(maxsize=16)
def model_hash(seat: str, controller: str | None, occupant: str) -> str:
    """16 hex digits identifying the model's structure and equations (module docstring). Builds
    the symbolic model (about a second), simulates nothing."""
    from seattune.model.system import ModelOptions, build_model

    model = build_model(ModelOptions(seat=seat, controller=controller, occupant=occupant))
    blob = model.structure_hash() + model.rhs.serialize() + model.output_fn.serialize() + model.control.serialize()
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def base_record(study, occupant: str) -> dict:
    """The base of ``study`` for ``occupant``: every model parameter's value before a trial's
    overrides, with what identifies the model and the run."""
    from seattune import __version__
    from seattune.model.system import model_parameters
    from seattune.optimize.export import git_commit

    decl = model_parameters(study.seat, controller=study.controller, occupant_name=occupant)
    return {"seat": study.seat, "controller": study.controller, "occupant": occupant, "protocol": study.protocol,
            "model_hash": model_hash(study.seat, study.controller, occupant),
            "package_version": __version__, "git_commit": git_commit(),
            "names": [p.name for p in decl], "values": [float(p.default) for p in decl]}


def base_key(base: dict) -> str:
    """12 hex digits of the base's content (its parameters, model and identification)."""
    return hashlib.sha256(json.dumps(base, sort_keys=True).encode()).hexdigest()[:12]


class TrialRecorder:
    """The ``resolved`` attribute of a study's trials; stores each base in the Optuna study the
    first time a trial refers to it (workers writing the same base write the same value)."""

    def __init__(self, study):
        self._bases = {occ: base_record(study, occ) for occ in study.occupants}
        self._keys = {occ: base_key(b) for occ, b in self._bases.items()}

    def attrs(self, ostudy, overrides: dict) -> dict:
        """``{"resolved": ...}`` for a trial of ``ostudy`` that simulated with ``overrides``
        (model parameter name -> value over the base), after storing the bases it refers to
        (one read of the study's attributes a trial, nothing beside a trial's simulations)."""
        present = ostudy.user_attrs
        for occ, key in self._keys.items():
            if BASE_ATTR_PREFIX + key not in present:
                ostudy.set_user_attr(BASE_ATTR_PREFIX + key, self._bases[occ])
        return {RESOLVED_ATTR: {"bases": dict(self._keys),
                                "overrides": {k: float(v) for k, v in overrides.items()}}}


_RECORDERS: dict = {}


def recorder_for(study) -> TrialRecorder:
    """One :class:`TrialRecorder` per study definition (by its hash) in this process."""
    key = (study.file_sha256, study.seat, study.controller, tuple(study.occupants))
    if key not in _RECORDERS:
        _RECORDERS[key] = TrialRecorder(study)
    return _RECORDERS[key]


def resolved_values(ostudy, trial, occupant: str | None = None) -> tuple[dict, dict] | None:
    """(every model parameter's value the trial ran with, its base record) for ``occupant``
    (default: the study's first), or None for a trial recorded before trials stored them."""
    rec = trial.user_attrs.get(RESOLVED_ATTR)
    if not rec:
        return None
    bases = rec["bases"]
    occ = occupant or next(iter(bases))
    base = ostudy.user_attrs.get(BASE_ATTR_PREFIX + bases[occ])
    if base is None:
        return None
    values = dict(zip(base["names"], base["values"]))
    values.update(rec["overrides"])
    return values, base
