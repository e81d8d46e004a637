"""The settings of the simulated HOAP-3's scene: chessboard, table, plate, ball, view, servos."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gpdmp.errors import SimulationError

#: Geom group of the chessboard; hidden unless the board is posed.
CHESSBOARD_GROUP = 3
#: Site group that is never drawn (the hand site).
HIDDEN_GROUP = 5


@dataclass(frozen=True)
class ChessboardSpec:
    """A planar calibration chessboard built from box geoms (exact geometry).

    The board frame has its origin at the centre of the inner-corner grid, x
    along the ``inner_corners[0]`` direction, y along the ``inner_corners[1]``
    direction and z out of the printed face; inner corner ``(i, j)`` lies at
    ``((i - (nx - 1) / 2) * s, (j - (ny - 1) / 2) * s, 0)`` in that frame.

    Attributes
    ----------
    inner_corners
        Inner corners (nx, ny), OpenCV's ``patternSize`` (default 9 x 6).
    square_m
        Side of one square, metres.
    margin_m
        White border around the squares, metres (OpenCV wants about one square).
    """

    inner_corners: tuple[int, int] = (9, 6)
    square_m: float = 0.02
    margin_m: float = 0.02

    def __post_init__(self) -> None:
        nx, ny = self.inner_corners
        if int(nx) != nx or int(ny) != ny or nx < 2 or ny < 2:
            raise SimulationError(
                f"inner_corners must be two integers >= 2, got {self.inner_corners}"
            )
        if not (np.isfinite(self.square_m) and self.square_m > 0):
            raise SimulationError(f"square_m must be positive, got {self.square_m}")
        if not (np.isfinite(self.margin_m) and self.margin_m >= 0):
            raise SimulationError(f"margin_m must be >= 0, got {self.margin_m}")

    @property
    def size_m(self) -> tuple[float, float]:
        """Outer size of the board (width along x, height along y), metres."""
        nx, ny = self.inner_corners
        return (
            (nx + 1) * self.square_m + 2 * self.margin_m,
            (ny + 1) * self.square_m + 2 * self.margin_m,
        )

    def corners_in_board(self) -> np.ndarray:
        """Inner corners in the board frame, (nx * ny, 3) metres, x index fastest."""
        nx, ny = self.inner_corners
        i, j = np.meshgrid(np.arange(nx), np.arange(ny))
        pts = np.zeros((nx * ny, 3))
        pts[:, 0] = (i.ravel() - (nx - 1) / 2) * self.square_m
        pts[:, 1] = (j.ravel() - (ny - 1) / 2) * self.square_m
        return pts


@dataclass(frozen=True)
class SceneConfig:
    """The simulated scene: table, plate with marked points, ball, chessboard, view camera.

    Attributes
    ----------
    marked_points_m
        Points drawn on the plate, (N, 3) metres in the base frame (e.g.
        ``gpdmp.teach.hoap3.target_layout``); each becomes a small dark disc whose top
        is at the point. ``None`` draws none. The plate is sized to cover their
        x-y extent plus ``plate_margin_m``.
    plate_top_z_m
        Height of the plate's top face (the paper's raised "platform"), metres.
    plate_center_m, plate_size_m
        Plate centre (x, y) and size (x, y) when there are no marked points.
    plate_margin_m
        Plate border around the marked points.
    table_top_z_m
        Height of the table top; the plate stands on it on a post. Below the
        hanging hand of the initial posture.
    ball_radius_m, ball_rgba
        The graspable ball: saturated red by default, the only red in the scene.
    ball_position_m
        Initial ball position; ``None`` puts it on the plate centre.
    chessboard
        The calibration board.
    view_position_m, view_target_m
        The third-person camera ``"view"`` (for GIFs): where it is and what it looks at.
    view_size_px
        Width and height of third-person renders, pixels.
    plate_upright
        The paper's scene (Sec. IV, Fig. 2): instead of the horizontal plate, an
        upright plate facing the robot, carrying a ``plate_grid`` of marks
        ``plate_grid_spacing_m`` apart centred on ``plate_center_yz_m``; the
        teacher moves it between distances (:meth:`MujocoRobot.set_plate`).
        ``marked_points_m`` must then be ``None`` (the plate draws its own marks).
    plate_distance_m
        Upright plate: x of the targets on its face at the start (the
        teacher's ``plate_distances_m`` are 0.09-0.18 m); ``None`` parks it out
        of sight (the side targets have no plate).
    plate_center_yz_m, plate_grid, plate_grid_spacing_m
        Upright plate: centre (y, z) of its grid of marks, metres; rows and
        columns; spacing (the teacher's defaults: 7 x 7, 5 cm).
    plate_standoff_m
        Upright plate: its face is this far behind the targets (x = distance +
        standoff); default the ball's radius, so a ball whose centre is on a
        target rests against the face, on its mark, instead of sinking in.
    plate_thickness_m
        Upright plate: thickness, metres.
    plate_marks
        Upright plate: draw the marks (they cost render time; the vision does
        not need them).
    antialias_samples
        Multisampling of the off-screen renders (MuJoCo ``offsamples``). 0 (the
        default) renders fastest; 4 gives smoother edges (more precise
        chessboard corners).
    """

    marked_points_m: tuple[tuple[float, float, float], ...] | None = None
    plate_top_z_m: float = 0.0
    plate_center_m: tuple[float, float] = (0.17, -0.12)
    plate_size_m: tuple[float, float] = (0.30, 0.30)
    plate_margin_m: float = 0.04
    table_top_z_m: float = -0.16
    ball_radius_m: float = 0.0175
    ball_rgba: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 1.0)
    ball_position_m: tuple[float, float, float] | None = None
    chessboard: ChessboardSpec = field(default_factory=ChessboardSpec)
    view_position_m: tuple[float, float, float] = (0.58, -0.52, 0.36)
    view_target_m: tuple[float, float, float] = (0.06, -0.09, 0.04)
    view_size_px: tuple[int, int] = (480, 360)
    plate_upright: bool = False
    plate_distance_m: float | None = 0.09
    plate_center_yz_m: tuple[float, float] = (-0.196, 0.10)
    plate_grid: tuple[int, int] = (7, 7)
    plate_grid_spacing_m: float = 0.05
    plate_standoff_m: float | None = None
    plate_thickness_m: float = 0.01
    plate_marks: bool = True
    antialias_samples: int = 0

    def __post_init__(self) -> None:
        if self.marked_points_m is not None:
            pts = np.asarray(self.marked_points_m, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
                raise SimulationError(f"marked_points_m must have shape (N, 3), got {pts.shape}")
            if not np.all(np.isfinite(pts)):
                raise SimulationError("marked_points_m contains NaN or inf")
            object.__setattr__(self, "marked_points_m", tuple(tuple(map(float, p)) for p in pts))
        if not (np.isfinite(self.ball_radius_m) and 0.003 <= self.ball_radius_m <= 0.04):
            raise SimulationError(
                f"ball_radius_m must be in [0.003, 0.04] m, got {self.ball_radius_m}"
            )
        if self.table_top_z_m >= self.plate_top_z_m - 0.011:
            raise SimulationError("table_top_z_m must lie more than 11 mm below plate_top_z_m")
        if self.antialias_samples not in (0, 1, 2, 4, 8):
            raise SimulationError(
                f"antialias_samples must be 0, 1, 2, 4 or 8, got {self.antialias_samples}"
            )
        w, h = self.view_size_px
        if int(w) != w or int(h) != h or w < 16 or h < 16:
            raise SimulationError(
                f"view_size_px must be two integers >= 16, got {self.view_size_px}"
            )
        if self.plate_upright:
            if self.marked_points_m is not None:
                raise SimulationError(
                    "marked_points_m is for the horizontal plate; the upright plate draws its "
                    "own grid of marks (plate_grid)"
                )
            _check_plate_distance(self.plate_distance_m)
            rows, cols = self.plate_grid
            if int(rows) != rows or int(cols) != cols or rows < 1 or cols < 1:
                raise SimulationError(
                    f"plate_grid must be two integers >= 1, got {self.plate_grid}"
                )
            for name in ("plate_grid_spacing_m", "plate_thickness_m"):
                v = getattr(self, name)
                if not (np.isfinite(v) and 0 < v <= 0.2):
                    raise SimulationError(f"{name} must be in (0, 0.2] m, got {v}")
            if self.plate_standoff_m is not None and not (
                np.isfinite(self.plate_standoff_m) and 0 <= self.plate_standoff_m <= 0.05
            ):
                raise SimulationError(
                    f"plate_standoff_m must be in [0, 0.05] m, got {self.plate_standoff_m}"
                )
            if len(self.plate_center_yz_m) != 2 or not np.all(np.isfinite(self.plate_center_yz_m)):
                raise SimulationError(
                    f"plate_center_yz_m must be 2 finite numbers, got {self.plate_center_yz_m}"
                )
        if self.ball_position_m is not None and (
            len(self.ball_position_m) != 3 or not np.all(np.isfinite(self.ball_position_m))
        ):
            raise SimulationError(
                f"ball_position_m must be 3 finite numbers, got {self.ball_position_m}"
            )

    def plate_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Plate centre (x, y) and size (x, y), metres."""
        if self.marked_points_m is None:
            return np.asarray(self.plate_center_m, float), np.asarray(self.plate_size_m, float)
        pts = np.asarray(self.marked_points_m)[:, :2]
        lo, hi = pts.min(axis=0) - self.plate_margin_m, pts.max(axis=0) + self.plate_margin_m
        return (lo + hi) / 2, hi - lo

    @classmethod
    def paper(cls, **kwargs: object) -> SceneConfig:
        """The paper's scene: the upright plate with its 7 x 7 marks (``plate_upright=True``).

        The third-person camera then looks from the robot's right, between the
        robot and the plate, so that the plate hides neither the arm nor the ball.
        """
        kwargs.setdefault("view_position_m", PAPER_VIEW_POSITION_M)
        kwargs.setdefault("view_target_m", PAPER_VIEW_TARGET_M)
        return cls(plate_upright=True, **kwargs)  # type: ignore[arg-type]

    @property
    def standoff_m(self) -> float:
        """How far the upright plate's face lies behind the targets, metres."""
        return self.ball_radius_m if self.plate_standoff_m is None else float(self.plate_standoff_m)

    def plate_face_x_m(self, distance_m: float | None = None) -> float | None:
        """x of the upright plate's face for a placement (default the start), or None if parked."""
        d = self.plate_distance_m if distance_m is None else distance_m
        return None if d is None else float(d) + self.standoff_m

    def plate_half_size_yz_m(self) -> np.ndarray:
        """Half the upright plate's size (y, z): its grid plus ``plate_margin_m``, metres."""
        rows, cols = self.plate_grid
        return (
            np.array(
                [
                    (cols - 1) * self.plate_grid_spacing_m / 2,
                    (rows - 1) * self.plate_grid_spacing_m / 2,
                ]
            )
            + self.plate_margin_m
        )

    def plate_marks_yz_m(self) -> np.ndarray:
        """The upright plate's marks (y, z), (rows * cols, 2) metres, columns fastest."""
        rows, cols = self.plate_grid
        s = self.plate_grid_spacing_m
        zz, yy = np.meshgrid(
            (np.arange(rows) - (rows - 1) / 2) * s, (np.arange(cols) - (cols - 1) / 2) * s,
            indexing="ij",
        )  # fmt: skip
        return np.column_stack([yy.ravel(), zz.ravel()]) + np.asarray(self.plate_center_yz_m)

    def depth_behind_plate_m(self, points_m: object, distance_m: float | None) -> np.ndarray:
        """How far each point lies behind the upright plate's face, (N,) metres (0: in front).

        Only points within the plate's extent (y, z) count: a hand passing
        below or beside the plate does not pass through it. ``distance_m`` is
        the placement (x of its targets); ``None`` (no plate) gives zeros.
        """
        pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
        if not np.all(np.isfinite(pts)):
            raise SimulationError("points_m contains NaN or inf")
        if distance_m is None:
            return np.zeros(len(pts))
        face = self.plate_face_x_m(distance_m)
        assert face is not None
        half = self.plate_half_size_yz_m()
        yc, zc = self.plate_center_yz_m
        inside = (np.abs(pts[:, 1] - yc) <= half[0]) & (np.abs(pts[:, 2] - zc) <= half[1])
        return np.where(inside, np.maximum(pts[:, 0] - face, 0.0), 0.0)

    def default_ball_position(self) -> np.ndarray:
        """The ball's start: ``ball_position_m`` or resting on the plate centre."""
        if self.ball_position_m is not None:
            return np.asarray(self.ball_position_m, float)
        if self.plate_upright:
            yc, zc = self.plate_center_yz_m
            x = self.plate_face_x_m()
            if x is None:  # no plate: on the table in front of the robot
                return np.array([0.15, yc, self.table_top_z_m + self.ball_radius_m])
            return np.array([x - self.ball_radius_m, yc, zc])
        c, _ = self.plate_box()
        return np.array([c[0], c[1], self.plate_top_z_m + self.ball_radius_m])


def _check_plate_distance(distance_m: float | None) -> None:
    if distance_m is not None and not (np.isfinite(distance_m) and 0.0 <= distance_m <= 0.5):
        raise SimulationError(
            f"the plate distance must be in [0, 0.5] m (or None: no plate), got {distance_m!r}"
        )


#: The third-person camera of :meth:`SceneConfig.paper`: right of the robot, looking across.
PAPER_VIEW_POSITION_M = (0.02, -0.80, 0.36)
PAPER_VIEW_TARGET_M = (0.10, -0.14, 0.04)

#: Where a parked upright plate waits (below the floor, out of every camera's view).
PLATE_PARKED_Z_M = -5.0


@dataclass(frozen=True)
class ServoConfig:
    """Joint servos, masses and the hand of the simulated robot.

    Arm joints are PD position servos on the reference interpolated across the
    physics substeps: ``tau = kp (q_ref - q) + kv (dq_ref - dq)`` (the velocity
    reference enters as a feed-forward on the position actuator), saturated at
    ``torque_limit_nm`` (the HOAP-3's peak 3 N m; rated 1.5 N m).

    Attributes
    ----------
    arm_kp_nm_per_rad, arm_kv_nms_per_rad
        Stiffness and damping of the four arm servos (about critically damped
        with the link inertias and armature).
    arm_armature_kgm2
        Reflected rotor inertia of each geared arm joint.
    arm_damping_nms_per_rad
        Passive joint friction (viscous).
    torque_limit_nm
        Actuator force range (symmetric), N m.
    link_masses_kg
        Masses of the shoulder-pitch, shoulder-roll, upper-arm and forearm(+hand) links.
    gravity_compensation
        Let the servos cancel gravity (MuJoCo ``gravcomp`` routed through the
        actuators, so it counts against the torque limit). Off by default:
        gravity then leaves a small steady error like a real PD servo (about
        0.2 degrees at the shoulder, 1-1.5 mm at the hand).
    head_kp_nm_per_rad, head_kv_nms_per_rad
        Head servos (pan and tilt).
    finger_kp_n_per_m, finger_kv_ns_per_m
        Finger slide servos.
    finger_open_gap_m
        Gap between the open fingers (the closed gap is the ball's diameter).
    grasp_radius_m
        A closing hand picks up the ball if its centre is this close to the hand site.
    """

    arm_kp_nm_per_rad: tuple[float, float, float, float] = (200.0, 200.0, 120.0, 120.0)
    arm_kv_nms_per_rad: tuple[float, float, float, float] = (4.0, 4.0, 2.0, 2.0)
    arm_armature_kgm2: float = 0.004
    arm_damping_nms_per_rad: float = 0.02
    torque_limit_nm: float = 3.0
    link_masses_kg: tuple[float, float, float, float] = (0.20, 0.25, 0.30, 0.35)
    gravity_compensation: bool = False
    head_kp_nm_per_rad: float = 20.0
    head_kv_nms_per_rad: float = 0.5
    finger_kp_n_per_m: float = 40.0
    finger_kv_ns_per_m: float = 1.5
    finger_open_gap_m: float = 0.07
    grasp_radius_m: float = 0.025

    def __post_init__(self) -> None:
        for name in ("arm_kp_nm_per_rad", "arm_kv_nms_per_rad", "link_masses_kg"):
            v = np.asarray(getattr(self, name), float)
            if v.shape != (4,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise SimulationError(
                    f"{name} must be 4 positive numbers, got {getattr(self, name)}"
                )
        for name in (
            "arm_armature_kgm2",
            "torque_limit_nm",
            "head_kp_nm_per_rad",
            "head_kv_nms_per_rad",
            "finger_kp_n_per_m",
            "finger_kv_ns_per_m",
            "finger_open_gap_m",
            "grasp_radius_m",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise SimulationError(f"{name} must be positive, got {v}")
        if self.arm_damping_nms_per_rad < 0:
            raise SimulationError("arm_damping_nms_per_rad must be >= 0")
