"""Each whiplash criterion defined once, over the array backend of :mod:`.backend`.

:func:`evaluate` with :data:`~seattune.criteria.backend.EXACT` gives the criteria of
:func:`seattune.criteria.compute_criteria`; with :class:`~seattune.criteria.backend.Smooth` the
smooth criteria of the gradient path (``seattune.optimize.smooth_objective``). Units are those
of the paper's Table 5 (Kaya & Himmetoglu 2024, Section 5.2): NIC m^2/s^2, Nkm -, vr m/s,
forces N, moments N*m, T1a g, HrCt ms, NDI degrees, seat displacements cm, rotation degrees.

Sources of each definition (and every choice they leave open: ``docs/criteria.md`` section 3):

* NIC: UNECE GTR 7 (BioRID, Phase 2) and Euro NCAP CP 005 (formerly TB 021 section 3.2):
  NIC(t) = 0.2 a_rel + v_rel^2, a_rel = a_T1 - a_head, v_rel its integral from T0.
* Nkm: Schmitt et al. 2002 (Euro NCAP CP 005 section 3.2.7): |Fx|/845 N + |My|/Mint,
  Mint 88.1 N*m in flexion, 47.5 N*m in extension, the maximum over the four quadrants.
* Fsh_pos, Fsh_neg, Ftn, MyU (upper neck), FshL, MyL (lower neck), T1a, vr: Euro NCAP whiplash
  protocol peaks (the paper's Table 5); NDI: the paper's eq. (17); seat travel and rotation:
  the paper's Figures and Table A2. Signs: SAE J211 (``docs/criteria.md`` section 1).
* Filters: SAE J211-1 Appendix C, CFC 60 for the head and T1 accelerations and the head
  velocity, CFC 600 for the neck loads (:data:`FILTER_CLASS`); the other channels as given.

Each definition also carries its smoothing scale (the magnitude at which smoothing may be
noticed; the smooth maximum's temperature is ``eps`` times it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

G = 9.80665  # standard gravity, m/s^2 (T1a in g)
CFC_ACCEL = 60   # head, T1 accelerations and head velocity
CFC_NECK = 600   # neck forces and moments
#: Nkm intercepts (Schmitt et al. 2002): shear both directions; flexion; extension.
NKM_FINT_N = 845.0
NKM_MINT_FLEXION_NM = 88.1
NKM_MINT_EXTENSION_NM = 47.5

FILTER_CLASS: dict[str, int] = {
    "head_ax_m_s2": CFC_ACCEL, "t1_ax_m_s2": CFC_ACCEL, "head_vx_rel_m_s": CFC_ACCEL,
    "upper_neck_fx_n": CFC_NECK, "upper_neck_fz_n": CFC_NECK, "upper_neck_my_nm": CFC_NECK,
    "lower_neck_fx_n": CFC_NECK, "lower_neck_my_nm": CFC_NECK,
}
"""The CFC of each filtered channel (SAE J211-1); channels not named are used as given."""


@dataclass(frozen=True)
class Inputs:
    """What a definition reads: ``signal(name)`` (the channel, filtered per :data:`FILTER_CLASS`;
    KeyError when absent), ``window(name)`` (the criterion's sample slice, from T0), ``i0`` (the
    T0 sample), ``n`` (the samples), ``dt`` (s), ``hrct_ms`` (HrCt, from the contact window) and ``names`` (the
    channels present)."""

    signal: Callable[[str], object]
    window: Callable[[str], slice]
    i0: int
    n: int
    dt: float
    hrct_ms: float
    names: frozenset


def nkm_series(b, fx, my):
    """Nkm(t) = |Fx|/Fint + |My|/Mint(sign My), one sample at a time (Schmitt et al. 2002):
    the maximum over the four quadrants, since Fint is the same for both shear directions."""
    return b.abs(fx, 5.0) / NKM_FINT_N + b.maximum(my / NKM_MINT_FLEXION_NM, -my / NKM_MINT_EXTENSION_NM, 0.01)


def _nic(b, s: Inputs, name: str):
    """max of NIC(t) = 0.2 a_rel + v_rel^2 over its window (m^2/s^2); v_rel(T0) = 0."""
    a_rel = b.window(s.signal("t1_ax_m_s2") - s.signal("head_ax_m_s2"), slice(s.i0, s.n))
    nic = 0.2 * a_rel + b.cumtrapz(a_rel, s.dt) ** 2
    w = s.window(name)
    return b.max(b.window(nic, slice(w.start - s.i0, w.stop - s.i0)), 1.0)


def _nkm(b, s: Inputs, name: str):
    """max of :func:`nkm_series` of the upper-neck Fx, My over its window (-)."""
    w = s.window(name)
    return b.max(nkm_series(b, b.window(s.signal("upper_neck_fx_n"), w), b.window(s.signal("upper_neck_my_nm"), w)),
                 0.01)


def _peak(channel: str, scale: float, *, negate: bool = False, abs_scale: float | None = None,
          clamp: bool = False, per: float = 1.0):
    """The peak over the criterion's window of the channel (``negate``: of its negative;
    ``abs_scale``: of its magnitude, smoothed at that scale), divided by ``per``; ``clamp``: >= 0."""
    def peak(b, s: Inputs, name: str):
        x = b.window(s.signal(channel), s.window(name))
        x = -x if negate else b.abs(x, abs_scale) if abs_scale is not None else x
        v = b.max(x, scale * per) / per if per != 1.0 else b.max(x, scale)
        return b.nonneg(v) if clamp else v
    return peak


def _record_max(channels: tuple[str, ...], scale: float, *, factor: float = 1.0, clamp: bool = False):
    """The maximum of ``factor * sum(channels)`` from T0 to the end of the record (``factor``
    -1: the magnitude of the minimum)."""
    def record_max(b, s: Inputs, name: str):
        total = 0
        for ch in channels:
            total = total + b.window(s.signal(ch), slice(s.i0, s.n))
        v = b.max(-total if factor == -1.0 else factor * total, scale)
        return b.nonneg(v) if clamp else v
    return record_max


@dataclass(frozen=True)
class Definition:
    """One criterion: its unit, the channels it reads, its smoothing scale,
    ``compute(backend, inputs, name)`` and what it is (``description``, the text of its field in
    :class:`~seattune.criteria.whiplash.Criteria`). The criteria's keys, the fields of that record,
    their CSV columns and units everywhere else are derived from these definitions."""

    name: str
    unit: str
    channels: tuple[str, ...]
    scale: float
    compute: Callable
    description: str


_NDI = ("theta_oc_c1_deg", "theta_c7_t1_deg")
_UFX, _UFZ, _UMY = "upper_neck_fx_n", "upper_neck_fz_n", "upper_neck_my_nm"
DEFINITIONS: dict[str, Definition] = {d.name: d for d in (
    Definition("NIC", "m^2/s^2", ("t1_ax_m_s2", "head_ax_m_s2"), 1.0, _nic,
               "max of 0.2*a_rel + v_rel^2"),
    Definition("Nkm", "-", (_UFX, _UMY), 0.01, _nkm,
               "max over time and the four shear/moment quadrants"),
    Definition("vr", "m/s", ("head_vx_rel_m_s",), 0.05, _peak("head_vx_rel_m_s", 0.05),
               "the rebound peak of the head's forward velocity relative to the sled"),
    Definition("Fsh_pos", "N", (_UFX,), 5.0, _peak(_UFX, 5.0, clamp=True),
               "largest positive upper-neck shear (>= 0)"),
    Definition("Fsh_neg", "N", (_UFX,), 5.0, _peak(_UFX, 5.0, negate=True, clamp=True),
               "magnitude of the largest negative upper-neck shear (>= 0)"),
    Definition("Ftn", "N", (_UFZ,), 10.0, _peak(_UFZ, 10.0, clamp=True),
               "largest upper-neck tension (>= 0)"),
    Definition("MyU", "N*m", (_UMY,), 0.5, _peak(_UMY, 0.5, abs_scale=0.5),
               "largest |upper-neck moment|"),
    Definition("FshL", "N", ("lower_neck_fx_n",), 5.0, _peak("lower_neck_fx_n", 5.0, abs_scale=5.0),
               "largest |lower-neck shear|"),
    Definition("MyL", "N*m", ("lower_neck_my_nm",), 0.5, _peak("lower_neck_my_nm", 0.5, abs_scale=0.5),
               "largest |lower-neck moment|"),
    Definition("T1a", "g", ("t1_ax_m_s2",), 0.2, _peak("t1_ax_m_s2", 0.2, abs_scale=2.0, per=G),
               "largest |T1 x-acceleration|"),
    Definition("HrCt", "ms", ("hr_force_n",), 1.0, lambda b, s, name: s.hrct_ms,
               "time from T0 to first head-restraint contact (``inf`` when there is no contact in the record)"),
    Definition("NDI_neg", "deg", _NDI, 0.2, _record_max(_NDI, 0.2, factor=-1.0, clamp=True),
               "protraction: magnitude of the most negative NDI = theta_OC/C1 + theta_C7/T1 (>= 0)"),
    Definition("NDI_pos", "deg", _NDI, 0.2, _record_max(_NDI, 0.2, clamp=True),
               "retraction: largest NDI = theta_OC/C1 + theta_C7/T1 (>= 0)"),
    Definition("xsp_max_cm", "cm", ("seatpan_x_m",), 0.1, _record_max(("seatpan_x_m",), 0.1, factor=100.0),
               "largest rearward seat-pan displacement"),
    Definition("xsb_max_cm", "cm", ("seatback_top_x_m",), 0.1, _record_max(("seatback_top_x_m",), 0.1, factor=100.0),
               "largest rearward seatback-top displacement"),
    Definition("seatback_rot_max_deg", "deg", ("seatback_rot_deg",), 0.2, _record_max(("seatback_rot_deg",), 0.2),
               "largest rearward seatback rotation"),
)}
"""Every criterion, in the order of :data:`seattune.criteria.whiplash.CRITERIA_KEYS`. NIC, Nkm,
the neck loads, T1a and vr are taken over their evaluation windows; NDI and the seat over the
record from T0. HrCt (time to head-restraint contact) is read from the contact window: the
smooth side holds it at the exact run's value (it moves in steps of one sample, no gradient)."""

SCALES: dict[str, float] = {name: d.scale for name, d in DEFINITIONS.items()}


def evaluate(b, inputs: Inputs, names=None) -> dict:
    """Criterion name -> value with backend ``b`` (``names``: these only, default all); a
    criterion whose channels are not all present is ``None``."""
    out = {}
    for name in DEFINITIONS if names is None else names:
        d = DEFINITIONS[name]
        out[name] = d.compute(b, inputs, name) if set(d.channels) <= inputs.names else None
    return out


def filtered_signals(channels: Mapping[str, object], filt: Callable[[str, object, int], object]):
    """``signal(name)`` for :class:`Inputs`: each channel of :data:`FILTER_CLASS` filtered once
    (in that table's order, so a bad sample rate names the first channel it fails on) by
    ``filt(name, x, cfc)``, the others as given."""
    done = {name: filt(name, channels[name], cfc) for name, cfc in FILTER_CLASS.items() if name in channels}
    return lambda name: done[name] if name in done else channels[name]
