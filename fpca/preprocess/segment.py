"""Segmentation: cut each trial to its movement phase, found from the speed along the first principal posture.

Most of the motion of a reach or a raise happens along one direction in joint space (the first principal
posture), so the speed of the projection on that direction is a one-dimensional, low-noise movement signal
that needs no per-DOF thresholds. The phase runs from the first frame whose speed exceeds
``onset_fraction`` of the peak speed to the last frame whose speed exceeds ``offset_fraction`` of it; a hold
in the middle (speed near zero between rise and return) stays inside the phase.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, TypeGuard, overload

import numpy as np
from scipy.signal import savgol_filter

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.motion import MotionSet, Trial

FrameRange = tuple[int, int]
Ranges = Mapping[str, FrameRange] | Sequence[FrameRange | None]


@dataclass(frozen=True)
class Segment:
    """A movement phase, as a slice ``data[start:stop]`` of the trial's frames.

    Attributes
    ----------
    start, stop : int
        First frame in the phase and one past the last (Python slice convention).
    peak_frame : int
        Frame of the peak speed.
    threshold : float
        Onset speed threshold, in the trial's units per second.
    offset_threshold : float
        Offset speed threshold, same units.
    peak_speed : float
        Peak of the smoothed speed, same units.
    """

    start: int
    stop: int
    peak_frame: int
    threshold: float
    offset_threshold: float
    peak_speed: float

    @property
    def n_frames(self) -> int:
        return self.stop - self.start


def principal_posture(data: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mean posture and first principal direction of a set of frames.

    Parameters
    ----------
    data : array, shape (n_frames, n_dof)
        Frames of one trial, or the stacked frames of a set (``MotionSet.stacked()``).

    Returns
    -------
    mean : array, shape (n_dof,), the data's units
    direction : array, shape (n_dof,), unit norm; sign arbitrary
    """
    frames = np.asarray(data, dtype=np.float64)
    mean = frames.mean(axis=0)
    _, _, vt = np.linalg.svd(frames - mean, full_matrices=False)
    return mean, vt[0]


def posture_speed(
    trial: Trial,
    posture: FloatArray | None = None,
    mean: FloatArray | None = None,
    smooth_frames: int = 7,
) -> FloatArray:
    """Smoothed speed along a posture direction, shape (n_frames,), the trial's units per second.

    The projection of the centred frames on ``posture`` (default: the trial's own first principal
    direction) is differentiated with a Savitzky-Golay filter (quadratic, ``smooth_frames`` wide), which
    smooths and differentiates in one step; ``mean`` defaults to the trial's mean posture.
    """
    own_mean, own_direction = principal_posture(trial.data)
    direction = own_direction if posture is None else _unit(posture, trial)
    centre = own_mean if mean is None else _vector(mean, trial, "mean")
    signal = (trial.data - centre) @ direction
    window = _odd_window(smooth_frames, trial.n_frames)
    if window < 3:
        velocity = np.gradient(signal) * trial.frame_rate
    else:
        velocity = savgol_filter(signal, window, polyorder=2, deriv=1, delta=1.0 / trial.frame_rate)
    return np.abs(velocity)


def detect_movement(
    trial: Trial,
    *,
    posture: FloatArray | None = None,
    mean: FloatArray | None = None,
    smooth_frames: int = 7,
    onset_fraction: float = 0.05,
    offset_fraction: float = 0.05,
    padding: int = 0,
    min_frames: int = 4,
    min_peak_speed: float = 0.0,
) -> Segment:
    """Find the movement phase of one trial from its speed along the first principal posture.

    Parameters
    ----------
    trial : Trial
    posture, mean : array, shape (n_dof,), optional
        A set-level principal posture and mean (see :func:`principal_posture`); default the trial's own.
    smooth_frames : int
        Savitzky-Golay window in frames (made odd, clipped to the trial).
    onset_fraction, offset_fraction : float in (0, 1)
        Speed thresholds as fractions of the peak speed.
    padding : int
        Frames added on both sides of the detected phase (clipped to the trial).
    min_frames : int
        A shorter phase is widened symmetrically (within the trial) to this many frames; an odd shortfall puts
        its extra frame before the phase.
    min_peak_speed : float
        Trials whose peak speed (units/s) does not exceed this have no movement.

    Raises
    ------
    InputError
        If the trial does not move (constant along the posture, or peak speed <= ``min_peak_speed``).
    """
    _check_fractions(onset_fraction, offset_fraction)
    if padding < 0 or min_frames < 1:
        raise InputError(f"padding must be >= 0 and min_frames >= 1, got {padding} and {min_frames}")
    speed = posture_speed(trial, posture, mean, smooth_frames)
    peak_frame = int(np.argmax(speed))
    peak = float(speed[peak_frame])
    scale = float(np.abs(trial.data).max()) + 1.0
    if peak <= max(min_peak_speed, 1e-9 * scale * trial.frame_rate):
        raise InputError(
            f"no movement: peak speed along the principal posture is {peak:.3g} units/s "
            f"(needs > {min_peak_speed:.3g})",
            source=trial.source or None,
        )
    onset, offset = onset_fraction * peak, offset_fraction * peak
    start = int(np.flatnonzero(speed > onset)[0])
    stop = int(np.flatnonzero(speed > offset)[-1]) + 1
    start, stop = max(0, start - padding), min(trial.n_frames, stop + padding)
    start, stop = _widen(start, stop, min_frames, trial.n_frames)
    return Segment(start, stop, peak_frame, onset, offset, peak)


