"""Look at the robot: a reach logged to the Rerun viewer (optional extra ``gpdmp[viz]``).

:func:`log_reach` writes a finished reach (a :class:`gpdmp.reach.controller.ReachLog`) to a
Rerun recording: an ``.rrd`` file, a viewer it spawns, or a running viewer it
connects to. On the timeline ``time`` (the log's ``time_s``, seconds; also the
sequence ``tick``) the recording holds:

========================== ============== ==================================================
entity                     archetype      what
========================== ============== ==================================================
``world/arm``              LineStrips3D   the arm's joints/links, base to hand, every tick
``world/hand/measured``    Points3D       the hand (forward kinematics of the measured joints)
``world/hand/commanded``   Points3D       the hand of the commanded joints
``world/paths/executed``   LineStrips3D   the whole measured hand path (static)
``world/paths/planned``    LineStrips3D   the whole commanded (planned) hand path (static)
``world/ball/true``        Points3D       the true target, when known
``world/ball/filtered``    Points3D       the filtered estimate
``world/ball/estimate``    Points3D       the raw estimate (when seen)
``world/goal/hand``        Points3D       the hand at the predicted goal (skill answers)
``world/goal/deviation``   Ellipsoids3D   the GP's deviation there (1 sigma, metres)
``world/camera/<eye>``     Transform3D    the eye camera's pose (robots with a head)
``.../<eye>/image``        Pinhole, Image the camera image (``cameras/<eye>`` without a pose)
``.../<eye>/image/ball``   Points2D       the ball detected in it
``views/scene``            Image          a simulator recording's third-person view
``plots/hand_error_m``     Scalars        hand - true target distance, metres
``events``                 TextLog        the log's events (phase changes, goals, the stop)
========================== ============== ==================================================

The arm's links: for the HOAP-3 (:class:`gpdmp.robot.hoap3.HOAP3`, or
:class:`gpdmp.robot.arm.HOAP3Arm`) the origins of its DH frames
(:meth:`~gpdmp.robot.hoap3.HOAP3.link_frames`) and the hand; for a
:class:`gpdmp.robot.arm.MujocoArm` the origins of the bodies on its chain and the tip;
for any other :class:`gpdmp.robot.arm.ArmModel` the base origin and the tip only.

The deviation ellipsoid (:func:`goal_ellipsoid`) propagates a skill answer's
``goal_std_rad`` through the arm's positional Jacobian at the predicted goal:
hand covariance ``J diag(std^2) J^T``, half-axes the square roots of its
eigenvalues along its eigenvectors.

Importing this module needs no Rerun; calling :func:`log_reach` or
:func:`read_rrd` without it raises :class:`gpdmp.errors.VizError` ("pip install
gpdmp[viz]"). :func:`view_in_mujoco` and :func:`viewing` open MuJoCo's own
interactive viewer.
"""

from __future__ import annotations

from gpdmp.apps.viz._common import ENTITIES, INSTALL_HINT, TICKS, TIMELINE
from gpdmp.apps.viz.geometry import arm_points, goal_answers, goal_ellipsoid
from gpdmp.apps.viz.mujoco_viewer import view_in_mujoco, viewing
from gpdmp.apps.viz.reach import LoggedReach, RerunOptions, check_rerun_output, log_reach
from gpdmp.apps.viz.rrd import RrdEntity, read_rrd
from gpdmp.errors import VizError

__all__ = [
    "ENTITIES",
    "INSTALL_HINT",
    "TICKS",
    "TIMELINE",
    "LoggedReach",
    "RerunOptions",
    "RrdEntity",
    "VizError",
    "arm_points",
    "check_rerun_output",
    "goal_answers",
    "goal_ellipsoid",
    "log_reach",
    "read_rrd",
    "view_in_mujoco",
    "viewing",
]
