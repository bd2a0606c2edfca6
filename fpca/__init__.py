"""Humanlike motion kernels: functional PCA of recorded motion and humanlike trajectory planning.

The package reads as the pipeline it implements:
``io`` (recordings) -> ``preprocess`` (segment, normalise, align, outliers) -> ``functional``
(B-splines, smoothing, FPCA) -> ``kernels`` (principal postures + FPCA per posture) -> ``classify``.
"""

from fpca.errors import FpcaError, InputError
from fpca.motion import MotionSet, Trial

__all__ = ["FpcaError", "InputError", "MotionSet", "Trial"]
__version__ = "0.1.0"
