"""Alignment: dynamic time warping of the trials of one class onto a class reference.

Timing jitter (one actor lifts a little earlier, holds a little longer) would otherwise dominate the first
functional principal components; warping every trial onto one reference leaves the shape to be analysed.
DTW is multivariate (dependent DTW over all DOFs at once, ``dtaidistance.dtw_ndim``, C implementation) on
DOFs standardised over the class, because DOF scales differ; the original values are what gets warped.
Every warped trial is put back on the reference's frames: each reference frame receives the average of the
trial frames the path maps to it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from dtaidistance import dtw, dtw_ndim
from numpy.typing import NDArray
from scipy.signal import savgol_filter

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.motion import MotionSet, Trial

IntArray = NDArray[np.intp]

_C_WARNED = False


@dataclass(frozen=True, eq=False)
class AlignmentResult:
    """Trials warped onto one reference.

    Attributes
    ----------
    aligned : MotionSet
        The warped trials, in input order, each shape (n_frames, n_dof) in the original units;
        ``meta["warp_path"]``, ``meta["dtw_distance"]`` and ``meta["align_reference"]`` record the warp.
    reference : int
        Index (in the input set) of the reference trial: the medoid, the one given, or, for the iterative
        method, the medoid the template started from.
    template : array, shape (n_frames, n_dof)
        What the trials were warped onto, original units: the reference trial, or the averaged template.
    paths : tuple of int arrays, each shape (path_length, 2)
        Per trial, pairs (trial frame, reference frame); monotone and pinned to both ends.
    distances : array, shape (n_trials,)
        DTW distance of each trial to the template (root of the summed squared distances along the path,
        in standardised DOF units).
    """

    aligned: MotionSet
    reference: int
    template: FloatArray
    paths: tuple[IntArray, ...]
    distances: FloatArray


def align_to_reference(
    motion_set: MotionSet,
    reference: int | None = None,
    window: float | None = 0.1,
    *,
    n_iterations: int = 0,
    smooth_frames: int = 0,
) -> AlignmentResult:
    """Warp every trial of a (one-class) set onto a reference with multivariate DTW.

    Parameters
    ----------
    motion_set : MotionSet
        Length-normalised trials (all the same n_frames).
    reference : int, optional
        Index of the reference trial; default the medoid (smallest sum of DTW distances to the others).
    window : float in (0, 1] or None
        Sakoe-Chiba band half-width as a fraction of the trial length; None for no band.
    n_iterations : int, 0-3
        Rounds of template averaging (DBA-like): the template becomes the mean of the trials warped onto
        it, and the trials are warped again. 0 warps onto the reference trial itself.
    smooth_frames : int
        A quadratic Savitzky-Golay filter this many frames wide (made odd) smooths each warped trial
        (DTW repeats frames where a trial is slower than the reference); it smooths from 5 frames on (a
        quadratic through 3 frames passes through them: 3 and 4 leave the trial as it is).

    Returns
    -------
    AlignmentResult
    """
    n_frames = _common_length(motion_set)
    if not 0 <= n_iterations <= 3:
        raise InputError(f"n_iterations must be 0-3, got {n_iterations}", field="n_iterations")
    band = _band(window, n_frames)
    mean, scale = _dof_scale(motion_set)
    standard = [np.ascontiguousarray((t.data - mean) / scale) for t in motion_set]
    ref = _reference_index(standard, reference, band)
    template = standard[ref]
    for _ in range(n_iterations):
        paths = [_path(s, template, band) for s in standard]
        template = np.mean([_warp(s, p, n_frames) for s, p in zip(standard, paths, strict=True)], axis=0)
        template = np.ascontiguousarray(template)
    paths = [_path(s, template, band) for s in standard]
    distances = np.array([_distance_along(s, template, p) for s, p in zip(standard, paths, strict=True)])
    ref_name = motion_set[ref].name
    aligned = MotionSet(
        _warped_trial(t, p, d, n_frames, smooth_frames, ref_name)
        for t, p, d in zip(motion_set, paths, distances, strict=True)
    )
    original_template = motion_set[ref].data if n_iterations == 0 else template * scale + mean
    return AlignmentResult(aligned, ref, _readonly(original_template), tuple(paths), _readonly(distances))


def align_by_class(
    motion_set: MotionSet,
    window: float | None = 0.1,
    *,
    n_iterations: int = 0,
    smooth_frames: int = 0,
) -> MotionSet:
    """Align each class (label) separately onto its own reference; see :func:`align_to_reference`.

    Returns
    -------
    MotionSet
        The warped trials in input order, shape (n_frames, n_dof) each, original units.
    """
    _common_length(motion_set)
    aligned: dict[int, Trial] = {}
    for label in motion_set.classes:
        indices = [i for i, t in enumerate(motion_set) if t.label == label]
        result = align_to_reference(
            motion_set.subset(indices), window=window, n_iterations=n_iterations, smooth_frames=smooth_frames
        )
        aligned.update(zip(indices, result.aligned, strict=True))
    return MotionSet(aligned[i] for i in range(len(motion_set)))


def check_warping_path(path: IntArray, n_from: int, n_to: int) -> None:
    """Raise if a warping path is not monotone, continuous and pinned to both corners.

    ``path`` has shape (path_length, 2): pairs (frame of the first series, frame of the second).
    """
    steps = np.diff(path, axis=0)
    pinned = tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n_from - 1, n_to - 1)
    monotone = bool(np.all((steps >= 0) & (steps <= 1)) and np.all(steps.sum(axis=1) >= 1))
    if not (pinned and monotone):
        raise RuntimeError(
            f"DTW returned an invalid warping path (pinned={pinned}, monotone={monotone}) "
            f"for series of {n_from} and {n_to} frames"
        )


def _common_length(motion_set: MotionSet) -> int:
    lengths = sorted({t.n_frames for t in motion_set})
    if len(lengths) != 1:
        raise InputError(
            f"DTW alignment needs trials of one length, got {len(lengths)} lengths "
            f"({lengths[0]}-{lengths[-1]} frames); length-normalise first (fpca.preprocess.length_normalise)"
        )
    return lengths[0]


def _band(window: float | None, n_frames: int) -> int:
    if window is None:
        return 0  # dtaidistance: no band
    if not 0.0 < window <= 1.0:
        raise InputError(f"window must be a fraction in (0, 1] or None, got {window}", field="window")
    # dtaidistance allows |i - j| < window; a band of half-width r needs window = r + 1.
    return math.ceil(window * n_frames) + 1


def _dof_scale(motion_set: MotionSet) -> tuple[FloatArray, FloatArray]:
    frames = motion_set.stacked()
    mean, std = frames.mean(axis=0), frames.std(axis=0)
    # A constant DOF carries no timing information; leave it unscaled rather than divide by zero.
    std = np.where(std > 1e-12 * (1.0 + np.abs(mean)), std, 1.0)
    return mean, std


def _use_c() -> bool:
    global _C_WARNED
    if dtw.dtw_cc is not None:
        return True
    if not _C_WARNED:
        warnings.warn(
            "dtaidistance C library not available: using its pure-Python DTW (much slower)",
            RuntimeWarning,
            stacklevel=3,
        )
        _C_WARNED = True
    return False


def _reference_index(standard: list[FloatArray], reference: int | None, band: int) -> int:
    if reference is not None:
        if not 0 <= reference < len(standard):
            raise InputError(
                f"reference {reference} out of range for {len(standard)} trials", field="reference"
            )
        return int(reference)
    if len(standard) == 1:
        return 0
    matrix = np.asarray(dtw_ndim.distance_matrix(standard, window=band, use_c=_use_c()), dtype=np.float64)
    return int(np.argmin(np.nansum(np.where(np.isfinite(matrix), matrix, 0.0), axis=1)))


def _path(series: FloatArray, template: FloatArray, band: int) -> IntArray:
    # The C library needs writable C-ordered doubles (read-only trial data is refused).
    series, template = (np.array(a, dtype=np.float64, order="C") for a in (series, template))
    path = np.asarray(dtw_ndim.warping_path(series, template, window=band, use_c=_use_c()), dtype=np.intp)
    check_warping_path(path, len(series), len(template))
    path.setflags(write=False)
    return path


def _distance_along(series: FloatArray, template: FloatArray, path: IntArray) -> float:
    gaps = series[path[:, 0]] - template[path[:, 1]]
    return float(np.sqrt(np.sum(gaps**2)))


def _warp(data: FloatArray, path: IntArray, n_reference: int) -> FloatArray:
    """Trial frames on the reference's frames: each reference frame gets the mean of those mapped to it."""
    sums = np.zeros((n_reference, data.shape[1]))
    np.add.at(sums, path[:, 1], data[path[:, 0]])
    counts = np.bincount(path[:, 1], minlength=n_reference)
    return sums / counts[:, None]


def _warped_trial(
    trial: Trial, path: IntArray, distance: float, n_frames: int, smooth_frames: int, reference: str
) -> Trial:
    data = _warp(trial.data, path, n_frames)
    window = min(smooth_frames, n_frames)
    window -= 1 - window % 2  # Savitzky-Golay needs an odd window
    if window >= 3:
        data = savgol_filter(data, window, polyorder=2, axis=0)
    # The frame rate stays the trial's own: pinned ends keep its duration.
    return trial.with_data(data, warp_path=path, dtw_distance=distance, align_reference=reference)


def _readonly(values: FloatArray) -> FloatArray:
    out = np.array(values, dtype=np.float64)
    out.setflags(write=False)
    return out
