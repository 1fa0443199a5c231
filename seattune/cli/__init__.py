"""The ``seattune`` command line: one sub-module per command group.

Each sub-module defines one click command or group named like the module; ``main`` collects
them. Bad input raises :class:`seattune.errors.InputError`, shown as a one-line error with exit
status 2, never a traceback; so are a simulation that blows up (it names the pulse and the likely
parameter or option) and a file-system error on a named file (a read-only or missing folder, an
unreadable file), in every command.
"""

from __future__ import annotations

import errno
import importlib
import logging
import sys

import click

from seattune import __version__
from seattune._secrets import install_log_filter, scrub
from seattune.errors import SeattuneError

# (module, attribute) of each command; a module that is not there yet is skipped.
_COMMANDS = [
    ("pulses", "pulses"),
    ("criteria", "criteria"),
    ("damper", "damper"),
    ("simulate", "simulate"),
    ("calibrate", "calibrate"),
    ("evaluate", "evaluate"),
    ("tune", "tune"),
    ("tune", "status"),
    ("tune", "repair_journal"),
    ("pareto", "pareto"),
    ("export", "export"),
    ("export_controller", "export_controller"),
    ("bench", "bench"),
    ("bench_storage", "bench_storage"),
    ("sensitivity", "sensitivity"),
    ("mechanisms", "mechanisms"),
    ("validate", "validate"),
]


class _Group(click.Group):
    """Turn bad input, faults, blown-up simulations and file-system errors on named files into
    one-line CLI errors (exit status 2) instead of tracebacks, scrubbed of passwords."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except BrokenPipeError:
            _quiet_stdout()
            ctx.exit(0)  # the reader (``| head -1``) has what it wanted: not an error
        except SeattuneError as exc:
            raise click.UsageError(scrub(str(exc)), ctx=None) from None
        except OSError as exc:
            if exc.filename is None:
                raise
            raise click.UsageError(scrub(_os_error_message(exc)), ctx=None) from None


def _quiet_stdout() -> None:
    """Point standard output at the null device once its reader has closed the pipe, so that
    the flush at exit writes nowhere instead of printing a second BrokenPipeError."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real file descriptor (a test runner's buffer)
        pass
    finally:
        os.close(devnull)


def _os_error_message(exc: OSError) -> str:
    """One line naming the file, what the system said and what is expected."""
    name = exc.filename if exc.filename2 is None else f"{exc.filename} -> {exc.filename2}"
    reason = exc.strerror or type(exc).__name__
    return (f"{name}: {reason} (errno {errno.errorcode.get(exc.errno, exc.errno)}); expected a path "
            "whose folder exists, is writable and has free space, or a readable file")


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="seattune")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only warnings and errors.")
def cli(verbose: int, quiet: bool) -> None:
    """Simulate and tune semiactive anti-whiplash car seats (Kaya & Himmetoglu 2024)."""
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    logging.captureWarnings(True)  # library warnings go through logging (and its password filter)
    install_log_filter()
    import optuna

    optuna.logging.set_verbosity(logging.INFO if verbose else logging.WARNING)


for _module, _attr in _COMMANDS:
    try:
        _mod = importlib.import_module(f"seattune.cli.{_module}")
    except ModuleNotFoundError as _exc:
        if _exc.name != f"seattune.cli.{_module}":
            raise
        continue
    cli.add_command(getattr(_mod, _attr))


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="seattune")
