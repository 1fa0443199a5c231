"""Options and helpers shared by the commands."""

from __future__ import annotations

import math
from pathlib import Path

import click

from seattune.model.seats import SEATS, seat_kind

from seattune._io import output_target
from seattune.errors import InputError

class FiniteFloat(click.FloatRange):
    """A float option that must be a finite number (NaN and infinities are refused) in an
    optional range; ``click.FloatRange`` alone lets ``nan`` through, since every comparison
    with NaN is false."""

    name = "finite float"

    def convert(self, value, param, ctx):
        number = click.FLOAT.convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number; expected {self._describe_range()}"
                      if self.min is not None or self.max is not None
                      else f"{value!r} is not a finite number", param, ctx)
        return super().convert(number, param, ctx)


NON_NEGATIVE = FiniteFloat(min=0.0)
"""A finite float >= 0 (thresholds, durations)."""
POSITIVE = FiniteFloat(min=0.0, min_open=True)
"""A finite float > 0 (amplitudes, frequencies, steps)."""

def check_storage(ctx, param, value: str | None) -> str | None:
    """A ``--storage`` callback for journal-file paths (no ``scheme://``): never a folder, and in
    a folder that exists (``tune`` creates the file, not its folder: a typo in the folder is an
    error, not a new journal somewhere unexpected); for the commands that read a study (all but
    ``tune``), an existing file."""
    if value is None or "://" in value:
        return value
    path = Path(value)
    if path.is_dir():
        raise click.BadParameter(f"{value!r} is a folder; expected a journal file path such as "
                                 f"{path / 'journal.log'}", param=param)
    if ctx.command.name == "tune" and not path.exists() and not path.parent.is_dir():
        raise click.BadParameter(f"{value!r}: the folder {str(path.parent)!r} does not exist; expected a journal "
                                 "file path in an existing folder (create the folder first)", param=param)
    if ctx.command.name != "tune" and not path.exists():
        where = "" if path.parent.is_dir() else f" (the folder {str(path.parent)!r} does not exist either)"
        raise click.BadParameter(f"{value!r}: no such journal file{where}; expected the storage of a study "
                                 "run with `seattune tune`", param=param)
    return value


def check_output_file(ctx, param, value):
    """An output-file option's callback: a path that exists and is not a regular file (a device
    such as /dev/null, a FIFO, a folder), or a link to one, is refused at once, before any
    simulation runs (the writer refuses it too: seattune._io.output_target)."""
    if value is not None:
        try:
            output_target(value)
        except InputError as exc:
            raise click.BadParameter(f"{str(value)!r} {exc.problem}", param=param) from None
    return value


def check_output_dir(ctx, param, value):
    """An output-folder option's callback: refused at once, before any simulation runs, where the
    path or the nearest of its parents that exists is not a folder (it could never be created)."""
    if value is not None:
        path = Path(value)
        existing = next((q for q in (path, *path.parents) if q.exists()), None)
        if existing is not None and not existing.is_dir():
            what = "is" if existing == path else f"is inside {str(existing)!r}, which is"
            raise click.BadParameter(f"{str(value)!r} {what} not a folder: expected a folder to write into",
                                     param=param)
    return value


SEAT = click.option("--seat", type=click.Choice(list(SEATS)), default="passive", show_default=True,
                    help="Seat model: " + "; ".join(f"{k.name}, {k.description}" for k in SEATS.values()) + ".")
PARAMS = click.option("--params", "params_file", type=click.Path(exists=True, dir_okay=False, path_type=Path),
                      default=None, help="Parameter file (TOML or JSON) overriding the model defaults.")


def _controller_choices() -> list[str]:
    from seattune.model.controllers import CONTROLLERS

    return sorted(CONTROLLERS)


CONTROLLER = click.option(
    "--controller", default=None, type=click.Choice(_controller_choices()),
    help="Controller of the semiactive seat (default: paper): paper (AKPC + computed torque + (16)), "
         "onoff (u_max once the seat-pan slides), skyhook (c_sky x absolute seat-pan velocity, (16)).")


def _occupant_choices() -> list[str]:
    from seattune.model.occupant import occupant_names

    return list(occupant_names())


OCCUPANT = click.option(
    "--occupant", default="m50", show_default=True, type=click.Choice(_occupant_choices()),
    help="Occupant (model/occupants/<name>.toml): m50 (the paper's 50th-percentile male, the only calibrated "
         "one), f05 (5th-percentile female) or m95 (95th-percentile male), both scaled from m50, uncalibrated.")


def check_controller(seat: str, controller: str | None) -> str | None:
    """``controller`` for the semiactive seat; a usage error where it is given for the passive seat."""
    if controller is not None and not seat_kind(seat).controlled:
        raise click.BadParameter(f"{controller!r}: the {seat} seat has no controller; expected --seat semiactive",
                                 param_hint="--controller")
    return controller


def read_params(params_file: Path | None, seat: str, controller: str | None = None) -> dict[str, float]:
    """Values of a parameter file, validated against the declarations of the ``seat`` model
    (with ``controller`` for the semiactive seat; None: ``paper``)."""
    if params_file is None:
        return {}
    from seattune.model.parameters import read_seat_parameters

    return read_seat_parameters(params_file, seat, controller)
