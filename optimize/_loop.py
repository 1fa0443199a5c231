"""One worker's trial loop: ask inside the budget lock, evaluate under a heartbeat, tell.

Optuna's ``Study.optimize`` asks for its trials where no lock can reach, so the exact budget of
:mod:`seattune.optimize._budget` needs the ask-and-tell interface instead. Per trial this loop
does what ``optimize`` does: on a storage with a heartbeat, Optuna's
``optuna.storages.fail_stale_trials`` (trials whose heartbeat is older than the grace period
become FAIL and the storage's ``RetryFailedTrialCallback`` re-queues them), then ``ask`` (which
takes a WAITING trial first), a thread recording the trial's heartbeat while it is evaluated,
and ``tell`` with the values, or with FAIL when the objective raised (pruned: PRUNED).

When the budget is full but trials are still RUNNING, a worker on a heartbeat storage waits
(looking again every second) instead of leaving: if such a trial's worker has died, the
heartbeat check fails it, its retry is queued and this worker runs it, so the study ends with
its full count of finished trials even when a worker is lost near the end. On a journal file
(no heartbeat) the worker leaves; the next run fails the trials left RUNNING.

A stop signal (:mod:`seattune.optimize._signals`) interrupts the objective, never a storage
call: the trial is told FAIL with the reason (user attribute ``error``) and the loop ends.
"""

from __future__ import annotations

import datetime
import logging
import threading
import time
import warnings
from typing import Callable

import optuna
from optuna.trial import TrialState

from seattune.optimize import _signals
from seattune.optimize._budget import BudgetLock, room_and_running

WAIT_POLL_S = 1.0
_trial_log = logging.getLogger("optuna.study.study")  # follows Optuna's verbosity, like its own lines


def heartbeat_interval(storage) -> int | None:
    """The storage's heartbeat interval in seconds (None: no heartbeat, e.g. a journal file)."""
    get = getattr(storage, "get_heartbeat_interval", None)
    return get() if get is not None else None


class _Heartbeat:
    """Record ``trial_id``'s heartbeat every ``interval`` seconds until the block ends."""

    def __init__(self, storage, trial_id: int, interval: int | None):
        self._storage, self._trial_id, self._interval = storage, trial_id, interval
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)

    def _beat(self) -> None:
        while not self._stop.wait(self._interval):
            self._storage.record_heartbeat(self._trial_id)

    def __enter__(self):
        if self._interval is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._interval is not None:
            self._stop.set()
            self._thread.join()


def _worth_waiting_for(trial, storage, interval: int) -> bool:
    """Whether a RUNNING trial will end (finish, or be failed by the heartbeat check).

    A trial with the ``worker`` attribute has recorded a heartbeat, so it will. One without it
    is either a trial just asked for, or one whose worker died between the ask and the first
    beat: Optuna never finds such a trial stale, so it is waited for only within the grace
    period of its start, then left RUNNING (it still counts against the budget)."""
    if "worker" in trial.user_attrs or trial.datetime_start is None:
        return True
    grace = getattr(storage, "grace_period", None) or 2 * interval
    return (datetime.datetime.now() - trial.datetime_start).total_seconds() < grace + interval


def run_trials(ostudy: optuna.Study, objective: Callable, *, storage, lock: BudgetLock, total: int | None,
               timeout_s: float | None, worker: str = "", catch: tuple = (),
               on_trial: Callable | None = None) -> int:
    """Run trials until the study holds ``total`` (exactly, across all workers) or ``timeout_s``
    passes; returns the number this worker ran. Each trial records ``worker`` (user attribute
    ``worker``: host, process and ordinal). An exception not in ``catch`` fails the trial and
    is raised, as in ``Study.optimize``."""
    interval = heartbeat_interval(storage)
    start = time.monotonic()
    ran = 0
    while timeout_s is None or time.monotonic() - start < timeout_s:
        _signals.check()
        with lock.held(), warnings.catch_warnings():
            # this loop records the heartbeat itself: Optuna's warning that heartbeats need
            # Study.optimize does not apply
            warnings.filterwarnings("ignore", message="Heartbeat of storage is supposed to be used")
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            if interval is not None:
                optuna.storages.fail_stale_trials(ostudy)
            room, running = room_and_running(ostudy, total)
            if room:
                trial = ostudy.ask()
                if interval is not None:  # a worker killed before its first beat would never look stale
                    storage.record_heartbeat(trial._trial_id)
                trial.set_user_attr("worker", worker)  # after the first beat: see _worth_waiting_for
        if not room:
            if interval is None or not any(_worth_waiting_for(t, storage, interval) for t in running):
                break
            time.sleep(min(interval, WAIT_POLL_S))  # a RUNNING trial may be a dead worker's: look again
            continue
        values, state, error = None, None, None
        with _Heartbeat(storage, trial._trial_id, interval):
            try:
                with _signals.evaluating():
                    values = objective(trial)
            except optuna.TrialPruned:
                state = TrialState.PRUNED
            except (Exception, KeyboardInterrupt, _signals.Interrupted) as exc:
                state, error = TrialState.FAIL, exc
                if not isinstance(exc, Exception):  # a stop signal: say so in the trial
                    trial.set_user_attr("error", str(exc) or type(exc).__name__)
                elif "error" not in trial.user_attrs:  # every failure this loop makes names its reason
                    trial.set_user_attr("error", f"{type(exc).__name__}: {exc}")
        frozen = ostudy.tell(trial, values) if state is None else ostudy.tell(trial, state=state)
        ran += 1
        if frozen.state == TrialState.COMPLETE:
            _trial_log.info("Trial %d finished with values %s and parameters %s.", frozen.number, frozen.values,
                            frozen.params)
        else:
            _trial_log.warning("Trial %d %s with parameters %s: %r", frozen.number,
                               "pruned" if frozen.state == TrialState.PRUNED else "failed", frozen.params, error)
        if on_trial is not None:
            on_trial(ostudy)
        if error is not None and not isinstance(error, catch):
            raise error
    return ran
