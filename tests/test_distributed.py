"""Distributed studies against real servers: one study from several ``seattune tune`` processes on
PostgreSQL (exact trial count, nothing duplicated, a SIGKILLed worker's trial failed by the
heartbeat and retried), and the Dask backend on a LocalCluster (the serial run's results for a
fixed seed). The servers run on loopback and are started here; where one cannot be started the
tests skip, saying why."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import optuna
import pytest
from click.testing import CliRunner

from seattune.cli import cli
from seattune.optimize._runner import open_storage
from conftest import small_study_text

def _study(tmp_path, name, n, pulses="SN16", method="random", method_options=""):
    f = tmp_path / f"{name}.toml"
    f.write_text(small_study_text(name, n, seed=11, method=method, method_options=method_options, pulses=pulses,
                                  parameters=("control.Kv", "control.K_MR")))
    return f



@pytest.fixture()
def postgres_url(postgres, request):
    """A fresh database on the session's server (Optuna creates its tables on first use)."""
    return postgres.create_database(request.node.name.split("[")[0].removeprefix("test_")[:60])


def _tune(study_file, *args):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "seattune.cli", "-q", "tune", str(study_file), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, start_new_session=True,
                            text=True)


_STORAGES: dict = {}


def _load(name, url):
    """The study as stored now (one storage object per URL: polling must not open engines)."""
    if url not in _STORAGES:
        # through open_storage: it takes the lock that serialises creating Optuna's tables, which
        # the workers may be doing right now on this fresh database
        _STORAGES[url] = open_storage(url, heartbeat=False)
    return optuna.load_study(study_name=name, storage=_STORAGES[url])


def _wait_for(predicate, timeout_s=120.0, every_s=0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            value = predicate()
        except KeyError:  # the study is not created yet
            value = None
        if value:
            return value
        time.sleep(every_s)
    raise AssertionError("condition not reached in time")


def _finish(proc, timeout_s=180):
    out, _ = proc.communicate(timeout=timeout_s)
    assert proc.returncode == 0, out
    return out


# ------------------------------------------------------------------ PostgreSQL
@pytest.mark.slow
@pytest.mark.xdist_group("workers")  # starts worker processes of its own (three tune workers)
def test_three_workers_on_postgres_run_the_exact_budget_once_each(tmp_path, postgres_url):
    n = 24
    # four pulses a trial: long enough (several seconds for the budget) for the third to join
    f = _study(tmp_path, "pg3", n, pulses="SN16,TR24,SN13,SN9")
    # two start together on the empty database (both create Optuna's tables and the study) ...
    first = [_tune(f, "--storage", postgres_url) for _ in range(2)]
    # ... the third joins the running study: starting must not fail its live trials
    _wait_for(lambda: sum(t.state.name == "COMPLETE" for t in _load("pg3", postgres_url).trials) >= 2)
    third = _tune(f, "--storage", postgres_url)
    for p in [*first, third]:
        _finish(p)
    trials = _load("pg3", postgres_url).trials
    assert len(trials) == n and sorted(t.number for t in trials) == list(range(n))
    assert all(t.state.name == "COMPLETE" for t in trials), [(t.number, t.state.name) for t in trials]
    designs = [tuple(sorted(t.params.items())) for t in trials]
    assert len(set(designs)) == n  # no trial duplicated, no two workers proposing alike
    assert sum(t.user_attrs.get("origin") == "paper" for t in trials) == 1
    workers = {t.user_attrs["worker"] for t in trials}
    assert len(workers) >= 2, workers  # the study really was shared
    assert _load("pg3", postgres_url).user_attrs["workers_joined"] == 3


@pytest.mark.slow
@pytest.mark.xdist_group("workers")  # starts worker processes of its own
def test_a_sigkilled_worker_leaves_no_trial_running_after_the_grace_period(tmp_path, postgres_url):
    f = _study(tmp_path, "pgkill", 400, pulses="SN16,TR24,SN13")
    beat = ["--heartbeat-interval", "1", "--grace-period", "3"]
    stale = None
    for _ in range(5):  # the kill must land while a trial runs (trials take ~0.5 s, the poll 5 ms)
        proc = _tune(f, "--storage", postgres_url, *beat)

        def running_after_some_completed():
            trials = _load("pgkill", postgres_url).trials
            done = sum(t.state.name == "COMPLETE" for t in trials)
            return done >= 2 and [t.number for t in trials if t.state.name == "RUNNING" and t.params]

        _wait_for(running_after_some_completed, every_s=0.005)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        running = [t for t in _load("pgkill", postgres_url).trials if t.state.name == "RUNNING" and t.params]
        if running:
            stale = running[0]
            break
    assert stale is not None, "no trial was RUNNING when the worker was killed, five times"
    killed_at = time.monotonic()
    before = _load("pgkill", postgres_url).trials
    total = len(before) + 2
    # a new worker right away: it waits for the stale trial's heartbeat to expire, fails it,
    # runs its retry and ends with the budget's count of finished trials
    _finish(_tune(f, "--storage", postgres_url, *beat, "--n-trials", str(total)))
    assert time.monotonic() - killed_at >= 3.0  # not failed before the grace period
    trials = _load("pgkill", postgres_url).trials
    assert not [t.number for t in trials if t.state.name == "RUNNING"]
    by_number = {t.number: t for t in trials}
    assert by_number[stale.number].state.name == "FAIL"
    retries = [t for t in trials if t.system_attrs.get("retry_history") == [stale.number]]
    # the retry repeats every value the killed trial had drawn (a kill between two suggestions
    # leaves the later ones undrawn; the retry draws those afresh)
    assert len(retries) == 1 and retries[0].state.name == "COMPLETE"
    assert stale.params and {k: retries[0].params[k] for k in stale.params} == stale.params
    # the retry takes the stale trial's place in the budget
    assert len(trials) == total + 1
    assert sum(t.state.name == "COMPLETE" for t in trials) == total
    from seattune.optimize._budget import budget_used

    assert budget_used(trials) == total
    # the summary names why the stale trial failed (Optuna records no reason: it printed "?")
    r = CliRunner().invoke(cli, ["status", str(f), "--storage", postgres_url])
    assert r.exit_code == 0, r.output
    assert (f"failed trial {stale.number}: no heartbeat within the grace period: its worker was lost (failed by "
            f"the heartbeat check; retried as trial {retries[0].number})") in r.output, r.output


@pytest.mark.xdist_group("workers")  # starts worker processes of its own (three tune workers)
def test_worker_processes_on_a_journal_file_run_the_exact_budget(tmp_path):
    f = _study(tmp_path, "jn", 9)
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), "--n-jobs", "3"])
    assert r.exit_code == 0, r.output
    from seattune.optimize._runner import open_storage

    trials = optuna.load_study(study_name="jn", storage=open_storage(str(tmp_path / "jn" / "journal.log"))).trials
    assert len(trials) == 9 and all(t.state.name == "COMPLETE" for t in trials)
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 9


