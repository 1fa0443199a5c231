"""Evaluate one parameter set over a pulse set: simulate, compute criteria, score.

This is the unit of work every study repeats. Worker processes keep one compiled
:class:`~seattune.simulation.simulator.Simulator` per model structure (``_SIMULATORS``), so a
model is compiled or loaded from the disk cache once per process, not once per task: joblib's
worker processes and a Dask cluster's workers alike, since their tasks are the module-level
:func:`_evaluate_chunk`.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import logging
import warnings
import threading
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from seattune.criteria.whiplash import compute_criteria
from seattune.pulses.library import pulse_metrics
from seattune.scoring.euroncap import DEFAULT_PROTOCOL, Protocol, assign_limit_set, load_protocol, percent_of_capping, score
from seattune.simulation.simulator import SimulationError, SimulationOptions, Simulator

log = logging.getLogger(__name__)


_SIMULATORS: dict[tuple, Simulator] = {}
_BUILDING = threading.Lock()  # a Dask worker with several threads builds each simulator once


def cached_simulator(seat: str, smoothing: float = 0.0, options: SimulationOptions | None = None,
                     controller: str | None = None, occupant: str | None = None) -> Simulator:
    """The process-wide simulator for this structure (built once per process); ``controller``:
    the semiactive seat's (None: the default, ``paper``); ``occupant``: None is ``m50``."""
    options = options or SimulationOptions()
    occupant = occupant or "m50"
    key = (seat, smoothing, options, controller, occupant)
    if key not in _SIMULATORS:
        with _BUILDING:
            if key not in _SIMULATORS:
                _SIMULATORS[key] = Simulator.for_seat(seat, smoothing=smoothing, options=options,
                                                          controller=controller, occupant=occupant)
    return _SIMULATORS[key]


simulator = cached_simulator
"""The name :func:`cached_simulator` had here (``from seattune.simulation.batch import simulator``
keeps working); the package exports it as ``cached_simulator`` only, since
``seattune.simulation.simulator`` is the module."""


@dataclass(frozen=True)
class PulseEvaluation:
    """Criteria and score of one pulse. ``error`` is set (and the rest empty) when it failed."""

    pulse: str
    number: int | None
    delta_v_kmh: float
    limits: str
    criteria: dict = field(default_factory=dict)
    score: dict = field(default_factory=dict)
    percent_of_capping: dict = field(default_factory=dict)
    error: str | None = None
    warnings: tuple[str, ...] = ()
    """Warnings of the criteria (for example no rebound peak in the record), carried back from
    worker processes so that the caller logs them (:func:`log_warnings`)."""

    @property
    def ok(self) -> bool:
        return self.error is None


def evaluate_pulse(seat: str, params: Mapping[str, float] | None, pulse, *,
                   protocol: Protocol | str = DEFAULT_PROTOCOL,
                   limit_overrides: Mapping[str, str] | None = None,
                   options: SimulationOptions | None = None,
                   keep_timeseries: bool = False, controller: str | None = None, occupant: str | None = None):
    """Simulate one pulse and score it. Returns a PulseEvaluation (and the time series if asked).
    ``controller``: the semiactive seat's (None: the default, ``paper``); ``occupant``: None is
    ``m50``."""
    protocol = load_protocol(protocol) if isinstance(protocol, str) else protocol
    dv = pulse_metrics(pulse).delta_v_kmh
    limits_name = assign_limit_set(pulse.name, dv, protocol, limit_overrides)
    sim = cached_simulator(seat, 0.0, options, controller, occupant)
    try:
        result = sim.run(pulse, params)
    except SimulationError as exc:
        ev = PulseEvaluation(pulse.name, pulse.number, dv, limits_name, error=str(exc))
        return (ev, None) if keep_timeseries else ev
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        crit = compute_criteria(result.timeseries, windows=protocol.criterion_windows).as_dict()
    lim = protocol.limit_sets[limits_name]
    ev = PulseEvaluation(pulse.name, pulse.number, dv, limits_name, crit,
                         score(crit, lim).as_dict(), percent_of_capping(crit, lim),
                         warnings=tuple(str(w.message) for w in caught))
    return (ev, result.timeseries) if keep_timeseries else ev


_LOGGED: set[str] = set()
_QUIET = threading.local()


@contextlib.contextmanager
def warnings_unlogged():
    """Within it, :func:`log_warnings` logs nothing in this thread: the caller reports the
    evaluations' warnings itself (``seattune tune`` records them on each trial and prints them
    once for the study, not once per pulse and worker process)."""
    before = getattr(_QUIET, "on", False)
    _QUIET.on = True
    try:
        yield
    finally:
        _QUIET.on = before


