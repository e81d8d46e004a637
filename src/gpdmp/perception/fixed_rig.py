"""Stereo vision with a fixed camera pair (an arm without a head).

The same pipeline as the HOAP-3's eyes (:mod:`gpdmp.perception`), with cameras fixed
in the world instead of on a moving head:

* :class:`FixedStereoRig`: what the robot believes about the pair (intrinsics and
  each camera's pose in the robot's base frame); saved as JSON or ``.npz``;
* :func:`calibrate_fixed_pair`: intrinsics and stereo extrinsics from chessboard
  images (:func:`gpdmp.perception.calibrate_stereo`), then the pair's pose in the base
  frame ("hand-eye" for a fixed camera) from the ball held in the hand at several
  postures: the cameras triangulate it in the left camera's frame, the arm's
  forward kinematics give it in the base frame, and the rigid transform between
  the two point sets (least squares, Kabsch) is the left camera's pose;
* :class:`FixedStereoEstimator`: the ball in the base frame from one image pair
  (:func:`gpdmp.perception.observe`: detection, outline rays, triangulation);
* :func:`locate_endpoints`: the paper's camera-seen endpoints (Fig. 7), each
  demonstration's final posture played with the ball in the hand;
* :func:`measure_fixed_accuracy`: triangulation error over a set of ball positions.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import atomic_write, atomic_write_text, load_json, load_npz
from gpdmp.errors import VisionError
from gpdmp.perception.active import BiasReport, chessboard_poses, move_arm, workspace_grid
from gpdmp.perception.calibration import Chessboard, StereoCalibration, calibrate_stereo
from gpdmp.perception.camera import (
    CameraIntrinsics,
    _finite,
    _whole,
    as_pose,
    invert_pose,
    project_points,
)
from gpdmp.perception.detection import BallColor
from gpdmp.perception.stereo import Sighting, observe

_FORMAT = "gpdmp-fixed-stereo-rig"
_VERSION = 1
#: Farthest a fixed camera may be from the robot's base, metres.
MAX_CAMERA_DISTANCE_M: float = 100.0
#: Largest fixed stereo rig file read by :meth:`FixedStereoRig.load`, bytes.
MAX_RIG_FILE_BYTES: int = 16 * 2**20
_NO_HEAD = np.zeros(0)


def _no_head(head_q: Any) -> None:
    if head_q is not None and np.asarray(head_q).size != 0:
        raise VisionError("a fixed stereo pair has no head: head angles must be empty or None")


def _rigid_pose(pose: Any, what: str) -> np.ndarray:
    T = as_pose(pose, what).copy()
    if T.shape != (4, 4):
        raise VisionError(f"{what} must be one 4 x 4 pose, got {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) <= 0:
        raise VisionError(f"{what}: the rotation part is not a rotation matrix")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise VisionError(f"{what}: the last row must be (0, 0, 0, 1)")
    dist = float(np.linalg.norm(T[:3, 3]))
    if dist > MAX_CAMERA_DISTANCE_M:
        raise VisionError(
            f"{what}: the camera is {dist:.3g} m from the base, more than "
            f"{MAX_CAMERA_DISTANCE_M:g} m"
        )
    T.setflags(write=False)
    return T


@dataclass(frozen=True, eq=False)
class FixedStereoRig:
    """A stereo pair fixed in the world: intrinsics and poses in the robot's base frame.

    It offers what :func:`gpdmp.perception.observe` and :func:`gpdmp.perception.chessboard_poses`
    use of a :class:`gpdmp.perception.StereoRig` (``left``, ``right``,
    ``camera_poses(head_q)``, ``project(points, head_q)``); the head angles are
    ignored and must be empty (``np.zeros(0)``) or None.

    Parameters
    ----------
    left, right
        Each camera's intrinsics.
    left_pose, right_pose
        Base <- camera poses (4, 4), OpenCV camera axes (x right, y down, z
        forward), metres.
    name
        A label.
    stereo_rms_px
        RMS reprojection error of the stereo calibration (NaN if not calibrated).
    hand_eye_rms_m
        RMS residual of the base-frame registration, metres (NaN if not calibrated).
    n_views, n_points
        Chessboard pairs and ball positions the calibration used (0 if none).
    """

    left: CameraIntrinsics
    right: CameraIntrinsics
    left_pose: np.ndarray
    right_pose: np.ndarray
    name: str = "fixed"
    stereo_rms_px: float = math.nan
    hand_eye_rms_m: float = math.nan
    n_views: int = 0
    n_points: int = 0

    def __post_init__(self) -> None:
        for eye in ("left", "right"):
            if not isinstance(getattr(self, eye), CameraIntrinsics):
                raise VisionError(f"{eye} must be CameraIntrinsics")
            object.__setattr__(
                self, f"{eye}_pose", _rigid_pose(getattr(self, f"{eye}_pose"), f"{eye}_pose")
            )
        if self.baseline_m < 1e-4:
            raise VisionError("the two cameras of a stereo pair must not coincide")
        if not isinstance(self.name, str):
            raise VisionError(f"name must be a string, got {type(self.name).__name__}")
        for field, unit in (("stereo_rms_px", "pixels"), ("hand_eye_rms_m", "metres")):
            v = getattr(self, field)
            v = math.nan if v is None else v
            if not (isinstance(v, float) and math.isnan(v)):
                v = _finite(v, field)
                if v < 0:
                    raise VisionError(f"{field} must be >= 0 {unit} (or null), got {v}")
            object.__setattr__(self, field, float(v))
        for field in ("n_views", "n_points"):
            object.__setattr__(self, field, _whole(getattr(self, field), field, 0, 1_000_000))

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_robot(cls, robot: Any) -> FixedStereoRig:
        """The true rig of a simulated arm (:class:`gpdmp.sim.MujocoArmRobot`): exact cameras."""
        try:
            intr = robot.scene.intrinsics
            left, right = robot.camera_pose("left"), robot.camera_pose("right")
        except AttributeError as err:
            raise VisionError(
                "from_robot needs a simulated arm with fixed cameras (MujocoArmRobot)"
            ) from err
        return cls(intr, intr, left, right, "truth")

    @classmethod
    def from_calibration(
        cls, calibration: StereoCalibration, left_pose: Any, **info: Any
    ) -> FixedStereoRig:
        """From a stereo calibration and the left camera's pose in the base frame."""
        lp = _rigid_pose(left_pose, "left_pose")
        right_pose = lp @ invert_pose(calibration.left_to_right)
        return cls(
            calibration.left.intrinsics,
            calibration.right.intrinsics,
            lp,
            right_pose,
            info.pop("name", "calibrated"),
            stereo_rms_px=calibration.rms_px,
            n_views=calibration.n_pairs,
            **info,
        )

    # ------------------------------------------------------------ geometry
    @property
    def baseline_m(self) -> float:
        """Distance between the camera centres, metres."""
        return float(np.linalg.norm(self.left_pose[:3, 3] - self.right_pose[:3, 3]))

    def camera_poses(self, head_q: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Base <- camera poses (left, right), (4, 4) each; ``head_q`` must be empty or None."""
        _no_head(head_q)
        return self.left_pose, self.right_pose

    def camera_pose(self, eye: str = "left") -> np.ndarray:
        """Pose of one camera (``"left"`` or ``"right"``)."""
        if eye not in ("left", "right"):
            raise VisionError(f"eye must be 'left' or 'right', got {eye!r}")
        return self.left_pose if eye == "left" else self.right_pose

    def project(self, points_m: Any, head_q: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (left, right) of base-frame points (..., 3)."""
        _no_head(head_q)
        return (
            project_points(points_m, self.left_pose, self.left),
            project_points(points_m, self.right_pose, self.right),
        )

    def sees(self, points_m: Any, margin_px: float = 0.0) -> np.ndarray:
        """Whether points (..., 3) project inside both images (``margin_px`` from the border)."""
        ul, ur = self.project(points_m)
        return self.left.contains(ul, margin_px) & self.right.contains(ur, margin_px)

    # ------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (:meth:`from_dict` reads it)."""

        def num(v: float) -> float | None:
            return None if not math.isfinite(v) else float(v)

        return {
            "format": _FORMAT,
            "version": _VERSION,
            "name": self.name,
            "left": self.left.to_dict(),
            "right": self.right.to_dict(),
            "left_pose": [[float(v) for v in row] for row in self.left_pose],
            "right_pose": [[float(v) for v in row] for row in self.right_pose],
            "stereo_rms_px": num(self.stereo_rms_px),
            "hand_eye_rms_m": num(self.hand_eye_rms_m),
            "n_views": self.n_views,
            "n_points": self.n_points,
        }

    @classmethod
    def from_dict(cls, data: Any) -> FixedStereoRig:
        """Inverse of :meth:`to_dict`; :class:`VisionError` naming the bad field.

        Every field is checked: intrinsics (finite, positive focal lengths and image
        size), both poses (finite 4 x 4 rigid transforms with an orthonormal rotation
        of det +1, within :data:`MAX_CAMERA_DISTANCE_M` of the base), a non-zero
        baseline, RMS errors finite and >= 0 (or null: not calibrated) and whole
        counts >= 0.
        """
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise VisionError(f"not a gpdmp fixed stereo rig (expected format {_FORMAT!r})")
        if data.get("version") != _VERSION:
            raise VisionError(f"unsupported fixed stereo rig version {data.get('version')!r:.40}")
        missing = [k for k in ("left", "right", "left_pose", "right_pose") if k not in data]
        if missing:
            raise VisionError(f"the fixed stereo rig lacks the field(s) {', '.join(missing)}")
        eyes = []
        for eye in ("left", "right"):
            try:
                eyes.append(CameraIntrinsics.from_dict(data[eye]))
            except VisionError as exc:
                raise VisionError(f"{eye}: {exc}") from None
        poses = []
        for key in ("left_pose", "right_pose"):
            try:
                poses.append(np.asarray(data[key], dtype=float))
            except (TypeError, ValueError, OverflowError):
                raise VisionError(f"{key} must be a 4 x 4 matrix of numbers") from None
        return cls(
            eyes[0],
            eyes[1],
            poses[0],
            poses[1],
            data.get("name", "fixed"),
            data.get("stereo_rms_px"),  # type: ignore[arg-type]
            data.get("hand_eye_rms_m"),  # type: ignore[arg-type]
            data.get("n_views", 0),
            data.get("n_points", 0),
        )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write to ``.json`` or ``.npz`` (no pickles), atomically; returns the path."""
        path = Path(path)
        if path.suffix == ".json":
            atomic_write_text(
                path, json.dumps(self.to_dict(), indent=2) + "\n", error_cls=VisionError
            )
        elif path.suffix == ".npz":
            text = json.dumps(self.to_dict())
            with atomic_write(path, "wb", error_cls=VisionError) as fh:
                np.savez(fh, rig_json=np.array(text))
        else:
            raise VisionError(f"a fixed stereo rig is saved as .json or .npz, got {path.name!r}")
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> FixedStereoRig:
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if not path.exists():
            raise VisionError(f"{path}: no such fixed stereo rig file")
        what = "gpdmp fixed stereo rig"
        try:
            if path.suffix == ".npz":
                arrays = load_npz(
                    path, VisionError, what, required=("rig_json",), max_bytes=MAX_RIG_FILE_BYTES
                )
                raw = arrays["rig_json"]
                if raw.ndim != 0 or raw.dtype.kind != "U":
                    raise VisionError(
                        f"{str(path)!r}: rig_json must be one string, got {raw.dtype} {raw.shape}"
                    )
                source: Any = str(raw)
            else:
                source = path
            data = load_json(source, error_cls=VisionError, what=what, max_bytes=MAX_RIG_FILE_BYTES)
        except (OSError, VisionError) as exc:
            raise VisionError(f"{path}: not a fixed stereo rig file ({exc})") from None
        try:
            return cls.from_dict(data)
        except VisionError as exc:
            raise VisionError(f"{str(path)!r}: bad fixed stereo rig: {exc}") from None


# ---------------------------------------------------------------------- estimation
class FixedStereoEstimator:
    """The ball in the base frame from the fixed pair's current images.

    Parameters
    ----------
    rig
        What the robot believes about its cameras (e.g. from :func:`calibrate_fixed_pair`).
    color
        The ball's colour (default saturated red).
    **observe_kwargs
        Passed to :func:`gpdmp.perception.observe` (``max_ray_gap_m``, depth range,
        detection settings).
    """

    def __init__(
        self, rig: FixedStereoRig, color: BallColor | None = None, **observe_kwargs: Any
    ) -> None:
        if not isinstance(rig, FixedStereoRig):
            raise VisionError(f"rig must be a FixedStereoRig, got {type(rig).__name__}")
        self.rig = rig
        self.color = color
        self._kwargs = observe_kwargs
        self.last: Sighting | None = None

    def observe(self, left: np.ndarray, right: np.ndarray) -> Sighting:
        """Detect and triangulate in one image pair (the full :class:`Sighting`)."""
        self.last = observe(left, right, _NO_HEAD, self.rig, self.color, **self._kwargs)  # type: ignore[arg-type]
        return self.last

    def estimate(self, robot: Any) -> np.ndarray | None:
        """Grab the robot's image pair and return the ball (3,) metres, base frame, or None."""
        left, right = robot.grab_images()
        return self.observe(left, right).position_m

    def truth(self, robot: Any) -> np.ndarray | None:
        """The simulated ball's true position (3,), or None for a robot that does not know it."""
        get = getattr(robot, "ball_position", None)
        return None if get is None else np.asarray(get(), dtype=float)


# ---------------------------------------------------------------------- calibration
def _board_of(robot: Any) -> Chessboard:
    try:
        cb = robot.scene.config.chessboard
    except AttributeError as err:
        raise VisionError("give board= (the robot does not describe its chessboard)") from err
    return Chessboard(cb.inner_corners[0], cb.inner_corners[1], cb.square_m)


def _spread(points: np.ndarray, k: int, seed: int) -> np.ndarray:
    """Indices of ``k`` points spread out (farthest-point sampling from a seeded start)."""
    rng = np.random.default_rng(seed)
    chosen = [int(rng.integers(len(points)))]
    d = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < min(k, len(points)):
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(points - points[i], axis=1))
    return np.array(chosen)


