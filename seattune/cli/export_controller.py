"""``seattune export-controller``: one control period of the controller as C99 (model/codegen.py)."""

from __future__ import annotations

from pathlib import Path

import click

from seattune.cli._common import PARAMS, POSITIVE, check_output_dir, read_params


@click.command("export-controller")
@PARAMS
@click.option("--controller", default="paper", show_default=True, help="Controller component to export.")
@click.option("--control-period", "period", type=POSITIVE, default=None,
              help="Control period (s), compiled in; 1e-5 to 1e-2 (model/codegen.py says why) "
                   "[default: the simulation's, 1e-4 s].")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path), callback=check_output_dir,
              help="Folder for the C files (header, wrapper, CasADi code, main.c, Makefile, controller.json).")
@click.option("--force", is_flag=True, help="Replace files of an earlier export in --out (refused without it).")
def export_controller(params_file, controller, period, out_dir, force):
    """Generate C99 for one control period with the (tuned) parameters compiled in as constants."""
    from seattune.model.codegen import export_controller as export
    from seattune.model.controllers import DEFAULT_CONTROL_PERIOD_S, get_controller

    get_controller(controller, "--controller")
    period = DEFAULT_CONTROL_PERIOD_S if period is None else period
    values = read_params(params_file, "semiactive", controller)
    info = export(out_dir, values, controller, period, str(params_file) if params_file else "", force=force)
    ops = info["operations"]
    click.echo(f"{controller} controller: {len(info['states'])} states, {len(info['sensed'])} sensed signals, "
               f"{ops['operations']} operations per control period ({ops['constants']} constants); "
               f"written to {out_dir} (build: make -C {out_dir})")
