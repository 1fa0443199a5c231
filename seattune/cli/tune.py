"""``seattune tune`` and ``seattune status``."""

from __future__ import annotations

from pathlib import Path

import click

from seattune.cli._common import FiniteFloat, check_output_dir, check_storage

RESULTS = click.option("--results", "results_dir", type=click.Path(file_okay=False, path_type=Path), callback=check_output_dir,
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
                   "(--n-jobs processes); smooth: SLSQP or IPOPT (--solver) on the smooth model's AD gradient "
                   "per smoothing level, each level's result checked on the exact model.")
@click.option("--smoothing", default=None,
              help="--gradient-from smooth: smoothing continuation schedule (comma-separated eps) [default: 0.1].")
@click.option("--iterations", type=click.IntRange(min=1), default=20, show_default=True,
              help="Trust-region iterations, or SLSQP/IPOPT iterations per smoothing level.")
@click.option("--solver", type=click.Choice(["slsqp", "ipopt"]), default=None,
              help="--gradient-from smooth: the solver of each smoothing level, scipy's SLSQP or IPOPT "
                   "(CasADi nlpsol, limited-memory Hessian) [default: slsqp].")
@click.option("--jit/--no-jit", default=True, show_default=True,
              help="--gradient-from smooth: compile the reverse-mode step (minutes once; faster evaluations).")
@click.option("--allow-changed-problem", is_flag=True,
              help="Resume a study although the study file now defines another problem (seat, pulses, "
                   "objectives, constraints, fixed values, design variables) than the study was created with.")
@RESULTS
@click.pass_context
def tune(ctx, study_file, storage, n_trials, seed, timeout_s, n_jobs, backend, scheduler, heartbeat_s, grace_s, gradient,
         hybrid, gradient_from, smoothing, iterations, solver, jit, allow_changed_problem, results_dir):
    """Run or resume a tuning study (running it again continues where it stopped).

    Several commands, on one machine or several, may run on one PostgreSQL storage at once:
    together they run the study's trials exactly once each."""
    from click.core import ParameterSource

    from seattune.errors import InputError
    from seattune.optimize.api import OptionValueError, tune as run
    from seattune.optimize.report import status_text

    if gradient and hybrid:
        raise InputError("--gradient", "given with --hybrid: choose one (--hybrid starts from the best black-box trial)")
    given = {n: ctx.params[n] if ctx.get_parameter_source(n) == ParameterSource.COMMANDLINE else None
             for n in ("gradient_from", "iterations", "jit", "solver")}
    try:
        result = run(study_file, method="hybrid" if hybrid else "gradient" if gradient else "blackbox",
                     smoothing=smoothing, **given, storage=storage, results_dir=results_dir, n_trials=n_trials,
                     timeout_s=timeout_s, n_jobs=n_jobs, seed=seed, backend=backend, scheduler=scheduler,
                     heartbeat_interval_s=heartbeat_s, grace_period_s=grace_s, echo=click.echo,
                     allow_changed_problem=allow_changed_problem, progress=not ctx.find_root().params.get("quiet"))
    except OptionValueError as exc:
        raise click.BadParameter(exc.problem, param_hint=exc.where) from None
    trial = result.gradient_trial
    if trial is not None:
        click.echo(f"gradient-based result added as trial {trial.number} (start: {trial.user_attrs['start']}): "
                   f"values {trial.values}, feasible {trial.user_attrs['feasible']}")
    if result.budget_was_spent:
        click.echo(f"nothing to run: study {result.study_name} already has its "
                   f"{n_trials if n_trials is not None else result.definition.n_trials} trials"
                   + (" (--timeout has nothing to limit)" if timeout_s is not None else "")
                   + "; raise --n-trials to run more")
    click.echo(status_text(result.optuna_study, result.definition))
    click.echo(f"storage: {result.storage_url}")


@click.command("status")
@click.argument("study")
@STORAGE
@RESULTS
def status(study, storage, results_dir):
    """Summarise a study (a study file or a study name): trials by state, best feasible trials."""
    from seattune.optimize._store import open_study
    from seattune.optimize.report import status_text

    ostudy, definition = open_study(study, storage=storage, results_dir=results_dir)
    click.echo(status_text(ostudy, definition))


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
