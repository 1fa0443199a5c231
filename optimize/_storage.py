"""Optuna storages of a run: open one from a URL or a journal path, and the file locks that keep
a journal or SQLite file to one run and its workers.

Shared by :mod:`seattune.optimize._runner` (the run) and :mod:`seattune.optimize._workers`
(its worker processes), which import it and not each other's storage code.
"""

from __future__ import annotations

import contextlib
import fcntl
import warnings
from pathlib import Path

import optuna

from seattune import _secrets
from seattune.errors import InputError

HEARTBEAT_INTERVAL_S = 10
GRACE_PERIOD_S = 30
SCHEMA_LOCK_KEY = 0x5EA7_7E5C  # the advisory lock serialising the creation of Optuna's tables


def redact(url: str) -> str:
    """``url`` with its password (if any) replaced by ``***``, for messages and logs."""
    return _secrets.redact(url)


def open_storage(url: str, *, heartbeat: bool = True, heartbeat_interval_s: int | None = None,
                 grace_period_s: int | None = None):
    """An Optuna storage for ``url``: a path (journal file), or an RDB URL. PostgreSQL and MySQL
    storages get the heartbeat (``heartbeat=False``: read-only use) and the retry of stale trials."""
    _secrets.remember(url)
    if _secrets.ambiguous_password(url):
        raise InputError("--storage", f"{redact(url)}: the password holds an '@': percent-encode it as %40 "
                                      "(and ':' as %3A, '/' as %2F), as in any URL")
    if "://" not in url:
        from optuna.storages.journal import JournalFileOpenLock, JournalStorage

        from seattune.optimize._journal_backend import CheckedJournalBackend

        Path(url).parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(CheckedJournalBackend(url, lock_obj=JournalFileOpenLock(url)))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            kwargs = {}
            if url.startswith(("postgresql", "mysql")) and heartbeat:
                # Optuna >= 4.9 names it RetryHeartbeatStaleTrialCallback (the old name warns)
                retry = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", None)
                if retry is None:
                    kwargs["failed_trial_callback"] = optuna.storages.RetryFailedTrialCallback(max_retry=1)
                else:
                    kwargs["heartbeat_stale_trial_callback"] = retry(max_retry=1)
                kwargs.update(heartbeat_interval=heartbeat_interval_s or HEARTBEAT_INTERVAL_S,
                              grace_period=grace_period_s or GRACE_PERIOD_S)
            with _schema_lock(url):
                return optuna.storages.RDBStorage(url, **kwargs)
    except ModuleNotFoundError as exc:
        raise InputError("--storage", f"{redact(url)}: the database driver {exc.name!r} is not installed "
                                      "(for PostgreSQL: pip install 'seattune[distributed]')") from None
    except Exception as exc:  # SQLAlchemy's errors: a bad URL, a server that does not answer, a refused login
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError("--storage", f"{redact(url)}: cannot open the storage: {_secrets.scrub(first)}") from None


@contextlib.contextmanager
def _schema_lock(url: str):
    """On PostgreSQL, one process at a time creates Optuna's tables: workers started together on
    a fresh database would otherwise race in CREATE TABLE (a unique-constraint error)."""
    if not url.startswith("postgresql"):
        yield
        return
    import sqlalchemy
    from sqlalchemy.pool import NullPool

    engine = sqlalchemy.create_engine(url, poolclass=NullPool)
    try:
        with engine.connect() as conn:
            conn.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": SCHEMA_LOCK_KEY})
            try:
                yield
            finally:
                conn.execute(sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), {"k": SCHEMA_LOCK_KEY})
                conn.commit()
    finally:
        engine.dispose()


@contextlib.contextmanager
def sole_run(storage_url: str, *, keep_lock_files: bool = True):
    """Hold a journal or SQLite file for this run alone: failing the trials left RUNNING there is
    safe only while no other command works on it. RDB servers need no such hold (heartbeat).
    ``keep_lock_files=False`` (a one-off command on a file): the lock files it had to create are
    removed after."""
    if "://" in storage_url and not storage_url.startswith("sqlite:///"):
        yield
        return
    path = Path(storage_url if "://" not in storage_url else storage_url[len("sqlite:///"):])
    lock = path.with_name(path.name + ".run-lock")
    made = [] if keep_lock_files else [p for p in (lock, workers_lock(path)) if not p.exists()]
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a+b") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError("--storage", f"{storage_url}: another `seattune tune` is running on this file; "
                                          "use --n-jobs for more processes, or a postgresql:// storage for several "
                                          "commands") from None
        try:
            if not _workers_gone(path):
                raise InputError("--storage", f"{storage_url}: worker processes of an earlier `seattune tune` are "
                                              "still running on this file; wait for them or stop them (kill PID)")
            yield
        finally:
            for p in made:  # while still held: a command that opened it meanwhile was refused
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
            fcntl.flock(fh, fcntl.LOCK_UN)


def workers_lock(path: str | Path) -> Path:
    """The file each worker process holds (shared) while it works on the journal or SQLite file
    ``path``: a run takes it exclusively for a moment to see that no worker is left."""
    path = Path(path)
    return path.with_name(path.name + ".workers-lock")


def _workers_gone(path: Path) -> bool:
    with open(workers_lock(path), "a+b") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        fcntl.flock(fh, fcntl.LOCK_UN)
        return True
