"""The CLI's preprocessing as a scikit-learn transformer: segment the movement phase, length-normalise.

``Preprocessor().fit_transform(motion_set)`` does what ``fpca analyze`` does before learning kernels, so
``Pipeline([("preprocess", Preprocessor()), ("kernels", MotionKernels())])`` fitted on raw recordings
learns the same kernels as the command line.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin

from fpca.errors import NotFittedError
from fpca.motion import MotionSet, Trial, as_motion_set
from fpca.params import Interval, IsBool, validate_params
from fpca.preprocess.normalise import length_normalise
from fpca.preprocess.segment import segment


class Preprocessor(TransformerMixin, BaseEstimator):  # type: ignore[misc]  # scikit-learn is untyped: Any bases
    """Segment each trial to its movement phase (optional), then resample to a common length.

    Parameters (keyword-only)
    -------------------------
    segment : bool
        Cut each trial to its movement phase (speed along the first principal posture).
    onset_fraction : float in (0, 1)
        Speed threshold of the phase's start and end, as a fraction of the trial's peak speed.
    n_frames : int >= 4 or None
        Common length; None learns the median length of the (segmented) training trials.

    Attributes (after ``fit``)
    --------------------------
    n_frames_ : int, the common length ``transform`` resamples to
    """

    _parameter_constraints: Mapping[str, Any] = MappingProxyType({
        "segment": IsBool(),
        "onset_fraction": Interval(float, 0.0, 1.0, closed="neither"),
        "n_frames": (Interval(int, 4, None), None),
    })

    def __init__(self, *, segment: bool = True, onset_fraction: float = 0.05, n_frames: int | None = None) -> None:
        self.segment = segment
        self.onset_fraction = onset_fraction
        self.n_frames = n_frames

    def fit(self, X: MotionSet | Sequence[Trial], y: object = None) -> Preprocessor:
        self._fit(X)
        return self

    def transform(self, X: MotionSet | Sequence[Trial]) -> MotionSet:
        """Trials of ``X`` segmented and resampled to ``n_frames_`` frames (a new MotionSet)."""
        if not hasattr(self, "n_frames_"):
            raise NotFittedError("this Preprocessor is not fitted yet: call fit first")
        return length_normalise(self._segmented(as_motion_set(X)), self.n_frames_)

    def fit_transform(self, X: MotionSet | Sequence[Trial], y: object = None, **_: object) -> MotionSet:
        return length_normalise(self._fit(X), self.n_frames_)  # segments once, not twice

    def _fit(self, X: MotionSet | Sequence[Trial]) -> MotionSet:
        """Validate, segment and learn ``n_frames_``; the segmented trials."""
        validate_params(self._parameter_constraints, self.get_params(), type(self).__name__)
        cut = self._segmented(as_motion_set(X))
        self.n_frames_ = self.n_frames or int(np.median([t.n_frames for t in cut]))
        return cut

    def _segmented(self, motion_set: MotionSet) -> MotionSet:
        if not self.segment:
            return motion_set
        return segment(motion_set, onset_fraction=self.onset_fraction, offset_fraction=self.onset_fraction,
                       padding=1)
