"""``seattune pulses``: list, export and plot crash pulses (Table A1 library or user files)."""

from __future__ import annotations

import json
import logging
import math
import re
from pathlib import Path

import click

from seattune.cli._common import check_output_dir, check_output_file
from seattune.errors import InputError
from seattune.pulses import Pulse, pulse_metrics, resolve_pulses, write_pulse_csv
from seattune.pulses.library import G, check_rate

log = logging.getLogger(__name__)

_spec_option = click.option(
    "--pulses", "spec", default="all", show_default=True, metavar="SPEC",
    help="Pulses: 'all', library names or numbers (SN16,TR24 or 10,12), a pulse CSV file, "
         "a folder of CSV files or a TOML pulse set.",
)


def _check_rate(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    try:
        return None if value is None else check_rate(value, "--rate")
    except InputError as exc:
        raise click.BadParameter(exc.problem) from None


_rate_option = click.option(
    "--rate", "rate_hz", type=float, default=None, metavar="HZ", callback=_check_rate,
    help="Sample rate in Hz. Library pulses default to 10000; files keep their own rate unless given.",
)


@click.group("pulses")
def pulses() -> None:
    """Crash pulses: the 23 pulses of Table A1 and user pulse files (SI units, forward positive)."""


@pulses.command("list")
@_rate_option
@_spec_option
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list instead of a table.")
def list_pulses(rate_hz: float | None, spec: str, as_json: bool) -> None:
    """Table of pulses with am50 (g), apeak (g) and delta-V (km/h) computed from the samples."""
    rows = []
    for p in resolve_pulses(spec, rate_hz):
        m = pulse_metrics(p)
        rows.append({"number": p.number, "name": p.name, "family": p.family, "rate_hz": p.rate_hz,
                     "duration_s": p.duration_s, "am50_g": m.am50_g, "apeak_g": m.apeak_g,
                     "delta_v_kmh": m.delta_v_kmh, "source": p.source})
    if as_json:
        click.echo(json.dumps(rows, indent=2, allow_nan=False))
        return
    click.echo(f"{'no':>3}  {'name':<10} {'family':<6} {'am50 g':>7} {'apeak g':>8} {'dV km/h':>8}")
    for r in rows:
        number = "-" if r["number"] is None else str(r["number"])
        click.echo(f"{number:>3}  {r['name']:<10} {r['family']:<6} {r['am50_g']:7.2f} "
                   f"{r['apeak_g']:8.2f} {r['delta_v_kmh']:8.2f}")


def _file_stem(name: str) -> str:
    """A safe file name for a pulse name (letters, digits, ``.``, ``_``, ``-``)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name).strip(".") or "pulse"


@pulses.command("export")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path), callback=check_output_dir,
              help="Folder to write <NAME>.csv files into (created if missing).")
@_rate_option
@_spec_option
def export_pulses(out_dir: Path, rate_hz: float | None, spec: str) -> None:
    """Write each pulse to OUT/<NAME>.csv with header time_s,accel_m_s2 (SI units)."""
    selected = resolve_pulses(spec, rate_hz)
    stems = [_file_stem(p.name) for p in selected]
    if len({s.lower() for s in stems}) != len(stems):
        raise InputError("--pulses", f"pulse names {stems} give clashing file names")
    for p, stem in zip(selected, stems):
        path = out_dir / f"{stem}.csv"
        write_pulse_csv(path, p)
        log.info("wrote %s (%d samples at %g Hz)", path, p.time_s.size, p.rate_hz)
    click.echo(f"wrote {len(selected)} pulse file(s) to {out_dir}")


def _figure(selected: list[Pulse]):
    """A grid of subplots, one per pulse, in g against ms (as the paper's Figure 7)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ncols = min(4, len(selected))
    nrows = math.ceil(len(selected) / ncols)
    fig = Figure(figsize=(3.0 * ncols, 1.9 * nrows + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
    for ax, p in zip(axes, selected):
        m = pulse_metrics(p)
        ax.plot(p.time_s * 1e3, p.accel_m_s2 / G, lw=1.2)
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.text(0.97, 0.92, f"{p.name}\nΔV {m.delta_v_kmh:.1f} km/h", transform=ax.transAxes,
                ha="right", va="top", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.5)
    for ax in axes[len(selected):]:
        ax.set_visible(False)
    fig.supxlabel("time after T0 (ms)")
    fig.supylabel("acceleration (g)")
    return fig


@pulses.command("plot")
@click.option("--out", "out_file", required=True, callback=check_output_file, type=click.Path(dir_okay=False, path_type=Path),
              help="Image file to write (format from the suffix: .png, .pdf, .svg).")
@_rate_option
@_spec_option
def plot_pulses(out_file: Path, rate_hz: float | None, spec: str) -> None:
    """Plot the pulses as a grid of subplots (name and delta-V in each one's upper right)."""
    from seattune._io import save_figure

    selected = resolve_pulses(spec, rate_hz)
    fig = _figure(selected)
    formats = fig.canvas.get_supported_filetypes()
    if out_file.suffix.lstrip(".").lower() not in formats:
        raise InputError("--out", f"{str(out_file)!r}: unsupported image type; expected one of "
                                  + ", ".join("." + f for f in sorted(formats)))
    save_figure(fig, out_file, dpi=150)
    click.echo(f"wrote {out_file} ({len(selected)} pulses)")
