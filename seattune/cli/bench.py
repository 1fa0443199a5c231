"""``seattune bench``: the benchmark harness (code in benchmarks/)."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("bench")
@click.option("--json", "json_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the results (and the machine's description) to this JSON file.")
@click.option("--repeat", type=click.IntRange(min=1), default=5, show_default=True,
              help="Timed runs per measurement after one warm-up (the median is reported).")
@click.option("--worker-trials", type=click.IntRange(min=2), default=40, show_default=True,
              help="Quickstart trials per worker-count for the speed-up measurement.")
@click.option("--quick", is_flag=True,
              help="The short form (about 30 s): every measurement on a small case (2 pulses, the smooth "
                   "gradient on 1 pulse, not jitted), without the cvodes/solve_ivp references and the cold "
                   "start; its timings are not comparable with the targets.")
def bench(json_file, repeat, worker_trials, quick):
    """Measure simulation, pulse-set, smooth-gradient, reference-integrator, worker and start-up timings."""
    from seattune.benchmarks.harness import run_benchmarks, save, table

    results = run_benchmarks(repeat=repeat, log=lambda m: click.echo(m, err=True), workers_trials=worker_trials,
                             quick=quick)
    click.echo(table(results))
    if json_file:
        save(results, json_file)
        click.echo(f"written to {json_file}")
