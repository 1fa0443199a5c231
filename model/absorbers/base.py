"""What an energy absorber under the seat-pan is: a small base class and a registry of named
absorbers (plug-ins), beside the controllers (``seattune.model.controllers``).

An absorber acts between the car floor and the seat-pan and sees only their relative motion
(``x``, the seat-pan's slide relative to the floor, forward positive, and its rate ``xd``). A
seat kind (``seattune.model.seats``) names one; the model builder (``seattune.model.system``)
asks it for its parameters, its states (after the seat's own, before the controller's), and,
once, for its :class:`AbsorberTerms`: the force ``F`` in the damper convention (tension
positive: the seat-pan receives ``-F``), the derivatives of its states, the output channels it
sets and the sensed force a controller may read. The builder puts ``-F`` on the seat-pan and
records the work ``F xd`` the absorber takes from the relative motion (``damper_work_j``).

An absorber that takes a controller (``commanded``) follows the voltage command ``control.u`` of
the seat's controller; the others take no input. An absorber with a stiff state may declare an
exact sub-step (:meth:`Absorber.exact_substeps`, ``seattune.model.substep``).

Adding an absorber: one module in this package with an :class:`Absorber` subclass decorated
with :func:`register`, imported in ``__init__``; then a seat kind that names it
(``model/seats.py``) and its test (tests/test_absorbers.py). docs/model.md, "Absorbers".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Mapping

from seattune._registry import Registry
from seattune.model._smooth import Switches
from seattune.model.parameters import Parameter

OUTPUTS: Mapping[str, str] = {
    "damper_force_n": "the absorber's force F (N, damper convention: the seat-pan receives -F)",
    "damper_voltage_v": "the MR damper's effective voltage V (V); 0 for an absorber without one",
}
"""The plant's absorber channels: every model has them; ``damper_force_n`` is always F, the
others are 0 where the absorber does not set them."""


@dataclass(frozen=True)
class AbsorberTerms:
    """What an absorber contributes to the model, symbolic (CasADi) or numeric alike.

    force: F (N), tension positive (damper convention): the seat-pan receives -F.
    rates: the derivative of each of the absorber's states, by full state name.
    internal_rate: the relative rate the model's ``rhs`` returns as ``w`` (m/s; the MR damper's
        xd - ydot, which drives its Bouc-Wen variable z); 0 where the absorber has none.
    outputs: values of the channels of :data:`OUTPUTS` other than ``damper_force_n``.
    """

    force: Any
    rates: Mapping[str, Any] = field(default_factory=dict)
    internal_rate: Any = 0
    outputs: Mapping[str, Any] = field(default_factory=dict)


class Absorber:
    """Base class of the absorbers under the seat-pan (subclass, then :func:`register`).

    name: registry key (a seat kind's ``absorber``).
    summary: one line for reports.
    label: its name in figure legends ("MR damper").
    parameters: declarations (unit, range, source).
    states: full state names (``<component>.<symbol>``), all 0 at T0.
    commanded: True where the absorber follows a controller's voltage command ``control.u``
        (a seat with a controller needs such an absorber; a seat without one, one without).
    in_rail_force: where the builder sums -F: True with the breakaway element and the end stop
        into the rail's force on the seat-pan, False as a generalized force of its own after the
        seat's elements. The two are equal in exact arithmetic; the choice keeps the passive
        (Kelvin) and semiactive (MR damper) models floating-point identical to the model written
        before absorbers were components (tests/test_reference_criteria.py).
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    label: ClassVar[str] = ""
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    states: ClassVar[tuple[str, ...]] = ()
    commanded: ClassVar[bool] = False
    in_rail_force: ClassVar[bool] = True

    def terms(self, p: Mapping, x, xd, state: Callable[[str], Any], sw: Switches) -> AbsorberTerms:
        """The absorber at relative displacement ``x`` (m) and rate ``xd`` (m/s): ``p`` the
        parameters by full name, ``state(name)`` the value of one of its states (and, where
        ``commanded``, of ``control.u``), ``sw`` the model's switches."""
        raise NotImplementedError

    def exact_substeps(self, index: Mapping[str, int], parameter_names, switches_of) -> tuple:
        """The exact sub-step updates of its stiff states (``seattune.model.substep``); none by
        default. ``index``: the model's state indices; ``switches_of(pmap)``: its switches."""
        return ()

    def check_values(self, values: Mapping[str, float]) -> None:
        """Refuse parameter values the absorber's model is not derived for (none by default)."""

    @classmethod
    def check(cls) -> None:
        """Raise ValueError where the declaration breaks the contract above."""
        where = f"absorber {cls.__name__}"
        if not cls.name or not cls.name.isidentifier():
            raise ValueError(f"{where}: name {cls.name!r} must be an identifier")
        if not cls.label or not cls.summary:
            raise ValueError(f"{where}: label and summary must be given")
        if len(set(cls.states)) != len(cls.states) or any("." not in s for s in cls.states):
            raise ValueError(f"{where}: states {cls.states} must be unique full names (component.symbol)")
        clash = [s for s in cls.states if s.startswith(("q.", "qd.", "control.", "energy."))]
        if clash:
            raise ValueError(f"{where}: states {clash} are named like the coordinates, controller or energy states")


ABSORBERS: Registry[Absorber] = Registry("absorber")
"""The registry: name -> absorber class."""

register = ABSORBERS.register
"""Class decorator adding an absorber to :data:`ABSORBERS` (its declaration checked)."""


def get_absorber(name: str, where: str = "absorber") -> Absorber:
    """The registered absorber ``name``, or an InputError naming the choices."""
    return ABSORBERS.instance(name, where)
