"""SAE J211-1 channel frequency class (CFC) filters and the J211 response corridor.

:func:`cfc_filter` is the SAE J211-1 (MAR95) Appendix C filter: a 2-pole Butterworth-type
low-pass recursion

    wd = 2*pi*CFC*2.0775;  wa = tan(wd*T/2);  D = 1 + sqrt(2)*wa + wa^2
    a0 = wa^2/D, a1 = 2*a0, a2 = a0
    b1 = -2*(wa^2 - 1)/D,  b2 = (-1 + sqrt(2)*wa - wa^2)/D
    y[i] = a0*x[i] + a1*x[i-1] + a2*x[i-2] + b1*y[i-1] + b2*y[i-2]

run forward, then backward over the result (zero phase, 4 poles in all). The pair's magnitude
is 1/(1 + (f/f_d)^4) in the analogue prototype, f_d = 2.0775*CFC: -0.45 dB at CFC, -3.0 dB at
5/3*CFC (CFC 60: -3 dB at 100 Hz). ISO 6487 uses 25/12 in place of 2.0775 (``iso=True``).

Padding (J211 asks for at least 10 ms beyond each end of the data of interest): each end is
extended by ``max(10 ms, 1/CFC)`` of odd (point) reflection about the end value,
``x_pad[-k] = 2*x[0] - x[k]``, which keeps the end value and slope, so a ramp or an offset at
the ends causes no start-up transient. Where the record is shorter than the pad, the
reflection is continued by holding its last value. The recursion starts in its steady state
for the first padded value. The pad is cut off again after the backward pass. That is
:func:`scipy.signal.filtfilt` with ``padtype="odd", padlen=npad`` (its odd extension and
steady-state start are these, bit for bit: tests/test_filters.py), which does the work; only a
record no longer than the pad, which filtfilt refuses, goes through the held reflection here.

:func:`j211_corridor` gives the magnitude limits a CFC channel's frequency response must lie
within (SAE J211-1 Figure 1 / Table 1; ISO 6487 Figure 1 / Table 1): see its docstring.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from seattune.errors import InputError

#: J211-1 Appendix C design-frequency factor (ISO 6487: 25/12).
J211_FACTOR = 2.0775
ISO_FACTOR = 25.0 / 12.0
#: Minimum padding at each end, seconds (J211-1: at least 10 ms of pre- and post-event data).
MIN_PAD_S = 0.010


def cfc_coefficients(dt: float, cfc: float, *, iso: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of one pass of the J211 recursion, in :func:`scipy.signal.lfilter` form.

    dt: sample period in s; cfc: channel frequency class in Hz. ``b = [a0, a1, a2]`` and
    ``a = [1, -b1, -b2]`` in J211's notation.
    """
    _check_rate(dt, cfc)
    wd = 2.0 * math.pi * cfc * (ISO_FACTOR if iso else J211_FACTOR)
    wa = math.tan(wd * dt / 2.0)
    den = 1.0 + math.sqrt(2.0) * wa + wa * wa
    a0 = wa * wa / den
    b1 = -2.0 * (wa * wa - 1.0) / den
    b2 = (-1.0 + math.sqrt(2.0) * wa - wa * wa) / den
    return np.array([a0, 2.0 * a0, a0]), np.array([1.0, -b1, -b2])


def _check_rate(dt: float, cfc: float) -> None:
    if not (math.isfinite(dt) and dt > 0):
        raise InputError("dt", f"{dt!r}: expected a positive sample period in seconds")
    if not (math.isfinite(cfc) and cfc > 0):
        raise InputError("cfc", f"{cfc!r}: expected a positive channel frequency class in Hz")
    # The design frequency must stay below Nyquist (tan(wd*T/2) finite and positive).
    if J211_FACTOR * cfc * 2.0 * dt >= 0.95 or ISO_FACTOR * cfc * 2.0 * dt >= 0.95:
        raise InputError("cfc", f"CFC {cfc:g} at dt = {dt:g} s: sample rate {1 / dt:g} Hz is too low; "
                                f"expected at least {2.2 * cfc * ISO_FACTOR:g} Hz "
                                "(J211 recommends 10 times the CFC or more)")


def pad_samples(dt: float, cfc: float) -> int:
    """Number of padding samples at each end: ``max(10 ms, 1/CFC)`` rounded up to samples."""
    return int(math.ceil(max(MIN_PAD_S, 1.0 / cfc) / dt - 1e-9))


