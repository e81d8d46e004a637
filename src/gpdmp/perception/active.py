"""Active vision on a robot: error models, the bias they cause, tracking, and Fig. 7's trick.

* :class:`VisionErrorModel` describes how the robot's belief about its eyes
  (a :class:`StereoRig`) differs from the truth; its default is the paper's
  situation: the nominal camera placement of Fig. 3, which leaves out the eyes'
  5 cm forward offset, plus small head encoder offsets.
* :func:`measure_bias` computes, by pure geometry, where the robot believes a
  set of points are after servoing its head onto each of them (project with
  the true cameras, triangulate with the believed ones).
* :func:`track_and_locate` runs the head servo (eqs. 12-13) on a robot's images
  until the ball is centred, then triangulates it.
* :func:`camera_endpoints` is the bias cancellation of Fig. 7: the hand is put
  at each demonstration's final posture with a ball in it, and the cameras say
  where they see it; training on those endpoints cancels the cameras' bias.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.core.dmp import minimum_jerk
from gpdmp.errors import VisionError
from gpdmp.perception.calibration import Chessboard, StereoCalibration, calibrate_stereo
from gpdmp.perception.camera import CameraIntrinsics, StereoRig, to_camera_frame
from gpdmp.perception.detection import BallColor
from gpdmp.perception.servo import ServoGains, servo_step
from gpdmp.perception.stereo import triangulate_rig
from gpdmp.perception.tracking import (  # noqa: F401  (their old home)
    TrackResult,
    TrackSettings,
    track_and_locate,
)
from gpdmp.robot.hoap3 import HOAP3, Robot

_DEG = math.pi / 180.0

#: Default head encoder offsets of the imperfect model, (pan, tilt) radians.
DEFAULT_HEAD_OFFSET_RAD: tuple[float, float] = (-2.0 * _DEG, -3.0 * _DEG)


@dataclass(frozen=True)
class VisionErrorModel:
    """How the robot's model of its cameras is wrong (builds the believed :class:`StereoRig`).

    Parameters
    ----------
    mounting
        ``"paper"``: the paper's base-to-camera placement (Fig. 3, (-2, 3, 22.4)
        cm at zero head angles): cameras on the tilt axis, without the eyes'
        5 cm forward offset. ``"true"``: the real placement.
    head_offset_rad
        Encoder offsets of (pan, tilt), radians: believed minus true angle.
        Default (-2, -3) degrees: with the paper's mounting this gives a bias of
        54 mm on average over the paper's plate area (the paper: 63 mm); the
        mounting alone gives exactly the missing 50 mm.
    focal_scale
        Factor on both cameras' focal lengths (1 = exact).
    principal_shift_px
        Shift of both cameras' principal points, pixels.
    calibration
        If given, the cameras' intrinsics (and the right camera's placement
        relative to the left, from the stereo extrinsics) come from this
        calibration instead of the truth; ``focal_scale`` and
        ``principal_shift_px`` then apply on top of it.

    Examples
    --------
    >>> rig = VisionErrorModel().rig()          # the paper's imperfect model
    >>> float(rig.left_in_head[0, 3])           # no forward offset
    0.0
    >>> VisionErrorModel.perfect().rig().name
    'perfect'
    """

    mounting: str = "paper"
    head_offset_rad: tuple[float, float] = DEFAULT_HEAD_OFFSET_RAD
    focal_scale: float = 1.0
    principal_shift_px: tuple[float, float] = (0.0, 0.0)
    calibration: StereoCalibration | None = None

    def __post_init__(self) -> None:
        if self.mounting not in ("paper", "true"):
            raise VisionError(f"mounting must be 'paper' or 'true', got {self.mounting!r}")
        off = tuple(float(v) for v in self.head_offset_rad)
        if len(off) != 2 or not all(math.isfinite(v) for v in off):
            raise VisionError(
                f"head_offset_rad must be two finite angles, got {self.head_offset_rad!r}"
            )
        object.__setattr__(self, "head_offset_rad", off)
        if not (math.isfinite(self.focal_scale) and self.focal_scale > 0):
            raise VisionError(f"focal_scale must be positive, got {self.focal_scale}")

    @classmethod
    def perfect(cls) -> VisionErrorModel:
        """No error at all: the believed rig is the true one."""
        return cls(mounting="true", head_offset_rad=(0.0, 0.0))

    @property
    def is_perfect(self) -> bool:
        """Whether this model introduces no error."""
        return (
            self.mounting == "true"
            and self.head_offset_rad == (0.0, 0.0)
            and self.focal_scale == 1.0
            and tuple(self.principal_shift_px) == (0.0, 0.0)
            and self.calibration is None
        )

    def rig(self, robot: HOAP3 | None = None) -> StereoRig:
        """The rig the robot believes in, for a robot whose true model is ``robot``."""
        robot = robot or HOAP3()
        if self.is_perfect:
            return StereoRig.perfect(robot)
        base = StereoRig.perfect(robot) if self.mounting == "true" else StereoRig.paper(robot)
        if self.calibration is not None:
            base = base.with_calibration(self.calibration)
        left = base.left.perturbed(self.focal_scale, tuple(self.principal_shift_px))  # type: ignore[arg-type]
        right = base.right.perturbed(self.focal_scale, tuple(self.principal_shift_px))  # type: ignore[arg-type]
        rig = base.with_intrinsics(left, right).with_head_offset(self.head_offset_rad)
        object.__setattr__(rig, "name", f"{self.mounting}-mounting")
        return rig


# --------------------------------------------------------------------------- geometry only


def _points_m(points_m: Any, what: str = "points_m") -> np.ndarray:
    pts = np.asarray(points_m, dtype=float)
    if pts.ndim == 1 and pts.shape == (3,):
        pts = pts[None]
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise VisionError(f"{what} must have shape (N, 3) (metres), got {np.shape(points_m)}")
    if not np.all(np.isfinite(pts)):
        raise VisionError(f"{what} contains NaN or inf")
    return pts


def servo_onto_points(
    points_m: Any,
    truth: StereoRig,
    servo_intrinsics: CameraIntrinsics | None = None,
    *,
    head_q0: Any = (0.0, 0.0),
    gains: ServoGains | None = None,
    n_steps: int = 40,
) -> tuple[np.ndarray, np.ndarray]:
    """Where the head ends when it servos (eqs. 12-13) onto each point, by pure geometry.

    The object is projected into the TRUE right camera; the servo reads the
    pixel through ``servo_intrinsics`` (the believed right camera; default the
    true one), as the robot would.

    Returns
    -------
    head_q : numpy.ndarray
        Final (pan, tilt) per point (N, 2), radians.
    error_px : numpy.ndarray
        Final distance of the object's image from the servo's principal point (N,).
    """
    pts = _points_m(points_m)
    intr = servo_intrinsics or truth.right
    gains = gains or ServoGains()
    lim = truth.kinematics.head_limits
    head = np.broadcast_to(np.asarray(head_q0, dtype=float), (len(pts), 2)).copy()
    for _ in range(n_steps):
        cam = to_camera_frame(pts, truth.camera_pose(head, "right"))
        uv = truth.right.project(cam)
        xy = intr.normalize(np.nan_to_num(uv, nan=0.0))
        head = servo_step(head, np.where(cam[:, 2:3] > 0, xy, 0.0), gains, lim)
    uv = truth.right.project(to_camera_frame(pts, truth.camera_pose(head, "right")))
    err = np.hypot(uv[:, 0] - intr.cx, uv[:, 1] - intr.cy)
    return head, np.where(np.isfinite(err), err, np.inf)


def aim_head(
    rig: StereoRig,
    point_m: Any,
    *,
    margin_px: float = 10.0,
    step_rad: float = 1.0 * _DEG,
) -> np.ndarray | None:
    """Head angles that show a known point in both images, nearest the right image's centre.

    Where the head must look to see an object whose position the robot
    already knows (for the ball in its own hand: the arm's forward kinematics):
    the head is put there directly instead of searching. The believed
    cameras (``rig``, with its head offset) are searched over the head's
    range on a ``step_rad`` grid, then refined by eqs. 12-13 in geometry; of
    the angles that put the point at least ``margin_px`` inside both images,
    the one nearest the right camera's centre is returned (what the head
    servo converges to, or the best view at the end of the head's range).

    Returns
    -------
    numpy.ndarray or None
        (pan, tilt) radians as the robot reads them, or ``None`` if no angles
        within the head's range show the point in both images.
    """
    p = _points_m(point_m, "point_m")[0]
    if not (math.isfinite(step_rad) and step_rad > 0):
        raise VisionError(f"step_rad must be a positive angle, got {step_rad}")
    lim = rig.kinematics.head_limits
    pans = np.arange(lim[0, 0], lim[0, 1] + 1e-9, step_rad)
    tilts = np.arange(lim[1, 0], lim[1, 1] + 1e-9, step_rad)
    heads = np.stack(np.meshgrid(pans, tilts, indexing="ij"), axis=-1).reshape(-1, 2)
    ul, ur = rig.project(np.broadcast_to(p, (len(heads), 3)), heads)
    pl, pr = rig.camera_poses(heads)
    in_front = np.einsum("ni,ni->n", p - pl[:, :3, 3], pl[:, :3, 2]) > 0
    in_front &= np.einsum("ni,ni->n", p - pr[:, :3, 3], pr[:, :3, 2]) > 0
    ok = in_front & rig.left.contains(ul, margin_px) & rig.right.contains(ur, margin_px)
    if not np.any(ok):
        return None
    cost = np.where(ok, np.hypot(ur[:, 0] - rig.right.cx, ur[:, 1] - rig.right.cy), np.inf)
    head = heads[int(np.argmin(cost))]
    # refine with the servo law on the model (sub-grid), kept only if still in both images
    for _ in range(20):
        cam = to_camera_frame(p[None], rig.camera_pose(head, "right"))
        if cam[0, 2] <= 0:
            break
        nxt = servo_step(head, rig.right.normalize(rig.right.project(cam))[0], None, lim)
        a, b = rig.project(p[None], nxt)
        if not (rig.left.contains(a, margin_px).all() and rig.right.contains(b, margin_px).all()):
            break
        head = nxt
    return np.asarray(head, dtype=float)


@dataclass(frozen=True, eq=False)
class BiasReport:
    """Where the cameras see a set of points, and how far that is from the truth.

    Attributes
    ----------
    points_m
        True positions (N, 3), metres, base frame.
    estimates_m
        Positions seen by the cameras (N, 3); NaN where not seen.
    head_q
        Head angles used for each point (N, 2), radians (NaN if not known).
    """

    points_m: np.ndarray
    estimates_m: np.ndarray
    head_q: np.ndarray

    @property
    def seen(self) -> np.ndarray:
        """Which points were seen (N,) bool."""
        return np.all(np.isfinite(self.estimates_m), axis=1)

    @property
    def n_seen(self) -> int:
        return int(np.count_nonzero(self.seen))

    @property
    def errors_m(self) -> np.ndarray:
        """Estimate minus truth of the seen points (n_seen, 3), metres."""
        return (self.estimates_m - self.points_m)[self.seen]

    @property
    def distances_m(self) -> np.ndarray:
        """Length of each seen point's error (n_seen,), metres."""
        return np.linalg.norm(self.errors_m, axis=1)

    @property
    def mean_error_m(self) -> float:
        """Mean length of the error over the seen points (the paper's "63 mm on average")."""
        return float(np.mean(self.distances_m)) if self.n_seen else math.nan

    @property
    def max_error_m(self) -> float:
        return float(np.max(self.distances_m)) if self.n_seen else math.nan

    @property
    def mean_offset_m(self) -> np.ndarray:
        """Mean error vector (3,): the systematic part of the bias."""
        return self.errors_m.mean(axis=0) if self.n_seen else np.full(3, math.nan)

    @property
    def spread_m(self) -> float:
        """RMS of the errors about their mean: how much the bias varies over the points."""
        if not self.n_seen:
            return math.nan
        return float(np.sqrt(np.mean(np.sum((self.errors_m - self.mean_offset_m) ** 2, axis=1))))

    def summary(self) -> str:
        off = self.mean_offset_m * 1000
        return (
            f"{self.n_seen}/{len(self.points_m)} points seen; error mean {self.mean_error_m * 1000:.1f} mm, "
            f"max {self.max_error_m * 1000:.1f} mm; mean offset ({off[0]:.1f}, {off[1]:.1f}, {off[2]:.1f}) mm, "
            f"spread {self.spread_m * 1000:.1f} mm"
        )


def measure_bias(
    points_m: Any,
    believed: StereoRig,
    truth: StereoRig | None = None,
    *,
    gains: ServoGains | None = None,
    margin_px: float = 3.0,
    centred_px: float | None = None,
) -> BiasReport:
    """The systematic error of stereo vision over a set of points, by pure geometry.

    For each point the head servos onto it (:func:`servo_onto_points`), the point
    is projected with the TRUE cameras (``truth``, default the perfect rig of
    ``believed.kinematics``) and triangulated with the BELIEVED rig, which also
    adds its head encoder offset to the head angles. Points that are not in
    both images once the head has servoed (as far as its range allows) are
    "not seen".

    Parameters
    ----------
    points_m
        True positions (N, 3), metres, base frame.
    believed
        What the robot believes about its cameras.
    truth
        The true cameras (default ``StereoRig.perfect(believed.kinematics)``).
    margin_px
        A point closer than this to an image edge is not seen.
    centred_px
        If given, a point the servo leaves farther than this from the image
        centre (at the end of the head's range) is not seen either.
    """
    truth = truth or StereoRig.perfect(believed.kinematics)
    pts = _points_m(points_m)
    head, err = servo_onto_points(pts, truth, believed.right, gains=gains)
    uv_l, uv_r = truth.project(pts, head)
    seen = truth.left.contains(uv_l, margin_px) & truth.right.contains(uv_r, margin_px)
    if centred_px is not None:
        seen &= err <= centred_px
    est = np.full_like(pts, np.nan)
    if np.any(seen):
        est[seen] = triangulate_rig(uv_l[seen], uv_r[seen], believed, head[seen])
    return BiasReport(pts, est, head)


def workspace_grid(
    x_m: tuple[float, float] = (0.10, 0.25),
    y_m: tuple[float, float] = (-0.25, 0.0),
    z_m: tuple[float, float] = (0.0, 0.10),
    spacing_m: float = 0.05,
) -> np.ndarray:
    """Points on a regular grid (N, 3), metres: by default the paper's plate area.

    The default box is in front of the right shoulder, the demonstrations'
    endpoints 5 cm apart (paper Sec. IV, about 30 x 30 x 10 cm in all).
    """
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise VisionError(f"spacing_m must be a positive length, got {spacing_m}")
    for name, (lo, hi) in (("x_m", x_m), ("y_m", y_m), ("z_m", z_m)):
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise VisionError(f"{name} must be (low, high) with low <= high, got {(lo, hi)}")
    axes = [np.arange(lo, hi + 1e-9, spacing_m) for lo, hi in (x_m, y_m, z_m)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


# --------------------------------------------------------------------------- on a robot


def _rot_axis(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def board_tilt_deg(pose: Any, eyes_m: Any) -> float:
    """Tilt of a calibration board as the cameras see it, degrees.

    The angle between the board's normal (the z axis of ``pose``, base <-
    board, 4 x 4) and its line of sight from ``eyes_m`` (3,), the point
    between the eyes: 0 for a board facing the cameras squarely.
    """
    T = np.asarray(pose, dtype=float)
    eyes = np.asarray(eyes_m, dtype=float)
    if (
        T.shape != (4, 4)
        or eyes.shape != (3,)
        or not (np.all(np.isfinite(T)) and np.all(np.isfinite(eyes)))
    ):
        raise VisionError("board_tilt_deg needs a finite (4, 4) pose and a finite (3,) eye point")
    sight = eyes - T[:3, 3]
    n = float(np.linalg.norm(sight))
    if n == 0:
        raise VisionError("the board's centre is at the eyes")
    cos = abs(float(T[:3, 2] @ sight)) / n
    return math.degrees(math.acos(min(1.0, cos)))


def chessboard_poses(
    rig: StereoRig,
    head_q: Any,
    board: Chessboard,
    n: int = 14,
    *,
    distance_m: tuple[float, float] = (0.25, 0.40),
    max_tilt_deg: float = 45.0,
    margin_px: float = 10.0,
    seed: int = 0,
) -> list[np.ndarray]:
    """Poses (base <- board, 4 x 4) for calibration views, the whole board in both images.

    The board is put ``distance_m`` in front of the point between the eyes,
    shifted a little sideways, and tilted by 40-100 % of ``max_tilt_deg`` about
    a random axis in its plane (the paper tilted its board by about 45
    degrees), plus a small turn about its normal. The tilt is what the cameras
    see (:func:`board_tilt_deg`, against the line of sight from between the
    eyes, which the sideways shift changes): a pose tilted beyond
    ``max_tilt_deg`` that way is not used. The board frame is the
    simulator's (:class:`gpdmp.sim.ChessboardSpec`): origin at the centre of
    the inner-corner grid, x along the columns, y along the rows, z out of the
    printed face (towards the cameras).

    Raises
    ------
    VisionError
        If fewer than ``n`` such poses are found (board too big for the view).
    """
    if n < 1:
        raise VisionError(f"n must be at least 1, got {n}")
    rng = np.random.default_rng(seed)
    pl, pr = rig.camera_poses(head_q)
    mid = pl.copy()
    mid[:3, 3] = 0.5 * (pl[:3, 3] + pr[:3, 3])
    corners = board.object_points().astype(float)
    corners[:, :2] -= corners[:, :2].mean(axis=0)
    flip = _rot_axis(0, math.pi)  # printed face towards the cameras
    poses: list[np.ndarray] = []
    for _ in range(100 * n):
        if len(poses) == n:
            break
        azimuth = rng.uniform(0.0, 2.0 * math.pi)
        tilt = math.radians(rng.uniform(0.4, 1.0) * max_tilt_deg)
        rot = (
            _rot_axis(2, azimuth)
            @ _rot_axis(0, tilt)
            @ _rot_axis(2, -azimuth + rng.uniform(-0.3, 0.3))
            @ flip
        )
        t = np.eye(4)
        t[:3, :3] = rot
        t[:3, 3] = (rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(*distance_m))
        pose = mid @ t
        if board_tilt_deg(pose, mid[:3, 3]) > max_tilt_deg:
            continue
        world = corners @ pose[:3, :3].T + pose[:3, 3]
        ul, ur = rig.project(world, head_q)
        if rig.left.contains(ul, margin_px).all() and rig.right.contains(ur, margin_px).all():
            poses.append(pose)
    if len(poses) < n:
        raise VisionError(
            f"found only {len(poses)} of {n} board poses fully in view; "
            "use a smaller board or larger distances"
        )
    return poses


def calibrate_on_robot(
    robot: Robot,
    show_board: Callable[[np.ndarray], None],
    board: Chessboard,
    poses: Any = None,
    *,
    rig: StereoRig | None = None,
    n: int = 14,
    **calibrate_kwargs: Any,
) -> StereoCalibration:
    """Calibrate a robot's eyes: show the board at each pose, grab the pair, calibrate.

    Parameters
    ----------
    robot
        A :class:`~gpdmp.robot.hoap3.Robot` with cameras; its head stays where it is.
    show_board
        ``show_board(pose)`` puts the board at ``pose`` (base <- board), e.g.
        :meth:`gpdmp.sim.MujocoRobot.pose_chessboard`.
    board
        The chessboard (inner corners, square size in metres).
    poses
        The board poses; default :func:`chessboard_poses` for the robot's
        current head angles (planned with ``rig``, default the perfect one).
    **calibrate_kwargs
        Passed to :func:`calibrate_stereo` (e.g. ``subpix_window=(4, 4)`` for
        320 x 240 images).
    """
    head = np.asarray(robot.read_head(), dtype=float)
    if poses is None:
        poses = chessboard_poses(rig or StereoRig.perfect(robot.kinematics), head, board, n)
    lefts, rights = [], []
    for pose in poses:
        show_board(np.asarray(pose, dtype=float))
        left, right = robot.grab_images()
        lefts.append(left)
        rights.append(right)
    names = [f"view {i}" for i in range(len(lefts))]
    return calibrate_stereo(lefts, rights, board, names=names, **calibrate_kwargs)


def move_arm(robot: Robot, q_rad: Any, duration_s: float = 1.0, settle_s: float = 0.2) -> None:
    """Move the arm to ``q_rad`` along a smooth (minimum-jerk) joint path, then wait ``settle_s``."""
    target = robot.kinematics.check_joints(q_rad)
    start = np.asarray(robot.read_arm(), dtype=float)
    n = max(1, round(duration_s * robot.control_rate_hz))
    path = start + minimum_jerk(np.arange(1, n + 1) / n)[:, None] * (target - start)
    for q in path:
        robot.command_arm(q)
        robot.wait_tick()
    for _ in range(round(settle_s * robot.control_rate_hz)):
        robot.command_arm(target)
        robot.wait_tick()


def camera_endpoints(
    robot: Robot,
    postures_rad: Any,
    rig: StereoRig,
    place_ball: Callable[[Robot, np.ndarray], None],
    color: BallColor | None = None,
    *,
    move_time_s: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
    **track_kwargs: Any,
) -> list[np.ndarray | None]:
    """The bias cancellation of Fig. 7: where the cameras see the hand at each final posture.

    For every posture the arm is moved there, ``place_ball(robot, posture)``
    puts the small ball in the hand (on a real robot: a person does; in
    simulation: the caller moves the simulated ball), and the head servos onto
    the ball and triangulates it (:func:`track_and_locate`). Storing the result
    with :meth:`gpdmp.learning.database.MovementDatabase.set_camera_endpoint` and
    training on it makes the training targets carry the same bias as the
    targets the cameras will give when reaching, so the two cancel.

    Returns
    -------
    list of numpy.ndarray or None
        The camera-seen endpoint (3,) of each posture, metres, base frame;
        ``None`` where the cameras did not see the ball (the paper dropped 8 of
        148 such demonstrations).
    """
    postures = np.asarray(postures_rad, dtype=float)
    if postures.ndim != 2 or postures.shape[1] != 4:
        raise VisionError(f"postures must have shape (N, 4), got {postures.shape}")
    if not np.all(np.isfinite(postures)):
        raise VisionError("postures contain NaN or inf")
    if not callable(place_ball):
        raise VisionError("place_ball must be a callable place_ball(robot, posture)")
    out: list[np.ndarray | None] = []
    for i, q in enumerate(postures):
        move_arm(robot, q, move_time_s)
        place_ball(robot, q)
        out.append(track_and_locate(robot, rig, color, **track_kwargs).position_m)
        if progress is not None:
            progress(i + 1, len(postures))
    return out


def record_camera_endpoints(
    db: Any,
    robot: Robot,
    rig: StereoRig,
    place_ball: Callable[[Robot, np.ndarray], None],
    color: BallColor | None = None,
    *,
    ids: Any = None,
    progress: bool = False,
    **kwargs: Any,
) -> dict[int, np.ndarray | None]:
    """Fig. 7 on a movement database: camera-seen endpoints of its demonstrations, stored.

    Runs :func:`camera_endpoints` on the final posture (last sample) of each
    demonstration and stores the results in one transaction with
    :meth:`~gpdmp.learning.database.MovementDatabase.set_camera_endpoints` (``None``
    where the cameras did not see the ball; a skill trained on camera
    endpoints then leaves those demonstrations out, as the paper did).

    Parameters
    ----------
    db
        A :class:`~gpdmp.learning.database.MovementDatabase`.
    robot, rig, place_ball, color
        As in :func:`camera_endpoints`.
    ids
        Only these demonstration ids (default all).
    progress
        Show a progress bar (rich).
    **kwargs
        Passed to :func:`camera_endpoints` (``move_time_s``, tracking settings).

    Returns
    -------
    dict
        Demonstration id -> camera-seen endpoint (3,) metres, or ``None``.
    """
    demo_ids = list(db.ids()) if ids is None else [int(i) for i in ids]
    demos = [db.get(i) for i in demo_ids]
    n_arm = len(robot.kinematics.joint_names)
    for d in demos:
        if d.n_joints != n_arm:
            raise VisionError(
                f"demonstration {d.id} has {d.n_joints} joints; the robot's arm has {n_arm}"
            )
    postures = np.array([d.positions[-1] for d in demos]).reshape(-1, n_arm)
    if progress:
        from rich.progress import Progress

        with Progress(transient=True) as bar:
            task = bar.add_task("locating the hand's ball", total=len(demos))
            ends = camera_endpoints(
                robot,
                postures,
                rig,
                place_ball,
                color,
                progress=lambda i, n: bar.update(task, completed=i),
                **kwargs,
            )
    else:
        ends = camera_endpoints(robot, postures, rig, place_ball, color, **kwargs)
    result = dict(zip(demo_ids, ends, strict=True))
    db.set_camera_endpoints(result)
    return result


def locate_points(
    robot: Robot,
    points_m: Any,
    rig: StereoRig,
    place_object: Callable[[Robot, np.ndarray], None],
    color: BallColor | None = None,
    **track_kwargs: Any,
) -> BiasReport:
    """Put the object at each point (``place_object``), locate it, and compare (the bias, measured on a robot)."""
    pts = _points_m(points_m)
    if not callable(place_object):
        raise VisionError("place_object must be a callable place_object(robot, point)")
    est = np.full_like(pts, np.nan)
    heads = np.full((len(pts), 2), np.nan)
    for i, p in enumerate(pts):
        place_object(robot, p)
        res = track_and_locate(robot, rig, color, **track_kwargs)
        heads[i] = res.head_q
        if res.position_m is not None:
            est[i] = res.position_m
    return BiasReport(pts, est, heads)
