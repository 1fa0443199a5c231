"""MR damper: modified Bouc-Wen model (Spencer et al. 1997), Kaya & Himmetoglu 2024 eqs (1)-(6).

Coordinates and sign conventions
--------------------------------
The damper sits between the car floor and the seat-pan and sees only their relative motion:

* ``x = x_sp - x_cf`` [m]: seat-pan displacement relative to the car floor, forward positive
  (the car's x axis); ``xd`` [m/s] its rate.
* ``y`` [m]: the model's internal displacement, also relative to the floor.
* ``z`` [m]: the evolutionary (hysteretic) variable; it saturates at ``+-z_ult``.
* ``V`` [V]: effective voltage; ``u`` [V]: commanded voltage.

Equations (relative-coordinate reading of the paper's (1)-(6))::

    (1) ydot  = (alpha*z + k0*(x - y) + c0*xd) / (c0 + c1)
    (2) zdot  = -gamma*|w|*z*|z|^(n-1) - beta*w*|z|^n + delta*w ,   w = xd - ydot
    (3) F     = c1*ydot + k1*(x - x0)
    (4) alpha = alpha_a + alpha_b*V
    (5) c0    = c0a + c0b*V ,  c1 = c1a + c1b*V
    (6) Vdot  = -(V - u)/tau

Force convention: ``F`` [N] is tension-positive. It is the force the damper exerts on its
floor-side end along +x; the force it exerts on the seat-pan is ``-F``. With this convention the
damper resists relative motion (``F`` has the sign of ``xd`` at high velocity) and the power it
absorbs from the relative motion is ``F*xd`` (positive on average: the loop area of ``F`` against
``x`` is positive).

The stiff z equation
--------------------
With ``n = 2`` and ``s`` the relative stroke (``ds = w dt``), eq (2) is rate independent apart
from the sign of ``w``::

    dz/ds = delta - c*z^2 ,   c = beta + gamma*sign(w*z)

so ``z`` saturates within a stroke of about ``z_ult/delta`` (0.09 mm): at crash velocities its
time constant is 10-20 microseconds and explicit fixed-step schemes need microsecond steps.
:func:`z_update` integrates it exactly over a step for a given stroke instead (a Moebius map,
with the switch of ``c`` at ``z = 0`` handled exactly), so the step length is set by the motion,
not by ``z``. The update requires ``beta > |gamma|`` (both values of ``c`` positive); the
admissible bounds of ``damper.beta`` and ``damper.gamma`` guarantee it.

Every function takes ``p``, a mapping from parameter name (``damper.c0a`` ...) to a number or a
CasADi symbol, and works on CasADi SX/MX expressions as well as on Python floats. Switches go
through :class:`seattune.model._smooth.Switches`: exact for ``eps = 0``, smooth otherwise.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping

import casadi as ca
import numpy as np

from seattune.errors import InputError
from seattune.model._smooth import Switches
from seattune.model.parameters import Parameter, ParameterSet

if TYPE_CHECKING:
    from seattune.model.substep import ExactSubstep

__all__ = [
    "PARAMETERS", "STATES", "STATE_UNITS", "W_SCALE", "Z_SCALE",
    "default_parameters", "damper_coefficients", "damper_ydot", "damper_force", "damper_zdot",
    "voltage_rate", "voltage_update", "z_ultimate", "z_update", "z_substep", "loop_simulation",
]

_TABLE1 = "Table 1, Lai & Liao 2002 via Kaya & Himmetoglu 2024"

#: Declarations of every damper parameter (SI units). Bounds are physical admissibility, not
#: tuning ranges. ``beta >= 1e6 > 9e5 >= gamma >= 0`` so that ``beta - gamma > 0`` for every
#: admissible set (needed by :func:`z_update`); ``n`` is structural and fixed at 2.
PARAMETERS: tuple[Parameter, ...] = (
    Parameter("damper.c0a", 784.0, "N*s/m", _TABLE1 + " (high-velocity viscous damping)",
              1.0, 1e6),
    Parameter("damper.c0b", 1803.0, "N*s/(m*V)", _TABLE1 + " (high-velocity damping per volt)",
              0.0, 1e6),
    Parameter("damper.k0", 3610.0, "N/m", _TABLE1 + " (high-velocity stiffness)", 0.0, 1e6),
    Parameter("damper.c1a", 14649.0, "N*s/m", _TABLE1 + " (low-velocity viscous damping)",
              1.0, 1e7),
    Parameter("damper.c1b", 34622.0, "N*s/(m*V)", _TABLE1 + " (low-velocity damping per volt)",
              0.0, 1e7),
    Parameter("damper.k1", 840.0, "N/m", _TABLE1 + " (accumulator stiffness)", 0.0, 1e6),
    Parameter("damper.alpha_a", 12441.0, "N/m", _TABLE1 + " (hysteresis scaling)", 0.0, 1e7),
    Parameter("damper.alpha_b", 38430.0, "N/(m*V)", _TABLE1 + " (hysteresis scaling per volt)",
              0.0, 1e7),
    Parameter("damper.gamma", 136320.0, "1/m^2", _TABLE1 + " (loop shape; bounded below beta)",
              0.0, 9e5),
    Parameter("damper.beta", 2059020.0, "1/m^2", _TABLE1 + " (loop shape; bounded above gamma)",
              1e6, 1e8),
    Parameter("damper.delta", 58.0, "-", _TABLE1 + " (A in Spencer's notation)", 1.0, 1e4),
    Parameter("damper.n", 2.0, "-", _TABLE1 + " (structural: z_update supports n = 2 only)",
              2.0, 2.0),
    Parameter("damper.tau", 0.01, "s", "Kaya & Himmetoglu 2024, eq (6) (MR fluid response lag)",
              1e-4, 1.0),
    Parameter("damper.x0", 0.0, "m", "accumulator preload offset; not given in Table 1, taken 0 "
              "(domain notes)", -0.5, 0.5),
    Parameter("damper.u_min", 0.0, "V", "Table 4, Kaya & Himmetoglu 2024 (lowest control "
              "voltage)", 0.0, 9.0),
    Parameter("damper.u_max", 9.0, "V", "Table 4, Kaya & Himmetoglu 2024 (operational voltage; "
              "the Table 1 fits are linear in V over 0-9 V)", 0.0, 9.0),
)

#: Damper states, in this order, with their units.
STATES: tuple[str, ...] = ("damper.y", "damper.z", "damper.V")
STATE_UNITS: Mapping[str, str] = {"damper.y": "m", "damper.z": "m", "damper.V": "V"}

#: Switch scales: the magnitudes at which smoothing of a switch may be noticed.
W_SCALE = 0.01   # m/s, relative velocity w = xd - ydot (direction of the z flow)
Z_SCALE = 1e-4   # m, hysteretic variable z (its zero crossing); z_ult is 5.1 mm

_ATANH_MAX = 1.0 - 1e-12   # largest atanh argument used
_Z_NEG_MAX = 1.0 - 1e-9    # |z0| / a_minus is clipped below this (physically <= 0.94)


def default_parameters() -> ParameterSet:
    """The damper's parameters at their defaults (Table 1, x0 = 0, tau = 0.01 s, 0..9 V)."""
    return ParameterSet(PARAMETERS)


