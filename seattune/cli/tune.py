"""``seattune tune`` and ``seattune status``."""

from __future__ import annotations

from pathlib import Path

import click

from seattune.cli._common import FiniteFloat, check_storage

RESULTS = click.option("--results", "results_dir", type=click.Path(file_okay=False, path_type=Path),
                       default=None,
                       help="Results folder; the default storage is <results>/<study>/journal.log. Default: the "
                            "'results' folder beside the study file's 'studies' folder (or beside the study "
                            "file), so the study is found from any directory; for a study name: ./results.")
STORAGE = click.option("--storage", default=None, callback=check_storage,
                       help="Optuna storage URL (postgresql://user:pw@host/db) or journal file path; "
                            "default: the study file's, else the journal file under --results.")


@click.command("tune")
@click.argument("study_file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@STORAGE
@click.option("--n-trials", type=click.IntRange(min=1), default=None,
              help="Total number of trials the study should have (overrides the study file).")
@click.option("--seed", type=click.IntRange(min=0, max=2**31 - 1), default=None,
              help="Sampler seed instead of the study file's [study] seed (worker k seeds with seed + 104729 k); "
                   "a changed seed is not a changed problem, so a study resumes under another seed.")
@click.option("--timeout", "timeout_s", type=FiniteFloat(min=1.0), default=None,
              help="Stop starting trials after this many seconds.")
@click.option("--n-jobs", type=click.IntRange(min=1), default=1, show_default=True,
              help="Workers of this command: processes (each compiles or loads the model once), or with "
                   "--backend dask trials in flight at once.")
@click.option("--backend", type=click.Choice(["processes", "dask"]), default="processes", show_default=True,
              help="Where trials are evaluated: local worker processes, or the workers of a Dask cluster "
                   "(each trial's pulses run there; needs --scheduler).")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="Address of the Dask scheduler (with --backend dask).")
@click.option("--heartbeat-interval", "heartbeat_s", type=click.IntRange(min=1), default=None,
              help="PostgreSQL/MySQL storages: seconds between a running trial's heartbeats [default: 10].")
@click.option("--grace-period", "grace_s", type=click.IntRange(min=1), default=None,
              help="PostgreSQL/MySQL storages: a running trial without a heartbeat for this many seconds is "
                   "failed and retried once by the next worker [default: 30].")
@click.option("--gradient", is_flag=True,
              help="Gradient-based tuning from the model defaults (the paper's design); every exact "
                   "evaluation is added to the study.")
@click.option("--hybrid", is_flag=True, help="Like --gradient, starting from the best feasible black-box trial.")
@click.option("--gradient-from", "gradient_from", type=click.Choice(["differences", "smooth"]),
              default="differences", show_default=True,
              help="differences: trust region on the exact model, gradients by central differences "
                   "(--n-jobs processes); smooth: SLSQP on the smooth model's AD gradient per smoothing level "
                   "(on the shipped studies that gradient does not point where the exact objective goes).")
@click.option("--smoothing", default=None,
              help="--gradient-from smooth: smoothing continuation schedule (comma-separated eps) [default: 0.01].")
@click.option("--iterations", type=click.IntRange(min=1), default=20, show_default=True,
              help="Trust-region iterations, or SLSQP iterations per smoothing level.")
@click.option("--jit/--no-jit", default=True, show_default=True,
              help="--gradient-from smooth: compile the reverse-mode step (minutes once; faster evaluations).")
@click.option("--allow-changed-problem", is_flag=True,
              help="Resume a study although the study file now defines another problem (seat, pulses, "
                   "objectives, constraints, fixed values, design variables) than the study was created with.")
