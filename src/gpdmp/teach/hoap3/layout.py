"""The paper's target layout and which targets are taught: the plate grid at four
distances plus side points (:func:`target_layout`), the cameras' and the arm's tests
(:func:`visible_head_posture`, :func:`select_targets`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpdmp.robot.hoap3 import HOAP3, CameraSpec
from gpdmp.teach.hoap3.config import SIDE_LABEL, TeachingConfig
from gpdmp.teach.hoap3.postures import reach_postures


@dataclass(frozen=True)
class TargetLayout:
    """The intended targets of the demonstrations.

    Attributes
    ----------
    positions_m : numpy.ndarray
        (N, 3) target positions in the base frame, metres.
    labels : tuple of str
        ``"plate 1"`` ... ``"plate 4"`` (nearest to farthest) or ``"side"``.
    plate_distance_m : numpy.ndarray
        (N,) x of the plate the target is on; NaN for side targets.
    """

    positions_m: np.ndarray
    labels: tuple[str, ...]
    plate_distance_m: np.ndarray

    def __len__(self) -> int:
        return int(self.positions_m.shape[0])

    @property
    def extent_m(self) -> np.ndarray:
        """Size of the targets' bounding box (x, y, z), metres."""
        return self.positions_m.max(axis=0) - self.positions_m.min(axis=0)


def _right_shoulder(robot: HOAP3) -> np.ndarray:
    """Position of the right shoulder (the pitch axis origin) in the base frame."""
    return robot.link_frames(np.zeros(4))[2, :3, 3]


def target_layout(config: TeachingConfig | None = None, robot: HOAP3 | None = None) -> TargetLayout:
    """The intended demonstration targets: plate points at four distances plus side points.

    The plate stands upright facing the robot (its face at ``x = d`` for each
    of ``config.plate_distances_m``) and carries an ``n x n`` grid of points
    ``config.grid_spacing_m`` apart centred on ``config.plate_center_yz_m``. At
    each distance the teacher demonstrates the grid points whose distance from
    the right shoulder lies in ``config.reach_band_m``. The side points are the
    grid of ``side_x_m x side_y_m x side_z_m``. With the defaults: 132 plate
    points (29, 37, 38, 28 from near to far) + 16 side points = 148, spanning
    15 x 30 x 30 cm (x, y, z): the plate is 30 x 30 cm and its four placements
    span 9 cm in depth (the paper's "about 30 x 30 x 10 cm").

    Returns
    -------
    TargetLayout
        Positions (N, 3) in metres, labels and plate distances, plate targets
        first (nearest plate first, rows bottom-up, columns right to left).
    """
    config = config or TeachingConfig()
    robot = robot or HOAP3()
    shoulder = _right_shoulder(robot)
    spacing = config.grid_spacing_m
    rows = (np.arange(config.plate_rows) - (config.plate_rows - 1) / 2.0) * spacing
    cols = (np.arange(config.plate_columns) - (config.plate_columns - 1) / 2.0) * spacing
    yc, zc = config.plate_center_yz_m
    lo, hi = config.reach_band_m
    points: list[np.ndarray] = []
    labels: list[str] = []
    dist: list[float] = []
    for k, x in enumerate(config.plate_distances_m):
        zz, yy = np.meshgrid(zc + rows, yc + cols, indexing="ij")
        grid = np.stack([np.full(zz.size, float(x)), yy.ravel(), zz.ravel()], axis=-1)
        r = np.linalg.norm(grid - shoulder, axis=-1)
        grid = grid[(r >= lo) & (r <= hi)]
        points.append(grid)
        labels += [f"plate {k + 1}"] * len(grid)
        dist += [float(x)] * len(grid)
    sx, sy, sz = np.meshgrid(config.side_x_m, config.side_y_m, config.side_z_m, indexing="ij")
    side = np.stack([sx.ravel(), sy.ravel(), sz.ravel()], axis=-1).astype(float)
    points.append(side)
    labels += [SIDE_LABEL] * len(side)
    dist += [float("nan")] * len(side)
    pos = np.concatenate(points, axis=0) if points else np.zeros((0, 3))
    pos.setflags(write=False)
    d = np.array(dist)
    d.setflags(write=False)
    return TargetLayout(pos, tuple(labels), d)


def head_postures(robot: HOAP3, step_rad: float) -> np.ndarray:
    """A grid of head postures (pan, tilt) over the head's range, (M, 2) radians."""
    lim = robot.head_limits
    pans = np.linspace(lim[0, 0], lim[0, 1], int(np.ceil((lim[0, 1] - lim[0, 0]) / step_rad)) + 1)
    tilts = np.linspace(lim[1, 0], lim[1, 1], int(np.ceil((lim[1, 1] - lim[1, 0]) / step_rad)) + 1)
    return np.stack(np.meshgrid(pans, tilts, indexing="ij"), axis=-1).reshape(-1, 2)


