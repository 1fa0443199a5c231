"""The run layer: what ``seattune tune`` and ``seattune export`` do, as calls of the library.

    tune(study, method=...)         -> TuningResult  run or resume a study, then what it holds
    export_trial(study, trial, out) -> Path          a trial as a parameter file with provenance
    export_front(study, out)        -> list[Path]    every feasible non-dominated trial

Shaped like pymoo's ``minimize(problem, algorithm) -> Result``: one call, a result of named
fields (the designs, their objectives, constraints and violation, feasibility, the best design,
the paper's design and the comparison with it, the history, the time). The command line only
parses, calls these and prints.

Option errors are :class:`~seattune.errors.InputError` naming the option as the command line
spells it (``--smoothing`` is the ``smoothing`` argument), the value and what was expected, so
the library and the command line tell a user the same line.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from seattune.errors import InputError

__all__ = ["tune", "TuningResult", "Design", "Comparison", "export_trial", "export_front",
           "choose_trials", "OptionValueError", "METHODS"]

METHODS = ("blackbox", "gradient", "hybrid")
"""``blackbox``: the study's sampler (Optuna); ``gradient``: from the paper's design;
``hybrid``: from the best feasible black-box trial. The gradient is ``gradient_from``
``"differences"`` (trust region on the exact model) or ``"smooth"`` (SLSQP on the smooth model)."""
GRADIENT_FROM = ("differences", "smooth")


class OptionValueError(InputError):
    """A value one option may not take with the study or the other options (``where`` is the
    option); the command line shows it as click shows a bad option value (``Invalid value for
    --backend: ...``), as it always has."""


@dataclass(frozen=True)
class Design:
    """One complete trial: its ``number`` in the study, ``params`` (the design variables as
    sampled), ``objectives`` (in the study's units and directions), ``constraints`` (measured -
    limit, in cm, degrees or capped pulses: <= 0 is met) and ``feasible`` (as the trial recorded it)."""

    number: int
    params: Mapping[str, float]
    objectives: tuple[float, ...]
    constraints: tuple[float, ...]
    feasible: bool


@dataclass(frozen=True)
class Comparison:
    """The best design against the paper's, per objective: ``difference`` = best - paper (the
    objective's unit), ``relative`` = difference / abs(paper) (None where the paper's value is
    0), ``better``: the best beats the paper's in the study's direction."""

    difference: tuple[float, ...]
    relative: tuple[float | None, ...]
    better: bool


@dataclass(frozen=True, eq=False)
class TuningResult:
    """What a study holds after a run: every complete trial, in trial-number order (row i of each
    array is trial ``trials[i]``), the trials of earlier runs of a resumed study included.

    >>> import tempfile, pathlib
    >>> from seattune.optimize import tune
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "doc.toml").write_text(DOCTEST_STUDY)
    >>> result = tune(folder / "doc.toml", results_dir=folder, progress=False)
    >>> result.study_name, result.method, result.objective_names, result.constraint_names
    ('doc', 'blackbox', ('weighted_score_points',), ('seatpan_stroke_cm', 'seatback_rotation_deg'))
    >>> result.objectives.shape, result.constraints.shape, result.trials.tolist()
    ((2, 1), (2, 2), [0, 1])
    >>> result.paper.number, bool(result.feasible.all())
    (0, True)
    >>> bool(result.history[-1] == result.best.objectives[0] == result.objectives.max())
    True
    """

    study_name: str
    method: str | None
    """``blackbox``, ``gradient`` or ``hybrid`` (:data:`METHODS`)."""
    storage_url: str
    """where the study is kept (a password in the URL replaced by ``***``)."""
    objective_names: tuple[str, ...]
    directions: tuple[str, ...]
    """``minimize`` or ``maximize``, one per objective."""
    constraint_names: tuple[str, ...]
    trials: np.ndarray
    """(n,) the trial numbers."""
    params: tuple[Mapping[str, float], ...]
    """the design variables of each trial, as sampled (``trial.params``)."""
    objectives: np.ndarray
    """(n, m) the objective values as recorded (the study's units; not negated for maximising)."""
    constraints: np.ndarray
    """(n, k) measured - limit per constraint (<= 0 is met); NaN where a trial recorded none."""
    violation: np.ndarray
    """(n,) the sum of the positive constraint values (0 where all are met), as the gradient
    paths compare designs (:func:`seattune.optimize.gradient.excess`)."""
    feasible: np.ndarray
    """(n,) bool, as each trial recorded it."""
    best: Design | None
    """the best feasible trial (single objective: :func:`seattune.optimize.report.best_feasible`);
    None when none is feasible or the study has several objectives."""
    paper: Design | None
    """the trial of the paper's design (``origin = "paper"``), or None."""
    versus_paper: Comparison | None
    """``best`` against ``paper``, where both are there."""
    history: np.ndarray | None
    """(n,) single objective: the best feasible objective value among trials up to each one
    (NaN before the first feasible); its last value is ``best``'s. None for several objectives."""
    elapsed_s: float
    """wall-clock seconds of the call."""
    definition: object = field(repr=False)
    """the :class:`~seattune.optimize.study.StudyDefinition` (None where not known)."""
    optuna_study: object = field(repr=False)
    """the ``optuna.Study``, for anything not summarised here."""
    gradient_trial: object = field(default=None, repr=False)
    """gradient and hybrid runs: the trial they return (the last accepted point)."""
    budget_was_spent: bool = False
    """black-box runs: the study already had its trials (nothing ran)."""


def tune(study, *, method: str = "blackbox", gradient_from: str | None = None,
         smoothing: str | Sequence[float] | None = None, iterations: int | None = None, jit: bool | None = None,
         solver: str | None = None,
         storage: str | None = None, results_dir: str | Path | None = None, n_trials: int | None = None,
         timeout_s: float | None = None, n_jobs: int = 1, seed: int | None = None, backend: str = "processes",
         scheduler: str | None = None, heartbeat_interval_s: int | None = None, grace_period_s: int | None = None,
         allow_changed_problem: bool = False, progress: bool = True,
         echo: Callable[[str], None] = print) -> TuningResult:
    """Run or resume ``study`` (a :class:`~seattune.optimize.study.StudyDefinition` or a study
    file) and return what it then holds, as ``seattune tune`` does.

    ``method``: :data:`METHODS`. The gradient options ``gradient_from`` (``differences``, the
    default, or ``smooth``), ``smoothing`` (smooth: the continuation schedule, positive eps as
    numbers or ``"0.3,0.1"``; default 0.1), ``iterations`` (default 20), ``jit`` (smooth:
    compile the reverse-mode step; default True) and ``solver`` (smooth: ``slsqp``, the default,
    or ``ipopt``) are refused for a black-box run, never ignored.
    ``storage``: an Optuna storage URL or journal file (default: the study's, else
    ``<results_dir>/<name>/journal.log``). ``n_trials``: the study's total (default: its
    budget); ``timeout_s``: stop starting trials (or gradient levels) past it. ``seed`` replaces
    the study's sampler seed. ``backend="dask"`` with ``scheduler`` sends trials to a Dask
    cluster; ``heartbeat_interval_s``/``grace_period_s``: PostgreSQL/MySQL storages only.
    ``echo`` prints the gradient paths' iterations. Raises :class:`~seattune.errors.InputError`
    for a bad option and :class:`~seattune.errors.Fault` where a run is stopped (what completed
    is kept).

    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "doc.toml").write_text(DOCTEST_STUDY)
    >>> r = tune(folder / "doc.toml", results_dir=folder, progress=False)
    >>> len(r.trials), r.best.number in r.trials, r.elapsed_s > 0
    (2, True, True)
    >>> tune(folder / "doc.toml", results_dir=folder, smoothing="0.1")
    Traceback (most recent call last):
    ...
    seattune.errors.InputError: --smoothing: applies to the gradient paths only: add --gradient or --hybrid
    """
    from seattune.optimize._runner import storage_url_of
    from seattune.optimize.study import load_study

    started = time.perf_counter()
    where = str(study) if isinstance(study, (str, Path)) else str(study.path)
    definition = load_study(study) if isinstance(study, (str, Path)) else study
    if seed is not None:
        definition = replace(definition, seed=seed)
    url = storage_url_of(definition, storage, Path(results_dir) if results_dir is not None else None)
    if method not in METHODS:
        raise InputError("method", f"{method!r}: expected one of {', '.join(map(repr, METHODS))}")
    gradient = method != "blackbox"
    check_distributed_options(url, backend, scheduler, heartbeat_interval_s, grace_period_s, gradient)
    if backend == "dask" and definition.faults is not None:
        raise OptionValueError("--backend", "a study with [faults] runs on this machine's processes (--n-jobs), "
                                            "not on Dask")
    if not gradient:
        for option, value in (("--gradient-from", gradient_from), ("--smoothing", smoothing),
                              ("--iterations", iterations), ("--jit/--no-jit", jit), ("--solver", solver)):
            if value is not None:
                raise InputError(option, "applies to the gradient paths only: add --gradient or --hybrid")
        ostudy, spent = _run_blackbox(definition, url, n_trials, timeout_s, n_jobs, backend, scheduler,
                                      heartbeat_interval_s, grace_period_s, progress, allow_changed_problem)
        trial = None
    else:
        schedule = check_gradient_options(definition, gradient_from or "differences", smoothing, solver)
        ostudy, trial = _run_gradient(definition, url, where, method == "hybrid", gradient_from or "differences",
                                      schedule, 20 if iterations is None else iterations,
                                      True if jit is None else jit, n_jobs, timeout_s, allow_changed_problem, echo,
                                      solver or "slsqp")
        spent = False
    _record_paper_design(ostudy, definition)
    return _result(ostudy, definition, method, url, time.perf_counter() - started, trial, spent)


def check_distributed_options(url: str, backend: str, scheduler: str | None, heartbeat_s: int | None,
                              grace_s: int | None, gradient: bool) -> None:
    """The storage and cluster options together: a scheduler only with the Dask backend (and
    that backend only with one, for black-box runs), heartbeats only on PostgreSQL/MySQL, a grace
    period longer than the heartbeat interval."""
    from seattune.optimize._cluster import check_address

    if backend not in ("processes", "dask"):
        raise InputError("--backend", f"{backend!r}: expected 'processes' or 'dask'")
    if scheduler is not None and backend != "dask":
        raise InputError("--scheduler", f"{scheduler!r} is given but --backend is {backend!r}: add --backend dask")
    if backend == "dask":
        if scheduler is None:
            raise InputError("--backend", "dask needs --scheduler tcp://HOST:PORT (the address `dask scheduler` prints)")
        check_address(scheduler)
        if gradient:
            raise InputError("--backend", "dask runs black-box trials; --gradient/--hybrid run in this process")
    heartbeat_storage = url.startswith(("postgresql", "mysql"))
    for option, value in (("--heartbeat-interval", heartbeat_s), ("--grace-period", grace_s)):
        if value is not None and not heartbeat_storage:
            raise InputError(option, f"{value}: only PostgreSQL and MySQL storages have a heartbeat, not "
                                     f"{url.split('://')[0] if '://' in url else 'a journal file'} (there a run fails "
                                     "the trials left RUNNING by a killed run when it starts)")
    if heartbeat_s is not None or grace_s is not None:
        from seattune.optimize._runner import GRACE_PERIOD_S, HEARTBEAT_INTERVAL_S

        beat, grace = heartbeat_s or HEARTBEAT_INTERVAL_S, grace_s or GRACE_PERIOD_S
        if grace <= beat:
            raise InputError("--grace-period", f"{grace} s: expected more than the heartbeat interval ({beat} s), "
                                               "else live trials look stale")


def check_gradient_options(definition, gradient_from: str, smoothing, solver: str | None = None) -> list[float]:
    """The smoothing schedule of a gradient run; the smooth gradient runs the nominal m50 model
    only, and only it has smoothing levels and a choice of solver."""
    from seattune.optimize.gradient import DEFAULT_SCHEDULE, SOLVERS

    if gradient_from not in GRADIENT_FROM:
        raise InputError("--gradient-from", f"{gradient_from!r}: expected 'differences' or 'smooth'")
    if gradient_from == "smooth" and definition.occupants != ("m50",):
        raise OptionValueError("--gradient-from", "the smooth gradient runs the m50 occupant only; the study's "
                                                  "[study] occupant is another (use --gradient-from differences)")
    if gradient_from == "smooth" and definition.faults is not None:
        raise OptionValueError("--gradient-from", "the smooth gradient runs the nominal model only; the study has "
                                                  "[faults] (use --gradient-from differences)")
    if gradient_from == "differences" and smoothing is not None:
        raise InputError("--smoothing", f"{smoothing!r}: only --gradient-from smooth has smoothing levels")
    if solver is not None and gradient_from == "differences":
        raise InputError("--solver", f"{solver!r}: only --gradient-from smooth has a choice of solver (the "
                                     "differences path is a trust region)")
    if solver is not None and solver not in SOLVERS:
        raise InputError("--solver", f"{solver!r}: expected one of {', '.join(SOLVERS)}")
    try:
        if smoothing is None:
            return list(DEFAULT_SCHEDULE)
        schedule = [float(x) for x in (smoothing.split(",") if isinstance(smoothing, str) else smoothing)]
        assert schedule and all(x > 0 for x in schedule)
        return schedule
    except (ValueError, TypeError, AssertionError):
        raise InputError("--smoothing", f"{smoothing!r}: expected positive numbers like 0.3,0.1,0.03") from None


def _run_blackbox(definition, url, n_trials, timeout_s, n_jobs, backend, scheduler, heartbeat_s, grace_s,
                  progress, allow_changed_problem):
    from seattune.optimize._runner import run_study

    options = dict(storage_url=url, n_trials=n_trials, timeout_s=timeout_s, n_jobs=n_jobs,
                   heartbeat_interval_s=heartbeat_s, grace_period_s=grace_s, progress=progress,
                   allow_changed_problem=allow_changed_problem)
    if backend != "dask":
        ostudy = run_study(definition, **options)
        return ostudy, bool(getattr(ostudy, "budget_was_spent", False))
    from seattune.optimize._cluster import connect

    client = connect(scheduler)
    try:
        return run_study(definition, client=client, **options), False
    finally:
        client.close()


def _run_gradient(definition, url, where, hybrid, gradient_from, schedule, iterations, jit, n_jobs, timeout_s,
                  allow_changed_problem, echo, solver="slsqp"):
    import optuna

    from seattune.errors import Fault
    from seattune.optimize._runner import open_storage
    from seattune.optimize.gradient import run_gradient
    from seattune.optimize.trust_region import run_trust_region

    try:
        if gradient_from == "differences":
            trial = run_trust_region(definition, storage_url=url, hybrid=hybrid, n_jobs=n_jobs,
                                     max_iterations=iterations, timeout_s=timeout_s,
                                     allow_changed_problem=allow_changed_problem, echo=echo)
        else:
            trial = run_gradient(definition, storage_url=url, hybrid=hybrid, schedule=schedule,
                                 max_iterations=iterations, jit=jit, timeout_s=timeout_s, solver=solver,
                                 allow_changed_problem=allow_changed_problem, echo=echo)
    except (Fault, InputError):  # already one line naming where
        raise
    except ValueError as exc:
        raise InputError(where, str(exc)) from None
    ostudy = optuna.load_study(study_name=definition.name, storage=url if "://" in url else open_storage(url))
    return ostudy, trial


def _record_paper_design(ostudy, definition) -> None:
    """The paper's design's feasibility as a study user attribute (``paper_design``), where
    optuna-dashboard and ``optuna.load_study(...).user_attrs`` show it beside the trials."""
    from seattune.optimize.report import feasibility_text, paper_trial

    paper = paper_trial(ostudy.get_trials(deepcopy=False))
    if paper is not None:
        ostudy.set_user_attr("paper_design", f"trial {paper.number}: {feasibility_text(definition, paper)}")


def _result(ostudy, definition, method, url, elapsed_s, trial, spent) -> TuningResult:
    import optuna

    from seattune.optimize._runner import redact
    from seattune.optimize.gradient import excess
    from seattune.optimize.problem import constraint_names
    from seattune.optimize.report import best_feasible, constraint_values, paper_trial

    complete = sorted(ostudy.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)),
                      key=lambda t: t.number)
    names = tuple(ostudy.user_attrs.get("objectives") or [f"objective_{i}" for i in range(len(ostudy.directions))])
    directions = tuple(d.name.lower() for d in ostudy.directions)
    c_names = tuple(constraint_names(definition.constraints)) if definition is not None else ()

    def design(t) -> Design:
        values = constraint_values(definition, t) or []
        g = tuple(float(v) for v in values) if len(values) == len(c_names) else (float("nan"),) * len(c_names)
        return Design(t.number, dict(t.params), tuple(float(v) for v in t.values), g, bool(t.user_attrs.get("feasible")))

    rows = [design(t) for t in complete]
    G = np.array([r.constraints for r in rows], dtype=float).reshape(len(rows), len(c_names))
    best = best_feasible(ostudy)
    best = design(best) if best is not None else None
    paper = paper_trial(complete)
    paper = design(paper) if paper is not None else None
    return TuningResult(
        study_name=ostudy.study_name, method=method, storage_url=redact(url), objective_names=names, directions=directions,
        constraint_names=c_names, trials=np.array([r.number for r in rows], dtype=int),
        params=tuple(r.params for r in rows),
        objectives=np.array([r.objectives for r in rows], dtype=float).reshape(len(rows), len(names)),
        constraints=G, violation=np.array([excess(np.nan_to_num(g)) for g in G], dtype=float),
        feasible=np.array([r.feasible for r in rows], dtype=bool), best=best, paper=paper,
        versus_paper=_compare(best, paper, directions), history=_history(rows, directions), elapsed_s=elapsed_s,
        definition=definition, optuna_study=ostudy, gradient_trial=trial, budget_was_spent=spent)


