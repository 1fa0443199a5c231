"""Design variables: named model parameters with bounds, log scale, integer or choice.

Optimizers work in an internal coordinate (``log10(value)`` for log-scale variables, the value
otherwise); :meth:`DesignVariable.to_internal` and :meth:`~DesignVariable.from_internal` convert.

A step variable (``step_from = "control.a1"`` in its ``[[parameters]]`` entry) is the difference
between its parameter and another one: ``name = "control.a2"``, ``step_from = "control.a1"``,
``lower = -40``, ``upper = 0`` sets a2 = a1 + x with x in [-40, 0], so the profile's set-points
stay ordered (a2 <= a1) whatever the sampler draws, where independent bounds let it zig-zag and
change what rule (7) means. Its Optuna name is ``"control.a2 - control.a1"``;
:func:`model_values` turns a design into model parameter values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from seattune.errors import InputError

KINDS = ("float", "int", "choice")


@dataclass(frozen=True)
class DesignVariable:
    """A design variable of a study: the model parameter it sets, its bounds (log or linear), or its
    choices."""

    name: str
    lower: float | None = None
    upper: float | None = None
    log: bool = False
    kind: str = "float"
    choices: tuple[float, ...] = ()
    parameter: str = ""
    """The model parameter the variable sets (its name, unless a step variable)."""
    step_from: str | None = None
    """A step variable: the model parameter the value is added to (see the module docstring)."""

    def __post_init__(self):
        if not self.parameter:
            object.__setattr__(self, "parameter", self.name)

    def to_internal(self, value: float) -> float:
        return math.log10(value) if self.log else float(value)

    def from_internal(self, x: float) -> float:
        v = 10.0 ** x if self.log else float(x)
        return float(round(v)) if self.kind == "int" else v

    @property
    def internal_bounds(self) -> tuple[float, float]:
        return self.to_internal(self.lower), self.to_internal(self.upper)


def model_values(variables: Sequence[DesignVariable], design: Mapping[str, float],
                 base: Mapping[str, float]) -> dict[str, float]:
    """Model parameter values of ``design`` (Optuna names -> values; variables it lacks are left
    out): a step variable's value is added to its ``step_from`` parameter's (a design variable
    listed before it, else ``base``: the fixed values over the model defaults)."""
    out: dict[str, float] = {}
    for v in variables:
        if v.name not in design:
            continue
        x = float(design[v.name])
        out[v.parameter] = x if v.step_from is None else out.get(v.step_from, base[v.step_from]) + x
    return out


def design_of(variables: Sequence[DesignVariable], values: Mapping[str, float]) -> dict[str, float]:
    """The inverse of :func:`model_values`: the design (Optuna names) that gives model parameter
    ``values`` (every variable's parameter and step origin in it)."""
    return {v.name: values[v.parameter] - (values[v.step_from] if v.step_from else 0.0) for v in variables}


def parse_design_variables(entries: Sequence[Mapping[str, Any]], where: str,
                           declared: Mapping[str, Any],
                           base: Mapping[str, float] | None = None) -> tuple[DesignVariable, ...]:
    """Validate ``[[parameters]]`` entries of a study file against the model's declarations
    (``base``: the fixed values over the model defaults, for step variables' ranges)."""
    base = base if base is not None else {k: d.default for k, d in declared.items()}
    out = []
    seen = set()
    ranges: dict[str, tuple[float, float]] = {}  # each set parameter's range over the design space
    for i, e in enumerate(entries):
        loc = f"{where}: parameters[{i}]"
        if not isinstance(e, Mapping):
            raise InputError(loc, f"expected a table, got {e!r}")
        unknown = set(e) - {"name", "lower", "upper", "log", "kind", "choices", "step_from"}
        if unknown:
            raise InputError(loc, f"unknown keys {sorted(unknown)}; expected name, lower, upper, log, kind, choices, "
                                  "step_from")
        name = e.get("name")
        if not isinstance(name, str) or name not in declared:
            raise InputError(f"{loc}.name", f"{name!r} is not a parameter of this model")
        if name in seen:
            raise InputError(f"{loc}.name", f"{name!r} appears twice")
        seen.add(name)
        kind = e.get("kind", "float")
        if kind not in KINDS:
            raise InputError(f"{loc}.kind", f"{kind!r}: expected one of {KINDS}")
        decl = declared[name]
        if "step_from" in e:
            out.append(_step_variable(e, loc, name, kind, decl, declared, base, ranges))
            ranges[name] = _range_of(out[-1], ranges, base)
            continue
        if kind == "choice":
            choices = e.get("choices")
            if not isinstance(choices, list) or not choices or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in choices):
                raise InputError(f"{loc}.choices", f"{choices!r}: expected a non-empty list of numbers")
            for c in choices:
                if not decl.lower <= c <= decl.upper:
                    raise InputError(f"{loc}.choices", f"{c} outside the admissible [{decl.lower}, {decl.upper}] {decl.unit}")
            out.append(DesignVariable(name, min(choices), max(choices), False, kind, tuple(float(c) for c in choices)))
            continue
        lo, hi, log = e.get("lower"), e.get("upper"), e.get("log", False)
        for key, v in (("lower", lo), ("upper", hi)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"{loc}.{key}", f"{v!r}: expected a finite number ({decl.unit})")
        if not isinstance(log, bool):
            raise InputError(f"{loc}.log", f"{log!r}: expected true or false")
        if not lo < hi:
            raise InputError(loc, f"lower {lo} must be below upper {hi}")
        if lo < decl.lower or hi > decl.upper:
            raise InputError(loc, f"bounds [{lo}, {hi}] leave the admissible range [{decl.lower}, {decl.upper}] {decl.unit} of {name}")
        if log and lo <= 0:
            raise InputError(f"{loc}.lower", f"{lo}: a log-scale variable needs lower > 0")
        if kind == "int":  # an integer variable takes the integers in [lower, upper]
            lo, hi = math.ceil(lo), math.floor(hi)
            if lo > hi:
                raise InputError(loc, f"bounds [{e['lower']}, {e['upper']}] hold no integer; expected an integer "
                                      f"variable's bounds to include at least one integer")
        out.append(DesignVariable(name, float(lo), float(hi), log, kind))
        ranges[name] = (float(lo), float(hi))
    if not out:
        raise InputError(where, "no design variables ([[parameters]] entries)")
    order = [v.parameter for v in out]
    for i, v in enumerate(out):
        if v.step_from in order[i + 1:]:
            raise InputError(f"{where}: parameters[{i}].step_from", f"{v.step_from!r} is a design variable listed "
                                                                    f"after {v.parameter}: list it first")
    return tuple(out)


