"""High-accuracy variable-step reference: the same model integrated by CasADi's cvodes (BDF).

Independent of the fixed-step scheme in every respect that matters for accuracy: the Bouc-Wen
variable z is an ordinary state driven by its literal equation (2) (no exact update), the
step size is chosen by the error control of SUNDIALS' CVODES at tight tolerances, and the pulse
enters as a piecewise-linear interpolant of time. The controller is sampled exactly as in the
fixed-step simulation (zero-order hold at the control instants), so the integration restarts
at each control instant (where the pulse's samples are control instants, as the library's are,
with the pulse's values at the period's ends as parameters of a faster SX graph); a seat without
a controller (its control step is the identity) is integrated in one pass, without the restarts. Used by the accuracy tests and the benchmark; too
slow for tuning.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from seattune.criteria.schema import TimeSeries
from seattune.simulation.simulator import Simulator, floor_velocity, timeseries_from_states


def reference_timeseries(sim: Simulator, pulse, params=None, *, rtol: float = 1e-8,
                         atol: float = 1e-10, output_step_s: float | None = None) -> TimeSeries:
    """Integrate ``pulse`` with cvodes and return the time series on the simulation's grid."""
    model, opts = sim.model, sim.options
    pset = sim.parameters(params)
    p = np.asarray(pset.vector())
    h = output_step_s or opts.step_s
    opts_cvodes = {"reltol": rtol, "abstol": atol, "max_num_steps": 200000}
    label = f"cvodes reference, {model.options.seat} seat, pulse {pulse.name}"
    if model.options.controller is None:  # nothing is sampled: one pass over the whole record
        n = int(round(opts.duration_s / h))
        F = ca.integrator("ref", "cvodes", _interpolant_dae(model, p, pulse, opts.duration_s), 0.0,
                          (np.arange(1, n + 1) * h).tolist(), opts_cvodes)
        x0 = np.asarray(model.initial_state(), dtype=float)
        X = np.hstack([x0[:, None], np.asarray(F(x0=np.concatenate([x0, [0.0]]))["xf"])[:-1]])
        return timeseries_from_states(model, p, X, pulse, h, label)
    out_per_ctrl = int(round(opts.control_period_s / h))
    grid_local = (np.arange(1, out_per_ctrl + 1) * h).tolist()
    if _samples_on_control_grid(pulse, opts.control_period_s):
        period = _linear_pulse_period(model, p, pulse, opts.control_period_s, grid_local, opts_cvodes)
    else:
        F = ca.integrator("ref", "cvodes", _interpolant_dae(model, p, pulse, opts.duration_s), 0.0, grid_local,
                          opts_cvodes)

        def period(state, tk):
            return np.asarray(F(x0=np.concatenate([state, [tk]]))["xf"])[:-1]

    X = integrate_by_control_period(model, p, pulse, opts, h, period)
    return timeseries_from_states(model, p, X, pulse, h, label)


def _interpolant_dae(model, p, pulse, duration_s: float) -> dict:
    """The model's ODE with the pulse as a piecewise-linear interpolant of time (any pulse), time
    a state so the interpolant sees the absolute time in each interval (an MX graph)."""
    grid = np.union1d(pulse.time_s, [duration_s + 0.01])
    a_grid = pulse.acceleration(grid)
    a_of = ca.interpolant("a_f", "linear", [grid], a_grid)
    x = ca.MX.sym("x", model.n_states)
    t = ca.MX.sym("t")
    xdot, _ = model.rhs(x, p, t, a_of(t))
    tau = ca.MX.sym("tau")
    return {"x": ca.vertcat(x, tau), "ode": ca.vertcat(ca.substitute(xdot, t, tau), 1)}


def _samples_on_control_grid(pulse, dtc: float) -> bool:
    """Whether every sample time of ``pulse`` is a control instant: then the pulse is linear
    within each control period."""
    k = np.asarray(pulse.time_s, dtype=float) / dtc
    return bool(np.all(np.abs(k - np.round(k)) < 1e-6))


def _linear_pulse_period(model, p, pulse, dtc: float, grid_local: list, opts_cvodes: dict):
    """One control period's integration when the pulse is linear within it (its samples on the
    control grid): the acceleration from its values at the period's two ends, as parameters, so
    the right-hand side expands to CasADi's SX graph (about four times faster than the
    interpolant's MX graph for the thousands of restarts; the same pulse, since between its
    samples the pulse is the straight line these two ends define)."""
    x = ca.SX.sym("x", model.n_states)
    s = ca.SX.sym("s")                # time since the control instant
    q = ca.SX.sym("q", 3)             # a(t_k), a(t_k + dtc), t_k
    xdot, _ = model.rhs(x, p, q[2] + s, q[0] + (q[1] - q[0]) * s / dtc)
    F = ca.integrator("ref", "cvodes", {"x": x, "p": q, "t": s, "ode": xdot}, 0.0, grid_local, opts_cvodes)

    def period(state, tk):
        return np.asarray(F(x0=state, p=[pulse.acceleration(tk), pulse.acceleration(tk + dtc), tk])["xf"])

    return period


def integrate_by_control_period(model, p, pulse, opts, h: float, period) -> np.ndarray:
    """States (n_states x N+1, every ``h`` from T0) of an integration restarted at each control
    instant: the controller updates its states (zero-order hold, as in the fixed-step
    simulation), then ``period(state, t_k)`` returns the states at t_k + h, ..., t_k + dtc."""
    dtc = opts.control_period_s
    n_ctrl = int(round(opts.duration_s / dtc))
    per = int(round(dtc / h))
    X = np.empty((model.n_states, n_ctrl * per + 1))
    state = np.asarray(model.initial_state(), dtype=float)
    X[:, 0] = state
    v_ctrl = floor_velocity(pulse, np.arange(n_ctrl) * dtc)
    for k in range(n_ctrl):
        tk = k * dtc
        state = np.asarray(model.control(state, p, tk, pulse.acceleration(tk), v_ctrl[k], dtc)).ravel()
        X[:, 1 + k * per: 1 + (k + 1) * per] = period(state, tk)
        state = X[:, (k + 1) * per]
    return X
