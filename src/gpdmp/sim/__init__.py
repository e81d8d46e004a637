"""The simulated HOAP-3 in MuJoCo: physics, stereo cameras, ball, plate and chessboard.

:class:`MujocoRobot` implements :class:`gpdmp.robot.hoap3.Robot` on a MuJoCo model
generated from the kinematic model (:func:`build_mjcf`), so the simulated
joints, hand and cameras are exactly those of :class:`gpdmp.robot.hoap3.HOAP3`.

Headless rendering: ``MUJOCO_GL`` is read by MuJoCo when it is first imported.
If it is unset, importing this module sets it to ``egl`` (Mesa EGL) when
libEGL is installed and to ``osmesa`` otherwise; set ``MUJOCO_GL=osmesa``
yourself, before importing, if EGL fails on your machine.

Any arm: :class:`MujocoArmRobot` simulates an arm loaded from its MJCF/URDF
description (:func:`gpdmp.robot.arm.load_arm`) in a scene built by
:func:`build_arm_scene` (servos, a two-jaw hand, ball, plate, chessboard and a
fixed stereo pair placed in front of the arm's workspace).

Both simulators compose the same props (:mod:`gpdmp.sim.props`: :class:`Ball`, a
mocap ball that rests, follows a scripted path or is held by the hand, and
:class:`ChessboardProp`, the calibration board) and the same :class:`Recorder`
(:mod:`gpdmp.sim.recording`), and share their timing, servo tick, cameras and
renderers (:mod:`gpdmp.sim.base`).
"""

from __future__ import annotations

from gpdmp.sim.arm import MujocoArmRobot
from gpdmp.sim.arm_scene import (
    ArmScene,
    ArmSceneConfig,
    ArmServoConfig,
    ArmWorkspace,
    arm_workspace,
    build_arm_scene,
    description_spec,
)
from gpdmp.sim.hoap3 import MujocoRobot, look_at_angles, sphere_image_centre
from gpdmp.sim.hoap3_scene import (
    CV_TO_MJ_CAMERA,
    ChessboardSpec,
    SceneConfig,
    ServoConfig,
    build_mjcf,
    look_at_rotation,
)
from gpdmp.sim.props import Ball, BallPath, ChessboardProp
from gpdmp.sim.recording import Recorder, SimRecording, write_gif

__all__ = [
    "CV_TO_MJ_CAMERA",
    "ArmScene",
    "ArmSceneConfig",
    "ArmServoConfig",
    "ArmWorkspace",
    "Ball",
    "BallPath",
    "ChessboardProp",
    "ChessboardSpec",
    "MujocoArmRobot",
    "MujocoRobot",
    "Recorder",
    "SceneConfig",
    "ServoConfig",
    "SimRecording",
    "arm_workspace",
    "build_arm_scene",
    "build_mjcf",
    "description_spec",
    "look_at_angles",
    "look_at_rotation",
    "sphere_image_centre",
    "write_gif",
]
