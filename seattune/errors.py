"""The exception types of seattune, one tree under :class:`SeattuneError`.

- :class:`InputError`: bad user input (a file, a parameter, a study, a CLI argument);
- :class:`Fault`: a run stopped by a fault (a stop signal, a full disk, a lost worker);
- :class:`SimulationError`: an integration that produced non-finite values.

Every message is one line that names where the problem came from (a file and line, or a key),
the value found and what was expected, so a user can fix it without reading code. The command
line shows any ``SeattuneError`` as that line with exit status 2; a library user catches
``SeattuneError`` for all of them. ``InputError`` is also a ``ValueError`` and
``SimulationError`` a ``RuntimeError``, for code written against the built-in types.
"""

from __future__ import annotations

__all__ = ["SeattuneError", "InputError", "Fault", "SimulationError"]


class SeattuneError(Exception):
    """Base class of every error seattune raises on purpose (the CLI prints it as one line)."""


class _Located(SeattuneError):
    """An error with a place: ``where`` (a file with line, or a key) and ``problem`` (what is
    wrong, naming the value found and what was expected); shown as ``where: problem``."""

    def __init__(self, where: str, problem: str):
        self.where = str(where)
        self.problem = problem
        super().__init__(f"{self.where}: {problem}")

    def __reduce__(self):
        # pickled by its two fields: a worker process (joblib, Dask) raising one hands the
        # parent the same error, where the default (one message argument) fails to unpickle
        return type(self), (self.where, self.problem)


class InputError(_Located, ValueError):
    """Bad user input: a file, a parameter, a study definition or a CLI argument.

    Parameters
    ----------
    where:
        The file (with line where known) or the key the bad value came from.
    problem:
        What is wrong, naming the value found and what was expected.
    """


class Fault(_Located):
    """A run stopped by a fault rather than by bad input: a stop signal, a full disk, a worker
    lost. Shown the same way (one line naming the file or the cause, exit status 2); what was
    completed before it is kept. Not an ``InputError``: nothing the user gave was wrong."""


class SimulationError(SeattuneError, RuntimeError):
    """The integration produced non-finite values (a blown-up simulation).

    The message is one line: the pulse, the time of the first non-finite state and the likely
    cause (see :func:`seattune.simulation.simulator.likely_causes`). Defined here, not with the
    simulator, so the command line can catch it without importing CasADi."""
