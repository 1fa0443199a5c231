"""Running a study with Optuna: storage, samplers, resume, workers, failed trials.

Storage: by default a journal file ``results/<study>/journal.log`` (Optuna's JournalStorage
with a file backend: zero set-up, for the worker processes of one command on one host); any
other Optuna storage URL works (``sqlite:///...`` for one process, ``postgresql://...`` for
several commands on one or several machines). Workers: ``--n-jobs`` spawned processes, or
threads of the client when the pulses go to a Dask cluster (``client``); each worker runs the
trial loop of :mod:`seattune.optimize._loop`, which keeps the study's trial count exact across
every worker (:mod:`seattune.optimize._budget`).

Stale trials: on PostgreSQL and MySQL every running trial records a heartbeat (default every
10 s); a trial whose heartbeat is older than the grace period (default 30 s) belongs to a dead
worker, and the next worker to ask for a trial marks it FAIL and re-queues its parameters once
(Optuna's ``RetryFailedTrialCallback``). A journal or SQLite file has no heartbeat: there a run
marks the trials left RUNNING by a killed run FAIL when it starts, which is safe only because a
run holds that file alone (a second command on the same file is refused). Runs resume: the same
command loads the study and continues; each worker that joins the study gets the next ordinal k
and seeds its sampler with ``seed + 104729 k``: a serial run is reproducible, no two workers
propose alike, and a resumed run never repeats the proposals of the first.

Faults: a stop signal stops every worker and fails the trials in flight with the reason
(:mod:`seattune.optimize._signals`, :mod:`seattune.optimize._workers`); a full disk or a lost
worker stops the run with :class:`~seattune.errors.Fault` (never a silent exit 0), and a worker
killed by a signal is replaced (:mod:`seattune.optimize._workers`); a damaged journal is
repaired before the next run appends (:mod:`seattune.optimize._journal`), and a line another
program writes during a run stops it (:mod:`seattune.optimize._journal_backend`). The study keeps its definition in its storage
(:mod:`seattune.optimize._definition`).
"""

from __future__ import annotations

import logging
import os
import socket
import warnings
from pathlib import Path

import optuna
from optuna.trial import TrialState

from seattune.errors import Fault
from seattune.optimize import _definition, _journal, _provenance, _signals
from seattune.optimize._budget import BudgetLock, budget_used, has_room, join
from seattune.optimize._loop import heartbeat_interval, run_trials
from seattune.optimize._progress import progress_bar
from seattune.optimize._records import compact_pulses, record_constraints
# re-exported: the commands, tests and benchmarks open storages through this module
from seattune.optimize._storage import (GRACE_PERIOD_S, HEARTBEAT_INTERVAL_S, open_storage,  # noqa: F401
                                        redact, sole_run, workers_lock)
from seattune.optimize._workers import run_processes
from seattune.optimize.problem import TrialFailed, TuningProblem, base_values
from seattune.optimize.study import StudyDefinition
from seattune.simulation.batch import warnings_unlogged

log = logging.getLogger(__name__)



def default_results_dir(study_file: str | Path) -> Path:
    """Where a study file's results go by default: the ``results`` folder beside the ``studies``
    folder holding it (the project layout: ``studies/x.toml`` -> ``results/``), else the
    ``results`` folder beside the file. It follows the file, not the current directory."""
    folder = Path(study_file).resolve().parent
    return (folder.parent if folder.name == "studies" else folder) / "results"


def default_storage_url(study: StudyDefinition, results_dir: Path | None) -> str:
    results = Path(results_dir) if results_dir is not None else default_results_dir(study.path)
    return str((results / study.name / "journal.log").resolve())


def storage_url_of(study: StudyDefinition, storage: str | None, results_dir: Path | None) -> str:
    """The storage of ``study``: ``--storage`` (a path there is relative to the current
    directory, as any command-line path), else the study file's ``storage`` (a path there is
    relative to the study file), else the journal file under the results folder."""
    if storage:
        return storage if "://" in storage else str(Path(storage).resolve())
    if study.storage:
        if "://" in study.storage:
            return study.storage
        return str((Path(study.path).resolve().parent / study.storage).resolve())
    return default_storage_url(study, results_dir)


def make_sampler(study: StudyDefinition, seed: int):
    """The study's Optuna sampler. Constraints reach the samplers that use them (TPE, NSGA-II/III,
    GP) through ``Trial.set_constraint`` (Optuna >= 5)."""
    opts = dict(study.method_options)
    s = optuna.samplers
    if study.method == "tpe":
        return s.TPESampler(seed=seed, multivariate=opts.pop("multivariate", True), **opts)
    if study.method == "nsga2":
        return s.NSGAIISampler(seed=seed, **opts)
    if study.method == "nsga3":
        return s.NSGAIIISampler(seed=seed, **opts)
    if study.method == "gp":
        return s.GPSampler(seed=seed, **opts)
    if study.method == "cmaes":
        return s.CmaEsSampler(seed=seed, **opts)
    if study.method == "qmc":
        return s.QMCSampler(seed=seed, **opts)
    return s.RandomSampler(seed=seed)