def _resolve(p: Mapping[str, Any] | None) -> dict[str, Any]:
    """Damper values from ``p`` (a ParameterSet or dict; other components' keys are ignored),
    defaults for the damper keys it lacks."""
    values: dict[str, Any] = {q.name: q.default for q in PARAMETERS}
    if p is not None:
        values.update({k: v for k, v in p.items() if k in values})
    return values


def _number(value: Any) -> float | None:
    """``value`` as a float if it is numeric (float, int, DM, constant SX), else None."""
    if isinstance(value, (int, float, np.number)):
        return float(value)
    if isinstance(value, ca.DM):
        return float(value) if value.numel() == 1 else None
    if isinstance(value, ca.SX) and value.numel() == 1 and value.is_constant():
        return float(ca.evalf(value))
    return None


# --------------------------------------------------------------------------------------------
# eqs (1)-(6)
# --------------------------------------------------------------------------------------------

def damper_coefficients(p: Mapping[str, Any], V):
    """Eqs (4)-(5): ``(alpha [N/m], c0 [N*s/m], c1 [N*s/m])`` at effective voltage ``V`` [V]."""
    alpha = p["damper.alpha_a"] + p["damper.alpha_b"] * V
    c0 = p["damper.c0a"] + p["damper.c0b"] * V
    c1 = p["damper.c1a"] + p["damper.c1b"] * V
    return alpha, c0, c1


