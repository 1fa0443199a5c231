"""Euro NCAP whiplash criteria (and NDI, seat travel) from a :class:`TimeSeries`.

Every definition and every choice the sources leave open is written down here and in
``docs/criteria.md``. Units are those of the paper's Table 5: NIC m^2/s^2, Nkm -, vr m/s,
forces N, moments N*m, T1a g, HrCt ms, NDI degrees, seat displacements cm, rotation degrees.

Filters (SAE J211-1, :func:`seattune.criteria.filters.cfc_filter`): head and T1
x-accelerations CFC 60; head velocity relative to the sled CFC 60; upper- and lower-neck
forces and moments CFC 600. Not filtered: the head-restraint force (contact detection only),
the NDI angles and the seat displacements and rotation (kinematic channels, used as given).
All windows are taken on the record's own time axis (the filters keep it); samples before
T0 = 0 are never used.

Head-restraint contact: ``hr_force_n > contact_threshold_n`` (default 1 N). T-HRC(start) is the
first sample in contact at or after T0 (HrCt). The head may touch the restraint briefly and
separate before it loads it; T-HRC(end) is the last sample of the contact period that holds the
largest head-restraint force (the head leaving the restraint after its maximum compression, the
last of the paper's Figure 15-16 instants). Times are resolved to one sample period.

Evaluation windows (``windows``, per criterion; the protocol file may set them, see
``docs/criteria.md``): ``t_hrc_end`` from T0 to T-HRC(end) (UNECE GTR 7 / Euro NCAP: "from
T=0 (start of test) until T-HRC(end)" for NIC; Euro NCAP CP 005 for Nkm; the same window for the
other neck loads and T1 is our documented choice), ``record`` from T0 to the end of the record,
``rebound`` (vr) from T-HRC(start) to the first maximum of the head's forward velocity relative
to the sled after T-HRC(end) (the rebound peak; a record that ends before it is reached warns).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, make_dataclass
from typing import Mapping

import numpy as np

from seattune.criteria import definitions as D
from seattune.criteria.backend import EXACT
from seattune.criteria.definitions import G  # noqa: F401 (re-exported: T1a in g)
from seattune.criteria.filters import cfc_filter
from seattune.criteria.schema import REQUIRED_CHANNELS, TimeSeries
from seattune.errors import InputError

CONTACT_THRESHOLD_N = 1.0

REBOUND_DROP_M_S = 0.02
"""The rebound peak is the first running maximum of the head's forward velocity after T-HRC(end)
that the velocity then falls below by this much (m/s): a true maximum, not filter ripple."""

WINDOW_KINDS = ("t_hrc_end", "record", "rebound")
EURO_NCAP_WINDOWS: dict[str, str] = {
    "NIC": "t_hrc_end", "Nkm": "t_hrc_end", "Fsh_pos": "t_hrc_end", "Fsh_neg": "t_hrc_end",
    "Ftn": "t_hrc_end", "MyU": "t_hrc_end", "FshL": "t_hrc_end", "MyL": "t_hrc_end",
    "T1a": "t_hrc_end", "vr": "rebound",
}
"""Default evaluation window of each windowed criterion (module docstring, docs/criteria.md)."""

WINDOW_CHOICES = ("protocol", "record")
OUR_WINDOW_CRITERIA = ("Fsh_pos", "Fsh_neg", "Ftn", "MyU", "FshL", "MyL", "T1a")
"""The criteria whose T-HRC(end) window is our choice (no text in reach gives theirs; NIC's and
Nkm's is the text's, vr's the rebound): ``record`` evaluates these over the whole record."""


def chosen_windows(choice: str, windows: Mapping[str, str] | None = None) -> dict[str, str]:
    """The evaluation windows for ``choice`` (``--windows``): ``protocol``, the protocol's
    ``windows`` (default :data:`EURO_NCAP_WINDOWS`), or ``record``, those with
    :data:`OUR_WINDOW_CRITERIA` over the whole record (docs/criteria.md measures the difference)."""
    out = dict(EURO_NCAP_WINDOWS if windows is None else windows)
    if choice == "record":
        out.update({k: "record" for k in OUR_WINDOW_CRITERIA})
    elif choice != "protocol":
        raise InputError("--windows", f"{choice!r}: expected one of {', '.join(WINDOW_CHOICES)}")
    return out

CRITERIA_KEYS: tuple[str, ...] = tuple(D.DEFINITIONS)
"""Every criterion's key, in the order of :data:`~seattune.criteria.definitions.DEFINITIONS`."""

_UNIT_SUFFIX = {"m^2/s^2": "m2_s2", "m/s": "m_s", "N": "n", "N*m": "nm", "g": "g", "ms": "ms", "deg": "deg",
                "cm": "cm", "-": ""}


def csv_column(key: str) -> str:
    """The CSV column of criterion ``key``: the name with its unit (``NIC_m2_s2``, ``Fsh_pos_n``,
    ``MyU_nm``, ``T1a_g``; ``Nkm`` is dimensionless; names that carry a unit already are kept),
    as the project's CSV columns do (``time_s``, ``upper_neck_fx_n``)."""
    suffix = _UNIT_SUFFIX[D.DEFINITIONS[key].unit]
    return key if not suffix or key.endswith("_" + suffix) else f"{key}_{suffix}"


CRITERIA_COLUMNS: dict[str, str] = {k: csv_column(k) for k in CRITERIA_KEYS}
"""Criterion -> its CSV column (``seattune evaluate``); :func:`criteria_from_row` reads either."""
SCORE_COLUMN = "score_points"
"""The CSV column of a pulse's Euro NCAP points (``score`` before units were added)."""


def criteria_from_row(row: Mapping[str, str]) -> dict[str, float | None]:
    """The criteria of one ``seattune evaluate`` CSV row (a ``csv.DictReader`` row) by criterion
    name, from the columns with units or the names without them (files written before)."""
    out = {}
    for key, column in CRITERIA_COLUMNS.items():
        text = row.get(column, row.get(key))
        out[key] = float(text) if text not in (None, "") else None
    return out


def _optional(d: D.Definition) -> bool:
    """Whether criterion ``d`` may be ``None``: it reads a channel a time series need not carry."""
    return not set(d.channels) <= set(REQUIRED_CHANNELS)


def _as_dict(self) -> dict[str, float | None]:
    """The criteria as a dict with exactly :data:`CRITERIA_KEYS`, in that order."""
    d = asdict(self)
    return {k: d[k] for k in CRITERIA_KEYS}


Criteria = make_dataclass(
    "Criteria", [(d.name, float | None if _optional(d) else float) for d in D.DEFINITIONS.values()],
    namespace={"as_dict": _as_dict, "__module__": __name__}, frozen=True)
Criteria.__doc__ = "\n".join([
    "Whiplash criteria of one time series, in the units of the paper's Table 5: one field per",
    "criterion of :data:`~seattune.criteria.definitions.DEFINITIONS` (built from it), in its order.",
    "",
    "Each windowed criterion is the maximum over its evaluation window (module docstring).",
    "A criterion whose optional channel is absent from the time series is ``None``.",
    "",
    *(f"{d.name} ({d.unit}): {d.description}." for d in D.DEFINITIONS.values()),
])


def contact_window(time_s: np.ndarray, hr_force_n: np.ndarray,
                   threshold_n: float = CONTACT_THRESHOLD_N) -> tuple[int, int] | None:
    """Sample indices (T-HRC(start), T-HRC(end)) of head-restraint contact at/after T0.

    Contact while ``hr_force_n > threshold_n``. T-HRC(start) is the first sample in contact;
    T-HRC(end) the last sample of the contact period holding the largest force (module
    docstring). ``None`` when there is no contact.
    """
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(hr_force_n, dtype=float)
    in_contact = (f > threshold_n) & (t >= 0.0)
    idx = np.flatnonzero(in_contact)
    if idx.size == 0:
        return None
    first = int(idx[0])
    peak = int(np.argmax(np.where(in_contact, f, -np.inf)))
    after = np.flatnonzero(~in_contact[peak:])
    last = peak + int(after[0]) - 1 if after.size else t.size - 1
    return first, last


def rebound_peak(v: np.ndarray, start: int, drop: float = REBOUND_DROP_M_S) -> int | None:
    """Index of the first running maximum of ``v`` at/after ``start`` that ``v`` then falls
    below by ``drop``; ``None`` when the record ends first (the maximum is not yet reached)."""
    best = start
    for i in range(start, len(v)):
        if v[i] > v[best]:
            best = i
        elif v[i] < v[best] - drop:
            return best
    return None


def criterion_windows(time_s: np.ndarray, hr_force_n: np.ndarray, head_vx_rel: np.ndarray,
                      windows: Mapping[str, str] | None = None, *,
                      threshold_n: float = CONTACT_THRESHOLD_N, source: str = "time series"
                      ) -> tuple[dict[str, slice], tuple[int, int] | None]:
    """Sample slices of each windowed criterion, and the contact window (see module docstring).

    ``head_vx_rel`` is the filtered head velocity relative to the sled (for ``rebound``).
    Criteria not in ``windows`` use the whole record from T0.
    """
    windows = dict(EURO_NCAP_WINDOWS if windows is None else windows)
    i0 = t0_index(time_s)
    n = len(time_s)
    contact = contact_window(time_s, hr_force_n, threshold_n)
    first, last = (i0, n - 1) if contact is None else contact
    out = {}
    for name, kind in windows.items():
        if kind == "t_hrc_end":
            out[name] = slice(i0, last + 1)
        elif kind == "record":
            out[name] = slice(i0, n)
        elif kind == "rebound":
            peak = rebound_peak(np.asarray(head_vx_rel, dtype=float), last)
            if peak is None:
                warnings.warn(f"{source}: the head's forward velocity reaches no rebound peak before the "
                              f"end of the record ({time_s[-1]:.3f} s): vr is the largest value so far; "
                              "simulate longer", UserWarning, stacklevel=3)
                peak = n - 1
            out[name] = slice(first, peak + 1)
        else:
            raise InputError(f"windows.{name}", f"{kind!r}: expected one of {', '.join(WINDOW_KINDS)}")
    return out, contact


def t0_index(time_s: np.ndarray) -> int:
    """Index of the first sample at or after T0 = 0 (within a millionth of a step)."""
    t = np.asarray(time_s, dtype=float)
    dt = (t[-1] - t[0]) / (t.size - 1)
    return int(np.flatnonzero(t >= -1e-6 * dt)[0])


def nkm_quadrants(fx_n: np.ndarray, my_nm: np.ndarray) -> dict[str, float]:
    """Maximum Nkm in each of the four shear/moment quadrants (Schmitt et al. 2002).

    Nkm(t) = |Fx|/845 N + |My|/Mint with Mint = 88.1 N*m in flexion (My > 0) and 47.5 N*m in
    extension (My < 0). Keys: ``Nfa`` flexion & anterior shear (Fx > 0, force on the head
    forward), ``Nfp`` flexion & posterior (Fx < 0), ``Nea``, ``Nep`` likewise in extension.
    Each quadrant uses only the samples whose signs match (zero counts for both signs); a
    quadrant with no samples is 0.
    """
    fx = np.asarray(fx_n, dtype=float)
    my = np.asarray(my_nm, dtype=float)
    nkm = D.nkm_series(EXACT, fx, my)
    out = {}
    for key, sel in (("Nfa", (fx >= 0) & (my >= 0)), ("Nfp", (fx <= 0) & (my >= 0)),
                     ("Nea", (fx >= 0) & (my <= 0)), ("Nep", (fx <= 0) & (my <= 0))):
        out[key] = float(nkm[sel].max()) if sel.any() else 0.0
    return out


def compute_criteria(ts: TimeSeries, *, contact_threshold_n: float = CONTACT_THRESHOLD_N,
                     windows: Mapping[str, str] | None = None) -> Criteria:
    """Compute the whiplash criteria of ``ts`` (see :class:`Criteria` and the module docstring).

    ``windows``: evaluation window per criterion (default :data:`EURO_NCAP_WINDOWS`; a
    protocol's ``windows`` table). Without any head-restraint contact in the record a
    :class:`UserWarning` is issued; then T-HRC(end) is the end of the record and HrCt ``inf``.
    """
    t = ts.time
    signal = D.filtered_signals(ts, lambda name, x, cfc: _filtered(ts, name, cfc))
    win, contact = criterion_windows(t, ts["hr_force_n"], signal("head_vx_rel_m_s"), windows,
                                     threshold_n=contact_threshold_n, source=ts.source)
    if contact is None:
        warnings.warn(f"{ts.source}: no head-restraint contact (hr_force_n > {contact_threshold_n:g} N) "
                      "at or after T0; the windows end at the end of the record, HrCt = inf",
                      UserWarning, stacklevel=2)
    values = D.evaluate(EXACT, window_inputs(signal, win, contact, t, ts.dt, frozenset(ts)))
    return Criteria(**{k: None if v is None else float(v) for k, v in values.items()})


def window_inputs(signal, win: Mapping[str, slice], contact, time_s, dt: float, names) -> D.Inputs:
    """The :class:`~seattune.criteria.definitions.Inputs` of a record: ``win`` and ``contact``
    from :func:`criterion_windows`; criteria without a window take the record from T0, HrCt is
    the time of the first contact sample (ms; ``inf`` without contact)."""
    i0, n = t0_index(time_s), len(time_s)
    whole = slice(i0, n)
    hrct_ms = math.inf if contact is None else float(time_s[contact[0]]) * 1000.0
    return D.Inputs(signal, lambda name: win.get(name, whole), i0, n, dt, hrct_ms, frozenset(names))


def _filtered(ts: TimeSeries, name: str, cfc: int) -> np.ndarray:
    """Channel ``name`` CFC-filtered; a sample rate too low for the class names the channel."""
    try:
        return cfc_filter(ts[name], ts.dt, cfc)
    except InputError as exc:
        raise InputError(f"{ts.source}: channel {name!r} (CFC {cfc})", exc.problem) from None
