"""Fit the passive neck (muscles off) to head-neck corridors: ``seattune validate neck-fit``.

Variables (searched in log space within the bounds below):

* ``occupant.neck.k_scale``: every cervical joint's stiffness. Bounds 0.5-10: the neck law's
  k = 12 N m/rad per joint times k_scale spans from half the lower end of isolated cervical
  motion-segment extension stiffness (0.2-0.5 N m/deg = 11.5-29 N m/rad, Moroney et al. 1988;
  half for post-mortem tissue) to about four times its upper end (the intact preparation's
  passive muscle and skin; **choice**);
* ``occupant.neck.c_scale``: every cervical joint's damping (c = 0.05 N m s/rad times c_scale).
  Bounds 1-40, c = 0.05-2 N m s/rad per joint (**choice**, no test source: around the
  calibrated 1.25 N m s/rad; the upper end runs stably at the 0.1 ms step);
* factors 0.25-4 on the neck law's stiffness of three groups of joints, the mid-cervical
  C2/C3 and C3/C4 keeping the law: the upper joints (``occupant.OCC1.k`` and
  ``occupant.C1C2.k``), the lower (``occupant.C4C5.k``, ``C5C6.k``, ``C6C7.k``) and
  ``occupant.C7T1.k``: intervertebral ranges of motion differ from level to level (Panjabi
  et al. 2001, in vitro), the occupant file gives every level one law; the span is a
  **choice**.

Cost (``scipy.optimize.least_squares``, trust region reflective, from ``START``): per channel,
at 1 ms over 0-125 ms where its corridor is defined, how far the response lies outside the
corridor (0 inside; divided by the corridor's half-width, floored at a fifth of its largest),
plus ``MID_WEIGHT`` times the distance to the mid-line (divided by the mid-line's largest
magnitude: a tie-break that keeps the response central where the corridor allows); for the
head-T1 angle and the retraction also ``PEAK_WEIGHT`` times how far the peak lies outside its
band (corridors.assess) shrunk by ``PEAK_MARGIN`` of its width at each end. The head-T1 angle
and retraction weigh 1, the segment angles C2/C3 ... C6/C7 ``SEGMENT_WEIGHT`` (they share the
head-T1 angle among the joints). The same hinge terms as the targets (time inside, peak in
band), in a differentiable form.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from scipy.optimize import least_squares

from seattune.errors import SimulationError
from seattune.simulation.corridors import WINDOW_S, bounds
from seattune.simulation.neck import TARGET_CHANNELS, NeckSimulator

SEGMENT_WEIGHT = 0.3
MID_WEIGHT = 0.1
PEAK_WEIGHT = 3.0
PEAK_MARGIN = 0.05
START = {"k_scale": 5.0, "c_scale": 20.0}
"""The start of the search (the joint factors start at 1): inside the bounds, which the shipped
k_scale (40, calibrated on the paper's seat results: a muscle-braced neck) is not."""
SEGMENTS = ("c2c3_deg", "c3c4_deg", "c4c5_deg", "c5c6_deg", "c6c7_deg")
VARIABLES = (
    # name, the parameters it multiplies, lower and upper factor on the shipped value
    ("k_scale", ("occupant.neck.k_scale",), None, (0.5, 10.0)),
    ("c_scale", ("occupant.neck.c_scale",), None, (1.0, 40.0)),
    ("upper_k", ("occupant.OCC1.k", "occupant.C1C2.k"), 1.0, (0.25, 4.0)),
    ("lower_k", ("occupant.C4C5.k", "occupant.C5C6.k", "occupant.C6C7.k"), 1.0, (0.25, 4.0)),
    ("c7t1_k", ("occupant.C7T1.k",), 1.0, (0.25, 4.0)),
)
"""(variable, parameters, relative: None for an absolute value, else a factor on the defaults,
bounds). k_scale and c_scale are fitted as values, the joint stiffnesses as factors."""


def values_of(x: np.ndarray, defaults: Mapping[str, float]) -> dict[str, float]:
    """The parameter values of the variables' log values ``x``."""
    out = {}
    for xi, (_, names, relative, _) in zip(x, VARIABLES):
        v = math.exp(xi)
        for n in names:
            out[n] = v if relative is None else defaults[n] * v
    return out


def _terms(corridor: np.ndarray, tg: np.ndarray, weight: float) -> dict:
    lo, hi = bounds(corridor, tg)
    ok = np.isfinite(lo)
    lo, hi = lo[ok], hi[ok]
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    sign = 1.0 if mid[np.argmax(np.abs(mid))] >= 0 else -1.0
    b0, b1 = sorted((np.max(sign * lo), np.max(sign * hi)))
    return {"ok": ok, "lo": lo, "hi": hi, "mid": mid, "sign": sign,
            "band": (b0 + PEAK_MARGIN * (b1 - b0), b1 - PEAK_MARGIN * (b1 - b0)),
            "s_out": weight / np.maximum(half, 0.2 * half.max()), "s_mid": weight / np.max(np.abs(mid))}


def fit(sim: NeckSimulator, t1: tuple[np.ndarray, np.ndarray], corridors: Mapping[str, np.ndarray],
        start: Mapping[str, float] | None = None) -> dict:
    """Fit the variables (module docstring); returns the fitted values, the factors, the cost,
    the evaluations and the variables that ended at a bound."""
    defaults = {p.name: p.default for p in sim.model.parameters}
    tg = np.arange(0.0, WINDOW_S[1] + 1e-9, 1e-3)
    terms = {name: _terms(corridors[name], tg, 1.0 if name in TARGET_CHANNELS else SEGMENT_WEIGHT)
             for name in (*TARGET_CHANNELS, *SEGMENTS)}
    n_eval, n_res = [0], [0]

    def residuals(x):
        n_eval[0] += 1
        try:
            r = sim.run(*t1, values_of(x, defaults))
        except SimulationError:
            return np.full(n_res[0], 10.0)
        out = []
        for name, c in terms.items():
            y = np.interp(tg, r["time_s"], r[name])[c["ok"]]
            out.append((np.maximum(y - c["hi"], 0) + np.maximum(c["lo"] - y, 0)) * c["s_out"])
            out.append(MID_WEIGHT * (y - c["mid"]) * c["s_mid"])
            if name in TARGET_CHANNELS:
                peak, (b0, b1) = np.max(c["sign"] * y), c["band"]
                out.append(np.array([PEAK_WEIGHT * (max(peak - b1, 0) + max(b0 - peak, 0)) * c["s_out"].max()]))
        out = np.concatenate(out)
        n_res[0] = out.size
        return out

    lo = np.log([b[0] for *_, b in VARIABLES])
    hi = np.log([b[1] for *_, b in VARIABLES])
    s = {**START, **(start or {})}
    x0 = np.array([math.log(s.get(v, 1.0)) for v, *_ in VARIABLES])
    x0 = np.clip(x0, lo + 1e-6, hi - 1e-6)
    res = least_squares(residuals, x0, bounds=(lo, hi), x_scale=1.0, diff_step=1e-3)
    return {"values": values_of(res.x, defaults),
            "factors": {v[0]: float(math.exp(xi)) for v, xi in zip(VARIABLES, res.x)},
            "cost": float(res.cost), "evaluations": n_eval[0], "status": res.message,
            "at_bounds": [v[0] for v, xi, a, b in zip(VARIABLES, res.x, lo, hi) if min(xi - a, b - xi) < 1e-3]}
