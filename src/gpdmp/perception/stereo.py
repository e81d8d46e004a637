"""Triangulation of the ball from the two cameras, into the robot's base frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.errors import VisionError
from gpdmp.perception.camera import CameraIntrinsics, StereoRig, as_pose, invert_pose
from gpdmp.perception.detection import BallColor, Detection, ball_direction, check_rgb, detect_ball


def _uv(pixels: Any, what: str) -> np.ndarray:
    arr = np.asarray(pixels, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 2:
        raise VisionError(f"{what} must have shape (..., 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise VisionError(f"{what} contains NaN or inf")
    return arr


def _rays_normalized(xy: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d_cam = np.concatenate([xy, np.ones((*xy.shape[:-1], 1))], axis=-1)
    d = (pose[..., :3, :3] @ d_cam[..., None])[..., 0]
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return np.broadcast_to(pose[..., :3, 3], d.shape), d


def rays(
    pixels: Any, intrinsics: CameraIntrinsics, camera_pose: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Viewing rays of pixels (..., 2): origins (..., 3) and unit directions (..., 3), base frame.

    The pixels are undistorted first (:meth:`CameraIntrinsics.normalize`).
    """
    uv = _uv(pixels, "pixels")
    pose = as_pose(camera_pose, "camera_pose")
    return _rays_normalized(intrinsics.normalize(uv), pose)


