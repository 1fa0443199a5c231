"""Simulate a seat model over crash pulses: compiled once, used for every parameter set.

A :class:`Simulator` compiles (or loads from the on-disk cache) one model structure and one set
of integration options, then runs any pulse with any parameter set:

>>> sim = Simulator.for_seat("passive")                 # doctest: +SKIP
>>> result = sim.run(get_pulse("SN16"))                  # doctest: +SKIP
>>> result.timeseries["upper_neck_fx_n"]                 # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

import casadi as ca
import numpy as np

from seattune.criteria.schema import TimeSeries
from seattune.model.controllers import DEFAULT_CONTROL_PERIOD_S
from seattune.errors import InputError, SimulationError  # noqa: F401  (raised here; importable from here)
from seattune.model.parameters import ParameterSet
from seattune.model.system import ModelOptions, SeatModel, build_model
from seattune.simulation import _cache
from seattune.simulation.integrator import N_INPUTS, ROW, build_output_step, build_trajectory
from seattune.model.absorbers import get_absorber
from seattune.model.seats import seat_kind

log = logging.getLogger(__name__)


PLAUSIBLE_COORDINATE = 10.0
"""Largest physical magnitude of a generalized coordinate (m or rad, from the design posture):
beyond it (a joint turned 1.6 times round, a body 10 m away) the integration has blown up."""
PLAUSIBLE_RATE = 1.0e3
"""Largest physical magnitude of a generalized velocity (m/s or rad/s)."""


@dataclass(frozen=True)
class SimulationOptions:
    """Integration options (SI). ``step_s`` must divide ``control_period_s``."""

    duration_s: float = 0.400
    step_s: float = 1.0e-4
    control_period_s: float = DEFAULT_CONTROL_PERIOD_S
    """10 kHz (1 kHz before issue #19): why, in ``seattune.model.controllers``."""
    jit: bool = True

    def __post_init__(self):
        if not (0 < self.step_s <= 1e-3):
            raise InputError("step_s", f"{self.step_s!r} s: expected a step in (0, 1e-3] s")
        if not (self.step_s < self.duration_s <= 2.0):
            raise InputError("duration_s", f"{self.duration_s!r} s: expected a duration in (step_s, 2] s")
        ratio = self.control_period_s / self.step_s
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise InputError("control_period_s", f"{self.control_period_s!r} s: expected a whole multiple "
                                                 f"of step_s ({self.step_s} s)")

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.step_s))

    @property
    def steps_per_control(self) -> int:
        return int(round(self.control_period_s / self.step_s))


@dataclass(frozen=True)
class SimulationResult:
    """One simulation: the time series (criteria schema plus seat channels) and the final state."""

    pulse_name: str
    seat: str
    timeseries: TimeSeries
    final_state: np.ndarray = field(repr=False)
    finite: bool = True


def deviation(p, value: float) -> float:
    """How far ``value`` is from the default of parameter ``p``, as a fraction of its admissible
    range: in decades for a positive range spanning two or more (masses, stiffnesses, whose
    effect scales with their ratio), linearly otherwise."""
    lo, hi, d = p.lower, p.upper, p.default
    if lo > 0 and hi / lo >= 100 and value > 0 and d > 0:
        return abs(np.log10(value / d)) / np.log10(hi / lo)
    span = hi - lo if np.isfinite(hi - lo) and hi > lo else max(abs(d), 1.0)
    return abs(value - d) / span


