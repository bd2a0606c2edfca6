"""Preprocessing of motion trials, in pipeline order: segment -> length-normalise -> align -> outliers.

Every function takes :class:`~fpca.motion.Trial` / :class:`~fpca.motion.MotionSet` objects and returns new
ones (inputs are never modified); what was done is recorded in each trial's ``meta``.
"""

from fpca.preprocess.align import AlignmentResult, align_by_class, align_to_reference, check_warping_path
from fpca.preprocess.normalise import length_normalise, resample
from fpca.preprocess.outliers import FlaggedTrial, OutlierReport, detect_outliers, remove
from fpca.preprocess.segment import Segment, detect_movement, posture_speed, principal_posture, segment
from fpca.preprocess.transformer import Preprocessor

__all__ = [
    "AlignmentResult",
    "FlaggedTrial",
    "OutlierReport",
    "Preprocessor",
    "Segment",
    "align_by_class",
    "align_to_reference",
    "check_warping_path",
    "detect_movement",
    "detect_outliers",
    "length_normalise",
    "posture_speed",
    "principal_posture",
    "remove",
    "resample",
    "segment",
]
