"""Skyhook control of the MR damper (clipped-optimal: Karnopp's skyhook damper, the usual
semiactive baseline the paper cites, Section 1), mapped to voltage by the paper's rule (16).

The damper is asked for the force of a damper between the seat-pan and a fixed point in inertial
space: F_sky = c_sky x v (damper convention, the force on the seat-pan is -F_sky, so it opposes
the seat-pan's absolute velocity v). A damper between floor and seat-pan can only give a force
that opposes the relative velocity v - v_floor, so F_sky is kept where v and v - v_floor have the
same sign and is 0 elsewhere (the clipping of what a passive damper can give; its magnitude is
limited by the voltage saturation of (16)). The voltage is rule (16) with K_MR (Table 4):
u = clip(K_MR (F_c - F_MR) sgn(F_MR), u_min, u_max). As every controller here, 0 V until the
seat-pan is sensed sliding (``control.start_stroke``; docs/model.md says why).

Expected behaviour in a rear impact: while the seat-pan slides rearward relative to the floor
but still moves forward in inertial space (v > 0 > v - v_floor), skyhook asks for no force, so
the damper runs at 0 V; it acts where the seat-pan's absolute velocity is rearward, or in rebound.

Output channels: ``control_u_v`` and ``commanded_force_n`` (the clipped F_sky);
``seatpan_v_desired_m_s`` and ``effective_mass_kg`` are 0.
"""

from __future__ import annotations

from seattune.model.controllers.base import Controller, register
from seattune.model.controllers.paper import K_MR, START_STROKE, damper_voltage, sliding_flag
from seattune.model.parameters import Parameter

C_SKY = Parameter(
    "control.c_sky", 2000.0, "N*s/m",
    "skyhook damping (choice): the lumped seat and occupant mass M_T = 90 kg (Table 3) then relaxes its "
    "absolute velocity with time constant M_T / c_sky = 45 ms, about the slide's duration, and at the "
    "16 km/h pulses' 4.4 m/s the force asked, 8.9 kN, is about M_T g_lim (Table 2's largest acceleration); "
    "range: 0 (damper off) to ten times that", 0.0, 2.0e4)


@register
class SkyhookController(Controller):
    """Clipped skyhook baseline: the force c_sky times the seat-pan's absolute velocity where the
    damper can give it, the voltage by the paper's rule (16)."""

    name = "skyhook"
    summary = "clipped skyhook damping c_sky x absolute seat-pan velocity, voltage by rule (16)"
    states = ("active", "u", "F_c")
    parameters = (START_STROKE, K_MR, C_SKY)
    sensed = ("seatpan_rear", "v", "v_floor", "F_mr")
    outputs = {"commanded_force_n": "F_c", "control_u_v": "u"}

    def update(self, p, c, sensed, dt_control, sw):
        sliding = sliding_flag(p, c["active"], sensed["seatpan_rear"], sw)
        v, v_rel = sensed["v"], sensed["v"] - sensed["v_floor"]
        feasible = sw.step(v * v_rel, 1e-2)  # same sign: the damper can give the force (scale: m^2/s^2)
        F_c = feasible * p["control.c_sky"] * v
        u = sliding * damper_voltage(p, F_c, sensed["F_mr"], sw)
        return {"active": sliding, "u": u, "F_c": F_c}
