"""``seattune evaluate --faults FILE [--scenario NAMES]``: one row per (pulse, scenario)."""

from __future__ import annotations

from pathlib import Path

import click


def evaluate_faults(seat, controller, pulses, values, fault_file: Path, scenario_spec, out_file: Path, compare: bool,
                    n_jobs: int, protocol: str) -> None:
    """Evaluate ``seat`` under the scenarios of ``fault_file`` (all, or ``scenario_spec``, comma-separated):
    one CSV row per (scenario, pulse) with the scenario's noise seed; with ``compare`` the box plot
    (% of capping limit per criterion, one box per scenario, the passive seat beside them)."""
    from seattune import _io
    from seattune.criteria.whiplash import CRITERIA_COLUMNS, CRITERIA_KEYS, SCORE_COLUMN
    from seattune.model.faults import load_fault_set
    from seattune.scoring.euroncap import load_protocol
    from seattune.simulation.fault_plots import plot_scenarios
    from seattune.simulation.faulted import evaluate_scenarios

    fs = load_fault_set(fault_file)
    names = [s.strip() for s in scenario_spec.split(",") if s.strip()] if scenario_spec else None
    scenarios = fs.select(names)
    results = evaluate_scenarios(seat, values, pulses, scenarios, protocol=protocol, controller=controller,
                                 n_jobs=n_jobs)
    header = ["scenario", "fault_seed", "pulse", "name", *CRITERIA_COLUMNS.values(), "limits", SCORE_COLUMN, "error"]
    rows = []
    for sc in scenarios:
        for ev in results[sc.name]:
            rows.append([sc.name, sc.seed, ev.number if ev.number is not None else "", ev.pulse,
                         *[_fmt(ev.criteria.get(k)) for k in CRITERIA_KEYS], ev.limits,
                         _fmt(ev.score.get("points")), ev.error or ""])
    _io.write_csv(out_file, header, rows)
    summary = out_file.with_name(out_file.stem + "_summary.csv")
    _io.write_csv(summary, SUMMARY_HEADER, summary_rows(scenarios, results))
    from seattune.model.system import ModelOptions

    label = ModelOptions(seat=seat, controller=controller).label
    for sc in scenarios:
        ok = [ev for ev in results[sc.name] if ev.ok]
        total = sum(ev.score["points"] for ev in ok)
        click.echo(f"{label} / {sc.name}: {len(ok)}/{len(results[sc.name])} pulses, total score {total:.3f}")
    click.echo(f"written to {out_file} and {summary} ({fault_file}, seed {fs.seed})")
    if compare:
        from seattune.simulation.batch import evaluate_pulses

        passive = evaluate_pulses("passive", {}, pulses, protocol=protocol, n_jobs=n_jobs)
        proto = load_protocol(protocol)
        fig = out_file.with_suffix(".png")
        plot_scenarios({sc.name: results[sc.name] for sc in scenarios}, passive, proto, fig,
                       title=f"{label} seat under {Path(fault_file).name}")
        click.echo(f"box plot: {fig}")
    if not any(ev.ok for evs in results.values() for ev in evs):
        from seattune.errors import InputError

        first = next(iter(results.values()))[0]
        raise InputError(str(fault_file), f"every pulse failed under every scenario (errors in {out_file}); "
                                          f"first: {first.error}")


SUMMARY_HEADER = ["scenario", "pulses_ok", "total_score", "change_vs_first", "worst_pulse_score", "worst_pulse",
                  "mean_NIC", "max_NIC", "mean_Ftn", "max_xsp_cm", "pulses_over_12cm"]


def summary_rows(scenarios, results) -> list[list]:
    """One row per scenario: the score over its pulses (and its change against the first scenario,
    the nominal one in the shipped sets), the worst pulse, NIC, upper-neck tension and stroke."""
    import math

    rows, first = [], None
    for sc in scenarios:
        ok = [ev for ev in results[sc.name] if ev.ok]
        total = sum(ev.score["points"] for ev in ok)
        first = total if first is None else first
        worst = min(ok, key=lambda ev: ev.score["points"]) if ok else None
        get = lambda k: [ev.criteria[k] for ev in ok if math.isfinite(ev.criteria.get(k, math.nan))]
        nic, ftn, xsp = get("NIC"), get("Ftn"), get("xsp_max_cm")
        rows.append([sc.name, len(ok), f"{total:.4f}", f"{total - first:+.4f}",
                     f"{worst.score['points']:.4f}" if worst else "", worst.pulse if worst else "",
                     f"{sum(nic) / len(nic):.3f}" if nic else "", f"{max(nic):.3f}" if nic else "",
                     f"{sum(ftn) / len(ftn):.1f}" if ftn else "", f"{max(xsp):.2f}" if xsp else "",
                     sum(1 for x in xsp if x > 12.0)])
    return rows


def _fmt(v):
    if v is None:
        return ""
    return f"{v:.6g}" if isinstance(v, float) else v