@overload
def segment(trials: Trial, *, ranges: Ranges | FrameRange | None = ..., **detect: Any) -> Trial: ...
@overload
def segment(trials: MotionSet, *, ranges: Ranges | None = ..., **detect: Any) -> MotionSet: ...
def segment(
    trials: Trial | MotionSet, *, ranges: Ranges | FrameRange | None = None, **detect: Any
) -> Trial | MotionSet:
    """Cut trials to their movement phase, detected or given.

    Parameters
    ----------
    trials : Trial or MotionSet
        Not modified.
    ranges : optional
        Manual frame ranges ``(start, stop)`` (slice convention) used instead of detection: a dict
        trial name -> range (trials not named are detected), a list with one range or ``None`` per trial,
        or, for a single trial, one range.
    **detect
        Keyword arguments of :func:`detect_movement` (``posture``, ``mean``, ``smooth_frames``,
        ``onset_fraction``, ``offset_fraction``, ``padding``, ``min_frames``, ``min_peak_speed``).

    Returns
    -------
    Trial or MotionSet (same type as given)
        Trials of shape (stop - start, n_dof), same frame rate and units; ``meta["segment"] = (start, stop)``
        and ``meta["segment_by"]`` is ``"manual"`` or ``"posture speed"``.
    """
    unknown = sorted(set(detect) - _DETECT_OPTIONS)
    if unknown:
        raise InputError(f"unknown segmentation option(s) {unknown}; known: {sorted(_DETECT_OPTIONS)}")
    detector = partial(detect_movement, **detect)
    if isinstance(trials, Trial):
        if _is_range(ranges):
            return _cut(trials, ranges, detector)
        return _cut(trials, _ranges_for(MotionSet([trials]), ranges)[0], detector)
    per_trial = _ranges_for(trials, ranges)
    return MotionSet(_cut(t, r, detector) for t, r in zip(trials, per_trial, strict=True))


_DETECT_OPTIONS = frozenset(
    {"posture", "mean", "smooth_frames", "onset_fraction", "offset_fraction", "padding", "min_frames",
     "min_peak_speed"}
)


def _is_range(value: object) -> TypeGuard[FrameRange]:
    return isinstance(value, tuple | list) and len(value) == 2 and all(
        isinstance(v, int | np.integer) for v in value
    )


def _cut(trial: Trial, frame_range: FrameRange | None, detector: Callable[[Trial], Segment]) -> Trial:
    if frame_range is None:
        found = detector(trial)
        start, stop, how = found.start, found.stop, "posture speed"
    else:
        start, stop = _check_range(trial, frame_range)
        how = "manual"
    return trial.with_data(trial.data[start:stop], segment=(start, stop), segment_by=how)


def _ranges_for(trials: MotionSet, ranges: Ranges | FrameRange | None) -> list[FrameRange | None]:
    names = [t.name for t in trials]
    if ranges is None:
        return [None] * len(names)
    if isinstance(ranges, Mapping):
        unknown = sorted(set(ranges) - set(names))
        if unknown:
            raise InputError(f"ranges name trials not in the set: {unknown}", field="ranges")
        return [ranges.get(n) for n in names]
    listed = list(ranges)
    if len(listed) != len(names):
        raise InputError(f"{len(listed)} ranges for {len(names)} trials", field="ranges")
    # A single (start, stop) given for a set lists two ints here: _check_range refuses each when the trial is cut.
    return listed  # type: ignore[return-value]


def _check_range(trial: Trial, frame_range: FrameRange) -> FrameRange:
    try:
        start, stop = (int(v) for v in frame_range)
    except (TypeError, ValueError):
        raise InputError(f"a frame range must be (start, stop), got {frame_range!r}",
                         source=trial.source or None, field="ranges") from None
    if not 0 <= start < stop <= trial.n_frames:
        raise InputError(
            f"frame range ({start}, {stop}) is out of bounds for {trial.n_frames} frames "
            f"(need 0 <= start < stop <= {trial.n_frames})",
            source=trial.source or None,
            field="ranges",
        )
    return start, stop


def _widen(start: int, stop: int, min_frames: int, n_frames: int) -> FrameRange:
    missing = min(min_frames, n_frames) - (stop - start)
    if missing <= 0:
        return start, stop
    start = max(0, start - (missing + 1) // 2)
    stop = min(n_frames, start + min(min_frames, n_frames))
    return stop - min(min_frames, n_frames), stop


def _odd_window(frames: int, n_frames: int) -> int:
    window = min(int(frames), n_frames)
    return window if window % 2 else window - 1


def _check_fractions(onset: float, offset: float) -> None:
    for name, value in (("onset_fraction", onset), ("offset_fraction", offset)):
        if not 0.0 < value < 1.0:
            raise InputError(f"{name} must be in (0, 1), got {value}", field=name)


def _vector(values: FloatArray, trial: Trial, name: str) -> FloatArray:
    vector = np.asarray(values, dtype=np.float64).reshape(-1)
    if vector.shape != (trial.n_dof,) or not np.isfinite(vector).all():
        raise InputError(
            f"{name} must be {trial.n_dof} finite values (one per DOF), got shape {vector.shape}", field=name
        )
    return vector


def _unit(values: FloatArray, trial: Trial) -> FloatArray:
    vector = _vector(values, trial, "posture")
    norm = float(np.linalg.norm(vector))
    if norm == 0.0:
        raise InputError("posture direction is the zero vector", field="posture")
    return vector / norm