def test_the_budget_counts_a_retried_trial_once():
    from optuna.trial import TrialState, create_trial

    from seattune.optimize._budget import budget_used

    def trial(number, state, **system_attrs):
        t = create_trial(state=state, params={}, distributions={}, value=0.0 if state == TrialState.COMPLETE else None,
                         system_attrs=system_attrs)
        t.number = number
        return t

    trials = [trial(0, TrialState.COMPLETE), trial(1, TrialState.FAIL),  # 1: failed by the heartbeat
              trial(2, TrialState.FAIL),                                  # 2: a failed simulation, not retried
              trial(3, TrialState.COMPLETE, failed_trial=1, retry_history=[1])]
    assert budget_used(trials) == 3


def test_a_postgres_url_that_does_not_answer_is_a_clear_error_without_the_password(tmp_path):
    pytest.importorskip("psycopg")
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    f = _study(tmp_path, "nopg", 2)
    r = CliRunner().invoke(cli, ["tune", str(f), "--storage", f"postgresql://u:s3cret@127.0.0.1:{port}/db"])
    assert r.exit_code == 2 and "--storage" in r.output and "cannot open the storage" in r.output, r.output
    assert "s3cret" not in r.output


# ------------------------------------------------------------------ Dask
@pytest.fixture(scope="module")
def dask_cluster():
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        pytest.skip("dask.distributed is not installed (pip install 'seattune[distributed]')")
    try:
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, worker_dashboard_address=None)
    except Exception as exc:  # noqa: BLE001 -- any failure to start is a reason to skip, given
        pytest.skip(f"Dask LocalCluster could not be started: {type(exc).__name__}: {exc}")
    client = Client(cluster)
    client.wait_for_workers(2, timeout=120)  # on a loaded machine the second may come up late
    try:
        yield cluster, client
    finally:
        client.close()
        cluster.close()


