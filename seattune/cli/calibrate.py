"""``seattune calibrate``: run the passive-seat calibration study."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from seattune.cli._common import check_output_dir


@click.command("calibrate")
@click.argument("study_file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--results", "results_dir", type=click.Path(file_okay=False, path_type=Path), callback=check_output_dir, required=True,
              help="Folder for the report, the log and the fitted parameter file (calibrated.toml).")
@click.option("--write-defaults", is_flag=True,
              help="Also replace the model's default parameter file (model/calibrated.toml) with the fit.")
@click.option("--cross-validate", is_flag=True,
              help="First fit the study's [cross_validation] fit_pulses and report the held-out pulses "
                   "beside them (RESULTS/cross_validation/), then fit all pulses.")
@click.option("--max-evaluations", type=click.IntRange(min=1), default=None,
              help="Budget of model evaluations over the pulse set (overrides the study file).")
@click.option("--n-jobs", type=click.IntRange(min=1), default=None, help="Worker processes.")
@click.option("--method", type=click.Choice(["least_squares", "tpe+least_squares"]), default=None,
              help="Override the study's method (least_squares alone polishes the current defaults).")
@click.pass_context
def calibrate(ctx: click.Context, study_file: Path, results_dir: Path, write_defaults: bool, cross_validate: bool,
              max_evaluations: int | None, n_jobs: int | None, method: str | None) -> None:
    """Calibrate the passive seat and occupant to the paper's passive results (Table A2, A3-A5).

    Writes RESULTS/calibrated.toml, the report (summary.csv, per_pulse.csv, displacements.csv,
    model_vs_paper.png) and calibration.log; the model's defaults change only with
    --write-defaults.
    """
    from seattune.model.system import CALIBRATED_FILE
    from seattune.optimize.calibration import TARGET_CRITERIA, load_calibration_study, run_calibration

    study = load_calibration_study(study_file)
    if method is not None:
        study = dataclasses.replace(study, method=method)
    quiet = (ctx.find_root().params.get("quiet") or 0) > 0 if ctx.find_root().params else False
    target = CALIBRATED_FILE if write_defaults else None
    budget = max_evaluations or study.max_evaluations
    click.echo(f"calibrating {len(study.variables)} parameters, budget {budget} evaluations of the pulse set"
               + (" (+ half of it for the cross-validation fit)" if cross_validate else "")
               + f"; log: {results_dir / 'calibration.log'}")
    summary = run_calibration(study, results_dir=results_dir, defaults_file=target,
                              max_evaluations=max_evaluations, n_jobs=n_jobs,
                              cross_validate=cross_validate, progress=not quiet)
    click.echo(f"{summary['evaluations']} evaluations, cost {summary['cost']:.4g}: {summary['message']}")
    cv = summary.get("cross_validation", {}).get("median_relative_error", {})
    for c, med in summary["median_relative_error"].items():
        mark = "ok" if med <= 0.2 else "MISSED"
        extra = (f"   (cross-validation: fitted {100 * cv[c]['fitted']:.1f} %, held out {100 * cv[c]['held_out']:.1f} %)"
                 if c in cv else "")
        click.echo(f"  {c:8s} median relative error {100 * med:6.1f} %" + (f"  {mark}" if c in TARGET_CRITERIA else "") + extra)
    click.echo(f"  seat-pan release on {study.release_pulse}: {summary['release_ms']:.1f} ms")
    if summary["at_bounds"]:
        click.echo(f"  at a bound of their range: {', '.join(summary['at_bounds'])}")
    click.echo(f"report and fitted parameters: {results_dir}" + (f"; model defaults replaced: {target}" if target else ""))