def _natural_postures(arm: Any, points_m: np.ndarray) -> np.ndarray:
    """Postures reaching ``points_m`` by inverse kinematics from the initial posture (unreachable skipped)."""
    out = []
    for p in points_m:
        try:
            out.append(arm.inverse_kinematics(p, arm.initial_posture_rad))
        except ValueError:
            continue
    if not out:
        raise VisionError("none of the hand positions for the calibration is reachable")
    return np.array(out)


def kabsch(source: Any, target: Any) -> tuple[np.ndarray, float]:
    """The rigid transform (4, 4) minimising ``sum |T source_i - target_i|^2``, and its RMS residual (m)."""
    a = np.asarray(source, dtype=float)
    b = np.asarray(target, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3 or len(a) < 3:
        raise VisionError(f"need two (N >= 3, 3) point sets of one shape, got {a.shape}, {b.shape}")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    if np.linalg.matrix_rank(a - ca, tol=1e-6) < 2:
        raise VisionError("the points for the registration are (nearly) on a line")
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    R = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = cb - R @ ca
    res = (a @ R.T + T[:3, 3]) - b
    return T, float(np.sqrt(np.mean(np.sum(res**2, axis=1))))


@dataclass(frozen=True, eq=False)
class FixedPairSettings:
    """The views, postures and marker of :func:`calibrate_fixed_pair` (each also a keyword of it).

    Attributes
    ----------
    board_poses
        Base <- board poses (4, 4) to show the chessboard at; default ``n_views``
        poses ``distance_m`` in front of the pair, planned with ``planning_rig``.
    n_views, distance_m
        How many board poses to plan, and their distance range from the pair, metres.
    subpix_window
        ``cornerSubPix`` window for 320 x 240 images (see :func:`find_chessboard`).
    hand_postures_rad
        Arm postures (N, n) at which the marker is seen; default ``n_hand``
        postures reaching spread-out points of the task region the pair sees.
    n_hand
        How many hand postures to plan.
    marker_offset_m
        Where the ball sits on the tool, metres in the tip frame (default 4 cm
        beyond the tip along its z axis; zeros: the tip itself, for arms
        without :meth:`tip_pose`).
    move_time_s
        Duration of each arm move (minimum jerk), seconds.
    planning_rig
        Where the cameras roughly are, to plan board poses and hand postures
        (default :meth:`FixedStereoRig.from_robot`, the simulated truth; on a
        real robot, give rough poses or give the poses and postures yourself).
        The result does not depend on it beyond that choice.
    color
        The ball's colour.
    seed
        Seed of the planned board poses and of the spread of hand positions.
    """

    board_poses: Sequence[np.ndarray] | None = None
    n_views: int = 24
    distance_m: tuple[float, float] = (0.25, 0.36)
    subpix_window: tuple[int, int] = (4, 4)
    hand_postures_rad: Any = None
    n_hand: int = 14
    marker_offset_m: Sequence[float] = (0.0, 0.0, 0.04)
    move_time_s: float = 0.8
    planning_rig: FixedStereoRig | None = None
    color: BallColor | None = None
    seed: int = 0


_FIXED_PAIR_NAMES = tuple(f.name for f in fields(FixedPairSettings))


def calibrate_fixed_pair(
    robot: Any,
    board: Chessboard | None = None,
    *,
    settings: FixedPairSettings | None = None,
    show_board: Callable[[np.ndarray], None] | None = None,
    hide_board: Callable[[], None] | None = None,
    place_ball: Callable[[Any], None] | None = None,
    **keywords: Any,
) -> FixedStereoRig:
    """Calibrate a fixed stereo pair on the robot: intrinsics, stereo extrinsics, pose in the base frame.

    1. The chessboard is shown at ``board_poses`` (default: ``n_views`` poses
       ``distance_m`` in front of the pair, planned with ``planning_rig``, fully in
       both images) and each image pair is grabbed; :func:`gpdmp.perception.calibrate_stereo`
       gives both cameras' intrinsics (OpenCV's 5-coefficient model) and the
       right camera relative to the left one.
    2. The arm goes to each of ``hand_postures_rad`` (default: inverse kinematics,
       from the initial posture, of ``n_hand`` points of the robot's sampled task
       region that the planning rig sees, spread out), the ball is fixed to the
       tool at ``marker_offset_m`` in the tip frame (``place_ball(robot)``,
       default ``robot.attach_ball(marker_offset_m)``: a calibration marker on
       the tool, clear of the fingers that would hide part of a ball held
       between them), the cameras triangulate it in the left camera's frame,
       and the tip pose from forward kinematics of the measured joints gives it
       in the base frame; the rigid transform between the two point sets is the
       left camera's pose (:func:`kabsch`; points off by more than three times
       the median residual, and 2 mm, are dropped once and the fit repeated).

    Parameters
    ----------
    robot
        A robot with the fixed pair: ``grab_images``, ``read_arm``,
        ``command_arm``, ``wait_tick``, ``kinematics``; for the defaults also
        ``pose_chessboard``, ``hide_chessboard``, ``place_ball_in_hand``,
        ``set_hand``, ``scene`` (:class:`gpdmp.sim.MujocoArmRobot`).
    board
        The chessboard (default the simulated scene's).
    settings
        The views, postures and marker (:class:`FixedPairSettings`; default
        ``FixedPairSettings()``).
    show_board, hide_board
        ``show_board(T_base_board)`` poses the chessboard, ``hide_board()`` hides
        it (default the robot's ``pose_chessboard`` and ``hide_chessboard``).
    place_ball
        ``place_ball(robot)`` fixes the ball to the tool (default
        ``robot.attach_ball(marker_offset_m)``).
    **keywords
        Any field of :class:`FixedPairSettings` (``board_poses``, ``n_views``,
        ``distance_m``, ``subpix_window``, ``hand_postures_rad``, ``n_hand``,
        ``marker_offset_m``, ``move_time_s``, ``planning_rig``, ``color``,
        ``seed``), overriding ``settings``.

    Returns
    -------
    FixedStereoRig
        The calibrated rig (with ``stereo_rms_px``, ``hand_eye_rms_m``).

    Raises
    ------
    VisionError
        Too few boards found (see :func:`calibrate_stereo`), fewer than 4 hand
        positions seen, or bad arguments.
    """
    unknown = sorted(set(keywords) - set(_FIXED_PAIR_NAMES))
    if unknown:
        raise TypeError(f"calibrate_fixed_pair() got an unexpected keyword argument {unknown[0]!r}")
    s = replace(settings or FixedPairSettings(), **keywords)
    board = board or _board_of(robot)
    show = show_board or getattr(robot, "pose_chessboard", None)
    hide = hide_board or getattr(robot, "hide_chessboard", None)
    offset = _marker_offset(robot, s.marker_offset_m)
    place = place_ball or (lambda r: r.attach_ball(offset))
    if show is None:
        raise VisionError("give show_board= (the robot cannot pose a chessboard)")
    if not callable(place):
        raise VisionError("place_ball must be a callable place_ball(robot)")
    if not (math.isfinite(s.move_time_s) and s.move_time_s > 0):
        raise VisionError(f"move_time_s must be positive, got {s.move_time_s}")
    plan = s.planning_rig or FixedStereoRig.from_robot(robot)
    stereo = _stereo_from_boards(robot, board, show, hide, plan, s)
    # the pair in the left camera's frame, for triangulating the ball on the tool
    cam_rig = FixedStereoRig.from_calibration(stereo, np.eye(4), name="camera frame")
    estimator = FixedStereoEstimator(cam_rig, s.color)
    postures = _hand_postures(robot, plan, s)
    cam_pts, base_pts = _marker_points(robot, postures, estimator, place, offset, s.move_time_s)
    T, rms, n_points = _hand_eye(np.array(cam_pts), np.array(base_pts))
    return FixedStereoRig.from_calibration(
        stereo, T, name="calibrated", hand_eye_rms_m=rms, n_points=n_points
    )


def _marker_offset(robot: Any, marker_offset_m: Sequence[float]) -> np.ndarray:
    offset = np.asarray(marker_offset_m, dtype=float)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise VisionError(f"marker_offset_m must be 3 finite numbers, got {marker_offset_m!r}")
    if np.any(offset != 0) and not hasattr(robot.kinematics, "tip_pose"):
        raise VisionError("marker_offset_m needs an arm model with tip_pose (orientation)")
    return offset


def _stereo_from_boards(
    robot: Any,
    board: Chessboard,
    show: Callable[[np.ndarray], None],
    hide: Callable[[], None] | None,
    plan: FixedStereoRig,
    s: FixedPairSettings,
) -> StereoCalibration:
    """Step 1: the board shown at each pose, the image pairs grabbed, :func:`calibrate_stereo`."""
    board_poses = s.board_poses
    if board_poses is None:
        board_poses = chessboard_poses(
            plan, _NO_HEAD, board, s.n_views, distance_m=s.distance_m, seed=s.seed
        )  # type: ignore[arg-type]
    lefts, rights = [], []
    for pose in board_poses:
        show(np.asarray(pose, dtype=float))
        left, right = robot.grab_images()
        lefts.append(left)
        rights.append(right)
    if hide is not None:
        hide()
    return calibrate_stereo(
        lefts,
        rights,
        board,
        names=[f"view {i}" for i in range(len(lefts))],
        subpix_window=s.subpix_window,
    )


def _hand_postures(robot: Any, plan: FixedStereoRig, s: FixedPairSettings) -> np.ndarray:
    """The given hand postures, or ``n_hand`` reaching spread-out task points the pair sees."""
    hand_postures_rad = s.hand_postures_rad
    if hand_postures_rad is None:
        try:
            ws = robot.scene.workspace
        except AttributeError as err:
            raise VisionError(
                "give hand_postures_rad= (the robot has no sampled workspace)"
            ) from err
        seen = plan.sees(ws.task_points_m, margin_px=25.0)
        if np.count_nonzero(seen) < 4:
            raise VisionError("the cameras see fewer than 4 sampled hand positions")
        pts = ws.task_points_m[seen]
        hand_postures_rad = _natural_postures(robot.kinematics, pts[_spread(pts, s.n_hand, s.seed)])
    postures = np.asarray(robot.kinematics.check_joints(hand_postures_rad), dtype=float)
    if postures.ndim != 2:
        raise VisionError(f"hand_postures_rad must have shape (N, n), got {postures.shape}")
    return postures


def _marker_points(
    robot: Any,
    postures: np.ndarray,
    estimator: FixedStereoEstimator,
    place: Callable[[Any], None],
    offset: np.ndarray,
    move_time_s: float,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Step 2: the marker in the left camera's frame and in the base frame, at each posture seen."""
    cam_pts, base_pts = [], []
    for q in postures:
        move_arm(robot, q, move_time_s)
        place(robot)
        p = estimator.estimate(robot)
        if p is not None:
            q_now = robot.read_arm()
            if np.any(offset != 0):
                tip = np.asarray(robot.kinematics.tip_pose(q_now), dtype=float)
                base_pts.append(tip[:3, :3] @ offset + tip[:3, 3])
            else:
                base_pts.append(robot.kinematics.forward_kinematics(q_now))
            cam_pts.append(p)
        robot.set_hand(False)
    if len(cam_pts) < 4:
        raise VisionError(
            f"the cameras saw the ball on the tool at only {len(cam_pts)} of {len(postures)} "
            "postures (need 4); choose postures in view"
        )
    return cam_pts, base_pts


def _hand_eye(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float, int]:
    """Base <- left camera by :func:`kabsch`, refitted once without the outliers (more than
    three times the median residual, and 2 mm); the pose, its RMS (m) and the points kept."""
    T, rms = kabsch(a, b)
    residual = np.linalg.norm(a @ T[:3, :3].T + T[:3, 3] - b, axis=1)
    keep = residual <= max(3.0 * float(np.median(residual)), 2e-3)
    if not np.all(keep) and np.count_nonzero(keep) >= 4:
        a, b = a[keep], b[keep]
        T, rms = kabsch(a, b)
    return T, rms, len(a)


# ---------------------------------------------------------------------- endpoints, accuracy
def _final_postures(demos: Any, n: int) -> np.ndarray:
    if isinstance(demos, np.ndarray):
        arr = np.asarray(demos, dtype=float)
        if arr.ndim == 2 and arr.shape[1] == n:
            return arr
        raise VisionError(f"postures must have shape (N, {n}), got {arr.shape}")
    rows = []
    for d in demos:
        pos = getattr(d, "positions", d)
        a = np.asarray(pos, dtype=float)
        a = a[-1] if a.ndim == 2 else a
        if a.shape != (n,):
            raise VisionError(
                f"a demonstration's final posture must have {n} joints, got {a.shape}"
            )
        rows.append(a)
    if not rows:
        raise VisionError("no demonstrations")
    return np.array(rows)


def locate_endpoints(
    robot: Any,
    demos: Any,
    rig: FixedStereoRig,
    *,
    place_ball: Callable[[Any], None] | None = None,
    color: BallColor | None = None,
    move_time_s: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
    **observe_kwargs: Any,
) -> list[np.ndarray | None]:
    """Camera-seen endpoints (paper Fig. 7) with the fixed pair.

    For each demonstration the arm moves to its final posture (minimum jerk,
    ``move_time_s``), the ball is put in the hand (``place_ball(robot)``,
    default ``robot.place_ball_in_hand()``), the pair triangulates it, and the
    hand opens again.

    Parameters
    ----------
    demos
        Final postures (N, n), or demonstrations (objects with ``positions``
        (T, n), e.g. :class:`gpdmp.learning.database.Demonstration`, or (T, n) arrays):
        their last row is used.

    Returns
    -------
    list of numpy.ndarray or None
        The camera-seen endpoint (3,) metres, base frame, per demonstration;
        None where the ball was not seen. Store them with
        ``MovementDatabase.set_camera_endpoints``.
    """
    n = int(robot.kinematics.n_joints)
    postures = _final_postures(demos, n)
    robot.kinematics.check_joints(postures)
    place = place_ball or (lambda r: r.place_ball_in_hand())
    estimator = FixedStereoEstimator(rig, color, **observe_kwargs)
    out: list[np.ndarray | None] = []
    for i, q in enumerate(postures):
        move_arm(robot, q, move_time_s)
        place(robot)
        out.append(estimator.estimate(robot))
        robot.set_hand(False)
        if progress is not None:
            progress(i + 1, len(postures))
    return out


def measure_fixed_accuracy(
    robot: Any,
    rig: FixedStereoRig,
    points_m: Any = None,
    *,
    spacing_m: float = 0.05,
    color: BallColor | None = None,
    **observe_kwargs: Any,
) -> BiasReport:
    """Put the ball at each point (``robot.set_ball``), triangulate it, compare with the truth.

    ``points_m`` default: a grid of ``spacing_m`` over the 20-80 % box of the
    simulated workspace's task region, where the true cameras see it. The arm
    stays where it is (it may hide some points: they count as not seen).
    """
    if points_m is None:
        ws = robot.scene.workspace
        grid = workspace_grid(
            *zip(ws.box_lo_m, ws.box_hi_m, strict=True),
            spacing_m=spacing_m,  # type: ignore[arg-type]
        )
        truth_rig = FixedStereoRig.from_robot(robot)
        points_m = grid[truth_rig.sees(grid, margin_px=20.0)]
    pts = np.asarray(points_m, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise VisionError(f"points_m must be finite with shape (N, 3), got {pts.shape}")
    estimator = FixedStereoEstimator(rig, color, **observe_kwargs)
    est = np.full_like(pts, np.nan)
    for i, p in enumerate(pts):
        robot.set_ball(p)
        e = estimator.estimate(robot)
        if e is not None:
            est[i] = e
    return BiasReport(pts, est, np.zeros((len(pts), 0)))
