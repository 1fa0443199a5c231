"""`seattune repair-journal` on the journal of a real tiny study (6 trials, the first the paper's
design taken from the queue), damaged at every line and at every byte of two lines: every
complete trial whose result records survive is kept with its parameters and values, none is
left RUNNING, the trial numbering is the original's; a copied journal loses its phantom trials;
what is not a journal is refused, untouched, with no lock file beside it.

The expectation is computed from the original file with Optuna's own reader and the journal's
definition (the n-th creation record creates trial n-1; later records name the trial), not from
the repair code. A creation record, or the record that takes a queued trial, carries only the
trial's start time: a trial that lost only such a record is kept (docs/faults.md)."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from optuna.storages.journal import JournalFileBackend, JournalStorage

from conftest import small_study_text
from seattune.cli import cli

N = 6


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> bytes:
    folder = tmp_path_factory.mktemp("tiny")
    f = folder / "tiny.toml"
    f.write_text(small_study_text("tiny", N))
    r = CliRunner().invoke(cli, ["-q", "tune", str(f), "--results", str(folder)])
    assert r.exit_code == 0, r.output
    return (folder / "tiny" / "journal.log").read_bytes()


def _replay(path: Path) -> dict:
    """Trial number -> (state, params, values), read by Optuna's own reader."""
    storage = JournalStorage(JournalFileBackend(str(path)))
    (study,) = storage.get_all_studies()
    return {t.number: (t.state.name, t.params, t.values) for t in storage.get_all_trials(study._study_id)}


def _records(data: bytes) -> list[dict]:
    return [json.loads(line) for line in data.split(b"\n")[:-1]]


def _owner(records: list[dict], i: int) -> int | None:
    """The trial line ``i`` is about: the n-th creation record creates trial n-1."""
    if records[i]["op_code"] == 4:
        return sum(r["op_code"] == 4 for r in records[:i])
    return records[i].get("trial_id")


def _start_only(record: dict) -> bool:
    """A record that carries a trial's start time alone: its creation, or taking it from the queue."""
    return record["op_code"] == 4 or (record["op_code"] == 6 and record["state"] == 0)


def _expected_complete(original: bytes, i: int) -> set[int]:
    before = _replay_bytes(original)
    records = _records(original)
    lost = None if _start_only(records[i]) else _owner(records, i)
    return {n for n, (s, _, _) in before.items() if s == "COMPLETE" and n != lost}


_cache: dict = {}


def _replay_bytes(data: bytes) -> dict:
    if data not in _cache:
        p = Path(os.environ.get("TMPDIR", "/tmp")) / f"seattune-replay-{os.getpid()}.log"
        p.write_bytes(data)
        _cache[data] = _replay(p)
        p.unlink()
    return _cache[data]


def _repaired(folder: Path, data: bytes) -> tuple[dict, str]:
    """Write ``data`` as a journal, run the command, return the replayed trials and its output."""
    journal = folder / "journal.log"
    for p in folder.glob("journal.log*"):
        p.unlink()
    journal.write_bytes(data)
    r = CliRunner().invoke(cli, ["repair-journal", str(journal)])
    assert r.exit_code == 0, r.output
    left = sorted(p.name for p in folder.iterdir() if p.is_file() and not p.name.startswith("journal.log.damaged-"))
    assert left == ["journal.log"], left  # no lock file, no temporary file beside it
    return _replay(journal), r.output


def _cut(lines: list[bytes], i: int, keep: int, newline: bool) -> bytes:
    """Line ``i`` cut after ``keep`` bytes: with its newline (a garbage line), or without, the
    next record then appended onto it (a failed write, then the next run's)."""
    head = b"".join(line + b"\n" for line in lines[:i])
    tail = b"".join(line + b"\n" for line in lines[i + 1:])
    return head + lines[i][:keep] + (b"\n" if newline else b"") + tail


def _check(tmp_path, original: bytes, data: bytes, i: int, label: str) -> list[str]:
    before = _replay_bytes(original)
    after, out = _repaired(tmp_path, data)
    expect = _expected_complete(original, i)
    complete = {n for n, (s, _, _) in after.items() if s == "COMPLETE"}
    problems = []
    if complete != expect:
        problems.append(f"{label}: complete {sorted(complete)}, expected {sorted(expect)} ({out.strip()})")
    if [n for n in complete if after[n] != before[n]]:
        problems.append(f"{label}: a kept trial changed its parameters or values")
    if [n for n, (s, _, _) in after.items() if s == "RUNNING"] or len(after) != len(before):
        problems.append(f"{label}: {len(after)} trials (expected {len(before)}), RUNNING left")
    return problems


