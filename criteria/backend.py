"""The array backend the criteria and the scoring rules are written against: one definition,
evaluated exactly (numpy) or smoothly (CasADi), the way ``seattune.model._smooth.Switches`` gives
the model one switch for both.

:data:`EXACT` is the definition itself: hard maxima, ``abs``, comparisons; every criterion and
score of ``seattune.criteria`` / ``seattune.scoring`` is computed with it. :class:`Smooth` is
the same definition with every non-smooth operation replaced by a smooth one of width
``eps * scale`` (``scale``: the magnitude of the argument at which smoothing may be noticed, so
one dimensionless ``eps`` smooths every operation consistently; ``eps`` may be a CasADi symbol).
As ``eps -> 0`` each smooth operation tends to the exact one. A value the smooth side holds
fixed (a Python number, such as HrCt, which has no gradient) is compared exactly.

Arrays are 1-D numpy arrays (exact) or 1 x n CasADi rows (smooth); scalars are floats or 1 x 1
expressions. The operations (both backends, same signatures):

    window(x, sl)            the samples ``sl`` (a slice) of x
    max(x, scale)            maximum over the entries of x    (smooth: log-sum-exp)
    min_of(values, scale)    minimum of a sequence of scalars (smooth: log-sum-exp of the negatives)
    abs(x, scale)            element-wise |x|                 (smooth: sqrt(x^2 + w^2))
    maximum(a, b, scale)     element-wise max(a, b)           (smooth: log-sum-exp of the pair)
    cumtrapz(x, dt)          trapezoidal running integral from 0 at the first sample
    nonneg(x)                an extremum clamped at 0 (Fsh_pos, Ftn, NDI: "a load that never
                             occurs in that direction gives 0"); smooth: x as it is (the clamp
                             binds only where that load is absent, where it has no gradient)
    pos(x, scale)            max(0, x)                        (smooth: w softplus(x / w))
    clip01(x, scale)         x limited to [0, 1]              (smooth: softplus on both sides)
    above(x, limit, scale)   x > limit: True / False          (smooth: logistic of width w)
    ceiling(x, c)            min(x, c), hard in both (a bound on a percentage, not a switch)
"""

from __future__ import annotations

import numpy as np


class Exact:
    """numpy, every operation exact: the criteria and the score as defined."""

    exact = True

    @staticmethod
    def window(x, sl: slice):
        return np.asarray(x)[sl]

    @staticmethod
    def max(x, scale: float) -> float:
        return float(np.asarray(x).max())

    @staticmethod
    def min_of(values, scale: float) -> float:
        return min(values)

    @staticmethod
    def abs(x, scale: float):
        return np.abs(x)

    @staticmethod
    def maximum(a, b, scale: float):
        return np.maximum(a, b)

    @staticmethod
    def cumtrapz(x, dt: float):
        x = np.asarray(x, dtype=float)
        return np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * dt)])

    @staticmethod
    def nonneg(x):
        return max(x, 0.0)

    @staticmethod
    def pos(x, scale: float):
        return max(0.0, x)

    @staticmethod
    def clip01(x, scale: float):
        return min(max(x, 0.0), 1.0)

    @staticmethod
    def above(x, limit: float, scale: float) -> bool:
        return x > limit

    @staticmethod
    def ceiling(x, c: float):
        return min(x, c)


EXACT = Exact()


class Smooth:
    """CasADi, every non-smooth operation smoothed with width ``eps * scale`` (module docstring)."""

    exact = False

    def __init__(self, eps):
        import casadi as ca

        self.ca = ca
        self.eps = eps

    def _w(self, scale: float):
        return self.eps * scale

    @staticmethod
    def window(x, sl: slice):
        return x[:, sl]

    def max(self, x, scale: float):
        """T log sum exp(x / T), T = eps * scale (>= the maximum, within T log n of it)."""
        t = self._w(scale)
        return t * self.ca.logsumexp(self.ca.transpose(x) / t)

    def min_of(self, values, scale: float):
        if all(isinstance(v, (int, float)) for v in values):
            return min(values)
        return -self.max(-self.ca.horzcat(*values), scale)

    def abs(self, x, scale: float):
        return self.ca.sqrt(x * x + self._w(scale) ** 2)

    def maximum(self, a, b, scale: float):
        ca, t = self.ca, self._w(scale)
        m = ca.fmax(a, b)
        return m + t * ca.log(ca.exp((a - m) / t) + ca.exp((b - m) / t))

    def cumtrapz(self, x, dt: float):
        ca = self.ca
        return ca.horzcat(0, ca.cumsum(0.5 * (x[:, 1:] + x[:, :-1]) * dt, 1))

    @staticmethod
    def nonneg(x):
        return x

    def pos(self, x, scale: float):
        w = self._w(scale)
        return w * _softplus(self.ca, x / w)

    def clip01(self, x, scale: float):
        w = self._w(scale)
        return x + w * _softplus(self.ca, -x / w) - w * _softplus(self.ca, (x - 1) / w)

    def above(self, x, limit: float, scale: float):
        if isinstance(x, (int, float)):  # held fixed: no gradient, compared exactly
            return 1.0 if x > limit else 0.0
        return 0.5 * (1 + self.ca.tanh((x - limit) / (2 * self._w(scale))))

    def ceiling(self, x, c: float):
        return self.ca.fmin(x, c)


def _softplus(ca, x):
    """log(1 + exp(x)) without overflow."""
    return ca.fmax(x, 0) + ca.log1p(ca.exp(-ca.fabs(x)))
