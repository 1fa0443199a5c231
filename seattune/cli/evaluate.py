"""``seattune evaluate``: one seat, or several (--compare), over a pulse set -> one CSV row per
pulse (and seat)."""

from __future__ import annotations

from pathlib import Path

import click

from seattune.cli._common import CONTROLLER, OCCUPANT, PARAMS, check_controller, check_output_file, read_params
from seattune.model.seats import PAPER_SEATS, SEATS, seat_pairs
from seattune.scoring.euroncap import DEFAULT_PROTOCOL


def parse_variants(spec: str, controller: str | None = None) -> list[tuple[str, str | None]]:
    """``passive,semiactive:onoff,...`` -> [(seat, controller), ...]; ``semiactive`` alone is
    the paper's controller; ``seats``: every registered seat (a controlled one with
    ``controller``, default its own). A one-line usage error names a bad entry and the choices."""
    from seattune.model.system import model_variants

    if spec.strip() == "seats":
        return seat_pairs(SEATS, controller)
    known = {(s, c): None for s, c in model_variants()}
    out = []
    for item in (x.strip() for x in spec.split(",") if x.strip()):
        seat, _, ctrl = item.partition(":")
        kind = SEATS.get(seat)
        pair = (seat, kind.controller_or_default(ctrl or None) if kind else ctrl)
        if pair not in known:
            choices = [s if c is None else f"{s}:{c}" for s, c in known]
            raise click.BadParameter(f"{item!r}: expected a comma-separated list of {choices}",
                                     param_hint="--variants")
        if pair not in out:
            out.append(pair)
    if not out:
        raise click.BadParameter("empty: expected e.g. passive,semiactive:paper", param_hint="--variants")
    return out


@click.command("evaluate")
@click.option("--seat", type=click.Choice(tuple(SEATS)), default="passive", show_default=True,
              help="Seat model (ignored with --compare, which evaluates several).")
@CONTROLLER
@OCCUPANT
@click.option("--pulses", "pulse_spec", default="all", show_default=True,
              help="'all', names/numbers (SN16,TR24), a pulse CSV, a folder or a TOML pulse set.")
@PARAMS
@click.option("--out", "out_file", required=True, callback=check_output_file, type=click.Path(dir_okay=False, path_type=Path),
              help="CSV file: one row per pulse (and seat).")
@click.option("--compare", is_flag=True,
              help="Evaluate several (seat, controller) pairs (--variants; default the paper's two seats, the "
                   "semiactive one with --controller) with the defaults (--params applies to the keys each has) "
                   "and draw the Figure 8-style box plot next to the CSV.")
@click.option("--variants", default=None,
              help="With --compare: the pairs, e.g. passive,semiactive:paper,semiactive:onoff,viscous, or 'seats' "
                   "(every registered seat: " + ", ".join(SEATS) + ").")
@click.option("--n-jobs", type=click.IntRange(min=1), default=1, show_default=True, help="Worker processes.")
@click.option("--protocol", default=DEFAULT_PROTOCOL, show_default=True,
              help="Scoring protocol: kaya2024 (the paper's Table 5), euroncap2026, or a protocol TOML file.")
