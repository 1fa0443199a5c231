"""Simulation and evaluation under fault scenarios (``seattune.model.faults``).

The plant is the ordinary model (the same compiled RK4 step, shared through the cache); what
changes is the control period: the sensed signals the seat provides (``_Builder._sensed``) pass
through the fault chain of each sensed signal, the controller updates on what comes out, and the
voltage it computes passes through the command chain (compute delay, stuck voltage, lost power)
before the damper reads it. The fault memory (delay lines, dropout holds, the pending command) is
carried beside the plant state from period to period; the fault vector and the noise sequence are
inputs, so one compiled function serves every scenario.

The passive seat has no controller: it is simulated as it is (sensor and damper faults cannot
reach it; a control rate changes nothing either).
"""

from __future__ import annotations

import warnings
from functools import cached_property

import casadi as ca
import numpy as np

from seattune.criteria.whiplash import compute_criteria
from seattune.errors import InputError
from seattune.model import faults as F
from seattune.model.controllers import SENSED
from seattune.model.seats import seat_kind
from seattune.model.system import ModelOptions, SeatModel, _Builder
from seattune.pulses.library import pulse_metrics
from seattune.scoring.euroncap import DEFAULT_PROTOCOL, assign_limit_set, load_protocol, percent_of_capping, score
from seattune.simulation import _cache
from seattune.simulation.batch import PulseEvaluation, simulator as plain_simulator
from seattune.simulation.integrator import N_INPUTS, ROW, build_output_step
from seattune.simulation.simulator import SimulationError, SimulationOptions, Simulator


class _SensingBuilder(_Builder):
    """The model builder that also keeps the sensed signals as a function of the state."""

    def _control(self, qdd, fn, F_mr):
        out = super()._control(qdd, fn, F_mr)
        if self.ctrl is not None:
            av = self._sensed(qdd, fn, F_mr)
            self.sensed_fn = ca.Function("sensed", [self.x, self.p_sym, self.t, self.a_f, self.v_f],
                                         [ca.vertcat(*[av[k] for k in SENSED])],
                                         ["x", "p", "t", "a_f", "v_f"], ["s"])
        return out


def build_sensing_model(options: ModelOptions) -> tuple[SeatModel, ca.Function]:
    """The model (identical to ``build_model(options)``) and sensed(x, p, t, a_f, v_f) -> the
    SENSED signals in order."""
    b = _SensingBuilder(options)
    return b.build(), b.sensed_fn


def build_faulted_control(model: SeatModel, sensed_fn: ca.Function) -> ca.Function:
    """control(x, m, p, t, a_f, v_f, dtc, f, n) -> (x_next, m_next): one faulted control period."""
    from seattune.model._smooth import Switches
    from seattune.model.controllers import get_controller

    ctrl = get_controller(model.options.controller)
    x = ca.SX.sym("x", model.n_states)
    m = ca.SX.sym("m", F.N_MEMORY)
    p = ca.SX.sym("p", len(model.parameters))
    t, a_f, v_f, dtc = (ca.SX.sym(n) for n in ("t", "a_f", "v_f", "dtc"))
    f = ca.SX.sym("f", F.N_FAULT)
    n = ca.SX.sym("n", len(F.SIGNALS))
    s = sensed_fn(x, p, t, a_f, v_f)
    true = {k: s[i] for i, k in enumerate(SENSED)}
    measured, new_mem = F.sensor_chain(true, f, n, m, t)
    idx = {name: i for i, name in enumerate(model.states)}
    c = {k: x[idx[f"control.{k}"]] for k in ctrl.states}
    pmap = {prm.name: p[i] for i, prm in enumerate(model.parameters)}
    new = ctrl.update(pmap, c, {k: measured[k] for k in ctrl.sensed}, dtc, Switches(model.options.smoothing))
    u, pending = F.command_chain(new["u"], f, m, t)
    new = {**new, "u": u}
    x_new = ca.SX(x)
    for k in ctrl.states:
        x_new[idx[f"control.{k}"]] = new[k]
    m_new = ca.vertcat(*new_mem, pending)
    return ca.Function("fault_control", [x, m, p, t, a_f, v_f, dtc, f, n], [x_new, m_new],
                       ["x", "m", "p", "t", "a_f", "v_f", "dtc", "f", "n"], ["x_next", "m_next"])


