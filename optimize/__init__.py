"""Tuning: what is evaluated (a study and its problem) apart from how (samplers, gradients).

    study        load_study -> StudyDefinition (the TOML format is documented there)
    problem      TuningProblem: design in, Evaluation (objectives, constraints, per pulse) out
    _runner      run_study (Optuna, journal or PostgreSQL storage, workers, resume)
    calibration  the passive-seat calibration; export: tuned parameters with provenance

>>> from seattune.optimize import load_study, TuningProblem       # doctest: +SKIP
>>> TuningProblem(load_study("studies/quickstart.toml")).evaluate({"control.Kv": 300.0}).values  # doctest: +SKIP

Exports (``__all__``): ``Evaluation``, ``StudyDefinition``, ``TuningProblem``,
``load_calibration_study``, ``load_study``, ``run_calibration``, ``run_study``.
"""

from __future__ import annotations

from seattune._lazy import lazy_exports

__all__, __getattr__ = lazy_exports(__name__, {
    "load_study": "study",
    "StudyDefinition": "study",
    "TuningProblem": "problem",
    "Evaluation": "problem",
    "run_study": "_runner",
    "load_calibration_study": "calibration",
    "run_calibration": "calibration",
})
