"""Fault and degradation models of the semiactive seat, as data (``studies/faults/*.toml``).

A fault set is a TOML file of named scenarios, each a list of effects::

    seed = 20240815                      # noise seed of every scenario (a scenario may set its own)

    [[scenario]]
    name = "nominal"                     # no effect: the model as it is

    [[scenario]]
    name = "accel_noise"
    effects = [{kind = "noise", signal = "a", std = 5.0}]

Effect kinds (times in ms from T0, values in the signal's SI unit, ``controllers.SENSED``):

=================  ===========================================  ==========================================
kind               keys                                          what it does
=================  ===========================================  ==========================================
``power_loss``     ``time_ms``                                   u = 0 V from the first control instant at or
                                                                 after ``time_ms`` (the MR damper is then a
                                                                 passive damper, the paper's fail-safe)
``voltage_stuck``  ``time_ms``, ``volts``                        u = ``volts`` from then (0 to ``damper.u_max``)
``noise``          ``signal``, ``std``                           white noise, one normal draw per control period
``bias``           ``signal``, ``value``                         constant offset
``gain``           ``signal``, ``error``                         measured = (1 + error) x true (error > -1 ... )
``delay``          ``signal``, ``ms``                            transport delay, a whole number of control
                                                                 periods, at most :data:`MAX_DELAY_PERIODS`
``dropout``        ``signal``, ``start_ms``, ``end_ms``          the last value received is held over
                                                                 [start, end)
``quantisation``   ``signal``, ``step``                          rounded to the nearest multiple of ``step``
``control_rate``   ``hz``                                        control rate (SimulationOptions.control_period_s)
``compute_delay``  (none)                                        the command computed in one period is applied
                                                                 in the next (one period's latency)
=================  ===========================================  ==========================================

``signal = "all"`` applies ``gain``, ``delay`` and ``dropout`` to every sensed signal (``noise``,
``bias`` and ``quantisation`` have units and need a signal). The chain of one sensed signal, once
per control period: true value -> delay -> gain -> bias -> noise -> quantisation -> dropout (what
the controller receives). Before T0 the car is at rest and every sensed signal is constant, so
the delay line and the dropout hold start filled with the first sample.

Noise is a standard-normal sequence, one draw per control period and sensed signal, from
``numpy.random.default_rng(seed)`` (the scenario's ``seed``, else the file's), scaled by ``std``:
a scenario re-runs exactly, and the seed is recorded with its results. The same sequence is used
on every pulse.

The faults act where the sensed signals reach the controller (``model/system.py``: the dict
handed to ``Controller.update``), once per control period; the passive seat has no controller
and no sensor, so sensor and damper faults leave it unchanged by construction.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from seattune import _input
from seattune.errors import InputError
from seattune.model.controllers import DEFAULT_CONTROL_PERIOD_S, SENSED

MAX_DELAY_MS = 10.0
"""Longest sensor delay (ms) at the default control rate: the shipped fault sets go to 5 ms."""
MAX_DELAY_PERIODS = int(round(MAX_DELAY_MS * 1e-3 / DEFAULT_CONTROL_PERIOD_S))
"""Longest sensor delay in control periods (the delay line is this long: 100 periods, 10 ms at
the default 10 kHz; at a slower ``control_rate`` it spans more time)."""

SIGNALS: tuple[str, ...] = tuple(SENSED)
PER_SIGNAL = ("gain_error", "bias", "noise_std", "delay_periods", "quant_step", "dropout_start_s", "dropout_end_s")
GLOBAL = ("power_loss_s", "stuck_s", "stuck_v", "compute_delay")
NEVER = 1.0e9
"""A time (s) that never comes: the value of a fault time that is not set."""

N_FAULT = len(SIGNALS) * len(PER_SIGNAL) + len(GLOBAL)
N_MEMORY = len(SIGNALS) * (MAX_DELAY_PERIODS + 1) + 2
"""Fault memory per run: per signal the delay line and the dropout hold, then the started flag
and the pending command of the compute delay."""

KINDS = {
    "power_loss": ("time_ms",),
    "voltage_stuck": ("time_ms", "volts"),
    "noise": ("signal", "std"),
    "bias": ("signal", "value"),
    "gain": ("signal", "error"),
    "delay": ("signal", "ms"),
    "dropout": ("signal", "start_ms", "end_ms"),
    "quantisation": ("signal", "step"),
    "control_rate": ("hz",),
    "compute_delay": (),
}
_ALL_OK = ("gain", "delay", "dropout")


@dataclass(frozen=True)
class Scenario:
    """One named fault scenario: its effects (as read) and the seed of its noise."""

    name: str
    effects: tuple[dict, ...] = ()
    seed: int = 0
    description: str = ""
    source: str = ""

    @property
    def control_period_s(self) -> float | None:
        """The scenario's control period (s), None for the nominal rate."""
        rates = [e["hz"] for e in self.effects if e["kind"] == "control_rate"]
        return 1.0 / rates[-1] if rates else None

    @property
    def has_noise(self) -> bool:
        return any(e["kind"] == "noise" for e in self.effects)

    def fault_vector(self, control_period_s: float) -> np.ndarray:
        """The N_FAULT values the faulted control function reads (layout: per signal
        PER_SIGNAL, then GLOBAL); ``control_period_s`` converts delays to periods."""
        per = {s: {"gain_error": 0.0, "bias": 0.0, "noise_std": 0.0, "delay_periods": 0.0, "quant_step": 0.0,
                   "dropout_start_s": NEVER, "dropout_end_s": NEVER} for s in SIGNALS}
        glob = {"power_loss_s": NEVER, "stuck_s": NEVER, "stuck_v": 0.0, "compute_delay": 0.0}
        where = self.source or f"scenario {self.name}"
        for e in self.effects:
            k = e["kind"]
            targets = SIGNALS if e.get("signal") == "all" else (e.get("signal"),)
            for s in targets:
                if k == "noise":
                    per[s]["noise_std"] = e["std"]
                elif k == "bias":
                    per[s]["bias"] = e["value"]
                elif k == "gain":
                    per[s]["gain_error"] = e["error"]
                elif k == "quantisation":
                    per[s]["quant_step"] = e["step"]
                elif k == "dropout":
                    per[s]["dropout_start_s"], per[s]["dropout_end_s"] = e["start_ms"] / 1e3, e["end_ms"] / 1e3
                elif k == "delay":
                    n = e["ms"] / 1e3 / control_period_s
                    if abs(n - round(n)) > 1e-6 or not 0 <= round(n) <= MAX_DELAY_PERIODS:
                        raise InputError(f"{where}: delay on {s}", f"{e['ms']} ms: expected a whole number of "
                                         f"control periods ({control_period_s * 1e3:g} ms) from 0 to "
                                         f"{MAX_DELAY_PERIODS}")
                    per[s]["delay_periods"] = float(round(n))
            if k == "power_loss":
                glob["power_loss_s"] = e["time_ms"] / 1e3
            elif k == "voltage_stuck":
                glob["stuck_s"], glob["stuck_v"] = e["time_ms"] / 1e3, e["volts"]
            elif k == "compute_delay":
                glob["compute_delay"] = 1.0
        out = [per[s][k] for s in SIGNALS for k in PER_SIGNAL] + [glob[k] for k in GLOBAL]
        return np.array(out, dtype=float)

    def noise(self, n_periods: int) -> np.ndarray:
        """Standard-normal draws, len(SIGNALS) x n_periods, from the scenario's seed."""
        return np.random.default_rng(self.seed).standard_normal((n_periods, len(SIGNALS))).T.copy()