class FaultSimulator(Simulator):
    """A simulator of the semiactive seat whose control period runs through the fault chains."""

    def __init__(self, options: ModelOptions, sim_options: SimulationOptions | None = None):
        model, self._sensed_fn = build_sensing_model(options)
        super().__init__(model, sim_options)

    @cached_property
    def sensed(self) -> ca.Function:
        return self._sensed_fn

    @cached_property
    def _fault_trajectory(self) -> ca.Function:
        model, opts = self.model, self.options
        step = build_output_step(model)
        control = build_faulted_control(model, self._sensed_fn)
        if opts.jit:
            step = _cache.compiled(f"output-step-{model.structure_hash()}", step)
            control = _cache.compiled(f"fault-control-{model.structure_hash()}-{F.MAX_DELAY_PERIODS}", control)
        nx, npar, k = model.n_states, len(model.parameters), opts.steps_per_control
        n_steps = opts.n_steps
        n_periods = -(-n_steps // k)
        x, m = ca.MX.sym("x", nx), ca.MX.sym("m", F.N_MEMORY)
        p, f = ca.MX.sym("p", npar), ca.MX.sym("f", F.N_FAULT)
        Uk, Nk = ca.MX.sym("U", N_INPUTS, k), ca.MX.sym("N", len(F.SIGNALS))
        xc, m1 = control(x, m, p, Uk[ROW.t, 0], Uk[ROW.a_f, 0], Uk[ROW.v_f, 0], Uk[ROW.control_period, 0], f, Nk)
        Xk, Yk = step.mapaccum("steps", k)(xc, ca.repmat(p, 1, k), Uk)
        period = ca.Function("fault_period", [x, m, p, f, Uk, Nk], [Xk[:, -1], m1, Xk, Yk])
        x0, m0 = ca.MX.sym("x0", nx), ca.MX.zeros(F.N_MEMORY)  # memory starts empty (filled by the first sample)
        pp, ff = ca.MX.sym("p", npar), ca.MX.sym("f", F.N_FAULT)
        U, N = ca.MX.sym("U", N_INPUTS, n_steps), ca.MX.sym("N", len(F.SIGNALS), n_periods)
        U_full = ca.horzcat(U, ca.repmat(U[:, -1], 1, n_periods * k - n_steps)) if n_periods * k > n_steps else U
        _, _, X, Y = period.mapaccum("periods", n_periods, 2)(
            x0, m0, ca.repmat(pp, 1, n_periods), ca.repmat(ff, 1, n_periods), U_full, N)
        return ca.Function("fault_trajectory", [x0, pp, U, ff, N], [X[:, :n_steps], Y[:, :n_steps]])

    @property
    def n_periods(self) -> int:
        return -(-self.options.n_steps // self.options.steps_per_control)

    def run_scenario(self, pulse, params, scenario: F.Scenario):
        """Simulate ``pulse`` under ``scenario`` (its control rate must be this simulator's)."""
        self._scenario = scenario
        try:
            return self.run(pulse, params)
        finally:
            self._scenario = None

    _scenario: F.Scenario | None = None

    def _simulate(self, pulse, pset):
        sc = self._scenario or F.NOMINAL
        if pset["damper.n"] != 2.0:
            raise InputError("damper.n", f"{pset['damper.n']!r}: expected 2 (the exact Bouc-Wen update is derived "
                                         "for n = 2)")
        U, end_inputs = self._pulse_inputs(pulse)
        p = np.asarray(pset.vector(), dtype=float)
        x0 = np.asarray(self.model.initial_state(), dtype=float)
        fvec = sc.fault_vector(self.options.control_period_s)
        N = sc.noise(self.n_periods)
        X, Y = _cache.call_numpy(self._fault_trajectory, x0, p, U, fvec, N)
        X = np.hstack([x0[:, None], X])
        y_end = _cache.call_numpy(self._outputs, X[:, -1], p, *end_inputs)[0]
        return X, np.hstack([Y, y_end])


_FAULT_SIMULATORS: dict = {}


def fault_simulator(controller: str | None, options: SimulationOptions) -> FaultSimulator:
    """The fault-injecting simulator of the semiactive seat with ``controller``, built once per process
    and options."""
    key = (controller, options)
    if key not in _FAULT_SIMULATORS:
        _FAULT_SIMULATORS[key] = FaultSimulator(ModelOptions(seat="semiactive", controller=controller), options)
    return _FAULT_SIMULATORS[key]


def scenario_options(scenario: F.Scenario, base: SimulationOptions | None = None) -> SimulationOptions:
    """The simulation options of ``scenario``: ``base`` with the scenario's control period."""
    from dataclasses import replace

    base = base or SimulationOptions()
    period = scenario.control_period_s
    if period is None:
        return base
    try:
        return replace(base, control_period_s=period)
    except ValueError as exc:
        raise F.InputError(scenario.source or scenario.name, f"control_rate {1 / period:g} Hz: {exc}") from None


def run_scenario(seat: str, params, pulse, scenario: F.Scenario, *, controller: str | None = None,
                 options: SimulationOptions | None = None):
    """The SimulationResult of ``pulse`` under ``scenario`` (the passive seat: as it is)."""
    opts = scenario_options(scenario, options)
    if not seat_kind(seat).controlled:  # nothing for a fault to act on
        return plain_simulator(seat, 0.0, opts, None).run(pulse, params)
    return fault_simulator(controller, opts).run_scenario(pulse, params, scenario)


def evaluate_scenario_pulse(seat, params, pulse, scenario, *, protocol=DEFAULT_PROTOCOL, controller=None,
                            options=None) -> PulseEvaluation:
    """Criteria and score of ``pulse`` under ``scenario`` (as ``batch.evaluate_pulse``)."""
    protocol = load_protocol(protocol) if isinstance(protocol, str) else protocol
    dv = pulse_metrics(pulse).delta_v_kmh
    limits_name = assign_limit_set(pulse.name, dv, protocol, None)
    try:
        result = run_scenario(seat, params, pulse, scenario, controller=controller, options=options)
    except SimulationError as exc:
        return PulseEvaluation(pulse.name, pulse.number, dv, limits_name, error=str(exc))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        crit = compute_criteria(result.timeseries, windows=protocol.criterion_windows).as_dict()
    lim = protocol.limit_sets[limits_name]
    return PulseEvaluation(pulse.name, pulse.number, dv, limits_name, crit, score(crit, lim).as_dict(),
                           percent_of_capping(crit, lim), warnings=tuple(str(w.message) for w in caught))


def _chunk(seat, params, pulses, scenarios, protocol, controller, options=None):
    return [(sc.name, evaluate_scenario_pulse(seat, params, p, sc, protocol=protocol, controller=controller,
                                              options=options))
            for sc in scenarios for p in pulses]


def evaluate_scenarios(seat, params, pulses, scenarios, *, protocol=DEFAULT_PROTOCOL, controller=None,
                       n_jobs: int = 1, options: SimulationOptions | None = None) -> dict[str, list[PulseEvaluation]]:
    """scenario name -> one PulseEvaluation per pulse (in the order given); ``options``: the
    simulation options each scenario starts from (None: the defaults)."""
    from seattune.simulation.batch import log_warnings, worker_count

    params = dict(params or {})
    n_jobs = worker_count(n_jobs, len(pulses))
    if n_jobs == 1:
        flat = _chunk(seat, params, pulses, scenarios, protocol, controller, options)
    else:
        from joblib import Parallel, delayed

        parts = Parallel(n_jobs=n_jobs)(delayed(_chunk)(seat, params, list(pulses[i::n_jobs]), scenarios, protocol,
                                                        controller, options) for i in range(n_jobs))
        flat = [r for part in parts for r in part]
    out = {}
    for sc in scenarios:
        by = {ev.pulse: ev for name, ev in flat if name == sc.name}
        out[sc.name] = [by[p.name] for p in pulses]
        log_warnings(out[sc.name])
    return out