def _midpoint(
    c1: np.ndarray, d1: np.ndarray, c2: np.ndarray, d2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest points of two rays: midpoint, gap, and the depths along each ray."""
    w0 = c1 - c2
    b = np.sum(d1 * d2, axis=-1)
    dd = np.sum(d1 * w0, axis=-1)
    e = np.sum(d2 * w0, axis=-1)
    denom = 1.0 - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (b * e - dd) / denom
        t = (e - b * dd) / denom
    p1 = c1 + s[..., None] * d1
    p2 = c2 + t[..., None] * d2
    return 0.5 * (p1 + p2), np.linalg.norm(p1 - p2, axis=-1), s, t


def _linear(
    xy1: np.ndarray, xy2: np.ndarray, world_to_cam1: np.ndarray, world_to_cam2: np.ndarray
) -> np.ndarray:
    """Linear (DLT) triangulation from normalized coordinates, batched SVD."""
    p1 = np.broadcast_to(world_to_cam1[..., :3, :], (*xy1.shape[:-1], 3, 4))
    p2 = np.broadcast_to(world_to_cam2[..., :3, :], (*xy2.shape[:-1], 3, 4))
    a = np.stack(
        [
            xy1[..., 0, None] * p1[..., 2, :] - p1[..., 0, :],
            xy1[..., 1, None] * p1[..., 2, :] - p1[..., 1, :],
            xy2[..., 0, None] * p2[..., 2, :] - p2[..., 0, :],
            xy2[..., 1, None] * p2[..., 2, :] - p2[..., 1, :],
        ],
        axis=-2,
    )
    _, _, vt = np.linalg.svd(a)
    x = vt[..., -1, :]
    return x[..., :3] / x[..., 3:4]


def triangulate(
    uv_left: Any,
    uv_right: Any,
    left: CameraIntrinsics,
    right: CameraIntrinsics,
    pose_left: Any,
    pose_right: Any,
    method: str = "linear",
) -> np.ndarray:
    """3-D points from pixel pairs: undistort, then intersect the two viewing rays.

    Parameters
    ----------
    uv_left, uv_right
        Matching pixels (..., 2) in the left and right image.
    left, right
        The cameras' intrinsics.
    pose_left, pose_right
        The cameras' poses (base <- camera), (4, 4) or broadcastable (..., 4, 4).
    method
        ``"linear"``: homogeneous least squares (DLT) on the undistorted
        normalized coordinates (what ``cv2.triangulatePoints`` does);
        ``"midpoint"``: the midpoint of the shortest segment between the rays.

    Returns
    -------
    numpy.ndarray
        Points (..., 3), metres, in the frame the poses are given in (the base frame).
    """
    ul, ur = _uv(uv_left, "uv_left"), _uv(uv_right, "uv_right")
    pl, pr = as_pose(pose_left, "pose_left"), as_pose(pose_right, "pose_right")
    if method == "linear":
        return _linear(left.normalize(ul), right.normalize(ur), invert_pose(pl), invert_pose(pr))
    if method == "midpoint":
        c1, d1 = rays(ul, left, pl)
        c2, d2 = rays(ur, right, pr)
        return _midpoint(c1, d1, c2, d2)[0]
    raise VisionError(f"method must be 'linear' or 'midpoint', got {method!r}")


def ray_gap(
    uv_left: Any,
    uv_right: Any,
    left: CameraIntrinsics,
    right: CameraIntrinsics,
    pose_left: Any,
    pose_right: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How well two viewing rays meet: gap (..., ) in metres and depths along each ray (m)."""
    c1, d1 = rays(uv_left, left, pose_left)
    c2, d2 = rays(uv_right, right, pose_right)
    _, gap, s, t = _midpoint(c1, d1, c2, d2)
    return gap, s, t


def triangulate_rig(uv_left: Any, uv_right: Any, rig: StereoRig, head_q: Any) -> np.ndarray:
    """Base-frame points from pixel pairs seen with head angles ``head_q`` (as the rig believes)."""
    pl, pr = rig.camera_poses(head_q)
    return triangulate(uv_left, uv_right, rig.left, rig.right, pl, pr)


@dataclass(frozen=True, eq=False)
class Sighting:
    """What the cameras made of one image pair.

    Attributes
    ----------
    position_m
        The ball in the base frame (3,), metres, or ``None`` when not located.
    left, right
        The detections in each image (``None``: not seen in that image).
    ray_gap_m
        Distance between the two viewing rays, metres (``None`` if not both seen).
    reason
        ``"ok"`` or why there is no position.
    """

    position_m: np.ndarray | None
    left: Detection | None
    right: Detection | None
    ray_gap_m: float | None
    reason: str

    @property
    def seen(self) -> bool:
        """Whether a position was found."""
        return self.position_m is not None


def observe(
    left_image: np.ndarray,
    right_image: np.ndarray,
    head_q: Any,
    rig: StereoRig | None = None,
    color: BallColor | None = None,
    *,
    max_ray_gap_m: float = 0.02,
    min_depth_m: float = 0.03,
    max_depth_m: float = 3.0,
    **detect_kwargs: Any,
) -> Sighting:
    """Detect the ball in both images and triangulate it into the base frame.

    The ray through the ball's centre in each image comes from its outline
    (:func:`ball_direction`: exact under perspective, and for a ball cut by
    the border); the two rays are intersected by linear triangulation.

    Parameters
    ----------
    left_image, right_image
        (H, W, 3) uint8 RGB images of the size in the rig's intrinsics.
    head_q
        The head's (pan, tilt) read when the images were taken, radians.
    rig
        What the robot believes about its cameras (default
        ``StereoRig.perfect()``: the true HOAP-3 cameras, as in the simulator).
    color
        The ball's colour.
    max_ray_gap_m
        Reject pairs whose viewing rays miss each other by more than this
        (the two detections are not the same object).
    min_depth_m, max_depth_m
        Reject points not within this range in front of both cameras.
    **detect_kwargs
        Passed to :func:`detect_ball`.
    """
    rig = rig if rig is not None else StereoRig.perfect()
    for eye, img, intr in (("left", left_image, rig.left), ("right", right_image, rig.right)):
        check_rgb(img, f"{eye} image")
        if img.shape[:2] != (intr.height, intr.width):
            raise VisionError(
                f"{eye} image is {img.shape[1]}x{img.shape[0]}, the {eye} camera's "
                f"calibration is for {intr.width}x{intr.height}"
            )
    det_l = detect_ball(left_image, color, **detect_kwargs)
    det_r = detect_ball(right_image, color, **detect_kwargs)
    if det_l is None or det_r is None:
        which = (
            "both images"
            if det_l is None and det_r is None
            else ("the left image" if det_l is None else "the right image")
        )
        return Sighting(None, det_l, det_r, None, f"not seen in {which}")
    pl, pr = rig.camera_poses(head_q)
    xy_l = ball_direction(det_l, rig.left)
    xy_r = ball_direction(det_r, rig.right)
    c1, d1 = _rays_normalized(xy_l, pl)
    c2, d2 = _rays_normalized(xy_r, pr)
    _, gap, s, t = _midpoint(c1, d1, c2, d2)
    gap_f = float(gap)
    if not np.isfinite(gap_f) or gap_f > max_ray_gap_m:
        return Sighting(None, det_l, det_r, gap_f, f"viewing rays miss by {gap_f * 1000:.0f} mm")
    if not (min_depth_m <= float(s) <= max_depth_m and min_depth_m <= float(t) <= max_depth_m):
        return Sighting(None, det_l, det_r, gap_f, "intersection not in front of the cameras")
    pos = _linear(xy_l, xy_r, invert_pose(pl), invert_pose(pr))
    return Sighting(pos, det_l, det_r, gap_f, "ok")


def locate(
    left_image: np.ndarray,
    right_image: np.ndarray,
    head_q: Any,
    rig: StereoRig | None = None,
    color: BallColor | None = None,
    **kwargs: Any,
) -> np.ndarray | None:
    """The ball's position in the base frame (3,), metres, or ``None`` if not seen.

    See :func:`observe` for the parameters.
    """
    return observe(left_image, right_image, head_q, rig, color, **kwargs).position_m
