"""Exact sub-step updates: states a model element advances exactly over each integration
(sub-)step instead of by the integrator's Runge-Kutta stages (simulation/integrator.py).

An element that has such a state (the MR damper's stiff Bouc-Wen variable z,
:func:`seattune.model.damper.z_substep`) declares an :class:`ExactSubstep` when the model is
built, with the state indices it needs bound then; the model carries them
(``SeatModel.exact_substeps``) and the integrator applies whatever it finds, naming no state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class ExactSubstep:
    """State ``index`` is excluded from the Runge-Kutta stages; at each stage (and at the end of
    the step) it is set to ``update(x_start, x_stage, p, dt)``: its exact value at the stage
    state ``x_stage`` (the other states), ``dt`` after the step's start state ``x_start``;
    ``p`` is the model's parameter vector. ``name``: the state, for messages."""

    index: int
    name: str
    update: Callable