def _odd_pad(x: np.ndarray, npad: int) -> np.ndarray:
    """Extend ``x`` by ``npad`` samples of odd reflection at each end (held where x is short)."""
    k = min(npad, x.size - 1)
    head = 2.0 * x[0] - x[k:0:-1]
    tail = 2.0 * x[-1] - x[-2:-k - 2:-1]
    if k < npad:
        head = np.concatenate([np.full(npad - k, head[0]), head])
        tail = np.concatenate([tail, np.full(npad - k, tail[-1])])
    return np.concatenate([head, x, tail])


@functools.lru_cache(maxsize=64)
def _design(dt: float, cfc: float, iso: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(b, a, steady-state initial conditions for a unit input): one design per rate and class."""
    from scipy.signal import lfilter_zi  # scipy.signal takes ~0.9 s to import: only when filtering

    b, a = cfc_coefficients(dt, cfc, iso=iso)
    return b, a, lfilter_zi(b, a)


def _one_pass(b: np.ndarray, a: np.ndarray, zi: np.ndarray, x: np.ndarray) -> np.ndarray:
    """One pass of the recursion, started in its steady state for a constant input x[0]."""
    from scipy.signal import lfilter

    y, _ = lfilter(b, a, x, zi=zi * x[0])
    return y


def cfc_filter(x: np.ndarray, dt: float, cfc: float, *, iso: bool = False) -> np.ndarray:
    """Filter ``x`` (1-D, sample period ``dt`` s) with the SAE J211-1 CFC ``cfc`` filter.

    Zero phase (forward then backward pass of the Appendix C recursion), padded at both ends by
    odd reflection (see the module docstring). Returns a new array of the same length; the
    units are those of ``x``. ``iso=True`` uses ISO 6487's 25/12 design factor.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise InputError("x", f"shape {x.shape}: expected a 1-D array of at least 2 samples")
    if not np.all(np.isfinite(x)):
        raise InputError("x", "non-finite samples: expected finite numbers")
    b, a, zi = _design(float(dt), float(cfc), bool(iso))
    npad = pad_samples(dt, cfc)
    if x.size > npad:
        from scipy.signal import filtfilt

        return filtfilt(b, a, x, padtype="odd", padlen=npad)
    xp = _odd_pad(x, npad)
    y = _one_pass(b, a, zi, xp)
    y = _one_pass(b, a, zi, y[::-1])[::-1]
    return y[npad:npad + x.size].copy()


@functools.lru_cache(maxsize=8)
def cfc_filter_function(n: int, dt: float, cfc: float, *, iso: bool = False):
    """:func:`cfc_filter` of a 1 x ``n`` row as a CasADi function (SX), for the smooth objective
    to differentiate: the same odd-reflection pad, the same two passes of the Appendix C
    recursion (direct form II transposed, as :func:`scipy.signal.lfilter` runs it, each pass
    started in its steady state for its first value), the same cut. About 20 operations per
    sample, so a call and its reverse cost O(n) (the filter as an n x n matrix costs O(n^2)
    per call and its reverse). One function per (n, dt, CFC), however many channels call it."""
    import casadi as ca

    if n < 2:
        raise InputError("n", f"{n!r}: expected a record of at least 2 samples")
    b, a, zi = _design(float(dt), float(cfc), bool(iso))
    npad = pad_samples(dt, cfc)
    z, v = ca.SX.sym("z", 2), ca.SX.sym("v")
    y = b[0] * v + z[0]
    step = ca.Function("df2t", [z, v], [ca.vertcat(b[1] * v - a[1] * y + z[1], b[2] * v - a[2] * y), y])
    one_pass = step.mapaccum("pass", n + 2 * npad)
    x = ca.MX.sym("x", 1, n)
    k = min(npad, n - 1)
    head = [k] * (npad - k) + list(range(k, 0, -1))  # odd reflection, held where x is short
    tail = [n - 2 - i for i in range(k)] + [n - 1 - k] * (npad - k)
    ext = ca.horzcat(2 * x[0] - x[0, head], x, 2 * x[-1] - x[0, tail])
    _, fwd = one_pass(ca.DM(zi) * ext[0], ext)
    back = fwd[0, list(range(fwd.size2() - 1, -1, -1))]
    _, y = one_pass(ca.DM(zi) * back[0], back)
    y = y[0, list(range(y.size2() - 1 - npad, npad - 1, -1))]
    return ca.Function(f"cfc{cfc:g}_{n}", [x], [y], ["x"], ["y"]).expand()


def cfc_response_db(freq_hz: np.ndarray, dt: float, cfc: float, *, iso: bool = False) -> np.ndarray:
    """Exact magnitude (dB) of the forward-backward digital filter at ``freq_hz``.

    |H(f)|^2 of one pass, since the backward pass squares the magnitude and cancels the phase.
    """
    b, a = cfc_coefficients(dt, cfc, iso=iso)
    z = np.exp(-1j * 2.0 * np.pi * np.asarray(freq_hz, dtype=float) * dt)
    h = (b[0] + b[1] * z + b[2] * z * z) / (a[0] + a[1] * z + a[2] * z * z)
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(h) ** 2)


