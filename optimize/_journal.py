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
from dataclasses import dataclass, field
from pathlib import Path

from seattune import _io
from seattune.errors import Fault, InputError
from seattune.optimize import _journal_format as fmt

MAX_BYTES = 1 << 30  # 1 GiB: a study of 10 000 trials writes about 25 MB
REPAIR_WORKER = "seattune-repair-journal"


@dataclass
class Damage:
    line: int = 0                # 1-based line of the first damage (0: none)
    cut: int = 0                 # cut records dropped
    recovered: int = 0           # records kept that a later write had appended onto a cut one
    foreign: int = 0             # lines (or parts) of foreign content dropped
    repeats: int = 0             # records of a copied block dropped
    rebuilt: list = field(default_factory=list)   # records rebuilt ("creation of trial 3", "start of trial 0")
    failed: list = field(default_factory=list)    # trial numbers marked FAIL

    def __bool__(self) -> bool:
        return bool(self.cut or self.foreign or self.repeats or self.rebuilt or self.failed)

    def describe(self) -> str:
        parts = [f"dropped {self.cut} cut-off record(s)" if self.cut else "",
                 f"{self.foreign} foreign line(s)" if self.foreign else "",
                 f"{self.repeats} copied record(s)" if self.repeats else ""]
        text = ", ".join(p for p in parts if p) or "dropped nothing"
        text += f" from line {self.line} on"
        if self.recovered:
            text += f", kept {self.recovered} record(s) appended after them"
        if self.rebuilt:
            text += f"; rebuilt the lost {', '.join(self.rebuilt)}"
        if self.failed:
            text += f"; marked trial(s) {', '.join(map(str, self.failed))} FAIL (a record lost or left RUNNING)"
        return text


@dataclass
class _Rec:
    line: int
    raw: bytes
    obj: dict


@dataclass
class _Slot:
    """A record lost at this point of the file (``cut``), or foreign content dropped here."""
    line: int
    cut: bool
    op: int | None = None
    worker: str | None = None
    trial: int | None = None
    explained: bool = False     # a lost creation record, rebuilt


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
        return [_Rec(number, line, obj)], None
    if tail:
        why = "no newline at the end (a write cut off)" if obj is not None else f"{why}, and no newline at the end"
    starts = [i for i in _find_all(line, fmt.RECORD_START) if i > 0]
    kept, end = [], len(line)
    if not tail:
        for s in starts:  # the first place from which the rest of the line is one whole record
            if fmt.is_record(line[s:]):
                kept, end = [_Rec(number, line[s:], json.loads(line[s:]))], s
                break
    bounds = [0] + [s for s in starts if s < end] + [end]
    slots = []
    for a, b in zip(bounds, bounds[1:]):
        piece = line[a:b]
        if not piece and a == 0 and b == end and not tail:
            slots.append(_Slot(number, False))  # an empty line
        elif piece:  # mid-file, a piece that is JSON on its own is another program's line, not a cut
            cut = fmt.looks_cut(piece) and (tail or not _json(piece))
            slots.append(_Slot(number, cut, *fmt.prefix_fields(piece)) if cut else _Slot(number, False))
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
            recs = [g for g in got if isinstance(g, _Rec)]
            damage.recovered += len(recs)
            bad += not recs
            for s in got:
                if isinstance(s, _Slot):
                    damage.cut += s.cut
                    damage.foreign += not s.cut
    records = sum(isinstance(i, _Rec) for i in items)
    if data and (records == 0 or bad > records):
        number, why = first_why
        raise InputError(str(path), f"not an Optuna journal: {bad} of {len(lines) + bool(tail)} lines are not journal "
                                    f"records (line {number}: {why}); expected {fmt.EXPECTED}; nothing was changed")
    return items, damage


def _drop_copies(items: list, damage: Damage) -> list:
    """Rule 2: drop runs of repeated records that hold a time-stamped repeat."""
    seen, repeated = set(), []
    for item in items:
        repeated.append(isinstance(item, _Rec) and item.raw in seen)
        if isinstance(item, _Rec):
            seen.add(item.raw)
    drop = [False] * len(items)
    i = 0
    while i < len(items):
        if not repeated[i]:
            i += 1
            continue
        j = i
        while j < len(items) and (repeated[j] or isinstance(items[j], _Slot)):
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


