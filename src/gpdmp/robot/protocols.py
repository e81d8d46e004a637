"""The robot protocols: what the reaching controller needs of a robot, and a robot without physics.

Bring your own robot
--------------------
The reaching controller (:class:`gpdmp.reach.ReachController`) talks to three
separate, runtime-checkable protocols; implement the ones your robot has:

* :class:`Robot` (required), the arm: ``kinematics`` (any
  :class:`gpdmp.robot.arm.ArmModel`), ``control_rate_hz``, ``time_s``, ``read_arm()``
  -> (n,), ``command_arm(q (n,))``, ``set_hand(closed)``, ``wait_tick()``. These
  work on one posture at a time (not batched). The kinematics must give
  ``joint_names`` (n names), ``n_joints``, ``joint_limits_rad`` (n, 2),
  ``velocity_limits_rad_s`` ((n,) or None: the guard's default 6 rad/s),
  ``initial_posture_rad`` (n,), ``description_hash``, ``check_joints``,
  ``within_limits``, ``clip_to_limits``, ``inverse_kinematics(target_m, q0)``,
  and *batched* ``forward_kinematics(q (..., n)) -> (..., 3)``,
  ``jacobian(q) -> (..., 3, n)`` and ``forward_kinematics_and_jacobian`` (the
  skill's refinement and the log call them on many postures at once).
* :class:`ActiveHead` (optional), a moving head with the cameras: ``read_head()``
  -> (h,), ``command_head(head (h,))``; the kinematics is then a
  :class:`HeadKinematics`: ``head_limits`` (h, 2) and ``camera_pose(head_q, eye)``
  (4, 4) (base <- camera, OpenCV axes), and optionally ``camera`` (a
  :class:`gpdmp.robot.hoap3.CameraSpec`, for the field of view) and
  ``camera_pose_single`` (:class:`SinglePoseHeadKinematics`: one posture, for the
  control tick). **No head**: leave ``head_limits`` out of the kinematics and
  either omit the head methods or return an empty ``(0,)`` reading and accept an
  empty command (:class:`KinematicRobot` and :class:`gpdmp.sim.MujocoArmRobot`
  do the latter). The controller then skips SEARCH and SERVO.
* :class:`StereoCameras` (optional): ``grab_images()`` -> (left, right) RGB
  images, for the vision estimators (head cameras or a fixed pair).

:class:`KinematicRobot` implements them without physics for any arm
(commands are reached exactly at the next tick); the MuJoCo implementations
live in :mod:`gpdmp.sim`.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from gpdmp.errors import RobotError

__all__ = [
    "ActiveHead",
    "HeadKinematics",
    "KinematicRobot",
    "Robot",
    "SinglePoseHeadKinematics",
    "StereoCameras",
    "arm_joint_count",
    "arm_limits_rad",
    "head_joint_count",
]


@runtime_checkable
class Robot(Protocol):
    """The arm part of a robot: what the reaching controller needs; implement it for yours.

    The controller runs one loop iteration per control tick: it reads the arm,
    commands the arm (and the head, when there is one), then calls
    :meth:`wait_tick`, which returns when the next tick starts (a real robot
    sleeps until its deadline; a simulator advances its physics by one tick).
    Units: radians (metres for slide joints) and seconds. Every method works on
    one posture (shape ``(n,)``); nothing here is batched.
    """

    @property
    def kinematics(self) -> Any:
        """The arm's kinematic model: any :class:`gpdmp.robot.arm.ArmModel` (e.g. :class:`gpdmp.robot.hoap3.HOAP3`)."""
        ...

    @property
    def control_rate_hz(self) -> float:
        """The fixed control rate (the HOAP-3 runs at 120 Hz)."""
        ...

    @property
    def time_s(self) -> float:
        """Time since the robot was started, seconds (one control period per tick)."""
        ...

    def read_arm(self) -> np.ndarray:
        """Measured arm joint angles (n,), radians."""
        ...

    def command_arm(self, q_rad: np.ndarray) -> None:
        """Command arm joint positions (n,), radians, to be reached at the next tick."""
        ...

    def set_hand(self, closed: bool) -> None:
        """Close (True) or open (False) the hand."""
        ...

    def wait_tick(self) -> None:
        """Block until the next control tick (simulators advance time here)."""
        ...


