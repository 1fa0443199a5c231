"""What a controller of the semiactive seat is: a small base class, the signals the seat
senses for it, and a registry of named controllers (plug-ins).

A controller is handed to the model (``ModelOptions(controller=NAME)``); the model builder asks
it for its states, parameters, the sensed signals it reads and its output channels, and calls its
:meth:`Controller.update` once per control period (zero-order hold in between). The damper reads
one state of every controller: ``u``, the voltage command (V). The controller's states live in
the model's state vector as ``control.<name>`` (they change only at control instants).

Sensed signals (:data:`SENSED`) are what the seat provides; a controller reads them by name and
sees nothing else of the plant. Output channels: a controller maps channel names to its states
(:attr:`Controller.outputs`). The standard channels (:data:`STANDARD_OUTPUTS`) are in every
model's time series; the ones a controller does not provide are 0 there (as for the passive
seat, which has no controller). Other channel names are appended after the standard ones.

Adding a controller: one module in this package with a :class:`Controller` subclass decorated
with :func:`register`, imported in ``__init__``; its tests beside the others.
"""

from __future__ import annotations

from typing import ClassVar, Mapping

from seattune._registry import Registry
from seattune.model._smooth import Switches
from seattune.model.parameters import Parameter

SENSED: Mapping[str, str] = {
    "theta_r": "recliner (seatback) rotation from its design angle (rad, rearward positive)",
    "theta_r_rate": "its rate (rad/s)",
    "seatpan_rear": "rearward seat-pan displacement relative to the floor (m, positive rearward)",
    "v": "absolute (inertial) seat-pan velocity (m/s, forward positive)",
    "v_floor": "absolute floor velocity (m/s; the vehicle's acceleration integrated)",
    "a": "absolute seat-pan acceleration (m/s^2, forward positive)",
    "a_floor": "floor acceleration (m/s^2)",
    "seatback_force": "seatback force sensor: the torso's normal force on the upper half of the seatback (N)",
    "F_mr": "MR damper force, damper convention: the force on the seat-pan is -F_mr (N)",
}
"""The signals the semiactive seat senses, by name (what a controller may read)."""

STANDARD_OUTPUTS: Mapping[str, str] = {
    "commanded_force_n": "damper force asked of the damper controller (N, damper convention)",
    "control_u_v": "voltage command u (V)",
    "seatpan_v_desired_m_s": "desired absolute seat-pan velocity (m/s)",
    "effective_mass_kg": "estimated effective mass M_TE (kg)",
}
"""Controller channels every model's time series has, in this order (0 where not provided)."""


class Controller:
    """Base class of the semiactive seat's controllers (subclass, then :func:`register`).

    name: registry key (``--controller NAME``, ``[study] controller``).
    summary: one line for ``--help`` and reports.
    states: short state names (``u``, the voltage command in V, is required); all start at 0.
    parameters: declarations (unit, range, source), named ``control.*``.
    sensed: the names of :data:`SENSED` that :meth:`update` reads.
    outputs: output channel -> state short name.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    states: ClassVar[tuple[str, ...]] = ("u",)
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    sensed: ClassVar[tuple[str, ...]] = ()
    outputs: ClassVar[Mapping[str, str]] = {"control_u_v": "u"}

    def update(self, p: Mapping, c: Mapping, sensed: Mapping, dt_control, sw: Switches) -> dict:
        """One control period: the new value of every state from the old ones (``c``, by short
        name), the parameters ``p`` (by full name; the damper's are there too), the sensed
        signals and the control period (s). Symbolic (CasADi) or numeric alike."""
        raise NotImplementedError

    @classmethod
    def check(cls) -> None:
        """Raise ValueError where the declaration breaks the contract above."""
        where = f"controller {cls.__name__}"
        if not cls.name or not cls.name.isidentifier():
            raise ValueError(f"{where}: name {cls.name!r} must be an identifier")
        if "u" not in cls.states or len(set(cls.states)) != len(cls.states):
            raise ValueError(f"{where}: states {cls.states} must be unique and include 'u'")
        unknown = [s for s in cls.sensed if s not in SENSED]
        if unknown:
            raise ValueError(f"{where}: sensed {unknown} not in {list(SENSED)}")
        bad = [p.name for p in cls.parameters if not p.name.startswith("control.")]
        if bad:
            raise ValueError(f"{where}: parameters {bad} must be named control.*")
        missing = [s for s in cls.outputs.values() if s not in cls.states]
        if missing:
            raise ValueError(f"{where}: outputs read undeclared states {missing}")


CONTROLLERS: Registry[Controller] = Registry("controller")
"""The registry: name -> controller class."""

register = CONTROLLERS.register
"""Class decorator adding a controller to :data:`CONTROLLERS` (its declaration checked)."""


def get_controller(name: str, where: str = "controller") -> Controller:
    """The registered controller ``name``, or an InputError naming the choices."""
    return CONTROLLERS.instance(name, where)