# ------------------------------------------------------------------ rebuilding lost creations
def _stamp(obj: dict) -> str | None:
    return next((obj[k] for k in fmt.STAMPED_KEYS if isinstance(obj.get(k), str)), None)


def _record(**fields) -> _Rec:
    obj = {"op_code": fields.pop("op_code"), "worker_id": REPAIR_WORKER, **fields}
    return _Rec(0, json.dumps(obj, separators=(",", ":")).encode(), obj)


class _Renumber:
    """Rule 3: put back the creation records later records show were lost."""

    def __init__(self, path: Path, items: list, damage: Damage):
        self.path, self.items, self.damage = path, items, damage
        self.out: list = []
        self.names: dict[str, int] = {}      # live study name -> id
        self.study_pos: dict[int, int] = {}  # study id -> index in out after its creation
        self.n_studies = self.n_trials = 0
        self.trial_study: dict[int, int] = {}
        self.waiting: set[int] = set()        # queued trials no record has taken yet
        self.last_stamp: str | None = None
        self.after_create = 0                # index in out just after the latest trial creation
        self.last_start: str | None = next((_stamp(i.obj) for i in items if isinstance(i, _Rec) and _stamp(i.obj)),
                                           None)
        self.evidence = self._worker_evidence()
        self.first_ref: dict[int, dict] = {}
        for item in items:
            if isinstance(item, _Rec) and "trial_id" in item.obj:
                self.first_ref.setdefault(item.obj["trial_id"], item.obj)

    def _worker_evidence(self) -> dict[int, int]:
        """Trial id of each sampler-asked creation (by its index), from its writer's next record
        about a trial: a process works on the trial it created."""
        pending, out = {}, {}
        for index, item in enumerate(self.items):
            if not isinstance(item, _Rec):
                continue
            w = item.obj["worker_id"]
            if item.obj["op_code"] == 4:
                pending[w] = index if "state" not in item.obj else None
            elif "trial_id" in item.obj and pending.get(w) is not None:
                out[pending.pop(w)] = item.obj["trial_id"]
        return out

    def run(self) -> list:
        for index, item in enumerate(self.items):
            if isinstance(item, _Slot):
                self.out.append(item)
                continue
            obj = item.obj
            op = obj["op_code"]
            self.last_stamp = _stamp(obj) or self.last_stamp
            if "study_id" in obj and obj["study_id"] >= self.n_studies:
                self._lost_studies(obj["study_id"], index, item.line)
            if "trial_id" in obj and obj["trial_id"] >= self.n_trials:
                self._lost_trials(obj["trial_id"] + 1, item.line)
            if obj.get("trial_id") in self.waiting:
                self._taken(obj, item.line)
            if op == 4:
                e = self.evidence.get(index)
                if e is not None and e > self.n_trials:
                    self._lost_trials(e, item.line)
                self._created_trial(obj["study_id"], item, obj.get("datetime_start"))
                continue
            self.out.append(item)
            if op == 0 and obj["study_name"] not in self.names:
                self._created_study(obj["study_name"])
            elif op == 1:
                self.names = {n: s for n, s in self.names.items() if s != obj["study_id"]}
        return self.out

    def _created_study(self, name: str) -> None:
        self.names[name] = self.n_studies
        self.study_pos[self.n_studies] = len(self.out)
        self.n_studies += 1

    def _insert(self, pos: int, item: _Rec) -> None:
        self.out.insert(pos, item)
        self.after_create = pos + 1
        self.study_pos = {s: p + (pos < p) for s, p in self.study_pos.items()}

    def _created_trial(self, study_id: int, item: _Rec, start) -> None:
        """A surviving creation goes where it was; a rebuilt one just after the creation before
        it (nothing names the lost trial in between)."""
        self._insert(max(self.after_create, self.study_pos.get(study_id, 0)) if item.line == 0 else len(self.out), item)
        self.trial_study[self.n_trials] = study_id
        if item.obj.get("state") == fmt.WAITING:
            self.waiting.add(self.n_trials)
        self.n_trials += 1
        self.last_start = start or self.last_start

    def _lost_trials(self, upto: int, line: int) -> None:
        while self.n_trials < upto:
            t = self.n_trials
            study = self.trial_study.get(t - 1, min(self.study_pos, default=0))
            ref = self.first_ref.get(t, {})
            if ref.get("op_code") == 6 and ref.get("state") == fmt.RUNNING:  # taken from the queue next
                rec = _record(op_code=4, study_id=study, datetime_start=None, state=fmt.WAITING, value=None,
                              values=None, distributions={}, params={}, user_attrs={}, system_attrs={},
                              intermediate_values={})
            else:
                rec = _record(op_code=4, study_id=study, datetime_start=self.last_start
                              or datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="microseconds"))
            slot = self._unexplained_slot(self.after_create, 4)
            if slot is not None:  # the lost creation was there
                self.after_create = slot + 1
            self._created_trial(study, rec, None)
            note = _record(op_code=8, trial_id=t, user_attr={"repaired": "its creation record was lost; repair-journal "
                                                             "rebuilt it (the start time is the previous trial's)"})
            self._insert(self.after_create, note)
            self.damage.rebuilt.append(f"creation of trial {t}")
            self.damage.line = min(self.damage.line or line, line) if line else self.damage.line

    def _taken(self, obj: dict, line: int) -> None:
        """A queued trial is taken by a RUNNING record; a record about it before that shows
        that record was lost: rebuilt where it was (or just before), its time the latest seen."""
        t = obj["trial_id"]
        self.waiting.discard(t)
        if obj["op_code"] == 6 and obj["state"] == fmt.RUNNING:
            return
        slot = self._unexplained_slot(self.after_create, 6)
        rec = _record(op_code=6, trial_id=t, state=fmt.RUNNING, values=None,
                      datetime_start=self.last_stamp or self.last_start)
        self.out.insert(len(self.out) if slot is None else slot + 1, rec)
        self.damage.rebuilt.append(f"the start of trial {t}")
        self.damage.line = min(self.damage.line or line, line)

    def _unexplained_slot(self, start: int, op: int) -> int | None:
        """The latest cut record from ``start`` on that may be the lost creation (its operation
        unknown or ``op``), marked as that creation (no trial lost a record there)."""
        for index in range(len(self.out) - 1, start - 1, -1):
            slot = self.out[index]
            if isinstance(slot, _Slot) and slot.cut and slot.op in (None, op) and not slot.explained:
                slot.op, slot.explained = op, True
                return index
        return None

    def _lost_studies(self, upto_id: int, index: int, line: int) -> None:
        while self.n_studies <= upto_id:
            self._unexplained_slot(0, 0)
            name, directions = self._study_name(self.n_studies, index, line)
            self.out.append(_record(op_code=0, study_name=name, directions=directions))
            self._created_study(name)
            self.damage.rebuilt.append(f"creation of study {name!r}")
            self.damage.line = min(self.damage.line or line, line)

    def _study_name(self, study_id: int, index: int, line: int) -> tuple[str, list]:
        """Name and directions of a lost study: the next creation record of a study not yet
        created, else the study file text the study keeps (``study_definitions``)."""
        for item in self.items[index:]:
            if isinstance(item, _Rec) and item.obj["op_code"] == 0 and item.obj["study_name"] not in self.names:
                return item.obj["study_name"], item.obj["directions"]
        for item in self.items[index:]:
            obj = item.obj if isinstance(item, _Rec) else {}
            attr = obj.get("user_attr", {}) if obj.get("op_code") == 2 and obj["study_id"] == study_id else {}
            if "study_definitions" in attr:
                from seattune.optimize.study import load_study

                text = next(iter(attr["study_definitions"].values()))
                definition = load_study(self.path.parent.name + ".toml", text=text)
                return definition.name, [2 if d == "maximize" else 1 for d in definition.directions]
        raise InputError(str(self.path), f"line {line} names study {study_id}, whose creation record is lost, and no "
                                         "later record names the study (no study-creation record, no stored study "
                                         "file): cannot rebuild it; nothing was changed")