@RESULTS
@click.pass_context
def tune(ctx, study_file, storage, n_trials, seed, timeout_s, n_jobs, backend, scheduler, heartbeat_s, grace_s, gradient,
         hybrid, gradient_from, smoothing, iterations, jit, allow_changed_problem, results_dir):
    """Run or resume a tuning study (running it again continues where it stopped).

    Several commands, on one machine or several, may run on one PostgreSQL storage at once:
    together they run the study's trials exactly once each."""
    from seattune.errors import Fault, InputError
    from seattune.optimize._runner import redact, run_study, storage_url_of
    from seattune.optimize.study import load_study

    study = load_study(study_file)
    if seed is not None:
        import dataclasses

        study = dataclasses.replace(study, seed=seed)
    url = storage_url_of(study, storage, results_dir)
    progress = not ctx.find_root().params.get("quiet")
    _check_distributed_options(url, backend, scheduler, heartbeat_s, grace_s, gradient or hybrid)
    if backend == "dask" and study.faults is not None:
        raise click.BadParameter("a study with [faults] runs on this machine's processes (--n-jobs), not on Dask",
                                 param_hint="--backend")
    _check_gradient_options(ctx, gradient, hybrid)
    if gradient or hybrid:
        if gradient_from == "smooth" and study.occupants != ("m50",):
            raise click.BadParameter("the smooth gradient runs the m50 occupant only; the study's [study] occupant "
                                     "is another (use --gradient-from differences)", param_hint="--gradient-from")
        if gradient_from == "smooth" and study.faults is not None:
            raise click.BadParameter("the smooth gradient runs the nominal model only; the study has [faults] "
                                     "(use --gradient-from differences)", param_hint="--gradient-from")
        import optuna

        from seattune.optimize.gradient import DEFAULT_SCHEDULE, run_gradient
        from seattune.optimize.trust_region import run_trust_region

        if gradient_from == "differences" and smoothing is not None:
            raise InputError("--smoothing", f"{smoothing!r}: only --gradient-from smooth has smoothing levels")
        try:
            schedule = list(DEFAULT_SCHEDULE) if smoothing is None else [float(x) for x in smoothing.split(",")]
            assert schedule and all(x > 0 for x in schedule)
        except (ValueError, AssertionError):
            raise InputError("--smoothing", f"{smoothing!r}: expected positive numbers like 0.3,0.1,0.03") from None
        try:
            if gradient_from == "differences":
                trial = run_trust_region(study, storage_url=url, hybrid=hybrid, n_jobs=n_jobs, max_iterations=iterations,
                                         timeout_s=timeout_s, allow_changed_problem=allow_changed_problem,
                                         echo=click.echo)
            else:
                trial = run_gradient(study, storage_url=url, hybrid=hybrid, schedule=schedule,
                                     max_iterations=iterations, jit=jit, timeout_s=timeout_s,
                                     allow_changed_problem=allow_changed_problem, echo=click.echo)
        except (Fault, InputError):  # each names its file or key already
            raise
        except ValueError as exc:
            raise InputError(str(study_file), str(exc)) from None
        click.echo(f"gradient-based result added as trial {trial.number} (start: {trial.user_attrs['start']}): "
                   f"values {trial.values}, feasible {trial.user_attrs['feasible']}")
        ostudy = optuna.load_study(study_name=study.name, storage=url if "://" in url else _journal(url))
    elif backend == "dask":
        from seattune.optimize._cluster import connect

        client = connect(scheduler)
        try:
            ostudy = run_study(study, storage_url=url, n_trials=n_trials, timeout_s=timeout_s, n_jobs=n_jobs,
                               heartbeat_interval_s=heartbeat_s, grace_period_s=grace_s, client=client,
                               progress=progress, allow_changed_problem=allow_changed_problem)
        finally:
            client.close()
    else:
        ostudy = run_study(study, storage_url=url, n_trials=n_trials, timeout_s=timeout_s, n_jobs=n_jobs,
                           heartbeat_interval_s=heartbeat_s, grace_period_s=grace_s, progress=progress,
                           allow_changed_problem=allow_changed_problem)
        if getattr(ostudy, "budget_was_spent", False):
            total = n_trials if n_trials is not None else study.n_trials
            click.echo(f"nothing to run: study {study.name} already has its {total} trials"
                       + (" (--timeout has nothing to limit)" if timeout_s is not None else "")
                       + "; raise --n-trials to run more")
    click.echo(_summary(ostudy, study))
    _record_paper_design(ostudy, study)
    click.echo(f"storage: {redact(url)}")


def _record_paper_design(ostudy, study) -> None:
    """The paper's design's feasibility as a study user attribute (``paper_design``), where
    optuna-dashboard and ``optuna.load_study(...).user_attrs`` show it beside the trials."""
    from seattune.optimize.report import feasibility_text, paper_trial

    paper = paper_trial(ostudy.get_trials(deepcopy=False))
    if paper is not None:
        ostudy.set_user_attr("paper_design", f"trial {paper.number}: {feasibility_text(study, paper)}")


def _check_gradient_options(ctx, gradient, hybrid) -> None:
    """Gradient options only with --gradient or --hybrid (never silently ignored), and one of the two."""
    from click.core import ParameterSource

    from seattune.errors import InputError

    if gradient and hybrid:
        raise InputError("--gradient", "given with --hybrid: choose one (--hybrid starts from the best black-box trial)")
    if not (gradient or hybrid):
        for name, option in (("gradient_from", "--gradient-from"), ("smoothing", "--smoothing"),
                             ("iterations", "--iterations"), ("jit", "--jit/--no-jit")):
            if ctx.get_parameter_source(name) == ParameterSource.COMMANDLINE:
                raise InputError(option, "applies to the gradient paths only: add --gradient or --hybrid")


def _check_distributed_options(url, backend, scheduler, heartbeat_s, grace_s, gradient) -> None:
    from seattune.errors import InputError
    from seattune.optimize._cluster import check_address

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


