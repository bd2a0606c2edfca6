"""The phase part of a class's kernels: a Gaussian model of its landmark times and the warp it implies.

Each training trial's landmark times (normalised real time, :mod:`fpca.registration.landmarks`) are its warp
scores; the class's registered time puts every *knot* landmark at its mean over the class (structural mean,
Ramsay & Silverman, *Functional Data Analysis*, 2nd ed., sec. 7.3). A trial is registered by the monotone warp
through its own knots (:class:`~fpca.registration.warp.Warp`). For planning, the landmark the request pins
(the via frame is the ``peak``) is known; the others take their conditional mean given it under the class's
Gaussian of landmark times (the most likely warp through the request's via frame).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fpca.arrays import FloatArray, read_only
from fpca.errors import InputError
from fpca.motion_kernels import ClassKernels
from fpca.registration.landmarks import LANDMARKS
from fpca.registration.warp import MIN_GAP, Warp

ORDER_GAP = 0.01  # landmarks predicted closer than this to a neighbour fall back to proportional placement


@dataclass(frozen=True, eq=False)
class PhaseModel:
    """Landmark times of a class's trials and the warp model on them.

    Attributes
    ----------
    names : landmark names, in time order (e.g. ``("rise", "peak", "fall")``)
    knots : indices into ``names`` of the landmarks the warp registers
    via : index into ``names`` of the landmark a request's via frame pins (None: none is pinned)
    times : array, shape (n_trials, n_landmarks), normalised real times of the training trials' landmarks
    """

    names: tuple[str, ...]
    knots: tuple[int, ...]
    via: int | None
    times: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "knots", tuple(int(k) for k in self.knots))
        object.__setattr__(self, "times", read_only(self.times, np.float64))
        n_l = len(self.names)
        if self.times.ndim != 2 or self.times.shape[1] != n_l or self.times.shape[0] < 2:
            raise InputError(f"phase model: times must be (n_trials >= 2, {n_l}), got {self.times.shape}",
                             field="times")
        if any(n not in LANDMARKS for n in self.names) or not self.knots or \
                any(not 0 <= k < n_l for k in self.knots) or list(self.knots) != sorted(set(self.knots)) or \
                (self.via is not None and not 0 <= self.via < n_l):
            raise InputError(f"phase model: bad landmarks {self.names}, knots {self.knots} or via {self.via}",
                             field="landmarks")
        Warp(self.mean[list(self.knots)], self.registered)  # the mean knots must make a warp

    @cached_property
    def mean(self) -> FloatArray:
        """Mean landmark times, shape (n_landmarks,)."""
        return read_only(self.times.mean(axis=0))

    @cached_property
    def covariance(self) -> FloatArray:
        """Covariance of the landmark times, shape (n_landmarks, n_landmarks)."""
        return read_only(np.atleast_2d(np.cov(self.times, rowvar=False, ddof=1)))

    @cached_property
    def registered(self) -> FloatArray:
        """Registered times of the knots: their class means, shape (n_knots,)."""
        return read_only(self.mean[list(self.knots)])

    def trial_warp(self, times: FloatArray) -> Warp:
        """The warp of a trial with landmark times ``times`` (n_landmarks,); knots closer than twice the
        warp's minimal gap to each other or to an end are spread to that gap."""
        return Warp(_spread(np.asarray(times, dtype=np.float64)[list(self.knots)]), self.registered)

    def conditional_times(self, given: Mapping[int, float]) -> FloatArray:
        """Landmark times given some of them (index -> normalised time): the others take their conditional
        Gaussian mean, shape (n_landmarks,).

        Should the result not keep the landmarks in order, ``ORDER_GAP`` apart, every landmark not given is
        placed instead between its nearest given neighbours (or 0 and 1) in proportion to the mean times.
        """
        mu = self.mean
        if not given:
            return np.array(mu)
        g = sorted(given)
        values = np.array([float(np.clip(given[i], MIN_GAP, 1.0 - MIN_GAP)) for i in g])
        free = [i for i in range(mu.size) if i not in given]
        times = np.array(mu)
        times[g] = values
        if free:
            cov = self.covariance
            S = cov[np.ix_(g, g)]
            gain = cov[np.ix_(free, g)] @ np.linalg.pinv(S)
            times[free] = mu[free] + gain @ (values - mu[g])
        if np.all(np.diff(np.concatenate([[0.0], times, [1.0]])) >= ORDER_GAP):
            return np.asarray(times)
        knots_t = np.concatenate([[0.0], values, [1.0]])
        knots_mu = np.concatenate([[0.0], mu[g], [1.0]])
        times[free] = np.interp(mu[free], knots_mu, knots_t)  # piecewise-proportional between given ones
        return np.asarray(times)

    def most_likely_times(self, via_time: float | None) -> FloatArray:
        """Landmark times given the via landmark's time (:meth:`conditional_times`); without a via (or a
        model without one) the mean times. Shape (n_landmarks,)."""
        if via_time is None or self.via is None:
            return np.array(self.mean)
        return self.conditional_times({self.via: via_time})

    def most_likely_warp(self, via_time: float | None) -> Warp:
        """The class's most likely warp with its via landmark at ``via_time`` (normalised real time)."""
        return self.trial_warp(self.most_likely_times(via_time))


def _spread(t: FloatArray) -> FloatArray:
    """Increasing times inside (0, 1), at least ``2 * MIN_GAP`` apart and from the ends."""
    gap = 2 * MIN_GAP
    out = np.clip(t, gap, 1.0 - gap * t.size)
    for i in range(1, out.size):
        out[i] = max(out[i], out[i - 1] + gap)
    return out


@dataclass(frozen=True, eq=False)
class PhaseKernels:
    """A class's amplitude-phase kernels: amplitude kernels learned in registered time and the phase model."""

    amplitude: ClassKernels
    phase: PhaseModel
