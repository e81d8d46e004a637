"""One head camera's pose from the head angles, for the visual servoing in the control tick."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gpdmp.errors import ReachError
from gpdmp.robot.protocols import SinglePoseHeadKinematics

__all__ = ["HeadCamera"]


class HeadCamera:
    """Pose of one head camera from the head angles (for servoing in the tick).

    Any kinematics with a head (:class:`gpdmp.robot.protocols.HeadKinematics`):
    ``camera_pose(head_q, eye)`` (4, 4) and ``head_limits`` (h, 2); ``camera`` (a
    :class:`gpdmp.robot.hoap3.CameraSpec`) gives the field of view of
    :meth:`in_view` (without it, every point in front of the camera counts as in
    view). When the kinematics also poses a camera for one posture
    (``camera_pose_single``, :class:`gpdmp.robot.protocols.SinglePoseHeadKinematics`,
    as :class:`gpdmp.robot.hoap3.HOAP3` does), that is used: the transforms stay the
    kinematics' own, evaluated without the batched machinery.
    """

    def __init__(self, kinematics: Any, eye: str = "right") -> None:
        self._kin = kinematics
        self._eye = eye
        self._single = None
        if isinstance(kinematics, SinglePoseHeadKinematics):
            self._single = kinematics.camera_pose_single
        elif not hasattr(kinematics, "camera_pose"):
            raise ReachError("a head camera needs kinematics with camera_pose(head_q, eye)")
        self._lim = np.asarray(kinematics.head_limits, dtype=float)
        if self._single is not None:  # a bad eye is an error here, not in the control tick
            self._single(self._lim.mean(axis=1), eye)

    def pose(self, head_q: np.ndarray) -> np.ndarray:
        """Camera pose in the base frame (base <- camera), (4, 4), for the head angles (radians)."""
        if self._single is not None:
            return self._single(head_q, self._eye)
        return np.asarray(self._kin.camera_pose(np.asarray(head_q, dtype=float), self._eye))

    def to_camera(self, head_q: np.ndarray, point_m: np.ndarray) -> np.ndarray:
        """A base-frame point (3,) in the camera frame (OpenCV axes: x right, y down, z forward)."""
        pose = self.pose(head_q)
        rot = pose[:3, :3]
        return rot.T @ (np.asarray(point_m, dtype=float) - pose[:3, 3])

    def servo(
        self,
        head_q: np.ndarray,
        point_m: np.ndarray,
        k_pitch: float,
        k_yaw: float,
        base_q: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float]:
        """Visual servoing step of paper eqs. 12-13 towards a base-frame point.

        ``pitch_new = pitch_old - (y / z) k_pitch`` and ``yaw_new = yaw_old - (x / z)
        k_yaw`` with (x, y, z) the point in the right camera's frame (the tilt is
        the pitch, the pan the yaw; our tilt is negative looking down and the pan
        positive looking left, so the signs are the paper's). The camera frame is
        that of the measured ``head_q``; the step is added to ``base_q`` (default
        ``head_q``): passing the previous *command* makes the servo integrate, so a
        head whose servo lags its command still ends centred. Returns the new
        (pan, tilt) clipped into the head's ranges and the angle between the point
        and the optical axis (radians).
        """
        x, y, z = self.to_camera(head_q, point_m)
        base = head_q if base_q is None else base_q
        if z <= 1e-6:  # behind the camera: turn towards it at the gains' pace
            z = 1e-6
        off = math.atan(math.hypot(x, y) / z)
        new = np.array([base[0] - (x / z) * k_yaw, base[1] - (y / z) * k_pitch])
        lim = self._lim
        return np.clip(new, lim[:, 0], lim[:, 1]), off

    def in_view(self, head_q: np.ndarray, point_m: np.ndarray, margin_px: float = 0.0) -> bool:
        """Whether a base-frame point projects inside this camera's image (pinhole model)."""
        x, y, z = self.to_camera(head_q, point_m)
        if z <= 0.02:
            return False
        cam = getattr(self._kin, "camera", None)
        if cam is None:
            return True
        f = cam.focal_px
        u = f * x / z + (cam.width_px - 1) / 2.0
        v = f * y / z + (cam.height_px - 1) / 2.0
        return bool(
            margin_px <= u <= cam.width_px - 1 - margin_px
            and margin_px <= v <= cam.height_px - 1 - margin_px
        )
