"""Landmarks of a motion in time: when the hand rises, peaks and falls.

The *progress signal* of a trial is its hand height (the wrist joint's vertical coordinate through forward
kinematics of the trial's own skeleton) or, without a skeleton, the joint-space distance of each pose from the
start pose. Its landmarks, as frames:

- ``peak``: the frame of the signal's maximum: the frame of maximal hand height, the via frame of the
  held-out task (:func:`via_frame`);
- ``rise``: the first frame at which the signal is half-way from its start value up to the peak;
- ``fall``: the first frame after the peak at which it is half-way from the peak down to its end value.

Rise and fall are sharp (the hand moves fast there) and vary little within a style (on the Bandai raises
their spread is about 0.02 of the movement), while the peak of a wave sits anywhere on a plateau.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.arm import ArmJoints, vertical_axis
from fpca.io.arm_export import motion_with_arm_dof
from fpca.io.bvh import BvhMotion, forward_kinematics
from fpca.motion import Trial

LANDMARKS = ("rise", "peak", "fall")


def hand_positions(trial: Trial, dof: FloatArray | None = None) -> FloatArray | None:
    """Hand (wrist joint) positions (n, 3) in the recording's length unit: of the recording itself, or of
    arm DOF ``dof`` written into the trial's own skeleton. None for trials without a skeleton."""
    motion, arm = trial.meta.get("bvh"), trial.meta.get("arm")
    if not isinstance(motion, BvhMotion) or not isinstance(arm, ArmJoints):
        return None
    if dof is not None:
        motion = motion_with_arm_dof(motion, dof, arm)
    return forward_kinematics(motion, [arm.hand])[arm.hand]


def progress_signal(trial: Trial) -> FloatArray:
    """Hand height (length unit of the recording), or the distance from the start pose (DOF units) for
    trials without a skeleton; shape (n_frames,)."""
    hand = hand_positions(trial)
    if hand is not None:
        motion = trial.meta["bvh"]
        assert isinstance(motion, BvhMotion)
        up = vertical_axis(motion.with_frames(motion.frames[:1]))  # it reads the first frame only
        return np.asarray(hand[:, up], dtype=np.float64)
    return np.asarray(np.linalg.norm(trial.data - trial.data[0], axis=1), dtype=np.float64)


def via_frame(trial: Trial) -> int:
    """The held-out task's via frame: the peak of the progress signal, kept off the first and last frame."""
    return min(max(int(np.argmax(progress_signal(trial))), 1), trial.n_frames - 2)


def landmark_frames(signal: FloatArray, names: Sequence[str] = LANDMARKS) -> FloatArray:
    """Fractional frames of the named landmarks of one progress signal, shape (len(names),).

    Half-way crossings are interpolated linearly between the two frames around them.
    """
    x = np.asarray(signal, dtype=np.float64)
    unknown = [n for n in names if n not in LANDMARKS]
    if unknown:
        raise InputError(f"unknown landmark(s) {unknown}; known: {', '.join(LANDMARKS)}", field="landmarks")
    n = x.size
    peak = min(max(int(np.argmax(x)), 1), n - 2)
    out = {"peak": float(peak),
           "rise": _crossing(x[: peak + 1], 0.5 * (x[0] + x[peak])),
           "fall": peak + _crossing(-x[peak:], -0.5 * (x[peak] + x[-1]))}
    return np.array([out[name] for name in names])


def _crossing(x: FloatArray, level: float) -> float:
    """First fractional index at which the increasing-ish ``x`` reaches ``level`` (x[-1] >= level)."""
    above = np.flatnonzero(x >= level)
    i = int(above[0]) if above.size else x.size - 1
    if i == 0:
        return 0.0
    lo, hi = x[i - 1], x[i]
    return float(i - 1 + (level - lo) / (hi - lo)) if hi > lo else float(i)