def _step_variable(e, loc, name, kind, decl, declared, base, ranges) -> DesignVariable:
    origin = e["step_from"]
    if not isinstance(origin, str) or origin not in declared or origin == name:
        raise InputError(f"{loc}.step_from", f"{origin!r}: expected another parameter of this model")
    if origin in declared and declared[origin].unit != decl.unit:
        raise InputError(f"{loc}.step_from", f"{origin!r} is in {declared[origin].unit}, {name} in {decl.unit}: "
                                             "a step needs the same unit")
    if kind != "float" or e.get("log", False) or "choices" in e:
        raise InputError(loc, "a step variable is a float on a linear scale: expected no kind, choices or log")
    lo, hi = e.get("lower"), e.get("upper")
    for key, v in (("lower", lo), ("upper", hi)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{loc}.{key}", f"{v!r}: expected a finite number ({decl.unit}, the step from {origin})")
    if not lo < hi:
        raise InputError(loc, f"lower {lo} must be below upper {hi}")
    v = DesignVariable(f"{name} - {origin}", float(lo), float(hi), False, "float", parameter=name, step_from=origin)
    r_lo, r_hi = _range_of(v, ranges, base)
    if r_lo < decl.lower or r_hi > decl.upper:
        raise InputError(loc, f"{name} = {origin} + [{lo}, {hi}] spans [{r_lo:.6g}, {r_hi:.6g}] {decl.unit}, "
                              f"outside its admissible range [{decl.lower}, {decl.upper}]")
    return v


def _range_of(v: DesignVariable, ranges, base) -> tuple[float, float]:
    """The range the variable's parameter takes over the design space (a step variable: its
    origin's range, a variable listed before it or else a fixed value, plus the step's)."""
    if v.step_from is None:
        return v.lower, v.upper
    o_lo, o_hi = ranges.get(v.step_from, (base[v.step_from], base[v.step_from]))
    return o_lo + v.lower, o_hi + v.upper
