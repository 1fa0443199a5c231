"""Rebuilding what a damaged Optuna journal lost, for :mod:`seattune.optimize._journal`.

Rules 3 to 5 of that module: put back the creation records later records show were lost (so
every later trial keeps its number), and fail the trials that lost another record or are left
RUNNING. The input is the journal's surviving records and the slots where records were lost
(:class:`Rec`, :class:`Slot`), in file order; the output the records of the repaired file.
"""

from __future__ import annotations

import datetime
import json
from dataclasses import dataclass, field
from pathlib import Path

from seattune.errors import InputError
from seattune.optimize import _journal_format as fmt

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
class Rec:
    line: int
    raw: bytes
    obj: dict


@dataclass
class Slot:
    """A record lost at this point of the file (``cut``), or foreign content dropped here."""

    line: int
    cut: bool
    op: int | None = None
    worker: str | None = None
    trial: int | None = None
    explained: bool = False     # a lost creation record, rebuilt


# ------------------------------------------------------------------ rebuilding lost creations
def _stamp(obj: dict) -> str | None:
    return next((obj[k] for k in fmt.STAMPED_KEYS if isinstance(obj.get(k), str)), None)


def _record(**fields) -> Rec:
    obj = {"op_code": fields.pop("op_code"), "worker_id": REPAIR_WORKER, **fields}
    return Rec(0, json.dumps(obj, separators=(",", ":")).encode(), obj)


class Renumber:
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
        self.last_start: str | None = next((_stamp(i.obj) for i in items if isinstance(i, Rec) and _stamp(i.obj)),
                                           None)
        self.evidence = self._worker_evidence()
        self.first_ref: dict[int, dict] = {}
        for item in items:
            if isinstance(item, Rec) and "trial_id" in item.obj:
                self.first_ref.setdefault(item.obj["trial_id"], item.obj)

    def _worker_evidence(self) -> dict[int, int]:
        """Trial id of each sampler-asked creation (by its index), from its writer's next record
        about a trial: a process works on the trial it created."""
        pending, out = {}, {}
        for index, item in enumerate(self.items):
            if not isinstance(item, Rec):
                continue
            w = item.obj["worker_id"]
            if item.obj["op_code"] == 4:
                pending[w] = index if "state" not in item.obj else None
            elif "trial_id" in item.obj and pending.get(w) is not None:
                out[pending.pop(w)] = item.obj["trial_id"]
        return out

    def run(self) -> list:
        for index, item in enumerate(self.items):
            if isinstance(item, Slot):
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

    def _insert(self, pos: int, item: Rec) -> None:
        self.out.insert(pos, item)
        self.after_create = pos + 1
        self.study_pos = {s: p + (pos < p) for s, p in self.study_pos.items()}

    def _created_trial(self, study_id: int, item: Rec, start) -> None:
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
            if isinstance(slot, Slot) and slot.cut and slot.op in (None, op) and not slot.explained:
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
            if isinstance(item, Rec) and item.obj["op_code"] == 0 and item.obj["study_name"] not in self.names:
                return item.obj["study_name"], item.obj["directions"]
        for item in self.items[index:]:
            obj = item.obj if isinstance(item, Rec) else {}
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
        if isinstance(item, Slot):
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


def fail_damaged(out: list, damage: Damage) -> list:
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
        if isinstance(item, Slot):
            continue
        fixed += replace.get(index, [item])
    for t, s in sorted(state.items()):
        if s == fmt.RUNNING:
            fixed += _failing(t, "left RUNNING in a damaged journal (its finishing record lost, or its run killed); "
                                 "repair-journal failed it", None, now)
            damage.failed.append(t)
    damage.failed.sort()
    return fixed
