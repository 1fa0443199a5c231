"""The registry of seats: each kind names its energy absorber under the seat-pan and its default
controller (paper, Section 3: the passive benchmark seat has a Kelvin element; the semiactive
seat replaces it by the MR damper under a controller, everything else the same). Pure data, no
CasADi, so the command line builds its ``--seat`` choices from it cheaply."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SeatKind:
    name: str
    absorber: str                 # "kelvin" (passive element) or "mr_damper" (semiactive)
    default_controller: str | None
    description: str

    @property
    def controlled(self) -> bool:
        """Whether the seat takes a controller (``ModelOptions.controller``; fault scenarios,
        which act on its sensors, controller and damper)."""
        return self.default_controller is not None

    @property
    def has_mr_damper(self) -> bool:
        """Whether the absorber is the MR damper (its parameters, its exact Bouc-Wen update)."""
        return self.absorber == "mr_damper"

    def controller_or_default(self, controller: str | None) -> str | None:
        """``controller``, or the seat's default where it is None (None for an uncontrolled seat)."""
        return self.default_controller if controller is None else controller


SEATS: dict[str, SeatKind] = {
    "passive": SeatKind("passive", "kelvin", None,
                        "the passive benchmark seat: nonlinear Kelvin element under the seat-pan"),
    "semiactive": SeatKind("semiactive", "mr_damper", "paper",
                           "the MR-damper seat under a controller (model/controllers/)"),
}


def seat_kind(name: str) -> SeatKind:
    """The registered seat ``name``; ValueError listing the choices otherwise."""
    if name not in SEATS:
        raise ValueError(f"seat must be one of {tuple(SEATS)}, got {name!r}")
    return SEATS[name]