def damper_ydot(p: Mapping[str, Any], x, xd, y, z, V):
    """Eq (1): rate of the internal displacement ``y`` [m/s].

    ``x``, ``y`` [m] relative to the car floor, ``xd`` [m/s], ``z`` [m], ``V`` [V].
    """
    alpha, c0, c1 = damper_coefficients(p, V)
    return (alpha * z + p["damper.k0"] * (x - y) + c0 * xd) / (c0 + c1)


def damper_force(p: Mapping[str, Any], x, xd, y, z, V):
    """Eq (3): damper force ``F`` [N], tension-positive.

    ``F`` acts on the floor-side end along +x; the seat-pan receives ``-F``.
    """
    _, _, c1 = damper_coefficients(p, V)
    return c1 * damper_ydot(p, x, xd, y, z, V) + p["damper.k1"] * (x - p["damper.x0"])


def damper_zdot(p: Mapping[str, Any], w, z, sw: Switches):
    """Eq (2) as written, any ``n``: rate of ``z`` [m/s] at relative velocity ``w = xd - ydot``.

    Stiff at crash velocities: use :func:`z_update` in fixed-step integration.
    """
    n = p["damper.n"]
    aw = sw.abs(w, W_SCALE)
    az = sw.abs(z, Z_SCALE)
    return (-p["damper.gamma"] * aw * z * az ** (n - 1) - p["damper.beta"] * w * az ** n
            + p["damper.delta"] * w)


def voltage_rate(p: Mapping[str, Any], V, u):
    """Eq (6): rate of the effective voltage [V/s] for commanded voltage ``u`` [V]."""
    return -(V - u) / p["damper.tau"]


def voltage_update(p: Mapping[str, Any], V0, u, h):
    """Exact solution of eq (6) after ``h`` [s] with ``u`` held: ``u + (V0 - u)*exp(-h/tau)``."""
    return u + (V0 - u) * ca.exp(-h / p["damper.tau"])


def z_ultimate(p: Mapping[str, Any]):
    """Saturation bound of ``z`` [m]: ``(delta/(beta + gamma))^(1/n)`` (5.14 mm for Table 1)."""
    return (p["damper.delta"] / (p["damper.beta"] + p["damper.gamma"])) ** (1.0 / p["damper.n"])


# --------------------------------------------------------------------------------------------
# exact z update (n = 2)
# --------------------------------------------------------------------------------------------

def _check_z_parameters(p: Mapping[str, Any]) -> None:
    n = _number(p["damper.n"])
    if n is None:
        raise ValueError("damper.n is structural: z_update needs a number (2), not a symbol")
    if n != 2.0:
        raise InputError("damper.n", f"{n!r}: expected 2 (the exact z update is derived for n = 2)")
    beta, gamma, delta = (_number(p[k]) for k in ("damper.beta", "damper.gamma", "damper.delta"))
    if beta is not None and gamma is not None and not beta > abs(gamma):
        raise InputError("damper.beta", f"beta={beta}, gamma={gamma}: expected damper.beta > |damper.gamma| "
                                        "(both hysteresis branches must saturate)")
    if delta is not None and not delta > 0:
        raise InputError("damper.delta", f"{delta!r}: expected > 0")


