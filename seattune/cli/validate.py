"""``seattune validate``: component validation of the model against published tests.

``validate neck`` drives the occupant's head and neck by a prescribed T1 motion (model/neck.py)
and, given corridors, rates the response (simulation/corridors.py); ``validate neck-fit`` fits the
passive neck to the corridors (simulation/neck_fit.py). Definitions: docs/validation.md.
"""

from __future__ import annotations

import logging
from pathlib import Path

import click

from seattune.cli._common import OCCUPANT, PARAMS, check_output_dir
from seattune.errors import InputError

log = logging.getLogger(__name__)

T1_ACCEL = click.option("--t1-accel", "t1_file", required=True,
                        type=click.Path(exists=True, dir_okay=False, path_type=Path),
                        help="T1 pulse CSV: time_s,t1_ax_m_s2 (T1 x acceleration, forward positive).")
OUT = click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path), callback=check_output_dir,
                   help="Output folder.")


def neck_values(params_file: Path | None, occupant: str) -> dict[str, float]:
    """The occupant parameters (``occupant.*``) of a parameter file; the file may hold the whole
    model's parameters (``model/calibrated.toml``), the others are not the neck's and are left out;
    an unknown name is an error."""
    if params_file is None:
        return {}
    from seattune.model.parameters import read_parameter_values
    from seattune.model.system import all_parameters

    values = read_parameter_values(params_file)
    known = {p.name for p in all_parameters()}
    unknown = [k for k in values if k not in known]
    if unknown:
        raise InputError(f"{params_file}: {unknown[0]}", "unknown parameter; expected a model parameter "
                                                         "(the neck model reads the occupant.* ones)")
    return {k: v for k, v in values.items() if k.startswith("occupant.")}


@click.group("validate")
def validate() -> None:
    """Validate model components against published tests (docs/validation.md)."""


@validate.command("neck")
@T1_ACCEL
@OUT
@click.option("--corridors", "corridor_file", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              default=None, help="Corridor JSON: channel -> closed polygon [[time_s, value], ...]; "
                                 "adds response.png's corridors, rating.json and the printed table.")
@click.option("--muscles", type=click.Choice(["off", "on"]), default="off", show_default=True,
              help="Neck muscles: off (passive, as PMHS) or on (the occupant's muscle law).")
@PARAMS
@OCCUPANT
def neck(t1_file, out_dir, corridor_file, muscles, params_file, occupant):
    """Drive the head and cervical chain by a prescribed T1 motion.

    T1 translates in x as the CSV says (forward positive), its rotation and height held; gravity
    on, the design posture a static equilibrium at T0. Writes OUT/response.csv (time_s,
    head_t1_angle_deg, head_t1_retraction_mm, c2c3_deg ... c6c7_deg, c7t1_deg, c1c2_deg,
    occ1_deg, t1_ax_m_s2) and OUT/response.png; with --corridors also OUT/rating.json and a table.
    """
    from seattune.simulation.neck import rating_table, validate as run_validation

    values = neck_values(params_file, occupant)
    rating = run_validation(t1_file, out_dir, corridor_file, muscles=muscles == "on", values=values,
                            occupant=occupant, params_origin=str(params_file or "parameters"))
    if rating:
        click.echo(rating_table(rating))
    click.echo(f"written to {out_dir}: response.csv, response.png" + (", rating.json" if rating else ""))


@validate.command("neck-fit")
@T1_ACCEL
@OUT
@click.option("--corridors", "corridor_file", required=True,
              type=click.Path(exists=True, dir_okay=False, path_type=Path), help="Corridor JSON (as for neck).")
@OCCUPANT
def neck_fit(t1_file, out_dir, corridor_file, occupant):
    """Fit the passive neck (muscles off) to the corridors: OUT/neck_fit.toml (with provenance),
    OUT/rating.json and OUT/rating_shipped.json, OUT/response_<name>.png (shipped and fitted)."""
    from seattune.simulation.neck_report import write_fit

    click.echo(write_fit(t1_file, corridor_file, out_dir, occupant))
