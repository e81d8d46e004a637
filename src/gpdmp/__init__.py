"""gpdmp: robot reaching by Gaussian process regression of dynamic movement primitives.

The public API is re-exported here. Heavy parts (the MuJoCo simulator, the
scikit-learn estimator) are imported lazily, on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

from gpdmp import _moved
from gpdmp.errors import (
    ArmDescriptionError,
    DatabaseError,
    DMPError,
    ExperimentError,
    GpdmpError,
    GPError,
    OutsideWorkspaceError,
    PlotError,
    ReachError,
    RobotError,
    SafetyViolation,
    SimulationError,
    SkillError,
    UncertainQueryError,
    VisionError,
)

__version__ = "0.1.0"

_moved.install()

# name -> module that defines it; resolved on first attribute access so that
# `import gpdmp` stays fast and optional dependencies stay optional.
_LAZY: dict[str, str] = {
    "MujocoRobot": "gpdmp.sim",
    "SceneConfig": "gpdmp.sim",
    "ServoConfig": "gpdmp.sim",
    "ChessboardSpec": "gpdmp.sim",
    "SimRecording": "gpdmp.sim",
    "Demonstration": "gpdmp.learning.database",
    "MovementDatabase": "gpdmp.learning.database",
    "PlausibilityLimits": "gpdmp.learning.database",
    "AddResult": "gpdmp.learning.database",
    "ArmModel": "gpdmp.robot.arm",
    "OrientedArmModel": "gpdmp.robot.arm",
    "MujocoArm": "gpdmp.robot.arm",
    "HOAP3Arm": "gpdmp.robot.arm",
    "load_arm": "gpdmp.robot.arm",
    "builtin_arms": "gpdmp.robot.arm",
    "GuardedRobot": "gpdmp.robot.safety",
    "SafetyLimits": "gpdmp.robot.safety",
    "MujocoArmRobot": "gpdmp.sim",
    "ArmSceneConfig": "gpdmp.sim",
    "FixedStereoRig": "gpdmp.perception",
    "FixedStereoEstimator": "gpdmp.perception",
    "calibrate_fixed_pair": "gpdmp.perception",
    "TeachingConfig": "gpdmp.teach",
    "TeachingResult": "gpdmp.teach",
    "teach_paper_set": "gpdmp.teach",
    "target_layout": "gpdmp.teach",
    "select_targets": "gpdmp.teach",
    "demonstrate": "gpdmp.teach",
    "GaussianProcess": "gpdmp.core.gp",
    "GPSettings": "gpdmp.core.gp",
    "Kernel": "gpdmp.core.kernels",
    "SquaredExponential": "gpdmp.core.kernels",
    "Matern52": "gpdmp.core.kernels",
    "SparseGaussianProcess": "gpdmp.core.gp_sparse",
    "Hyperparameters": "gpdmp.core.gp",
    "GPBounds": "gpdmp.core.gp",
    "GPPriors": "gpdmp.core.gp",
    "LogNormalPrior": "gpdmp.core.gp",
    "LOOResult": "gpdmp.core.gp",
    "GPJitterWarning": "gpdmp.core.gp",
    "GPRegressor": "gpdmp.core.gp_sklearn",
    "Skill": "gpdmp.learning.skill",
    "SkillQuery": "gpdmp.learning.skill",
    "SkillBatch": "gpdmp.learning.skill",
    "ParameterLayout": "gpdmp.learning.skill",
    "reach_error": "gpdmp.learning.skill",
    "refine_goals": "gpdmp.learning.skill",
    "loo_reach_error": "gpdmp.learning.skill",
    "Workspace": "gpdmp.learning.workspace",
    "DMP": "gpdmp.core.dmp",
    "DMPRunner": "gpdmp.core.dmp",
    "DMPState": "gpdmp.core.dmp",
    "Trajectory": "gpdmp.core.dmp",
    "HOAP3": "gpdmp.robot",
    "KinematicRobot": "gpdmp.robot",
    "Robot": "gpdmp.robot",
    "CameraSpec": "gpdmp.robot",
    "CameraIntrinsics": "gpdmp.perception",
    "StereoRig": "gpdmp.perception",
    "StereoCalibration": "gpdmp.perception",
    "Chessboard": "gpdmp.perception",
    "BallColor": "gpdmp.perception",
    "Detection": "gpdmp.perception",
    "HeadServo": "gpdmp.perception",
    "VisionErrorModel": "gpdmp.perception",
    "calibrate_stereo": "gpdmp.perception",
    "detect_ball": "gpdmp.perception",
    "locate": "gpdmp.perception",
    "triangulate": "gpdmp.perception",
    "measure_bias": "gpdmp.perception",
    "camera_endpoints": "gpdmp.perception",
    "record_camera_endpoints": "gpdmp.perception",
    "track_and_locate": "gpdmp.perception",
    "ReachController": "gpdmp.reach",
    "ReachConfig": "gpdmp.reach",
    "ReachLog": "gpdmp.reach",
    "ReachTick": "gpdmp.reach",
    "ReachOutcome": "gpdmp.reach",
    "ReachPhase": "gpdmp.reach",
    "TargetEstimator": "gpdmp.reach",
    "KnownTargetEstimator": "gpdmp.reach",
    "StereoEstimator": "gpdmp.reach",
    "TargetPath": "gpdmp.reach",
    "evaluate_skill": "gpdmp.apps.evaluation",
    "EvaluationMethod": "gpdmp.apps.evaluation",
    "register_method": "gpdmp.apps.evaluation",
    "EvaluationResult": "gpdmp.apps.evaluation",
    "LearningCurve": "gpdmp.apps.evaluation",
    "run_experiment": "gpdmp.apps.experiment",
    "ExperimentConfig": "gpdmp.apps.experiment",
    "ExperimentResult": "gpdmp.apps.experiment",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'gpdmp' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "ArmDescriptionError",
    "DMPError",
    "DatabaseError",
    "ExperimentError",
    "GPError",
    "GpdmpError",
    "OutsideWorkspaceError",
    "PlotError",
    "ReachError",
    "RobotError",
    "SafetyViolation",
    "SimulationError",
    "SkillError",
    "UncertainQueryError",
    "VisionError",
    "__version__",
    *_LAZY,
]
