"""gpdmp: robot reaching by Gaussian process regression of dynamic movement primitives.

The public API is re-exported here. Heavy parts (the MuJoCo simulator, the
scikit-learn estimator) are imported lazily, on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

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

# name -> module that defines it; resolved on first attribute access so that
# `import gpdmp` stays fast and optional dependencies stay optional.
_LAZY: dict[str, str] = {
    "MujocoRobot": "gpdmp.sim",
    "SceneConfig": "gpdmp.sim",
    "ServoConfig": "gpdmp.sim",
    "ChessboardSpec": "gpdmp.sim",
    "SimRecording": "gpdmp.sim",
    "Demonstration": "gpdmp.database",
    "MovementDatabase": "gpdmp.database",
    "PlausibilityLimits": "gpdmp.database",
    "AddResult": "gpdmp.database",
    "ArmModel": "gpdmp.arm",
    "OrientedArmModel": "gpdmp.arm",
    "MujocoArm": "gpdmp.arm",
    "HOAP3Arm": "gpdmp.arm",
    "load_arm": "gpdmp.arm",
    "builtin_arms": "gpdmp.arm",
    "GuardedRobot": "gpdmp.safety",
    "SafetyLimits": "gpdmp.safety",
    "MujocoArmRobot": "gpdmp.sim",
    "ArmSceneConfig": "gpdmp.sim",
    "FixedStereoRig": "gpdmp.vision",
    "FixedStereoEstimator": "gpdmp.vision",
    "calibrate_fixed_pair": "gpdmp.vision",
    "TeachingConfig": "gpdmp.teach",
    "TeachingResult": "gpdmp.teach",
    "teach_paper_set": "gpdmp.teach",
    "target_layout": "gpdmp.teach",
    "select_targets": "gpdmp.teach",
    "demonstrate": "gpdmp.teach",
    "GaussianProcess": "gpdmp.gp",
    "SparseGaussianProcess": "gpdmp.gp_sparse",
    "Hyperparameters": "gpdmp.gp",
    "GPBounds": "gpdmp.gp",
    "GPPriors": "gpdmp.gp",
    "LogNormalPrior": "gpdmp.gp",
    "LOOResult": "gpdmp.gp",
    "GPJitterWarning": "gpdmp.gp",
    "GPRegressor": "gpdmp.gp_sklearn",
    "Skill": "gpdmp.skill",
    "SkillQuery": "gpdmp.skill",
    "SkillBatch": "gpdmp.skill",
    "ParameterLayout": "gpdmp.skill",
    "reach_error": "gpdmp.skill",
    "refine_goals": "gpdmp.skill",
    "loo_reach_error": "gpdmp.skill",
    "Workspace": "gpdmp.workspace",
    "DMP": "gpdmp.dmp",
    "DMPRunner": "gpdmp.dmp",
    "DMPState": "gpdmp.dmp",
    "Trajectory": "gpdmp.dmp",
    "HOAP3": "gpdmp.robot",
    "KinematicRobot": "gpdmp.robot",
    "Robot": "gpdmp.robot",
    "CameraSpec": "gpdmp.robot",
    "CameraIntrinsics": "gpdmp.vision",
    "StereoRig": "gpdmp.vision",
    "StereoCalibration": "gpdmp.vision",
    "Chessboard": "gpdmp.vision",
    "BallColor": "gpdmp.vision",
    "Detection": "gpdmp.vision",
    "HeadServo": "gpdmp.vision",
    "VisionErrorModel": "gpdmp.vision",
    "calibrate_stereo": "gpdmp.vision",
    "detect_ball": "gpdmp.vision",
    "locate": "gpdmp.vision",
    "triangulate": "gpdmp.vision",
    "measure_bias": "gpdmp.vision",
    "camera_endpoints": "gpdmp.vision",
    "record_camera_endpoints": "gpdmp.vision",
    "track_and_locate": "gpdmp.vision",
    "ReachController": "gpdmp.reach",
    "ReachConfig": "gpdmp.reach",
    "ReachLog": "gpdmp.reach",
    "ReachOutcome": "gpdmp.reach",
    "ReachPhase": "gpdmp.reach",
    "TargetEstimator": "gpdmp.reach",
    "KnownTargetEstimator": "gpdmp.reach",
    "StereoEstimator": "gpdmp.reach",
    "TargetPath": "gpdmp.reach",
    "evaluate_skill": "gpdmp.evaluation",
    "EvaluationResult": "gpdmp.evaluation",
    "LearningCurve": "gpdmp.evaluation",
    "run_experiment": "gpdmp.experiment",
    "ExperimentConfig": "gpdmp.experiment",
    "ExperimentResult": "gpdmp.experiment",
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