def likely_causes(pset: ParameterSet, options: SimulationOptions, n: int = 2) -> str:
    """A short, honest guess at why a simulation blew up, for the error message.

    An explicit fixed-step integration blows up when a stiffness-to-mass ratio outgrows the step:
    the likely culprits are the parameters furthest from their defaults (relative to their
    admissible range; the defaults are known to run) and a step longer than the default. Costs
    nothing: no further simulation is run."""
    default_step = SimulationOptions.step_s
    causes = []
    if options.step_s > default_step * (1 + 1e-9):
        causes.append(f"the step {options.step_s:g} s (default {default_step:g} s; try a smaller --step)")
    changed = sorted(((deviation(p, pset[name]), name) for name, p in pset.declarations.items()
                      if pset[name] != p.default), reverse=True)
    for dev, name in changed[:n]:
        p = pset.declarations[name]
        causes.append(f"{name} = {pset[name]:g} {p.unit} (default {p.default:g}, "
                      f"admissible [{p.lower:g}, {p.upper:g}])")
    if not causes:
        return "every parameter at its default and the default step: please report this"
    return ("likely cause: " if len(causes) == 1 else "likely causes: ") + "; ".join(causes)


def floor_velocity(pulse, t: np.ndarray) -> np.ndarray:
    """Floor velocity (m/s) at times ``t``: the exact integral of the pulse's linear interpolant."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    grid = np.union1d(pulse.time_s, t)
    a_grid = pulse.acceleration(grid)
    v_grid = np.concatenate([[0.0], np.cumsum(0.5 * (a_grid[1:] + a_grid[:-1]) * np.diff(grid))])
    return np.interp(t, grid, v_grid)


def timeseries_from_states(model: SeatModel, p: np.ndarray, X: np.ndarray, pulse, step_s: float,
                           source: str) -> TimeSeries:
    """The time series (criteria schema plus seat channels) of a state trajectory X sampled every
    ``step_s`` from T0 (for integrators other than the simulator's own)."""
    t = np.arange(X.shape[1]) * step_s
    Y = np.asarray(model.output_fn.map(X.shape[1])(X, p, t[None, :], pulse.acceleration(t)[None, :],
                                                   floor_velocity(pulse, t)[None, :]))
    return timeseries_from_outputs(model, Y, pulse, step_s, source)


def timeseries_from_outputs(model: SeatModel, Y: np.ndarray, pulse, step_s: float, source: str) -> TimeSeries:
    """The time series of output channels Y (``model.outputs`` x samples every ``step_s`` from T0)."""
    t = np.arange(Y.shape[1]) * step_s
    channels = {"time_s": t, "sled_ax_m_s2": pulse.acceleration(t)}
    channels.update({name: Y[i] for i, name in enumerate(model.outputs)})
    return TimeSeries(channels, source=source)


def pulse_inputs(pulse, options: SimulationOptions) -> np.ndarray:
    """The input matrix of the step functions for ``pulse``: one row per
    :class:`~seattune.simulation.integrator.StepInputs` field, one column per step."""
    n, h = options.n_steps, options.step_s
    t = np.arange(n) * h
    U = np.empty((N_INPUTS, n))
    U[ROW.t] = t
    U[ROW.h] = h
    U[ROW.a_f] = pulse.acceleration(t)
    U[ROW.a_f_mid] = pulse.acceleration(t + h / 2)
    U[ROW.a_f_end] = pulse.acceleration(t + h)
    U[ROW.v_f] = floor_velocity(pulse, np.arange(n + 1) * h)[:-1]
    U[ROW.sample] = (np.arange(n) % options.steps_per_control == 0).astype(float)
    U[ROW.control_period] = options.control_period_s
    return U


class Simulator:
    """Compiled simulation of one model structure with one set of integration options."""

    def __init__(self, model: SeatModel, options: SimulationOptions | None = None):
        self.model = model
        self.options = options or SimulationOptions()
        self._inputs_cache: dict = {}

    @classmethod
    def for_seat(cls, seat: str, *, smoothing: float = 0.0, options: SimulationOptions | None = None,
                 controller: str | None = None, occupant: str | None = None) -> "Simulator":
        """The simulator of ``seat`` (with ``controller`` for the semiactive seat; None: ``paper``)
        and ``occupant`` (None: ``m50``)."""
        return cls(build_model(ModelOptions(seat=seat, smoothing=smoothing, controller=controller,
                                            occupant=occupant or "m50")), options)

    @cached_property
    def _trajectory(self) -> ca.Function:
        """(x0, p, U) -> (X, Y): states after, and outputs at the start of, every step."""
        model, opts = self.model, self.options
        step, control = build_output_step(model), model.control
        if opts.jit:
            step = _cache.compiled(f"output-step-{model.structure_hash()}", step)
            control = _cache.compiled(f"control-{model.structure_hash()}", control)
        return build_trajectory(model, opts.n_steps, opts.steps_per_control, step, control)

    @cached_property
    def _outputs(self) -> ca.Function:
        fn = self.model.output_fn
        return _cache.compiled(f"outputs-{self.model.structure_hash()}", fn) if self.options.jit else fn

    def _simulate(self, pulse, pset: ParameterSet) -> tuple[np.ndarray, np.ndarray]:
        """States (n_states x N+1) and outputs (outputs x N+1) from T0 to the end."""
        get_absorber(seat_kind(self.model.options.seat).absorber).check_values(pset)
        U, end_inputs = self._pulse_inputs(pulse)
        p = np.asarray(pset.vector(), dtype=float)
        x0 = np.asarray(self.model.initial_state(), dtype=float)
        X, Y = _cache.call_numpy(self._trajectory, x0, p, U)
        X = np.hstack([x0[:, None], X])
        y_end = _cache.call_numpy(self._outputs, X[:, -1], p, *end_inputs)[0]
        return X, np.hstack([Y, y_end])

    def _pulse_inputs(self, pulse):
        """The step inputs of ``pulse`` and (t, a_f, v_f) at the end, kept per pulse content (a
        study runs the same pulses thousands of times; pulse arrays are read-only)."""
        key = (pulse.name, hashlib.blake2b(pulse.time_s.tobytes() + pulse.accel_m_s2.tobytes(), digest_size=16).digest())
        cached = self._inputs_cache.get(key)
        if cached is None:
            t_end = self.options.n_steps * self.options.step_s
            end = (t_end, pulse.acceleration(np.array([t_end]))[0], floor_velocity(pulse, np.array([t_end]))[0])
            cached = (pulse_inputs(pulse, self.options), end)
            if len(self._inputs_cache) >= 64:
                self._inputs_cache.clear()
            self._inputs_cache[key] = cached
        return cached

    def parameters(self, values: Mapping[str, float] | ParameterSet | None = None) -> ParameterSet:
        if isinstance(values, ParameterSet):
            return values
        return self.model.parameter_set(values)

    def run(self, pulse, params: Mapping[str, float] | ParameterSet | None = None) -> SimulationResult:
        """Simulate ``pulse`` with ``params`` (defaults where missing) and return the time series."""
        pset = self.parameters(params)
        X, Y = self._simulate(pulse, pset)
        nq = sum(1 for s in self.model.states if s.startswith("q."))
        sane = np.all(np.isfinite(X), axis=0)
        sane &= np.all(np.abs(X[:nq]) <= PLAUSIBLE_COORDINATE, axis=0)
        sane &= np.all(np.abs(X[nq:2 * nq]) <= PLAUSIBLE_RATE, axis=0)
        if not np.all(sane):
            bad = int(np.argmax(~sane))
            raise SimulationError(f"pulse {pulse.name}: the simulation blew up (non-finite or non-physical state at "
                                  f"t = {bad * self.options.step_s:.4f} s); "
                                  + likely_causes(pset, self.options))
        ts = timeseries_from_outputs(self.model, Y, pulse, self.options.step_s,
                                     f"seattune {self.label} seat, pulse {pulse.name}")
        return SimulationResult(pulse.name, self.model.options.seat, ts, X[:, -1], True)

    @property
    def label(self) -> str:
        """``passive``, ``semiactive`` (the default controller) or ``semiactive:<controller>``."""
        return self.model.options.label

    def states(self, pulse, params=None) -> np.ndarray:
        """The full state trajectory (n_states x (N+1)), for diagnostics and energy checks."""
        return self._simulate(pulse, self.parameters(params))[0]