def log_warnings(evaluations: Sequence[PulseEvaluation]) -> None:
    """Log each distinct criteria warning of ``evaluations`` once per process (none within
    :func:`warnings_unlogged`)."""
    if getattr(_QUIET, "on", False):
        return
    for ev in evaluations:
        for w in ev.warnings:
            if w not in _LOGGED:
                _LOGGED.add(w)
                log.warning("%s", w)


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def worker_count(n_jobs: int, n_tasks: int) -> int:
    """Worker processes for ``n_tasks`` pulses when ``n_jobs`` are asked for: never more than
    there are pulses (an idle process is pure start-up cost) nor than usable cores (the
    simulations are CPU-bound: more processes than cores only add switching)."""
    capped = max(1, min(n_jobs, n_tasks, usable_cores()))
    if capped < n_jobs:
        log.info("%d worker processes asked for, %d used (%d pulses, %d usable cores)", n_jobs, capped, n_tasks,
                 usable_cores())
    return capped


def evaluate_pulses(seat: str, params: Mapping[str, float] | None, pulses: Sequence, *,
                    protocol: Protocol | str = DEFAULT_PROTOCOL,
                    limit_overrides: Mapping[str, str] | None = None,
                    options: SimulationOptions | None = None,
                    n_jobs: int = 1, client=None, controller: str | None = None,
                    occupant: str | None = None) -> list[PulseEvaluation]:
    """Evaluate ``params`` on every pulse; ``n_jobs > 1`` splits the pulses over processes, a
    ``dask.distributed.Client`` over the threads of its cluster's workers.

    The pulses are split into one chunk per worker (process or Dask worker thread), not one
    task per pulse: a task per pulse costs more in transfer than it saves. ``controller``: the
    semiactive seat's (None: the default, ``paper``); ``occupant``: None is ``m50``.
    """
    params = dict(params or {})
    if isinstance(protocol, str):
        protocol = load_protocol(protocol)  # once, not once per pulse
    if client is not None:
        futures = [client.submit(_evaluate_chunk, seat, params, chunk, protocol, limit_overrides, options,
                                 controller, occupant, pure=False) for chunk in _scattered_chunks(client, pulses)]
        by_name = {ev.pulse: ev for part in client.gather(futures) for ev in part}
        out = [by_name[p.name] for p in pulses]
        log_warnings(out)
        return out
    n_jobs = worker_count(n_jobs, len(pulses))
    if n_jobs == 1:
        out = [evaluate_pulse(seat, params, p, protocol=protocol, limit_overrides=limit_overrides,
                              options=options, controller=controller, occupant=occupant) for p in pulses]
        log_warnings(out)
        return out
    from joblib import Parallel, delayed

    chunks = [list(pulses[i::n_jobs]) for i in range(n_jobs)]
    out = Parallel(n_jobs=n_jobs)(delayed(_evaluate_chunk)(seat, params, chunk, protocol,
                                                           limit_overrides, options, controller, occupant)
                                  for chunk in chunks)
    by_name = {ev.pulse: ev for part in out for ev in part}
    out = [by_name[p.name] for p in pulses]
    log_warnings(out)
    return out


_SCATTERED: dict = {}


def _scattered_chunks(client, pulses) -> list:
    """The pulse set in one chunk per worker thread, sent to the cluster once per client and pulse
    set (a study sends the same pulses with every trial; a pulse is ~50 kB). Broadcast to every
    worker, so losing one loses no pulse data."""
    n = max(1, min(len(pulses), sum(client.nthreads().values())))
    content = hashlib.blake2b(digest_size=16)
    for p in pulses:
        content.update(p.name.encode() + p.time_s.tobytes() + p.accel_m_s2.tobytes())
    key = (client.id, n, content.digest())
    if key not in _SCATTERED:
        if len(_SCATTERED) >= 8:
            _SCATTERED.clear()
        # a list argument would be scattered element by element: each chunk goes as one object
        _SCATTERED[key] = [client.scatter([list(pulses[i::n])], broadcast=True)[0] for i in range(n)]
    return _SCATTERED[key]


def _evaluate_chunk(seat, params, pulses, protocol, limit_overrides, options, controller=None, occupant=None):
    protocol = load_protocol(protocol) if isinstance(protocol, str) else protocol
    return [evaluate_pulse(seat, params, p, protocol=protocol, limit_overrides=limit_overrides,
                           options=options, controller=controller, occupant=occupant) for p in pulses]


def criteria_matrix(evaluations: Sequence[PulseEvaluation], keys: Sequence[str]) -> np.ndarray:
    """pulses x keys array of criteria (NaN for failed pulses)."""
    return np.array([[ev.criteria.get(k, np.nan) if ev.ok else np.nan for k in keys] for ev in evaluations])
