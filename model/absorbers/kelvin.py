"""The passive seat's absorber: a nonlinear Kelvin element between floor and seat-pan.

F = k x + k3 x^3 + c xd (damper convention: the seat-pan receives -F), with x the seat-pan's
slide relative to the floor (forward positive) and xd its rate: a cubic-stiffening spring in
parallel with a linear dashpot, the paper's passive benchmark seat (Section 3). No states, no
input. Its three values are calibrated (``model/calibrated.toml``; the paper gives none).
"""

from __future__ import annotations

from seattune.model.absorbers.base import Absorber, AbsorberTerms, register
from seattune.model.parameters import Parameter

_CAL = "unknown in the paper (its Figure 2 is not available); calibrated to Table A2/A3-A5"

PARAMETERS: tuple[Parameter, ...] = (
    Parameter("seat.kelvin.k", 2.0e4, "N/m", f"Kelvin element linear stiffness; {_CAL}", 0.0, 1e7, calibrated=True),
    Parameter("seat.kelvin.k3", 5.0e6, "N/m^3", f"Kelvin element cubic stiffness; {_CAL}", 0.0, 1e10, calibrated=True),
    Parameter("seat.kelvin.c", 3.0e3, "N*s/m", f"Kelvin element damping; {_CAL}", 0.0, 1e6, calibrated=True),
)


def kelvin_force(p, x, xd):
    """F (N, damper convention) at relative displacement ``x`` (m) and rate ``xd`` (m/s)."""
    return p["seat.kelvin.k"] * x + p["seat.kelvin.k3"] * x ** 3 + p["seat.kelvin.c"] * xd


@register
class KelvinElement(Absorber):
    """The passive seat's absorber: a nonlinear Kelvin element (spring, cubic spring and damper in
    parallel) between seat-pan and rail."""

    name = "kelvin"
    label = "Kelvin absorber"
    summary = "nonlinear Kelvin element: F = k x + k3 x^3 + c xd (the passive seat)"
    parameters = PARAMETERS
    in_rail_force = True

    def terms(self, p, x, xd, state, sw):
        return AbsorberTerms(force=kelvin_force(p, x, xd))