@pytest.mark.slow
@pytest.mark.xdist_group("workers")  # runs on a Dask cluster of two worker processes
def test_dask_backend_gives_the_serial_results_for_a_fixed_seed(tmp_path, dask_cluster):
    cluster, client = dask_cluster
    f = _study(tmp_path, "dsk", 6, pulses="SN16,TR24,SN13", method="tpe", method_options="n_startup_trials = 3")
    runs = {}
    for backend, args in (("serial", []), ("dask", ["--backend", "dask", "--scheduler", cluster.scheduler_address])):
        journal = tmp_path / backend / "journal.log"
        journal.parent.mkdir()
        r = CliRunner().invoke(cli, ["tune", str(f), "--storage", str(journal), *args])
        assert r.exit_code == 0, r.output
        runs[backend] = optuna.load_study(study_name="dsk", storage=open_storage(str(journal))).trials
    assert len(runs["dask"]) == len(runs["serial"]) == 6
    for s, d in zip(runs["serial"], runs["dask"]):
        assert d.state.name == s.state.name == "COMPLETE"
        assert d.params == s.params and d.values == s.values
        assert d.user_attrs["pulses"] == s.user_attrs["pulses"] and d.user_attrs["constraints"] == s.user_attrs["constraints"]
    # the pulses ran on both workers, each holding one compiled simulator
    counts = client.run(lambda: len(__import__("seattune.simulation.batch", fromlist=["_SIMULATORS"])._SIMULATORS))
    assert sorted(counts.values()) == [1, 1], counts


@pytest.mark.xdist_group("workers")  # runs on a Dask cluster of two worker processes
def test_dask_pulse_sets_go_to_the_cluster_once(dask_cluster):
    """Two evaluations of one pulse set reuse the scattered pulses, each chunk held by every
    worker (losing a worker loses no pulse data), and equal the serial evaluation."""
    from seattune.pulses.io import resolve_pulses
    from seattune.simulation import batch

    _, client = dask_cluster
    pulses = resolve_pulses("SN16,TR24,SN13")
    first = batch._scattered_chunks(client, pulses)
    assert batch._scattered_chunks(client, pulses) == first and len(first) == 2
    assert batch._scattered_chunks(client, pulses[:2]) != first  # another pulse set: sent anew
    holders = client.who_has(first)
    assert all(len(workers) == 2 for workers in holders.values()), holders
    on_cluster = batch.evaluate_pulses("semiactive", {}, pulses, client=client)
    serial = batch.evaluate_pulses("semiactive", {}, pulses)
    assert [e.criteria for e in on_cluster] == [e.criteria for e in serial]


@pytest.mark.parametrize("args, fragment", [
    (["--scheduler", "tcp://127.0.0.1:8786"], "--scheduler"),
    (["--backend", "dask"], "needs --scheduler"),
    (["--backend", "dask", "--scheduler", "localhost:8786"], "expected a Dask scheduler address"),
    (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:99999"], "expected a Dask scheduler address"),
    (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:8786", "--hybrid"], "--gradient/--hybrid"),
    (["--heartbeat-interval", "1"], "only PostgreSQL and MySQL"),
    (["--storage", "postgresql://u@h/db", "--heartbeat-interval", "5", "--grace-period", "5"], "--grace-period"),
])
def test_bad_distributed_options_name_the_option(tmp_path, args, fragment):
    f = _study(tmp_path, "opts", 2)
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), *args])
    assert r.exit_code == 2 and fragment in r.output, r.output
    assert not (tmp_path / "opts").exists()  # refused before anything ran


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    import socket

    from seattune.optimize import _cluster

    monkeypatch.setattr(_cluster, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    f = _study(tmp_path, "nodask", 2)
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), "--backend", "dask",
                                 "--scheduler", f"tcp://127.0.0.1:{port}"])
    assert r.exit_code == 2 and f"tcp://127.0.0.1:{port}: no Dask scheduler answered" in r.output, r.output


def test_a_second_command_on_one_journal_file_is_refused(tmp_path):
    from seattune.optimize._runner import sole_run

    f = _study(tmp_path, "sole", 2)
    with sole_run(str(tmp_path / "sole" / "journal.log")):
        r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 2 and "another `seattune tune` is running on this file" in r.output, r.output
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 0, r.output