def _compare(best: Design | None, paper: Design | None, directions) -> Comparison | None:
    if best is None or paper is None:
        return None
    difference = tuple(b - p for b, p in zip(best.objectives, paper.objectives))
    sign = 1 if directions[0] == "maximize" else -1
    return Comparison(difference, tuple(d / abs(p) if p else None for d, p in zip(difference, paper.objectives)),
                      sign * difference[0] > 0)


def _history(rows: Sequence[Design], directions) -> np.ndarray | None:
    if len(directions) != 1:
        return None
    pick = max if directions[0] == "maximize" else min
    out, so_far = [], None
    for r in rows:
        if r.feasible:
            so_far = r.objectives[0] if so_far is None else pick(so_far, r.objectives[0])
        out.append(np.nan if so_far is None else so_far)
    return np.array(out, dtype=float)


def choose_trials(ostudy, which: str | int) -> list:
    """The trials ``which`` names: ``"best"`` (the best feasible trial of a single-objective
    study, :func:`seattune.optimize.report.best_feasible`), ``"pareto"`` (the feasible
    non-dominated trials) or a trial number (a complete trial)."""
    from seattune.optimize._store import feasible_complete
    from seattune.optimize.pareto import feasible_front
    from seattune.optimize.report import best_feasible

    which = str(which)
    if which in ("best", "pareto") and not feasible_complete(ostudy):
        raise InputError("--trial", f"study {ostudy.study_name} has no feasible complete trial")
    if which == "best":
        if len(ostudy.directions) > 1:
            raise InputError("--trial", "'best' needs a single-objective study: use 'pareto' or a number")
        return [best_feasible(ostudy)]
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