def _project(poses: np.ndarray, points: np.ndarray, camera: CameraSpec) -> tuple[np.ndarray, ...]:
    """Pixel coordinates (u, v) and depth of ``points`` (P, 3) in cameras ``poses`` (M, 4, 4): (M, P) each."""
    rot = poses[:, :3, :3]
    pc = np.einsum("mji,mpj->mpi", rot, points[None, :, :] - poses[:, None, :3, 3])
    uv, depth = camera.project(pc)
    return uv[..., 0], uv[..., 1], depth


def visible_head_posture(
    robot: HOAP3, points_m: np.ndarray, config: TeachingConfig | None = None
) -> np.ndarray:
    """For each point, a head posture that shows it in both cameras, or NaN.

    A point is seen if, for some (pan, tilt) within the head's range (searched
    on a ``config.head_search_step_rad`` grid), it projects (paper eq. 18, the
    true camera matrix) at least ``config.ball_margin_px`` inside both images
    and lies at least ``config.min_depth_m`` in front of both cameras. Of the
    postures that work, the one putting the point nearest the right image's
    centre is returned (what visual servoing, eqs. 12-13, converges to).

    Returns
    -------
    numpy.ndarray
        (P, 2) pan and tilt in radians; NaN rows for points no posture shows.
    """
    config = config or TeachingConfig()
    pts = np.atleast_2d(np.asarray(points_m, dtype=float))
    heads = head_postures(robot, config.head_search_step_rad)
    a = robot.camera.camera_matrix()
    w, h, m = robot.camera.width_px, robot.camera.height_px, config.ball_margin_px
    ok = np.ones((len(heads), len(pts)), dtype=bool)
    cost = None
    for pose in robot.camera_poses(heads):
        u, v, depth = _project(pose, pts, robot.camera)
        ok &= (depth >= max(config.min_depth_m, 1e-6)) & (u >= m) & (u <= w - 1 - m)
        ok &= (v >= m) & (v <= h - 1 - m)
        cost = (u - a[0, 2]) ** 2 + (v - a[1, 2]) ** 2  # the right camera comes last
    assert cost is not None
    cost = np.where(ok, cost, np.inf)
    best = np.argmin(cost, axis=0)
    out = heads[best].copy()
    out[~ok.any(axis=0)] = np.nan
    return out


@dataclass(frozen=True)
class DroppedTarget:
    """A layout target that was not demonstrated, and why."""

    index: int
    position_m: tuple[float, float, float]
    label: str
    reason: str  # "not visible" or "not reachable"


@dataclass(frozen=True)
class TargetSelection:
    """Which layout targets are kept for teaching.

    Attributes
    ----------
    layout
        The layout the selection was made on.
    kept
        (N,) bool: visible and reachable.
    reasons
        One entry per target: ``None`` if kept, else ``"not visible"`` or
        ``"not reachable"`` (a point both unseen and unreachable counts as not
        visible, as in the paper).
    head_rad
        (N, 2) a head posture (pan, tilt) that sees each target; NaN if none.
    posture_rad
        (N, 4) an arm posture reaching each target; NaN if none.
    """

    layout: TargetLayout
    kept: np.ndarray
    reasons: tuple[str | None, ...]
    head_rad: np.ndarray
    posture_rad: np.ndarray

    @property
    def kept_index(self) -> np.ndarray:
        """Indices (into the layout) of the kept targets."""
        return np.flatnonzero(self.kept)

    @property
    def dropped(self) -> tuple[DroppedTarget, ...]:
        """The targets not kept, with their reasons."""
        pos = self.layout.positions_m
        return tuple(
            DroppedTarget(int(i), tuple(float(c) for c in pos[i]), self.layout.labels[i], r)  # type: ignore[arg-type]
            for i, r in enumerate(self.reasons)
            if r is not None
        )

    def counts(self) -> dict[str, int]:
        """How many targets were dropped for each reason."""
        out: dict[str, int] = {}
        for r in self.reasons:
            if r is not None:
                out[r] = out.get(r, 0) + 1
        return out


def select_targets(
    layout: TargetLayout, robot: HOAP3 | None = None, config: TeachingConfig | None = None
) -> TargetSelection:
    """Keep the targets the cameras can see and the arm can reach (paper: 140 of 148).

    See :func:`visible_head_posture` for the camera test and
    :func:`reach_postures` for the reach test.
    """
    robot = robot or HOAP3()
    config = config or TeachingConfig()
    pts = layout.positions_m
    head = visible_head_posture(robot, pts, config) if len(pts) else np.zeros((0, 2))
    posture = (
        reach_postures(robot, pts, tol_m=config.reach_tolerance_m) if len(pts) else np.zeros((0, 4))
    )
    seen = np.all(np.isfinite(head), axis=-1)
    reach = np.all(np.isfinite(posture), axis=-1)
    reasons = tuple(
        None if (s and r) else ("not visible" if not s else "not reachable")
        for s, r in zip(seen, reach, strict=True)
    )
    return TargetSelection(layout, seen & reach, reasons, head, posture)
