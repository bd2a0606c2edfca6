"""Length normalisation: every trial resampled to a common number of frames over normalised time [0, 1].

Resampling uses an interpolating cubic spline (``scipy.interpolate.make_interp_spline``, not-a-knot ends)
by default. Joint angles of human motion are smooth (muscles low-pass them), so a cubic spline is
fourth-order accurate on them and C2: the velocities and accelerations that segmentation and the planner
use later are not kinked at the old sample times, as they would be with PCHIP (only C1, with derivative
estimates that flatten at every local extremum). ``method="pchip"`` is there for signals with plateaus or
steps, where a spline would overshoot. Both reproduce a linear ramp exactly.
"""

from __future__ import annotations

from typing import Literal, overload

import numpy as np
from scipy.interpolate import PchipInterpolator, make_interp_spline

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.motion import MotionSet, Trial

ResampleMethod = Literal["cubic", "pchip"]


def resample(data: FloatArray, n_new: int, method: ResampleMethod = "cubic") -> FloatArray:
    """Resample frames over normalised time [0, 1] to ``n_new`` equally spaced frames.

    Parameters
    ----------
    data : array, shape (n_frames, n_dof)
        Frames at equally spaced times; any units (kept).
    n_new : int
        Number of output frames, at least 2.
    method : {"cubic", "pchip"}
        Interpolating cubic spline (default) or shape-preserving PCHIP.

    Returns
    -------
    array, shape (n_new, n_dof)
        The first and last frames equal the input's first and last frames exactly.
    """
    values = np.asarray(data, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.shape[0] < 2:
        raise InputError(f"resample needs data of shape (n_frames >= 2, n_dof), got {np.shape(data)}")
    if int(n_new) != n_new or n_new < 2:
        raise InputError(f"n_new must be an integer >= 2, got {n_new!r}", field="n_new")
    n_old = values.shape[0]
    t_old = np.linspace(0.0, 1.0, n_old)
    t_new = np.linspace(0.0, 1.0, int(n_new))
    if method == "cubic":
        # Fewer than 4 samples cannot carry a cubic; drop the degree rather than fail.
        curve = make_interp_spline(t_old, values, k=min(3, n_old - 1), axis=0)
    elif method == "pchip":
        curve = PchipInterpolator(t_old, values, axis=0)
    else:
        raise InputError(f"unknown resampling method {method!r}; use 'cubic' or 'pchip'", field="method")
    out = np.asarray(curve(t_new), dtype=np.float64)
    # Pin the ends bit-exactly: the interpolant passes through them, up to rounding.
    out[0], out[-1] = values[0], values[-1]
    return out


def _normalise_trial(trial: Trial, n_frames: int, method: ResampleMethod) -> Trial:
    data = resample(trial.data, n_frames, method)
    # Keep the duration: the same span of seconds now holds n_frames frames.
    new_rate = (n_frames - 1) / trial.duration
    record = {"n_frames": trial.n_frames, "frame_rate": trial.frame_rate, "method": method}
    return trial.with_data(data, frame_rate=new_rate, length_normalise=record)


@overload
def length_normalise(trials: Trial, n_frames: int, method: ResampleMethod = ...) -> Trial: ...
@overload
def length_normalise(trials: MotionSet, n_frames: int, method: ResampleMethod = ...) -> MotionSet: ...
def length_normalise(
    trials: Trial | MotionSet, n_frames: int, method: ResampleMethod = "cubic"
) -> Trial | MotionSet:
    """Resample every trial to ``n_frames`` frames over the same normalised time [0, 1].

    Parameters
    ----------
    trials : Trial or MotionSet
        Trials of any lengths; not modified.
    n_frames : int
        Common number of frames, at least 4 (the smallest trial allowed).
    method : {"cubic", "pchip"}
        See :func:`resample`.

    Returns
    -------
    Trial or MotionSet (same type as given)
        New trials, shape (n_frames, n_dof), same units. The frame rate becomes
        ``(n_frames - 1) / duration`` so each trial keeps its duration in seconds.
        ``meta["length_normalise"]`` records the original ``n_frames``, ``frame_rate`` and the ``method``.
    """
    if int(n_frames) != n_frames or n_frames < 4:
        raise InputError(f"n_frames must be an integer >= 4, got {n_frames!r}", field="n_frames")
    n = int(n_frames)
    if isinstance(trials, Trial):
        return _normalise_trial(trials, n, method)
    return MotionSet(_normalise_trial(t, n, method) for t in trials)
