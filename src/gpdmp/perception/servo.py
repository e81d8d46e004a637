"""Visual servoing of the head (paper eqs. 12-13) and the search motion.

Eqs. 12-13 move the head so that the object comes to the centre of the right
camera's image::

    pitch_new = pitch_old - (y / z) k_pitch        (12)
    yaw_new   = yaw_old   - (x / z) k_yaw          (13)

with ``(x, y, z)`` the object in the right camera's frame. We use OpenCV
camera axes (x right, y down, z forward) and the HOAP-3 head's conventions
(positive pan = yaw looks left, negative tilt = pitch looks down): an object
to the right (x > 0) lowers the pan and an object below (y > 0) lowers the
tilt, so both gains are positive. ``x / z`` and ``y / z`` are the undistorted
normalized image coordinates, so the image alone is enough (no depth needed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.errors import VisionError
from gpdmp.perception.camera import CameraIntrinsics
from gpdmp.perception.detection import Detection, ball_direction
from gpdmp.robot.hoap3 import HOAP3


@dataclass(frozen=True)
class ServoGains:
    """Gains of eqs. 12-13 (radians of head motion per unit of ``x/z`` or ``y/z``).

    A gain of 1 would centre the object in one step if the camera turned about
    its own centre and the head reached its command at once; below 1 the head
    approaches smoothly. The default 0.6 converges without overshoot in the
    simulator at 30 updates per second (4 control ticks per image).
    """

    k_pitch: float = 0.6
    k_yaw: float = 0.6

    def __post_init__(self) -> None:
        for name in ("k_pitch", "k_yaw"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or not 0.0 < v <= 2.0:
                raise VisionError(f"{name} must be in (0, 2], got {v}")
            object.__setattr__(self, name, v)


def _limits(limits: Any) -> np.ndarray:
    lim = np.asarray(HOAP3().head_limits if limits is None else limits, dtype=float)
    if lim.shape != (2, 2) or not np.all(lim[:, 0] < lim[:, 1]):
        raise VisionError(
            f"head limits must be ((pan_min, pan_max), (tilt_min, tilt_max)), got {lim}"
        )
    return lim


def servo_step(
    head_q: Any,
    normalized_xy: Any,
    gains: ServoGains | None = None,
    limits: Any = None,
) -> np.ndarray:
    """One step of eqs. 12-13: new (pan, tilt) in radians, clipped into the head's ranges.

    Parameters
    ----------
    head_q
        Current (pan, tilt), radians, shape (..., 2).
    normalized_xy
        ``(x / z, y / z)`` of the object in the right camera (..., 2).
    gains
        The gains (default :class:`ServoGains`).
    limits
        Head ranges (2, 2) in radians (default the HOAP-3's).
    """
    gains = gains or ServoGains()
    q = np.asarray(head_q, dtype=float)
    xy = np.asarray(normalized_xy, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 2 or xy.ndim == 0 or xy.shape[-1] != 2:
        raise VisionError(
            f"head_q and normalized_xy must have shape (..., 2), got {q.shape}, {xy.shape}"
        )
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(xy))):
        raise VisionError("head_q or normalized_xy contains NaN or inf")
    lim = _limits(limits)
    pan = q[..., 0] - xy[..., 0] * gains.k_yaw  # eq. 13
    tilt = q[..., 1] - xy[..., 1] * gains.k_pitch  # eq. 12
    return np.clip(np.stack([pan, tilt], axis=-1), lim[:, 0], lim[:, 1])


def normalized_from_point(point_cam: Any) -> np.ndarray:
    """``(x / z, y / z)`` of a point (..., 3) in a camera frame."""
    p = np.asarray(point_cam, dtype=float)
    return p[..., :2] / p[..., 2:3]


def search_pattern(
    limits: Any = None,
    n_pan: int = 5,
    n_tilt: int = 3,
    margin_rad: float = 0.05,
) -> np.ndarray:
    """A raster scan over the head's range (boustrophedon), shape (n_pan * n_tilt, 2).

    It starts at the lowest tilt (looking down at the table, where the objects
    are) and sweeps the pan back and forth row by row, upwards.
    """
    lim = _limits(limits)
    if n_pan < 1 or n_tilt < 1:
        raise VisionError("n_pan and n_tilt must be at least 1")
    pans = np.linspace(lim[0, 0] + margin_rad, lim[0, 1] - margin_rad, n_pan)
    tilts = np.linspace(lim[1, 0] + margin_rad, lim[1, 1] - margin_rad, n_tilt)
    if n_pan == 1:
        pans = np.array([lim[0].mean()])
    if n_tilt == 1:
        tilts = np.array([lim[1].mean()])
    rows = [
        np.column_stack([pans if i % 2 == 0 else pans[::-1], np.full(n_pan, t)])
        for i, t in enumerate(tilts)
    ]
    return np.concatenate(rows, axis=0)


class HeadServo:
    """Keeps the object in the centre of the right camera; searches when it is lost.

    Call :meth:`update` once per image with the head angles read when the image
    was taken and the right camera's detection (or ``None``); it returns the
    head command.

    Parameters
    ----------
    intrinsics
        The right camera's (believed) intrinsics: pixels to ``x/z, y/z``.
    limits
        Head ranges (2, 2), radians (default the HOAP-3's).
    gains
        Gains of eqs. 12-13.
    search
        Waypoints (N, 2) of the search motion (default :func:`search_pattern`).
    tolerance_px
        The object counts as centred within this distance of the principal point.
    lost_after
        Start searching after this many images in a row without the object.
    waypoint_tolerance_rad
        A search waypoint is reached when the head is this close to it ...
    dwell_updates
        ... or after this many updates on it.
    reference
        What "pitch_old, yaw_old" of eqs. 12-13 are while tracking:
        ``"command"`` (default), the previous command, which makes the law an
        integrator that centres the object exactly even when the head's servos
        do not quite reach their targets (gravity sag); ``"measured"``, the
        angles read from the robot, which leaves a steady error of sag / gain.
        The first step after a search always starts from the measured angles.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        limits: Any = None,
        gains: ServoGains | None = None,
        search: Any = None,
        *,
        tolerance_px: float = 2.0,
        lost_after: int = 2,
        waypoint_tolerance_rad: float = 0.02,
        dwell_updates: int = 30,
        reference: str = "command",
    ) -> None:
        if not isinstance(intrinsics, CameraIntrinsics):
            raise VisionError("intrinsics must be CameraIntrinsics")
        self.intrinsics = intrinsics
        self.limits = _limits(limits)
        self.gains = gains or ServoGains()
        wp = search_pattern(self.limits) if search is None else np.asarray(search, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) == 0:
            raise VisionError(f"search waypoints must have shape (N, 2), got {wp.shape}")
        self.search = np.clip(wp, self.limits[:, 0], self.limits[:, 1])
        self.tolerance_px = float(tolerance_px)
        self.lost_after = int(lost_after)
        self.waypoint_tolerance_rad = float(waypoint_tolerance_rad)
        self.dwell_updates = int(dwell_updates)
        if reference not in ("command", "measured"):
            raise VisionError(f"reference must be 'command' or 'measured', got {reference!r}")
        self.reference = reference
        self.reset()

    def reset(self) -> None:
        """Forget the object and restart the search from its first waypoint."""
        self._missed = 0
        self._waypoint = 0
        self._on_waypoint = 0
        self._searching = False
        self._tracking = False
        self.error_px: float | None = None
        self.command: np.ndarray | None = None
        self._clipped = False

    @property
    def searching(self) -> bool:
        """Whether the head is running the search motion."""
        return self._searching

    @property
    def centred(self) -> bool:
        """Whether the last detection was within :attr:`tolerance_px` of the centre."""
        return self.error_px is not None and self.error_px <= self.tolerance_px

    @property
    def at_limit(self) -> bool:
        """Whether the last tracking step was stopped by the end of the head's range.

        True when the object was seen and eqs. 12-13 asked for a pan or tilt
        beyond its range (the command was clipped onto the limit): the object
        cannot be centred from here.
        """
        return self._clipped and self.error_px is not None

    def pixel_error(self, detection: Detection) -> float:
        """Distance of the ball's centre (:func:`ball_direction`) from the principal point, pixels."""
        xy = ball_direction(detection, self.intrinsics)
        return float(np.hypot(xy[0] * self.intrinsics.fx, xy[1] * self.intrinsics.fy))

    def update(self, head_q: Any, detection: Detection | None) -> np.ndarray:
        """The next head command (pan, tilt), radians, from one right-camera detection."""
        q = np.asarray(head_q, dtype=float).reshape(-1)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise VisionError(f"head_q must be two finite angles, got {head_q!r}")
        if detection is not None:
            old = q
            if self.reference == "command" and self._tracking and self.command is not None:
                old = self.command
            self._missed = 0
            self._searching = False
            self._tracking = True
            self.error_px = self.pixel_error(detection)
            xy = ball_direction(detection, self.intrinsics)
            wanted = servo_step(old, xy, self.gains, np.array([[-np.inf, np.inf]] * 2))
            self.command = np.clip(wanted, self.limits[:, 0], self.limits[:, 1])
            self._clipped = bool(np.any(wanted != self.command))
            return self.command.copy()
        self.error_px = None
        self._clipped = False
        self._tracking = self._tracking and self._missed + 1 < self.lost_after
        self._missed += 1
        if self._missed < self.lost_after and self.command is not None:
            return self.command.copy()  # hold a moment before searching
        if not self._searching:
            self._searching = True
            # start from the waypoint nearest to where the head is
            self._waypoint = int(np.argmin(np.linalg.norm(self.search - q, axis=1)))
            self._on_waypoint = 0
        target = self.search[self._waypoint]
        self._on_waypoint += 1
        if (
            np.max(np.abs(q - target)) <= self.waypoint_tolerance_rad
            or self._on_waypoint > self.dwell_updates
        ):
            self._waypoint = (self._waypoint + 1) % len(self.search)
            self._on_waypoint = 0
            target = self.search[self._waypoint]
        self.command = target.copy()
        return self.command.copy()