@dataclass(frozen=True)
class CorridorClass:
    """Corner frequencies (Hz) and stop-band level (dB) of one J211 channel frequency class."""

    cfc: int
    f_l: float
    f_h: float
    f_n: float
    n_db: float


#: SAE J211-1 Table 1 / ISO 6487 Table 1: CFC -> F_L, F_H, F_N (Hz), N (dB).
CORRIDOR_CLASSES: dict[int, CorridorClass] = {
    1000: CorridorClass(1000, 0.1, 1000.0, 1650.0, -40.0),
    600: CorridorClass(600, 0.1, 600.0, 1000.0, -40.0),
    180: CorridorClass(180, 0.1, 180.0, 300.0, -30.0),
    60: CorridorClass(60, 0.1, 60.0, 100.0, -30.0),
}
#: Tolerances and slopes of the corridor (J211-1 Figure 1 legend, letters a-g).
PASS_TOL_DB = 0.5          # a: +/-0.5 dB from F_L to F_H
AT_FH_LOWER_DB = -1.0      # b: +0.5 / -1 dB at F_H
AT_FN_LOWER_DB = -4.0      # c: +0.5 / -4 dB at F_N
UPPER_SLOPE_DB_OCT = -9.0  # d: upper limit falls at -9 dB/octave above F_N ...
LOWER_SLOPE_DB_OCT = -24.0  # e: lower limit falls at -24 dB/octave above F_N ...
# f: ... until the lower limit ends (-inf) where the upper limit reaches N;
# g: the upper limit stays at N (dB) from there on.


def j211_corridor(cfc: int, freq_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper limits (dB) of the J211 frequency-response corridor at ``freq_hz``.

    For the standard classes CFC 1000, 600, 180 and 60 (:data:`CORRIDOR_CLASSES`), with
    F_H = CFC, F_N about 5/3 CFC and N = -40 dB (1000, 600) or -30 dB (180, 60):

    * upper limit: +0.5 dB up to F_N; then -9 dB/octave from +0.5 dB at F_N until it reaches
      N; then N;
    * lower limit: -0.5 dB up to F_H; -1 dB at F_H, straight (in dB against log f) to -4 dB at
      F_N; then -24 dB/octave; no lower limit (-inf) beyond the frequency where the upper limit
      reaches N.

    Below F_L (0.1 Hz) the pass-band limits are returned (J211 channels respond down to DC).
    These corner points are our reading of J211-1 (MAR95) Figure 1 and Table 1 (the same in
    ISO 6487 Figure 1 / Table 1); no stored copy of the standard confirmed them, so treat them
    as the figure's values as recalled, not quoted.
    """
    try:
        cls = CORRIDOR_CLASSES[int(cfc)]
    except (KeyError, ValueError, TypeError):
        raise InputError("cfc", f"{cfc!r}: expected one of the J211 classes "
                                f"{sorted(CORRIDOR_CLASSES)}") from None
    f = np.asarray(freq_hz, dtype=float)
    if np.any(~np.isfinite(f)) or np.any(f < 0):
        raise InputError("freq_hz", "expected finite frequencies >= 0 Hz")
    octaves_above_fn = np.log2(np.maximum(f, 1e-300) / cls.f_n)
    upper = np.where(f <= cls.f_n, PASS_TOL_DB,
                     np.maximum(PASS_TOL_DB + UPPER_SLOPE_DB_OCT * octaves_above_fn, cls.n_db))
    f_end = cls.f_n * 2.0 ** ((cls.n_db - PASS_TOL_DB) / UPPER_SLOPE_DB_OCT)
    frac = np.log(np.maximum(f, cls.f_h) / cls.f_h) / math.log(cls.f_n / cls.f_h)
    lower = np.select(
        [f < cls.f_h, f <= cls.f_n, f <= f_end],
        [-PASS_TOL_DB, AT_FH_LOWER_DB + (AT_FN_LOWER_DB - AT_FH_LOWER_DB) * frac,
         AT_FN_LOWER_DB + LOWER_SLOPE_DB_OCT * octaves_above_fn],
        default=-np.inf)
    return lower, upper