# ------------------------------------------------------------------ failing what lost records
def _replay(out: list):
    """Per trial id: final state, the index in ``out`` of the record that finished it and its
    values; and per slot index, the trials it may have taken a record from."""
    state, finisher, values, holder, suspects = {}, {}, {}, {}, {}
    n = 0
    for index, item in enumerate(out):
        if isinstance(item, _Slot):
            if item.cut and not item.explained and item.op not in (0, 1, 2, 3, 4, 10):
                running = [t for t, s in state.items() if s == fmt.RUNNING]
                if item.trial is not None:
                    suspects[index] = [item.trial]
                elif item.worker is not None:
                    suspects[index] = [holder[item.worker]] if holder.get(item.worker) in running else []
                else:
                    suspects[index] = running
            continue
        obj = item.obj
        if obj["op_code"] == 4:
            state[n] = obj.get("state", fmt.RUNNING)
            if state[n] in fmt.FINISHED:
                finisher[n], values[n] = index, obj.get("values") or (None if obj.get("value") is None else [obj["value"]])
            elif state[n] == fmt.RUNNING:
                holder[obj["worker_id"]] = n
            n += 1
        elif obj["op_code"] == 6 and state.get(obj["trial_id"], fmt.COMPLETE) not in fmt.FINISHED:
            t, new = obj["trial_id"], obj["state"]
            if new == fmt.RUNNING and state[t] == fmt.RUNNING:
                continue
            state[t] = new
            if new == fmt.RUNNING:
                holder[obj["worker_id"]] = t
            if new in fmt.FINISHED:
                finisher[t], values[t] = index, obj["values"]
    return state, finisher, values, suspects


