"""Layer 3, robots: the kinematics protocol, the HOAP-3, any URDF/MJCF arm, IK and the safety guard.

The HOAP-3's names are re-exported here (``from gpdmp.robot import HOAP3``).
"""

from gpdmp.robot.hoap3 import (
    ARM_JOINT_NAMES,
    HEAD_JOINT_NAMES,
    HOAP3,
    ActiveHead,
    CameraSpec,
    DHRow,
    HOAP3Dimensions,
    JointLimits,
    KinematicRobot,
    Robot,
    StereoCameras,
    arm_joint_count,
    arm_limits_rad,
    dh_transform,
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
    "JointLimits",
    "KinematicRobot",
    "Robot",
    "StereoCameras",
    "arm_joint_count",
    "arm_limits_rad",
    "dh_transform",
    "head_joint_count",
]
