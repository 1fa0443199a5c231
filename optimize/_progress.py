"""The progress bar of a run: drawn only on a terminal, redrawn once per change.

A terminal that reports its size as 0 x 0 (a pseudo-terminal nobody has sized: ``script``
without a controlling terminal, ``docker run -t``, many CI runners) made tqdm compute -1
rows and hide every bar as "more hidden"; :func:`bar_shape` gives it 80 x 24 there instead.
"""

from __future__ import annotations

import os
import sys

import optuna
from optuna.trial import TrialState


class progress_bar:
    """A tqdm bar of the study's trials, drawn only on a terminal (never into a piped log), and
    redrawn once per change."""

    def __new__(cls, ostudy, total):
        if not sys.stderr.isatty():
            return None
        return super().__new__(cls)

    def __init__(self, ostudy, total):
        from tqdm import tqdm

        self._bar = tqdm(total=total, initial=len(ostudy.get_trials(deepcopy=False)), unit="trial", **bar_shape())
        self._shown = None

    def update_from(self, ostudy) -> None:
        n, text = len(ostudy.get_trials(deepcopy=False)), _best_text(ostudy)
        if (n, text) != self._shown:
            self._shown = (n, text)
            self._bar.n = n
            self._bar.set_postfix_str(text, refresh=False)
            self._bar.refresh()

    def close(self) -> None:
        self._bar.close()


def bar_shape(stream=None) -> dict:
    """tqdm's ``ncols``/``nrows`` for a bar on ``stream`` (default standard error): empty (tqdm
    asks the terminal) unless the terminal reports 0 columns or rows, then 80 x 24."""
    try:
        size = os.get_terminal_size((stream or sys.stderr).fileno())
    except (OSError, ValueError, AttributeError):
        return {}
    if size.columns > 0 and size.lines > 0:
        return {}
    return {"ncols": size.columns or 80, "nrows": size.lines or 24}


def _best_text(ostudy) -> str:
    done = [t for t in ostudy.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if t.user_attrs.get("feasible")]
    if not done or len(ostudy.directions) > 1:
        return f"{len(done)} feasible"
    sign = 1 if ostudy.direction == optuna.study.StudyDirection.MINIMIZE else -1
    best = min(done, key=lambda t: sign * t.value)
    return f"best {best.value:.4g} (#{best.number})"
