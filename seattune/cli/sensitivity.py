"""``seattune sensitivity``: normalised derivatives of every criterion, the score and the
objective with respect to every model and controller parameter."""

from __future__ import annotations

from pathlib import Path

import click

from seattune.cli._common import CONTROLLER, PARAMS, check_controller, check_output_dir, read_params
from seattune.model.seats import SEATS, seat_kind
from seattune.scoring.euroncap import DEFAULT_PROTOCOL


@click.command()
@click.option("--seat", type=click.Choice(tuple(SEATS)), default="semiactive", show_default=True)
@CONTROLLER
@PARAMS
@click.option("--pulses", "pulse_spec", default="SN16,TR24", show_default=True,
              help="Pulse set (names, numbers, 'all', a CSV or folder); the objective weighs them uniformly.")
@click.option("--protocol", default=DEFAULT_PROTOCOL, show_default=True, help="Scoring protocol (name or TOML file).")
@click.option("--no-exact-check", is_flag=True,
              help="Skip the exact central differences (4 runs of the whole pulse set per parameter).")
@click.option("--n-jobs", type=click.IntRange(min=1), default=1, show_default=True,
              help="Worker processes for the pulses' AD and the exact checks.")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              callback=check_output_dir,
              help="Folder for sensitivities.csv, ranked.png and summary.json (created if missing).")
def sensitivity(seat, controller, params_file, pulse_spec, protocol, no_exact_check, n_jobs, out_dir):
    """Percent change of every criterion, each pulse's points, the weighted score and the
    objective (score_plus_hpl_margin) per percent change of every model and controller parameter: AD through the smooth
    model at the smallest smoothing (0.01, 0.03, 0.1) where each pulse's AD passes its self-check,
    checked against exact central differences (sensitivities.csv, ranked.png, summary.json in
    --out)."""
    from seattune.optimize.sensitivity import sensitivities, write_outputs
    from seattune.pulses.io import resolve_pulses
    from seattune.scoring.euroncap import load_protocol

    controller = check_controller(seat, controller)
    values = read_params(params_file, seat, controller)
    load_protocol(protocol)
    pulses = resolve_pulses(pulse_spec)
    rows = sensitivities(seat, values, pulses, controller=controller, protocol=protocol,
                         check_exact=not no_exact_check, n_jobs=n_jobs)
    label = seat if not seat_kind(seat).controlled else f"{seat}:{controller or 'paper'}"
    eps = sorted({r.eps for r in rows})
    names = f"pulses {', '.join(p.name for p in pulses)}" if len(pulses) <= 6 else f"{len(pulses)} pulses"
    summary = write_outputs(rows, out_dir, f"{label}, {names}, AD at eps = "
                                           f"{' / '.join(f'{e:g}' for e in eps)}" + (f", {params_file}" if params_file else ""))
    click.echo(f"{len(rows)} sensitivities of {label} on {len(pulses)} pulse(s) -> {out_dir}/sensitivities.csv, ranked.png")
    by_eps = {}
    for pulse, e in summary["eps_by_pulse"].items():
        by_eps.setdefault(e, []).append(pulse)
    click.echo("smoothing: " + "; ".join(f"eps {e:g} on {len(ps)} pulse(s)" for e, ps in sorted(by_eps.items())))
    if summary["ad_self_check_failed"]:
        click.echo(f"warning: the AD failed its self-check at every eps on {', '.join(summary['ad_self_check_failed'])}: "
                   "those rows and the weighted score and objective are not derivatives (ad_self_check = failed)")
    click.echo("objective (score_plus_hpl_margin), % per %, largest first (AD smooth | exact 1 % differences):")
    for r in summary["objective_top"]:
        if no_exact_check:
            click.echo(f"  {r['parameter']:<32} {r['normalised']:+.4f} | not checked (--no-exact-check)")
            continue
        flag = "" if r["resolvable"] else "  (exact not resolvable)"
        click.echo(f"  {r['parameter']:<32} {r['normalised']:+.4f} | {r['exact_normalised']:+.4f}{flag}")
    if not no_exact_check:
        click.echo(f"AD within 20 % of the exact differences on {summary['agree_within_20pct']} of "
                   f"{summary['resolvable_checks']} resolvable checks")
