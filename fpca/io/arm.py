"""The arm's 4 DOF from a BVH skeleton: three shoulder rotations and the elbow flexion angle.

Shoulder parameterisation
-------------------------
The shoulder DOF are the rotation of the upper-arm joint relative to its parent (the clavicle /
shoulder joint), re-expressed as intrinsic Euler angles in ``ArmJoints.shoulder_order`` and unwrapped
over time. Raw BVH channels are often in an order whose singularity (middle angle at +-90 deg) lies inside
the recorded range of motion: the Bandai upper arm is stored as Z-X-Y and passes X near -80 deg during a
raise, where Z and Y trade off and jump by up to 50 deg between frames although the arm moves smoothly.
Re-expressed as X-Y-Z (the bone lies along the local X axis, so the first angle is the twist about the
parent's X axis), the middle angle stays within +-58 deg on every shared raise, and a frame-to-frame change
of the Euler angles is never more than 1.5x the true (geodesic) rotation step. :func:`choose_shoulder_order`
picks the order with the widest margin from gimbal lock for other data.

Elbow
-----
The elbow angle is the flexion between the upper-arm segment (shoulder -> elbow joint) and the forearm
segment (elbow -> wrist joint): 0 rad when straight. It is computed in the upper arm's frame, so it does
not depend on anything above the shoulder.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.bvh import BvhMotion, Skeleton, read_bvh
from fpca.io.skeleton import compact_name
from fpca.motion import Trial

if TYPE_CHECKING:
    from fpca.io.skeleton import ArmFinding

TAIT_BRYAN_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@dataclass(frozen=True)
class ArmJoints:
    """Joint names of one arm chain and the shoulder's Euler order.

    ``shoulder`` is the parent of ``upper_arm`` (clavicle); ``forearm`` is the elbow joint; ``hand`` the wrist.
    ``mirror`` (left arms) is the reflection ``S`` (diagonal of +-1) that turns the arm's rotations into the
    right arm's convention, ``S R S`` (:func:`fpca.io.skeleton.mirror_reflection`); None for no mirroring.
    """

    shoulder: str
    upper_arm: str
    forearm: str
    hand: str
    side: str = "right"
    shoulder_order: str = "XYZ"
    mirror: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.shoulder_order not in TAIT_BRYAN_ORDERS:
            raise InputError(f"shoulder_order must be one of {TAIT_BRYAN_ORDERS}", field="shoulder_order")
        if self.side not in SIDES:
            raise InputError(f"side must be 'right' or 'left', got {self.side!r}", field="side")

    @property
    def joints(self) -> tuple[str, str, str, str]:
        return (self.shoulder, self.upper_arm, self.forearm, self.hand)

    @property
    def dof_names(self) -> tuple[str, str, str, str]:
        o, s = self.shoulder_order, self.side
        return (f"shoulder_{o[0].lower()}_{s}", f"shoulder_{o[1].lower()}_{s}", f"shoulder_{o[2].lower()}_{s}",
                f"elbow_flexion_{s}")


SIDES = ("right", "left")
BANDAI_RIGHT = ArmJoints("Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R", "right")
BANDAI_LEFT = ArmJoints("Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L", "left")
CMU_RIGHT = ArmJoints("RightShoulder", "RightArm", "RightForeArm", "RightHand", "right")
CMU_LEFT = ArmJoints("LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "left")
ARM_PRESETS = {"bandai-right": BANDAI_RIGHT, "bandai-left": BANDAI_LEFT, "cmu-right": CMU_RIGHT,
               "cmu-left": CMU_LEFT}
ARM_PRESET_FAMILIES = ("bandai", "cmu")


@dataclass(frozen=True)
class ArmSelection:
    """How to find the arm in a recording: ``arm`` (None: by the skeleton; a preset name such as ``bandai`` or
    ``cmu-left``; ``"SHOULDER,UPPER_ARM,FOREARM,HAND"`` joint names; or :class:`ArmJoints`), the ``side``, and
    the length ``unit`` (None: detected from the arm's size; see :mod:`fpca.io.rig_units`)."""

    arm: ArmJoints | str | None = None
    side: str = "right"
    unit: str | None = None

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise InputError(f"side must be 'right' or 'left', got {self.side!r}", field="side")
        if self.unit is not None:
            from fpca.io.rig_units import check_unit

            check_unit(self.unit)


@dataclass(frozen=True)
class ArmLocation:
    """The arm found in a recording: the joints, how (``"names"`` given, ``"geometry"`` or ``"names"`` for
    the side when searched), the evidence in words and warnings."""

    joints: ArmJoints
    found_by: str
    reasons: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    finding: ArmFinding | None = None


def _match_joint(sk: Skeleton, name: str, source: str) -> str:
    """The skeleton's joint called ``name``: exactly, else ignoring namespace and case (if unique)."""
    if name in sk.names:
        return name
    wanted = compact_name(name)
    matches = [n for n in sk.names if compact_name(n) == wanted]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise InputError(f"arm joint {name!r} matches several joints ({', '.join(matches)}); give the exact name",
                         source=source, field="arm")
    raise InputError(f"arm joint {name!r} not in the skeleton", source=source, field="arm")


def _named_arm(motion: BvhMotion, arm: ArmJoints | str, side: str) -> ArmJoints:
    """The chain given by names (ArmJoints, preset name or ``"S,U,F,H"``), checked joint by joint."""
    sk = motion.skeleton
    if isinstance(arm, str):
        key = arm.strip()
        if "," in key:
            parts = [p.strip() for p in key.split(",")]
            if len(parts) != 4 or not all(parts):
                raise InputError(f"--arm needs 4 joint names SHOULDER,UPPER_ARM,FOREARM,HAND, got {arm!r}",
                                 field="arm")
            s, u, f, h = (_match_joint(sk, p, motion.source) for p in parts)
            chain = ArmJoints(s, u, f, h, side=side)
        else:
            preset = key.lower() if key.lower() in ARM_PRESETS else f"{key.lower()}-{side}"
            if preset not in ARM_PRESETS:
                raise InputError(f"unknown arm preset {arm!r}; known: {', '.join(sorted(ARM_PRESETS))} (or "
                                 f"{', '.join(ARM_PRESET_FAMILIES)} with --side), or SHOULDER,UPPER_ARM,FOREARM,HAND",
                                 field="arm")
            chain = ARM_PRESETS[preset]
    else:
        chain = arm
    names = set(sk.names)
    missing = [j for j in chain.joints if j not in names]
    if missing:
        raise InputError(f"arm joint missing: {'/'.join(chain.joints)} lacks {', '.join(missing)} "
                         "(choose the chain with --arm SHOULDER,UPPER_ARM,FOREARM,HAND)", source=motion.source)
    for parent, child in zip(chain.joints, chain.joints[1:], strict=False):
        if sk.joints[sk.index(child)].parent != sk.index(parent):
            raise InputError(f"{child!r} is not a child of {parent!r}", source=motion.source, field="arm")
    return chain


def locate_arm(motion: BvhMotion, selection: ArmSelection | None = None) -> ArmLocation:
    """The arm chain of a recording with its side's mirror set, and why it was chosen."""
    from fpca.io.skeleton import find_arm

    sel = selection or ArmSelection()
    if sel.arm is None:
        finding = find_arm(motion, sel.side)
        sk = motion.skeleton
        limb = finding.limb
        chain = ArmJoints(sk.joints[limb.shoulder].name, sk.joints[limb.upper_arm].name,
                          sk.joints[limb.forearm].name, sk.joints[limb.hand].name, side=sel.side)
        location = ArmLocation(chain, finding.found_by, finding.reasons, finding.warnings, finding)
    else:
        side = sel.arm.side if isinstance(sel.arm, ArmJoints) else sel.side
        if isinstance(sel.arm, str) and sel.arm.strip().lower() in ARM_PRESETS:
            side = ARM_PRESETS[sel.arm.strip().lower()].side
        chain = _named_arm(motion, sel.arm, side)
        location = ArmLocation(chain, "names", (f"given: {', '.join(chain.joints)}",))
    if chain.side == "left" and chain.mirror is None:
        chain = replace(chain, mirror=_left_mirror(motion, chain, location.finding))
        location = replace(location, joints=chain)
    return location


def _left_mirror(motion: BvhMotion, chain: ArmJoints, finding: ArmFinding | None) -> tuple[float, float, float]:
    from fpca.io.skeleton import ArmDetectionError, Limb, find_arm, mirror_reflection

    sk = motion.skeleton
    idx = [sk.index(n) for n in chain.joints]
    left = finding.limb if finding is not None else Limb(idx[0], idx[1], idx[2], idx[3], sk.joints[idx[0]].parent,
                                                          0.0, 0.0)
    right = finding.counterpart if finding is not None else None
    if right is None:
        try:
            right = find_arm(motion, "right").limb
        except ArmDetectionError:
            right = None
    if left.branch < 0:
        left = replace(left, branch=idx[0])
    return mirror_reflection(motion, left, right)


def resolve_arm(motion: BvhMotion, arm: ArmJoints | str | ArmSelection | None = None,
                side: str = "right") -> ArmJoints:
    """The arm chain to use: given (ArmJoints, a preset name, ``"S,U,F,H"``, a selection), or found by the skeleton."""
    return locate_arm(motion, arm if isinstance(arm, ArmSelection) else ArmSelection(arm, side)).joints


def _mirrored(rot: Rotation, mirror: tuple[float, float, float] | None) -> Rotation:
    """``S R S`` for the reflection ``S = diag(mirror)`` (its own inverse), or ``R``."""
    if mirror is None:
        return rot
    s = np.diag(np.asarray(mirror, dtype=np.float64))
    return Rotation.from_matrix(s @ rot.as_matrix() @ s)


def shoulder_rotations(motion: BvhMotion, arm: ArmJoints) -> Rotation:
    """Upper-arm rotation relative to its parent joint, per frame (a left arm's mirrored into the right's)."""
    return _mirrored(motion.local_rotations(arm.upper_arm), arm.mirror)


def shoulder_from_dof(angles: FloatArray, arm: ArmJoints) -> Rotation:
    """The upper arm's rotations in the arm's own joint frames from shoulder DOF (rad, (n_frames, 3))."""
    return _mirrored(Rotation.from_euler(arm.shoulder_order, angles), arm.mirror)


def euler_unwrapped(rot: Rotation, order: str) -> FloatArray:
    """Intrinsic Euler angles (rad), unwrapped along time, shape (n_frames, 3)."""
    angles: FloatArray = np.unwrap(rot.as_euler(order.upper()), axis=0)
    return angles


def elbow_flexion(motion: BvhMotion, arm: ArmJoints) -> FloatArray:
    """Angle between upper-arm and forearm segments (rad, 0 = straight), shape (n_frames,)."""
    sk = motion.skeleton
    upper = motion.local_translations(sk.index(arm.forearm))  # elbow position in the upper arm's frame
    forearm_local = motion.local_translations(sk.index(arm.hand))  # wrist in the forearm's frame
    forearm = motion.local_rotations(arm.forearm).apply(forearm_local)
    cross = np.linalg.norm(np.cross(upper, forearm), axis=1)
    dot = np.einsum("ij,ij->i", upper, forearm)
    angle: FloatArray = np.arctan2(cross, dot)
    return angle


def gimbal_margin(rot: Rotation, order: str) -> float:
    """Smallest distance (rad) of the middle Euler angle from +-pi/2 over all frames."""
    middle = rot.as_euler(order.upper())[:, 1]
    return float(np.pi / 2 - np.max(np.abs(middle)))


def choose_shoulder_order(rotations: Iterable[Rotation]) -> str:
    """The Tait-Bryan order whose singularity lies farthest from every recorded shoulder rotation."""
    rots = list(rotations)
    if not rots:
        raise InputError("no shoulder rotations to choose an Euler order from")
    margins = {o: min(gimbal_margin(r, o) for r in rots) for o in TAIT_BRYAN_ORDERS}
    return max(margins, key=lambda o: margins[o])


def arm_dof(motion: BvhMotion, arm: ArmJoints | str | None = None, side: str = "right") -> FloatArray:
    """The 4 arm DOF per frame, shape (n_frames, 4), rad: shoulder Euler angles (unwrapped), elbow flexion."""
    chain = resolve_arm(motion, arm, side)
    shoulder = euler_unwrapped(shoulder_rotations(motion, chain), chain.shoulder_order)
    return np.column_stack([shoulder, elbow_flexion(motion, chain)])


def arm_length(motion: BvhMotion, arm: ArmJoints) -> float:
    """Upper arm + forearm in the first frame, in the file's length unit."""
    sk = motion.skeleton
    return float(sum(np.linalg.norm(motion.local_translations(sk.index(j))[0]) for j in (arm.forearm, arm.hand)))


def arm_trial(motion: BvhMotion, arm: ArmJoints | str | None = None, *, label: str = "",
              keep_motion: bool = True, side: str = "right", unit: str | None = None) -> Trial:
    """A :class:`Trial` of the arm's 4 DOF (rad).

    The BVH motion is kept in ``meta['bvh']`` for FK and export, with lengths in cm (the file's ``unit``,
    detected from the arm's size when None, is in ``meta['unit']``); ``meta['arm']`` is the chain found.
    """
    from fpca.io.rig_units import detect_unit, to_cm

    chain = locate_arm(motion, ArmSelection(arm, side, unit)).joints
    unit = unit or detect_unit(arm_length(motion, chain))
    meta: dict[str, object] = {"arm": chain, "unit": unit}
    if keep_motion:
        meta["bvh"] = to_cm(motion, unit)
    return Trial(data=arm_dof(motion, chain), dof_names=chain.dof_names, units=("rad",) * 4,
                 frame_rate=motion.frame_rate, label=label, source=motion.source, meta=meta)


def read_arm_trial(path: str, arm: ArmJoints | str | None = None, *, label: str = "", side: str = "right",
                   unit: str | None = None) -> Trial:
    """Read a BVH file (``.bvh`` / ``.bvh.gz``) and extract the arm's 4 DOF (see :func:`arm_trial`)."""
    return arm_trial(read_bvh(path), arm, label=label, side=side, unit=unit)


def vertical_axis(motion: BvhMotion) -> int:
    """Index (0=X, 1=Y, 2=Z) of the up axis (Y in Bandai and most BVH, Z in some other sources).

    The axis along which the head joint sits farthest from the root in the first frame; without a joint
    named like "head", the axis of largest extent of the skeleton.
    """
    from fpca.io.bvh import forward_kinematics

    sk = motion.skeleton
    heads = [n for n in sk.names if "head" in n.lower()]
    root = sk.names[0]
    if heads:
        pos = forward_kinematics(motion, [root, heads[0]])
        return int(np.argmax(np.abs(pos[heads[0]][0] - pos[root][0])))
    pts = np.stack([p[0] for p in forward_kinematics(motion).values()])
    return int(np.argmax(np.ptp(pts, axis=0)))
