"""The NAO humanoid's right arm (Aldebaran documentation, NAO V3.3 / V4.0): joints, limits, forward kinematics.

Frames and units
----------------
The torso frame has X forward, Y to the robot's left, Z up; lengths are in mm, angles in rad. The right arm
has four joints (the wrist yaw is held at 0, it only turns the hand about the forearm)::

    RShoulderPitch  about Y   [-2.0857, 2.0857]   0 = arm straight forward, +pi/2 = arm hanging down
    RShoulderRoll   about Z   [-1.3265, 0.3142]   negative = arm swung out to the robot's right
    RElbowYaw       about X   [-2.0857, 2.0857]   twist of the elbow about the upper arm's long axis
    RElbowRoll      about Z   [ 0.0349, 1.5446]   the bend; positive for the right arm

Kinematic chain
---------------
With ``T(v)`` a translation and ``Rx, Ry, Rz`` rotations about the current frame's axes (each transform
post-multiplies the one before, so every rotation is about the axis of the frame it acts in)::

    torso -> shoulder  T(0, -98, 100)                     ShoulderOffsetY, ShoulderOffsetZ
                       Ry(pitch) Rz(roll)                 shoulder frame  R_s = Ry(pitch) Rz(roll)
    shoulder -> elbow  T(105, -15, 0)                     UpperArmLength, -ElbowOffsetY
                       Rx(elbow yaw) Rz(elbow roll)       forearm frame   R_f = R_s Rx(yaw) Rz(roll)
    elbow -> wrist     T(55.95, 0, 0)                     LowerArmLength
    wrist -> hand      T(57.75, 0, -12.31)                HandOffsetX, -HandOffsetZ (wrist yaw 0)

The upper arm's long axis is the shoulder frame's X axis (the elbow-yaw axis); the elbow joint sits 15 mm to
the right of that axis's line through the shoulder, so the shoulder -> elbow *point* direction differs from
the axis by atan(15/105) = 8.13 deg. The forearm's axis is the forearm frame's X axis, and the wrist lies on it.

The hand offset's sign: the documentation gives HandOffsetZ = 12.31 as a length; the published NAO chains
(Kofinas et al.'s analytical kinematics and implementations checked against the robot's own reported
positions) all apply it as ``T(HandOffsetX, 0, -HandOffsetZ)``, so the hand centre is 12.31 mm below the
forearm axis when the palm faces down. ``NaoArm.hand_offset`` holds it for anyone who needs the other sign.

Sign of the elbow roll (right arm)
----------------------------------
``Rz(+roll)`` turns the forearm's X axis toward +Y of the frame after the elbow yaw. With the arm straight
forward and elbow yaw 0 (palm down) the right forearm swings toward +Y, the robot's left: inward, across the
body, which is how a right elbow bends. With the arm hanging down (pitch pi/2) and elbow yaw +pi/2 the bend
direction becomes +X: the forearm comes up in front of the body, like a person lifting the forearm. This is
why NAO's resting right arm has a positive RElbowYaw (about 1.2 rad) and a positive RElbowRoll.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fpca.arrays import FloatArray
from fpca.errors import InputError

Vector3 = tuple[float, float, float]

NAO_JOINT_NAMES = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")
ARM_POINTS = ("shoulder", "elbow", "wrist", "hand")


@dataclass(frozen=True, eq=False)
class NaoArm:
    """One NAO arm chain: joint names, joint limits and link offsets.

    Attributes
    ----------
    name : str
        The chain's name in NAOqi ("RArm").
    joint_names : tuple of 4 str
        In chain order: shoulder pitch, shoulder roll, elbow yaw, elbow roll.
    limits : array, shape (4, 2), rad
        ``[lower, upper]`` per joint, read-only.
    shoulder_offset, upper_arm_offset, forearm_offset, hand_offset : (x, y, z), mm
        Torso -> shoulder, shoulder -> elbow, elbow -> wrist, wrist -> hand, each in its parent's frame.
    """

    name: str = "RArm"
    joint_names: tuple[str, str, str, str] = NAO_JOINT_NAMES
    limits: FloatArray = field(default_factory=lambda: np.array(
        [[-2.0857, 2.0857], [-1.3265, 0.3142], [-2.0857, 2.0857], [0.0349, 1.5446]]))
    shoulder_offset: Vector3 = (0.0, -98.0, 100.0)
    upper_arm_offset: Vector3 = (105.0, -15.0, 0.0)
    forearm_offset: Vector3 = (55.95, 0.0, 0.0)
    hand_offset: Vector3 = (57.75, 0.0, -12.31)

    def __post_init__(self) -> None:
        limits = np.array(self.limits, dtype=np.float64)
        if limits.shape != (4, 2) or not np.all(limits[:, 0] < limits[:, 1]):
            raise InputError(f"limits must be (4, 2) with lower < upper, got {limits.tolist()}", field="limits")
        limits.setflags(write=False)
        object.__setattr__(self, "limits", limits)

    @property
    def lower(self) -> FloatArray:
        """Lower joint limits, shape (4,), rad."""
        return self.limits[:, 0]

    @property
    def upper(self) -> FloatArray:
        """Upper joint limits, shape (4,), rad."""
        return self.limits[:, 1]


NAO_RIGHT = NaoArm()


@dataclass(frozen=True)
class LimitViolation:
    """A joint value outside its range: ``value`` (rad) at ``frame`` broke ``limit`` (the bound, rad)."""

    joint: str
    frame: int
    value: float
    limit: float


# --------------------------------------------------------------------------------------------- kinematics


def _rot_x(a: FloatArray) -> FloatArray:
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _rot_y(a: FloatArray) -> FloatArray:
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rot_z(a: FloatArray) -> FloatArray:
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def as_joint_array(q: ArrayLike, name: str = "q") -> FloatArray:
    """Joint angles as a finite float array of shape (n, 4) (a single pose (4,) becomes (1, 4)), rad."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise InputError(f"{name} must have shape (n, 4) (NAO arm joints, rad), got {np.shape(q)}", field=name)
    if not np.all(np.isfinite(arr)):
        frame = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise InputError(f"{name} has a non-finite value at frame {frame}", field=name)
    return arr


