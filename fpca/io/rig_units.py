"""The length unit of a recording: detected from the size of its arm, or given; motions normalised to cm.

BVH files carry no unit. Bandai and CMU-style exports use cm (or CMU's own scale), others m, mm or inches. The
arm (upper arm + forearm) of an adult is about half a metre (:data:`ARM_LENGTH_M`); the unit assumed is the one
that makes the recorded arm closest to that on a log scale, so the boundary between cm and inches falls at an
arm of 31 file units, between inches and metres at 3.1, between mm and cm at 158. Hand paths and errors are
reported in cm whatever the file's unit (:func:`to_cm`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from fpca.errors import InputError
from fpca.io.bvh import POSITION_CHANNELS, BvhMotion, Skeleton

CM_PER_UNIT = {"mm": 0.1, "cm": 1.0, "m": 100.0, "in": 2.54}
ARM_LENGTH_M = 0.5  # upper arm + forearm of an adult (Bandai's actors: 0.47 m)


def check_unit(unit: str) -> str:
    if unit not in CM_PER_UNIT:
        raise InputError(f"unit must be one of {', '.join(CM_PER_UNIT)}, got {unit!r}", field="unit")
    return unit


def detect_unit(arm_length: float) -> str:
    """The unit that makes an arm of ``arm_length`` file units closest to :data:`ARM_LENGTH_M` (log scale)."""
    if not (math.isfinite(arm_length) and arm_length > 0):
        raise InputError(f"cannot tell the length unit from an arm of length {arm_length}", field="unit")
    return min(CM_PER_UNIT, key=lambda u: abs(math.log(arm_length * CM_PER_UNIT[u] / (100 * ARM_LENGTH_M))))


def scaled(motion: BvhMotion, factor: float) -> BvhMotion:
    """The motion with every length (offsets, end sites, position channels) multiplied by ``factor``."""
    if factor == 1.0:
        return motion
    sk = motion.skeleton
    joints = tuple(replace(j, offset=_times(j.offset, factor),
                           end_site=None if j.end_site is None else _times(j.end_site, factor)) for j in sk.joints)
    frames = np.array(motion.frames)
    cols = [sk.columns[i] + k for i, j in enumerate(sk.joints) for k, c in enumerate(j.channels)
            if c in POSITION_CHANNELS]
    frames[:, cols] *= factor
    return replace(motion, skeleton=Skeleton(joints), frames=frames)


def to_cm(motion: BvhMotion, unit: str) -> BvhMotion:
    """The motion with lengths in cm, given the file's unit."""
    return scaled(motion, CM_PER_UNIT[check_unit(unit)])


def _times(v: tuple[float, float, float], factor: float) -> tuple[float, float, float]:
    return (v[0] * factor, v[1] * factor, v[2] * factor)
