"""Where the object is: the :class:`TargetEstimator` protocol and its two implementations.

:class:`KnownTargetEstimator` reads a known (possibly moving) target through a
simulated field of view; :class:`StereoEstimator` grabs the robot's stereo
images and locates the ball with :mod:`gpdmp.perception`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gpdmp.errors import ReachError
from gpdmp.reach.head_camera import HeadCamera
from gpdmp.reach.target_path import TargetPath
from gpdmp.robot.protocols import Robot, head_joint_count

__all__ = ["KnownTargetEstimator", "StereoEstimator", "TargetEstimator"]


@runtime_checkable
class TargetEstimator(Protocol):
    """Where the object is: ``estimate(robot)`` -> position (3,) in metres, base frame, or None.

    ``None`` means "not seen this time" (never a wrong point). An estimator may also
    offer ``truth(robot)`` (the true position, for logs and tests) and
    ``right_direction(robot)``: the object's ``(x/z, y/z)`` in the right camera
    from its last image (what eqs. 12-13 servo on); without it the controller
    projects the 3-D estimate into the right camera through the kinematics.
    """

    def estimate(self, robot: Robot) -> np.ndarray | None:
        """The object's position (3,) in metres in the base frame, or None if not seen."""
        ...


class KnownTargetEstimator:
    """A "perfect" estimator for tests and benchmarks: a known target seen through the cameras' view.

    The target follows ``path`` (a :class:`TargetPath`, or one point) in the
    robot's time. It is reported only when it projects inside both eyes' images
    (pinhole model of :class:`gpdmp.robot.hoap3.CameraSpec`), so the head must look for
    it, plus optional Gaussian noise and a hidden interval. A robot without a
    head (fixed cameras, or none: its kinematics has no ``head_limits`` /
    ``camera_pose``) sees the target wherever it is.

    Parameters
    ----------
    path
        The target's path, or a fixed point (3,) in metres.
    noise_std_m
        Standard deviation of white noise added to each estimate, metres.
    bias_m
        A constant offset added to each estimate (a camera bias), metres.
    hidden_s
        Optional ``(start, end)`` times in seconds during which the target is not seen.
    require_view
        If False, the target is seen wherever the head looks.
    seed
        Seed of the noise.
    """

    def __init__(
        self,
        path: TargetPath | Sequence[float] | np.ndarray,
        *,
        noise_std_m: float = 0.0,
        bias_m: Sequence[float] | None = None,
        hidden_s: tuple[float, float] | None = None,
        require_view: bool = True,
        seed: int = 0,
    ) -> None:
        self.path = path if isinstance(path, TargetPath) else TargetPath.static(path)
        if not (math.isfinite(noise_std_m) and noise_std_m >= 0):
            raise ReachError(f"noise_std_m must be >= 0, got {noise_std_m}")
        self.noise_std_m = float(noise_std_m)
        self.bias_m = np.zeros(3) if bias_m is None else np.asarray(bias_m, dtype=float)
        if self.bias_m.shape != (3,):
            raise ReachError(f"bias_m must have shape (3,), got {self.bias_m.shape}")
        self.hidden_s = hidden_s
        self.require_view = require_view
        self._rng = np.random.default_rng(seed)
        self._cams: dict[int, tuple[HeadCamera, HeadCamera] | None] = {}

    def truth(self, robot: Robot) -> np.ndarray:
        """The true target position (3,) now, metres."""
        return self.path.position(robot.time_s)

    def _cameras(self, robot: Robot) -> tuple[HeadCamera, HeadCamera] | None:
        kin = robot.kinematics
        key = id(kin)
        if key not in self._cams:
            if head_joint_count(kin) == 0 or not hasattr(kin, "camera_pose"):
                self._cams[key] = None  # no head: fixed cameras see the whole workspace
            else:
                self._cams[key] = (HeadCamera(kin, "left"), HeadCamera(kin, "right"))
        return self._cams[key]

    def estimate(self, robot: Robot) -> np.ndarray | None:
        t = robot.time_s
        if self.hidden_s is not None and self.hidden_s[0] <= t < self.hidden_s[1]:
            return None
        p = self.path.position(t)
        cams = self._cameras(robot) if self.require_view else None
        if cams is not None:
            head = robot.read_head()  # type: ignore[attr-defined]
            left, right = cams
            if not (left.in_view(head, p) and right.in_view(head, p)):
                return None
        out = p + self.bias_m
        if self.noise_std_m > 0:
            out = out + self._rng.normal(0.0, self.noise_std_m, 3)
        return out


class StereoEstimator:
    """The paper's eyes: grab both images, find the ball, triangulate it through the head.

    Each call renders or grabs the stereo pair (``robot.grab_images()``), detects
    the ball in both images and triangulates it into the base frame with the
    rig the robot *believes* in (:func:`gpdmp.perception.observe`), using the head
    angles read at that moment.

    Parameters
    ----------
    rig
        A :class:`gpdmp.perception.StereoRig`; default
        ``gpdmp.perception.VisionErrorModel().rig(kinematics)``: the paper's imperfect
        camera model (mounting without the eyes' forward offset, head encoder
        offsets), whose bias a camera-trained skill cancels (paper Fig. 7).
    kinematics
        The robot's kinematic model, for the default rig.
    color
        The ball's colour (:class:`gpdmp.perception.BallColor`), default vision's.
    truth
        Optional ``truth(robot) -> position (3,)`` (e.g. the simulator's ball) for
        logs and the final error.

    Attributes
    ----------
    image_time_s, locate_time_s
        Time of the last call spent grabbing images (rendering, in simulation)
        and in detection + triangulation.
    last_sighting
        The last :class:`gpdmp.perception.Sighting` (why a ball was not located).
    """

    def __init__(
        self,
        rig: Any = None,
        *,
        kinematics: Any | None = None,
        color: Any = None,
        truth: Callable[[Robot], np.ndarray | None] | None = None,
    ) -> None:
        from gpdmp import perception as vision

        self._observe = vision.observe
        self.rig = rig if rig is not None else vision.VisionErrorModel().rig(kinematics)
        self.color = color
        self._truth = truth
        self.image_time_s = 0.0
        self.locate_time_s = 0.0
        self.last_sighting: Any = None

    def truth(self, robot: Robot) -> np.ndarray | None:
        """The true target (from the ``truth`` callable), or None."""
        return None if self._truth is None else self._truth(robot)

    def right_direction(self, robot: Robot) -> np.ndarray | None:
        """``(x/z, y/z)`` of the ball in the right camera (undistorted), from the last images."""
        det = None if self.last_sighting is None else self.last_sighting.right
        return None if det is None else self.rig.right.normalize(det.uv)

    def estimate(self, robot: Robot) -> np.ndarray | None:
        t0 = time.perf_counter()
        left, right = robot.grab_images()
        t1 = time.perf_counter()
        sighting = self._observe(left, right, robot.read_head(), self.rig, self.color)
        self.image_time_s = t1 - t0
        self.locate_time_s = time.perf_counter() - t1
        self.last_sighting = sighting
        return sighting.position_m
