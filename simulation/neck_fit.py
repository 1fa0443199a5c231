"""Fit the passive neck (muscles off) to head-neck corridors: ``seattune validate neck-fit``.

Variables (each a factor on the shipped value, searched in log space within the bounds below):

* ``occupant.neck.k_scale``: every cervical joint's stiffness. Bounds 0.5-10: the neck law's
  k = 12 N m/rad per joint times k_scale spans from half the lower end of isolated cervical
  motion-segment extension stiffness (0.2-0.5 N m/deg = 11.5-29 N m/rad, Moroney et al. 1988;
  half for post-mortem tissue) to about four times its upper end (the intact preparation's
  passive muscle and skin; **choice**);
* ``occupant.neck.c_scale``: every cervical joint's damping (c = 0.05 N m s/rad times c_scale).
  Bounds 1-40, c = 0.05-2 N m s/rad per joint: the order of discrete neck models' joint damping
  (de Jager 1996: 0.1-1.5 N m s/rad; **choice**), the upper end below the 0.1 ms step's
  stability limit of the vertebrae's zig-zag mode;
* factors 0.25-4 on the neck law's stiffness of three groups of joints, the mid-cervical
  C2/C3 and C3/C4 keeping the law: the upper joints (``occupant.OCC1.k`` and
  ``occupant.C1C2.k``), the lower (``occupant.C4C5.k``, ``C5C6.k``, ``C6C7.k``) and
  ``occupant.C7T1.k``: cervical segments' extension ranges of motion differ by level by a
  factor of about two to four (Panjabi et al. 2001, in vitro; **choice** of the span).

Cost: least squares (``scipy.optimize.least_squares``, trust region reflective) of the distance
of the head-T1 angle and retraction to their corridors' mid-lines at 1 ms over 0-125 ms, each
divided by the largest magnitude of its mid-line; the segment angles C2/C3 ... C6/C7 enter with
weight ``SEGMENT_WEIGHT`` (they share the head-T1 angle among the joints).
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
NORMALISE = "peak"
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


def fit(sim: NeckSimulator, t1: tuple[np.ndarray, np.ndarray], corridors: Mapping[str, np.ndarray],
        start: Mapping[str, float] | None = None) -> dict:
    """Fit the variables; returns the fitted values, the cost and the evaluations."""
    defaults = {p.name: p.default for p in sim.model.parameters}
    tg = np.arange(0.0, WINDOW_S[1] + 1e-9, 1e-3)
    refs = {}
    for name in (*TARGET_CHANNELS, *SEGMENTS):
        lo, hi = bounds(corridors[name], tg)
        ok = np.isfinite(lo)
        mid, half = 0.5 * (lo + hi)[ok], 0.5 * (hi - lo)[ok]
        w = 1.0 if name in TARGET_CHANNELS else SEGMENT_WEIGHT
        scale = 1.0 / np.max(np.abs(mid)) if NORMALISE == "peak" else 1.0 / np.maximum(half, 0.2 * half.max())
        refs[name] = (ok, mid, w * scale)
    n_eval = [0]

    def residuals(x):
        n_eval[0] += 1
        try:
            r = sim.run(*t1, values_of(x, defaults))
        except SimulationError:
            return np.full(sum(int(ok.sum()) for ok, _, _ in refs.values()), 10.0)
        out = []
        for name, (ok, mid, scale) in refs.items():
            y = np.interp(tg, r["time_s"], r[name])[ok]
            out.append((y - mid) * scale)
        return np.concatenate(out)

    lo = np.log([b[0] for *_, b in VARIABLES])
    hi = np.log([b[1] for *_, b in VARIABLES])
    s = start or {}
    x0 = np.array([math.log(s.get(v, defaults[names[0]] if rel is None else 1.0)) for v, names, rel, _ in VARIABLES])
    x0 = np.clip(x0, lo + 1e-6, hi - 1e-6)
    res = least_squares(residuals, x0, bounds=(lo, hi), x_scale=1.0, diff_step=1e-3)
    return {"values": values_of(res.x, defaults), "factors": {v[0]: float(math.exp(xi)) for v, xi in zip(VARIABLES, res.x)},
            "cost": float(res.cost), "evaluations": n_eval[0], "status": res.message,
            "at_bounds": [v[0] for v, xi, a, b in zip(VARIABLES, res.x, lo, hi) if min(xi - a, b - xi) < 1e-3]}
