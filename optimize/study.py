"""Tuning-study definitions: a TOML file, validated with errors that name the key.

A study file::

    [study]
    name = "semiactive-controller"      # default: the file name
    seat = "semiactive"                  # a registered seat (model/seats.py): passive | semiactive | viscous
    controller = "paper"                 # semiactive seat only: paper | onoff | skyhook
    occupant = "m50"                     # m50 (default, calibrated) | f05 | m95 (scaled, uncalibrated),
                                         # or a list (robust: the pulse set runs for each occupant,
                                         # each occupant weighs equally in the objectives, and the
                                         # constraints hold for every one)
    seed = 42                            # 0 .. 2**31 - 1
    storage = ""                         # default: journal file under results/<name>/; or
                                         # postgresql://user@host/db (several commands/machines)
    start_from_paper = true              # the paper's parameters are the first trial
    duration_s = 0.4                     # simulated record per pulse, s (0.4 default; longer where
                                         # a trial warns "no rebound peak ... simulate longer")

    [method]
    name = "tpe"                         # tpe | cmaes | nsga2 | nsga3 | gp | random | qmc
    # any further keys are passed to the Optuna sampler (e.g. n_startup_trials = 20); they are
    # checked against its keyword arguments (name, type, range) when the file is read

    [budget]
    n_trials = 200                       # and/or
    timeout_s = 3600

    [pulses]
    set = "all"                          # any pulse set spec (see seattune.pulses.io)
    weighting = "uniform"                # uniform | delta_v_frequency
    weights = { TR24 = 2.0 }             # per-pulse overrides (multiply the weighting)

    [scoring]
    protocol = "kaya2024"                # a packaged protocol (kaya2024 = the paper's Table 5,
                                         # euroncap2026 = Euro NCAP rear impact v1.2) or a path to
                                         # a protocol TOML file (relative: to the study file)

    [[objectives]]
    kind = "score_margin"                # score_margin | score | capping_percent | packaging | robustness
    direction = "maximize"               # optional; each kind has its natural direction
    # score_margin: margin = "hpl" | "capping", margin_weight = 0.1 (see below)
    # capping_percent: criteria = { NIC = 1.0, Nkm = 1.0 } (weights of criteria with a capping limit)
    # packaging: quantity = "seatpan" | "seatback_top" (peak displacement, worst pulse, cm)
    # robustness: of = "score" | "capping_percent", measure = "worst" | "spread"
    # Each objective is named in the output, the storage and exports by its label: kind
    # score_margin is score_plus_hpl_margin (margin "hpl") or score_plus_capping_margin, score is
    # weighted_score_points, capping_percent weighted_capping_percent, packaging
    # packaging_<quantity>_cm, robustness robustness_<measure>_<of> (Objective.label).

    [constraints]
    max_seatpan_stroke_cm = 12.0         # finite; a negative limit is warned about (no design meets it)
    max_seatback_rotation_deg = 32.0     # on the pulses scored with the high limit set
    no_capping = true

    [fixed]
    "control.u_max" = 9.0                # overrides held fixed during the study

    [[parameters]]                       # design variables
    name = "control.Kv"
    lower = 50.0
    upper = 1000.0
    log = true
    # kind = "int": the integers in [lower, upper] (at least one); kind = "choice", choices = [...]

    [[parameters]]                       # a step variable: control.a2 = control.a1 + x, x in
    name = "control.a2"                  # [-40, 0] (ordered set-points; Optuna name
    step_from = "control.a1"             # "control.a2 - control.a1"; the origin a variable listed
    lower = -40.0                        # before it, or a fixed value / model default;
    upper = 0.0                          # optimize/space.py)

    [faults]                             # optional: tune for robustness to fault scenarios
    file = "faults/prototype.toml"       # a fault set (seattune/model/faults.py); relative: to the
                                         # study file's folder
    scenarios = ["nominal", "power_loss_60ms"]  # default: every scenario of the file
    aggregate = "worst"                  # worst | mean, over the scenarios

With ``[faults]`` every trial runs the pulse set under each chosen scenario (``nominal`` only
if it is listed), each objective and constraint is computed per scenario as without faults, and
then aggregated over the scenarios: ``worst`` takes the worst value in the objective's direction
(the smallest of a maximised objective, the largest of a minimised one and of every constraint),
``mean`` the mean. The weighted score a trial records is aggregated the same way (as maximised).
The semiactive seat and the m50 occupant only (the passive seat has no controller or sensor,
and fault scenarios run the calibrated occupant). The fault set's scenarios are part of the
problem: the study keeps the fault file's text beside its own (``StudyDefinition.stored``), and a
changed scenario is a changed problem.

The file may start with a UTF-8 byte-order mark.

Which objective ranks designs. The weighted Euro NCAP score saturates: a pulse whose NIC, shear
and tension are all below their higher performance limits (HPL) earns full points however far
below they are, so designs that differ only there tie. ``score_margin`` (the shipped studies'
objective) is the score plus a documented tie-break, ``margin_weight`` (default 0.1) times a
margin in points, weighted over the pulses like the score:

* ``margin = "hpl"`` (default): per pulse, the sum over the sliding-scale criteria of
  points_c * clip((HPL_c - value_c) / (LPL_c - HPL_c), 0, 1), the protocol's own sliding scale
  continued below the HPL for at most one more band; 0 on a capped pulse;
* ``margin = "capping"``: per pulse, max_points * clip(1 - capping_percent / 100, 0, 1), the
  paper's Figure 8 measure (mean percentage of the capping limits).

Measured over 40 random trials of the quickstart design space (docs/tuning.md, "Which objective"), the
score spans 0.161 points, the HPL margin 0.073 and the capping margin 0.078: with weight 0.1
the margin moves the objective by at most ~0.007 points, so it decides between
designs whose scores are within a few thousandths (the saturated case: on a model where every
pulse but a few scores 3.000 the score spans only ~0.005) and never outweighs a real score gain.
"""

