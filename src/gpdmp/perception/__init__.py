"""Active stereo vision: the HOAP-3's calibrated eyes on a moving head.

The cameras find a coloured ball, keep it centred in the right image by moving
the head (paper eqs. 12-13) and say where it is in the robot's base frame
(eqs. 17-18 plus OpenCV's lens model, triangulation, head kinematics). The
robot's belief about its cameras (:class:`StereoRig`) is kept apart from the
truth, so that the errors of a real robot (calibration, camera mounting, head
encoders; :class:`VisionErrorModel`) and their systematic bias, the paper's
63 mm, can be reproduced and measured (:func:`measure_bias`), and cancelled as
in the paper's Fig. 7 (:func:`camera_endpoints`).

A fixed stereo pair (an arm without a head): :class:`FixedStereoRig`,
:func:`calibrate_fixed_pair`, :class:`FixedStereoEstimator`,
:func:`locate_endpoints`, :func:`measure_fixed_accuracy`.

Layers: this module uses :mod:`gpdmp.robot.hoap3` (kinematics, the ``Robot``
protocol) and OpenCV; it does not know the simulator.

Examples
--------
>>> import numpy as np
>>> from gpdmp.perception import StereoRig, triangulate_rig
>>> rig = StereoRig.perfect()
>>> head = np.array([0.0, -0.5])
>>> point = np.array([0.2, -0.05, 0.05])
>>> uv_left, uv_right = rig.project(point, head)
>>> triangulate_rig(uv_left, uv_right, rig, head).round(6)
array([ 0.2 , -0.05,  0.05])
"""

from __future__ import annotations

from gpdmp.perception.active import (
    DEFAULT_HEAD_OFFSET_RAD,
    BiasReport,
    VisionErrorModel,
    calibrate_on_robot,
    camera_endpoints,
    chessboard_poses,
    locate_points,
    measure_bias,
    move_arm,
    record_camera_endpoints,
    servo_onto_points,
    workspace_grid,
)
from gpdmp.perception.calibration import (
    FIND_FLAGS,
    SUBPIX_EPS,
    SUBPIX_ITERATIONS,
    SUBPIX_WINDOW,
    CameraCalibration,
    Chessboard,
    StereoCalibration,
    calibrate_camera_from_corners,
    calibrate_stereo,
    calibrate_stereo_files,
    expand_glob,
    find_chessboard,
    read_image,
)
from gpdmp.perception.camera import (
    CameraIntrinsics,
    StereoRig,
    invert_pose,
    project_points,
    to_camera_frame,
)
from gpdmp.perception.detection import (
    BallColor,
    Detection,
    DetectionSettings,
    ball_direction,
    detect_ball,
    edge_points,
    fit_circle,
)
from gpdmp.perception.fixed_rig import (
    FixedPairSettings,
    FixedStereoEstimator,
    FixedStereoRig,
    calibrate_fixed_pair,
    kabsch,
    locate_endpoints,
    measure_fixed_accuracy,
)
from gpdmp.perception.servo import (
    HeadServo,
    ServoGains,
    normalized_from_point,
    search_pattern,
    servo_step,
)
from gpdmp.perception.stereo import (
    Sighting,
    locate,
    observe,
    ray_gap,
    rays,
    triangulate,
    triangulate_rig,
)
from gpdmp.perception.tracking import TrackResult, TrackSettings, track_and_locate

__all__ = [
    "DEFAULT_HEAD_OFFSET_RAD",
    "FIND_FLAGS",
    "SUBPIX_EPS",
    "SUBPIX_ITERATIONS",
    "SUBPIX_WINDOW",
    "BallColor",
    "BiasReport",
    "CameraCalibration",
    "CameraIntrinsics",
    "Chessboard",
    "Detection",
    "DetectionSettings",
    "FixedPairSettings",
    "FixedStereoEstimator",
    "FixedStereoRig",
    "HeadServo",
    "ServoGains",
    "Sighting",
    "StereoCalibration",
    "StereoRig",
    "TrackResult",
    "TrackSettings",
    "VisionErrorModel",
    "ball_direction",
    "calibrate_camera_from_corners",
    "calibrate_fixed_pair",
    "calibrate_on_robot",
    "calibrate_stereo",
    "calibrate_stereo_files",
    "camera_endpoints",
    "chessboard_poses",
    "detect_ball",
    "edge_points",
    "expand_glob",
    "find_chessboard",
    "fit_circle",
    "invert_pose",
    "kabsch",
    "locate",
    "locate_endpoints",
    "locate_points",
    "measure_bias",
    "measure_fixed_accuracy",
    "move_arm",
    "normalized_from_point",
    "observe",
    "project_points",
    "ray_gap",
    "rays",
    "read_image",
    "record_camera_endpoints",
    "search_pattern",
    "servo_onto_points",
    "servo_step",
    "to_camera_frame",
    "track_and_locate",
    "triangulate",
    "triangulate_rig",
    "workspace_grid",
]