def _moebius(z0, T, a):
    """Flow of dz/ds = delta - c z^2 from z0: ``(z0 + a T)/(1 + z0 T/a)``, a = sqrt(delta/c),
    T = tanh(sqrt(delta c) s)."""
    return (z0 + a * T) / (1 + z0 * T / a)


def _forward_flow(z0, r, a_p, k_p, a_m, k_m, sw: Switches):
    """``z`` after a forward stroke ``r >= 0`` of dz/dr = delta - c z^2, c = beta + gamma*sign(z).

    ``a_p, k_p`` belong to c+ = beta + gamma (z > 0), ``a_m, k_m`` to c- = beta - gamma (z < 0).
    Every branch is evaluated with safe arguments (no NaN/inf where it is not taken).
    """
    # z0 >= 0: c+ throughout.
    zp0 = ca.fmax(z0, -0.5 * a_p)                       # guard only (branch not taken there)
    z_pos = _moebius(zp0, sw.tanh(k_p * r), a_p)
    # z0 < 0: c- until z reaches 0 after stroke r0, then c+ from 0 for the remainder.
    zn0 = ca.fmax(z0, -_Z_NEG_MAX * a_m)                # guard: |z0| < a_m holds physically
    z_neg = _moebius(zn0, sw.tanh(k_m * r), a_m)        # c- flow (finite for every r >= 0)
    q = ca.fmin(sw.pos(-zn0, Z_SCALE) / a_m, _ATANH_MAX)
    r0 = ca.atanh(q) / k_m                              # stroke to reach z = 0 (>= 0)
    # Taken only where r > r0; for r < r0 it is finite (negative), and near the crossing it
    # agrees with z_neg to first order (both ~ delta*(r - r0)), so a smooth blend is accurate.
    z_cross = a_p * sw.tanh(k_p * (r - r0))
    z_from_neg = sw.select(-z_neg, z_neg, z_cross, Z_SCALE)
    return sw.select(z0, z_pos, z_from_neg, Z_SCALE)


def z_update(p: Mapping[str, Any], z0, w, h, sw: Switches):
    """Exact solution of eq (2) (n = 2) over a step of ``h`` [s] with ``w`` [m/s] held constant.

    With the stroke ``s = w*t``, eq (2) reads ``dz/ds = delta - c*z^2``, ``c = beta +
    gamma*sign(w*z)``; for fixed ``c`` the flow is the Moebius map ``z(s) = (z0 + a*T)/(1 +
    z0*T/a)``, ``a = sqrt(delta/c)``, ``T = tanh(sqrt(delta*c)*s)``. When ``w*z0 < 0`` (z moving
    towards 0, ``c = beta - gamma``) the stroke needed to reach ``z = 0`` is computed and the
    remainder continues with ``c = beta + gamma``. Since the flow depends only on the stroke
    ``w*h`` and the sign of ``w``, the result is exact for any ``w(t)`` of constant sign whose
    integral over the step is ``w*h``.

    ``z0`` [m] must satisfy ``|z0| < sqrt(delta/(beta - gamma))`` (6.5% above ``z_ult``; always
    true for trajectories that start in ``[-z_ult, z_ult]``, which is invariant); beyond it the
    true solution diverges and ``z0`` is clipped. Requires a numeric ``damper.n == 2`` and
    ``beta > |gamma|`` (checked where numeric; guaranteed by the admissible bounds).

    Switches: the direction (sign of ``w``, scale :data:`W_SCALE`), the sign of ``z0`` and the
    zero crossing (scale :data:`Z_SCALE`) go through ``sw``; ``Switches(0)`` is exact.
    """
    _check_z_parameters(p)
    beta, gamma, delta = p["damper.beta"], p["damper.gamma"], p["damper.delta"]
    c_p = beta + gamma
    c_m = beta - gamma
    a_p, k_p = ca.sqrt(delta / c_p), ca.sqrt(delta * c_p)
    a_m, k_m = ca.sqrt(delta / c_m), ca.sqrt(delta * c_m)
    r = sw.abs(w, W_SCALE) * h                          # stroke magnitude [m]
    # By symmetry (z, s) -> (-z, -s), a backward stroke is a forward one applied to -z.
    z_fwd = _forward_flow(z0, r, a_p, k_p, a_m, k_m, sw)
    z_bwd = -_forward_flow(-z0, r, a_p, k_p, a_m, k_m, sw)
    return sw.select(w, z_fwd, z_bwd, W_SCALE)


