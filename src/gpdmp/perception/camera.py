"""Camera model (paper eqs. 17-18) with lens distortion, and the stereo rig on the head.

The projection of a 3-D point ``M`` (base frame) into pixels is eq. 17,
``m' = A [R|t] M'``: ``[R|t]`` takes base coordinates into the camera's frame
(the inverse of the camera's pose), ``A`` is the intrinsic matrix of eq. 18. On
top of the paper's pinhole we use OpenCV's 5-coefficient lens model
``(k1, k2, p1, p2, k3)`` so that calibrations of real cameras can be used as is.

Camera frames follow OpenCV: x right in the image, y down, z along the optical
axis. Pixel centres are at integer coordinates (OpenCV's convention).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpdmp.errors import VisionError
from gpdmp.robot.hoap3 import HOAP3, CameraSpec


def _finite(value: Any, what: str) -> float:
    if isinstance(value, (bool, str, bytes)):
        raise VisionError(f"{what} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise VisionError(f"{what} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise VisionError(f"{what} must be finite, got {v}")
    return v


#: Largest image width or height a camera description may declare, pixels.
MAX_CAMERA_SIDE_PX: int = 100_000


def _whole(value: Any, what: str, lo: int, hi: int) -> int:
    """A whole number ``lo <= value <= hi`` (an int, or a float with an integral value)."""
    ok = False
    if isinstance(value, (bool, np.bool_)):
        ok = False
    elif isinstance(value, (int, np.integer)):
        ok = lo <= int(value) <= hi
    elif isinstance(value, (float, np.floating)):
        v = float(value)
        ok = math.isfinite(v) and v == math.floor(v) and lo <= v <= hi
    if not ok:
        raise VisionError(f"{what} must be a whole number from {lo} to {hi}, got {value!r}")
    return int(value)


def _points(points: Any, dim: int, what: str) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != dim:
        raise VisionError(f"{what} must have shape (..., {dim}), got {arr.shape}")
    return arr


def as_pose(pose: Any, what: str = "pose") -> np.ndarray:
    """Validate a rigid transform: a (..., 4, 4) array with an orthonormal rotation."""
    arr = np.asarray(pose, dtype=float)
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise VisionError(f"{what} must have shape (..., 4, 4), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise VisionError(f"{what} contains NaN or inf")
    rot = arr[..., :3, :3]
    err = np.abs(rot @ np.swapaxes(rot, -1, -2) - np.eye(3)).max()
    if err > 1e-6 or np.any(np.abs(np.linalg.det(rot) - 1.0) > 1e-6):
        raise VisionError(f"{what} does not hold a proper rotation (R R^T - I up to {err:.2g})")
    return arr


def invert_pose(pose: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4): ``[R t]^-1 = [R^T, -R^T t]``."""
    inv = np.zeros_like(pose)
    rt = np.swapaxes(pose[..., :3, :3], -1, -2)
    inv[..., :3, :3] = rt
    inv[..., :3, 3] = -(rt @ pose[..., :3, 3, None])[..., 0]
    inv[..., 3, 3] = 1.0
    return inv


