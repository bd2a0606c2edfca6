"""Irregularly timed samples onto a fixed-rate grid (linear interpolation), as glove readers need.

:func:`resample_uniform` interpolates onto ``t0 + k / rate``; :func:`to_fixed_rate` keeps samples that
already lie on such a grid (a regular clock with jitter) and resamples the others.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from fpca.arrays import FloatArray
from fpca.errors import InputError

#: Samples whose times stay within this fraction of a period of a uniform grid are used as they are.
UNIFORM_TOLERANCE = 0.05


def resample_uniform(t: ArrayLike, X: ArrayLike, rate: float) -> tuple[FloatArray, FloatArray]:
    """Resample irregularly timed samples onto a fixed-rate grid by linear interpolation.

    Linear rather than PCHIP: it is exact at the recorded samples, never overshoots (calibrated values
    stay inside [0, 1]), and is cheap; smoothness comes later from the penalised B-spline fit, which
    would also absorb PCHIP's extra C1 continuity. The grid starts at ``t[0]`` and stops at the last
    grid point not after ``t[-1]``, so nothing is extrapolated.

    Parameters
    ----------
    t : array, shape (n_samples,)
        Sample times, s, strictly increasing.
    X : array, shape (n_samples,) or (n_samples, n_channels)
        Samples, any units.
    rate : float
        Output sampling rate, Hz.

    Returns
    -------
    t_new : array, shape (n_new,)
        ``t[0] + k / rate``, s.
    X_new : array, shape (n_new,) or (n_new, n_channels)
        Interpolated samples, same units as ``X``.

    Examples
    --------
    >>> t_new, X_new = resample_uniform([0.0, 0.3, 1.0], [0.0, 3.0, 10.0], 2.0)
    >>> t_new.tolist(), X_new.tolist()
    ([0.0, 0.5, 1.0], [0.0, 5.0, 10.0])
    """
    times = np.asarray(t, dtype=np.float64)
    values = np.asarray(X, dtype=np.float64)
    _check_resample_input(times, values, rate)
    n_new = int(np.floor((times[-1] - times[0]) * rate + 1e-9)) + 1
    t_new = times[0] + np.arange(n_new) / rate
    left = np.clip(np.searchsorted(times, t_new, side="right") - 1, 0, len(times) - 2)
    weight = (t_new - times[left]) / (times[left + 1] - times[left])
    if values.ndim == 2:
        weight = weight[:, None]
    X_new = values[left] * (1.0 - weight) + values[left + 1] * weight
    return t_new, X_new


def to_fixed_rate(times: FloatArray, data: FloatArray, frame_rate: float | None) -> tuple[FloatArray, float, bool]:
    """Samples on a fixed grid: as they are if already on one, else resampled by :func:`resample_uniform`.

    Parameters
    ----------
    times : array, shape (n_samples,)
        Sample times, s, strictly increasing.
    data : array, shape (n_samples, n_channels)
    frame_rate : float, Hz, or None
        The grid's rate. None: the mean rate if the samples already lie on its grid (within
        :data:`UNIFORM_TOLERANCE` of a period), else the median sampling rate.

    Returns
    -------
    data : array, shape (n_frames, n_channels)
    rate : float, Hz
    resampled : bool
        Whether the samples were interpolated (False: ``data`` is the input).
    """
    if frame_rate is None:
        # jittered but regular clocks (e.g. 60 Hz stamped in whole ms) sit on the grid of their mean rate
        mean_rate = float((times.size - 1) / (times[-1] - times[0]))
        if on_fixed_grid(times, mean_rate):
            return data, mean_rate, False
    rate = float(frame_rate) if frame_rate is not None else float(1.0 / np.median(np.diff(times)))
    if on_fixed_grid(times, rate):
        return data, rate, False
    return resample_uniform(times, data, rate)[1], rate, True


def on_fixed_grid(times: FloatArray, rate: float) -> bool:
    """Whether ``times`` (s) lie within :data:`UNIFORM_TOLERANCE` of a period of ``t0 + k / rate``."""
    grid = times[0] + np.arange(times.size) / rate
    return bool(np.max(np.abs(times - grid)) * rate <= UNIFORM_TOLERANCE)


def _check_resample_input(times: FloatArray, values: FloatArray, rate: float) -> None:
    if times.ndim != 1 or times.size < 2:
        raise InputError(f"times must be 1-D with at least 2 samples, got shape {times.shape}")
    if values.ndim not in (1, 2) or values.shape[0] != times.size:
        raise InputError(f"samples of shape {values.shape} do not match {times.size} times")
    if not (np.isfinite(times).all() and np.isfinite(values).all()):
        raise InputError("times and samples must be finite")
    if np.any(np.diff(times) <= 0):
        raise InputError("times must be strictly increasing")
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"resampling rate must be positive, got {rate}")