NOMINAL = Scenario("nominal")


@dataclass(frozen=True)
class FaultSet:
    """The scenarios of one fault-set file (``path``), each with its effects, and the file's seed."""

    path: str
    seed: int
    scenarios: tuple[Scenario, ...] = field(default=())

    def names(self) -> list[str]:
        return [s.name for s in self.scenarios]

    def select(self, names: list[str] | None, where: str = "--scenario") -> list[Scenario]:
        if not names:
            return list(self.scenarios)
        by = {s.name: s for s in self.scenarios}
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise InputError(where, f"{twice[0]!r} is listed twice in {names}; expected distinct scenario names")
        bad = [n for n in names if n not in by]
        if bad:
            raise InputError(where, f"{bad[0]!r}: expected one of the scenarios of {self.path}: {self.names()}")
        return [by[n] for n in names]


def _number(where, value, lo=-math.inf, hi=math.inf, what="a number"):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo <= value <= hi:
        raise InputError(where, f"{value!r}: expected {what}")
    return float(value)


def _effect(where: str, raw) -> dict:
    if not isinstance(raw, dict):
        raise InputError(where, f"{raw!r}: expected a table with a 'kind'")
    kind = raw.get("kind")
    if kind not in KINDS:
        raise InputError(f"{where}.kind", f"{kind!r}: expected one of {sorted(KINDS)}")
    keys = KINDS[kind]
    extra = sorted(set(raw) - {"kind", *keys})
    if extra:
        raise InputError(f"{where}.{extra[0]}", f"unknown key for kind {kind!r}: expected {list(keys)}")
    missing = [k for k in keys if k not in raw]
    if missing:
        raise InputError(f"{where}.{missing[0]}", f"missing: kind {kind!r} needs {list(keys)}")
    e = {"kind": kind}
    for k in keys:
        v, w = raw[k], f"{where}.{k}"
        if k == "signal":
            ok = list(SIGNALS) + (["all"] if kind in _ALL_OK else [])
            if v not in ok:
                raise InputError(w, f"{v!r}: expected one of {ok}")
            e[k] = v
        elif k in ("time_ms", "start_ms", "end_ms", "ms"):
            e[k] = _number(w, v, 0.0, 2000.0, "a time from 0 to 2000 ms")
        elif k in ("std", "step"):
            e[k] = _number(w, v, 0.0, 1e7, "a number >= 0 in the signal's unit")
        elif k == "volts":
            e[k] = _number(w, v, 0.0, 9.0, "a voltage from 0 to 9 V (damper.u_max)")
        elif k == "error":
            e[k] = _number(w, v, -1.0, 10.0, "a relative gain error from -1 (reads 0) to 10")
        elif k == "value":
            e[k] = _number(w, v)
        elif k == "hz":
            e[k] = _number(w, v, 10.0, 10000.0, "a control rate from 10 to 10000 Hz")
    if kind == "dropout" and e["end_ms"] <= e["start_ms"]:
        raise InputError(f"{where}.end_ms", f"{e['end_ms']:g}: expected after start_ms ({e['start_ms']:g})")
    return e


