"""``seattune mechanisms``: the paper's two mechanisms measured on both seats, per pulse."""

from __future__ import annotations

from pathlib import Path

import click

from seattune.cli._common import OCCUPANT, check_output_dir


def _fmt(v, spec=".3g"):
    return "-" if v is None else (v if isinstance(v, str) else format(v, spec))


@click.command("mechanisms")
@click.option("--pulses", "pulse_spec", default="SN16,TR24", show_default=True,
              help="Pulse set: all, names or numbers (SN16,TR24,3), a CSV, a folder or a TOML list.")
@OCCUPANT
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path), callback=check_output_dir,
              help="Output folder: mechanisms.csv and mechanisms.json.")
def mechanisms(pulse_spec, occupant, out_dir):
    """Measure the mechanisms the paper describes (Sections 4.1.1 and 6) on both seats.

    Passive and semiactive seat: correlation of the upper-neck shear (CFC 600) with the seatback
    rotation during head-restraint contact, the peaks' times, and the shear's fall after the
    recliner's peak. Semiactive seat: when theta_1..theta_5 are crossed and the floor's
    acceleration then (``*``: a_i below it, so a_i slows the seat-pan), the fraction of the slide
    with the profile held at the floor's velocity, mean and peak |v_d - v| while sliding, and
    M_TE against the seatback force sensor. Definitions: ``simulation/mechanisms.py``.
    """
    from seattune import _io
    from seattune.pulses.io import resolve_pulses
    from seattune.simulation.mechanisms import crossing_summary, measure

    results = [measure(p, occupant=occupant) for p in resolve_pulses(pulse_spec)]
    rows = [r for m in results for r in m.rows()]
    out_dir.mkdir(parents=True, exist_ok=True)
    columns = list(rows[0])  # PulseMechanisms.rows(): the same keys, in the same order, for every row
    _io.write_csv(out_dir / "mechanisms.csv", columns, [[row[c] for c in columns] for row in rows])
    _io.write_json(out_dir / "mechanisms.json",
                   {"occupant": occupant, "pulses": [{"pulse": m.pulse, "passive": m.passive.as_dict(),
                                                      "semiactive": m.semiactive.as_dict(),
                                                      "controller": m.controller.as_dict()} for m in results]})
    click.echo(f"{'pulse':6} {'seat':10} {'contact ms':>13} {'r(Fx,rot)':>9} {'Fx pk N':>8} {'@ms':>6} "
               f"{'rot pk':>6} {'@ms':>6} {'Fx@rot':>6}")
    for row in rows:
        click.echo(f"{row['pulse']:6} {row['seat']:10} {_fmt(row['contact_start_ms'], '.1f'):>6}-"
                   f"{_fmt(row['contact_end_ms'], '.1f'):<6} {_fmt(row['shear_recliner_r'], '.2f'):>9} "
                   f"{_fmt(row['shear_peak_n'], '.0f'):>8} {_fmt(row['shear_peak_ms'], '.1f'):>6} "
                   f"{_fmt(row['recliner_peak_deg'], '.1f'):>6} {_fmt(row['recliner_peak_ms'], '.1f'):>6} "
                   f"{_fmt(row['shear_at_recliner_peak'], '.2f'):>6}")
    click.echo("semiactive controller: theta_i crossed @ms (floor accel m/s^2, * a_i acts); held = fraction "
               "of the slide with v_d at the floor's velocity")
    for m in results:
        c = m.controller
        click.echo(f"{m.pulse:6} {crossing_summary(c.crossings)}; slide {_fmt(c.slide_start_ms, '.1f')}-"
                   f"{_fmt(c.slide_end_ms, '.1f')} ms, held {_fmt(c.held_fraction, '.0%')}, |v_d-v| mean "
                   f"{_fmt(c.tracking_error_mean_m_s, '.2f')} peak {_fmt(c.tracking_error_peak_m_s, '.2f')} m/s, "
                   f"M_TE {_fmt(c.m_te_min_kg, '.1f')}-{_fmt(c.m_te_max_kg, '.1f')} (median "
                   f"{_fmt(c.m_te_median_kg, '.1f')}) kg, sensor median {_fmt(c.seatback_force_median_n, '.0f')} N, "
                   f"r(M_TE, sensor) {_fmt(c.m_te_load_r, '.2f')}")
    click.echo(f"written to {out_dir}")