@dataclass(frozen=True)
class CameraIntrinsics:
    """Intrinsic parameters of one camera: the matrix A of eq. 18 plus lens distortion.

    Parameters
    ----------
    fx, fy
        Focal lengths in pixels.
    cx, cy
        Principal point in pixels (pixel centres at integers).
    width, height
        Image size in pixels.
    dist
        OpenCV's distortion coefficients ``(k1, k2, p1, p2, k3)``; zeros for an
        ideal pinhole.

    Examples
    --------
    >>> from gpdmp.robot.hoap3 import CameraSpec
    >>> cam = CameraIntrinsics.from_spec(CameraSpec())
    >>> cam.project([0.0, 0.0, 1.0]).round(2)
    array([159.5, 119.5])
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("fx", "fy", "cx", "cy"):
            set_(self, name, _finite(getattr(self, name), name))
        if self.fx <= 0 or self.fy <= 0:
            raise VisionError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        for name in ("width", "height"):
            set_(self, name, _whole(getattr(self, name), f"{name} (pixels)", 1, MAX_CAMERA_SIDE_PX))
        try:
            dist = np.asarray(self.dist, dtype=float).ravel()
        except (TypeError, ValueError, OverflowError):
            raise VisionError(
                f"dist must hold the 5 numbers (k1, k2, p1, p2, k3), got {self.dist!r}"
            ) from None
        if dist.shape != (5,):
            raise VisionError(
                f"dist must hold the 5 coefficients (k1, k2, p1, p2, k3), got {dist.size}"
            )
        if not np.all(np.isfinite(dist)):
            raise VisionError("dist contains NaN or inf")
        set_(self, "dist", tuple(float(d) for d in dist))

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_spec(cls, spec: CameraSpec) -> CameraIntrinsics:
        """The ideal intrinsics of a :class:`~gpdmp.robot.hoap3.CameraSpec` (the simulator's eyes)."""
        a = spec.camera_matrix()
        return cls(a[0, 0], a[1, 1], a[0, 2], a[1, 2], spec.width_px, spec.height_px)

    @classmethod
    def from_matrix(cls, matrix: Any, dist: Any, image_size: tuple[int, int]) -> CameraIntrinsics:
        """From OpenCV's 3 x 3 camera matrix, distortion vector and ``(width, height)``."""
        a = np.asarray(matrix, dtype=float)
        if a.shape != (3, 3):
            raise VisionError(f"camera matrix must be 3 x 3, got {a.shape}")
        d = np.zeros(5)
        dv = np.asarray(dist, dtype=float).ravel()
        if dv.size > 5:
            if np.any(dv[5:] != 0):
                raise VisionError("only the 5-coefficient distortion model is supported")
            dv = dv[:5]
        d[: dv.size] = dv
        return cls(a[0, 0], a[1, 1], a[0, 2], a[1, 2], image_size[0], image_size[1], tuple(d))

    # ------------------------------------------------------------ properties
    @property
    def matrix(self) -> np.ndarray:
        """The 3 x 3 camera matrix A of eq. 18."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> np.ndarray:
        """Distortion coefficients as OpenCV wants them, shape (5,)."""
        return np.array(self.dist)

    @property
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return (self.width, self.height)

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return any(d != 0.0 for d in self.dist)

    # ------------------------------------------------------------ maths
    def distort(self, xy: Any) -> np.ndarray:
        """Apply the lens model to normalized coordinates ``(x/z, y/z)`` (..., 2)."""
        xy = _points(xy, 2, "normalized coordinates")
        k1, k2, p1, p2, k3 = self.dist
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def project(self, points_cam: Any) -> np.ndarray:
        """Pixels of points given in the camera frame (..., 3), metres (eq. 18 with distortion).

        Points at or behind the camera (z <= 0) give NaN.
        """
        p = _points(points_cam, 3, "points in the camera frame")
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = p[..., :2] / z[..., None]
        xy = np.where((z > 0)[..., None], xy, np.nan)
        d = self.distort(xy) if self.has_distortion else xy
        return np.stack([self.fx * d[..., 0] + self.cx, self.fy * d[..., 1] + self.cy], axis=-1)

    def normalize(self, pixels: Any) -> np.ndarray:
        """Undistorted normalized coordinates ``(x/z, y/z)`` of pixels (..., 2).

        The inverse of :meth:`project` up to depth: the ray through a pixel is
        ``(x, y, 1)`` in the camera frame. Distortion is removed by Newton's
        method on the lens model (analytic Jacobian), converged to 1e-13.
        """
        uv = _points(pixels, 2, "pixels")
        xd = (uv[..., 0] - self.cx) / self.fx
        yd = (uv[..., 1] - self.cy) / self.fy
        if not self.has_distortion:
            return np.stack([xd, yd], -1)
        k1, k2, p1, p2, k3 = self.dist
        x, y = xd.copy(), yd.copy()
        for _ in range(30):
            r2 = x * x + y * y
            rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d rad / d r2
            fx_ = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
            fy_ = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
            a = rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
            b = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
            d = rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
            det = a * d - b * b
            with np.errstate(divide="ignore", invalid="ignore"):
                dx = (d * fx_ - b * fy_) / det
                dy = (a * fy_ - b * fx_) / det
            x = x - dx
            y = y - dy
            if np.all(np.abs(dx) + np.abs(dy) < 1e-13):
                break
        return np.stack([x, y], -1)

    def undistort_pixels(self, pixels: Any) -> np.ndarray:
        """Where pixels (..., 2) would be seen by the same camera without lens distortion."""
        xy = self.normalize(pixels)
        return np.stack([self.fx * xy[..., 0] + self.cx, self.fy * xy[..., 1] + self.cy], -1)

    def contains(self, pixels: Any, margin_px: float = 0.0) -> np.ndarray:
        """Whether pixels (..., 2) lie inside the image, at least ``margin_px`` from its edge."""
        uv = _points(pixels, 2, "pixels")
        with np.errstate(invalid="ignore"):
            return (
                (uv[..., 0] >= -0.5 + margin_px)
                & (uv[..., 0] <= self.width - 0.5 - margin_px)
                & (uv[..., 1] >= -0.5 + margin_px)
                & (uv[..., 1] <= self.height - 0.5 - margin_px)
            )

    def perturbed(
        self,
        focal_scale: float = 1.0,
        principal_shift_px: tuple[float, float] = (0.0, 0.0),
        dist: Sequence[float] | None = None,
    ) -> CameraIntrinsics:
        """A copy with the focal lengths scaled, the principal point shifted, or other distortion."""
        return CameraIntrinsics(
            self.fx * focal_scale,
            self.fy * focal_scale,
            self.cx + principal_shift_px[0],
            self.cy + principal_shift_px[1],
            self.width,
            self.height,
            tuple(dist) if dist is not None else self.dist,  # type: ignore[arg-type]
        )

    # ------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (see :meth:`from_dict`)."""
        return {
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "width": self.width,
            "height": self.height,
            "dist": list(self.dist),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CameraIntrinsics:
        """Inverse of :meth:`to_dict`; raises :class:`VisionError` on missing or bad fields."""
        if not isinstance(data, Mapping):
            raise VisionError(f"camera intrinsics must be a JSON object, got {type(data).__name__}")
        missing = [k for k in ("fx", "fy", "cx", "cy", "width", "height") if k not in data]
        if missing:
            raise VisionError(f"camera intrinsics lack the field(s) {', '.join(missing)}")
        dist = data.get("dist", (0.0,) * 5)
        if not isinstance(dist, (list, tuple, np.ndarray)):
            raise VisionError(f"dist must be a list of 5 numbers, got {dist!r}")
        return cls(
            data["fx"],
            data["fy"],
            data["cx"],
            data["cy"],
            data["width"],
            data["height"],
            tuple(dist),
        )


def project_points(points_m: Any, camera_pose: Any, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Pixels of base-frame points (eq. 17: ``m' = A [R|t] M'``).

    Parameters
    ----------
    points_m
        Points in the base frame, metres, shape (..., 3).
    camera_pose
        The camera's pose in the base frame (base <- camera), (4, 4) or
        broadcastable against the points' leading shape; ``[R|t]`` of eq. 17 is
        its inverse.
    intrinsics
        The camera's intrinsics.

    Returns
    -------
    numpy.ndarray
        Pixels (..., 2); NaN for points behind the camera.
    """
    p = _points(points_m, 3, "points")
    pose = as_pose(camera_pose, "camera_pose")
    inv = invert_pose(pose)
    cam = (inv[..., :3, :3] @ p[..., None])[..., 0] + inv[..., :3, 3]
    return intrinsics.project(cam)


def to_camera_frame(points_m: Any, camera_pose: Any) -> np.ndarray:
    """Base-frame points (..., 3) expressed in a camera's frame (``[R|t] M`` of eq. 17)."""
    p = _points(points_m, 3, "points")
    inv = invert_pose(as_pose(camera_pose, "camera_pose"))
    return (inv[..., :3, :3] @ p[..., None])[..., 0] + inv[..., :3, 3]


def _eye_in_head(forward_m: float, down_m: float, side_m: float) -> np.ndarray:
    """Camera (OpenCV axes) in the tilt frame (x forward, y down, z left)."""
    pose = np.eye(4)
    pose[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    pose[:3, 3] = (forward_m, down_m, side_m)
    return pose


def _pose_list(pose: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in pose]


@dataclass(frozen=True, eq=False)
class StereoRig:
    """What the robot BELIEVES about its eyes: intrinsics, mounting and head kinematics.

    The simulator renders with the true cameras (:class:`~gpdmp.robot.hoap3.HOAP3`);
    the robot triangulates with a rig, which may be wrong in the ways a real
    robot's is: calibration error in the intrinsics, the cameras' mounting on
    the head, and an offset of the head's joint encoders.

    Parameters
    ----------
    left, right
        Intrinsics of the left and right camera.
    left_in_head, right_in_head
        Pose of each camera in the head's tilt frame (tilt <- camera), 4 x 4,
        OpenCV camera axes (see :meth:`gpdmp.robot.hoap3.HOAP3.camera_in_head`).
    kinematics
        The head kinematics used to place the tilt frame in the base frame.
    head_offset_rad
        ``(pan, tilt)`` added to the head angles read from the robot before the
        cameras are placed: the believed angle minus the true one (an encoder
        offset). Zero for a perfect rig.
    name
        A label for reports.

    Examples
    --------
    >>> rig = StereoRig.perfect()
    >>> round(rig.baseline_m, 3)
    0.06
    """

    left: CameraIntrinsics
    right: CameraIntrinsics
    left_in_head: np.ndarray
    right_in_head: np.ndarray
    kinematics: HOAP3 = field(default_factory=HOAP3)
    head_offset_rad: tuple[float, float] = (0.0, 0.0)
    name: str = "custom"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for eye in ("left", "right"):
            if not isinstance(getattr(self, eye), CameraIntrinsics):
                raise VisionError(f"{eye} must be CameraIntrinsics")
            pose = as_pose(getattr(self, f"{eye}_in_head"), f"{eye}_in_head").copy()
            if pose.shape != (4, 4):
                raise VisionError(f"{eye}_in_head must be one 4 x 4 pose, got {pose.shape}")
            pose.setflags(write=False)
            set_(self, f"{eye}_in_head", pose)
        off = np.asarray(self.head_offset_rad, dtype=float).ravel()
        if off.shape != (2,) or not np.all(np.isfinite(off)):
            raise VisionError(
                f"head_offset_rad must be two finite angles, got {self.head_offset_rad!r}"
            )
        set_(self, "head_offset_rad", (float(off[0]), float(off[1])))

    # ------------------------------------------------------------ constructors
    @classmethod
    def perfect(cls, robot: HOAP3 | None = None) -> StereoRig:
        """The true rig of a robot model: its cameras' intrinsics and placement, exact encoders."""
        robot = robot or HOAP3()
        cam = CameraIntrinsics.from_spec(robot.camera)
        return cls(
            cam,
            cam,
            robot.camera_in_head("left"),
            robot.camera_in_head("right"),
            robot,
            (0.0, 0.0),
            "perfect",
        )

    @classmethod
    def paper(
        cls,
        robot: HOAP3 | None = None,
        head_offset_rad: tuple[float, float] = (0.0, 0.0),
        left: CameraIntrinsics | None = None,
        right: CameraIntrinsics | None = None,
    ) -> StereoRig:
        """The paper's nominal camera placement: base-to-camera (-2, 3, 22.4) cm (Fig. 3).

        The cameras sit on the tilt axis, ``eye_down_m`` below it and
        ``eye_half_baseline_m`` to each side, WITHOUT the eyes' forward offset
        (``eye_forward_m``, 5 cm on the HOAP-3), as in the paper's figure. The
        intrinsics default to the true ones.
        """
        robot = robot or HOAP3()
        d = robot.dimensions
        cam = CameraIntrinsics.from_spec(robot.camera)
        return cls(
            left or cam,
            right or cam,
            _eye_in_head(0.0, d.eye_down_m, d.eye_half_baseline_m),
            _eye_in_head(0.0, d.eye_down_m, -d.eye_half_baseline_m),
            robot,
            head_offset_rad,
            "paper",
        )

    def with_intrinsics(self, left: CameraIntrinsics, right: CameraIntrinsics) -> StereoRig:
        """A copy with other intrinsics (e.g. calibrated ones)."""
        return StereoRig(
            left,
            right,
            self.left_in_head,
            self.right_in_head,
            self.kinematics,
            self.head_offset_rad,
            self.name,
        )

    def with_calibration(self, calibration: Any, use_extrinsics: bool = True) -> StereoRig:
        """A copy using a :class:`StereoCalibration`'s intrinsics (and stereo extrinsics).

        With ``use_extrinsics`` the right camera is placed relative to the left
        one by the calibrated rotation and translation (in metres).
        """
        left = calibration.left.intrinsics
        right = calibration.right.intrinsics
        right_in_head = self.right_in_head
        if use_extrinsics:
            right_in_left = invert_pose(calibration.left_to_right)
            right_in_head = self.left_in_head @ right_in_left
        return StereoRig(
            left,
            right,
            self.left_in_head,
            right_in_head,
            self.kinematics,
            self.head_offset_rad,
            f"{self.name}+calibration",
        )

    def with_head_offset(self, head_offset_rad: tuple[float, float]) -> StereoRig:
        """A copy with another head encoder offset ``(pan, tilt)`` in radians."""
        return StereoRig(
            self.left,
            self.right,
            self.left_in_head,
            self.right_in_head,
            self.kinematics,
            head_offset_rad,
            self.name,
        )

    # ------------------------------------------------------------ geometry
    @property
    def baseline_m(self) -> float:
        """Distance between the two cameras' centres, metres."""
        return float(np.linalg.norm(self.left_in_head[:3, 3] - self.right_in_head[:3, 3]))

    def believed_head(self, head_q: Any) -> np.ndarray:
        """The head angles the rig uses: the measured ones plus :attr:`head_offset_rad`."""
        return self.kinematics.check_head(head_q) + np.asarray(self.head_offset_rad)

    def camera_poses(self, head_q: Any) -> tuple[np.ndarray, np.ndarray]:
        """Believed poses (left, right) of the cameras in the base frame, each (..., 4, 4).

        ``head_q`` are the (pan, tilt) angles read from the robot, radians.
        """
        head = self.kinematics.head_frame(self.believed_head(head_q))
        return head @ self.left_in_head, head @ self.right_in_head

    def camera_pose(self, head_q: Any, eye: str = "right") -> np.ndarray:
        """Believed pose of one camera (``"left"`` or ``"right"``) in the base frame."""
        if eye not in ("left", "right"):
            raise VisionError(f"eye must be 'left' or 'right', got {eye!r}")
        left, right = self.camera_poses(head_q)
        return left if eye == "left" else right

    def intrinsics(self, eye: str) -> CameraIntrinsics:
        """Intrinsics of one camera."""
        if eye not in ("left", "right"):
            raise VisionError(f"eye must be 'left' or 'right', got {eye!r}")
        return self.left if eye == "left" else self.right

    def project(self, points_m: Any, head_q: Any) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (left, right) of base-frame points (..., 3) seen with head angles ``head_q``."""
        pl, pr = self.camera_poses(head_q)
        return project_points(points_m, pl, self.left), project_points(points_m, pr, self.right)

    # ------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary; the head kinematics are stored as the model's dimensions."""
        dims = self.kinematics.dimensions
        return {
            "name": self.name,
            "left": self.left.to_dict(),
            "right": self.right.to_dict(),
            "left_in_head": _pose_list(self.left_in_head),
            "right_in_head": _pose_list(self.right_in_head),
            "head_offset_rad": list(self.head_offset_rad),
            "dimensions_m": {k: getattr(dims, k) for k in dims.__dataclass_fields__},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StereoRig:
        """Inverse of :meth:`to_dict`; :class:`VisionError` for a bad or missing field."""
        from gpdmp.robot.hoap3 import HOAP3Dimensions

        if not isinstance(data, Mapping):
            raise VisionError(f"a stereo rig must be a JSON object, got {type(data).__name__}")
        dims_d = data.get("dimensions_m", {})
        if not isinstance(dims_d, Mapping):
            raise VisionError("dimensions_m of a stereo rig must be a JSON object")
        try:
            dims = HOAP3Dimensions(**dims_d)
            return cls(
                CameraIntrinsics.from_dict(data["left"]),
                CameraIntrinsics.from_dict(data["right"]),
                np.asarray(data["left_in_head"], dtype=float),
                np.asarray(data["right_in_head"], dtype=float),
                HOAP3(dimensions=dims),
                tuple(data.get("head_offset_rad", (0.0, 0.0))),  # type: ignore[arg-type]
                str(data.get("name", "custom")),
            )
        except VisionError:
            raise
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise VisionError(f"bad stereo rig description: {type(exc).__name__}: {exc}") from None