from __future__ import annotations

import hashlib
import inspect
import logging
import math
import re
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from seattune import _input
from seattune.errors import InputError
from seattune.model.seats import SEATS, seat_kind
from seattune.scoring.euroncap import DEFAULT_PROTOCOL
from seattune.optimize.objectives import OBJECTIVES
from seattune.optimize.space import DesignVariable, parse_design_variables

log = logging.getLogger(__name__)

METHODS = ("tpe", "cmaes", "nsga2", "nsga3", "gp", "random", "qmc")
SAMPLERS = {"tpe": "TPESampler", "cmaes": "CmaEsSampler", "nsga2": "NSGAIISampler", "nsga3": "NSGAIIISampler",
            "gp": "GPSampler", "random": "RandomSampler", "qmc": "QMCSampler"}
"""The Optuna sampler class of each method; ``[method]`` options are its keyword arguments."""
MAX_SEED = 2**31 - 1
"""Largest study seed: worker k seeds its sampler with seed + 104729 k, which must stay below 2**32."""
_SET_BY_STUDY = {"seed": "study.seed", "constraints_func": "[constraints] (set on each trial)"}
_OPTION_TYPES = {"bool": (bool,), "int": (int,), "float": (int, float), "str": (str,), "dict": (dict,),
                 "list": (list,), "Sequence": (list,)}
"""TOML value types for the annotation names of sampler arguments; others (callables, samplers,
trials) cannot be written in a study file."""
_OPTION_MIN = {"n_startup_trials": 0, "n_ei_candidates": 1, "population_size": 2, "popsize": 1,
               "dividing_parameter": 1, "prior_weight": 1e-300, "sigma0": 1e-300, "mutation_prob": 0.0,
               "crossover_prob": 0.0, "swapping_prob": 0.0}
_OPTION_CHOICES = {"restart_strategy": ("ipop", "bipop"), "qmc_type": ("sobol", "halton")}
_OPTION_MAX = {"mutation_prob": 1.0, "crossover_prob": 1.0, "swapping_prob": 1.0}
OBJECTIVE_KINDS = {name: kind.direction for name, kind in OBJECTIVES.items()}  # kind -> natural direction
_ROBUSTNESS_DIRECTION = {("score", "worst"): "maximize", ("score", "spread"): "minimize",
                         ("capping_percent", "worst"): "minimize", ("capping_percent", "spread"): "minimize"}
