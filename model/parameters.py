"""Model parameters: one declaration each, with unit, bounds and source.

Every number the model uses is a :class:`Parameter` declared by the component that uses it, so
the unit and the reason for each value live in one place. Values are SI. A :class:`ParameterSet`
is an immutable mapping name -> value validated against those declarations; parameter files
(TOML or JSON) are read into one with errors that name the file and the key.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Iterable, Mapping

from seattune import _input
from seattune.errors import InputError


@dataclass(frozen=True)
class Parameter:
    """One model parameter.

    name: unique key, ``component.symbol`` (e.g. ``damper.c0a``).
    default: value in SI units.
    unit: SI unit string ("N*s/m", "-", ...).
    source: where the value comes from, or why it was chosen.
    lower, upper: physically admissible range (inclusive); values outside are rejected.
    calibrated: True where the default comes from the passive-seat calibration.
    """

    name: str
    default: float
    unit: str
    source: str
    lower: float = -math.inf
    upper: float = math.inf
    calibrated: bool = False

    def __post_init__(self) -> None:
        if not (self.lower <= self.default <= self.upper):
            raise ValueError(f"parameter {self.name}: default {self.default} outside "
                             f"[{self.lower}, {self.upper}]")


class ParameterSet(Mapping[str, float]):
    """An immutable, validated assignment of values to declared parameters."""

    def __init__(self, declarations: Iterable[Parameter], values: Mapping[str, float] | None = None,
                 *, origin: str = "parameters"):
        decl = {}
        for p in declarations:
            if p.name in decl:
                raise ValueError(f"parameter {p.name} declared twice")
            decl[p.name] = p
        self._decl = MappingProxyType(decl)
        merged = {name: p.default for name, p in decl.items()}
        for key, value in (values or {}).items():
            if key not in decl:
                close = [n for n in decl if n.split(".")[-1] == key.split(".")[-1]]
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                raise InputError(f"{origin}: {key}", f"unknown parameter{hint}")
            merged[key] = _checked_value(decl[key], value, origin)
        self._values = MappingProxyType(merged)

    # Mapping interface
    def __getitem__(self, key: str) -> float:
        return self._values[key]

    def __iter__(self):
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    @property
    def declarations(self) -> Mapping[str, Parameter]:
        return self._decl

    def replace(self, values: Mapping[str, float], *, origin: str = "override") -> "ParameterSet":
        """A new set with ``values`` changed (validated)."""
        return ParameterSet(self._decl.values(), {**self._values, **values}, origin=origin)

    def vector(self, names: Iterable[str] | None = None) -> list[float]:
        """Values in declaration order (or in the order of ``names``)."""
        return [self._values[n] for n in (names if names is not None else self._decl)]

    def to_records(self) -> list[dict]:
        """Every parameter with value, unit and source, for parameter files and reports."""
        return [{"name": n, "value": self._values[n], "unit": p.unit, "source": p.source}
                for n, p in self._decl.items()]


def _checked_value(p: Parameter, value, origin: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{origin}: {p.name}",
                         f"value {value!r} is not a number (expected {p.unit} in [{p.lower}, {p.upper}])")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{origin}: {p.name}", f"value {value} is not finite")
    if not (p.lower <= value <= p.upper):
        raise InputError(f"{origin}: {p.name}",
                         f"value {value} {p.unit} outside the admissible range [{p.lower}, {p.upper}]")
    return value


def read_parameter_values(path: str | Path) -> dict[str, float]:
    """Read ``name = value`` pairs from a TOML or JSON parameter file.

    Accepted layouts: a flat table of ``"component.symbol" = value``; nested tables
    (``[damper] c0a = 784``); or a ``[parameters]`` table holding either. Entries may be a number
    or a table with a ``value`` key (unit and source are then informational). Other top-level
    tables (``provenance``, ``meta``) are ignored.
    """
    path = Path(path)
    text = _input.read_text(path, "parameter file")  # bounded; a byte-order mark is allowed
    try:
        if path.suffix.lower() == ".json":
            data = _input.parse_json(text, str(path))  # a key given twice is an error, not the last one
        elif path.suffix.lower() == ".toml":
            data = _input.parse_toml(text, str(path))
        else:
            raise InputError(str(path), "parameter file must end in .toml or .json")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(str(path), f"not valid {path.suffix[1:].upper()}: {exc}") from exc
    if not isinstance(data, dict):
        raise InputError(str(path), "expected a table of parameters at the top level")
    if "parameters" in data:
        data = data["parameters"]
    out: dict[str, float] = {}
    _flatten(data, "", out, str(path))
    return out



def read_seat_parameters(path: str | Path, seat: str, controller: str | None = None) -> dict[str, float]:
    """The values of the parameter file ``path`` (:func:`read_parameter_values`), validated
    against the declarations of the ``seat`` model (with ``controller`` for the semiactive seat;
    None: ``paper``): a parameter of another seat or controller, an unknown name or a value out of
    its range is an :class:`~seattune.errors.InputError` naming the file."""
    from seattune.model.seats import seat_kind
    from seattune.model.system import model_parameters, model_variants

    values = read_parameter_values(path)
    mine = model_parameters(seat, controller=controller)
    declared = {p.name for p in mine}
    here = f"{seat} seat" if not seat_kind(seat).controlled else f"{seat} seat with the {controller or 'paper'} controller"
    for other_seat, other_ctrl in model_variants():
        other = {p.name for p in model_parameters(other_seat, controller=other_ctrl)} - declared
        foreign = [k for k in values if k in other]
        if foreign:
            there = f"{other_seat} seat" if other_seat != seat else f"{other_ctrl} controller"
            raise InputError(str(path), f"parameters {foreign[:5]} belong to the {there}, not the {here}")
    ParameterSet(mine, values, origin=str(path))  # validates
    return values


_IGNORED_TABLES = {"provenance", "meta", "objectives", "criteria", "scores"}


def _flatten(node, prefix: str, out: dict, origin: str) -> None:
    for key, value in node.items():
        name = f"{prefix}{key}"
        if name in out:  # "damper.c0a" = 1 beside [damper] c0a = 2: not the last one silently
            raise InputError(f"{origin}: {name}", "given twice (as a dotted name and in a table); "
                                                  "expected each parameter once")
        if isinstance(value, dict):
            if "value" in value:
                out[name] = value["value"]
            elif not prefix and key in _IGNORED_TABLES:
                continue
            else:
                _flatten(value, f"{name}.", out, origin)
        else:
            out[name] = value
