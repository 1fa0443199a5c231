"""``seattune simulate``: one seat, one pulse -> time series, criteria and figures."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import click

from seattune.cli._common import CONTROLLER, FiniteFloat, OCCUPANT, PARAMS, SEAT, check_controller, check_output_dir, read_params
from seattune.model.seats import SEATS
from seattune.scoring.euroncap import DEFAULT_PROTOCOL

log = logging.getLogger(__name__)


def _check_step(step_s: float) -> float:
    """``step_s`` if it divides the control period (the controller runs every whole number of
    steps), else a usage error naming the nearest steps that do."""
    from seattune.simulation.simulator import SimulationOptions

    period = SimulationOptions.control_period_s
    n = period / step_s
    if abs(n - round(n)) > 1e-6 * n:
        near = sorted({period / k for k in (math.floor(n), math.ceil(n)) if k >= 1})
        raise click.BadParameter(f"{step_s:g} s does not divide the control period {period:g} s "
                                 f"({n:.4g} steps); expected {period:g} s / a whole number, e.g. "
                                 + " or ".join(f"{h:.4g}" for h in near), param_hint="--step")
    return step_s


@click.command("simulate")
@SEAT
@CONTROLLER
@OCCUPANT
@click.option("--pulse", "pulse_name", default=None, help="Library pulse name or number (e.g. SN16, 10).")
@click.option("--pulse-file", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="User pulse CSV (time_s,accel_m_s2 or time_s,accel_g).")
@PARAMS
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path), callback=check_output_dir,
              help="Output folder: timeseries.csv, criteria.json and figures.")
@click.option("--step", "step_s", type=FiniteFloat(1e-6, 1e-4), default=1e-4, show_default=True,
              callback=lambda ctx, param, value: _check_step(value),
              help="Integration step (s): at most 1e-4 (longer steps blow up on the default model's stiff "
                   "contacts) and a divisor of the 0.1 ms control period (5e-5, 2.5e-5, 2e-5, 1e-5, ...).")
@click.option("--duration", "duration_s", type=FiniteFloat(0.01, 2.0), default=0.4, show_default=True,
              help="Simulated time from T0 (s).")
@click.option("--no-figures", is_flag=True, help="Skip the figures.")
@click.option("--compare", is_flag=True,
              help="Also simulate the other seat on the same pulse (its defaults; the --params keys it "
                   "has apply too) and overlay it on the neck-load and seat-pan velocity figures.")
@click.option("--protocol", default=DEFAULT_PROTOCOL, show_default=True,
              help="Scoring protocol: kaya2024 (the paper's Table 5), euroncap2026, or a protocol TOML file.")
@click.option("--windows", "windows_choice", type=click.Choice(("protocol", "record")), default="protocol",
              show_default=True, help="Criterion windows of criteria.json: the protocol's, or 'record' (neck "
                                      "loads and T1 over the whole record; docs/criteria.md).")
def simulate(seat, controller, occupant, pulse_name, pulse_file, params_file, out_dir, step_s, duration_s, no_figures, compare,
             protocol, windows_choice):
    """Simulate one seat on one pulse: time series (criteria schema), criteria and figures.

    Figures (OUT/*.png): upper_neck_loads (shear, tension, moment), seatpan_velocity (actual,
    desired over the controlled stroke, car floor), damper (u, V, force, commanded force,
    effective mass M_TE) and posture (five instants in time order).
    """
    import numpy as np

    from seattune import _io
    from seattune.criteria.schema import write_timeseries_csv
    from seattune.pulses.io import read_pulse_csv
    from seattune.pulses.library import get_pulse
    from seattune.simulation import plots
    from seattune.simulation.simulator import SimulationOptions, Simulator
    from seattune.criteria.whiplash import chosen_windows, compute_criteria
    from seattune.pulses.library import pulse_metrics
    from seattune.scoring.euroncap import assign_limit_set, load_protocol, percent_of_capping, score

    if (pulse_name is None) == (pulse_file is None):
        raise click.UsageError("give exactly one of --pulse NAME or --pulse-file FILE")
    pulse = get_pulse(pulse_name) if pulse_name is not None else read_pulse_csv(pulse_file)
    controller = check_controller(seat, controller)
    values = read_params(params_file, seat, controller)
    sim = Simulator.for_seat(seat, controller=controller, occupant=occupant,
                             options=SimulationOptions(duration_s=duration_s, step_s=step_s))
    name = sim.label
    who = "" if occupant == "m50" else f", {occupant} occupant"
    result = sim.run(pulse, values)
    ts = result.timeseries
    protocol = load_protocol(protocol)
    crit = compute_criteria(ts, windows=chosen_windows(windows_choice, protocol.criterion_windows)).as_dict()
    lim_name = assign_limit_set(pulse.name, pulse_metrics(pulse).delta_v_kmh, protocol)
    lim = protocol.limit_sets[lim_name]
    out_dir.mkdir(parents=True, exist_ok=True)
    write_timeseries_csv(out_dir / "timeseries.csv", ts)
    doc = {"seat": seat, "controller": sim.model.options.controller, "occupant": occupant, "pulse": pulse.name, "params_file": str(params_file) if params_file else None,
           "criteria": crit, "windows": windows_choice, "limits": lim_name, "score": score(crit, lim).as_dict(),
           "percent_of_capping": percent_of_capping(crit, lim)}
    _io.write_json(out_dir / "criteria.json", doc)
    if not no_figures:
        title = f"{name} seat, {pulse.name}{who}"
        runs = {f"{name} seat": ts}
        if compare:
            from seattune.model.system import values_for_model

            other = next(s for s in SEATS if s != seat)
            other_sim = Simulator.for_seat(other, options=sim.options, occupant=occupant)
            runs[f"{other} seat"] = other_sim.run(pulse, values_for_model(params_file, other)).timeseries
            title = f"{name} vs {other} seat, {pulse.name}{who}"
        plots.plot_neck_loads(runs, title, out_dir / "upper_neck_loads.png", windows=protocol.criterion_windows)
        plots.plot_seatpan_velocity(runs, title, out_dir / "seatpan_velocity.png")
        from seattune.model.absorbers import get_absorber

        plots.plot_damper(ts, f"{name} seat, {pulse.name}{who}", out_dir / "damper.png",
                          absorber=get_absorber(SEATS[seat].absorber).label)
        X = sim.states(pulse, values)
        p = np.asarray(sim.parameters(values).vector())
        h = sim.options.step_s
        frames = [(label, t, np.asarray(sim.model.points(X[:, int(round(t / h))], p)))
                  for label, t in plots.posture_instants(ts).items()]
        plots.plot_postures(frames, f"{name} seat, {pulse.name}{who}", out_dir / "posture.png",
                            occupant=occupant, parameters=sim.parameters(values))
    click.echo(f"{pulse.name} ({name}{who}): score {doc['score']['points']:.2f} / {doc['score']['max_points']:g} "
               f"[{lim_name}]; NIC {crit['NIC']:.2f}, Nkm {crit['Nkm']:.3f}, Fsh- {crit['Fsh_neg']:.0f} N; "
               f"written to {out_dir}")
