"""``seattune damper``: the MR damper on its own (modified Bouc-Wen, Table 1).

``seattune damper loop`` drives the damper with a prescribed sinusoidal relative displacement
``x(t) = A sin(2 pi f t)`` (seat-pan relative to floor) at one or more constant voltages and
writes the force history and the force-displacement / force-velocity loops. The force is the
model's eq (3) force, tension-positive (the seat-pan receives ``-F``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import click

from seattune.cli._common import check_output_dir

from seattune._io import save_figure, write_csv
from seattune.errors import InputError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

LOOP_COLUMNS = ("time_s", "x_m", "v_m_s", "voltage_v", "force_n")
_MAX_STEPS = 2_000_000


def _voltage_list(ctx: click.Context, param: click.Parameter, value: str) -> list[float]:
    """Parse ``V[,V...]`` into floats (range checked later, against the parameters in use)."""
    items = [item.strip() for item in value.split(",")]
    if not items or any(item == "" for item in items):
        raise click.BadParameter(f"{value!r}: expected comma-separated voltages, e.g. 0,4.5,9")
    volts = []
    for item in items:
        try:
            v = float(item)
        except ValueError:
            raise click.BadParameter(f"{item!r} is not a number (expected volts, e.g. 0,4.5,9)")
        if not math.isfinite(v):
            raise click.BadParameter(f"{item!r} is not a finite voltage")
        volts.append(v)
    if len(set(volts)) != len(volts):
        raise click.BadParameter(f"{value!r}: each voltage may appear once")
    return volts


@click.group(name="damper")
def damper() -> None:
    """The MR damper model on its own (modified Bouc-Wen, Table 1)."""


@damper.command(name="loop")
@click.option("--amplitude-mm", "amplitude_mm", type=float, required=True,
              help="Amplitude A of the relative displacement x(t) = A sin(2 pi f t), in mm (> 0).")
@click.option("--frequency-hz", "frequency_hz", type=float, required=True,
              help="Frequency f of the motion, in Hz (> 0).")
@click.option("--voltage", "voltages", callback=_voltage_list, required=True,
              help="Constant damper voltage(s) in V, comma-separated, within [u_min, u_max].")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), callback=check_output_dir, required=True,
              help="Output folder (created if missing).")
@click.option("--cycles", type=click.IntRange(min=1), default=3, show_default=True,
              help="Number of periods simulated (the plots show the last one).")
@click.option("--dt", type=float, default=1e-4, show_default=True,
              help="Largest integration step in s (the step is shortened to fit whole periods).")
@click.option("--params", "params_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="TOML/JSON parameter file; its damper.* entries override Table 1.")
def loop(amplitude_mm: float, frequency_hz: float, voltages: list[float], out_dir: Path,
         cycles: int, dt: float, params_file: Path | None) -> None:
    """Force loops under a prescribed sinusoidal stroke at constant voltage.

    Writes OUT/loop.csv (time_s, x_m, v_m_s, voltage_v, force_n; the voltages stacked) and
    OUT/force_displacement.png, OUT/force_velocity.png (last full cycle, one curve per voltage).
    """
    from seattune.model import damper as model
    from seattune.model.parameters import ParameterSet, read_parameter_values

    if not math.isfinite(amplitude_mm) or amplitude_mm <= 0:
        raise click.BadParameter(f"{amplitude_mm} mm: the amplitude must be a positive number",
                                 param_hint="--amplitude-mm")
    if not math.isfinite(frequency_hz) or frequency_hz <= 0:
        raise click.BadParameter(f"{frequency_hz} Hz: the frequency must be a positive number",
                                 param_hint="--frequency-hz")
    period = 1.0 / frequency_hz
    if not math.isfinite(dt) or dt <= 0 or dt > period / 20:
        raise click.BadParameter(f"{dt} s: the step must be positive and at most 1/20 of the "
                                 f"period ({period / 20:g} s)", param_hint="--dt")
    if cycles * period / dt > _MAX_STEPS:
        raise click.BadParameter(f"{cycles} cycles at dt = {dt:g} s need "
                                 f"{cycles * period / dt:.3g} steps per voltage (at most "
                                 f"{_MAX_STEPS:g}): use a larger --dt or fewer --cycles",
                                 param_hint="--dt")

    values = {}
    if params_file is not None:
        values = {k: v for k, v in read_parameter_values(params_file).items()
                  if k.startswith("damper.")}
    params = ParameterSet(model.PARAMETERS, values, origin=str(params_file or "defaults"))
    u_min, u_max = params["damper.u_min"], params["damper.u_max"]
    for v in voltages:
        if not u_min <= v <= u_max:
            raise click.BadParameter(f"{v:g} V is outside the damper's range "
                                     f"[u_min, u_max] = [{u_min:g}, {u_max:g}] V",
                                     param_hint="--voltage")

    runs = []
    for v in voltages:
        try:
            runs.append(model.loop_simulation(params, amplitude_mm * 1e-3, frequency_hz, v,
                                              dt=dt, cycles=cycles))
        except ValueError as exc:  # bad parameter combination: report, do not trace back
            raise InputError(str(params_file or "damper parameters"), str(exc)) from exc

    out_dir.mkdir(parents=True, exist_ok=True)
    rows = (tuple(f"{run[c][i]:.10g}" for c in LOOP_COLUMNS)
            for run in runs for i in range(run["time_s"].size))
    write_csv(out_dir / "loop.csv", LOOP_COLUMNS, rows)
    for name, fig in plot_loops(runs, voltages, (cycles - 1) * period, amplitude_mm, frequency_hz).items():
        save_figure(fig, out_dir / name, dpi=120)
    click.echo(f"wrote {out_dir / 'loop.csv'}, force_displacement.png, force_velocity.png "
               f"({len(voltages)} voltage(s), {runs[0]['time_s'].size} samples each)")


def plot_loops(runs: list[dict], voltages: list[float], t_last: float, amplitude_mm: float,
               frequency_hz: float) -> dict[str, "Figure"]:
    """Force against displacement and against velocity over the last full cycle.

    Returns {file name: Figure}; the titles give the amplitude and frequency of the stroke,
    one curve per voltage, labelled in the legend.
    """
    from matplotlib.figure import Figure

    figures = (("force_displacement.png", "x_m", 1e3, "relative displacement x (mm)", "force-displacement"),
               ("force_velocity.png", "v_m_s", 1.0, "relative velocity dx/dt (m/s)", "force-velocity"))
    out = {}
    for name, key, scale, label, kind in figures:
        fig = Figure(figsize=(6.4, 4.8), constrained_layout=True)
        ax = fig.add_subplot()
        for run, v in zip(runs, voltages):
            last = run["time_s"] >= t_last - 1e-12
            ax.plot(run[key][last] * scale, run["force_n"][last] * 1e-3, label=f"{v:g} V")
        ax.set_xlabel(label)
        ax.set_ylabel("damper force F (kN), tension positive")
        ax.set_title(f"MR damper (modified Bouc-Wen, Table 1), {kind} loop\n"
                     f"x(t) = A sin(2 pi f t), A = {amplitude_mm:g} mm, f = {frequency_hz:g} Hz: last cycle",
                     fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(title="voltage")
        out[name] = fig
    return out
