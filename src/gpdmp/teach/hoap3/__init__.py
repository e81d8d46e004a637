"""The paper's demonstration set, produced as kinesthetic guiding records it.

Section IV of the paper: the teacher held the HOAP-3's right arm near the elbow
and guided it from a common initial posture to points 5 cm apart on a plate in
front of the robot, at four distances, plus some points at the robot's side
(148 movements); 8 endpoints the cameras could not see were dropped, 140 kept.
The four arm joints were recorded at 120 Hz and each endpoint was computed from
the recorded final joint angles with the robot's kinematics.

This module rebuilds that set on the kinematic :class:`~gpdmp.robot.hoap3.HOAP3`:

* :func:`target_layout` -- the 148 intended targets (a vertical plate with a
  5 cm grid at four distances, plus side points), with labels;
* :func:`select_targets` -- which targets the cameras can see (some head
  posture within the pan/tilt range puts the ball inside both images) and the
  arm can reach within its joint ranges, and why the others are dropped;
* :func:`demonstrate` / :func:`demonstrate_many` -- one guided movement each:
  a minimum-jerk hand path with a via point (a plate target is approached
  from the robot's side, through a point in front of its mark, so the hand
  never passes behind the plate's face: :func:`plate_via_points`,
  :func:`minimum_jerk_via`), Fitts-like duration,
  per-demonstration variability (path, timing, elbow swivel), a placement error
  at the end, then encoder noise and quantization of the recorded joints;
* :func:`teach_paper_set` -- all of it, seeded.

Every parameter is a field of the frozen :class:`TeachingConfig`; units are SI
(metres, radians, seconds).

The package, one idea per module: :mod:`~gpdmp.teach.hoap3.config` (the parameters),
:mod:`~gpdmp.teach.hoap3.layout` (the targets and which are taught),
:mod:`~gpdmp.teach.hoap3.postures` (reach and elbow swivel),
:mod:`~gpdmp.teach.hoap3.paths` (duration, minimum-jerk paths, via points),
:mod:`~gpdmp.teach.hoap3.demonstrate` (the guided, recorded movements) and
:mod:`~gpdmp.teach.hoap3.paper_set` (the whole set, seeded).
"""

from __future__ import annotations

from gpdmp.core.dmp import minimum_jerk  # defined in the engine layer; re-exported here
from gpdmp.teach.hoap3.config import SIDE_LABEL, TeachingConfig  # noqa: F401 - SIDE_LABEL: the arm teacher
from gpdmp.teach.hoap3.demonstrate import demonstrate, demonstrate_many
from gpdmp.teach.hoap3.layout import (
    DroppedTarget,
    TargetLayout,
    TargetSelection,
    select_targets,
    target_layout,
    visible_head_posture,
)
from gpdmp.teach.hoap3.paper_set import TeachingResult, placement_drift, teach_paper_set
from gpdmp.teach.hoap3.paths import (
    hand_path,
    minimum_jerk_via,
    movement_duration,
    plate_via_points,
    via_times,
)
from gpdmp.teach.hoap3.postures import (
    preferred_swivel,
    reach_postures,
    swivel_angle,
    swivel_postures,
)

__all__ = [
    "DroppedTarget",
    "TargetLayout",
    "TargetSelection",
    "TeachingConfig",
    "TeachingResult",
    "demonstrate",
    "demonstrate_many",
    "hand_path",
    "minimum_jerk",
    "minimum_jerk_via",
    "movement_duration",
    "placement_drift",
    "plate_via_points",
    "preferred_swivel",
    "reach_postures",
    "select_targets",
    "swivel_angle",
    "swivel_postures",
    "target_layout",
    "teach_paper_set",
    "via_times",
    "visible_head_posture",
]
