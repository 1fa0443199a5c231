"""The storage benchmark behind ``seattune bench-storage``: one study on the embedded journal file
and on PostgreSQL, with 1, 2 and 4 workers, and what each storage costs a trial.

Keys of the result (``results/bench/distributed.json``):

trials_per_minute      {storage: {workers: value}}: the quickstart study's design variables and
                       seat, a random sampler (so the sampler's own cost stays out), the given
                       pulse set, ``trials_per_worker`` x workers trials through ``run_study``
                       (spawned worker processes); rate = trials / (last completion - first
                       start) from the trials' own timestamps, leaving out each worker's first
                       trial (the one that loads the compiled model), so process start-up does
                       not count
speedup                {storage: {workers: rate / rate with 1 worker}}
overhead_per_trial_ms  {storage: milliseconds}: a trial whose objective does nothing (one
                       suggested float, returned) through the same trial loop -- budget lock,
                       stale-trial check and heartbeat on PostgreSQL, ask, tell -- one worker,
                       median over ``overhead_trials`` trials: what the storage costs each trial
trial_wall_s           {storage: median time from a trial's start to its completion, one worker}
overhead_percent       {storage: overhead / (trial wall time + overhead), in percent}
load_average_at_start / _at_end  the machine's 1/5/15-minute load averages: other work running
                       at the same time takes cores from the workers

The PostgreSQL server is a local one started for the run (:mod:`seattune._postgres`, with
fsync on, as a real server): loopback, no network latency; a server across a network adds its
round trips (a handful per trial) to the overhead.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

from seattune.benchmarks.harness import machine

WORKERS = (1, 2, 4)


def _study_file(folder: Path, name: str, pulses: str, n_trials: int) -> Path:
    """The quickstart study (its seat, objective, constraints and design variables) with a random
    sampler, no paper trial, the given pulse set and budget."""
    quickstart = (Path(__file__).resolve().parents[1] / "studies" / "quickstart.toml").read_text()
    variables = quickstart[quickstart.index("[[parameters]]"):]
    f = folder / f"{name}.toml"
    f.write_text(f"""[study]
name = "{name}"
seat = "semiactive"
seed = 1
start_from_paper = false

[method]
name = "random"

[budget]
n_trials = {n_trials}

[pulses]
set = "{pulses}"

[[objectives]]
kind = "score"

{variables}""")
    return f


def _rate(trials) -> float:
    """Trials per minute in steady state (each worker's first trial left out)."""
    by_worker: dict = {}
    for t in sorted(trials, key=lambda t: t.datetime_start):
        by_worker.setdefault(t.user_attrs.get("worker"), []).append(t)
    rest = [t for ts in by_worker.values() for t in ts[1:]]
    span = (max(t.datetime_complete for t in rest) - min(t.datetime_start for t in rest)).total_seconds()
    return len(rest) / (span / 60.0)


def _throughput(url: str, name: str, folder: Path, pulses: str, n_workers: int, per_worker: int):
    from seattune.optimize._runner import run_study
    from seattune.optimize.study import load_study

    n = per_worker * n_workers + n_workers
    study = load_study(_study_file(folder, name, pulses, n))
    ostudy = run_study(study, storage_url=url, n_jobs=n_workers, progress=False)
    trials = ostudy.get_trials(deepcopy=False)
    assert len(trials) == n and all(t.state.name == "COMPLETE" for t in trials), "benchmark trials failed"
    return _rate(trials), trials


def _overhead_ms(url: str, name: str, n_trials: int) -> float:
    import optuna

    from seattune.optimize._budget import BudgetLock
    from seattune.optimize._loop import run_trials
    from seattune.optimize._runner import open_storage

    storage = open_storage(url)
    ostudy = optuna.create_study(study_name=name, storage=storage, sampler=optuna.samplers.RandomSampler(seed=0))
    lock = BudgetLock(url, storage, name)
    stamps = []
    run_trials(ostudy, lambda trial: trial.suggest_float("x", 0.0, 1.0), storage=storage, lock=lock,
               total=n_trials, timeout_s=None, worker="bench", on_trial=lambda s: stamps.append(time.perf_counter()))
    return statistics.median(b - a for a, b in zip(stamps, stamps[1:])) * 1e3


def run_storage_benchmark(pulses: str = "all", trials_per_worker: int = 12, overhead_trials: int = 200,
                          log=print) -> dict:
    from seattune._postgres import TemporaryPostgres

    out: dict = {"machine": machine(), "pulses": pulses, "trials_per_worker": trials_per_worker,
                 "overhead_trials": overhead_trials, "sampler": "random", "trials_per_minute": {}, "speedup": {},
                 "overhead_per_trial_ms": {}, "overhead_percent": {},
                 "load_average_at_start": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp, TemporaryPostgres(fsync=True) as pg:
        folder = Path(tmp)
        urls = {"journal": lambda name: str(folder / name / "journal.log"), "postgresql": lambda name: pg.url}
        out["postgresql"] = {"server": pg.version(), "fsync": True, "heartbeat_interval_s": 10,
                             "where": "local server on loopback"}
        out["trial_wall_s"] = {}
        for k in WORKERS:  # the storages take turns, so drifting load on the machine hits both alike
            for storage, url in urls.items():
                name = f"bench-{storage}-{k}"
                rate, trials = _throughput(url(name), name, folder, pulses, k, trials_per_worker)
                out["trials_per_minute"].setdefault(storage, {})[str(k)] = rate
                if k == 1:
                    out["trial_wall_s"][storage] = statistics.median(
                        (t.datetime_complete - t.datetime_start).total_seconds() for t in trials[1:])
                log(f"{storage}: {k} worker(s) {rate:.1f} trials/min")
        for storage, rates in out["trials_per_minute"].items():
            out["speedup"][storage] = {k: v / rates["1"] for k, v in rates.items()}
        for storage, url in urls.items():
            name = f"overhead-{storage}"
            out["overhead_per_trial_ms"][storage] = _overhead_ms(url(name), name, overhead_trials)
            log(f"{storage}: overhead {out['overhead_per_trial_ms'][storage]:.2f} ms per trial")
    out["load_average_at_end"] = os.getloadavg()  # other work on the machine skews the rates
    for storage, ms in out["overhead_per_trial_ms"].items():
        out["overhead_percent"][storage] = 100.0 * ms / 1e3 / (out["trial_wall_s"][storage] + ms / 1e3)
    return out


def table(results: dict) -> str:
    rows = ["| storage | 1 worker | 2 workers | 4 workers | overhead per trial |", "|---|---|---|---|---|"]
    for storage, rates in results["trials_per_minute"].items():
        rows.append(f"| {storage} | " + " | ".join(f"{rates[str(k)]:.1f}" for k in WORKERS)
                    + f" | {results['overhead_per_trial_ms'][storage]:.2f} ms "
                      f"({results['overhead_percent'][storage]:.2f} % of a trial) |")
    walls = ", ".join(f"{k} {v:.3f} s" for k, v in results["trial_wall_s"].items())
    return "\n".join(rows) + f"\n\ntrials per minute; pulse set {results['pulses']}; one trial (1 worker): {walls}"
