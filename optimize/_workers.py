"""Worker processes of one ``seattune tune`` (``--n-jobs K``): start, watch, stop.

Each worker is a spawned process running the trial loop on the shared storage. It stops on
SIGTERM or SIGINT after recording the trial it was evaluating as failed with the reason
(:mod:`seattune.optimize._signals`), stops the same way when the command dies (even by SIGKILL), and
holds the storage's workers lock (shared) while it lives, so that a later run on a journal file
is refused while one is left. A worker that dies of an error (a full disk) reports the reason
on a queue before it exits. The command stops every worker when it receives a stop signal and
reports a worker's failure as a :class:`~seattune.errors.Fault`: never exit 0 after a lost worker.
A worker killed without a chance to record anything (SIGKILL, the OOM killer) is noticed at the
next poll (:data:`POLL_S`): the command says so in one warning line (the worker's pid and
trial), marks that trial FAIL with the reason and starts a worker in its place, at most as many
times in a run as it has workers; the run then ends as any other.
"""

from __future__ import annotations

import dataclasses
import fcntl
import logging
import multiprocessing as mp
import os
import signal
import sys
import time
from pathlib import Path

import optuna

from seattune import _secrets
from seattune.errors import Fault
from seattune.optimize import _signals
from seattune.optimize._storage import open_storage, workers_lock
from seattune.optimize.study import load_study

log = logging.getLogger(__name__)

POLL_S = 0.2
STOP_WAIT_S = 60.0  # how long stopping workers may take to record their trials before SIGKILL
EXIT_ERROR = 3


def _worker(work, study_file: str, study_text: str, seed: int, storage_url: str, total, timeout_s, heartbeat: tuple,
            verbosity: int | None, log_level: int, parent: int, errors) -> None:
    """A spawned worker process running ``work`` (the run's trial loop,
    :func:`seattune.optimize._runner._work`, passed in so that this module need not import the
    run's; its definition is the parent's text, whatever the file holds now, and the parent's
    seed, which ``tune --seed`` may have set instead of the file's)."""
    _signals.die_with_parent(parent)
    if os.getppid() != parent:  # the command died before the request took effect
        sys.exit(_exit_code(signal.SIGTERM))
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
            work(study, storage_url, total, timeout_s, heartbeat, progress=False)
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


def run_processes(work, study, storage_url: str, total, timeout_s, heartbeat: tuple, n_jobs: int, bar) -> None:
    """Run ``n_jobs`` worker processes of ``work`` (a module-level function: the spawned process
    imports it by name) to the end of the budget (or a stop signal, or a failure)."""
    ctx = mp.get_context("spawn")
    errors = ctx.SimpleQueue()
    args = (work, str(study.path), study.stored, study.seed, storage_url, total, timeout_s, heartbeat, optuna.logging.get_verbosity(),
            logging.getLogger().getEffectiveLevel(), os.getpid(), errors)
    procs = [ctx.Process(target=_worker, args=args) for _ in range(n_jobs)]
    for p in procs:
        p.start()
    replaced = []
    try:
        _watch(procs, bar, study, storage_url, restart=lambda: _start(ctx, args), replaced=replaced, restarts=n_jobs)
    finally:
        if bar is not None:
            bar.close()
    reasons = {}
    while not errors.empty():
        pid, reason = errors.get()
        reasons[pid] = reason
    lost = [p for p in procs if p.exitcode != 0 and p not in replaced]
    if lost:
        first = lost[0]
        why = reasons.get(first.pid) or (f"killed by {signal.Signals(-first.exitcode).name}" if first.exitcode < 0
                                         else f"exit status {first.exitcode}")
        raise Fault(str(study.path), f"{len(lost)} of {len(procs)} worker processes failed (worker {first.pid}: {why}); "
                                     "completed trials are kept; fix the cause and run the same command to resume")


def _start(ctx, args):
    p = ctx.Process(target=_worker, args=args)
    p.start()
    return p


def _watch(procs, bar, study, storage_url: str, restart=None, replaced=None, restarts: int = 0) -> None:
    """Wait for the workers; on a stop signal, stop them all and raise Interrupted. A worker
    killed by a signal (it could record nothing: SIGKILL, the OOM killer) is noticed at the next
    poll: its trial is marked FAIL with the reason, and a new worker takes its place (at most
    ``restarts`` times in a run; after that the others go on, as the warning says)."""
    ostudy, handled, replaced = None, [], replaced if replaced is not None else []
    while any(p.is_alive() for p in procs):
        if _signals.requested() is not None:
            _stop(procs)
            _signals.check()
        time.sleep(POLL_S)
        for p in [p for p in procs if p.exitcode is not None and p.exitcode < 0 and p not in handled]:
            handled.append(p)
            held = _fail_trials_of(p, study, storage_url)
            what = f"while running trial {', '.join(map(str, held))}: marked FAIL" if held else "between trials"
            if restart is not None and len(replaced) < restarts:
                replaced.append(p)
                procs.append(restart())
                then = f"started worker {procs[-1].pid} in its place"
            else:
                then = f"going on with {sum(q.is_alive() for q in procs)} worker(s)"
            log.warning("worker process %s died (killed by %s) %s; %s", p.pid, _signal_name(-p.exitcode), what, then)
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


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _fail_trials_of(proc, study, storage_url: str) -> list[int]:
    """Mark FAIL the RUNNING trials the dead worker ``proc`` recorded as its own (user attribute
    ``worker``: host:pid/ordinal); returns their numbers."""
    import socket

    from optuna.trial import TrialState

    reason = f"worker process {proc.pid} was killed by {_signal_name(-proc.exitcode)} while running this trial"
    tag = f"{socket.gethostname()}:{proc.pid}/"
    if "://" not in storage_url:
        _release_dead_writers_lock(storage_url, time.time())
    try:
        ostudy = optuna.load_study(study_name=study.name, storage=open_storage(storage_url, heartbeat=False))
        held = [t for t in ostudy.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
                if str(t.user_attrs.get("worker", "")).startswith(tag)]
        for t in held:
            ostudy._storage.set_trial_user_attr(t._trial_id, "error", reason)
            ostudy._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
    except Exception as exc:  # the storage is the run's: a failure here shows again in the workers
        log.warning("could not record the trial of the dead worker %s: %s", proc.pid, exc)
        return []
    return [t.number for t in held]


def _release_dead_writers_lock(journal: str, died_by: float, wait_s: float = 1.0) -> None:
    """Remove the journal's append lock (Optuna's ``<journal>.lock``, held for one append) if a
    worker killed while appending left it: made before the death and still there ``wait_s``
    later (a live writer holds it for milliseconds). Optuna itself would wait 30 s for it."""
    lock = Path(journal + ".lock")
    try:
        first = lock.stat()
    except FileNotFoundError:
        return
    if first.st_mtime > died_by:
        return
    time.sleep(wait_s)
    try:
        if lock.stat().st_ino == first.st_ino:
            lock.unlink()
            log.info("removed %s, left by a worker killed while appending", lock)
    except FileNotFoundError:
        pass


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