def export_trials(study: str, which: str | int, out: str | Path, *, storage: str | None = None,
                  results_dir: str | Path | None = None) -> list[Path]:
    """Write the trials ``which`` names (:func:`choose_trials`) of ``study`` (a study file or
    name) as parameter files: ``out`` for one trial, ``<out stem>_<number><suffix>`` each for
    ``"pareto"``; the files written. Each file's study definition is the one its trial ran with
    (kept in the storage), its parameters and results the ones the trial stored
    (:func:`seattune.optimize.export.write_trial`)."""
    from seattune.optimize import _definition
    from seattune.optimize._store import open_study
    from seattune.optimize.export import check_format, write_trial

    out = Path(out)
    check_format(out)
    ostudy, definition = open_study(str(study), storage=storage,
                                    results_dir=Path(results_dir) if results_dir is not None else None)
    chosen = choose_trials(ostudy, which)
    written = []
    for t in chosen:
        trial_definition = _definition.definition_of(ostudy, t) or definition
        if trial_definition is None:
            raise InputError(str(study), "the study keeps no definition and its study file is not found; give "
                                         "the study file")
        path = out if len(chosen) == 1 and str(which) != "pareto" else out.with_name(f"{out.stem}_{t.number}{out.suffix}")
        write_trial(path, ostudy, t, trial_definition)
        written.append(path)
    return written


