"""Fixed-step integration of a :class:`~seattune.model.system.SeatModel` over a pulse.

Scheme (one step of length h):

1. At control instants (every ``control_period``, zero-order hold in between) the controller
   states are updated from the sensed signals of the state at the start of the step.
2. Classical RK4 on every state but those the model's elements advance exactly
   (``model.exact_substeps``, :mod:`seattune.model.substep`): the MR damper's Bouc-Wen
   variable z, stiff at crash velocities (time constants of ~10 microseconds), declares one
   (:func:`seattune.model.damper.z_substep`: z exact in the relative stroke). At each RK stage
   such a state is set by its update from the step's start, and at the end of the step the
   same over the whole step. The other states see no stiffness at h = 0.1 ms.

The whole simulation is one CasADi ``mapaccum`` (no Python in the loop). Three compositions:

* :func:`build_trajectory` (simulation): per control period, the controller once, then
  ``steps_per_control`` RK4 steps; each step also returns the output channels at its start
  state, sharing the right-hand side evaluation of its first RK stage.
  The simulator uses it, and the smooth objective where the control period is longer than a step.
* :func:`build_flat_trajectory` (the smooth objective, control period one step): one
  function per step (controller and RK4 step together) in a flat chain, for a fast reverse.
* :func:`build_step`: one step with the control update blended in by a sample flag, so one
  function serves every step of a plain ``mapaccum``: the straightforward composition, kept as
  the reference the tests hold :func:`build_trajectory` to.

Both give the same trajectory: the control update happens at the start of the steps with
``n % steps_per_control == 0``.
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca

from seattune.model.system import SeatModel


class StepInputs(NamedTuple):
    """The inputs of one step, the rows of the input matrix U (in this order):
    ``t`` the step's start (s), ``h`` its length (s), ``a_f``, ``a_f_mid``, ``a_f_end`` the floor
    acceleration at t, t + h/2, t + h (m/s^2), ``v_f`` the floor velocity at t (m/s), ``sample``
    1 at control instants else 0, ``control_period`` (s)."""

    t: object
    h: object
    a_f: object
    a_f_mid: object
    a_f_end: object
    v_f: object
    sample: object
    control_period: object

    @classmethod
    def of(cls, u) -> "StepInputs":
        """The named inputs of the column ``u`` (or of column ``0`` of a matrix's rows)."""
        return cls(*(u[i] for i in range(N_INPUTS)))


N_INPUTS = len(StepInputs._fields)
ROW = StepInputs(*range(N_INPUTS))
"""Row of each input in U: ``U[ROW.a_f]`` is the floor acceleration."""


def _rk4(model: SeatModel, xc, p, t, h, a0, a_half, a1):
    """x after one step of length h from xc: RK4 on every state but those the model's elements
    advance exactly (``model.exact_substeps``), which are set by their updates at each stage."""
    f = lambda xs, ts, a: model.rhs(xs, p, ts, a)[0]  # noqa: E731
    hooks = model.exact_substeps
    if not hooks:
        k1 = f(xc, t, a0)
        k2 = f(xc + h / 2 * k1, t + h / 2, a_half)
        k3 = f(xc + h / 2 * k2, t + h / 2, a_half)
        k4 = f(xc + h * k3, t + h, a1)
        return xc + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    mask = ca.DM.ones(model.n_states)
    for hook in hooks:
        mask[hook.index] = 0

    def exact(xs, dt):
        values = [hook.update(xc, xs, p, dt) for hook in hooks]
        xs = ca.SX(xs)
        for hook, v in zip(hooks, values):
            xs[hook.index] = v
        return xs

    k1 = f(xc, t, a0)
    k2 = f(exact(xc + h / 2 * (k1 * mask), h / 2), t + h / 2, a_half)
    k3 = f(exact(xc + h / 2 * (k2 * mask), h / 2), t + h / 2, a_half)
    k4 = f(exact(xc + h * (k3 * mask), h), t + h, a1)
    return exact(xc + h / 6 * ((k1 + 2 * k2 + 2 * k3 + k4) * mask), h)


def build_step(model: SeatModel) -> ca.Function:
    """One integration step: (x, p, u) -> x_next, u the :class:`StepInputs` column."""
    x = ca.SX.sym("x", model.n_states)
    p = ca.SX.sym("p", len(model.parameters))
    u = ca.SX.sym("u", N_INPUTS)
    i = StepInputs.of(u)
    xc = i.sample * model.control(x, p, i.t, i.a_f, i.v_f, i.control_period) + (1 - i.sample) * x
    x_next = _rk4(model, xc, p, i.t, i.h, i.a_f, i.a_f_mid, i.a_f_end)
    return ca.Function("step", [x, p, u], [x_next], ["x", "p", "u"], ["x_next"], {"cse": True})


def build_output_step(model: SeatModel) -> ca.Function:
    """One RK4 step without the controller, and the outputs at its start:
    (x, p, u) -> (x_next, y(x)) with u as for :func:`build_step` (sample and period unused)."""
    x = ca.SX.sym("x", model.n_states)
    p = ca.SX.sym("p", len(model.parameters))
    u = ca.SX.sym("u", N_INPUTS)
    i = StepInputs.of(u)
    x_next = _rk4(model, x, p, i.t, i.h, i.a_f, i.a_f_mid, i.a_f_end)
    y = model.output_fn(x, p, i.t, i.a_f, i.v_f)
    return ca.Function("output_step", [x, p, u], [x_next, y], ["x", "p", "u"], ["x_next", "y"], {"cse": True})


def build_control_step(model: SeatModel) -> ca.Function:
    """The controller's update and then one output step, as one function:
    (x, p, u) -> (x_next, y(x_c)) with x_c the state after the update; u as for
    :func:`build_step` (sample unused: every step is a control instant). For a control period of
    one step this is a whole period (:func:`build_flat_trajectory`)."""
    x = ca.SX.sym("x", model.n_states)
    p = ca.SX.sym("p", len(model.parameters))
    u = ca.SX.sym("u", N_INPUTS)
    i = StepInputs.of(u)
    xc = model.control(x, p, i.t, i.a_f, i.v_f, i.control_period)
    x_next, y = build_output_step(model)(xc, p, u)  # inlined: one SX graph
    return ca.Function("control_step", [x, p, u], [x_next, y], ["x", "p", "u"], ["x_next", "y"], {"cse": True})


def build_flat_trajectory(n_steps: int, control_step: ca.Function) -> ca.Function:
    """:func:`build_trajectory` for a control period of one step, for reverse mode: one flat
    chain of ``control_step`` calls (:func:`build_control_step`, compiled with its reverse).

    A ``mapaccum`` nests its calls in towers of ``base`` (default 10) and its reverse sweep
    evaluates each level's forward again (the values inside a nested function are not kept);
    the flat chain keeps every step's state and runs each step's reverse once. Measured on the
    23 pulses (semiactive controller study, one thread): trajectory plus gradient 6.0 s flat,
    9.2 s nested; with the controller and the step as two functions, 11.9 s."""
    nx, npar = control_step.size1_in(0), control_step.size1_in(1)
    x0 = ca.MX.sym("x0", nx)
    p = ca.MX.sym("p", npar)
    U = ca.MX.sym("U", N_INPUTS, n_steps)
    X, Y = control_step.mapaccum("steps", n_steps, {"base": -1})(x0, ca.repmat(p, 1, n_steps), U)
    return ca.Function("trajectory", [x0, p, U], [X, Y], ["x0", "p", "U"], ["X", "Y"])


def build_trajectory(model: SeatModel, n_steps: int, steps_per_control: int,
                     output_step: ca.Function, control: ca.Function) -> ca.Function:
    """The whole simulation: (x0, p, U) -> (X, Y) for U the :class:`StepInputs` x n_steps inputs of
    :func:`~seattune.simulation.simulator.pulse_inputs`; X (n_states x n_steps) holds the state
    after each step, Y (outputs x n_steps) the outputs at the start of each step (after the
    control update at control instants). ``output_step`` and ``control`` are the (compiled)
    :func:`build_output_step` and ``model.control``."""
    nx, npar, k = model.n_states, len(model.parameters), steps_per_control
    n_periods = -(-n_steps // k)
    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", npar)
    Uk = ca.MX.sym("U", N_INPUTS, k)
    xc = control(x, p, Uk[ROW.t, 0], Uk[ROW.a_f, 0], Uk[ROW.v_f, 0], Uk[ROW.control_period, 0])
    Xk, Yk = output_step.mapaccum("steps", k)(xc, ca.repmat(p, 1, k), Uk)
    period = ca.Function("control_period", [x, p, Uk], [Xk[:, -1], Xk, Yk])
    x0 = ca.MX.sym("x0", nx)
    pp = ca.MX.sym("p", npar)
    U = ca.MX.sym("U", N_INPUTS, n_steps)
    U_full = ca.horzcat(U, ca.repmat(U[:, -1], 1, n_periods * k - n_steps)) if n_periods * k > n_steps else U
    _, X, Y = period.mapaccum("periods", n_periods)(x0, ca.repmat(pp, 1, n_periods), U_full)
    return ca.Function("trajectory", [x0, pp, U], [X[:, :n_steps], Y[:, :n_steps]],
                       ["x0", "p", "U"], ["X", "Y"])
