"""Tuning: what is evaluated (a study and its problem) apart from how (samplers, gradients).

    study        load_study -> StudyDefinition (the TOML format is documented there)
    problem      TuningProblem: design in, Evaluation (objectives, constraints, per pulse) out
    _runner      run_study (Optuna, journal or PostgreSQL storage, workers, resume)
    api          tune -> TuningResult, export_trial: the run layer the command line calls
    calibration  the passive-seat calibration; export: tuned parameters with provenance
    front_comparison  compare_fronts -> FrontComparison: studies' fronts, hypervolumes, front against front

>>> from seattune.optimize import load_study, TuningProblem       # doctest: +SKIP
>>> TuningProblem(load_study("studies/quickstart.toml")).evaluate({"control.Kv": 300.0}).values  # doctest: +SKIP

Exports (``__all__``): ``Evaluation``, ``FrontComparison``, ``StudyDefinition``,
``TuningProblem``, ``TuningResult``, ``compare_fronts``, ``export_front``, ``export_trial``,
``load_calibration_study``, ``load_study``, ``run_calibration``, ``run_study``, ``tune``.
"""

from __future__ import annotations

from seattune._lazy import lazy_exports

__all__, __getattr__ = lazy_exports(__name__, {
    "load_study": "study",
    "StudyDefinition": "study",
    "TuningProblem": "problem",
    "Evaluation": "problem",
    "run_study": "_runner",
    "tune": "api",
    "TuningResult": "api",
    "export_trial": "api",
    "export_front": "api",
    "load_calibration_study": "calibration",
    "run_calibration": "calibration",
    "compare_fronts": "front_comparison",
    "FrontComparison": "front_comparison",
})
