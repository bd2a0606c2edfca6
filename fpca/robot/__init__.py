"""Robot execution: the NAO right arm (model, forward kinematics, limits), retargeting from human motion, and
export of joint trajectories for the robot."""

from fpca.robot.export import export_trajectory, read_trajectory
from fpca.robot.nao import (
    NAO_JOINT_NAMES,
    NAO_RIGHT,
    THESIS_TABLE_6_1,
    LimitViolation,
    NaoArm,
    check_limits,
    forward_kinematics,
)
from fpca.robot.retarget import Retargeting, human_arm_directions, nao_angles_from_directions, retarget, retarget_motion

__all__ = [
    "NAO_JOINT_NAMES",
    "NAO_RIGHT",
    "THESIS_TABLE_6_1",
    "LimitViolation",
    "NaoArm",
    "Retargeting",
    "check_limits",
    "export_trajectory",
    "forward_kinematics",
    "human_arm_directions",
    "nao_angles_from_directions",
    "read_trajectory",
    "retarget",
    "retarget_motion",
]
