"""Monotone time warps through landmarks: real (normalised) time -> registered time.

A warp ``h`` maps a motion's normalised real time ``t`` in [0, 1] to the class's registered time ``s`` in
[0, 1], with ``h(0) = 0``, ``h(1) = 1`` and ``h(t_j) = s_j`` at the landmarks. It is the cubic Hermite
interpolant of those knots with the derivatives of Fritsch & Carlson's monotone scheme (harmonic mean of the
neighbouring secant slopes inside, the secant slope at the two ends), so it is C1, strictly increasing and
its derivative is positive everywhere (Fritsch & Carlson 1980, "Monotone piecewise cubic interpolation":
every knot derivative is positive and at most 3 times its neighbouring secant slopes). Positive ``h'`` keeps
the chain rule of a planned trajectory ``x(t) = y(h(t))``, ``x' = y'(h) h'``, ``x'' = y''(h) h'^2 + y'(h) h''``,
well posed: a zero velocity in real time is a zero velocity in registered time.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from fpca.arrays import FloatArray, read_only
from fpca.errors import InputError

MIN_GAP = 1e-3  # smallest distance between two knots, in normalised time


@dataclass(frozen=True, eq=False)
class Warp:
    """A monotone warp through knots ``(t_j, s_j)``; (0, 0) and (1, 1) are added.

    Attributes
    ----------
    real : array, shape (n_landmarks,), landmark times in normalised real time, strictly inside (0, 1)
    registered : array, shape (n_landmarks,), where they go in registered time, strictly inside (0, 1)
    """

    real: FloatArray
    registered: FloatArray

    def __post_init__(self) -> None:
        t = read_only(np.atleast_1d(np.asarray(self.real, dtype=np.float64)))
        s = read_only(np.atleast_1d(np.asarray(self.registered, dtype=np.float64)))
        if t.shape != s.shape or t.ndim != 1:
            raise InputError(f"warp knots: {t.shape} real times for {s.shape} registered ones", field="landmarks")
        for name, v in (("real", t), ("registered", s)):
            knots = np.concatenate([[0.0], v, [1.0]])
            if not np.all(np.isfinite(v)) or np.any(np.diff(knots) < MIN_GAP):
                raise InputError(f"warp knots: {name} landmark times {v.tolist()} must increase strictly inside "
                                 f"(0, 1), at least {MIN_GAP} apart", field="landmarks")
        object.__setattr__(self, "real", t)
        object.__setattr__(self, "registered", s)

    @property
    def key(self) -> tuple[float, ...]:
        """A hashable value of the warp (its knots)."""
        return (*self.real.tolist(), *self.registered.tolist())

    @cached_property
    def _spline(self) -> CubicHermiteSpline:
        t = np.concatenate([[0.0], self.real, [1.0]])
        s = np.concatenate([[0.0], self.registered, [1.0]])
        return CubicHermiteSpline(t, s, monotone_slopes(t, s))

    def __call__(self, t: FloatArray, deriv: int = 0) -> FloatArray:
        """``h``, or its ``deriv``-th derivative, at normalised real times ``t`` (clipped to [0, 1])."""
        out = np.asarray(self._spline(np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0), deriv))
        return np.clip(out, 0.0, 1.0) if deriv == 0 else out  # rounding at the ends stays in the domain

    def inverse(self, s: FloatArray, resolution: int = 4001) -> FloatArray:
        """Real times of registered times ``s``: the inverse warp, interpolated from a dense sampling and
        refined by Newton's method."""
        grid = np.linspace(0.0, 1.0, resolution)
        target = np.asarray(s, dtype=np.float64)
        t = np.interp(target, self(grid), grid)
        for _ in range(3):  # Newton steps on h(t) = s (h' > 0): from ~1e-5 to rounding
            t = np.clip(t - (self(t) - target) / self(t, 1), 0.0, 1.0)
        return np.asarray(t)


def monotone_slopes(t: FloatArray, s: FloatArray) -> FloatArray:
    """Knot derivatives of a monotone cubic Hermite interpolant of increasing data (Fritsch-Carlson).

    Inside: the weighted harmonic mean of the two secant slopes (Fritsch & Butland 1984, as scipy's PCHIP);
    at the ends: the end segment's secant slope (PCHIP's three-point end formula may give 0 there, which would
    pin the velocity of every planned trajectory at its first or last frame).
    """
    h = np.diff(t)
    delta = np.diff(s) / h
    d = np.empty_like(t)
    d[0], d[-1] = delta[0], delta[-1]
    if t.size > 2:
        w1, w2 = 2 * h[1:] + h[:-1], h[1:] + 2 * h[:-1]
        d[1:-1] = (w1 + w2) / (w1 / delta[:-1] + w2 / delta[1:])
    return d
