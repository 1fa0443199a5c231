"""Simulating a model over crash pulses and evaluating pulse sets.

    simulator  SimulationOptions, Simulator (compiled once, any parameter set) -> SimulationResult
    batch      evaluate_pulse / evaluate_pulses (criteria and scores, in parallel) -> PulseEvaluation;
               cached_simulator (the process-wide Simulator of a structure, built once)
    reference  a cvodes (BDF) reference integration; plots: the simulate figures

>>> from seattune.simulation import Simulator, evaluate_pulses   # doctest: +SKIP
>>> Simulator.for_seat("passive").run(get_pulse("SN16")).timeseries["upper_neck_fx_n"]  # doctest: +SKIP

``seattune.simulation.simulator`` is the module above (``from seattune.simulation import
simulator`` gives it); the function that returns the process-wide simulator is exported as
``cached_simulator`` (``seattune.simulation.batch.simulator`` is its former name, kept).

Exports (``__all__``): ``PulseEvaluation``, ``SimulationError``, ``SimulationOptions``,
``SimulationResult``, ``Simulator``, ``cached_simulator``, ``evaluate_pulse``, ``evaluate_pulses``.
"""

from __future__ import annotations

from seattune._lazy import lazy_exports

__all__, __getattr__ = lazy_exports(__name__, {
    "SimulationOptions": "simulator",
    "Simulator": "simulator",
    "SimulationResult": "simulator",
    "SimulationError": "simulator",
    "evaluate_pulse": "batch",
    "evaluate_pulses": "batch",
    "PulseEvaluation": "batch",
    "cached_simulator": "batch",
})