WEIGHTINGS = ("uniform", "delta_v_frequency")
MARGINS = ("hpl", "capping")
DEFAULT_MARGIN_WEIGHT = 0.1
DEFAULT_DURATION_S = 0.4
"""The simulated record per pulse (s): seattune.simulation.simulator.SimulationOptions.duration_s."""
AGGREGATES = ("worst", "mean")


@dataclass(frozen=True)
class Objective:
    """One ``[[objectives]]`` entry: its kind, direction and the options its kind takes."""

    kind: str
    direction: str
    criteria: Mapping[str, float] = field(default_factory=dict)  # capping_percent weights
    quantity: str = ""                                             # packaging
    of: str = ""                                                   # robustness
    measure: str = ""                                              # robustness
    margin: str = ""                                               # score_margin
    margin_weight: float = 0.0                                     # score_margin

    @property
    def label(self) -> str:
        if self.kind == "score_margin":
            return f"score_plus_{self.margin}_margin"
        if self.kind == "packaging":
            return f"packaging_{self.quantity}_cm"
        if self.kind == "robustness":
            return f"robustness_{self.measure}_{self.of}"
        return {"score": "weighted_score_points", "capping_percent": "weighted_capping_percent"}[self.kind]


@dataclass(frozen=True)
class Constraints:
    """The ``[constraints]`` table: worst-pulse seat-pan stroke (cm) and seatback rotation (deg) limits
    (None: none), and whether any capped pulse makes a design infeasible."""

    max_seatpan_stroke_cm: float | None = 12.0
    max_seatback_rotation_deg: float | None = 32.0
    no_capping: bool = True


@dataclass(frozen=True)
class FaultSpec:
    """``[faults]``: the scenarios a trial runs under and how the values aggregate over them.
    Two specs are equal when their scenarios (names, effects, seeds) and aggregate are: the file's
    path and text are not compared (a moved file with the same scenarios is the same problem)."""

    scenarios: tuple  # of seattune.model.faults.Scenario, compared by content (not by source)
    aggregate: str = "worst"
    file: str = field(default="", compare=False)
    text: str = field(default="", compare=False, repr=False)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.scenarios)

    def __eq__(self, other):
        if not isinstance(other, FaultSpec):
            return NotImplemented
        key = lambda f: (f.aggregate, tuple((s.name, s.seed, s.effects) for s in f.scenarios))  # noqa: E731
        return key(self) == key(other)

    __hash__ = None


@dataclass(frozen=True)
class StudyDefinition:
    """A study file, read and checked (``load_study``): seat, method, budget, pulses, scoring,
    objectives, constraints, fixed values and design variables."""

    path: Path
    name: str
    seat: str
    seed: int
    storage: str
    start_from_paper: bool
    method: str
    method_options: Mapping[str, Any]
    n_trials: int | None
    timeout_s: float | None
    pulse_set: str
    weighting: str
    pulse_weights: Mapping[str, float]
    objectives: tuple[Objective, ...]
    constraints: Constraints
    fixed: Mapping[str, float]
    variables: tuple[DesignVariable, ...]
    file_sha256: str
    protocol: str = DEFAULT_PROTOCOL
    """``[scoring] protocol``: a packaged protocol name or the resolved path of a protocol file."""
    text: str = ""                       # the file's text, as read
    controller: str | None = None
    """``[study] controller``: the semiactive seat's controller (``paper`` by default); None for
    the passive seat."""
    occupants: tuple[str, ...] = ("m50",)
    """``[study] occupant``: one name or a list (a robust study over occupants)."""
    faults: FaultSpec | None = None
    """``[faults]``: the fault scenarios a trial runs under, None for the nominal model only."""
    duration_s: float = 0.4
    """``[study] duration_s``: the simulated record of each pulse (s); part of the problem."""

    PROBLEM_FIELDS = ("seat", "controller", "occupants", "pulse_set", "weighting", "pulse_weights", "objectives", "constraints", "fixed",
                      "variables", "protocol", "faults", "duration_s")

    @property
    def stored(self) -> str | dict:
        """What the study's storage keeps of this definition (``load_study(path, text=stored)``
        rebuilds it): the file's text, and with ``[faults]`` the fault file's text beside it."""
        if self.faults is None:
            return self.text
        return {"study": self.text, "faults": self.faults.text}

    def problem_changes(self, other: "StudyDefinition") -> list[str]:
        """The fields that define the optimisation problem (not its budget, method or storage)
        in which ``other`` differs from this definition."""
        return [f for f in self.PROBLEM_FIELDS if getattr(self, f) != getattr(other, f)]

    @property
    def directions(self) -> list[str]:
        return [o.direction for o in self.objectives]


def _get(table: Mapping, key: str, kind, where: str, default=None, required=False):
    if key not in table:
        if required:
            raise InputError(f"{where}.{key}", "missing")
        return default
    value = table[key]
    ok = isinstance(value, kind) and not (kind in ((int, float), int, float) and isinstance(value, bool))
    if not ok:
        raise InputError(f"{where}.{key}", f"{value!r}: expected {getattr(kind, '__name__', kind)}")
    return value


def _unknown(table: Mapping, allowed: set, where: str) -> None:
    extra = set(table) - allowed
    if extra:
        raise InputError(where, f"unknown keys {sorted(extra)}; expected some of {sorted(allowed)}")


def capped_criteria(protocol: str = DEFAULT_PROTOCOL) -> tuple[str, ...]:
    """The criteria that have a capping limit in the protocol's limit sets (the ones a
    ``capping_percent`` objective can weight; a joint cap as its name, e.g. ``T1a&HrCt``)."""
    from seattune.scoring.euroncap import load_protocol

    names: dict[str, None] = {}
    for limits in load_protocol(protocol).limit_sets.values():
        names.update((n, None) for n, lim in limits.criteria.items() if lim.cl)
        names.update((j.name, None) for j in limits.joint_caps)
    return tuple(names)


def _protocol(data: Mapping, path: Path, w: str) -> str:
    """``[scoring] protocol``: a packaged name, or a file (relative to the study file); loaded
    now so that a bad protocol fails when the study is read."""
    from seattune.scoring.euroncap import available_protocols, load_protocol

    scoring = _get(data, "scoring", dict, w, {})
    _unknown(scoring, {"protocol"}, f"{w}: scoring")
    name = _get(scoring, "protocol", str, f"{w}: scoring", DEFAULT_PROTOCOL)
    if name not in available_protocols():
        if not (name.endswith(".toml") or "/" in name):
            raise InputError(f"{w}: scoring.protocol", f"{name!r}: expected a packaged protocol "
                                                       f"({', '.join(available_protocols())}) or a .toml file")
        file = Path(name) if Path(name).is_absolute() else path.parent / name
        if not file.exists():  # a folder, device or FIFO is refused by name by the reader
            raise InputError(f"{w}: scoring.protocol", f"{name!r}: no such file ({file})")
        name = str(file.resolve())
    load_protocol(name)
    return name


def _limit(cons: Mapping, key: str, unit: str, default: float, w: str) -> float:
    """A constraint limit: a finite number; a negative one is accepted with a warning, since no
    design can meet it (the peaks start at 0 at T0)."""
    value = _get(cons, key, (int, float), f"{w}: constraints", default)
    if not math.isfinite(value):
        raise InputError(f"{w}: constraints.{key}", f"{value}: expected a finite number ({unit})")
    if value < 0:
        log.warning("%s: constraints.%s = %g %s: no design can meet it (the peak is at least 0, its value at "
                    "T0); every trial will be infeasible", w, key, value, unit)
    return float(value)


def _annotation_types(annotation: str) -> tuple[type, ...] | None:
    """The TOML value types a sampler argument with this (string) annotation accepts, or None
    where it takes none (a callable, a sampler object)."""
    depth, parts, start = 0, [], 0
    for i, ch in enumerate(annotation + "|"):
        depth += (ch == "[") - (ch == "]")
        if ch == "|" and depth == 0:
            parts.append(annotation[start:i].strip())
            start = i + 1
    kinds = [_OPTION_TYPES.get(p.split("[")[0]) for p in parts if p != "None"]
    kinds = [k for k in kinds if k]
    return tuple(t for k in kinds for t in k) or None


def _method_options(method: str, options: dict, where: str) -> dict:
    """Validate ``[method]`` options against the Optuna sampler's keyword arguments: the names,
    the value types (from the annotations) and the ranges Optuna would only check at the first
    trial, then construct the sampler once so Optuna's own checks run now, not mid-study."""
    import optuna

    cls = getattr(optuna.samplers, SAMPLERS[method])
    signature = inspect.signature(cls.__init__).parameters
    allowed = sorted(n for n in signature if n not in ("self", *_SET_BY_STUDY))
    for key, value in options.items():
        at = f"{where}.{key}"
        if key in _SET_BY_STUDY:
            raise InputError(at, f"is set by the study ({_SET_BY_STUDY[key]}), not in [method]")
        if key not in signature or key == "self":
            raise InputError(at, f"unknown option of {method} ({cls.__name__}); "
                                 + (f"expected one of {', '.join(allowed)}" if allowed else "it takes no options"))
        types = _annotation_types(str(signature[key].annotation))
        if types is None:
            raise InputError(at, f"{cls.__name__}'s {key} takes a Python object; it cannot be set in a study file")
        if not isinstance(value, types) or (bool not in types and isinstance(value, bool)):
            raise InputError(at, f"{value!r}: expected {signature[key].annotation}")
        if isinstance(value, float) and not math.isfinite(value):
            raise InputError(at, f"{value}: expected a finite number")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            lo, hi = _OPTION_MIN.get(key, -math.inf), _OPTION_MAX.get(key, math.inf)
            if not lo <= value <= hi:
                raise InputError(at, f"{value}: expected {'> 0' if lo == 1e-300 else f'>= {lo:g}'}"
                                     + (f" and <= {hi:g}" if hi < math.inf else ""))
        if key in _OPTION_CHOICES and value not in _OPTION_CHOICES[key]:
            raise InputError(at, f"{value!r}: expected one of {_OPTION_CHOICES[key]}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cls(seed=0, **options)
    except (TypeError, ValueError) as exc:
        raise InputError(where, f"{cls.__name__} refuses {options}: {exc}") from None
    return options


def check_study_name(name: str, where: str) -> str:
    """A study name is a folder name under the results folder: letters, digits, '_', '-', '.',
    not starting with '.' or '-' (so never '.' or '..', which would leave that folder)."""
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", name):
        raise InputError(where, f"{name!r}: use letters, digits, '_', '-', '.', starting with a letter, "
                                "digit or '_'")
    return name


def load_study(path: str | Path, text: str | dict | None = None) -> StudyDefinition:
    """Read and validate a study file (see the module docstring for the format); with ``text``,
    validate that text as the file ``path`` (a definition kept in a study's storage: the file's
    text, or :attr:`StudyDefinition.stored`'s table with the fault file's text)."""
    from seattune.model.system import model_parameters

    path = Path(path)
    fault_text = None
    if isinstance(text, dict):
        text, fault_text = text.get("study", ""), text.get("faults")
    raw = _input.read_bytes(path, "study file") if text is None else text.encode("utf-8")
    try:  # a byte-order mark is allowed, as in pulse files; nesting bounded
        data = _input.parse_toml(_input.decode(raw, str(path), "study file"), str(path))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), f"not valid TOML: {exc}") from exc
    w = str(path)
    _unknown(data, {"study", "method", "budget", "pulses", "scoring", "objectives", "constraints", "fixed",
                    "parameters", "faults"}, w)
    study = _get(data, "study", dict, w, {})
    _unknown(study, {"name", "seat", "controller", "occupant", "seed", "storage", "start_from_paper", "duration_s"},
             f"{w}: study")
    name = check_study_name(_get(study, "name", str, f"{w}: study", path.stem), f"{w}: study.name")
    seat = _get(study, "seat", str, f"{w}: study", required=True)
    kind = seat_kind(seat, f"{w}: study.seat")  # the registry (model/seats.py): InputError listing the seats
    controller = _get(study, "controller", str, f"{w}: study", kind.default_controller)
    if not kind.controlled and controller is not None:
        raise InputError(f"{w}: study.controller", f"{controller!r}: the {seat} seat has no controller")
    if controller is not None:
        from seattune.model.controllers import get_controller

        get_controller(controller, f"{w}: study.controller")
    occupants = _occupants(study.get("occupant", "m50"), f"{w}: study.occupant")
    seed = _get(study, "seed", int, f"{w}: study", 0)
    if not 0 <= seed <= MAX_SEED:
        raise InputError(f"{w}: study.seed", f"{seed}: expected an integer in [0, {MAX_SEED}] (each worker's "
                                             "sampler seed is this plus an offset, and must fit 32 bits)")
    storage = _get(study, "storage", str, f"{w}: study", "")
    start_from_paper = _get(study, "start_from_paper", bool, f"{w}: study", kind.controlled)
    duration_s = float(_get(study, "duration_s", (int, float), f"{w}: study", DEFAULT_DURATION_S))
    if not 0.1 <= duration_s <= 2.0:  # SimulationOptions allows up to 2 s; below 0.1 s no criterion is complete
        raise InputError(f"{w}: study.duration_s", f"{duration_s!r}: expected a record length in [0.1, 2] s "
                                                   f"(default {DEFAULT_DURATION_S})")

    method_t = _get(data, "method", dict, w, {"name": "tpe"})
    method = _get(method_t, "name", str, f"{w}: method", "tpe")
    if method not in METHODS:
        raise InputError(f"{w}: method.name", f"{method!r}: expected one of {METHODS}")
    method_options = _method_options(method, {k: v for k, v in method_t.items() if k != "name"}, f"{w}: method")

    budget = _get(data, "budget", dict, w, {})
    _unknown(budget, {"n_trials", "timeout_s"}, f"{w}: budget")
    n_trials = _get(budget, "n_trials", int, f"{w}: budget")
    timeout_s = _get(budget, "timeout_s", (int, float), f"{w}: budget")
    if n_trials is not None and n_trials < 1:
        raise InputError(f"{w}: budget.n_trials", f"{n_trials}: expected >= 1")
    if timeout_s is not None and timeout_s <= 0:
        raise InputError(f"{w}: budget.timeout_s", f"{timeout_s}: expected > 0")
    if n_trials is None and timeout_s is None:
        raise InputError(f"{w}: budget", "give n_trials or timeout_s (or both)")

    pulses = _get(data, "pulses", dict, w, {})
    _unknown(pulses, {"set", "weighting", "weights"}, f"{w}: pulses")
    pulse_set = _get(pulses, "set", str, f"{w}: pulses", "all")
    weighting = _get(pulses, "weighting", str, f"{w}: pulses", "uniform")
    if weighting not in WEIGHTINGS:
        raise InputError(f"{w}: pulses.weighting", f"{weighting!r}: expected one of {WEIGHTINGS}")
    pulse_weights = _get(pulses, "weights", dict, f"{w}: pulses", {})
    for k, v in pulse_weights.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0:
            raise InputError(f"{w}: pulses.weights.{k}", f"{v!r}: expected a number >= 0")

    protocol = _protocol(data, path, w)
    faults = _faults(data, path, w, seat, occupants, fault_text)
    objectives = tuple(_objective(o, f"{w}: objectives[{i}]", protocol)
                       for i, o in enumerate(_get(data, "objectives", list, w, required=True)))
    if not objectives:
        raise InputError(f"{w}: objectives", "empty: give at least one objective")

    cons = _get(data, "constraints", dict, w, {})
    _unknown(cons, {"max_seatpan_stroke_cm", "max_seatback_rotation_deg", "no_capping"}, f"{w}: constraints")
    constraints = Constraints(
        _limit(cons, "max_seatpan_stroke_cm", "cm", 12.0, w),
        _limit(cons, "max_seatback_rotation_deg", "degrees", 32.0, w),
        _get(cons, "no_capping", bool, f"{w}: constraints", True))

    declared = {p.name: p for p in model_parameters(seat, controller=controller)}
    fixed = _get(data, "fixed", dict, w, {})
    for k, v in fixed.items():
        if k not in declared:
            raise InputError(f"{w}: fixed.{k}", f"not a parameter of the {seat} model"
                                                + (f" with the {controller} controller" if controller else ""))
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{w}: fixed.{k}", f"{v!r}: expected a finite number ({declared[k].unit})")
        if not declared[k].lower <= v <= declared[k].upper:
            raise InputError(f"{w}: fixed.{k}", f"{v} outside [{declared[k].lower}, {declared[k].upper}] {declared[k].unit}")
    variables = parse_design_variables(_get(data, "parameters", list, w, required=True), w, declared,
                                       {**{k: d.default for k, d in declared.items()}, **fixed})
    clash = sorted(set(fixed) & {v.parameter for v in variables})
    if clash:
        raise InputError(f"{w}: fixed", f"{clash} are also design variables")
    if method in ("cmaes", "gp", "qmc") and any(v.kind == "choice" for v in variables):
        raise InputError(f"{w}: method.name", f"{method!r} does not take choice variables")
    if method == "cmaes" and len(objectives) > 1:
        raise InputError(f"{w}: method.name", "cmaes is single-objective: use nsga2/nsga3/tpe/gp for fronts")
    digest = hashlib.sha256(raw)
    if faults is not None:  # the fault set is part of the definition: a changed set is another version
        digest.update(b"\0[faults]\0" + faults.text.encode("utf-8"))
    return StudyDefinition(path=path, name=name, seat=seat, controller=controller, occupants=occupants,
                           seed=seed, storage=storage,
                           start_from_paper=start_from_paper, method=method,
                           method_options=method_options, n_trials=n_trials, timeout_s=timeout_s,
                           pulse_set=pulse_set, weighting=weighting, pulse_weights=dict(pulse_weights),
                           objectives=objectives, constraints=constraints, fixed=dict(fixed),
                           variables=variables, file_sha256=digest.hexdigest(),
                           text=raw.decode("utf-8-sig"), protocol=protocol, faults=faults, duration_s=duration_s)


def _faults(data: Mapping, path: Path, w: str, seat: str, occupants: tuple[str, ...],
            fault_text: str | None = None) -> FaultSpec | None:
    """``[faults]``: the fault file (relative: to the study file's folder), the scenarios (names
    in the file; default all) and the aggregate; with ``fault_text``, that text is the file's."""
    from seattune.model.faults import load_fault_set

    if "faults" not in data:
        return None
    t = _get(data, "faults", dict, w)
    where = f"{w}: faults"
    _unknown(t, {"file", "scenarios", "aggregate"}, where)
    if not SEATS[seat].controlled:
        raise InputError(f"{where}", f"study.seat = {seat!r}: fault scenarios act on the semiactive seat's sensors, "
                                     "controller and damper; expected seat = 'semiactive'")
    if occupants != ("m50",):
        raise InputError(f"{w}: study.occupant", f"{list(occupants)!r}: fault scenarios run the calibrated m50 "
                                                 "occupant only; expected 'm50' with [faults]")
    name = _get(t, "file", str, where, required=True)
    if not name:
        raise InputError(f"{where}.file", "'': expected a fault set file (.toml)")
    file = Path(name) if Path(name).is_absolute() else path.parent / name
    if fault_text is None:
        if not file.exists():  # a folder, device or FIFO is refused by name by the reader
            raise InputError(f"{where}.file", f"{name!r}: no such file ({file})")
        try:
            fault_text = _input.read_text(file, "fault set file")
        except InputError as exc:
            raise InputError(f"{where}.file", f"{name!r}: {exc}") from None
    fault_set = load_fault_set(file, text=fault_text)
    names = _get(t, "scenarios", list, where, None)
    if names is not None:
        if not names or not all(isinstance(n, str) for n in names):
            raise InputError(f"{where}.scenarios", f"{names!r}: expected a non-empty list of scenario names of {file}")
        if len(set(names)) != len(names):
            raise InputError(f"{where}.scenarios", f"{names!r}: a scenario is listed twice; expected distinct names")
    scenarios = tuple(fault_set.select(names, f"{where}.scenarios"))
    aggregate = _get(t, "aggregate", str, where, "worst")
    if aggregate not in AGGREGATES:
        raise InputError(f"{where}.aggregate", f"{aggregate!r}: expected one of {', '.join(AGGREGATES)}")
    return FaultSpec(scenarios, aggregate, str(file.resolve()), fault_text)


def _objective(o: Any, where: str, protocol: str = DEFAULT_PROTOCOL) -> Objective:
    if not isinstance(o, dict):
        raise InputError(where, f"{o!r}: expected a table")
    kind = _get(o, "kind", str, where, required=True)
    if kind not in OBJECTIVE_KINDS:
        raise InputError(f"{where}.kind", f"{kind!r}: expected one of {sorted(OBJECTIVE_KINDS)}")
    _unknown(o, {"kind", "direction", "criteria", "quantity", "of", "measure", "margin", "margin_weight"}, where)
    natural = OBJECTIVE_KINDS[kind]
    if kind == "robustness":
        natural = _ROBUSTNESS_DIRECTION.get((o.get("of", "score"), o.get("measure", "worst")), natural)
    direction = _get(o, "direction", str, where, natural)
    if direction not in ("minimize", "maximize"):
        raise InputError(f"{where}.direction", f"{direction!r}: expected 'minimize' or 'maximize'")
    criteria = _get(o, "criteria", dict, where, {})
    if criteria and kind != "capping_percent":
        raise InputError(f"{where}.criteria", f"criterion weights are for kind = 'capping_percent', not {kind!r}")
    capped = capped_criteria(protocol)
    for k, v in criteria.items():
        if k not in capped:
            raise InputError(f"{where}.criteria.{k}", f"unknown criterion {k!r}; expected criteria with a capping "
                                                      f"limit: {', '.join(capped)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
            raise InputError(f"{where}.criteria.{k}", f"{v!r}: expected a finite weight >= 0")
    if criteria and not sum(criteria.values()) > 0:
        raise InputError(f"{where}.criteria", f"{criteria}: every weight is 0; expected at least one > 0")
    quantity = _get(o, "quantity", str, where, "seatback_top" if kind == "packaging" else "")
    if kind == "packaging" and quantity not in ("seatpan", "seatback_top"):
        raise InputError(f"{where}.quantity", f"{quantity!r}: expected 'seatpan' or 'seatback_top'")
    of = _get(o, "of", str, where, "score" if kind == "robustness" else "")
    measure = _get(o, "measure", str, where, "worst" if kind == "robustness" else "")
    if kind == "robustness":
        if of not in ("score", "capping_percent"):
            raise InputError(f"{where}.of", f"{of!r}: expected 'score' or 'capping_percent'")
        if measure not in ("worst", "spread"):
            raise InputError(f"{where}.measure", f"{measure!r}: expected 'worst' or 'spread'")
    margin = _get(o, "margin", str, where, "hpl" if kind == "score_margin" else "")
    weight = _get(o, "margin_weight", (int, float), where, DEFAULT_MARGIN_WEIGHT if kind == "score_margin" else 0.0)
    if kind != "score_margin" and ("margin" in o or "margin_weight" in o):
        raise InputError(f"{where}.margin", f"margin and margin_weight are for kind = 'score_margin', not {kind!r}")
    if kind == "score_margin":
        if margin not in MARGINS:
            raise InputError(f"{where}.margin", f"{margin!r}: expected one of {', '.join(MARGINS)}")
        if not (math.isfinite(weight) and weight >= 0):
            raise InputError(f"{where}.margin_weight", f"{weight!r}: expected a finite number >= 0")
    return Objective(kind, direction, dict(criteria), quantity, of, measure, margin, float(weight))


def _occupants(value, where: str) -> tuple[str, ...]:
    """``[study] occupant``: a name or a non-empty list of distinct names of occupants."""
    from seattune.model.occupant import occupant_names

    names = occupant_names()
    items = value if isinstance(value, list) else [value]
    if not items or not all(isinstance(v, str) and v in names for v in items) or len(set(items)) != len(items):
        raise InputError(where, f"value {value!r}: expected one of {', '.join(names)} or a list of distinct ones")
    return tuple(items)
