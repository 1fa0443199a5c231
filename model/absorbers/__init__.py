"""Energy absorbers under the seat-pan: the base class and registry (``base``) and the registered
absorbers, one module each: ``kelvin`` (the passive seat's nonlinear Kelvin element),
``mr_damper`` (the semiactive seat's MR damper, under a controller) and ``viscous`` (a linear
viscous damper). A seat kind (``seattune.model.seats``) names its absorber."""

from seattune.model.absorbers.base import ABSORBERS, OUTPUTS, Absorber, AbsorberTerms, get_absorber, register
from seattune.model.absorbers import kelvin, mr_damper, viscous  # noqa: F401  (they register)

__all__ = ["ABSORBERS", "OUTPUTS", "Absorber", "AbsorberTerms", "get_absorber", "register"]