def load_fault_set(path: str | Path, text: str | None = None) -> FaultSet:
    """Read and check a fault set file; every error names the file and key. With ``text``,
    check that text as the file ``path`` (a fault set kept in a study's storage)."""
    path = Path(path)
    if text is None:
        text = _input.read_text(path, "fault set file")  # bounded: a device or FIFO is refused by name
    try:
        data = _input.parse_toml(text, str(path))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), f"not valid TOML ({exc})") from None
    extra = sorted(set(data) - {"seed", "scenario", "description"})
    if extra:
        raise InputError(f"{path}: {extra[0]}", "unknown key: expected seed, description, [[scenario]]")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{path}: seed", f"{seed!r}: expected an integer >= 0")
    raw = data.get("scenario")
    if not isinstance(raw, list) or not raw:
        raise InputError(f"{path}: scenario", "missing: expected one or more [[scenario]] tables")
    out, seen = [], set()
    for i, sc in enumerate(raw):
        where = f"{path}: scenario[{i}]"
        if not isinstance(sc, dict):
            raise InputError(where, "expected a table")
        name = sc.get("name")
        if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-" for c in name):
            raise InputError(f"{where}.name", f"{name!r}: expected a name of letters, digits, _ and -")
        if name in seen:
            raise InputError(f"{where}.name", f"{name!r} appears twice: expected unique names")
        seen.add(name)
        bad = sorted(set(sc) - {"name", "effects", "seed", "description"})
        if bad:
            raise InputError(f"{where}.{bad[0]}", "unknown key: expected name, effects, seed, description")
        effects = sc.get("effects", [])
        if not isinstance(effects, list):
            raise InputError(f"{where}.effects", f"{effects!r}: expected a list of effect tables")
        sseed = sc.get("seed", seed)
        if isinstance(sseed, bool) or not isinstance(sseed, int) or sseed < 0:
            raise InputError(f"{where}.seed", f"{sseed!r}: expected an integer >= 0")
        parsed = tuple(_effect(f"{where}.effects[{j}]", e) for j, e in enumerate(effects))
        s = Scenario(name, parsed, sseed, str(sc.get("description", "")), f"{path}: scenario {name}")
        s.fault_vector(s.control_period_s or DEFAULT_CONTROL_PERIOD_S)  # delays check against the scenario's rate
        out.append(s)
    return FaultSet(str(path), seed, tuple(out))


