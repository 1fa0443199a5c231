"""Stopping a run on SIGTERM or SIGINT: every worker stops, the trials it was evaluating are
recorded as failed with the reason, and the command exits non-zero.

Inside :func:`stop_on_signals` the two signals (and a worker's :data:`PARENT_DIED`) do not interrupt Optuna's storage calls (a
record half-written, a trial told twice): they only note the request, and raise
:class:`Interrupted` at once where that is safe -- while a trial's objective is being evaluated
(:func:`evaluating`) -- or at the next check (:func:`check`). The trial loop then tells the
trial FAIL with the reason. Worker processes also ask the kernel for :data:`PARENT_DIED` when
their parent dies (Linux ``PR_SET_PDEATHSIG``), so a SIGKILLed command leaves no orphans running;
their trials then record that the command died, not a SIGTERM nobody sent.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
# what the kernel sends a worker when its command dies: a signal of its own, so that the trial
# records what happened (a SIGTERM could be anyone's; the parent's pid cannot tell, since the
# kernel may send it while the dying command still has threads)
PARENT_DIED = signal.SIGUSR2
_state = {"signum": None, "evaluating": False, "parent": None}


class Interrupted(BaseException):
    """A stop signal arrived (a BaseException, like KeyboardInterrupt: ``except Exception`` in
    library code must not swallow it). Its text is what the interrupted trial records: the
    signal, or, for the SIGTERM a worker gets when its command dies, that the command died."""

    def __init__(self, signum: int):
        self.signum = signum
        if signum == PARENT_DIED and _state["parent"] is not None:
            text = f"stopped: the seattune command (process {_state['parent']}) that started this worker died"
        else:
            text = f"interrupted by {signal.Signals(signum).name}"
        super().__init__(text)


def _handler(signum, frame) -> None:
    _state["signum"] = _state["signum"] or signum
    if _state["evaluating"]:
        _state["evaluating"] = False
        raise Interrupted(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Turn SIGTERM and SIGINT into a stop request for this block (main thread only; elsewhere
    a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    watched = STOP_SIGNALS + ((PARENT_DIED,) if _state["parent"] is not None else ())
    old = {s: signal.signal(s, _handler) for s in watched}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def stops_as_fault(where: str, what: str) -> Iterator[None]:
    """:func:`stop_on_signals` for a run that a stop signal ends with a
    :class:`~seattune.errors.Fault`: one line ``where: <the signal>: what`` (what was kept, how to
    go on)."""
    from seattune.errors import Fault

    try:
        with stop_on_signals():
            yield
    except Interrupted as exc:
        raise Fault(where, f"{exc}: {what}") from None


def requested() -> int | None:
    """The stop signal received so far, if any."""
    return _state["signum"]


def check() -> None:
    """Raise :class:`Interrupted` if a stop signal has arrived."""
    if _state["signum"] is not None:
        raise Interrupted(_state["signum"])


@contextlib.contextmanager
def evaluating() -> Iterator[None]:
    """A block a stop signal may interrupt at once (a trial's objective)."""
    check()
    _state["evaluating"] = True
    try:
        yield
    finally:
        _state["evaluating"] = False


def die_with_parent(parent: int) -> None:
    """Ask for :data:`PARENT_DIED` when the parent process (pid ``parent``) dies (Linux; elsewhere
    nothing happens); :func:`stop_on_signals` then stops on it like on SIGTERM, and the
    interrupted trial records that the command died."""
    _state["parent"] = parent
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(PARENT_DIED), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass
