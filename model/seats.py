"""The registry of seats: each kind names its energy absorber under the seat-pan (a registered
``seattune.model.absorbers`` component) and its default controller (paper, Section 3: the passive
benchmark seat has a Kelvin element; the semiactive seat replaces it by the MR damper under a
controller, everything else the same). Pure data, no CasADi, so the command line builds its
``--seat`` choices from it cheaply; every seat name is checked here (:func:`seat_kind`)."""

from __future__ import annotations

from dataclasses import dataclass

from seattune.errors import InputError


@dataclass(frozen=True)
class SeatKind:
    """A registered seat: its absorber (``seattune.model.absorbers``), its default controller (None:
    uncontrolled) and a description."""

    name: str
    absorber: str                 # a name in seattune.model.absorbers.ABSORBERS
    default_controller: str | None
    description: str
    paper: bool = False
    """One of the paper's two seats: the pair ``evaluate --compare`` compares by default."""

    @property
    def controlled(self) -> bool:
        """Whether the seat takes a controller (``ModelOptions.controller``; fault scenarios,
        which act on its sensors, controller and damper). Its absorber then follows the
        controller's command (``Absorber.commanded``)."""
        return self.default_controller is not None

    def controller_or_default(self, controller: str | None) -> str | None:
        """``controller``, or the seat's default where it is None (None for an uncontrolled seat)."""
        return self.default_controller if controller is None else controller


SEATS: dict[str, SeatKind] = {
    "passive": SeatKind("passive", "kelvin", None,
                        "the passive benchmark seat: nonlinear Kelvin element under the seat-pan", paper=True),
    "semiactive": SeatKind("semiactive", "mr_damper", "paper",
                           "the MR-damper seat under a controller (model/controllers/)", paper=True),
    "viscous": SeatKind("viscous", "viscous", None,
                        "the passive seat with a linear viscous damper instead of the Kelvin element "
                        "(model/absorbers/viscous.py)"),
}

PAPER_SEATS: tuple[str, ...] = tuple(name for name, kind in SEATS.items() if kind.paper)
"""The paper's seats (passive, semiactive), in registry order."""


def seat_kind(name: str, where: str = "seat") -> SeatKind:
    """The registered seat ``name``; an InputError naming ``where`` (the key or option it came
    from), the value and the registered seats otherwise."""
    if name not in SEATS:
        raise InputError(where, f"{name!r} is not a registered seat; a seat must be one of {tuple(SEATS)}")
    return SEATS[name]


def seat_pairs(seats, controller: str | None = None) -> list[tuple[str, str | None]]:
    """(seat, controller) for each of the registered ``seats``: a controlled seat with
    ``controller`` (None: its default), the others with None."""
    return [(s, seat_kind(s).controller_or_default(controller) if seat_kind(s).controlled else None) for s in seats]