@pytest.mark.parametrize("how", ["cut, the next record appended onto it", "cut, its newline kept", "removed whole"])
def test_a_record_cut_at_any_line_keeps_every_complete_trial_whose_records_survive(tmp_path, original, how):
    lines = original.split(b"\n")[:-1]
    records = _records(original)
    problems = []
    for i, line in enumerate(lines):
        if how == "removed whole":
            if records[i]["op_code"] in (5, 7, 8, 9):
                continue  # a parameter or attribute gone without a trace: the journal is valid (docs/faults.md)
            data = _cut(lines, i, 0, newline=False)
        else:
            data = _cut(lines, i, len(line) // 2, newline=how == "cut, its newline kept")
        problems += _check(tmp_path, original, data, i, f"line {i + 1} (op_code {records[i]['op_code']})")
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("which", ["the third trial's creation", "the fourth trial's finishing record"])
def test_a_record_cut_at_any_byte_keeps_every_complete_trial_whose_records_survive(tmp_path, original, which):
    lines = original.split(b"\n")[:-1]
    records = _records(original)
    creations = [i for i, r in enumerate(records) if r["op_code"] == 4]
    finishes = [i for i, r in enumerate(records) if r["op_code"] == 6 and r["state"] == 1]
    i = creations[2] if which.startswith("the third") else finishes[3]
    problems = []
    for keep in range(1, len(lines[i])):
        for newline in (False, True) if which.startswith("the third") else (False,):
            problems += _check(tmp_path, original, _cut(lines, i, keep, newline), i, f"byte {keep}, newline {newline}")
    assert not problems, "\n".join(problems[:20])


def test_the_issues_cuts_keep_all_six_trials(tmp_path, original):
    """Before: the third creation record cut left 'complete 2, running 3'; the study's creation
    record cut lost all six."""
    lines = original.split(b"\n")[:-1]
    third = [i for i, line in enumerate(lines) if line.startswith(b'{"op_code":4')][2]
    for i in (third, 0):
        after, out = _repaired(tmp_path, _cut(lines, i, len(lines[i]) // 2, newline=False))
        assert [s for s, _, _ in after.values()] == ["COMPLETE"] * N, out
        assert after == _replay_bytes(original)
        assert "rebuilt the lost creation of " + ("trial 2" if i else "study 'tiny'") in out, out


@pytest.mark.parametrize("copies", [2, 3])
def test_a_journal_appended_to_itself_loses_its_phantom_trials(tmp_path, original, copies):
    (tmp_path / "copy").mkdir()
    doubled = tmp_path / "copy" / "doubled.log"
    doubled.write_bytes(original * copies)
    phantom = _replay(doubled)
    assert len(phantom) > N  # the defect: Optuna replays the copies as new trials
    after, out = _repaired(tmp_path, original * copies)
    assert after == _replay_bytes(original), out
    assert f"{(copies - 1) * len(original.splitlines())} copied record(s)" in out


def test_a_garbage_line_between_records_is_dropped_and_nothing_else(tmp_path, original):
    lines = original.split(b"\n")[:-1]
    data = b"".join(line + b"\n" for line in lines[:30]) + b"\x00\x01garbage\n" + b"".join(
        line + b"\n" for line in lines[30:])
    after, out = _repaired(tmp_path, data)
    assert after == _replay_bytes(original) and "1 foreign line(s) from line 31" in out, out
    assert (tmp_path / "journal.log").read_bytes() == original  # the journal as it was before the garbage


def test_the_repair_keeps_the_original_and_its_mode_and_a_healthy_journal_is_untouched(tmp_path, original):
    journal = tmp_path / "journal.log"
    lines = original.split(b"\n")[:-1]
    damaged = _cut(lines, 20, 30, newline=False)
    journal.write_bytes(damaged)
    journal.chmod(0o640)
    r = CliRunner().invoke(cli, ["repair-journal", str(journal)])
    assert r.exit_code == 0, r.output
    (saved,) = tmp_path.glob("journal.log.damaged-*")
    assert saved.read_bytes() == damaged and stat.S_IMODE(journal.stat().st_mode) == 0o640
    repaired = journal.read_bytes()
    r = CliRunner().invoke(cli, ["repair-journal", str(journal)])
    assert r.exit_code == 0 and "nothing to repair" in r.output, r.output
    assert journal.read_bytes() == repaired and len(list(tmp_path.glob("journal.log.damaged-*"))) == 1


@pytest.mark.parametrize("content, fragment", [
    (bytes(range(256)) * 40, "not JSON"),
    (b"[1,2,3]", "a JSON list, not an object"),
    (b'{"study": "x", "trials": []}\n{"a": 1}\n', "op_code None"),
    (b'{"op_code":99,"worker_id":"w"}\n', "op_code 99"),
], ids=["random bytes", "a JSON list", "other JSON", "an unknown op_code"])
def test_what_is_not_a_journal_is_refused_untouched_without_lock_files(tmp_path, content, fragment):
    target = tmp_path / "not-a-journal.log"
    target.write_bytes(content)
    r = CliRunner().invoke(cli, ["repair-journal", str(target)])
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error:") and "not an Optuna journal" in lines[0], r.output
    assert str(target) in lines[0] and fragment in lines[0] and "Traceback" not in r.output
    assert target.read_bytes() == content
    assert [p.name for p in tmp_path.iterdir()] == ["not-a-journal.log"]


def test_a_device_or_a_pipe_is_refused_at_once_without_reading_it(tmp_path):
    fifo = tmp_path / "pipe.log"
    os.mkfifo(fifo)
    beside_zero = [Path("/dev/zero.run-lock"), Path("/dev/zero.workers-lock")]  # what the defect left in /dev
    before = [p.stat().st_mtime_ns if p.exists() else None for p in beside_zero]
    for target in ("/dev/zero", str(fifo)):
        # a subprocess with a deadline: the defect read /dev/zero without end (5 GB in 8 s)
        r = subprocess.run([sys.executable, "-m", "seattune.cli", "repair-journal", target],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stderr
        assert r.stderr.count("Error:") == 1 and "not a regular file" in r.stderr and target in r.stderr, r.stderr
    assert [p.stat().st_mtime_ns if p.exists() else None for p in beside_zero] == before
    assert [p.name for p in tmp_path.iterdir()] == ["pipe.log"]
