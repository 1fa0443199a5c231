"""Figures of the calibration report: the model against the paper, per criterion and pulse.

Kept apart from :mod:`seattune.optimize.calibration` (which fits the parameters) so the figure
can change without touching the fit. The pulses are categories, so each value is a point (no
line joins two pulses); every panel names its criterion and unit, the x axis names every pulse.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from seattune.criteria.definitions import DEFINITIONS

_TYPESET = {"m^2/s^2": "m²/s²", "N*m": "N·m"}
#: Units of the criteria keys as the figure prints them, from their definitions
#: (:data:`seattune.criteria.definitions.DEFINITIONS`; the paper's Table 5).
CRITERION_UNITS: Mapping[str, str] = {k: _TYPESET.get(d.unit, d.unit) for k, d in DEFINITIONS.items()}


def plot_model_vs_paper(pulses: Sequence[str], model: Mapping[str, Sequence[float]],
                        paper: Mapping[str, Sequence[float]], *, seat: str = "passive",
                        cols: int = 4) -> Figure:
    """One panel per criterion of ``model`` (criterion -> value per pulse, NaN = not available):
    the paper's value (black circle) and the model's (blue square) at each pulse."""
    crit = list(model)
    rows = math.ceil(len(crit) / cols)
    fig = Figure(figsize=(4.2 * cols, 3.4 * rows), constrained_layout=True)
    axes = np.atleast_2d(fig.subplots(rows, cols, squeeze=False))
    x = np.arange(len(pulses))
    for k, (ax, c) in enumerate(zip(axes.ravel(), crit)):
        first = k == 0
        ax.plot(x, paper[c], "o", color="k", ms=4, linestyle="none",
                label=f"paper ({seat} seat)" if first else "_paper")
        ax.plot(x, model[c], "s", color="tab:blue", ms=4, mfc="none", linestyle="none",
                label=f"model ({seat} seat)" if first else "_model")
        unit = CRITERION_UNITS.get(c, "?")
        ax.set_title(f"{c} ({unit})", fontsize=10)
        ax.set_ylabel(f"{c} ({unit})", fontsize=8)
        ax.set_xlabel("pulse (Table A1 name)", fontsize=8)
        ax.set_xticks(x)
        ax.set_xticklabels(pulses, rotation=90, fontsize=7)
        ax.grid(alpha=0.3)
        if first:
            ax.legend(fontsize=8)
    for ax in axes.ravel()[len(crit):]:
        ax.axis("off")
    fig.suptitle(f"Calibration: model against the paper's {seat}-seat results, per pulse", fontsize=11)
    return fig