@click.option("--faults", "fault_file", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Fault set (studies/faults/*.toml): one row per (pulse, scenario); with --compare a box plot "
                   "per scenario.")
@click.option("--scenario", "scenario_spec", default=None,
              help="With --faults: the scenarios to run (comma-separated names; default all).")
def evaluate(seat, controller, occupant, pulse_spec, params_file, out_file, compare, variants, n_jobs, protocol,
             fault_file, scenario_spec):
    """Evaluate a seat over a pulse set: criteria, limit set and Euro NCAP score per pulse."""
    from seattune import _io
    from seattune.criteria.whiplash import CRITERIA_COLUMNS, CRITERIA_KEYS, SCORE_COLUMN
    from seattune.pulses.io import resolve_pulses
    from seattune.scoring.euroncap import load_protocol
    from seattune.scoring.plots import plot_percent_of_capping
    from seattune.model.system import ModelOptions, values_for_model
    from seattune.simulation.batch import evaluate_pulses

    if variants is not None and not compare:
        raise click.BadParameter("only with --compare", param_hint="--variants")
    if scenario_spec is not None and fault_file is None:
        raise click.BadParameter("only with --faults", param_hint="--scenario")
    if fault_file is not None:
        if variants is not None:
            raise click.BadParameter("not with --faults (one seat per run: --seat, --controller)",
                                     param_hint="--variants")
        if occupant not in (None, "m50"):
            raise click.BadParameter("fault scenarios run the calibrated m50 occupant only", param_hint="--occupant")
        if not SEATS[seat].controlled:  # it has no sensor, controller or MR damper: every scenario would be nominal
            raise click.BadParameter(f"--seat {seat}: fault scenarios act on the sensors, controller and MR damper "
                                     "of a semiactive seat, which this seat has not; expected --seat semiactive",
                                     param_hint="--faults")
        from seattune.cli._faults import evaluate_faults

        load_protocol(protocol)
        controller = check_controller(seat, controller)
        return evaluate_faults(seat, controller, resolve_pulses(pulse_spec), read_params(params_file, seat, controller),
                               fault_file, scenario_spec, out_file, compare, n_jobs, protocol)
    if compare:
        pairs = parse_variants(variants, controller) if variants else seat_pairs(PAPER_SEATS, controller)
    else:
        pairs = [(seat, check_controller(seat, controller))]
    load_protocol(protocol)  # a bad name or file fails before any simulation
    pulses = resolve_pulses(pulse_spec)
    header = (["seat"] if compare else []) + ["pulse", "name", *CRITERIA_COLUMNS.values(), "limits", SCORE_COLUMN, "error"]
    rows, by_seat = [], {}
    for s, c in pairs:
        label = ModelOptions(seat=s, controller=c).label  # passive, semiactive, semiactive:onoff, ...
        values = read_params(params_file, s, c) if not compare else values_for_model(params_file, s, c)
        evs = evaluate_pulses(s, values, pulses, protocol=protocol, n_jobs=n_jobs, controller=c,
                              occupant=occupant)
        by_seat[label] = evs
        for ev in evs:
            row = ([label] if compare else []) + [ev.number if ev.number is not None else "", ev.pulse]
            row += [_fmt(ev.criteria.get(k)) for k in CRITERIA_KEYS]
            row += [ev.limits, _fmt(ev.score.get("points")), ev.error or ""]
            rows.append(row)
    _io.write_csv(out_file, header, rows)
    if compare:
        proto = load_protocol(protocol)
        limits = [proto.limit_sets[ev.limits] for ev in next(iter(by_seat.values()))]
        fig_path = out_file.with_suffix(".png")
        plot_percent_of_capping({s: [ev.criteria for ev in evs if ev.ok] for s, evs in by_seat.items()},
                                limits, fig_path)
        click.echo(f"box plot: {fig_path}")
    for s, evs in by_seat.items():
        ok = [ev for ev in evs if ev.ok]
        total = sum(ev.score["points"] for ev in ok)
        who = "" if occupant == "m50" else f" ({occupant} occupant, scaled from m50, uncalibrated)"
        mean = f", mean {total / len(ok):.3f} per pulse" if ok else ""
        click.echo(f"{s}{who}: {len(ok)}/{len(evs)} pulses, total score {total:.2f} points (sum over the {len(ok)} "
                   f"pulses{mean}; `tune` prints a weighted mean per pulse); written to {out_file}")
    _fail_if_nothing_evaluated(by_seat, params_file, out_file)


def _fail_if_nothing_evaluated(by_seat, params_file, out_file) -> None:
    """A seat on which every pulse failed has no result: exit status 2, naming the first failure
    (the rows, with their errors, are written first)."""
    from seattune.errors import InputError

    for s, evs in by_seat.items():
        if not any(ev.ok for ev in evs):
            raise InputError(str(params_file) if params_file else f"{s} seat",
                             f"every pulse failed on the {s} seat ({len(evs)}/{len(evs)}; errors in {out_file}); "
                             f"first: {evs[0].error}")


def _fmt(v):
    if v is None:
        return ""
    return f"{v:.6g}" if isinstance(v, float) else v