# --------------------------------------------------------------------------------------------
# prescribed-motion loop simulation
# --------------------------------------------------------------------------------------------


def z_substep(index: Mapping[str, int], parameter_names, switches_of) -> "ExactSubstep":
    """The damper's exact sub-step of z for the fixed-step integrator (``SeatModel.exact_substeps``).

    Eq (2) depends on time only through the relative stroke s = (x - y) (while w keeps its
    sign), so z at a stage state is :func:`z_update` from z at the step's start over the stroke
    increment (x - y) since then. ``index``: the state indices (``q.seatpan_x``, ``damper.y``,
    ``damper.z``), bound here; ``parameter_names`` the model's parameter order;
    ``switches_of(pmap)`` the model's :class:`Switches` for a parameter mapping (the smoothing
    width may be a parameter). ``damper.n`` is structural (2; parameter sets are checked).
    """
    from seattune.model.substep import ExactSubstep

    ix, iy, iz = index["q.seatpan_x"], index["damper.y"], index["damper.z"]
    names = tuple(parameter_names)

    def update(x_start, x, p, dt):
        pmap = {name: p[i] for i, name in enumerate(names)}
        sw = switches_of(pmap)
        pmap["damper.n"] = 2.0
        stroke = (x[ix] - x_start[ix]) - (x[iy] - x_start[iy])
        return z_update(pmap, x_start[iz], stroke / dt, dt, sw)

    return ExactSubstep(iz, "damper.z", update)


def _prescribed_step(p: Mapping[str, Any], x_of_t, xd_of_t, h: float, sw: Switches) -> ca.Function:
    """One fixed step of the damper states under a prescribed relative motion ``x(t)``.

    ``y``: classical RK4. ``z``: :func:`z_update` from the step's start over each stage offset,
    with the stroke taken from the displacements, ``(x(t_i) - x_n) - (y_i - y_n)``, so ``z`` is
    always the exact function of the relative stroke (exact while ``w`` keeps its sign within
    the step); the final ``z`` uses the stroke of the RK4 ``y`` update. ``V``: exact solution of
    eq (6) with ``u`` held. Function ``(state[3], t, u) -> state[3]``.
    """
    state = ca.SX.sym("state", 3)
    t = ca.SX.sym("t")
    u = ca.SX.sym("u")
    y, z, V = state[0], state[1], state[2]
    x_n = x_of_t(t)

    def stage(offset, y_i):
        if offset == 0:
            z_i = z
        else:
            stroke = (x_of_t(t + offset) - x_n) - (y_i - y)
            z_i = z_update(p, z, stroke / offset, offset, sw)
        V_i = voltage_update(p, V, u, offset)
        return damper_ydot(p, x_of_t(t + offset), xd_of_t(t + offset), y_i, z_i, V_i)

    k1 = stage(0.0, y)
    k2 = stage(h / 2, y + h / 2 * k1)
    k3 = stage(h / 2, y + h / 2 * k2)
    k4 = stage(h, y + h * k3)
    y_next = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    z_next = z_update(p, z, ((x_of_t(t + h) - x_n) - (y_next - y)) / h, h, sw)
    V_next = voltage_update(p, V, u, h)
    return ca.Function("damper_step", [state, t, u], [ca.vertcat(y_next, z_next, V_next)],
                       ["state", "t", "u"], ["next"])


