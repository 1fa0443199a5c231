"""An exact trial budget for workers that share one storage, however many and wherever they run.

Optuna's ``n_trials`` is per process and ``MaxTrialsCallback`` checks the count only after a
trial ends, so independent workers (one ``seattune tune`` per machine) overshoot: two workers
that finish together both see room for one more trial and both start one. Here each worker
creates (asks for) its trials inside a short critical section held across all workers -- a
PostgreSQL advisory lock taken through the storage's own database for an RDB storage, an
``flock`` on a file beside a journal or SQLite file -- in which it fails stale trials (the
heartbeat check), counts the study's trials and asks for a new one only if the budget has room.
The lock covers the ask alone, never the evaluation. The same section hands each worker that
joins a study the next worker ordinal (a study attribute), from which its sampler seed follows.

What counts: every trial of the study, except a trial left RUNNING by a dead worker that the
heartbeat failed and Optuna's ``RetryFailedTrialCallback`` re-queued: the retry takes its place
(the original stays FAIL, with the retry's ``retry_history`` naming it). A trial whose
simulation failed, or that was failed without a retry (journal storage, on resume), counts.
A WAITING trial (enqueued, or a retry) is already counted, so it is run even when the count has
reached the budget.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import logging
import threading
from pathlib import Path
from typing import Iterator

import optuna
from optuna.trial import TrialState

log = logging.getLogger(__name__)

WORKERS_ATTR = "workers_joined"


def budget_used(trials) -> int:
    """Trials that count against the budget (see the module docstring)."""
    retried = {n for t in trials for n in t.system_attrs.get("retry_history", ())}
    return sum(1 for t in trials if t.number not in retried)


def _lock_key(study_name: str) -> int:
    digest = hashlib.sha256(f"seattune-budget:{study_name}".encode()).digest()
    return int.from_bytes(digest[:8], "big", signed=True)  # pg advisory locks take a bigint


class BudgetLock:
    """The critical section around trial creation, across every worker of one study."""

    def __init__(self, storage_url: str, storage, study_name: str):
        self.study_name = study_name
        self._engine = None
        self._path: Path | None = None
        self._thread_lock = threading.Lock()  # no other process to exclude (in-memory storages)
        if "://" not in storage_url:
            self._path = Path(storage_url).with_name(Path(storage_url).name + ".budget-lock")
        elif storage_url.startswith("sqlite:///"):
            self._path = Path(storage_url[len("sqlite:///"):] + ".budget-lock")
        elif storage_url.startswith("postgresql"):
            self._engine = storage.engine  # the RDBStorage's SQLAlchemy engine
        else:
            log.warning("storage %s: no lock across processes for this database; the trial budget is exact "
                        "within one command only (use postgresql:// or a journal file)", storage_url.split("://")[0])

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        if self._engine is not None:
            import sqlalchemy

            with self._engine.connect() as conn:
                conn.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": _lock_key(self.study_name)})
                try:
                    yield
                finally:
                    conn.execute(sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), {"k": _lock_key(self.study_name)})
                    conn.commit()
        elif self._path is not None:
            self._path.parent.mkdir(parents=True, exist_ok=True)
            with open(self._path, "a+b") as fh:  # one open file per holder: flock excludes threads too
                fcntl.flock(fh, fcntl.LOCK_EX)
                try:
                    yield
                finally:
                    fcntl.flock(fh, fcntl.LOCK_UN)
        else:
            with self._thread_lock:
                yield


def join(ostudy: optuna.Study, lock: BudgetLock) -> int:
    """The calling worker's ordinal on the study (0 for the first worker ever), taken atomically."""
    with lock.held():
        k = int(ostudy.user_attrs.get(WORKERS_ATTR, 0))
        ostudy.set_user_attr(WORKERS_ATTR, k + 1)
    return k


def has_room(ostudy: optuna.Study, total: int | None) -> bool:
    """Whether the study may run one more trial (call inside :meth:`BudgetLock.held`)."""
    return room_and_running(ostudy, total)[0]


def room_and_running(ostudy: optuna.Study, total: int | None) -> tuple[bool, list]:
    """Whether the study may run one more trial, and the trials RUNNING now."""
    trials = ostudy.get_trials(deepcopy=False)
    running = [t for t in trials if t.state == TrialState.RUNNING]
    if total is None:
        return True, running
    return budget_used(trials) < total or any(t.state == TrialState.WAITING for t in trials), running