# ---------------------------------------------------------------------------- symbolic chain
def sensor_chain(true: dict, f, noise, memory, t):
    """The faulted sensed signals and the new fault memory, once per control period.

    true: signal -> true value (symbolic or float); f: the fault vector (N_FAULT); noise: the
    period's standard-normal draws (len(SIGNALS)); memory: N_MEMORY (see :data:`N_MEMORY`);
    t: the control instant (s). Returns (measured dict, new memory list without the last entry,
    which :func:`command_chain` sets)."""
    D = MAX_DELAY_PERIODS
    started = memory[len(SIGNALS) * (D + 1)]
    measured, new_mem = {}, []
    for i, s in enumerate(SIGNALS):
        fp = {k: f[i * len(PER_SIGNAL) + j] for j, k in enumerate(PER_SIGNAL)}
        base = i * (D + 1)
        now = true[s]
        buf = [started * memory[base + j] + (1 - started) * now for j in range(D)]  # 1..D periods ago
        hist = [now, *buf]
        delayed = 0
        for j in range(D + 1):
            delayed = delayed + ca.if_else(ca.fabs(fp["delay_periods"] - j) < 0.5, hist[j], 0)
        m = (1 + fp["gain_error"]) * delayed + fp["bias"] + fp["noise_std"] * noise[i]
        q = fp["quant_step"]
        m = ca.if_else(q > 0, ca.floor(m / ca.fmax(q, 1e-300) + 0.5) * q, m)
        held = started * memory[base + D] + (1 - started) * m
        out = ca.if_else(ca.logic_and(t >= fp["dropout_start_s"] - 1e-9, t < fp["dropout_end_s"] - 1e-9), held, m)
        measured[s] = out
        new_mem += [now, *buf[:-1], out]
    new_mem.append(1.0)  # started
    return measured, new_mem


def command_chain(u_computed, f, memory, t):
    """The voltage reaching the damper from the one the controller computed: the compute delay
    (the previous period's command), then a stuck voltage, then a lost power supply (0 V)."""
    g = {k: f[len(SIGNALS) * len(PER_SIGNAL) + j] for j, k in enumerate(GLOBAL)}
    pending = memory[N_MEMORY - 1]
    u = ca.if_else(g["compute_delay"] > 0.5, pending, u_computed)
    u = ca.if_else(t >= g["stuck_s"] - 1e-9, g["stuck_v"], u)
    u = ca.if_else(t >= g["power_loss_s"] - 1e-9, 0.0, u)
    return u, u_computed