def _journal(url):
    from seattune.optimize._runner import open_storage

    return open_storage(url)


@click.command("status")
@click.argument("study")
@STORAGE
@RESULTS
def status(study, storage, results_dir):
    """Summarise a study (a study file or a study name): trials by state, best feasible trials."""
    from seattune.optimize._store import open_study

    ostudy, definition = open_study(study, storage=storage, results_dir=results_dir)
    click.echo(_summary(ostudy, definition))


def _summary(ostudy, definition) -> str:
    import collections

    from seattune.optimize._store import feasible_complete

    trials = ostudy.get_trials(deepcopy=False)
    states = collections.Counter(t.state.name for t in trials)
    names = ostudy.user_attrs.get("objectives") or [f"objective_{i}" for i in range(len(ostudy.directions))]
    lines = [f"study {ostudy.study_name}: {len(trials)} trials ("
             + ", ".join(f"{k.lower()} {v}" for k, v in sorted(states.items())) + ")"]
    feas = feasible_complete(ostudy)
    lines.append(f"feasible complete trials: {len(feas)}")
    from seattune.optimize.report import summary_lines

    lines += summary_lines(ostudy, definition)
    if feas and len(ostudy.directions) > 1:
        from seattune.optimize.pareto import feasible_front

        front = feasible_front(ostudy)
        lines.append(f"Pareto set: {len(front)} trials: " + ", ".join(str(t.number) for t in front))
    lines += _warning_lines(trials, definition)
    failed = [t for t in trials if t.state.name == "FAIL"][:5]
    for t in failed:
        lines.append(f"failed trial {t.number}: {_fail_reason(t, trials)}")
    return "\n".join(lines)


def _warning_lines(trials, definition) -> list[str]:
    """The criteria warnings of the study's trials, told once (each trial keeps its own in the
    user attribute ``criteria_warnings``); where the record was too short, how to lengthen it."""
    warned = [t for t in trials if t.user_attrs.get("criteria_warnings")]
    if not warned:
        return []
    first = warned[0]
    lines = [f"criteria warnings in {len(warned)} of {len(trials)} trials (each trial's are its user attribute "
             f"criteria_warnings); first, trial {first.number}: {first.user_attrs['criteria_warnings'][0]}"]
    if any("no rebound peak" in w for t in warned for w in t.user_attrs["criteria_warnings"]):
        now = f"{definition.duration_s:g} s" if definition is not None else "0.4 s"
        where = f" in {definition.path}" if definition is not None else ""
        lines.append(f"  to simulate longer, set [study] duration_s (now {now}){where}, e.g. duration_s = 0.6: a "
                     "changed problem, so under a new study name (or resume with --allow-changed-problem)")
    return lines


def _fail_reason(trial, trials) -> str:
    """Why ``trial`` failed: its ``error`` attribute (seattune records one for every failure it
    makes), else it was failed by another process's heartbeat check (PostgreSQL, MySQL: Optuna
    records no reason), which names its retry where there is one."""
    reason = trial.user_attrs.get("error") or trial.system_attrs.get("fail_reason")
    if reason:
        return reason
    retry = next((t.number for t in trials if (t.system_attrs.get("retry_history") or [None])[-1] == trial.number),
                 None)
    return ("no heartbeat within the grace period: its worker was lost (failed by the heartbeat check"
            + (f"; retried as trial {retry})" if retry is not None else ")"))


@click.command("repair-journal")
@click.argument("journal", type=click.Path(exists=True, dir_okay=False, path_type=Path))
def repair_journal(journal):
    """Repair a study's journal file: drop cut-off records, foreign lines and copied blocks,
    rebuild lost creation records, fail the trials left RUNNING (docs/faults.md). Every complete
    trial whose records survive is kept; the file as it was is kept beside it. A file that is not
    an Optuna journal is refused and left as it is. Run it while no `seattune tune` runs on it."""
    from seattune.optimize._journal import read_journal, repair
    from seattune.optimize._runner import fail_stale_trials, open_storage, sole_run

    path = journal.resolve()
    read_journal(path)  # refuses a device, a pipe or an oversized file before any lock file is made beside it
    with sole_run(str(path), keep_lock_files=False):
        damage, saved = repair(path)
        left = 0
        if not damage:  # a healthy journal: only the trials a killed run left RUNNING
            import optuna

            storage = open_storage(str(path), heartbeat=False)
            for s in storage.get_all_studies():
                left += fail_stale_trials(optuna.load_study(study_name=s.study_name, storage=storage))
    if damage:
        click.echo(f"{journal}: {damage.describe()}; the file as it was: {saved}")
    else:
        click.echo(f"{journal}: no cut-off, foreign or copied record; nothing to repair"
                   + (f"; marked {left} trial(s) left RUNNING by an interrupted run FAIL" if left else ""))
