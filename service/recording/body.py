"""Bodies in 3D: the recorded BVH skeleton and NAO's right arm, posed or animated along the ``frame`` timeline.

A skeleton is drawn as one two-point line strip per bone (parent joint -> joint), every frame's strips sent in
one ``send_columns`` call; the hand (wrist joint) is a point of its own so readers can check it against forward
kinematics. Side-by-side layouts move whole bodies with a static ``Transform3D`` on their parent entity, so the
logged positions stay those forward kinematics gives.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from fpca.arrays import FloatArray
from fpca.io.arm import ArmJoints, vertical_axis
from fpca.io.arm_export import motion_with_arm_dof
from fpca.io.bvh import BvhMotion, forward_kinematics
from fpca.motion import Trial
from fpca.postures import PrincipalPostures
from fpca.robot import nao
from service.recording.stream import GREY, Colour, time_columns

BONE_RADIUS_CM = 0.8
NAO_RADIUS_MM = 6.0
NAO_SPACING_MM = 450.0  # between the arms of a row (one per method), along -Y
POSTURE_SPACING_CM = 80.0
PLUS, MINUS = (255, 127, 14), (31, 119, 180)


def skeleton_of(trial: Trial) -> tuple[BvhMotion, ArmJoints] | None:
    """The trial's BVH motion and arm joints (``meta``), or None for trials without a skeleton."""
    motion, arm = trial.meta.get("bvh"), trial.meta.get("arm")
    if isinstance(motion, BvhMotion) and isinstance(arm, ArmJoints):
        return motion, arm
    return None


def joint_positions(motion: BvhMotion) -> FloatArray:
    """Every joint's global position, shape (n_frames, n_joints, 3), in the file's length unit."""
    positions = forward_kinematics(motion)
    return np.stack([positions[j.name] for j in motion.skeleton.joints], axis=1)


def bones(motion: BvhMotion) -> list[tuple[int, int]]:
    """(parent, child) joint indices of every bone of non-zero rest length."""
    return [(j.parent, i) for i, j in enumerate(motion.skeleton.joints)
            if j.parent >= 0 and float(np.linalg.norm(j.offset)) > 0.0]


def bone_strips(motion: BvhMotion, positions: FloatArray) -> FloatArray:
    """The bones as strips, shape (n_frames, n_bones, 2, 3)."""
    pairs = np.array(bones(motion))
    return np.stack([positions[:, pairs[:, 0]], positions[:, pairs[:, 1]]], axis=2)


def _centred(positions: FloatArray, motion: BvhMotion) -> FloatArray:
    """Positions with the root's horizontal start position at the origin (vertical axis kept)."""
    shift = positions[0, 0].copy()
    shift[vertical_axis(motion)] = 0.0
    centred: FloatArray = positions - shift
    return centred


def log_skeleton_animation(rec: rr.RecordingStream, entity: str, motion: BvhMotion, arm: ArmJoints,
                           body_colour: Colour, frame_rate: float | None = None) -> FloatArray:
    """The skeleton of ``motion`` moving along ``frame`` (and ``t``, ``phase``), its hand as a point and the
    hand's whole path as a static strip. Positions as forward kinematics gives them (the file's unit).

    Returns
    -------
    The hand positions logged, shape (n_frames, 3).
    """
    positions = joint_positions(motion)
    n = motion.n_frames
    strips = bone_strips(motion, positions)
    indexes = time_columns(np.arange(n), n, frame_rate)
    rec.log(f"{entity}/bones", rr.LineStrips3D.from_fields(colors=[body_colour], radii=BONE_RADIUS_CM), static=True)
    rec.send_columns(f"{entity}/bones", indexes=indexes,
                     columns=rr.LineStrips3D.columns(strips=list(strips.reshape(-1, 2, 3)))
                     .partition([strips.shape[1]] * n))
    hand = positions[:, motion.skeleton.index(arm.hand)]
    rec.log(f"{entity}/hand", rr.Points3D.from_fields(colors=[body_colour], radii=2.5 * BONE_RADIUS_CM), static=True)
    rec.send_columns(f"{entity}/hand", indexes=indexes,
                     columns=rr.Points3D.columns(positions=hand).partition([1] * n))
    rec.log(f"{entity}/hand_path", rr.LineStrips3D([hand], colors=[body_colour], radii=0.4 * BONE_RADIUS_CM),
            static=True)
    return hand