def arm_frames(q: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Orientations of the shoulder frame and the forearm frame in the torso frame.

    Parameters
    ----------
    q : array, shape (n, 4), rad

    Returns
    -------
    R_s, R_f : arrays, shape (n, 3, 3)
        ``R_s = Ry(pitch) Rz(roll)``, ``R_f = R_s Rx(elbow yaw) Rz(elbow roll)``; columns are the frame's axes.
    """
    q = as_joint_array(q)
    shoulder = _rot_y(q[:, 0]) @ _rot_z(q[:, 1])
    return shoulder, shoulder @ _rot_x(q[:, 2]) @ _rot_z(q[:, 3])


def segment_axes(q: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Unit directions of the upper arm's and the forearm's long axes in the torso frame.

    Returns
    -------
    upper, forearm : arrays, shape (n, 3), unit
        The shoulder frame's X axis (elbow-yaw axis) and the forearm frame's X axis (elbow -> wrist).
    """
    shoulder, forearm = arm_frames(q)
    return shoulder[:, :, 0], forearm[:, :, 0]


def forward_kinematics(q: ArrayLike, arm: NaoArm = NAO_RIGHT) -> dict[str, FloatArray]:
    """Positions of the shoulder, elbow, wrist and hand in the torso frame.

    Parameters
    ----------
    q : array, shape (n, 4) or (4,), rad
        RShoulderPitch, RShoulderRoll, RElbowYaw, RElbowRoll per frame.

    Returns
    -------
    dict ``"shoulder" | "elbow" | "wrist" | "hand"`` -> array, shape (n, 3) ((3,) for a single pose), mm.
    """
    single = np.ndim(q) == 1
    shoulder_r, forearm_r = arm_frames(q)
    n = shoulder_r.shape[0]
    shoulder = np.tile(np.asarray(arm.shoulder_offset, dtype=np.float64), (n, 1))
    elbow = shoulder + shoulder_r @ np.asarray(arm.upper_arm_offset)
    wrist = elbow + forearm_r @ np.asarray(arm.forearm_offset)
    hand = wrist + forearm_r @ np.asarray(arm.hand_offset)
    out = {"shoulder": shoulder, "elbow": elbow, "wrist": wrist, "hand": hand}
    return {k: v[0] for k, v in out.items()} if single else out


def check_limits(q: ArrayLike, arm: NaoArm = NAO_RIGHT, *, tol: float = 0.0) -> list[LimitViolation]:
    """Every joint value outside ``[lower - tol, upper + tol]``, in frame order then joint order.

    Parameters
    ----------
    q : array, shape (n, 4), rad
    tol : float, rad
        Slack allowed beyond each bound (0: the documented limits exactly).
    """
    q = as_joint_array(q)
    low, high = arm.lower - tol, arm.upper + tol
    out = []
    for frame, joint in np.argwhere((q < low) | (q > high)):
        value = float(q[frame, joint])
        bound = arm.lower[joint] if value < low[joint] else arm.upper[joint]
        out.append(LimitViolation(arm.joint_names[joint], int(frame), value, float(bound)))
    return out


# --------------------------------------------------------------------------------------------- the thesis task


def _table_pose(deg: tuple[float, float, float, float]) -> tuple[float, ...]:
    return tuple(float(v) for v in np.radians(deg))


_TABLE_6_1_DEG = {
    "start": (79.92, -18.55, 17.47, 25.40),
    "target": (-25.90, -22.20, 12.60, 26.00),
    "end": (77.89, -20.66, 23.30, 26.18),
}

THESIS_TABLE_6_1: dict[str, Any] = {
    "source": "Dai 2013, table 6.1: NAO right-arm reach, start / target (via point) / end",
    "joint_names": NAO_JOINT_NAMES,
    "n_frames": 409,
    "frames": {"start": 0, "target": 200, "end": 408},
    "poses": {k: _table_pose(v) for k, v in _TABLE_6_1_DEG.items()},
    "poses_deg": dict(_TABLE_6_1_DEG),
    "velocity": 0.0,
}
"""The thesis's robot task: joint poses (rad, in ``NAO_JOINT_NAMES`` order) the trajectory must pass at frames
0 / 200 / 408 of 409, with zero angular velocity (rad/s) at all three. ``poses_deg`` keeps the printed
degrees."""
