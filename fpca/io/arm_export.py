"""Writing generated arm motions (the 4 arm DOF of :mod:`fpca.io.arm`) back as BVH, and scenes of several.

A generated motion is an array ``(n_frames, 4)`` in rad: the upper arm's rotation relative to its parent as
intrinsic Euler angles in ``ArmJoints.shoulder_order``, and the elbow flexion. It is written into a reference
recording: every other channel comes from the reference (resampled in time to the generated length), the upper
arm's rotation channels from the shoulder angles, and the forearm joint's rotation channels from a hinge model
of the elbow,

    R_elbow = R_axis(a, theta) @ R_align,

where ``R_align`` is the minimal rotation taking the hand joint's offset direction onto the upper-arm segment
direction (so that theta = 0 is a straight arm) and ``a`` is the hinge axis, perpendicular to the upper-arm
segment, in the upper arm's frame. The flexion :func:`fpca.io.arm.elbow_flexion` reads back is then theta
exactly (theta in [0, pi]). The forearm twist and the elbow's adduction are not represented (4 DOF), so the
hand lands close to, not exactly on, the recorded hand when the DOF are a recording's own.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.arm import ArmJoints, ArmSelection, resolve_arm, shoulder_from_dof
from fpca.io.bvh import POSITION_CHANNELS, ROTATION_CHANNELS, BvhMotion, Joint, Skeleton, write_bvh

BENT_ELBOW = np.radians(10.0)  # frames bent less than this say little about the hinge axis
MIN_AXIS_SINE = 1e-3  # a hinge axis within 0.06 deg of the upper arm defines no bending plane
SCENE_ROOT = "Scene"
SCENE_CHANNELS = POSITION_CHANNELS + ("Zrotation", "Xrotation", "Yrotation")


# --------------------------------------------------------------------------------------------- one arm motion


def motion_with_arm_dof(reference: BvhMotion, dof: ArrayLike, arm: ArmJoints | str | ArmSelection | None = None, *,
                        frame_time: float | None = None, hinge_axis: ArrayLike | None = None) -> BvhMotion:
    """A motion on the reference's skeleton whose arm follows the given 4 DOF.

    Parameters
    ----------
    reference : BvhMotion
        Recording that supplies the skeleton and every channel other than the arm's rotations.
    dof : array, shape (n_frames, 4), rad
        Shoulder Euler angles (order ``arm.shoulder_order``) and elbow flexion, as :func:`fpca.io.arm.arm_dof`.
    arm : ArmJoints (a left arm's with its ``mirror``), preset name, ``"S,U,F,H"`` or None (the right arm found
        by the skeleton, :mod:`fpca.io.skeleton`)
    frame_time : float, seconds, optional
        Frame time of the result; the reference's when None.
    hinge_axis : array, shape (3,), optional
        Elbow hinge axis in the upper arm's frame; estimated from the reference when None
        (:func:`estimate_hinge_axis`). Positive flexion turns the forearm about it by the right-hand rule.

    Returns
    -------
    BvhMotion with ``n_frames`` frames: the reference's channels resampled over normalised time (Euler angles
    unwrapped in degrees first), the upper arm's and forearm's rotation channels replaced. Rotation channels
    of the arm are continuous over time (unwrapped), in degrees.
    """
    chain = resolve_arm(reference, arm)
    angles = _checked_dof(dof, reference.source)
    if frame_time is None:
        frame_time = reference.frame_time
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise InputError(f"frame time must be positive and finite, got {frame_time}", field="frame_time")
    axis = estimate_hinge_axis(reference, chain) if hinge_axis is None else _checked_axis(hinge_axis)
    base = resample_motion(reference, angles.shape[0])
    base = replace(base, frame_time=float(frame_time))
    shoulder = shoulder_from_dof(angles[:, :3], chain)
    elbow = hinge_rotations(base, chain, angles[:, 3], axis)
    frames = np.array(base.frames)
    _set_rotation_channels(frames, base, chain.upper_arm, shoulder)
    _set_rotation_channels(frames, base, chain.forearm, elbow)
    return base.with_frames(frames)


def write_arm_bvh(path: str | Path, reference: BvhMotion, dof: ArrayLike,
                  arm: ArmJoints | str | ArmSelection | None = None, *,
                  frame_time: float | None = None, hinge_axis: ArrayLike | None = None,
                  precision: int = 8) -> Path:
    """Write :func:`motion_with_arm_dof` to ``path`` (``.bvh`` or ``.bvh.gz``) atomically.

    ``precision`` is the number of decimals of every channel value (degrees and the file's length unit).
    """
    motion = motion_with_arm_dof(reference, dof, arm, frame_time=frame_time, hinge_axis=hinge_axis)
    return write_bvh(motion, path, precision=precision)


def resample_motion(motion: BvhMotion, n_frames: int) -> BvhMotion:
    """The motion's channels linearly interpolated to ``n_frames`` over normalised time [0, 1].

    Rotation channels are unwrapped (period 360 deg) before interpolating, so a channel crossing +-180 deg
    is not swept the long way round; the result keeps them unwrapped.
    """
    if n_frames < 1:
        raise InputError(f"need at least one frame, got {n_frames}", field="n_frames")
    values = np.array(motion.frames)
    rot_cols = [motion.skeleton.columns[i] + k for i, j in enumerate(motion.skeleton.joints)
                for k, c in enumerate(j.channels) if c in ROTATION_CHANNELS]
    values[:, rot_cols] = np.unwrap(values[:, rot_cols], period=360.0, axis=0)
    t_old = np.linspace(0.0, 1.0, motion.n_frames)
    t_new = np.linspace(0.0, 1.0, n_frames)
    out = np.column_stack([np.interp(t_new, t_old, col) for col in values.T])
    return motion.with_frames(out.reshape(n_frames, motion.skeleton.n_channels))


# --------------------------------------------------------------------------------------------- elbow hinge


def arm_segments(motion: BvhMotion, arm: ArmJoints) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Upper-arm segment, hand offset and forearm segment per frame, each (n_frames, 3), in the upper arm's frame
    (the hand offset in the forearm's own frame), in the file's length unit."""
    sk = motion.skeleton
    upper = motion.local_translations(sk.index(arm.forearm))
    hand = motion.local_translations(sk.index(arm.hand))
    forearm = motion.local_rotations(arm.forearm).apply(hand)
    return upper, hand, forearm


def estimate_hinge_axis(reference: BvhMotion, arm: ArmJoints | str | ArmSelection | None = None) -> FloatArray:
    """The elbow's mean bending axis in the upper arm's frame, shape (3,), unit length.

    Mean over frames bent more than 10 deg of the normalised ``upper x forearm``, made perpendicular to the
    mean upper-arm direction; rotating the upper-arm direction about it by a positive angle bends the arm the
    way the reference bends.
    """
    chain = resolve_arm(reference, arm)
    upper, _, forearm = arm_segments(reference, chain)
    cross = np.cross(upper, forearm)
    sin = np.linalg.norm(cross, axis=1)
    bend = np.arctan2(sin, np.einsum("ij,ij->i", upper, forearm))
    bent = bend > BENT_ELBOW
    if not bent.any():
        raise InputError(f"the reference's elbow never bends more than 10 deg (max {np.degrees(bend.max()):.1f}); "
                         "pass hinge_axis", source=reference.source, field="hinge_axis")
    mean = (cross[bent] / sin[bent, None]).mean(axis=0)
    direction = _unit(upper.mean(axis=0))
    axis = mean - direction * (mean @ direction)
    norm = np.linalg.norm(axis)
    if norm < MIN_AXIS_SINE:
        raise InputError("the reference's bending axes cancel out; pass hinge_axis", source=reference.source,
                         field="hinge_axis")
    return np.asarray(axis / norm, dtype=np.float64)


def hinge_rotations(motion: BvhMotion, arm: ArmJoints, flexion: FloatArray, axis: FloatArray) -> Rotation:
    """Forearm rotations (relative to the upper arm) bending the elbow by ``flexion`` (rad, (n_frames,)).

    The axis is made perpendicular to each frame's upper-arm segment, so the flexion read back is exact.
    """
    upper, hand, _ = arm_segments(motion, arm)
    u = _unit_rows(upper, "upper-arm segment", motion.source)
    a = axis[None, :] - u * (u @ axis)[:, None]
    a_norm = np.linalg.norm(a, axis=1)
    if np.any(a_norm < MIN_AXIS_SINE):
        raise InputError("hinge axis is parallel to the upper-arm segment", field="hinge_axis")
    a /= a_norm[:, None]
    align = _minimal_rotations(_unit_rows(hand, "forearm segment", motion.source), u, a)
    return Rotation.from_rotvec(a * flexion[:, None]) * align


def _minimal_rotations(src: FloatArray, dst: FloatArray, fallback_axis: FloatArray) -> Rotation:
    """Per row, the smallest rotation taking unit ``src`` onto unit ``dst`` (half turn about the fallback axis,
    perpendicular to ``dst``, when they are opposite)."""
    cross = np.cross(src, dst)
    sin = np.linalg.norm(cross, axis=1)
    angle = np.arctan2(sin, np.einsum("ij,ij->i", src, dst))
    axis = np.where(sin[:, None] > 1e-12, cross / np.maximum(sin, 1e-300)[:, None], fallback_axis)
    return Rotation.from_rotvec(axis * angle[:, None])


# --------------------------------------------------------------------------------------------- scenes


def side_by_side(motions: Mapping[str, BvhMotion], spacing: float = 80.0, axis: int = 0) -> BvhMotion:
    """One BVH motion showing several skeletons next to each other.

    Parameters
    ----------
    motions : mapping name -> BvhMotion, ordered; all with the same number of frames
    spacing : float, file length unit
        Distance between neighbouring skeletons; the k-th (from 0) is moved by ``k * spacing``.
    axis : 0, 1 or 2
        World axis (X, Y, Z) along which they are laid out.

    Returns
    -------
    BvhMotion whose root ``Scene`` (6 channels, all zero) has each motion's root(s) as children, joints
    renamed ``{name}_{joint}`` (name reduced to letters, digits and underscores). The frame time is the first
    motion's.
    """
    if not motions:
        raise InputError("side_by_side needs at least one motion", field="motions")
    if axis not in (0, 1, 2):
        raise InputError(f"axis must be 0, 1 or 2, got {axis}", field="axis")
    if not np.isfinite(spacing):
        raise InputError(f"spacing must be finite, got {spacing}", field="spacing")
    _check_same_length(motions)
    prefixes = _prefixes(list(motions))
    joints = [Joint(SCENE_ROOT, -1, (0.0, 0.0, 0.0), SCENE_CHANNELS)]
    blocks = [np.zeros((next(iter(motions.values())).n_frames, len(SCENE_CHANNELS)))]
    for k, (prefix, motion) in enumerate(zip(prefixes, motions.values(), strict=True)):
        shift = np.zeros(3)
        shift[axis] = k * spacing
        sub_joints, sub_frames = _shifted_skeleton(motion, prefix, shift, first_index=len(joints))
        joints.extend(sub_joints)
        blocks.append(sub_frames)
    first = next(iter(motions.values()))
    return BvhMotion(skeleton=Skeleton(tuple(joints)), frames=np.hstack(blocks), frame_time=first.frame_time,
                     source="side_by_side(" + ", ".join(motions) + ")")


def _shifted_skeleton(motion: BvhMotion, prefix: str, shift: FloatArray,
                      first_index: int) -> tuple[list[Joint], FloatArray]:
    """The motion's joints renamed and re-parented under the scene root, its roots moved by ``shift``."""
    frames = np.array(motion.frames)
    joints = []
    for i, j in enumerate(motion.skeleton.joints):
        parent = 0 if j.parent < 0 else j.parent + first_index
        offset = j.offset
        if j.parent < 0:
            start = motion.skeleton.columns[i]
            position_cols = {c: start + k for k, c in enumerate(j.channels) if c in POSITION_CHANNELS}
            offset_list = list(j.offset)
            for d, name in enumerate(POSITION_CHANNELS):
                if name in position_cols:
                    frames[:, position_cols[name]] += shift[d]
                else:
                    offset_list[d] += float(shift[d])
            offset = (offset_list[0], offset_list[1], offset_list[2])
        joints.append(replace(j, name=prefix + j.name, parent=parent, offset=offset))
    return joints, frames


def _prefixes(names: list[str]) -> list[str]:
    prefixes = [re.sub(r"[^A-Za-z0-9_]", "_", n) + "_" for n in names]
    if any(p == "_" for p in prefixes):
        raise InputError("side_by_side: every motion needs a non-empty name", field="motions")
    if len(set(prefixes)) != len(prefixes):
        raise InputError(f"side_by_side: names {names} are not distinct once reduced to letters, digits and "
                         f"underscores ({prefixes})", field="motions")
    return prefixes


def _check_same_length(motions: Mapping[str, BvhMotion]) -> None:
    counts = {name: m.n_frames for name, m in motions.items()}
    first_name, first_count = next(iter(counts.items()))
    odd = {name: n for name, n in counts.items() if n != first_count}
    if odd:
        listed = ", ".join(f"{name!r} has {n}" for name, n in odd.items())
        raise InputError(f"side_by_side needs equal frame counts: {first_name!r} has {first_count}, {listed}",
                         field="motions")


# --------------------------------------------------------------------------------------------- helpers


def _set_rotation_channels(frames: FloatArray, motion: BvhMotion, joint: str, rot: Rotation) -> None:
    """Write per-frame rotations into a joint's Euler channels (its own order, degrees, unwrapped)."""
    start, channels = motion.channels_of(joint)
    cols = [start + k for k, c in enumerate(channels) if c in ROTATION_CHANNELS]
    if len(cols) != 3:
        raise InputError(f"joint {joint!r} has no rotation channels to write the arm into",
                         source=motion.source, field=joint)
    order = "".join(channels[c - start][0] for c in cols)
    frames[:, cols] = np.unwrap(rot.as_euler(order, degrees=True), period=360.0, axis=0)


def _checked_dof(dof: ArrayLike, source: str) -> FloatArray:
    try:
        arr = np.asarray(dof, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("arm DOF must be a numeric array of shape (n_frames, 4)", field="dof") from None
    if arr.ndim != 2 or arr.shape[1] != 4 or arr.shape[0] < 1:
        raise InputError(f"arm DOF must have shape (n_frames, 4), got {arr.shape}", field="dof")
    bad = ~np.isfinite(arr)
    if bad.any():
        frame, col = np.argwhere(bad)[0]
        raise InputError(f"arm DOF value at frame {frame}, column {col} is {arr[frame, col]}", field="dof")
    return arr


def _checked_axis(axis: ArrayLike) -> FloatArray:
    try:
        arr = np.asarray(axis, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("hinge axis must be 3 numbers", field="hinge_axis") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.linalg.norm(arr) < 1e-12:
        raise InputError(f"hinge axis must be a finite non-zero 3-vector, got {arr!r}", field="hinge_axis")
    return arr / np.linalg.norm(arr)


def _unit(v: FloatArray) -> FloatArray:
    return np.asarray(v / np.linalg.norm(v), dtype=np.float64)


def _unit_rows(v: FloatArray, what: str, source: str) -> FloatArray:
    norm = np.linalg.norm(v, axis=1)
    if np.any(norm < 1e-12):
        raise InputError(f"{what} has zero length", source=source)
    return np.asarray(v / norm[:, None], dtype=np.float64)
