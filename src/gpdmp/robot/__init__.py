"""Layer 3, robots: the kinematics protocol, the HOAP-3, any URDF/MJCF arm, IK and the safety guard.

The robot protocols and the HOAP-3's names are re-exported here
(``from gpdmp.robot import HOAP3, Robot``).
"""

from gpdmp.robot.hoap3 import (
    ARM_JOINT_NAMES,
    HEAD_JOINT_NAMES,
    HOAP3,
    CameraSpec,
    DHRow,
    HOAP3Dimensions,
    JointLimits,
    dh_transform,
)
from gpdmp.robot.protocols import (
    ActiveHead,
    HeadKinematics,
    KinematicRobot,
    Robot,
    SinglePoseHeadKinematics,
    StereoCameras,
    arm_joint_count,
    arm_limits_rad,
    head_joint_count,
)

__all__ = [
    "ARM_JOINT_NAMES",
    "HEAD_JOINT_NAMES",
    "HOAP3",
    "ActiveHead",
    "CameraSpec",
    "DHRow",
    "HOAP3Dimensions",
    "HeadKinematics",
    "JointLimits",
    "KinematicRobot",
    "Robot",
    "SinglePoseHeadKinematics",
    "StereoCameras",
    "arm_joint_count",
    "arm_limits_rad",
    "dh_transform",
    "head_joint_count",
]
