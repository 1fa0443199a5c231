"""Check and repair an Optuna journal file: cut records, foreign lines, copied blocks.

Optuna's journal is one JSON record per line, appended with a single write; a study or trial has
no id of its own: the n-th creation record creates study or trial n-1, and later records name
them by that number (:mod:`seattune.optimize._journal_format`). The damage seen in practice:

* a write cut off (``No space left on device``, a crash): a record without its end, which the
  next write appends onto, or a line gone altogether;
* foreign content: a line of another program (other JSON, an unknown ``op_code``, bytes);
* a block written twice (``cat journal.log >> journal.log``, a restored copy appended).

:func:`repair` rebuilds a journal Optuna replays as the study was, keeping every complete trial
whose records survive (docs/faults.md, "Repairing a journal", states the rules):

1. lines that are not records are dropped; a record a later write appended onto a cut one (it
   starts at its own ``{"op_code"``) is kept;
2. a byte-identical repeat of a time-stamped record (a creation or a state change: each carries
   its writer's random id and a microsecond time) is a copy, and so is every record of the run of
   repeated lines around it: dropped;
3. a lost creation record is rebuilt where later records show it (they name a study or trial
   that does not exist yet, or a worker's first record after its creation names another trial):
   a trial as it was created (RUNNING, or WAITING when its next record takes it from the queue,
   its start time the one of the trial created before it) with the user attribute ``repaired``;
   a study with the name and directions of the next study-creation record naming a study not yet
   created (every worker of a run writes one), else of the study file text the study keeps;
4. a complete trial that lost one of its other records (the cut record names the trial, or its
   writer's trial, or, when the cut left less than the writer's id, any trial running then) is
   marked FAIL with the reason (its values kept in the user attribute ``values_before_repair``):
   nothing half-recorded is kept as a result;
5. every trial left RUNNING (its finishing record lost, or its run killed) is marked FAIL.

The repaired file is checked by replaying it with Optuna, written beside the journal, fsynced and
renamed over it; the original is kept as ``<name>.damaged-<UTC time>``. A file that is not a
journal (no record, or fewer records than other lines), a device or a pipe, or one larger than
:data:`MAX_BYTES`, is refused (:class:`~seattune.errors.InputError`) and left untouched.
"""

from __future__ import annotations

import datetime
import json
import os
import shutil
import stat
import tempfile
from pathlib import Path

from seattune import _io
from seattune.errors import Fault, InputError
from seattune.optimize import _journal_format as fmt
from seattune.optimize._journal_rebuild import Damage, Rec, Renumber, Slot, fail_damaged

MAX_BYTES = 1 << 30  # 1 GiB: a study of 10 000 trials writes about 25 MB


