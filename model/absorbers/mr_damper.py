"""The semiactive seat's absorber: the MR damper (modified Bouc-Wen, eqs (1)-(6) and Table 1;
the equations, their conventions and the exact z update are in ``seattune.model.damper``).

States ``damper.y`` (internal displacement), ``damper.z`` (hysteretic variable, advanced exactly
over each step in the relative stroke: :func:`seattune.model.damper.z_substep`) and ``damper.V``
(effective voltage, following the controller's command ``control.u`` with the lag of eq (6)).
The Bouc-Wen exponent ``damper.n`` is structural: the exact z update is derived for n = 2 (a
symbolic exponent would also put log(|z|) = -inf into the derivatives at z = 0).
"""

from __future__ import annotations

from seattune.errors import InputError
from seattune.model import damper
from seattune.model.absorbers.base import Absorber, AbsorberTerms, register


@register
class MRDamper(Absorber):
    """The semiactive seat's absorber: the MR damper, modified Bouc-Wen (paper eqs (3)-(6), Table 1),
    its voltage commanded by the seat's controller."""

    name = "mr_damper"
    label = "MR damper"
    summary = "MR damper, modified Bouc-Wen (Spencer et al. 1997; paper Table 1), voltage from a controller"
    parameters = damper.PARAMETERS
    states = damper.STATES
    commanded = True
    in_rail_force = False

    def terms(self, p, x, xd, state, sw):
        p = {**p, "damper.n": 2.0}
        y, z, V = state("damper.y"), state("damper.z"), state("damper.V")
        ydot = damper.damper_ydot(p, x, xd, y, z, V)
        F = damper.damper_force(p, x, xd, y, z, V)
        w = xd - ydot
        rates = {"damper.y": ydot, "damper.z": damper.damper_zdot(p, w, z, sw),
                 "damper.V": damper.voltage_rate(p, V, state("control.u"))}
        return AbsorberTerms(force=F, rates=rates, internal_rate=w, outputs={"damper_voltage_v": V})

    def exact_substeps(self, index, parameter_names, switches_of):
        return (damper.z_substep(index, parameter_names, switches_of),)

    def check_values(self, values):
        if values["damper.n"] != 2.0:
            raise InputError("damper.n", f"{values['damper.n']!r}: expected 2 (the exact Bouc-Wen update is derived "
                                         "for n = 2)")
