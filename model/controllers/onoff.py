"""On-off control of the MR damper: the damper's largest voltage once the seat-pan slides.

The usual baseline for MR dampers that the paper cites (Section 1). Here: u = ``damper.u_max``
from the control period in which the seat-pan is first sensed sliding (rearward slide above
``control.start_stroke``, latched), before that 0 V (the paper's controller waits for the slide
in the same way; an energised damper would carry the breakaway element's load, docs/model.md).
So the on-off seat is the MR damper held at its full voltage through the slide and rebound: the
stiffest absorber the damper can be, against which a controller's benefit is measured.

Output channels: ``control_u_v`` only (``commanded_force_n``, ``seatpan_v_desired_m_s`` and
``effective_mass_kg`` are 0: this controller has no force command, profile or mass estimate).
"""

from __future__ import annotations

from seattune.model.controllers.base import Controller, register
from seattune.model.controllers.paper import START_STROKE, sliding_flag


@register
class OnOffController(Controller):
    """On-off baseline: the damper at u_max from the moment the seat-pan is sensed sliding, else 0 V."""

    name = "onoff"
    summary = "u_max once the seat-pan is sensed sliding, else 0 V"
    states = ("active", "u")
    parameters = (START_STROKE,)
    sensed = ("seatpan_rear",)
    outputs = {"control_u_v": "u"}

    def update(self, p, c, sensed, dt_control, sw):
        sliding = sliding_flag(p, c["active"], sensed["seatpan_rear"], sw)
        return {"active": sliding, "u": sliding * p["damper.u_max"]}
