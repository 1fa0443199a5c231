"""What a line of an Optuna journal file is: a record, part of a cut record, or foreign content.

Optuna's journal (``JournalFileBackend``) is one JSON object per line, ``{"op_code": N,
"worker_id": "...", ...}``, where ``op_code`` is one of ``JournalOperation`` (0 create study,
1 delete study, 2/3 study user/system attribute, 4 create trial, 5 trial parameter, 6 trial state
and values, 7 intermediate value, 8/9 trial user/system attribute, 10 discard). Studies and
trials have no id in their creation records: the n-th creation record creates study or trial
n-1, so a lost creation record renumbers every later one (see :mod:`seattune.optimize._journal`).

:func:`problem` says what is wrong with a parsed line (None: a record Optuna replays as written);
:func:`prefix_fields` reads what survives at the start of a cut record.
"""

from __future__ import annotations

import json
import re

RECORD_START = b'{"op_code"'
EXPECTED = ('an Optuna journal record: one JSON object per line, {"op_code": 0-10, "worker_id": "...", ...} '
            "with the fields of its operation")

_NUMBER = (int, float)
# the fields each operation's replay reads (optuna/storages/journal/_storage.py), with their types
_FIELDS: dict[int, dict[str, tuple]] = {
    0: {"study_name": (str,), "directions": (list,)},
    1: {"study_id": (int,)},
    2: {"study_id": (int,), "user_attr": (dict,)},
    3: {"study_id": (int,), "system_attr": (dict,)},
    4: {"study_id": (int,), "datetime_start": (str, type(None))},
    5: {"trial_id": (int,), "param_name": (str,), "param_value_internal": _NUMBER, "distribution": (str,)},
    6: {"trial_id": (int,), "state": (int,), "values": (list, type(None))},
    7: {"trial_id": (int,), "step": (int,), "intermediate_value": _NUMBER},
    8: {"trial_id": (int,), "user_attr": (dict,)},
    9: {"trial_id": (int,), "system_attr": (dict,)},
    10: {},
}
RUNNING, COMPLETE, PRUNED, FAIL, WAITING = 0, 1, 2, 3, 4  # optuna.trial.TrialState values
FINISHED = (COMPLETE, PRUNED, FAIL)
STAMPED_KEYS = ("datetime_start", "datetime_complete")


def problem(obj) -> str | None:
    """What is wrong with ``obj`` (a parsed line) as a journal record, or None if nothing is."""
    if not isinstance(obj, dict):
        return f"a JSON {type(obj).__name__}, not an object"
    op = obj.get("op_code")
    if type(op) is not int or op not in _FIELDS:
        return f"op_code {op!r} (expected an integer 0-10)"
    if not isinstance(obj.get("worker_id"), str):
        return f"op_code {op} without a worker_id string"
    for key, types in _FIELDS[op].items():
        value = obj.get(key, _MISSING)
        if value is _MISSING or not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            return f"op_code {op} with {key} = {_short(value)}"
    if op == 0 and not all(type(d) is int and 0 <= d <= 2 for d in obj["directions"]):
        return f"op_code 0 with directions {_short(obj['directions'])}"
    if op in (2, 3, 8, 9) and len(obj.get("user_attr", obj.get("system_attr"))) != 1:
        return f"op_code {op} setting {len(obj.get('user_attr', obj.get('system_attr')))} attributes (expected 1)"
    if op in (4, 6) and "state" in obj and (type(obj["state"]) is not int or not 0 <= obj["state"] <= 4):
        return f"op_code {op} with state {_short(obj['state'])}"
    if op == 6 and obj["state"] == RUNNING and not isinstance(obj.get("datetime_start"), str):
        return "op_code 6 (state RUNNING) without datetime_start"
    if op == 6 and obj["state"] in FINISHED and not isinstance(obj.get("datetime_complete"), str):
        return "op_code 6 (a finished state) without datetime_complete"
    return None


def parse(line: bytes):
    """``(record, None)`` for a journal record, ``(None, why)`` otherwise."""
    try:
        obj = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        return None, f"not JSON ({_short(line[:40].decode('utf-8', 'replace'))})"
    why = problem(obj)
    return (obj, None) if why is None else (None, why)


def is_record(line: bytes) -> bool:
    return parse(line)[0] is not None


def stamped(record: dict) -> bool:
    """Whether ``record`` carries a time stamp that makes it unique (a study creation, a trial
    created or moved to a new state by a process): a byte-identical repeat is a copy."""
    return record["op_code"] == 0 or any(isinstance(record.get(k), str) for k in STAMPED_KEYS)


def looks_cut(piece: bytes) -> bool:
    """Whether ``piece`` is the start of a record (cut by a failed write), not foreign bytes."""
    return piece.startswith(RECORD_START) or (0 < len(piece) < len(RECORD_START) and RECORD_START.startswith(piece))


_OP = re.compile(rb'^\{"op_code":(\d+),')
_WORKER = re.compile(rb'^\{"op_code":\d+,"worker_id":"([^"\\]*)",')
_TRIAL = re.compile(rb'"trial_id":(\d+)[,}]')


def prefix_fields(piece: bytes) -> tuple[int | None, str | None, int | None]:
    """``(op_code, worker_id, trial_id)`` where the start of a cut record still shows them whole."""
    op = _OP.match(piece)
    worker = _WORKER.match(piece)
    trial = _TRIAL.search(piece) if worker else None
    return (int(op.group(1)) if op else None, worker.group(1).decode("utf-8", "replace") if worker else None,
            int(trial.group(1)) if trial else None)


_MISSING = object()


def _short(value) -> str:
    text = "missing" if value is _MISSING else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
