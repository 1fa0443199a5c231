"""``seattune bench-storage``: trials per minute on the journal file and on PostgreSQL
(code in benchmarks/storage.py)."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import click


@click.command("bench-storage")
@click.option("--json", "json_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the results (and the machine's description) to this JSON file.")
@click.option("--pulses", default="all", show_default=True, help="Pulse set of each trial.")
@click.option("--trials-per-worker", type=click.IntRange(min=2), default=12, show_default=True,
              help="Timed trials per worker for each worker count (1, 2, 4).")
@click.option("--overhead-trials", type=click.IntRange(min=10), default=200, show_default=True,
              help="Trials of the do-nothing objective that measure each storage's overhead.")
def bench_storage(json_file, pulses, trials_per_worker, overhead_trials):
    """Trials per minute with 1, 2 and 4 workers on the journal file and on a local PostgreSQL
    server (started for the run; needs Debian's postgresql package), and each storage's
    overhead per trial."""
    from seattune import _io
    from seattune._postgres import PostgresUnavailable
    from seattune.benchmarks.storage import run_storage_benchmark, table
    from seattune.errors import InputError
    from seattune.pulses.io import resolve_pulses

    resolve_pulses(pulses)  # a bad --pulses fails here, not in the workers
    # SIGTERM as an exit, so the PostgreSQL server this command started is stopped on the way out
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    try:
        results = run_storage_benchmark(pulses=pulses, trials_per_worker=trials_per_worker,
                                        overhead_trials=overhead_trials, log=lambda m: click.echo(m, err=True))
    except PostgresUnavailable as exc:
        raise InputError("bench-storage", f"PostgreSQL server could not be started: {exc}") from None
    click.echo(table(results))
    if json_file:
        _io.write_json(json_file, results)
        click.echo(f"written to {json_file}")