def create_or_load(study: StudyDefinition, storage) -> optuna.Study:
    directions = study.directions
    return optuna.create_study(study_name=study.name, storage=storage, directions=directions,
                               load_if_exists=True)


def fail_stale_trials(ostudy: optuna.Study) -> int:
    """Mark trials left RUNNING (by a killed run) as FAIL. Only for storages without a heartbeat,
    and only while no worker runs (:func:`sole_run`): it cannot tell a live trial from a dead one."""
    n = 0
    for t in ostudy.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        ostudy._storage.set_trial_user_attr(t._trial_id, "error", "left RUNNING by an interrupted run")
        ostudy._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        n += 1
    if n:
        log.warning("marked %d trial(s) left RUNNING by an interrupted run as FAIL", n)
    return n


def paper_design(study: StudyDefinition) -> dict[str, float]:
    """The model defaults of the design variables (for the semiactive seat: the paper's Tables 2-4)."""
    from seattune.optimize.space import design_of

    design = design_of(study.variables, base_values(study))
    for v in study.variables:
        if not v.lower <= design[v.name] <= v.upper:
            log.warning("%s: the paper's design has %s = %.6g, outside the study's bounds [%g, %g]; the gradient "
                        "paths start from the nearest bound", study.path, v.name, design[v.name], v.lower, v.upper)
    return design


def suggest(trial: optuna.Trial, study: StudyDefinition) -> dict[str, float]:
    out = {}
    for v in study.variables:
        if v.kind == "choice":
            out[v.name] = float(trial.suggest_categorical(v.name, list(v.choices)))
        elif v.kind == "int":
            out[v.name] = float(trial.suggest_int(v.name, int(v.lower), int(v.upper), log=v.log))
        else:
            out[v.name] = trial.suggest_float(v.name, v.lower, v.upper, log=v.log)
    return out


def criteria_warnings(ev, most: int = 3) -> list[str]:
    """The distinct criteria warnings of an evaluation's pulses (every scenario's), the first
    ``most`` of them, for the trial's user attribute ``criteria_warnings``."""
    evaluations = [ev, *getattr(ev, "scenarios", {}).values()]
    seen = dict.fromkeys(w for e in evaluations for pe in e.pulses for w in pe.warnings)
    return list(seen)[:most]


def make_objective(study: StudyDefinition, problem: TuningProblem):
    """The Optuna objective of ``study``. Each trial records its constraints
    (:func:`record_constraints`), its per-pulse results compactly (:func:`compact_pulses`), the
    hash of the definition it ran with and the parameters it simulated with (every model
    parameter, the occupant, controller, protocol and model hash: :mod:`seattune.optimize._provenance`)."""
    recorder = _provenance.recorder_for(study)

    def objective(trial: optuna.Trial):
        trial.set_user_attr(_definition.TRIAL_ATTR, study.file_sha256)
        design = suggest(trial, study)
        for key, value in recorder.attrs(trial.study, problem.parameters(design)).items():
            trial.set_user_attr(key, value)
        try:
            with warnings_unlogged():  # recorded on the trial, told once for the study (tune's summary)
                ev = problem.evaluate(design)
        except TrialFailed as exc:
            trial.set_user_attr("error", str(exc))
            raise
        record_constraints(trial, problem.constraint_names, ev.constraints)
        trial.set_user_attr("feasible", ev.feasible)
        for key, value in problem.trial_attrs(ev).items():  # weighted_score, violations
            trial.set_user_attr(key, value)
        trial.set_user_attr("pulses", compact_pulses(ev))
        notes = criteria_warnings(ev)
        if notes:
            trial.set_user_attr("criteria_warnings", notes)
        return ev.values[0] if len(ev.values) == 1 else list(ev.values)

    return objective


def _work(study: StudyDefinition, storage_url: str, total: int | None, timeout_s: float | None,
          heartbeat: tuple, progress: bool, client=None) -> int:
    """One worker: join the study, seed the sampler from the worker's ordinal, run trials."""
    from seattune.optimize._journal_backend import JournalCorrupt, fail_own_trials

    storage = open_storage(storage_url, heartbeat_interval_s=heartbeat[0], grace_period_s=heartbeat[1])
    try:
        return _work_on(study, storage_url, storage, total, timeout_s, progress, client)
    except JournalCorrupt as exc:  # another program wrote to the journal: fail this process's trials, stop
        failed = fail_own_trials(storage, f"the run stopped: {exc.where} is not a journal record")
        note = f" (this run's trial(s) {', '.join(map(str, failed))} recorded as failed)" if failed else ""
        raise JournalCorrupt(exc.path, exc.line, exc.why, note) from None


def _work_on(study, storage_url, storage, total, timeout_s, progress, client) -> int:
    ostudy = create_or_load(study, storage)
    lock = BudgetLock(storage_url, storage, study.name)
    k = join(ostudy, lock)
    ostudy.sampler = make_sampler(study, study.seed + 104729 * k)
    problem = TuningProblem(study, client=client)
    bar = progress_bar(ostudy, total) if progress else None
    try:
        return run_trials(ostudy, make_objective(study, problem), storage=storage, lock=lock, total=total,
                          timeout_s=timeout_s, worker=f"{socket.gethostname()}:{os.getpid()}/{k}",
                          catch=(TrialFailed,), on_trial=None if bar is None else bar.update_from)
    finally:
        if bar is not None:
            bar.close()


