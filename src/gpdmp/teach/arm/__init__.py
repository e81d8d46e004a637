"""A synthetic kinesthetic teacher for any arm (the paper's demonstration set, generalized).

:mod:`gpdmp.teach.hoap3` rebuilds the paper's set on the HOAP-3. This module does the
same for any arm that follows the arm protocol of :mod:`gpdmp.robot.arm` (duck typed:
``name``, ``joint_names``, ``n_joints``, ``joint_limits_rad`` (n, 2),
``velocity_limits_rad_s`` (n,) or None, ``initial_posture_rad`` (n,), batched
``forward_kinematics(q)`` (..., n) -> (..., 3) metres and ``jacobian(q)``
(..., 3, n)); nothing here knows the HOAP-3.

* :func:`arm_target_layout` -- the targets: an upright plate carrying a grid
  (5 cm) at four distances in front of the arm, placed and sized to that arm's
  reachable workspace (sampled from random postures within the limits), plus a
  few points at its side; targets the arm cannot reach with margin are dropped
  with a reason;
* :func:`preferred_postures` -- the teacher's comfortable posture for each
  target: the posture nearest a comfortable posture with the hand on the target
  (smooth in the target: "a smooth comfortable law");
* :func:`demonstrate_arm` -- the guided movements: a minimum-jerk hand path with
  a via-point bulge (:func:`gpdmp.teach.hoap3.hand_path`), a Fitts-like duration
  (:func:`gpdmp.teach.hoap3.movement_duration`) with variation, mapped to joints by
  differential inverse kinematics; the redundancy (the null space of the
  positional Jacobian: for a 7-joint arm the elbow swivel and the hand's
  orientation) follows the law *plus* a per-demonstration variation and a habit
  that drifts per plate placement; a placement error; encoder noise;
* :func:`teach_arm_set` -- all of it, seeded.

Units are SI (metres, radians, seconds). Every number is a field of the frozen
:class:`ArmTeachingConfig`, documented with its reason.

The package, one idea per module: :mod:`~gpdmp.teach.arm.config` (the parameters),
:mod:`~gpdmp.teach.arm.postures` (limits, null space, posture solving, workspace),
:mod:`~gpdmp.teach.arm.layout` (the plate's placement and the targets),
:mod:`~gpdmp.teach.arm.demonstrate` (the guided, recorded movements) and
:mod:`~gpdmp.teach.arm.teach_set` (the whole set, seeded, and held-out demonstrations).
"""

from __future__ import annotations

from gpdmp.teach.arm.config import (  # noqa: F401 - NEAR_EDGE, NOT_REACHABLE: the reasons
    GRASPS,
    NEAR_EDGE,
    NO_TOP_GRASP,
    NOT_REACHABLE,
    ArmTeachingConfig,
)
from gpdmp.teach.arm.demonstrate import demonstrate_arm
from gpdmp.teach.arm.layout import PlateFrame, arm_target_layout
from gpdmp.teach.arm.postures import (
    null_space_basis,
    null_space_coordinates,
    preferred_postures,
    reach_with_margin,
    sample_workspace,
    solve_pose_postures,
    solve_postures,
)
from gpdmp.teach.arm.teach_set import (
    ArmTeachingResult,
    heldout_arm_demonstrations,
    heldout_teacher,
    teach_arm_set,
)

__all__ = [
    "GRASPS",
    "NO_TOP_GRASP",
    "ArmTeachingConfig",
    "ArmTeachingResult",
    "PlateFrame",
    "arm_target_layout",
    "demonstrate_arm",
    "heldout_arm_demonstrations",
    "heldout_teacher",
    "null_space_basis",
    "null_space_coordinates",
    "preferred_postures",
    "reach_with_margin",
    "sample_workspace",
    "solve_pose_postures",
    "solve_postures",
    "teach_arm_set",
]
