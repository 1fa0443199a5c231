"""Faults during a run, with real signals and a real full file system: SIGTERM and SIGINT stop
every worker and record the interrupted trials as failed with the reason; a SIGKILLed command
leaves no orphan workers; a full disk stops the run with a non-zero exit, and the cut-off
journal record it leaves is repaired so that the study goes on, losing no complete trial."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
from click.testing import CliRunner

from conftest import small_study_text
from seattune.cli import cli
from seattune.optimize._runner import open_storage


def _study(folder: Path, name: str, n: int, pulses: str = "SN16") -> Path:
    f = folder / f"{name}.toml"
    f.write_text(small_study_text(name, n, pulses=pulses))
    return f


def _tune(study_file: Path, results: Path, *args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "seattune.cli", "tune", str(study_file), "--results", str(results),
                             *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)


def _trials(journal: Path, name: str):
    return optuna.load_study(study_name=name, storage=open_storage(str(journal), heartbeat=False)).trials


def _wait_for_complete(journal: Path, name: str, n: int, proc, deadline_s: float = 240) -> None:
    deadline = time.time() + deadline_s
    while time.time() < deadline:
        assert proc.poll() is None, proc.communicate()
        if journal.exists() and sum(t.state.name == "COMPLETE" for t in _trials(journal, name)) >= n:
            return
        time.sleep(0.5)
    pytest.fail(f"{n} trials did not complete in {deadline_s} s")


def _wait_for_running(journal: Path, name: str, proc, deadline_s: float = 60) -> None:
    deadline = time.time() + deadline_s
    while time.time() < deadline:
        assert proc.poll() is None, proc.communicate()
        if any(t.state.name == "RUNNING" for t in _trials(journal, name)):
            return
        time.sleep(0.05)
    pytest.fail(f"no trial running within {deadline_s} s")


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except OSError:
        return False


def _gone(pids, deadline_s: float = 60) -> bool:
    deadline = time.time() + deadline_s
    while time.time() < deadline:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.2)
    return False


# ------------------------------------------------------------------ signals
@pytest.mark.parametrize("sig, to_group, n_jobs", [(signal.SIGTERM, False, 2), (signal.SIGINT, True, 2),
                                                   (signal.SIGTERM, False, 1)])
@pytest.mark.xdist_group("workers")  # starts worker processes of its own (--n-jobs 2)
def test_a_stop_signal_stops_every_worker_and_fails_their_trials_with_the_reason(tmp_path, sig, to_group, n_jobs):
    name = f"sig{n_jobs}"
    # trials of 8 pulses (about a second), and the signal sent while one runs: between two trials
    # of one pulse there is no trial to fail, and on a loaded machine the signal can land there
    f = _study(tmp_path, name, 100000, pulses="SN9,TR16,SN13,EPBM16,BMLH16,BMHL16,WPM16,HPLL16")
    journal = tmp_path / name / "journal.log"
    proc = _tune(f, tmp_path, "--n-jobs", str(n_jobs))
    _wait_for_complete(journal, name, 3, proc)
    _wait_for_running(journal, name, proc)
    workers = _children(proc.pid) if n_jobs > 1 else []
    assert len(workers) >= n_jobs if n_jobs > 1 else True
    os.killpg(proc.pid, sig) if to_group else proc.send_signal(sig)  # a group: what Ctrl-C does
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, (out, err)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    error_lines = [line for line in err.splitlines() if line.startswith("Error:")]
    assert len(error_lines) == 1 and f"interrupted by {sig.name}" in error_lines[0], err
    assert _gone(workers, 5), "worker processes outlived the command"
    trials = _trials(journal, name)
    assert not [t for t in trials if t.state.name == "RUNNING"]
    failed = [t for t in trials if t.state.name == "FAIL"]
    assert failed and all(t.user_attrs.get("error") == f"interrupted by {sig.name}" for t in failed)
    assert len(failed) <= n_jobs  # only the trials in flight
    # the run's locks are released: the next run resumes, keeping every complete trial
    done = {t.number: t.params for t in trials if t.state.name == "COMPLETE"}
    r = CliRunner().invoke(cli, ["-q", "tune", str(f), "--results", str(tmp_path), "--n-trials", str(len(trials) + 1)])
    assert r.exit_code == 0, r.output
    after = {t.number: t for t in _trials(journal, name)}
    assert all(after[n].state.name == "COMPLETE" and after[n].params == p for n, p in done.items())


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["slsqp", "ipopt"])
def test_a_stop_signal_during_the_smooth_build_stops_the_gradient_run_in_one_line(tmp_path, solver):
    """SIGTERM while the smooth objective is being built (C++: the signal waits for Python): the
    run stops before its first iterate with exit status 2 and one line naming the signal and
    where the iterates are kept, no traceback, and no trial recorded but the start's (the paper's
    design, evaluated before the build)."""
    name = f"stop{solver}"
    f = tmp_path / f"{name}.toml"
    f.write_text(small_study_text(name, 2, parameters=("control.Kv", "control.K_MR")))
    proc = _tune(f, tmp_path, "--gradient", "--gradient-from", "smooth", "--solver", solver, "--no-jit")
    seen = []
    for line in proc.stdout:  # the start's exact evaluation is printed before the build begins
        seen.append(line)
        if line.startswith("start ("):
            break
    assert seen and seen[-1].startswith("start ("), (seen, proc.stderr.read() if proc.poll() is not None else "")
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 2, (out, err)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    error_lines = [line for line in err.splitlines() if line.startswith("Error:")]
    assert len(error_lines) == 1 and "interrupted by SIGTERM" in error_lines[0], err
    assert "every iterate evaluated so far is kept in" in error_lines[0] and "iteration 1" not in out
    trials = _trials(tmp_path / name / "journal.log", name)  # stopped before its first iterate
    assert [t.user_attrs["origin"] for t in trials] == ["paper"] and trials[0].state.name == "COMPLETE"


@pytest.mark.slow
def test_a_stop_signal_after_an_iterate_keeps_the_level_at_its_best_and_the_next_run_continues_there(tmp_path):
    """SIGTERM once IPOPT's first iterate is checked: the level is recorded at its best checked
    iterate (accepted where it improves on the start), and the same command continues from it."""
    name = "stopiter"
    f = tmp_path / f"{name}.toml"
    f.write_text(small_study_text(name, 2, parameters=("control.Kv", "control.K_MR")))
    args = ("--gradient", "--gradient-from", "smooth", "--solver", "ipopt", "--no-jit", "--iterations", "200")
    proc = _tune(f, tmp_path, *args)
    for line in proc.stdout:
        if "IPOPT iteration 1:" in line:
            break
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=300)
    journal = tmp_path / name / "journal.log"
    trials = _trials(journal, name)
    if proc.returncode == 0:  # IPOPT converged before the signal came: nothing to check
        pytest.skip("the level ended before the signal")
    assert proc.returncode == 2 and "interrupted by SIGTERM" in err and "Traceback" not in err, (out, err)
    iterates = [t for t in trials if t.user_attrs.get("origin") == "gradient-iterate"]
    (level,) = [t for t in trials if t.user_attrs.get("origin") == "gradient"]
    from seattune.optimize.gradient import excess

    best = min(iterates, key=lambda t: (excess(t.system_attrs["constraints"]), -t.value))  # feasibility first
    assert level.params == best.params and level.values == best.values
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), *args[:-2], "--iterations", "1"])
    assert r.exit_code == 0, r.output
    start = "start (trial %d, where the last gradient run got to)" % level.number
    assert (start in r.output) == level.user_attrs["accepted"], r.output


@pytest.mark.xdist_group("workers")  # starts worker processes of its own (--n-jobs 2)
def test_workers_of_a_sigkilled_command_stop_and_record_their_trials(tmp_path):
    f = _study(tmp_path, "orphans", 100000)
    journal = tmp_path / "orphans" / "journal.log"
    proc = _tune(f, tmp_path, "--n-jobs", "2")
    _wait_for_complete(journal, "orphans", 3, proc)
    workers = _children(proc.pid)
    assert len(workers) >= 2
    proc.send_signal(signal.SIGKILL)  # the command alone: its workers are not signalled
    proc.communicate(timeout=60)
    assert _gone(workers, 60), "orphaned workers kept running"
    trials = _trials(journal, "orphans")
    assert not [t for t in trials if t.state.name == "RUNNING"]
    # what the interrupted trials record is what happened: the command died (issue 20: it said
    # "interrupted by SIGTERM", a signal nobody sent)
    failed = [t for t in trials if t.state.name == "FAIL"]
    assert all(t.user_attrs.get("error") == f"stopped: the seattune command (process {proc.pid}) that started this "
               "worker died" for t in failed), [t.user_attrs.get("error") for t in failed]


# ------------------------------------------------------------------ full disk
@pytest.fixture()
def small_fs(tmp_path):
    """A 160 KiB tmpfs (a real full disk; needs root or CAP_SYS_ADMIN)."""
    mnt = tmp_path / "fs"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=160k", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip() or r.returncode}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.mark.xdist_group("workers")  # starts worker processes of its own (--n-jobs 2)
def test_a_full_disk_stops_the_run_non_zero_and_the_study_goes_on_after(tmp_path, small_fs):
    f = _study(tmp_path, "full", 100000)
    journal = small_fs / "full" / "journal.log"
    proc = _tune(f, small_fs, "--n-jobs", "2")
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 2, (out, err)
    assert "Traceback" not in err, err
    error_lines = [line for line in err.splitlines() if line.startswith("Error:")]
    assert len(error_lines) == 1 and "No space left on device" in error_lines[0], err
    assert "best feasible" not in out  # no summary as if the run had ended well
    # a write cut off by the full disk: the record may be cut anywhere; the worst case is made
    # certain here by cutting the last record in half, as a failed write does
    data = journal.read_bytes()
    body = data.rstrip(b"\n")
    last_start = body.rfind(b"\n") + 1
    journal.write_bytes(data[: last_start + (len(body) - last_start) // 2])
    assert not journal.read_bytes().endswith(b"\n")
    before = {t.number: (t.state.name, t.params) for t in _trials(journal, "full")}  # what was recorded whole
    complete = {n for n, (s, _) in before.items() if s == "COMPLETE"}
    assert len(complete) >= 3
    subprocess.run(["mount", "-o", "remount,size=64m", str(small_fs)], check=True)  # space freed
    total = len(before) + 3
    r = CliRunner().invoke(cli, ["-q", "tune", str(f), "--results", str(small_fs), "--n-trials", str(total)])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["status", str(f), "--results", str(small_fs)])
    assert r.exit_code == 0, r.output
    after = {t.number: t for t in _trials(journal, "full")}
    lost = [n for n in complete if n not in after or after[n].state.name != "COMPLETE" or after[n].params != before[n][1]]
    assert not lost, lost
    assert not [t for t in after.values() if t.state.name == "RUNNING"] and len(after) == total
    assert list(small_fs.glob("full/journal.log.damaged-*")), "the damaged file is kept for inspection"


def test_status_on_a_journal_with_a_cut_record_says_how_to_repair_and_repair_keeps_every_complete_trial(tmp_path):
    """The issue's sequence: a record cut by a full disk, then a later run appended onto it."""
    f = _study(tmp_path, "cut", 4)
    assert CliRunner().invoke(cli, ["-q", "tune", str(f), "--results", str(tmp_path)]).exit_code == 0
    journal = tmp_path / "cut" / "journal.log"
    complete = {t.number: t.params for t in _trials(journal, "cut") if t.state.name == "COMPLETE"}
    good = journal.read_bytes()
    record = good.rstrip(b"\n").rsplit(b"\n", 1)[1]  # a real record, written again and cut in half
    appended = (b'{"op_code":2,"worker_id":"x","study_id":0,"user_attr":{"note":"after"}}\n'
                b'{"op_code":2,"worker_id":"x","study_id":0,"user_attr":{"more":1}}\n')  # a later run's records
    journal.write_bytes(good + record[: len(record) // 2] + appended)  # cut, then appended onto
    r = CliRunner().invoke(cli, ["status", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 2 and "cut off" in r.output and "seattune repair-journal" in r.output, r.output
    assert "Traceback" not in r.output
    r = CliRunner().invoke(cli, ["repair-journal", str(journal)])
    assert r.exit_code == 0 and "dropped 1 cut-off record" in r.output, r.output
    assert journal.read_bytes() == good + appended  # the cut record dropped, the appended one kept
    st = optuna.load_study(study_name="cut", storage=open_storage(str(journal), heartbeat=False))
    assert st.user_attrs["note"] == "after" and st.user_attrs["more"] == 1
    assert {t.number: t.params for t in st.trials if t.state.name == "COMPLETE"} == complete


def test_a_run_is_refused_while_a_worker_of_an_earlier_run_is_alive(tmp_path):
    """A worker holds the workers lock (shared) while it lives: a second run on the journal must
    not mark that worker's live trial failed under it."""
    from seattune.optimize._runner import workers_lock

    f = _study(tmp_path, "busy", 1)
    journal = tmp_path / "busy" / "journal.log"
    journal.parent.mkdir()
    helper = subprocess.Popen([sys.executable, "-c", "import fcntl, sys, time\n"
                               f"fh = open({str(workers_lock(journal))!r}, 'a+b'); fcntl.flock(fh, fcntl.LOCK_SH)\n"
                               "print('held', flush=True); time.sleep(600)"], stdout=subprocess.PIPE, text=True)
    try:
        assert helper.stdout.readline().strip() == "held"
        r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
        assert r.exit_code == 2 and "worker processes of an earlier `seattune tune`" in r.output, r.output
    finally:
        helper.kill()
        helper.wait()
    r = CliRunner().invoke(cli, ["-q", "tune", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 0, r.output


# ------------------------------------------------------------------ a worker lost
def _worker_pid(trial) -> int:
    return int(trial.user_attrs["worker"].split(":")[1].split("/")[0])  # host:pid/ordinal


@pytest.mark.serial  # starts worker processes of its own (--n-jobs 2) and times the notice (< 5 s)
def test_a_sigkilled_worker_is_noticed_its_trial_failed_and_a_worker_started_in_its_place(tmp_path):
    f = _study(tmp_path, "lost", 14, pulses="SN9,TR16,SN13")
    f.write_text(f.read_text().replace("[study]\n", "[study]\nduration_s = 1.5\n", 1))  # trials long against a journal read
    journal = tmp_path / "lost" / "journal.log"
    proc = _tune(f, tmp_path, "--n-jobs", "2")
    _wait_for_complete(journal, "lost", 3, proc)
    lost = None
    killed_pids = []
    for _attempt in range(2):  # a worker killed just after its trial ended dies between trials: kill the other
        # (the run replaces at most n_jobs = 2 workers)
        deadline = time.time() + 60
        held = None
        while held is None and time.time() < deadline:
            running = [t for t in _trials(journal, "lost") if t.state.name == "RUNNING" and "worker" in t.user_attrs
                       and _worker_pid(t) not in killed_pids]
            held = running[0] if running else None
            time.sleep(0.02)
        assert held is not None, "no trial running with its worker recorded"
        pid = _worker_pid(held)
        os.kill(pid, signal.SIGKILL)
        killed, killed_pids = time.time(), killed_pids + [pid]
        while time.time() - killed < 10:
            failed = [t for t in _trials(journal, "lost") if t.state.name == "FAIL" and _worker_pid(t) == pid]
            if failed:
                lost = failed[0]
                break
            time.sleep(0.1)
        if lost is not None:
            break
    noticed_s = time.time() - killed
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, (out, err)
    assert lost is not None, f"no trial of the killed workers {killed_pids} was failed: {err}"
    assert noticed_s < 5, f"the trial of the dead worker was failed {noticed_s:.1f} s after the kill"
    for other in killed_pids[:-1]:  # killed between trials: said so, no trial failed
        assert f"worker process {other} died (killed by SIGKILL) between trials; started worker" in err, err
    warnings = [line for line in err.splitlines() if f"worker process {pid} died" in line]
    assert len(warnings) == 1, err
    assert f"killed by SIGKILL) while running trial {lost.number}: marked FAIL; started worker" in warnings[0]
    trials = {t.number: t for t in _trials(journal, "lost")}
    assert trials[lost.number].user_attrs["error"] == f"worker process {pid} was killed by SIGKILL while running this trial"
    assert [t.number for t in trials.values() if t.state.name == "FAIL"] == [lost.number]
    assert len(trials) == 14 and not [t for t in trials.values() if t.state.name == "RUNNING"]
    new = int(warnings[0].split("started worker ")[1].split()[0])
    assert any(_worker_pid(t) == new for t in trials.values() if t.state.name == "COMPLETE"), "the new worker ran none"
    assert f"failed trial {lost.number}: worker process {pid} was killed by SIGKILL" in out


# ------------------------------------------------------------------ another writer on the journal
@pytest.mark.parametrize("bad, why", [
    (b'{"op_code":2,"worker_id":"another-writer","study_id":0,"user_attr":{"no', "not JSON"),  # half a line
    (b'{"op_code":99,"worker_id":"another-writer"}\n', "op_code 99"),
    (b'{"experiment": "other", "value": 1}\n', "op_code None"),
], ids=["half a line", "an unknown op_code", "other JSON"])
def test_a_record_another_writer_appends_during_tune_stops_it_in_one_line_with_no_trial_left_running(tmp_path, bad,
                                                                                                   why):
    f = _study(tmp_path, "other", 100000)
    journal = tmp_path / "other" / "journal.log"
    proc = _tune(f, tmp_path)
    _wait_for_complete(journal, "other", 3, proc)
    size = journal.stat().st_size
    with open(journal, "ab") as fh:
        fh.write(bad)
    line = journal.read_bytes()[:size].count(b"\n") + 1
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, (out, err)
    assert "Traceback" not in err and "JSONDecodeError" not in err and "AssertionError" not in err, err
    errors = [e for e in err.splitlines() if e.startswith("Error:")]
    assert len(errors) == 1, err
    assert f"{journal} line {line}: {why}" in errors[0] and "expected an Optuna journal record" in errors[0], errors[0]
    # the file without the foreign bytes, read by Optuna's own reader: no trial left RUNNING
    clean = tmp_path / "clean.log"
    clean.write_bytes(journal.read_bytes().replace(bad, b"", 1))
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    st = optuna.load_study(study_name="other", storage=JournalStorage(JournalFileBackend(str(clean))))
    assert st.trials and not [t.number for t in st.trials if t.state.name == "RUNNING"]
    failed = [t for t in st.trials if t.state.name == "FAIL"]
    assert all(f"{journal} line {line} is not a journal record" in t.user_attrs["error"] for t in failed)
    # the way out the message names: repair, then the same command resumes
    complete = {t.number for t in st.trials if t.state.name == "COMPLETE"}
    r = CliRunner().invoke(cli, ["repair-journal", str(journal)])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["-q", "tune", str(f), "--results", str(tmp_path), "--n-trials", str(len(st.trials) + 1)])
    assert r.exit_code == 0, r.output
    assert complete <= {t.number for t in _trials(journal, "other") if t.state.name == "COMPLETE"}


def test_a_trial_failed_by_the_heartbeat_check_is_summarised_with_its_reason_not_a_question_mark():
    """What Optuna's heartbeat check does to a stale trial (FAIL, no reason) and its retry
    callback (a WAITING copy naming it in retry_history), on a real study."""
    from seattune.optimize.report import status_text as _summary

    study = optuna.create_study()
    stale = study.ask()
    stale.suggest_float("x", 0, 1)
    study._storage.set_trial_state_values(stale._trial_id, optuna.trial.TrialState.FAIL)
    optuna.storages.RetryFailedTrialCallback(max_retry=1)(study, study.trials[0])
    lines = _summary(study, None).splitlines()
    assert ("failed trial 0: no heartbeat within the grace period: its worker was lost (failed by the heartbeat "
            "check; retried as trial 1)") in lines, lines