def export_trial(study: str, trial: str | int = "best", *, out: str | Path, storage: str | None = None,
                 results_dir: str | Path | None = None) -> Path:
    """Write one trial of ``study`` (a study file or name): ``"best"`` or a trial number, as the
    parameter file ``out`` (.toml or .json), with provenance; ``seattune export --trial``.

    >>> import tempfile, pathlib, tomllib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "doc.toml").write_text(DOCTEST_STUDY)
    >>> r = tune(folder / "doc.toml", results_dir=folder, progress=False)
    >>> path = export_trial(folder / "doc.toml", "best", out=folder / "best.toml", results_dir=folder)
    >>> doc = tomllib.loads(path.read_text())
    >>> doc["provenance"]["trial"] == r.best.number, doc["objectives"]["weighted_score_points"] == r.best.objectives[0]
    (True, True)
    """
    if str(trial) == "pareto":
        raise InputError("--trial", "'pareto' names several trials: use export_front")
    return export_trials(study, trial, out, storage=storage, results_dir=results_dir)[0]


def export_front(study: str, *, out: str | Path, storage: str | None = None,
                 results_dir: str | Path | None = None) -> list[Path]:
    """Write every feasible non-dominated trial of ``study`` as ``<out stem>_<number><suffix>``."""
    return export_trials(study, "pareto", out, storage=storage, results_dir=results_dir)


DOCTEST_STUDY = """
[study]
name = "doc"
seat = "semiactive"
seed = 3

[method]
name = "random"

[budget]
n_trials = 2

[pulses]
set = "SN16"

[constraints]
no_capping = false
max_seatpan_stroke_cm = 100.0

[[objectives]]
kind = "score"

[[parameters]]
name = "control.Kv"
lower = 100.0
upper = 400.0
log = true
"""
"""The study of this module's examples: two random trials (the paper's design, one sampled)
of the semiactive seat on SN16, a loose stroke limit."""