def loop_simulation(p: Mapping[str, Any] | None, amplitude_m: float, frequency_hz: float,
                    voltage_v: float, *, dt: float = 1e-4, cycles: int = 3,
                    initial_voltage_v: float | None = None,
                    eps: float = 0.0) -> dict[str, np.ndarray]:
    """Force loop under the prescribed motion ``x(t) = A sin(2 pi f t)`` at constant voltage.

    ``p``: parameter values (a ParameterSet or dict; None for the defaults; missing damper
    keys take their defaults). ``amplitude_m`` A [m], ``frequency_hz`` f [Hz], ``voltage_v``
    [V]: the commanded voltage ``u``, held. ``V(0) = initial_voltage_v`` (default ``u``, so
    ``V`` stays constant; another value gives the lag of eq (6)). Starts from ``y = z = 0``. The
    step is ``cycles/(f*N) <= dt`` with ``N`` the smallest whole number of steps that fits, so
    the run ends exactly after ``cycles`` periods. ``eps``: smoothing of the switches (0 exact).

    Integration: see :func:`_prescribed_step` (RK4 for ``y``, exact stroke-driven
    :func:`z_update` for ``z``, exact ``V``); one SX step Function iterated with ``mapaccum``.

    Returns numpy arrays sampled at the ``N + 1`` step points: ``time_s`` [s], ``x_m`` [m],
    ``v_m_s`` [m/s] (``xd``), ``voltage_v`` [V] (effective ``V``), ``force_n`` [N] (eq (3),
    tension-positive: the seat-pan receives ``-force_n``), and the states ``y_m``, ``z_m`` [m].
    """
    if not amplitude_m >= 0 or not math.isfinite(amplitude_m):
        raise InputError("amplitude_m", f"{amplitude_m!r}: expected a finite amplitude >= 0 m")
    if not frequency_hz > 0 or not math.isfinite(frequency_hz):
        raise InputError("frequency_hz", f"{frequency_hz!r}: expected a finite frequency > 0 Hz")
    if not dt > 0 or not math.isfinite(dt):
        raise InputError("dt", f"{dt!r}: expected a finite step > 0 s")
    if int(cycles) != cycles or cycles < 1:
        raise InputError("cycles", f"{cycles!r}: expected a whole number >= 1")
    values = _resolve(p)
    duration = cycles / frequency_hz
    n_steps = max(1, math.ceil(duration / dt - 1e-9))
    h = duration / n_steps
    omega = 2 * math.pi * frequency_hz
    A = float(amplitude_m)

    def x_of_t(tt):
        return A * ca.sin(omega * tt)

    def xd_of_t(tt):
        return A * omega * ca.cos(omega * tt)

    sw = Switches(eps)
    step = _prescribed_step(values, x_of_t, xd_of_t, h, sw)
    time = np.arange(n_steps + 1) * h
    run = step.mapaccum(n_steps)
    u = float(voltage_v)
    V0 = u if initial_voltage_v is None else float(initial_voltage_v)
    start = np.array([[0.0], [0.0], [V0]])
    states = np.asarray(run(ca.DM(start), ca.DM(time[:-1]).T, u))
    states = np.hstack([start, states])

    xs, xds = ca.SX.sym("x"), ca.SX.sym("xd")
    ys, zs, Vs = ca.SX.sym("y"), ca.SX.sym("z"), ca.SX.sym("V")
    force_fn = ca.Function("damper_force", [xs, xds, ys, zs, Vs],
                           [damper_force(values, xs, xds, ys, zs, Vs)]).map(n_steps + 1)
    x = A * np.sin(omega * time)
    v = A * omega * np.cos(omega * time)
    force = np.asarray(force_fn(x, v, states[0], states[1], states[2])).ravel()
    return {"time_s": time, "x_m": x, "v_m_s": v, "voltage_v": states[2].copy(), "force_n": force,
            "y_m": states[0].copy(), "z_m": states[1].copy()}
