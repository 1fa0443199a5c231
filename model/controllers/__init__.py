"""Controllers of the semiactive seat: the base class and registry (``base``) and the
registered controllers, one module each: ``paper`` (the paper's AKPC + CTC + damper controller,
the default), ``onoff`` and ``skyhook`` (the usual MR-damper baselines the paper cites)."""

from seattune.model.controllers.base import (CONTROLLERS, SENSED, STANDARD_OUTPUTS, Controller,
                                             get_controller, register)
from seattune.model.controllers import onoff, paper, skyhook  # noqa: F401  (they register)

DEFAULT_CONTROLLER = "paper"

DEFAULT_CONTROL_PERIOD_S = 1.0e-4
"""The controller's sample period (s), 10 kHz: the simulation's, the fault scenarios' and the
exported C's default. The paper gives no rate. At 1 ms the paper's controller chatters sample by
sample (0 to 9 V and back), its results are not converged in the period (SN16 NIC 9.35 at 1 ms,
11.67 at 0.1 ms) and the objective jumps in whole samples along any gain; at 0.1 ms the criteria
are within 0.5 % of those at 0.025 ms (docs/model.md, "Where the exact objective's roughness
comes from"), so 0.1 ms stands for the paper's continuous-time controller. An MR-damper current
driver at 10 kHz is ordinary hardware; the damper's own 10 ms lag (damper.tau) is 100 periods."""

__all__ = ["CONTROLLERS", "SENSED", "STANDARD_OUTPUTS", "Controller", "DEFAULT_CONTROLLER", "DEFAULT_CONTROL_PERIOD_S",
           "get_controller",
           "register"]
