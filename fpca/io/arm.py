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
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.bvh import BvhMotion, read_bvh
from fpca.motion import Trial

TAIT_BRYAN_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@dataclass(frozen=True)
class ArmJoints:
    """Joint names of one arm chain and the shoulder's Euler order.

    ``shoulder`` is the parent of ``upper_arm`` (clavicle); ``forearm`` is the elbow joint; ``hand`` the wrist.
    """

    shoulder: str
    upper_arm: str
    forearm: str
    hand: str
    side: str = "right"
    shoulder_order: str = "XYZ"

    def __post_init__(self) -> None:
        if self.shoulder_order not in TAIT_BRYAN_ORDERS:
            raise InputError(f"shoulder_order must be one of {TAIT_BRYAN_ORDERS}", field="shoulder_order")

    @property
    def dof_names(self) -> tuple[str, str, str, str]:
        o, s = self.shoulder_order, self.side
        return (f"shoulder_{o[0].lower()}_{s}", f"shoulder_{o[1].lower()}_{s}", f"shoulder_{o[2].lower()}_{s}",
                f"elbow_flexion_{s}")


BANDAI_RIGHT = ArmJoints("Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R", "right")
BANDAI_LEFT = ArmJoints("Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L", "left")
CMU_RIGHT = ArmJoints("RightShoulder", "RightArm", "RightForeArm", "RightHand", "right")
CMU_LEFT = ArmJoints("LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "left")
ARM_PRESETS = {"bandai-right": BANDAI_RIGHT, "bandai-left": BANDAI_LEFT, "cmu-right": CMU_RIGHT,
               "cmu-left": CMU_LEFT}


def resolve_arm(motion: BvhMotion, arm: ArmJoints | str | None = None) -> ArmJoints:
    """The arm chain to use: given, a preset name, or the first preset whose joints all exist."""
    if isinstance(arm, ArmJoints):
        candidates = [arm]
    elif isinstance(arm, str):
        if arm not in ARM_PRESETS:
            raise InputError(f"unknown arm preset {arm!r}; known: {sorted(ARM_PRESETS)}", field="arm")
        candidates = [ARM_PRESETS[arm]]
    else:
        candidates = [BANDAI_RIGHT, CMU_RIGHT]
    names = set(motion.skeleton.names)
    missing_by_chain = []
    for c in candidates:
        missing = [j for j in (c.shoulder, c.upper_arm, c.forearm, c.hand) if j not in names]
        if missing:
            missing_by_chain.append(f"{c.shoulder}/{c.upper_arm}/{c.forearm}/{c.hand} lacks {', '.join(missing)}")
            continue
        sk = motion.skeleton
        if sk.joints[sk.index(c.upper_arm)].parent != sk.index(c.shoulder):
            raise InputError(f"{c.upper_arm!r} is not a child of {c.shoulder!r}", source=motion.source)
        return c
    raise InputError(f"arm joint missing: {'; '.join(missing_by_chain)} "
                     "(pass the arm's joint names explicitly)", source=motion.source)


def shoulder_rotations(motion: BvhMotion, arm: ArmJoints) -> Rotation:
    """Upper-arm rotation relative to its parent joint, per frame."""
    return motion.local_rotations(arm.upper_arm)


def euler_unwrapped(rot: Rotation, order: str) -> FloatArray:
    """Intrinsic Euler angles (rad), unwrapped along time, shape (n_frames, 3)."""
    return np.unwrap(rot.as_euler(order.upper()), axis=0)


def elbow_flexion(motion: BvhMotion, arm: ArmJoints) -> FloatArray:
    """Angle between upper-arm and forearm segments (rad, 0 = straight), shape (n_frames,)."""
    sk = motion.skeleton
    upper = motion.local_translations(sk.index(arm.forearm))  # elbow position in the upper arm's frame
    forearm_local = motion.local_translations(sk.index(arm.hand))  # wrist in the forearm's frame
    forearm = motion.local_rotations(arm.forearm).apply(forearm_local)
    cross = np.linalg.norm(np.cross(upper, forearm), axis=1)
    dot = np.einsum("ij,ij->i", upper, forearm)
    return np.arctan2(cross, dot)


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


def arm_dof(motion: BvhMotion, arm: ArmJoints | str | None = None) -> FloatArray:
    """The 4 arm DOF per frame, shape (n_frames, 4), rad: shoulder Euler angles (unwrapped), elbow flexion."""
    chain = resolve_arm(motion, arm)
    shoulder = euler_unwrapped(shoulder_rotations(motion, chain), chain.shoulder_order)
    return np.column_stack([shoulder, elbow_flexion(motion, chain)])


def arm_trial(motion: BvhMotion, arm: ArmJoints | str | None = None, *, label: str = "",
              keep_motion: bool = True) -> Trial:
    """A :class:`Trial` of the arm's 4 DOF (rad); the BVH motion is kept in ``meta['bvh']`` for FK/export."""
    chain = resolve_arm(motion, arm)
    meta: dict[str, object] = {"arm": chain}
    if keep_motion:
        meta["bvh"] = motion
    return Trial(data=arm_dof(motion, chain), dof_names=chain.dof_names, units=("rad",) * 4,
                 frame_rate=motion.frame_rate, label=label, source=motion.source, meta=meta)


def read_arm_trial(path: str, arm: ArmJoints | str | None = None, *, label: str = "") -> Trial:
    """Read a BVH file (``.bvh`` / ``.bvh.gz``) and extract the arm's 4 DOF."""
    return arm_trial(read_bvh(path), arm, label=label)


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
