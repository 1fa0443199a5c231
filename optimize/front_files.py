"""Pareto fronts read back from what ``seattune pareto`` wrote, so committed fronts can be
re-analysed in seconds without the studies' journals (which are not committed: 2880 trials of
20 variables each).

A front file is ``<study>_front.csv`` (``trial``, the two objectives, the design variables;
floats written with ``repr``, so they read back exactly), written by :func:`write_front_file`. The folder it lies in also holds
``summary.json`` (each study's seat, trial count and generation size, the objectives'
directions, the paper's designs as evaluated) and ``hypervolume_history.csv`` (the hypervolume
per generation over every trial, which a front alone cannot give); both are used where they
name the study, so a re-analysis gives the comparison, hypervolumes and convergence of the run
that wrote the files.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from seattune.errors import InputError

FRONT_SUFFIX = "_front.csv"
_DIRECTION_BY_PREFIX = (("weighted_capping_percent", "minimize"), ("packaging_", "minimize"),
                        ("weighted_score_points", "maximize"), ("score_plus_", "maximize"))
"""The natural direction of the objective labels (optimize/study.py Objective.label), for a
front file without a summary.json beside it."""


@dataclass(frozen=True)
class FrontTrial:
    """One feasible non-dominated trial as a front file records it."""

    number: int
    values: tuple[float, float]
    params: dict
    user_attrs: dict = field(default_factory=lambda: {"feasible": True})


@dataclass(frozen=True)
class RecordedSeat:
    """What the comparison needs of a study definition: its seat (None where not recorded)."""

    seat: str | None


@dataclass
class RecordedStudy:
    """A study as its front file and the files beside it record it."""

    name: str
    objectives: list[str]
    directions: list[str]
    front: list[FrontTrial]
    seat: str | None
    trials: int | None
    generation_size: int | None
    history: list[dict]
    paper_designs: dict
    paper_feasibility: dict
    path: Path


def write_front_file(path: str | Path, objectives: Sequence[str], front: Sequence[FrontTrial],
                     variables: Sequence[str]) -> None:
    """Write ``front`` to ``path`` (``<study>_front.csv``, atomically): ``trial``, the two
    ``objectives``, then the design ``variables`` in that order; floats as ``repr``, so
    :func:`read_front_file` reads them back exactly."""
    from seattune import _io

    _io.write_csv(path, ["trial", *objectives, *variables],
                  [[t.number, *t.values, *[t.params[k] for k in variables]] for t in front])


def is_front_file(spec: str) -> bool:
    """Whether ``spec`` names a front file (<study>_front.csv) rather than a study file or name."""
    return str(spec).endswith(".csv")


def read_front_file(path: str | Path) -> RecordedStudy:
    """A study recorded by ``seattune pareto``: its front from ``path`` and, where the files
    beside it name the study, its seat, trial count, history and the paper's designs."""
    path = Path(path)
    if not path.name.endswith(FRONT_SUFFIX):
        raise InputError(str(path), f"expected a front file <study>{FRONT_SUFFIX} written by `seattune pareto` "
                                    "(or a study file .toml, or a study name)")
    if not path.is_file():
        raise InputError(str(path), "no such front file")
    name = path.name[:-len(FRONT_SUFFIX)]
    with path.open(newline="", encoding="utf-8-sig") as fh:
        rows = list(csv.reader(fh))
    if not rows or len(rows[0]) < 3 or rows[0][0] != "trial":
        raise InputError(str(path), f"header {rows[0] if rows else []!r}: expected trial, two objectives, "
                                    "then the design variables")
    header = rows[0]
    objectives, keys = header[1:3], header[3:]
    front = []
    for line, row in enumerate(rows[1:], start=2):
        try:
            numbers = [float(x) for x in row[1:]]
            trial = int(row[0])
        except ValueError:
            raise InputError(f"{path}:{line}", f"{row[:3]!r}: expected numbers") from None
        if len(row) != len(header) or not all(math.isfinite(x) for x in numbers[:2]):
            raise InputError(f"{path}:{line}", f"expected {len(header)} columns with finite objectives")
        front.append(FrontTrial(trial, (numbers[0], numbers[1]), dict(zip(keys, numbers[2:]))))

    summary = _json_beside(path)
    mine = summary.get("studies", {}).get(name, {}) if summary.get("objectives") == objectives else {}
    directions = summary.get("directions") if mine else None
    if directions is None:
        directions = [_direction(o, path) for o in objectives]
    history = _history_beside(path, name)
    size = mine.get("generation_size")
    if size is None and history:
        size = history[0]["trials"] // max(history[0]["generation"], 1)
    papers = summary.get("paper_designs", {}) if mine else {}
    return RecordedStudy(name=name, objectives=objectives, directions=list(directions), front=front,
                         seat=mine.get("seat"), trials=mine.get("trials"), generation_size=size, history=history,
                         paper_designs={k: tuple(v) for k, v in papers.items()},
                         paper_feasibility=summary.get("paper_designs_feasibility", {}) if mine else {},
                         path=path)


def _direction(objective: str, path: Path) -> str:
    for prefix, direction in _DIRECTION_BY_PREFIX:
        if objective.startswith(prefix):
            return direction
    raise InputError(str(path), f"objective {objective!r}: its direction is not known and no summary.json beside "
                                "the file records it")


def _json_beside(path: Path) -> dict:
    beside = path.with_name("summary.json")
    if not beside.is_file():
        return {}
    try:
        return json.loads(beside.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(str(beside), f"not readable as JSON ({exc}); expected the summary `seattune pareto` "
                                      "wrote beside the front file") from None


def _history_beside(path: Path, name: str) -> list[dict]:
    """The study's rows of hypervolume_history.csv beside ``path`` (empty where there is none)."""
    beside = path.with_name("hypervolume_history.csv")
    if not beside.is_file():
        return []
    out = []
    with beside.open(newline="", encoding="utf-8-sig") as fh:
        for line, row in enumerate(csv.DictReader(fh), start=2):
            if row.get("study") != name:
                continue
            try:
                out.append({"generation": int(row["generation"]), "trials": int(row["trials"]),
                            "feasible": int(row["feasible"]), "front_size": int(row["front_size"]),
                            "hypervolume": float(row["hypervolume"])})
            except (KeyError, TypeError, ValueError):
                raise InputError(f"{beside}:{line}", f"{row!r}: expected study, generation, trials, feasible, "
                                                     "front_size, hypervolume") from None
    return out