@runtime_checkable
class ActiveHead(Protocol):
    """A moving head carrying the cameras (the HOAP-3's pan-tilt head).

    Its joint ranges come from the kinematics (``kinematics.head_limits``, (h, 2)
    radians) and its camera poses from ``kinematics.camera_pose(head_q, eye)``.
    A robot without a head either lacks these methods or returns an empty
    reading: ``read_head()`` of shape ``(0,)`` and ``command_head`` accepting only
    an empty array (the convention of :class:`KinematicRobot` and
    :class:`gpdmp.sim.MujocoArmRobot`).
    """

    def read_head(self) -> np.ndarray:
        """Measured head joint angles (h,), radians (h = 0: no head)."""
        ...

    def command_head(self, head_rad: np.ndarray) -> None:
        """Command head joint angles (h,), radians."""
        ...


@runtime_checkable
class StereoCameras(Protocol):
    """A stereo camera pair (on a head, or fixed in the world)."""

    def grab_images(self) -> tuple[np.ndarray, np.ndarray]:
        """The current left and right camera images, each (H, W, 3) uint8 RGB."""
        ...


@runtime_checkable
class HeadKinematics(Protocol):
    """The kinematics of a moving head carrying the cameras (the HOAP-3's pan-tilt head)."""

    @property
    def head_limits(self) -> np.ndarray:
        """Head joint ranges (h, 2): (min, max) in radians."""
        ...

    def camera_pose(self, head_q: Any, eye: str = "right") -> np.ndarray:
        """Pose of one eye's camera in the base frame (base <- camera), (..., 4, 4), OpenCV axes.

        ``head_q`` is (..., h) radians; ``eye`` is ``"left"`` or ``"right"``.
        """
        ...


@runtime_checkable
class SinglePoseHeadKinematics(HeadKinematics, Protocol):
    """A :class:`HeadKinematics` that also poses a camera for one head posture alone.

    :class:`gpdmp.reach.HeadCamera` uses :meth:`camera_pose_single` in the control
    tick when the kinematics has it (:class:`gpdmp.robot.hoap3.HOAP3` does), else
    :meth:`camera_pose`.
    """

    def camera_pose_single(self, head_q: Any, eye: str = "right") -> np.ndarray:
        """The same pose as :meth:`camera_pose` for one head posture (h,): (4, 4), unchecked."""
        ...