def run_study(study: StudyDefinition, *, storage_url: str, n_trials: int | None = None,
              timeout_s: float | None = None, n_jobs: int = 1, progress: bool = True,
              heartbeat_interval_s: int | None = None, grace_period_s: int | None = None,
              client=None, allow_changed_problem: bool = False) -> optuna.Study:
    """Run (or resume) ``study`` until it holds ``n_trials`` trials in total (default: the study
    file's budget), counted over every worker on the storage, or until ``timeout_s`` passes.

    ``n_jobs`` workers: spawned processes, or with a Dask ``client`` threads of this process
    that send each trial's pulses to the cluster. Several such commands (on several machines)
    may run on one PostgreSQL storage at once. A stop signal, a full disk or a lost worker
    raises :class:`~seattune.errors.Fault` after every worker has stopped (completed trials are
    kept; interrupted ones are failed with the reason). The study's storage keeps the study
    definition (:mod:`seattune.optimize._definition`); a changed problem is refused unless
    ``allow_changed_problem``. The returned study's ``budget_was_spent`` says whether this run
    found the budget already spent (nothing to do)."""
    heartbeat = (heartbeat_interval_s, grace_period_s)
    try:
        with sole_run(storage_url), _signals.stop_on_signals():
            repair_journal(storage_url)
            storage = open_storage(storage_url, heartbeat_interval_s=heartbeat_interval_s,
                                   grace_period_s=grace_period_s)
            ostudy = create_or_load(study, storage)
            _definition.record(ostudy, study, allow_changed=allow_changed_problem)
            if heartbeat_interval(storage) is None:
                fail_stale_trials(ostudy)
            total = n_trials if n_trials is not None else study.n_trials
            timeout = timeout_s if timeout_s is not None else study.timeout_s
            _label(ostudy, study)
            lock = BudgetLock(storage_url, storage, study.name)
            with lock.held():
                if not ostudy.get_trials(deepcopy=False) and study.start_from_paper:
                    ostudy.enqueue_trial(paper_design(study), user_attrs={"origin": "paper"})
                room = has_room(ostudy, total)
                left = None if total is None else max(total - budget_used(ostudy.get_trials(deepcopy=False)), 1)
            if not room:
                log.info("study %s already has its %d trials", study.name, total)
            elif client is not None:
                _in_threads(study, storage_url, total, timeout, heartbeat, n_jobs, progress, client)
            elif n_jobs == 1 or left == 1:
                _work(study, storage_url, total, timeout, heartbeat, progress)
            else:
                run_processes(_work, study, storage_url, total, timeout, heartbeat, min(n_jobs, left or n_jobs),
                              progress_bar(ostudy, total) if progress else None)
    except _signals.Interrupted as exc:
        raise Fault(str(study.path), f"{exc}: every worker stopped; completed trials are kept in "
                                     f"{redact(storage_url)}, the interrupted ones recorded as failed; run the "
                                     "same command to resume") from None
    except OSError as exc:
        where = exc.filename or redact(storage_url)
        raise Fault(str(where), f"{exc.strerror or exc}: the run stopped; completed trials are kept; free the "
                                "cause and run the same command to resume") from None
    result = optuna.load_study(study_name=study.name, storage=storage)
    result.budget_was_spent = not room  # for the command's summary (an attribute of this object only)
    return result


def _label(ostudy: optuna.Study, study: StudyDefinition) -> None:
    """Study attributes for the commands and for optuna-dashboard (objective names)."""
    attrs = ostudy.user_attrs
    names = [o.label for o in study.objectives]
    wanted = {"study_file": str(Path(study.path).resolve()), "seed": study.seed, "objectives": names,
              "constraint_names": TuningProblem.constraint_names_of(study)}
    for key, value in wanted.items():
        if attrs.get(key) != value:
            ostudy.set_user_attr(key, value)
    if ostudy.metric_names != names:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            ostudy.set_metric_names(names)


def repair_journal(storage_url: str) -> None:
    """Repair a journal file before a run (we hold it alone): :func:`_journal.repair`."""
    if "://" in storage_url:
        return
    damage, saved = _journal.repair(storage_url)
    if damage:
        log.warning("%s: repaired (a full disk, a crash or another program while writing): %s; the file as it was "
                    "is saved as %s", storage_url, damage.describe(), saved)


def _in_threads(study, storage_url, total, timeout, heartbeat, n_jobs, progress, client) -> None:
    """``n_jobs`` trial loops in this process (each trial's pulses run on the Dask cluster)."""
    if n_jobs == 1:
        _work(study, storage_url, total, timeout, heartbeat, progress, client)
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(n_jobs) as pool:
        for f in [pool.submit(_work, study, storage_url, total, timeout, heartbeat, False, client)
                  for _ in range(n_jobs)]:
            f.result()
