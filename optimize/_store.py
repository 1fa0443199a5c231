"""Opening a study for reading (status, export, Pareto), from its file or its name."""

from __future__ import annotations

from pathlib import Path

import optuna

from seattune.errors import InputError, SeattuneError
from seattune.optimize import _definition, _journal
from seattune.optimize._runner import open_storage, redact, storage_url_of
from seattune.optimize.study import StudyDefinition, check_study_name, load_study


def open_study(spec: str, *, storage: str | None, results_dir: Path | None) -> tuple[optuna.Study, StudyDefinition | None]:
    """``spec`` is a study file (TOML) or a study name; the storage defaults to the journal file
    under ``results_dir/<name>/`` (for a study file, ``results_dir`` defaults to the one beside
    it). The definition returned is the one kept in the storage (the latest run's), else the file's."""
    definition = None
    path = Path(spec)
    if path.suffix == ".toml":
        if not path.exists():
            raise InputError(spec, "no such study file")
        definition = load_study(path)
        name = definition.name
        url = storage_url_of(definition, storage, results_dir)
    else:
        name = check_study_name(spec, "STUDY")
        url = storage or str((Path(results_dir or "results") / name / "journal.log").resolve())
    if "://" not in url and not Path(url).exists():
        raise InputError(spec, f"no study storage at {url} (run `seattune tune` first, or give --storage/--results)")
    try:
        study = optuna.load_study(study_name=name, storage=open_storage(url, heartbeat=False))
    except KeyError:
        raise InputError(spec, f"no study named {name!r} in {redact(url)}") from None
    except SeattuneError:  # a journal line that is not a record (_journal_backend.JournalCorrupt)
        raise
    except ValueError:  # a journal with a cut-off record
        damage = _journal.check(url) if "://" not in url else None
        if not damage:
            raise
        raise InputError(url, f"record {damage.line} is cut off (a full disk or a crash while writing): run "
                              f"`seattune repair-journal {url}` (or `seattune tune` on the study, which repairs it "
                              "first); complete trials are kept") from None
    stored = _definition.definition_of(study)
    if stored is not None:
        definition = stored
    elif definition is None and study.user_attrs.get("study_file") and Path(study.user_attrs["study_file"]).exists():
        definition = load_study(study.user_attrs["study_file"])
    return study, definition


def feasible_complete(study: optuna.Study) -> list:
    return [t for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            if t.user_attrs.get("feasible")]
