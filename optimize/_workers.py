"""Worker processes of one ``seattune tune`` (``--n-jobs K``): start, watch, stop.

Each worker is a spawned process running the trial loop on the shared storage. It stops on
SIGTERM or SIGINT after recording the trial it was evaluating as failed with the reason
(:mod:`seattune.optimize._signals`), gets SIGTERM when the command dies (even by SIGKILL), and
holds the storage's workers lock (shared) while it lives, so that a later run on a journal file
is refused while one is left. A worker that dies of an error (a full disk) reports the reason
on a queue before it exits. The command stops every worker when it receives a stop signal and
reports a worker's failure as a :class:`~seattune.errors.Fault`: never exit 0 after a lost worker.
"""

from __future__ import annotations

import fcntl
import logging
import multiprocessing as mp
import os
import signal
import sys
import time

import optuna

from seattune.errors import Fault
from seattune.optimize import _signals

log = logging.getLogger(__name__)

POLL_S = 0.2
STOP_WAIT_S = 60.0  # how long stopping workers may take to record their trials before SIGKILL
EXIT_ERROR = 3


def _worker(study_file: str, study_text: str, seed: int, storage_url: str, total, timeout_s, heartbeat: tuple,
            verbosity: int | None, log_level: int, parent: int, errors) -> None:
    """A spawned worker process (its definition is the parent's text, whatever the file holds now,
    and the parent's seed, which ``tune --seed`` may have set instead of the file's)."""
    _signals.die_with_parent()
    if os.getppid() != parent:  # the command died before the request took effect
        sys.exit(_exit_code(signal.SIGTERM))
    from seattune import _secrets
    import dataclasses

    from seattune.optimize._runner import _work, workers_lock
    from seattune.optimize.study import load_study

    logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    logging.captureWarnings(True)
    _secrets.install_log_filter()
    if verbosity is not None:  # spawned workers start with Optuna's default verbosity
        optuna.logging.set_verbosity(verbosity)
    lock = None
    try:
        with _signals.stop_on_signals():
            if "://" not in storage_url or storage_url.startswith("sqlite:///"):
                lock = open(workers_lock(storage_url.removeprefix("sqlite:///")), "a+b")
                fcntl.flock(lock, fcntl.LOCK_SH)
            study = dataclasses.replace(load_study(study_file, text=study_text), seed=seed)
            _work(study, storage_url, total, timeout_s, heartbeat, progress=False)
    except _signals.Interrupted as exc:
        sys.exit(_exit_code(exc.signum))
    except Exception as exc:  # reported by the command as one line; the worker's trial stays for the next run
        text = f"{exc.filename}: {exc.strerror}" if isinstance(exc, OSError) and exc.filename else f"{exc}"
        errors.put((os.getpid(), f"{type(exc).__name__}: {_secrets.scrub(text)}"))
        sys.exit(EXIT_ERROR)
    finally:
        if lock is not None:
            lock.close()


def _exit_code(signum: int) -> int:
    return 128 + int(signum)


def run_processes(study, storage_url: str, total, timeout_s, heartbeat: tuple, n_jobs: int, bar) -> None:
    """Run ``n_jobs`` worker processes to the end of the budget (or a stop signal, or a failure)."""
    ctx = mp.get_context("spawn")
    errors = ctx.SimpleQueue()
    args = (str(study.path), study.stored, study.seed, storage_url, total, timeout_s, heartbeat, optuna.logging.get_verbosity(),
            logging.getLogger().getEffectiveLevel(), os.getpid(), errors)
    procs = [ctx.Process(target=_worker, args=args) for _ in range(n_jobs)]
    for p in procs:
        p.start()
    try:
        _watch(procs, bar, study, storage_url)
    finally:
        if bar is not None:
            bar.close()
    reasons = {}
    while not errors.empty():
        pid, reason = errors.get()
        reasons[pid] = reason
    lost = [p for p in procs if p.exitcode != 0]
    if lost:
        first = lost[0]
        why = reasons.get(first.pid) or (f"killed by {signal.Signals(-first.exitcode).name}" if first.exitcode < 0
                                         else f"exit status {first.exitcode}")
        raise Fault(str(study.path), f"{len(lost)} of {len(procs)} worker processes failed (worker {first.pid}: {why}); "
                                     "completed trials are kept; fix the cause and run the same command to resume")


def _watch(procs, bar, study, storage_url: str) -> None:
    """Wait for the workers; on a stop signal, stop them all and raise Interrupted."""
    from seattune.optimize._runner import open_storage

    ostudy = None
    while any(p.is_alive() for p in procs):
        if _signals.requested() is not None:
            _stop(procs)
            _signals.check()
        time.sleep(POLL_S)
        if bar is not None:
            try:
                ostudy = ostudy or optuna.load_study(study_name=study.name,
                                                     storage=open_storage(storage_url, heartbeat=False))
                bar.update_from(ostudy)
            except Exception:  # the bar is a convenience: a storage hiccup must not stop the run
                pass
    for p in procs:
        p.join()
    _signals.check()  # a signal that came as the last worker ended


def _stop(procs) -> None:
    for p in procs:
        if p.is_alive():
            p.terminate()  # SIGTERM: the worker fails its trial with the reason and exits
    deadline = time.monotonic() + STOP_WAIT_S
    for p in procs:
        p.join(max(deadline - time.monotonic(), 0.1))
        if p.is_alive():
            log.warning("worker %s did not stop within %.0f s: killed", p.pid, STOP_WAIT_S)
            p.kill()
            p.join()
