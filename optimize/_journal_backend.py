"""Optuna's journal file backend with a reader that checks every record it replays.

Optuna's own reader replays whatever a line holds: a record another program appended during a
run stops every later storage call with a ``JSONDecodeError`` (half a line), an
``AssertionError`` (``"op_code": 99``) or a ``KeyError`` (other JSON), and the trial in flight is
left RUNNING. :class:`CheckedJournalBackend` reads as Optuna does (a last line still without its
newline is a write in progress, not read yet) but raises :class:`JournalCorrupt` -- one line
naming the file, the line and what was expected -- for a complete line that is not a journal
record. Such a line is not skipped: it may be a cut record whose trial numbering the later
records depend on (:mod:`seattune.optimize._journal`), so the run stops, and
:func:`fail_own_trials` records the trials this process was running as failed (appended after
the bad line: ``seattune repair-journal`` drops that line and keeps them).
"""

from __future__ import annotations

import datetime
import os
from pathlib import Path

from optuna.storages.journal import JournalFileBackend

from seattune.errors import Fault
from seattune.optimize import _journal_format as fmt


class JournalCorrupt(Fault):
    """A complete line of the journal that is not an Optuna journal record."""

    def __init__(self, path: str, line: int, why: str, note: str = ""):
        self.path, self.line, self.why = path, line, why
        super().__init__(f"{path} line {line}", f"{why}{note}: expected {fmt.EXPECTED}. A record cut off (a full disk or a "
                                                "crash while writing) or another program's line: stop every `seattune "
                                                f"tune` on this file and run `seattune repair-journal {path}` "
                                                "(complete trials are kept)")


class CheckedJournalBackend(JournalFileBackend):
    """``JournalFileBackend`` whose :meth:`read_logs` refuses a line that is not a record."""

    def read_logs(self, log_number_from: int):
        # Optuna 5.1's JournalFileBackend.read_logs, the record checked before it is replayed
        with open(self._file_path, "rb") as f:
            remaining = os.stat(self._file_path).st_size
            start = 0
            if log_number_from in self._log_number_offset:
                f.seek(self._log_number_offset[log_number_from])
                start = log_number_from
                remaining -= self._log_number_offset[log_number_from]
            unfinished = None
            for log_number, line in enumerate(f, start=start):
                remaining -= len(line)
                if remaining < 0:
                    break
                if unfinished is not None:  # a line without its newline, and more after it
                    raise JournalCorrupt(self._file_path, unfinished, "a record without its newline, followed by more")
                if not line.endswith(b"\n"):
                    unfinished = log_number + 1
                    continue
                if log_number + 1 not in self._log_number_offset:
                    self._log_number_offset[log_number + 1] = self._log_number_offset[log_number] + len(line)
                if log_number < log_number_from:
                    continue
                record, why = fmt.parse(line.rstrip(b"\r\n"))
                if record is None:
                    del self._log_number_offset[log_number + 1]
                    raise JournalCorrupt(self._file_path, log_number + 1, why)
                yield record


def fail_own_trials(storage, reason: str) -> list[int]:
    """Mark FAIL the trials that ``storage`` (this process's journal storage) created or took
    and that are still RUNNING in its file, read around the lines that are not records; the
    records are appended directly (the storage's reader refuses the file). Returns their numbers."""
    from seattune.optimize._journal import Rec, read_journal, scan

    path = Path(storage._backend._file_path)
    mine = storage._worker_id_prefix
    state, number, owned, per_study, n = {}, {}, set(), {}, 0
    for item in scan(path, read_journal(path))[0]:
        if not isinstance(item, Rec):
            continue
        obj = item.obj
        if obj["op_code"] == 4:
            state[n] = obj.get("state", fmt.RUNNING)
            number[n] = per_study[obj["study_id"]] = per_study.get(obj["study_id"], -1) + 1
            if state[n] == fmt.RUNNING and obj["worker_id"].startswith(mine):
                owned.add(n)
            n += 1
        elif obj["op_code"] == 6 and state.get(obj["trial_id"], fmt.COMPLETE) not in fmt.FINISHED:
            t, new = obj["trial_id"], obj["state"]
            if not (new == fmt.RUNNING and state[t] == fmt.RUNNING):
                state[t] = new
                if new == fmt.RUNNING and obj["worker_id"].startswith(mine):
                    owned.add(t)
    left = sorted(t for t in owned if state[t] == fmt.RUNNING)
    now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="microseconds")
    worker = f"{mine}fail-own-trials"
    logs = []
    for t in left:
        logs += [{"op_code": 8, "worker_id": worker, "trial_id": t, "user_attr": {"error": reason}},
                 {"op_code": 6, "worker_id": worker, "trial_id": t, "state": fmt.FAIL, "values": None,
                  "datetime_complete": now}]
    if logs:
        storage._backend.append_logs(logs)
    return [number[t] for t in left]