# ------------------------------------------------------------------ reading
def read_journal(path: Path) -> bytes:
    """The bytes of the journal file ``path``, refusing what cannot be one (a device, a pipe, a
    folder, a file over :data:`MAX_BYTES`) before reading it."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return b""
    if not stat.S_ISREG(st.st_mode):
        raise InputError(str(path), "not a regular file (a device, a pipe or a folder): expected an Optuna journal "
                                    "file; nothing was changed")
    if st.st_size > MAX_BYTES:
        raise InputError(str(path), f"{st.st_size} bytes: larger than any study journal ({MAX_BYTES} bytes at most); "
                                    "nothing was changed")
    with open(path, "rb") as fh:
        data = fh.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise InputError(str(path), f"grew past {MAX_BYTES} bytes while read: not a study journal; nothing was changed")
    return data


def _pieces(line: bytes, number: int, tail: bool) -> tuple[list, str | None]:
    """The records of one line and the slots of what is lost in it, and why it is not a record."""
    obj, why = fmt.parse(line)
    if obj is not None and not tail:
        return [Rec(number, line, obj)], None
    if tail:
        why = "no newline at the end (a write cut off)" if obj is not None else f"{why}, and no newline at the end"
    starts = [i for i in _find_all(line, fmt.RECORD_START) if i > 0]
    kept, end = [], len(line)
    if not tail:
        for s in starts:  # the first place from which the rest of the line is one whole record
            if fmt.is_record(line[s:]):
                kept, end = [Rec(number, line[s:], json.loads(line[s:]))], s
                break
    bounds = [0] + [s for s in starts if s < end] + [end]
    slots = []
    for a, b in zip(bounds, bounds[1:]):
        piece = line[a:b]
        if not piece and a == 0 and b == end and not tail:
            slots.append(Slot(number, False))  # an empty line
        elif piece:  # mid-file, a piece that is JSON on its own is another program's line, not a cut
            cut = fmt.looks_cut(piece) and (tail or not _json(piece))
            slots.append(Slot(number, cut, *fmt.prefix_fields(piece)) if cut else Slot(number, False))
    return slots + kept, why


def _json(piece: bytes) -> bool:
    try:
        json.loads(piece)
        return True
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        return False


def _find_all(data: bytes, needle: bytes):
    i = data.find(needle)
    while i >= 0:
        yield i
        i = data.find(needle, i + 1)


def scan(path: Path, data: bytes) -> tuple[list, Damage]:
    """The file's records and lost-record slots in order, and the damage counts; refuses a file
    that is not a journal."""
    *lines, tail = data.split(b"\n")
    items, damage, bad, first_why = [], Damage(), 0, None
    for number, line in enumerate(lines + ([tail] if tail else []), start=1):
        got, why = _pieces(line, number, tail=bool(tail) and number == len(lines) + 1)
        items += got
        if why is not None:
            damage.line = damage.line or number
            first_why = first_why or (number, why)
            recs = [g for g in got if isinstance(g, Rec)]
            damage.recovered += len(recs)
            bad += not recs
            for s in got:
                if isinstance(s, Slot):
                    damage.cut += s.cut
                    damage.foreign += not s.cut
    records = sum(isinstance(i, Rec) for i in items)
    if data and (records == 0 or bad > records):
        number, why = first_why
        raise InputError(str(path), f"not an Optuna journal: {bad} of {len(lines) + bool(tail)} lines are not journal "
                                    f"records (line {number}: {why}); expected {fmt.EXPECTED}; nothing was changed")
    return items, damage


def _drop_copies(items: list, damage: Damage) -> list:
    """Rule 2: drop runs of repeated records that hold a time-stamped repeat."""
    seen, repeated = set(), []
    for item in items:
        repeated.append(isinstance(item, Rec) and item.raw in seen)
        if isinstance(item, Rec):
            seen.add(item.raw)
    drop = [False] * len(items)
    i = 0
    while i < len(items):
        if not repeated[i]:
            i += 1
            continue
        j = i
        while j < len(items) and (repeated[j] or isinstance(items[j], Slot)):
            j += 1
        run = [k for k in range(i, j) if repeated[k]]
        if any(fmt.stamped(items[k].obj) for k in run):
            for k in run:
                drop[k] = True
        i = j
    kept = [item for item, d in zip(items, drop) if not d]
    damage.repeats = sum(drop)
    if damage.repeats:
        first = next(item.line for item, d in zip(items, drop) if d)
        damage.line = min(damage.line or first, first)
    return kept

# ------------------------------------------------------------------ the repair
def plan(path: str | Path) -> tuple[list, Damage]:
    """The repaired records of the journal ``path`` and its damage (falsy: nothing to repair)."""
    path = Path(path)
    items, damage = scan(path, read_journal(path))
    items = _drop_copies(items, damage)
    out = Renumber(path, items, damage).run()
    if not damage:  # nothing lost, copied or foreign: a healthy journal, however many RUNNING trials
        return [i for i in out if isinstance(i, Rec)], damage
    return fail_damaged(out, damage), damage


def check(path: str | Path) -> Damage:
    """What is damaged in the journal at ``path`` (falsy when nothing is); refuses a non-journal."""
    return plan(path)[1]


def repair(path: str | Path) -> tuple[Damage, Path | None]:
    """Repair the journal ``path`` (see the module docstring), keeping the original as
    ``<name>.damaged-<UTC time>``. Call only while no process writes to the file. Returns the
    damage and the saved copy (None: nothing to repair, the file untouched)."""
    path = Path(path)
    if not path.exists():
        return Damage(), None
    records, damage = plan(path)
    if not damage:
        return damage, None
    data = b"".join(r.raw + b"\n" for r in records)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".repair", dir=path.parent)
    try:
        os.fchmod(fd, stat.S_IMODE(os.stat(path).st_mode))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        _verify(path, tmp)
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        saved = _backup(path, stamp)
        os.replace(tmp, path)
        _io.fsync_dir(path.parent)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return damage, saved


def _backup(path: Path, stamp: str) -> Path:
    """Copy ``path`` to a new ``<name>.damaged-<stamp>[-k]`` (never over an earlier copy), fsynced."""
    for k in range(1000):
        saved = path.with_name(f"{path.name}.damaged-{stamp}" + (f"-{k}" if k else ""))
        try:
            with open(saved, "xb") as out, open(path, "rb") as src:
                shutil.copyfileobj(src, out)
                out.flush()
                os.fsync(out.fileno())
        except FileExistsError:
            continue
        shutil.copystat(path, saved)
        return saved
    raise Fault(str(path), "1000 saved copies of this journal already exist beside it; remove old ones")


def _verify(path: Path, tmp: str) -> None:
    """Replay the repaired file with Optuna: every study and trial loads, none is RUNNING."""
    import optuna
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    try:
        storage = JournalStorage(JournalFileBackend(tmp))
        running = [t.number for s in storage.get_all_studies()
                   for t in storage.get_all_trials(s._study_id, states=(optuna.trial.TrialState.RUNNING,))]
    except Exception as exc:  # a repair Optuna cannot replay: keep the original as it is
        raise Fault(str(path), f"the repaired journal does not replay ({type(exc).__name__}: {exc}); nothing was "
                               "changed: report this with the file") from None
    if running:
        raise Fault(str(path), f"the repaired journal leaves trial(s) {running} RUNNING; nothing was changed: report "
                               "this with the file")
