"""``seattune pareto``: feasible non-dominated fronts of studies, compared front against front,
with hypervolumes against a fixed reference point and their history per generation.

The analysis is :func:`seattune.optimize.front_comparison.compare_fronts`; this module parses
the options, calls it, writes its files and prints its summary lines."""

from __future__ import annotations

from pathlib import Path

import click

from seattune.cli._common import check_output_dir

from seattune.cli.tune import RESULTS, STORAGE
from seattune.optimize.front_comparison import OPTUNA_NSGA_POPULATION


@click.command("pareto")
@click.argument("studies", nargs=-1, required=True)
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path), callback=check_output_dir,
              help="Folder for <study>_front.csv, fronts.png, front_comparison.{csv,png}, "
                   "hypervolume_history.{csv,png} and summary.json.")
@click.option("--reference", default=None,
              help="Hypervolume reference point 'A,B' in the objectives' natural units (default: the "
                   "fixed point of optimize/pareto.py REFERENCE_POINTS, e.g. 100 % of capping, 50 cm; "
                   "never taken from the data, so runs compare).")
@click.option("--interpolation", type=click.Choice(["staircase", "linear"]), default="staircase",
              show_default=True,
              help="How a front is read between its points when comparing fronts: the attainment "
                   "staircase (what evaluated trials reach) or linear between neighbouring points.")
@click.option("--generation-size", type=click.IntRange(min=1), default=None,
              help="Trials per generation for the hypervolume history (default: the study's "
                   f"population_size, else {OPTUNA_NSGA_POPULATION}, Optuna's NSGA default).")
@click.option("--max-trials", type=click.IntRange(min=1), default=None,
              help="Read only each study's trials numbered below this (equal budgets for studies that ran "
                   "longer); studies read from their storage only.")
@click.option("--no-paper-designs", is_flag=True,
              help="Do not evaluate the paper's two designs (default passive and semiactive seats).")
@STORAGE
@RESULTS
def pareto(studies, out_dir, reference, interpolation, generation_size, max_trials, no_paper_designs, storage,
           results_dir):
    """Compare the fronts of studies that share two objectives (e.g. passive vs semiactive).

    Each STUDY is a study file (.toml) or name, read from its storage, or a front file
    <study>_front.csv an earlier run wrote (results/pareto/), read with the summary.json and
    hypervolume_history.csv beside it: the committed fronts re-analysed in seconds, without
    the journals."""
    from seattune.errors import InputError
    from seattune.optimize.front_comparison import compare_fronts

    try:
        result = compare_fronts(studies, reference=_reference_point(reference), interpolation=interpolation,
                                generation_size=generation_size, paper_designs=not no_paper_designs,
                                storage=storage, results_dir=results_dir, max_trials=max_trials)
    except InputError as exc:
        if exc.where != "reference":
            raise
        raise InputError("--reference", exc.problem) from None  # the option the reference came from
    result.write(out_dir)
    for line in result.summary_lines():
        click.echo(line)
    click.echo(f"written to {out_dir}")


def _reference_point(text: str | None) -> list[float] | None:
    """``--reference 'A,B'`` as two finite numbers (None: the fixed default)."""
    import math

    from seattune.errors import InputError

    if not text:
        return None
    try:
        ref = [float(x) for x in text.split(",")]
        assert len(ref) == 2 and all(math.isfinite(x) for x in ref)
    except (ValueError, AssertionError):
        raise InputError("--reference", f"{text!r}: expected two finite numbers 'A,B'") from None
    return ref
