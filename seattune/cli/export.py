"""``seattune export``: a trial as a parameter file with provenance."""

from __future__ import annotations

from pathlib import Path

import click

from seattune.cli._common import check_output_file
from seattune.cli.tune import RESULTS, STORAGE


@click.command("export")
@click.argument("study")
@click.option("--trial", "which", default="best", show_default=True,
              help="'best' (best feasible, single objective), a trial number, or 'pareto' (every "
                   "feasible non-dominated trial: FILE_<number>.toml).")
@click.option("--out", "out_file", required=True, callback=check_output_file, type=click.Path(dir_okay=False, path_type=Path),
              help="Parameter file to write: .toml or .json (the format follows the name), readable by "
                   "simulate/evaluate --params.")
@STORAGE
@RESULTS
def export(study, which, out_file, storage, results_dir):
    """Export a trial's parameter set, with provenance, for a prototype or another simulator.

    The trial's study definition (fixed values, pulses) is the one kept in the study's storage
    for that trial, not the study file as it is now. The parameters are the ones the trial
    stored (every model parameter it simulated with) and the results the ones it recorded:
    nothing is simulated again. The file's provenance names the occupant, controller, protocol
    and model hash; a model changed since the trial ran is warned about (model_changed). A trial
    of an old journal, which stores no parameter vector, is simulated again (with a warning)."""
    from seattune.optimize.api import export_trials

    written = export_trials(study, which, out_file, storage=storage, results_dir=results_dir)
    click.echo("wrote " + ", ".join(str(p) for p in written))