def _failing(t: int, reason: str, values, when: str) -> list:
    recs = [_record(op_code=8, trial_id=t, user_attr={"error": reason})]
    if values:
        recs.append(_record(op_code=8, trial_id=t, user_attr={"values_before_repair": values}))
    return recs + [_record(op_code=6, trial_id=t, state=fmt.FAIL, values=None, datetime_complete=when)]


def _fail_damaged(out: list, damage: Damage) -> list:
    """Rules 4 and 5."""
    state, finisher, values, suspects = _replay(out)
    now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="microseconds")
    lost = {t for ts in suspects.values() for t in ts}
    replace = {}
    for t in sorted(lost):
        if state.get(t) in (fmt.COMPLETE, fmt.PRUNED) and t in finisher:
            line = next(out[i].line for i in suspects if t in suspects[i])
            when = _stamp(out[finisher[t]].obj) or now
            replace[finisher[t]] = _failing(t, f"a record of this trial was lost (journal line {line}, cut off); "
                                               "repair-journal failed it", values.get(t), when)
            damage.failed.append(t)
    fixed = []
    for index, item in enumerate(out):
        if isinstance(item, _Slot):
            continue
        fixed += replace.get(index, [item])
    for t, s in sorted(state.items()):
        if s == fmt.RUNNING:
            fixed += _failing(t, "left RUNNING in a damaged journal (its finishing record lost, or its run killed); "
                                 "repair-journal failed it", None, now)
            damage.failed.append(t)
    damage.failed.sort()
    return fixed


# ------------------------------------------------------------------ the repair
def plan(path: str | Path) -> tuple[list, Damage]:
    """The repaired records of the journal ``path`` and its damage (falsy: nothing to repair)."""
    path = Path(path)
    items, damage = scan(path, read_journal(path))
    items = _drop_copies(items, damage)
    out = _Renumber(path, items, damage).run()
    if not damage:  # nothing lost, copied or foreign: a healthy journal, however many RUNNING trials
        return [i for i in out if isinstance(i, _Rec)], damage
    return _fail_damaged(out, damage), damage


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