def log_trial_bodies(rec: rr.RecordingStream, base: str, trial: Trial, trajectories: Mapping[str, FloatArray | None],
                     colours: Mapping[str, Colour], spacing: float = POSTURE_SPACING_CM) -> dict[str, FloatArray]:
    """The trial's own skeleton moving with each trajectory (n_frames, 4 arm DOF, rad; None: the recording as it
    is), side by side along X.

    Each body's entity is moved (``Transform3D``) so its root starts at X = i * spacing, Z = 0.

    Returns
    -------
    method -> hand positions logged (n_frames, 3), in the recording's unit, as forward kinematics gives them.
    """
    found = skeleton_of(trial)
    if found is None:
        return {}
    motion, arm = found
    rec.log(base, rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
    hands = {}
    start = joint_positions(motion.with_frames(motion.frames[:1]))[0, 0]
    start[vertical_axis(motion)] = 0.0
    for i, (method, dof) in enumerate(trajectories.items()):
        entity = f"{base}/{rr.escape_entity_path_part(method)}"
        rec.log(entity, rr.Transform3D(translation=np.array([i * spacing, 0.0, 0.0]) - start), static=True)
        rec.log(f"{entity}/name", rr.Points3D([start + [0.0, 200.0, 0.0]], labels=[method], radii=0.1,
                                               show_labels=True, colors=[colours[method]]), static=True)
        moved = motion_with_arm_dof(motion, dof, arm) if dof is not None else motion
        hands[method] = log_skeleton_animation(rec, entity, moved, arm, colours[method], trial.frame_rate)
    return hands


def log_posture_skeletons(rec: rr.RecordingStream, base: str, postures: PrincipalPostures, trial: Trial) -> None:
    """Each principal posture on the skeleton: the mean pose (grey) and mean +/- 2 sd along the posture (orange /
    blue), one posture beside the next along X; the arm DOF go through the trial's own skeleton (its first frame)."""
    found = skeleton_of(trial)
    if found is None:
        return
    motion, arm = found
    still = motion.with_frames(motion.frames[:1])
    rec.log(base, rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
    mean = np.asarray(postures.mean_posture_)
    for k, (direction, variance) in enumerate(zip(postures.postures_, postures.explained_variance_, strict=True)):
        group = f"{base}/posture_{k}"
        rec.log(group, rr.Transform3D(translation=[k * POSTURE_SPACING_CM, 0.0, 0.0]), static=True)
        sd = float(np.sqrt(max(variance, 0.0)))
        arm_bones = [b for b, (_, child) in enumerate(bones(still))
                     if still.skeleton.joints[child].name in (arm.upper_arm, arm.forearm, arm.hand)]
        for pose, dof, body_colour in (("mean", mean, GREY), ("plus", mean + 2 * sd * direction, PLUS),
                                       ("minus", mean - 2 * sd * direction, MINUS)):
            posed = motion_with_arm_dof(still, dof[None, :], arm)
            positions = _centred(joint_positions(posed), posed)
            strips = bone_strips(posed, positions)[0]
            if pose != "mean":  # the body is the same: only the arm moves along the posture
                strips = strips[arm_bones]
            rec.log(f"{group}/{pose}", rr.LineStrips3D(list(strips), colors=[body_colour], radii=BONE_RADIUS_CM),
                    static=True)
        rec.log(f"{group}/name", rr.Points3D([[0.0, 200.0, 0.0]], labels=[f"posture {k + 1}"], radii=0.1,
                                             show_labels=True), static=True)


def posture_eye(n_postures: int, spacing_cm: float = POSTURE_SPACING_CM) -> rrb.EyeControls3D:
    """A camera that frames :func:`log_posture_skeletons`' row (Y up, cm): in front of the row's middle, a little
    to the side and above, far enough that every arm at +/- 2 sd stays in view (the viewer's default eye, fitted
    to the bodies' bounding box, cut the outer arms off)."""
    middle = (n_postures - 1) * spacing_cm / 2
    reach = 130.0  # a body's half-width with an arm out at 2 sd, with a margin
    distance = max(350.0, (middle + reach) / math.tan(math.radians(30)))  # 60 deg view
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=[middle + 0.25 * distance, 140.0, distance],
                             look_target=[middle, 90.0, 0.0], eye_up=[0.0, 1.0, 0.0])


# ----------------------------------------------------------------------------------------------- NAO


def nao_chain(q: FloatArray, arm: nao.NaoArm = nao.NAO_RIGHT) -> FloatArray:
    """Torso centre, shoulder, elbow, wrist and hand of NAO's arm per frame, shape (n_frames, 5, 3), mm."""
    fk = nao.forward_kinematics(q, arm)
    torso = np.zeros_like(fk["shoulder"])
    return np.stack([torso, fk["shoulder"], fk["elbow"], fk["wrist"], fk["hand"]], axis=1)


def log_nao_animation(rec: rr.RecordingStream, entity: str, q: FloatArray, body_colour: Colour,
                      frame_rate: float | None = None) -> FloatArray:
    """NAO's right arm following joint angles ``q`` (n_frames, 4), rad, along the timelines, with a static torso
    and the hand path (mm, torso frame, Z up).

    Returns
    -------
    The hand positions logged, shape (n_frames, 3), mm.
    """
    chain = nao_chain(q)
    n = chain.shape[0]
    indexes = time_columns(np.arange(n), n, frame_rate)
    shoulder = chain[0, 1]
    rec.log(f"{entity}/torso", rr.LineStrips3D(
        [[[0.0, 0.0, -100.0], [0.0, 0.0, shoulder[2]], [0.0, 0.0, shoulder[2] + 120.0]],
         [[0.0, shoulder[1], shoulder[2]], [0.0, -shoulder[1], shoulder[2]]]], colors=[GREY], radii=NAO_RADIUS_MM),
        static=True)
    rec.log(f"{entity}/arm", rr.LineStrips3D.from_fields(colors=[body_colour], radii=NAO_RADIUS_MM), static=True)
    rec.send_columns(f"{entity}/arm", indexes=indexes,
                     columns=rr.LineStrips3D.columns(strips=list(chain[:, 1:])).partition([1] * n))
    hand = chain[:, 4]
    rec.log(f"{entity}/hand", rr.Points3D.from_fields(colors=[body_colour], radii=2.0 * NAO_RADIUS_MM), static=True)
    rec.send_columns(f"{entity}/hand", indexes=indexes, columns=rr.Points3D.columns(positions=hand).partition([1] * n))
    rec.log(f"{entity}/hand_path", rr.LineStrips3D([hand], colors=[body_colour], radii=0.4 * NAO_RADIUS_MM),
            static=True)
    return hand


def nao_eye(n_bodies: int, spacing_mm: float = NAO_SPACING_MM) -> rrb.EyeControls3D:
    """A camera that frames ``n_bodies`` NAO arms (:func:`log_nao_bodies`): in front of the row, to the robot's
    right and above, looking at the row's middle, far enough for every arm's reach (mm, Z up). The viewer's
    default eye looks from wherever the bounding box suggests and cut the arms off."""
    middle = -(n_bodies - 1) * spacing_mm / 2
    reach = 350.0  # an arm's reach beside its torso, with a margin
    distance = max(800.0, ((n_bodies - 1) * spacing_mm / 2 + reach) / math.tan(math.radians(30)))  # 60 deg view
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=[distance, middle - 0.3 * distance, 0.35 * distance],
                             look_target=[100.0, middle, 100.0], eye_up=[0.0, 0.0, 1.0])


def log_nao_bodies(rec: rr.RecordingStream, base: str, trajectories: Mapping[str, FloatArray],
                   colours: Mapping[str, Colour], frame_rate: float | None, spacing_mm: float = NAO_SPACING_MM
                   ) -> dict[str, FloatArray]:
    """NAO's arm moving with each trajectory (n_frames, 4 NAO joints, rad), side by side along -Y (mm)."""
    rec.log(base, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    hands = {}
    for i, (method, q) in enumerate(trajectories.items()):
        entity = f"{base}/{rr.escape_entity_path_part(method)}"
        rec.log(entity, rr.Transform3D(translation=[0.0, -i * spacing_mm, 0.0]), static=True)
        rec.log(f"{entity}/name", rr.Points3D([[0.0, 0.0, 330.0]], labels=[method], radii=1.0, show_labels=True,
                                               colors=[colours[method]]), static=True)
        hands[method] = log_nao_animation(rec, entity, q, colours[method], frame_rate)
    return hands
