"""Euro NCAP-style whiplash scoring from criteria, with the limits read from TOML files.

A protocol is one TOML file (``scoring/limits/<name>.toml`` in the package, or any path):
``[protocol]`` metadata, ``[assignment.min_delta_v_kmh]`` (which limit set scores a pulse) and
one table per limit set, each with ``[<set>.criteria]`` (per criterion: ``unit``, optional
``hpl`` and ``lpl`` (both or neither), ``cl``, ``points``) and optional ``[[<set>.deductions]]``
rules (``criterion``, ``above``, ``points``, optional ``unit``, ``description``) and optional
``[[<set>.joint_caps]]`` rules (``criteria``, a list of two or more names, ``limits``, one number
each, optional ``description``): a joint cap caps the test only when every one of its criteria
exceeds its limit (Euro NCAP 2026: T1 acceleration AND T-HRC(start)). Nothing in the code names
a criterion: another protocol (another Euro NCAP version, JNCAP) is another file.

Scoring of one test (Kaya & Himmetoglu 2024, Section 5.2): the rules of
:mod:`seattune.scoring.rules` (sliding scale, capping, joint caps, deductions, floor at 0),
defined there once for the exact score here and the smooth one of the gradient path.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Mapping

from seattune import _input
from seattune.criteria.backend import EXACT
from seattune.errors import InputError
from seattune.scoring import rules

DEFAULT_PROTOCOL = "kaya2024"
"""The protocol every command, study and function scores against unless told otherwise (the
paper's Table 5, ``scoring/limits/kaya2024.toml``): the one place its name is spelled."""

_CRITERION_KEYS = {"unit", "hpl", "lpl", "cl", "points"}
_DEDUCTION_KEYS = {"criterion", "above", "points", "unit", "description"}
_JOINT_KEYS = {"criteria", "limits", "description"}
_SET_KEYS = {"description", "criteria", "deductions", "joint_caps"}


@dataclass(frozen=True)
class CriterionLimits:
    """Limits of one criterion: unit, HPL, LPL, CL (None where the table has none), points."""

    name: str
    unit: str
    hpl: float | None = None
    lpl: float | None = None
    cl: float | None = None
    points: float = 1.0

    @property
    def sliding(self) -> bool:
        """True when the criterion earns points on the HPL-LPL sliding scale."""
        return self.hpl is not None and self.lpl is not None


@dataclass(frozen=True)
class Deduction:
    """Deduct ``points`` when ``criterion`` is strictly above ``above``."""

    criterion: str
    above: float
    points: float
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class JointCap:
    """Cap the test when every criterion of ``criteria`` is strictly above its limit."""

    criteria: tuple[str, ...]
    limits: tuple[float, ...]
    description: str = ""

    @property
    def name(self) -> str:
        """How the cap is reported (``capped_by``, percent of capping): the names joined by '&'."""
        return "&".join(self.criteria)


@dataclass(frozen=True)
class LimitSet:
    """One column of limits (e.g. ``medium`` = SN16, ``high`` = TR24) of a protocol."""

    name: str
    protocol: str
    source: str
    description: str
    criteria: Mapping[str, CriterionLimits]
    deductions: tuple[Deduction, ...] = ()
    joint_caps: tuple[JointCap, ...] = ()

    @property
    def max_points(self) -> float:
        """Sum of the points of the sliding-scale criteria."""
        return float(sum(c.points for c in self.criteria.values() if c.sliding))


@dataclass(frozen=True)
class Protocol:
    """A protocol file: its limit sets and the delta-V rule assigning a set to each pulse."""

    name: str
    title: str
    source: str
    path: str
    limit_sets: Mapping[str, LimitSet]
    min_delta_v_kmh: Mapping[str, float] = field(default_factory=dict)
    windows: Mapping[str, str] = field(default_factory=dict)
    """Evaluation window per criterion (``[windows]`` of the file; seattune.criteria.whiplash:
    ``t_hrc_end``, ``record``, ``rebound``); criteria not named keep the Euro NCAP default."""

    @property
    def criterion_windows(self) -> dict[str, str]:
        """The windows :func:`seattune.criteria.compute_criteria` takes for this protocol."""
        from seattune.criteria.whiplash import EURO_NCAP_WINDOWS

        return {**EURO_NCAP_WINDOWS, **self.windows}


@dataclass(frozen=True)
class Score:
    """Score of one test.

    points: total (0 when capped; deductions applied, floored at 0). criterion_points: points
    of each sliding-scale criterion, before capping and deductions. capped: whether any CL was
    exceeded; capped_by: those criteria, in file order. deduction: sum of the deductions
    triggered (reported even when capped). max_points: the set's maximum.
    """

    points: float
    criterion_points: dict[str, float]
    capped: bool
    capped_by: list[str]
    deduction: float
    max_points: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict of the fields."""
        return {"points": self.points, "criterion_points": dict(self.criterion_points),
                "capped": self.capped, "capped_by": list(self.capped_by),
                "deduction": self.deduction, "max_points": self.max_points}


# ---------------------------------------------------------------------------------------------
# Loading


def available_protocols() -> list[str]:
    """Names of the protocol files shipped in ``seattune/scoring/limits``."""
    folder = resources.files("seattune.scoring") / "limits"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _resolve(name_or_path: str | os.PathLike) -> tuple[str, bytes]:
    text = os.fspath(name_or_path)
    if isinstance(name_or_path, os.PathLike) or text.endswith(".toml") or os.sep in text or "/" in text:
        return text, _input.read_bytes(text, "protocol file")  # bounded: a device or FIFO refused by name
    names = available_protocols()
    if text not in names:
        raise InputError("protocol", f"{text!r} is not a packaged protocol; expected one of "
                                     f"{', '.join(names)} or a path to a .toml file")
    res = resources.files("seattune.scoring") / "limits" / f"{text}.toml"
    return f"seattune/scoring/limits/{text}.toml", res.read_bytes()


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(where, f"{value!r}: expected a finite number")
    return float(value)


def _string(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise InputError(where, f"{value!r}: expected a string")
    return value


def _table(value: Any, where: str) -> dict:
    if not isinstance(value, dict):
        raise InputError(where, f"{value!r}: expected a table")
    return value


def _unknown(table: dict, allowed: set[str], where: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise InputError(f"{where}.{extra[0]}", f"unknown key; expected one of {', '.join(sorted(allowed))}")


def _criterion(name: str, raw: Any, where: str) -> CriterionLimits:
    raw = _table(raw, where)
    _unknown(raw, _CRITERION_KEYS, where)
    if "unit" not in raw:
        raise InputError(f"{where}.unit", "missing: expected the criterion's unit (\"-\" if none)")
    vals = {k: _number(raw[k], f"{where}.{k}") for k in ("hpl", "lpl", "cl") if k in raw}
    if ("hpl" in vals) != ("lpl" in vals):
        raise InputError(where, "has only one of hpl and lpl: expected both (sliding scale) or neither")
    if "hpl" in vals and not vals["hpl"] < vals["lpl"]:
        raise InputError(f"{where}.hpl", f"hpl {vals['hpl']:g} not below lpl {vals['lpl']:g}: "
                                         "expected HPL < LPL (lower values are better)")
    points = _number(raw.get("points", 1.0), f"{where}.points")
    if points < 0:
        raise InputError(f"{where}.points", f"{points:g}: expected >= 0")
    return CriterionLimits(name, _string(raw["unit"], f"{where}.unit"), vals.get("hpl"),
                           vals.get("lpl"), vals.get("cl"), points)


def _deduction(raw: Any, where: str) -> Deduction:
    raw = _table(raw, where)
    _unknown(raw, _DEDUCTION_KEYS, where)
    for key in ("criterion", "above", "points"):
        if key not in raw:
            raise InputError(f"{where}.{key}", "missing: a deduction needs criterion, above and points")
    return Deduction(_string(raw["criterion"], f"{where}.criterion"), _number(raw["above"], f"{where}.above"),
                     _number(raw["points"], f"{where}.points"), _string(raw.get("unit", ""), f"{where}.unit"),
                     _string(raw.get("description", ""), f"{where}.description"))


def _joint_cap(raw: Any, where: str) -> JointCap:
    raw = _table(raw, where)
    _unknown(raw, _JOINT_KEYS, where)
    for key in ("criteria", "limits"):
        if key not in raw:
            raise InputError(f"{where}.{key}", "missing: a joint cap needs criteria and limits")
    names, limits = raw["criteria"], raw["limits"]
    if not isinstance(names, list) or len(names) < 2 or not all(isinstance(n, str) for n in names):
        raise InputError(f"{where}.criteria", f"{names!r}: expected a list of two or more criterion names")
    if len(set(names)) != len(names):
        raise InputError(f"{where}.criteria", f"{names!r}: a criterion appears twice")
    if not isinstance(limits, list) or len(limits) != len(names):
        raise InputError(f"{where}.limits", f"{limits!r}: expected a list of {len(names)} numbers, one per criterion")
    values = tuple(_number(v, f"{where}.limits[{i}]") for i, v in enumerate(limits))
    return JointCap(tuple(names), values, _string(raw.get("description", ""), f"{where}.description"))


def load_protocol(name_or_path: str | os.PathLike) -> Protocol:
    """Read a protocol: a packaged name (``"kaya2024"``) or a path to a TOML file."""
    where, data = _resolve(name_or_path)
    try:
        doc = _input.parse_toml(_input.decode(data, where, "protocol file"), where)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(where, f"invalid TOML: {exc}") from None
    meta = _table(doc.get("protocol"), f"{where}: [protocol]")
    _unknown(meta, {"name", "title", "source"}, f"{where}: protocol")
    name = _string(meta.get("name"), f"{where}: protocol.name")
    title = _string(meta.get("title", name), f"{where}: protocol.title")
    source = _string(meta.get("source", ""), f"{where}: protocol.source")
    sets: dict[str, LimitSet] = {}
    for set_name, raw in doc.items():
        if set_name in ("protocol", "assignment", "windows"):
            continue
        w = f"{where}: {set_name}"
        raw = _table(raw, w)
        _unknown(raw, _SET_KEYS, w)
        crit_raw = _table(raw.get("criteria"), f"{w}.criteria")
        if not crit_raw:
            raise InputError(f"{w}.criteria", "empty: expected at least one criterion")
        criteria = {c: _criterion(c, v, f"{w}.criteria.{c}") for c, v in crit_raw.items()}
        ded_raw = raw.get("deductions", [])
        if not isinstance(ded_raw, list):
            raise InputError(f"{w}.deductions", "expected an array of tables ([[...deductions]])")
        deductions = tuple(_deduction(d, f"{w}.deductions[{i}]") for i, d in enumerate(ded_raw))
        joint_raw = raw.get("joint_caps", [])
        if not isinstance(joint_raw, list):
            raise InputError(f"{w}.joint_caps", "expected an array of tables ([[...joint_caps]])")
        joint_caps = tuple(_joint_cap(j, f"{w}.joint_caps[{i}]") for i, j in enumerate(joint_raw))
        description = _string(raw.get("description", ""), f"{w}.description")
        sets[set_name] = LimitSet(set_name, name, source, description, criteria, deductions, joint_caps)
    if not sets:
        raise InputError(where, "no limit sets: expected at least one table besides [protocol]")
    assignment = _table(doc.get("assignment", {}), f"{where}: assignment")
    _unknown(assignment, {"min_delta_v_kmh"}, f"{where}: assignment")
    rule = _table(assignment.get("min_delta_v_kmh", {}), f"{where}: assignment.min_delta_v_kmh")
    thresholds = {}
    for set_name, v in rule.items():
        if set_name not in sets:
            raise InputError(f"{where}: assignment.min_delta_v_kmh.{set_name}",
                             f"unknown limit set; expected one of {', '.join(sets)}")
        thresholds[set_name] = _number(v, f"{where}: assignment.min_delta_v_kmh.{set_name}")
    from seattune.criteria.whiplash import EURO_NCAP_WINDOWS, WINDOW_KINDS

    windows = _table(doc.get("windows", {}), f"{where}: windows")
    for crit_name, kind in windows.items():
        if crit_name not in EURO_NCAP_WINDOWS:
            raise InputError(f"{where}: windows.{crit_name}",
                             f"not a windowed criterion; expected one of {', '.join(EURO_NCAP_WINDOWS)}")
        if kind not in WINDOW_KINDS:
            raise InputError(f"{where}: windows.{crit_name}", f"{kind!r}: expected one of {', '.join(WINDOW_KINDS)}")
    return Protocol(name, title, source, where, sets, thresholds, dict(windows))


def load_limits(name_or_path: str | os.PathLike) -> dict[str, LimitSet]:
    """The limit sets of a protocol (packaged name or TOML path), by set name."""
    return dict(load_protocol(name_or_path).limit_sets)


def assign_limit_set(pulse: str, delta_v_kmh: float, protocol: Protocol,
                     overrides: Mapping[str, str] | None = None) -> str:
    """Name of the limit set that scores ``pulse``.

    ``overrides`` (pulse name -> set name) wins; otherwise the set with the largest
    ``min_delta_v_kmh`` not above ``delta_v_kmh`` (kaya2024: ``high`` from 20 km/h, so SN20 is
    high; ``medium`` below).
    """
    if overrides and pulse in overrides:
        chosen = overrides[pulse]
        if chosen not in protocol.limit_sets:
            raise InputError(f"overrides[{pulse!r}]", f"{chosen!r}: expected one of "
                                                      f"{', '.join(protocol.limit_sets)}")
        return chosen
    dv = _number(delta_v_kmh, f"delta_v_kmh of pulse {pulse!r}")
    eligible = [(thr, name) for name, thr in protocol.min_delta_v_kmh.items() if thr <= dv]
    if not eligible:
        raise InputError(f"pulse {pulse!r}", f"delta-V {dv:g} km/h is below every threshold of "
                                             f"{protocol.name} {dict(protocol.min_delta_v_kmh)}; "
                                             "pass an override")
    return max(eligible)[1]


# ---------------------------------------------------------------------------------------------
# Scoring


def sliding_points(value: float, lim: CriterionLimits) -> float:
    """Points on the HPL-LPL scale: full at or below HPL, 0 at or above LPL, linear between."""
    return rules.sliding_points(EXACT, value, lim)


def score(criteria: Mapping[str, Any], limits: LimitSet) -> Score:
    """Score one test's ``criteria`` (name -> value in the set's units) against ``limits``
    (the rules: :mod:`seattune.scoring.rules`)."""
    points = rules.criterion_points(EXACT, criteria, limits)
    cap_list = rules.caps(EXACT, criteria, limits)
    deduction = rules.deduction(EXACT, criteria, limits)
    total, _ = rules.total(EXACT, points, cap_list, deduction)
    capped_by = [name for name, exceeded in cap_list if exceeded]
    return Score(float(total), points, bool(capped_by), capped_by, float(deduction), limits.max_points)


def percent_of_capping(criteria: Mapping[str, Any], limits: LimitSet) -> dict[str, float]:
    """Each criterion with a CL as a percentage of it (the paper's Figure 8 measure); a joint cap
    as the smallest of its criteria's percentages (it caps only when all reach 100 %)."""
    return rules.percent_of_capping(EXACT, criteria, limits)


def hpl_margin(criteria: Mapping[str, Any], limits: LimitSet) -> float:
    """Headroom below the higher performance limits, in points: the sum over the sliding-scale
    criteria of ``points * clip((HPL - value) / (LPL - HPL), 0, 1)``, the sliding scale continued
    below the HPL for at most one more band (0 at or above the HPL). The score saturates at the
    HPL; this does not, so it ranks designs that earn full points."""
    return float(rules.hpl_margin(EXACT, criteria, limits))


def capping_margin(criteria: Mapping[str, Any], limits: LimitSet) -> float:
    """Headroom below the capping limits, in points: ``max_points * clip(1 - p / 100, 0, 1)``, p the
    mean of :func:`percent_of_capping` (the paper's Figure 8 measure)."""
    return float(rules.capping_margin(EXACT, criteria, limits))
