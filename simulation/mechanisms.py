"""The mechanisms the paper describes, measured on a simulated (or any) time series.

Kaya & Himmetoglu 2024 explain their results by two mechanisms (Sections 4.1.1 and 6):

* **Passive seat**: during head-restraint contact the upper-neck shear rises while the recliner
  rotates rearward, and falls once the head bounces back at the recliner's peak rotation.
  :func:`contact_mechanism` measures it: the correlation of the (CFC 600) upper-neck shear with
  the seatback rotation over the contact period, the time of each peak, and the time from the
  recliner's peak rotation to the shear's fall to half its contact peak.
* **Semiactive seat**: the AKPC (7) picks a desired seat-pan acceleration a_i as the recliner
  passes theta_1 .. theta_5; the computed-torque controller (15) tracks the resulting velocity
  profile with the effective mass M_TE (14). :func:`controller_mechanism` measures when each
  theta_i is crossed and what the floor's acceleration is then (a_i only slows the seat-pan
  where the floor accelerates harder than a_i), the fraction of the slide during which the
  profile is held at the floor's velocity (the profile would outrun the floor, see
  ``model/controllers/paper.py``), the tracking error |v_d - v| while sliding, and M_TE against
  the seatback force sensor.

Conventions (``docs/criteria.md``): times in ms from T0 in the results; the slide is the
interval from the first sample with the seat-pan more than ``start_stroke_m`` behind its
initial position to the sample of its largest rearward displacement. Correlations are
Pearson's r (``numpy.corrcoef``); ``None`` where a window has fewer than 3 samples or a
constant signal.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Mapping, Sequence

import numpy as np

from seattune.criteria.filters import cfc_filter
from seattune.criteria.whiplash import CONTACT_THRESHOLD_N, contact_window

SHEAR_CFC = 600
"""Upper-neck shear filter class, as the criteria score it (SAE J211 CFC 600, Euro NCAP)."""

HELD_TOLERANCE_M_S = 1e-3
"""|v_d - v_floor| below which the profile counts as held at the floor's velocity (m/s): the
controller sets v_d to the floor's sensed velocity exactly, so any tolerance above round-off works."""


@dataclass(frozen=True)
class ContactMechanism:
    """Upper-neck shear against recliner rotation during head-restraint contact (times in ms)."""

    contact_start_ms: float | None
    contact_end_ms: float | None
    shear_recliner_r: float | None     # Pearson r of Fx (CFC 600) and seatback rotation in contact
    shear_peak_n: float | None         # the contact period's extreme shear (signed: + forward on the head)
    shear_peak_ms: float | None
    recliner_peak_deg: float | None    # largest seatback rotation in the record
    recliner_peak_ms: float | None
    shear_at_recliner_peak: float | None  # |Fx| at the recliner's peak / |Fx| contact peak
    shear_fall_after_recliner_peak_ms: float | None  # recliner peak to |Fx| < half its contact peak;
    # None where |Fx| is already below half at the recliner's peak (the shear fell before it)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ThetaCrossing:
    """When the recliner first passes theta_i, and the floor's acceleration then."""

    i: int
    theta_deg: float
    a_i_m_s2: float
    crossed_ms: float | None
    floor_accel_m_s2: float | None   # forward positive
    a_i_acts: bool | None            # the floor then accelerates harder than a_i (so a_i slows the seat-pan)


@dataclass(frozen=True)
class ControllerMechanism:
    """How much the semiactive controller gets to act (times in ms)."""

    crossings: tuple[ThetaCrossing, ...]
    slide_start_ms: float | None
    slide_end_ms: float | None
    held_fraction: float | None          # fraction of the slide with v_d held at the floor's velocity
    tracking_error_mean_m_s: float | None  # mean |v_d - v| over the slide
    tracking_error_peak_m_s: float | None
    m_te_min_kg: float | None            # M_TE over the slide
    m_te_median_kg: float | None
    m_te_max_kg: float | None
    seatback_force_median_n: float | None  # the sensor's force over the slide
    m_te_load_r: float | None            # Pearson r of M_TE and the seatback force over the slide

    def as_dict(self) -> dict:
        d = asdict(self)
        d["crossings"] = [asdict(c) for c in self.crossings]
        return d


def _r(x: np.ndarray, y: np.ndarray) -> float | None:
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    return float(np.corrcoef(x, y)[0, 1])


def _ms(t: np.ndarray, i: int | None) -> float | None:
    return None if i is None else float(t[i] * 1e3)


def contact_mechanism(ts: Mapping[str, np.ndarray], dt: float,
                      threshold_n: float = CONTACT_THRESHOLD_N) -> ContactMechanism:
    """Measure the passive-seat mechanism on a time series with ``time_s``, ``hr_force_n``,
    ``upper_neck_fx_n`` and ``seatback_rot_deg`` sampled every ``dt`` seconds."""
    t = np.asarray(ts["time_s"], dtype=float)
    rot = np.asarray(ts["seatback_rot_deg"], dtype=float)
    i_rot = int(np.argmax(rot))
    window = contact_window(t, ts["hr_force_n"], threshold_n)
    if window is None:
        return ContactMechanism(None, None, None, None, None, float(rot[i_rot]), _ms(t, i_rot), None, None)
    first, last = window
    fx = cfc_filter(np.asarray(ts["upper_neck_fx_n"], dtype=float), dt, SHEAR_CFC)
    sl = slice(first, last + 1)
    i_peak = first + int(np.argmax(np.abs(fx[sl])))
    peak = abs(fx[i_peak])
    at_rot = float(abs(fx[i_rot]) / peak) if peak > 0 else None
    fall = None
    if at_rot is not None and at_rot >= 0.5:
        below = np.flatnonzero(np.abs(fx[max(i_rot, i_peak):]) < 0.5 * peak)
        if below.size:
            fall = float((t[max(i_rot, i_peak) + below[0]] - t[i_rot]) * 1e3)
    return ContactMechanism(_ms(t, first), _ms(t, last), _r(fx[sl], rot[sl]), float(fx[i_peak]),
                            _ms(t, i_peak), float(rot[i_rot]), _ms(t, i_rot), at_rot, fall)


