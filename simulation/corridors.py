"""Response corridors (closed polygons in the time-value plane) and how a response is rated on them.

A corridor file is a JSON object: channel name -> list of ``[time_s, value]`` points of a closed
polygon (the upper bound forward in time, then the lower bound back; the closing edge from the
last point to the first implied), as ``shared/data/stemper2004/corridors_2p6.json``.

Definitions (docs/validation.md):

* inside: a response sample (t, y) is inside the corridor if the point lies inside the polygon
  (``matplotlib.path.Path.contains_points``, even-odd rule on the closed polygon);
* bounds at time t: the lowest and highest crossings of the vertical line through t with the
  polygon's edges (undefined, NaN, where the line misses the polygon); the mid-line is their mean;
* fraction inside: of the response's samples in the window (0-125 ms) at which the corridor is
  defined, the share that are inside;
* peak band: the corridor's direction is the sign of its mid-line's largest-magnitude value; the
  response's peak is its extreme in that direction within the window; the band runs from the
  extreme of the inner bound to the extreme of the outer bound (the peak of the lower and of
  the upper bound for a positive channel), and the peak is inside the band when between them;
* ISO/TS 18571 rating of the response against the mid-line over the window where it is defined,
  by the ``objective-rating-metrics`` package (TU Graz's implementation of ISO/TS 18571;
  corridor, phase, magnitude and slope scores weighted 0.4, 0.2, 0.2, 0.2; 10 kHz samples).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from seattune.errors import InputError

WINDOW_S = (0.0, 0.125)
"""The assessment window (s): 0-125 ms from pulse onset."""
ISO_RATE_HZ = 10_000.0
"""Sample rate ISO/TS 18571 prescribes (and its implementation assumes)."""


def read_corridors(path: str | Path) -> dict[str, np.ndarray]:
    """Channel -> closed polygon (n x 2: time_s, value) of the corridor file ``path``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8-sig"))
    except json.JSONDecodeError as exc:
        raise InputError(str(path), f"not valid JSON: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(str(path), f"not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    if not isinstance(data, dict) or not data:
        raise InputError(str(path), "expected a JSON object of channel -> [[time_s, value], ...] polygons")
    out = {}
    for name, points in data.items():
        ok = isinstance(points, list) and len(points) >= 3 and all(
            isinstance(p, list) and len(p) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in p)
            for p in points)
        if not ok:
            raise InputError(f"{path}: {name}", "expected a list of at least 3 [time_s, value] pairs of finite numbers "
                                                "(a closed polygon)")
        out[name] = np.asarray(points, dtype=float)
    return out


def inside(polygon: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """True where (t, y) lies inside the closed ``polygon``."""
    from matplotlib.path import Path as MplPath

    poly = MplPath(np.vstack([polygon, polygon[:1]]), closed=True)
    return poly.contains_points(np.column_stack([t, y]))


def bounds(polygon: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bound of the corridor at times ``t`` (NaN where it is not defined)."""
    t = np.asarray(t, dtype=float)
    a, b = polygon, np.roll(polygon, -1, axis=0)   # edges a -> b, the closing one included
    lo = np.full(t.shape, np.inf)
    hi = np.full(t.shape, -np.inf)
    for (t0, y0), (t1, y1) in zip(a, b):
        if t1 == t0:
            continue
        sel = (t >= min(t0, t1)) & (t <= max(t0, t1))
        y = y0 + (t[sel] - t0) * (y1 - y0) / (t1 - t0)
        lo[sel] = np.minimum(lo[sel], y)
        hi[sel] = np.maximum(hi[sel], y)
    missing = ~np.isfinite(lo)
    lo[missing] = np.nan
    hi[missing] = np.nan
    return lo, hi


def midline(polygon: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The corridor's mid-line at times ``t``: the mean of its lower and upper bound."""
    lo, hi = bounds(polygon, t)
    return 0.5 * (lo + hi)


def iso18571(t: np.ndarray, reference: np.ndarray, response: np.ndarray) -> dict[str, float]:
    """ISO/TS 18571 rating of ``response`` against ``reference`` (both sampled at ``t``, a 10 kHz
    grid): the overall rating and its corridor, phase, magnitude and slope scores."""
    try:
        from objective_rating_metrics.rating import ISO18571
    except ImportError as exc:  # pragma: no cover - an install problem, named for the user
        raise InputError("objective-rating-metrics", "not installed; expected `pip install "
                         "objective-rating-metrics` (the ISO/TS 18571 implementation)") from exc
    dt = float(np.median(np.diff(t)))
    if abs(dt * ISO_RATE_HZ - 1) > 1e-6:
        raise InputError("ISO/TS 18571 time axis", f"a step of {dt:g} s: expected a 10 kHz grid (1e-4 s)")
    ref = np.column_stack([t, reference])
    cmp = np.column_stack([t, response])
    r = ISO18571(reference_curve=ref, comparison_curve=cmp, dt=1.0 / ISO_RATE_HZ)
    return {"overall": float(r.overall_rating()), "corridor": float(r.corridor_rating()),
            "phase": float(r.phase_rating()), "magnitude": float(r.magnitude_rating()),
            "slope": float(r.slope_rating())}


def assess(polygon: np.ndarray, t: np.ndarray, y: np.ndarray, window: tuple[float, float] = WINDOW_S) -> dict:
    """How the response ``y(t)`` (``t`` a 10 kHz grid) sits in the corridor ``polygon`` over
    ``window`` (module docstring): fraction inside, peak and band, ISO/TS 18571 rating."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    sel = (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)
    lo, hi = bounds(polygon, t[sel])
    defined = np.isfinite(lo)
    ts, ys = t[sel][defined], y[sel][defined]
    lo, hi = lo[defined], hi[defined]
    if ts.size < 2:
        raise InputError("corridor", f"not defined over the window {window[0]:g}-{window[1]:g} s")
    mid = 0.5 * (lo + hi)
    frac = float(np.mean(inside(polygon, ts, ys)))
    sign = 1.0 if mid[np.argmax(np.abs(mid))] >= 0 else -1.0
    k = int(np.argmax(sign * ys))
    band = sorted((float(sign * np.max(sign * lo)), float(sign * np.max(sign * hi))))
    peak = float(ys[k])
    return {"window_s": [float(ts[0]), float(ts[-1])], "samples": int(ts.size),
            "fraction_inside": frac, "peak": peak, "peak_time_s": float(ts[k]),
            "peak_band": band, "peak_inside": bool(band[0] <= peak <= band[1]),
            "iso18571": iso18571(ts, mid, ys)}
