"""The seat-occupant-damper model, declared once in CasADi and frozen (docs/model.md).

    system       ModelOptions, build_model -> SeatModel (states, parameters, outputs, functions)
    parameters   Parameter, ParameterSet, read_parameter_values (every parameter with unit, range, source)
    controllers  Controller base class and registry: paper, onoff, skyhook
    absorbers    Absorber base class and registry: kelvin, mr_damper, viscous
    seats        SEATS: each seat kind names its absorber and default controller
    occupant, seat, damper   the components' declarations

>>> from seattune.model import build_model, ModelOptions        # doctest: +SKIP
>>> model = build_model(ModelOptions(seat="semiactive", controller="paper"))  # doctest: +SKIP

Exports (``__all__``): ``ABSORBERS``, ``Absorber``, ``CALIBRATED_FILE``, ``CONTROLLERS``,
``Controller``, ``ModelOptions``, ``Parameter``, ``ParameterSet``, ``SEATS``, ``SeatModel``,
``build_model``, ``declared_parameters``, ``get_absorber``, ``get_controller``,
``model_parameters``, ``read_parameter_values``, ``seat_kind``.
"""

from __future__ import annotations

from seattune._lazy import lazy_exports

__all__, __getattr__ = lazy_exports(__name__, {
    "ModelOptions": "system",
    "SeatModel": "system",
    "build_model": "system",
    "model_parameters": "system",
    "declared_parameters": "system",
    "CALIBRATED_FILE": "system",
    "Parameter": "parameters",
    "ParameterSet": "parameters",
    "read_parameter_values": "parameters",
    "Controller": "controllers",
    "CONTROLLERS": "controllers",
    "get_controller": "controllers",
    "Absorber": "absorbers",
    "ABSORBERS": "absorbers",
    "get_absorber": "absorbers",
    "SEATS": "seats",
    "seat_kind": "seats",
})