def head_joint_count(kinematics: Any) -> int:
    """Number of head joints of a kinematic model: rows of ``head_limits`` (0 when it has none)."""
    lim = getattr(kinematics, "head_limits", None)
    if lim is None:
        return 0
    arr = np.asarray(lim, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise RobotError(f"kinematics.head_limits must have shape (h, 2), got {arr.shape}")
    return int(arr.shape[0])


def arm_joint_count(kinematics: Any) -> int:
    """Number of arm joints of a kinematic model (``n_joints``, else the rows of its limits)."""
    n = getattr(kinematics, "n_joints", None)
    if n is not None:
        return int(n)
    lim = getattr(kinematics, "joint_limits_rad", None)
    if lim is None:
        lim = kinematics.joint_limits
    return int(np.asarray(lim).shape[0])


def arm_limits_rad(kinematics: Any) -> np.ndarray:
    """The arm's (n, 2) joint ranges: ``joint_limits_rad``, else ``joint_limits`` (older models)."""
    lim = getattr(kinematics, "joint_limits_rad", None)
    if lim is None:
        lim = kinematics.joint_limits
    return np.asarray(lim, dtype=float)


class KinematicRobot:
    """A robot without physics: commanded positions are reached at the next tick.

    Works for any arm (any :class:`gpdmp.robot.arm.ArmModel`, n joints). It has a head
    only when the kinematics describes one (``head_limits`` and ``camera_pose``,
    as :class:`gpdmp.robot.hoap3.HOAP3` does); otherwise :meth:`read_head` returns an empty array
    ``(0,)`` and :meth:`command_head` accepts only an empty array. It has no
    cameras unless ``render`` is given: a callable ``render(robot) -> (left, right)``.
    Useful to test controllers, and as a template for real robots.

    Parameters
    ----------
    kinematics
        The kinematic model (default :class:`gpdmp.robot.hoap3.HOAP3`): any ``ArmModel``.
    control_rate_hz
        The control rate; :meth:`wait_tick` advances time by one period.
    q0_rad
        Initial arm posture (n,) (default the model's ``initial_posture_rad``),
        clipped into the joint ranges.
    render
        Optional ``render(robot) -> (left, right)`` images for :meth:`grab_images`.

    Raises
    ------
    RobotError
        A bad control rate, or an initial posture of the wrong shape or not finite.
    """

    def __init__(
        self,
        kinematics: Any | None = None,
        control_rate_hz: float = 120.0,
        q0_rad: np.ndarray | None = None,
        render: object | None = None,
    ) -> None:
        if not (np.isfinite(control_rate_hz) and control_rate_hz > 0):
            raise RobotError(f"control_rate_hz must be positive, got {control_rate_hz}")
        if kinematics is None:
            from gpdmp.robot.hoap3 import HOAP3

            kinematics = HOAP3()
        self._kin = kinematics
        self._rate = float(control_rate_hz)
        self._n = arm_joint_count(self._kin)
        q0 = self._kin.initial_posture_rad if q0_rad is None else q0_rad
        q0 = self._kin.check_joints(np.asarray(q0, dtype=float))
        if q0.shape != (self._n,):
            raise RobotError(f"q0_rad must have shape ({self._n},), got {q0.shape}")
        self._q = np.array(self._kin.clip_to_limits(q0), dtype=float)
        self._q_cmd = self._q.copy()
        self._h = head_joint_count(self._kin) if hasattr(self._kin, "camera_pose") else 0
        self._head = np.zeros(self._h)
        self._head_cmd = np.zeros(self._h)
        self._ticks = 0
        self._render = render
        self.hand_closed = False

    @property
    def kinematics(self) -> Any:
        return self._kin

    @property
    def control_rate_hz(self) -> float:
        return self._rate

    @property
    def time_s(self) -> float:
        return self._ticks / self._rate

    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return self._n

    @property
    def has_head(self) -> bool:
        """Whether the robot has a moving head (the kinematics describes one)."""
        return self._h > 0

    def read_arm(self) -> np.ndarray:
        return self._q.copy()

    def command_arm(self, q_rad: np.ndarray) -> None:
        q = self._kin.check_joints(q_rad)
        if q.shape != (self._n,):
            raise RobotError(f"arm command must have shape ({self._n},), got {q.shape}")
        self._q_cmd = np.array(self._kin.clip_to_limits(q), dtype=float)

    def read_head(self) -> np.ndarray:
        return self._head.copy()

    def command_head(self, pan_tilt_rad: np.ndarray) -> None:
        if self._h == 0:
            head = np.asarray(pan_tilt_rad, dtype=float)
            if head.size != 0:
                raise RobotError(
                    f"this robot has no head: head command must be empty, got shape {head.shape}"
                )
            return
        head = np.asarray(pan_tilt_rad, dtype=float)
        if head.shape != (self._h,):
            raise RobotError(f"head command must have shape ({self._h},), got {head.shape}")
        if not np.all(np.isfinite(head)):
            raise RobotError("head joint angles contain NaN or inf")
        lim = np.asarray(self._kin.head_limits, dtype=float)
        self._head_cmd = np.clip(head, lim[:, 0], lim[:, 1])

    def set_hand(self, closed: bool) -> None:
        self.hand_closed = bool(closed)

    def grab_images(self) -> tuple[np.ndarray, np.ndarray]:
        if self._render is None:
            raise RobotError("this KinematicRobot has no cameras (pass render=...)")
        return self._render(self)  # type: ignore[operator]

    def wait_tick(self) -> None:
        self._q = self._q_cmd.copy()
        self._head = self._head_cmd.copy()
        self._ticks += 1