def controller_mechanism(ts: Mapping[str, np.ndarray], floor_velocity_m_s: np.ndarray,
                         params: Mapping[str, float]) -> ControllerMechanism:
    """Measure the semiactive controller on a time series of the semiactive seat.

    ``floor_velocity_m_s``: the floor's absolute velocity at each sample (forward positive);
    ``params``: the controller's ``control.theta{i}`` (rad), ``control.a{i}`` (m/s^2) and
    ``control.start_stroke`` (m).
    """
    t = np.asarray(ts["time_s"], dtype=float)
    rot = np.radians(np.asarray(ts["seatback_rot_deg"], dtype=float))
    a_floor = np.asarray(ts["sled_ax_m_s2"], dtype=float)
    crossings = []
    for i in range(1, 6):
        theta, a_i = params[f"control.theta{i}"], params[f"control.a{i}"]
        idx = np.flatnonzero((rot > theta) & (t >= 0))
        k = int(idx[0]) if idx.size else None
        crossings.append(ThetaCrossing(i, float(np.degrees(theta)), float(a_i), _ms(t, k),
                                       None if k is None else float(a_floor[k]),
                                       None if k is None else bool(a_floor[k] > a_i)))
    x = np.asarray(ts["seatpan_x_m"], dtype=float)
    started = np.flatnonzero(x > params["control.start_stroke"])
    if started.size == 0:
        return ControllerMechanism(tuple(crossings), *([None] * 10))
    s0 = int(started[0])
    s1 = s0 + int(np.argmax(x[s0:]))
    sl = slice(s0, s1 + 1)
    v_d = np.asarray(ts["seatpan_v_desired_m_s"], dtype=float)[sl]
    v = np.asarray(ts["seatpan_v_m_s"], dtype=float)[sl]
    held = np.abs(v_d - np.asarray(floor_velocity_m_s, dtype=float)[sl]) < HELD_TOLERANCE_M_S
    err = np.abs(v_d - v)
    m_te = np.asarray(ts["effective_mass_kg"], dtype=float)[sl]
    load = np.asarray(ts["seatback_force_n"], dtype=float)[sl]
    return ControllerMechanism(tuple(crossings), _ms(t, s0), _ms(t, s1), float(held.mean()),
                               float(err.mean()), float(err.max()), float(m_te.min()),
                               float(np.median(m_te)), float(m_te.max()), float(np.median(load)),
                               _r(m_te, load))


def crossing_summary(crossings: Sequence[ThetaCrossing]) -> str:
    """``theta_i@ms(a_floor)`` for each crossed threshold, ``*`` where a_i acts; e.g.
    ``1@66.0(41)* 2@70.1(30)``."""
    parts = [f"{c.i}@{c.crossed_ms:.1f}({c.floor_accel_m_s2:.0f}){'*' if c.a_i_acts else ''}"
             for c in crossings if c.crossed_ms is not None]
    return " ".join(parts) or "none"


CONTROL_KEYS = (*(f"control.theta{i}" for i in range(1, 6)), *(f"control.a{i}" for i in range(1, 6)),
                "control.start_stroke")


@dataclass(frozen=True)
class PulseMechanisms:
    """Both mechanisms on one pulse: the contact mechanism on each seat, the controller's on the
    semiactive seat."""

    pulse: str
    passive: ContactMechanism
    semiactive: ContactMechanism
    controller: ControllerMechanism

    def rows(self) -> list[dict]:
        """Flat rows for a CSV: one per seat, controller fields on the semiactive row."""
        out = []
        for seat, contact in (("passive", self.passive), ("semiactive", self.semiactive)):
            row = {"pulse": self.pulse, "seat": seat, **contact.as_dict()}
            ctrl = self.controller.as_dict() if seat == "semiactive" else {}
            crossings = ctrl.pop("crossings", [])
            row.update({k: ctrl.get(k) for k in ControllerMechanism.__dataclass_fields__ if k != "crossings"})
            row["theta_crossings"] = crossing_summary(self.controller.crossings) if crossings else None
            out.append(row)
        return out


def measure(pulse, *, occupant: str = "m50", passive_params=None, semiactive_params=None) -> PulseMechanisms:
    """Simulate both seats on ``pulse`` (their defaults, or the given parameter values) and
    measure both mechanisms."""
    from seattune.simulation.simulator import Simulator, floor_velocity

    runs = {}
    for seat, values in (("passive", passive_params), ("semiactive", semiactive_params)):
        sim = Simulator.for_seat(seat, occupant=occupant)
        runs[seat] = (sim, sim.run(pulse, values).timeseries, values)
    sim, ts, values = runs["semiactive"]
    pset = sim.parameters(values)
    ctrl = controller_mechanism(ts, floor_velocity(pulse, ts["time_s"]), {k: pset[k] for k in CONTROL_KEYS})
    return PulseMechanisms(pulse.name, contact_mechanism(runs["passive"][1], runs["passive"][1].dt),
                           contact_mechanism(ts, ts.dt), ctrl)
