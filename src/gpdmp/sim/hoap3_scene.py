"""Generate the MJCF of the simulated HOAP-3 and its scene from :mod:`gpdmp.robot.hoap3`.

One source of truth: every body frame of the arm and head is the modified-DH
frame of :class:`gpdmp.robot.hoap3.HOAP3` at zero joint angle, and every hinge turns
about that frame's z axis with the row's sign, so MuJoCo's ``qpos`` equals the
kinematic model's ``q`` exactly (theta offsets are baked into the body
orientations, signs into the joint axes). The world frame is the robot's base
frame (the waist joint: x forward, y left, z up), metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gpdmp.errors import SimulationError
from gpdmp.robot.hoap3 import HOAP3, DHRow, dh_transform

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
        default) is about 3 times faster with Mesa's software renderer; 4 gives
        smoother edges (chessboard corners about twice as precise).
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


# ---------------------------------------------------------------------- helpers
def _f(x: float) -> str:
    """A float that round-trips exactly through MJCF text."""
    v = float(x)
    return "0" if v == 0.0 else repr(v)


def _v(xs: object) -> str:
    return " ".join(_f(x) for x in np.ravel(np.asarray(xs, dtype=float)))


def _quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).ravel())
    return q


def _pose_attrs(T: np.ndarray) -> str:
    return f'pos="{_v(T[:3, 3])}" quat="{_v(_quat(T[:3, :3]))}"'


def _row_zero(row: DHRow) -> np.ndarray:
    """The row's transform at zero joint angle (theta = theta_offset)."""
    return dh_transform(row.a_m, row.alpha_rad, row.d_m, row.theta_offset_rad)


def look_at_rotation(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation of a MuJoCo camera at ``position`` looking at ``target`` (its -z), +y up-ish."""
    fwd = np.asarray(target, float) - np.asarray(position, float)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return np.column_stack([right, up, -fwd])


#: OpenCV camera axes (x right, y down, z forward) -> MuJoCo camera axes (x right, y up, -z forward).
CV_TO_MJ_CAMERA = np.diag([1.0, -1.0, -1.0])


def _inertia_rod(mass: float, length: float, radius: float, axis: int) -> np.ndarray:
    """Diagonal inertia of a solid cylinder along ``axis`` (0, 1, 2)."""
    along = 0.5 * mass * radius**2
    across = mass * (3 * radius**2 + length**2) / 12.0
    out = np.full(3, across)
    out[axis] = along
    return out


def _capsule(p0: np.ndarray, p1: np.ndarray, r: float, rgba: str, name: str = "") -> str:
    nm = f'name="{name}" ' if name else ""
    return f'<geom {nm}type="capsule" fromto="{_v(p0)} {_v(p1)}" size="{_f(r)}" rgba="{rgba}"/>'


_GREY = "0.82 0.83 0.86 1"
_BLUE = "0.22 0.36 0.72 1"
_DARK = "0.25 0.25 0.28 1"


# ---------------------------------------------------------------------- MJCF
def build_mjcf(
    kinematics: HOAP3 | None = None,
    scene: SceneConfig | None = None,
    servo: ServoConfig | None = None,
    physics_dt_s: float = 1.0 / 1200.0,
) -> str:
    """The MJCF (XML text) of the simulated HOAP-3 upper body and its scene.

    Parameters
    ----------
    kinematics
        The kinematic model the bodies are built from (default :class:`HOAP3`).
    scene
        Table, plate, ball, chessboard and view camera (default :class:`SceneConfig`).
    servo
        Servo gains, masses and hand geometry (default :class:`ServoConfig`).
    physics_dt_s
        MuJoCo's time step, seconds.

    Returns
    -------
    str
        MJCF text; load it with ``mujoco.MjModel.from_xml_string``. Names:
        joints and actuators ``shoulder_pitch .. elbow``, ``head_pan``,
        ``head_tilt``, ``finger_a``, ``finger_b``; site ``hand``; cameras
        ``left_eye``, ``right_eye``, ``view``; mocap bodies ``ball`` and
        ``chessboard``.
    """
    kin = kinematics or HOAP3()
    scene = scene or SceneConfig()
    servo = servo or ServoConfig()
    if not (np.isfinite(physics_dt_s) and 0 < physics_dt_s <= 0.01):
        raise SimulationError(f"physics_dt_s must be in (0, 0.01] s, got {physics_dt_s}")
    travel = _finger_travel(scene, servo)
    floor_z = scene.table_top_z_m - 0.45
    out = [
        '<mujoco model="hoap3_upper_body">',
        *_header(kin, scene, physics_dt_s),
        *_assets(scene),
        "  <worldbody>",
        *_room(scene, floor_z),
        *_table(scene, floor_z),
        *(_upright_plate(scene) if scene.plate_upright else _flat_plate(scene)),
        *_ball(scene),
        *_chessboard(scene.chessboard, floor_z),
        *_torso(kin, floor_z),
        *_head(kin),
        *_arm(kin, scene, servo),
        "      </body>",  # shoulder mount
        "    </body>",  # chest
        "  </worldbody>",
        *_actuators(kin, servo, travel),
        "</mujoco>",
    ]
    return "\n".join(out) + "\n"


def _finger_travel(scene: SceneConfig, servo: ServoConfig) -> float:
    """How far each jaw slides to close on the ball, metres."""
    travel = servo.finger_open_gap_m / 2 - scene.ball_radius_m
    if travel <= 0.002:
        raise SimulationError("finger_open_gap_m must exceed the ball diameter by more than 4 mm")
    return travel


def _header(kin: HOAP3, scene: SceneConfig, physics_dt_s: float) -> list[str]:
    """Compiler, physics options and the renderer's settings."""
    cam = kin.camera
    off_w = max(cam.width_px, scene.view_size_px[0], 640)
    off_h = max(cam.height_px, scene.view_size_px[1], 480)
    return [
        '  <compiler angle="radian" autolimits="true" inertiafromgeom="auto"/>',
        f'  <option timestep="{_f(physics_dt_s)}" integrator="implicitfast" gravity="0 0 -9.81"/>',
        '  <statistic extent="1.0" center="0.1 -0.1 0.0"/>',
        "  <visual>",
        f'    <global offwidth="{off_w}" offheight="{off_h}"/>',
        f'    <quality shadowsize="0" offsamples="{scene.antialias_samples}" numslices="16" numstacks="10"/>',
        '    <map znear="0.004" zfar="20"/>',
        '    <headlight ambient="0.3 0.3 0.3" diffuse="0.3 0.3 0.3" specular="0.05 0.05 0.05"/>',
        "  </visual>",
    ]


def _assets(scene: SceneConfig) -> list[str]:
    """Sky, the ball's and the chessboard's materials, and the defaults."""
    return [
        "  <asset>",
        '    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.78 0.84 0.92" rgb2="0.95 0.96 0.98" width="64" height="64"/>',
        '    <material name="ball" rgba="'
        + _v(scene.ball_rgba)
        + '" specular="0" shininess="0" emission="0.25"/>',
        '    <material name="white" rgba="1 1 1 1" specular="0" emission="0.35"/>',
        '    <material name="black" rgba="0.02 0.02 0.02 1" specular="0"/>',
        "  </asset>",
        "  <default>",
        '    <geom contype="0" conaffinity="0" group="1"/>',
        '    <site group="' + str(HIDDEN_GROUP) + '"/>',
        "  </default>",
    ]


def _room(scene: SceneConfig, floor_z: float) -> list[str]:
    """Lights, floor and the third-person view camera."""
    vp = np.asarray(scene.view_position_m, float)
    vr = look_at_rotation(vp, np.asarray(scene.view_target_m, float))
    return [
        '    <light name="key" pos="0.6 -0.4 1.4" dir="-0.4 0.3 -1" directional="true" diffuse="0.5 0.5 0.5" castshadow="false"/>',
        '    <light name="fill" pos="-0.5 0.6 1.0" dir="0.4 -0.5 -1" directional="true" diffuse="0.2 0.2 0.2" castshadow="false"/>',
        f'    <geom name="floor" type="plane" pos="0 0 {_f(floor_z)}" size="3 3 0.1" rgba="0.62 0.64 0.66 1" group="0"/>',
        f'    <camera name="view" pos="{_v(vp)}" quat="{_v(_quat(vr))}" fovy="45"/>',
    ]


def _table(scene: SceneConfig, floor_z: float) -> list[str]:
    """The table top around the plate and its four legs."""
    tz = scene.table_top_z_m
    if scene.plate_upright:
        half = scene.plate_half_size_yz_m()
        yc, _ = scene.plate_center_yz_m
        t_lo = np.array([0.04, yc - half[0] - 0.06])
        t_hi = np.array([0.36, yc + half[0] + 0.06])
    else:
        pc, ps = scene.plate_box()
        t_lo = np.array([min(0.04, pc[0] - ps[0] / 2 - 0.05), pc[1] - ps[1] / 2 - 0.1])
        t_hi = np.array([pc[0] + ps[0] / 2 + 0.1, pc[1] + ps[1] / 2 + 0.1])
    tc, th = (t_lo + t_hi) / 2, (t_hi - t_lo) / 2
    out = [
        f'    <geom name="table" type="box" pos="{_v([tc[0], tc[1], tz - 0.015])}" size="{_v([th[0], th[1], 0.015])}" rgba="0.58 0.46 0.34 1" group="0"/>'
    ]
    leg_h = (tz - 0.03 - floor_z) / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            lp = [tc[0] + sx * (th[0] - 0.03), tc[1] + sy * (th[1] - 0.03), floor_z + leg_h]
            out.append(
                f'    <geom type="box" pos="{_v(lp)}" size="{_v([0.02, 0.02, leg_h])}" rgba="0.45 0.36 0.27 1" group="0"/>'
            )
    return out


def _upright_plate(scene: SceneConfig) -> list[str]:
    """The upright plate: a mocap body with its frame at the face's centre, x away from
    the robot (the plate lies behind its face), moved between the teacher's placements
    by ``set_plate``; a post down to the table, and the marks on its face."""
    half = scene.plate_half_size_yz_m()
    yc, zc = scene.plate_center_yz_m
    th_p = scene.plate_thickness_m
    face = scene.plate_face_x_m()
    p0 = [face, yc, zc] if face is not None else [0.2, yc, PLATE_PARKED_Z_M]
    out = [
        f'    <body name="plate" mocap="true" pos="{_v(p0)}">',
        f'      <geom name="plate" type="box" pos="{_v([th_p / 2, 0, 0])}" size="{_v([th_p / 2, half[0], half[1]])}" rgba="0.78 0.79 0.76 1" group="0"/>',
    ]
    post_h = (zc - half[1] - scene.table_top_z_m) / 2
    if post_h > 0:
        out.append(
            f'      <geom name="plate_post" type="cylinder" pos="{_v([th_p + 0.012, 0, -half[1] - post_h])}" size="{_v([0.012, post_h])}" rgba="0.5 0.5 0.52 1" group="0"/>'
        )
    if scene.plate_marks:
        # discs lying on the face (cylinder axis along -x)
        for k, (my, mz) in enumerate(scene.plate_marks_yz_m()):
            out.append(
                f'      <geom name="mark{k}" type="cylinder" pos="{_v([-0.0004, my - yc, mz - zc])}" quat="0.7071067811865476 0 0.7071067811865476 0" size="0.005 0.0005" rgba="0.08 0.08 0.12 1" group="0"/>'
            )
    out.append("    </body>")
    return out


def _flat_plate(scene: SceneConfig) -> list[str]:
    """The flat plate on its post, and the marked points on it."""
    pc, ps = scene.plate_box()
    pz = scene.plate_top_z_m
    post_h = (pz - 0.01 - scene.table_top_z_m) / 2
    out = [
        f'    <geom name="plate" type="box" pos="{_v([pc[0], pc[1], pz - 0.005])}" size="{_v([ps[0] / 2, ps[1] / 2, 0.005])}" rgba="0.78 0.79 0.76 1" group="0"/>',
        f'    <geom name="plate_post" type="cylinder" pos="{_v([pc[0], pc[1], scene.table_top_z_m + post_h])}" size="{_v([0.02, post_h])}" rgba="0.5 0.5 0.52 1" group="0"/>',
    ]
    if scene.marked_points_m is not None:
        for k, p in enumerate(scene.marked_points_m):
            out.append(
                f'    <geom name="mark{k}" type="cylinder" pos="{_v([p[0], p[1], p[2] - 0.0004])}" size="0.005 0.0005" rgba="0.08 0.08 0.12 1" group="0"/>'
            )
    return out


def _ball(scene: SceneConfig) -> list[str]:
    """The ball: a mocap body (scripted), contacts off."""
    return [
        f'    <body name="ball" mocap="true" pos="{_v(scene.default_ball_position())}">',
        f'      <geom name="ball" type="sphere" size="{_f(scene.ball_radius_m)}" material="ball" group="0"/>',
        "    </body>",
    ]


def _chessboard(cb: ChessboardSpec, floor_z: float) -> list[str]:
    """The chessboard: a mocap body parked below the floor, drawn only when its geom group is on."""
    bw, bh = cb.size_m
    out = [
        f'    <body name="chessboard" mocap="true" pos="0 0 {_f(floor_z - 1.0)}">',
        f'      <geom name="board" type="box" pos="0 0 -0.0017" size="{_v([bw / 2, bh / 2, 0.0015])}" material="white" group="{CHESSBOARD_GROUP}"/>',
    ]
    nx, ny = cb.inner_corners
    s = cb.square_m
    for i in range(nx + 1):
        for j in range(ny + 1):
            if (i + j) % 2 == 0:
                cx = (i - nx / 2) * s
                cy = (j - ny / 2) * s
                out.append(
                    f'      <geom type="box" pos="{_v([cx, cy, -0.0001])}" size="{_v([s / 2, s / 2, 0.0001])}" material="black" group="{CHESSBOARD_GROUP}"/>'
                )
    out.append("    </body>")
    return out


def _torso(kin: HOAP3, floor_z: float) -> list[str]:
    """The stand and the chest body (left open: the head and the arm go inside)."""
    chest = _row_zero(kin.chest_row)
    link1 = kin.dimensions.head_link1_m
    return [
        f'    <geom name="stand" type="cylinder" pos="{_v([-0.05, 0, (floor_z - 0.06) / 2])}" size="{_v([0.05, (-0.06 - floor_z) / 2])}" rgba="{_DARK}" group="0"/>',
        f'    <body name="chest" {_pose_attrs(chest)}>',
        f'      <geom name="torso" type="box" pos="-0.01 0 -0.1" size="0.05 0.08 0.1" rgba="{_GREY}"/>',
        f'      <geom type="box" pos="0.045 0 -0.09" size="0.005 0.07 0.06" rgba="{_BLUE}"/>',
        f'      <geom name="neck" type="cylinder" pos="0 0 {_f(link1 / 2)}" size="{_v([0.018, link1 / 2])}" rgba="{_DARK}"/>',
    ]


def _head(kin: HOAP3) -> list[str]:
    """The head: pan then tilt (the chest row is shared with the arm), the eye cameras."""
    hlim = kin.head_limits
    head_rows = ((kin.head_dh[1], 0), (kin.head_dh[2], 1))
    out: list[str] = []
    indent = "      "
    for row, k in head_rows:
        T = _row_zero(row)
        out.append(f'{indent}<body name="{row.joint}_link" {_pose_attrs(T)}>')
        out.append(
            f'{indent}  <joint name="{row.joint}" type="hinge" axis="0 0 {_f(row.sign)}" range="{_v(hlim[k])}" armature="0.002" damping="0.01"/>'
        )
        if k == 0:
            out.append(
                f'{indent}  <inertial pos="0 0 0" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>'
            )
        indent += "  "
    # in the tilt frame: x forward, y down, z left (at zero)
    out += [
        f'{indent}<inertial pos="0.01 -0.03 0" mass="0.35" diaginertia="0.0006 0.0005 0.0006"/>',
        f'{indent}<geom name="head" type="box" pos="0.005 -0.035 0" size="0.036 0.05 0.06" rgba="{_GREY}"/>',
        f'{indent}<geom type="box" pos="0.036 0.004 0" size="0.006 0.014 0.05" rgba="{_DARK}"/>',
    ]
    for eye in ("left", "right"):
        out += _eye(kin, eye, indent)
    for _ in head_rows:
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    return out


def _eye(kin: HOAP3, eye: str, indent: str) -> list[str]:
    """One eye: its camera (MuJoCo axes), a lens and a site."""
    Tc = kin.camera_in_head(eye)
    Rm = Tc[:3, :3] @ CV_TO_MJ_CAMERA
    lens = Tc[:3, 3] - np.array([0.007, 0.0, 0.0])
    return [
        f'{indent}<camera name="{eye}_eye" pos="{_v(Tc[:3, 3])}" quat="{_v(_quat(Rm))}" fovy="{_f(kin.camera.fovy_deg)}"/>',
        f'{indent}<geom type="cylinder" pos="{_v(lens)}" quat="0.7071067811865476 0 0.7071067811865476 0" size="0.009 0.0045" rgba="0.05 0.05 0.08 1"/>',
        f'{indent}<site name="{eye}_eye" pos="{_v(Tc[:3, 3])}" size="0.003"/>',
    ]


def _link_geoms(
    kin: HOAP3, servo: ServoConfig
) -> dict[str, tuple[list[str], list[float], np.ndarray]]:
    """Each arm joint frame's geoms, centre of mass and diagonal inertia."""
    masses = servo.link_masses_kg
    l2, l3 = kin.dimensions.arm_link2_m, kin.dimensions.arm_link3_m
    return {
        "shoulder_pitch": (
            [f'<geom type="cylinder" pos="0 0 0" size="0.028 0.02" rgba="{_GREY}"/>'],
            [0.0, 0.0, 0.0],
            _inertia_rod(masses[0], 0.04, 0.028, 2),
        ),
        "shoulder_roll": (
            [f'<geom type="sphere" size="0.03" rgba="{_BLUE}"/>'],
            [0.0, 0.0, 0.0],
            np.full(3, 0.4 * masses[1] * 0.03**2),
        ),
        # yaw frame: origin at the elbow, z along the upper arm (shoulder at z = -l2)
        "shoulder_yaw": (
            [_capsule(np.array([0, 0, -l2 + 0.02]), np.array([0, 0, -0.02]), 0.024, _GREY)],
            [0.0, 0.0, -l2 / 2],
            _inertia_rod(masses[2], l2, 0.024, 2),
        ),
        # elbow frame: forearm along +y, hand end at y = l3
        "elbow": (
            [
                f'<geom type="cylinder" size="0.026 0.024" rgba="{_BLUE}"/>',
                _capsule(np.array([0, 0.02, 0]), np.array([0, l3 - 0.05, 0]), 0.021, _GREY),
                f'<geom name="palm" type="box" pos="{_v([0, l3 - 0.03, 0])}" size="0.02 0.008 0.03" rgba="{_DARK}"/>',
                f'<site name="hand" pos="{_v(kin.hand_offset_m)}" size="0.004"/>',
            ],
            [0.0, 0.6 * l3, 0.0],
            _inertia_rod(masses[3], l3, 0.022, 1),
        ),
    }


def _arm(kin: HOAP3, scene: SceneConfig, servo: ServoConfig) -> list[str]:
    """The right arm: shoulder mount (fixed; left open), pitch, roll, yaw, elbow, fingers."""
    lim = kin.joint_limits
    grav = "1" if servo.gravity_compensation else "0"
    rows = kin.arm_dh[1:]
    out = [
        f'      <body name="shoulder_mount" {_pose_attrs(_row_zero(rows[0]))}>',
        f'        <geom type="cylinder" pos="0 0 0.02" size="0.03 0.02" rgba="{_BLUE}"/>',
    ]
    indent = "        "
    joint_rows = rows[1:]
    link_geoms = _link_geoms(kin, servo)
    for k, row in enumerate(joint_rows):
        T = _row_zero(row)
        geoms, com, inertia = link_geoms[row.joint]
        out.append(f'{indent}<body name="{row.joint}_link" {_pose_attrs(T)} gravcomp="{grav}">')
        out.append(
            f'{indent}  <joint name="{row.joint}" type="hinge" axis="0 0 {_f(row.sign)}" range="{_v(lim[k])}" '
            f'armature="{_f(servo.arm_armature_kgm2)}" damping="{_f(servo.arm_damping_nms_per_rad)}" '
            f'actuatorgravcomp="{"true" if servo.gravity_compensation else "false"}"/>'
        )
        out.append(
            f'{indent}  <inertial pos="{_v(com)}" mass="{_f(servo.link_masses_kg[k])}" diaginertia="{_v(inertia)}"/>'
        )
        out += [f"{indent}  {g}" for g in geoms]
        indent += "  "
    out += _fingers(kin, scene, servo, indent, grav)
    for _ in joint_rows:
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    return out


def _fingers(
    kin: HOAP3, scene: SceneConfig, servo: ServoConfig, indent: str, grav: str
) -> list[str]:
    """Two jaws sliding along the elbow axis (z of the elbow frame), closing
    symmetrically around the hand site."""
    half_open = servo.finger_open_gap_m / 2
    jaw_half = 0.004
    travel = _finger_travel(scene, servo)
    out: list[str] = []
    for name, side in (("finger_a", 1.0), ("finger_b", -1.0)):
        pos = kin.hand_offset_m + np.array([0.0, 0.0, side * (half_open + jaw_half)])
        out += [
            f'{indent}<body name="{name}" pos="{_v(pos)}" gravcomp="{grav}">',
            f'{indent}  <joint name="{name}" type="slide" axis="0 0 {_f(-side)}" range="0 {_f(travel)}" armature="0.01" damping="0.2"/>',
            f'{indent}  <inertial pos="0 0 0" mass="0.02" diaginertia="4e-6 4e-6 4e-6"/>',
            f'{indent}  <geom type="box" pos="0 -0.012 0" size="{_v([0.011, 0.032, jaw_half])}" rgba="{_DARK}"/>',
            f"{indent}</body>",
        ]
    return out


def _actuators(kin: HOAP3, servo: ServoConfig, travel: float) -> list[str]:
    """Position servos of the arm, the head and the fingers."""
    hlim = kin.head_limits
    tl = servo.torque_limit_nm
    out = ["  <actuator>"]
    for k, name in enumerate(kin.joint_names):
        out.append(
            f'    <position name="{name}" joint="{name}" kp="{_f(servo.arm_kp_nm_per_rad[k])}" kv="{_f(servo.arm_kv_nms_per_rad[k])}" '
            f'forcerange="{_f(-tl)} {_f(tl)}"/>'
        )
    for k, name in enumerate(kin.head_joint_names):
        out.append(
            f'    <position name="{name}" joint="{name}" kp="{_f(servo.head_kp_nm_per_rad)}" '
            f'kv="{_f(servo.head_kv_nms_per_rad)}" forcerange="-1.5 1.5" ctrlrange="{_v(hlim[k])}"/>'
        )
    for name in ("finger_a", "finger_b"):
        out.append(
            f'    <position name="{name}" joint="{name}" kp="{_f(servo.finger_kp_n_per_m)}" '
            f'kv="{_f(servo.finger_kv_ns_per_m)}" forcerange="-5 5" ctrlrange="0 {_f(travel)}"/>'
        )
    out.append("  </actuator>")
    return out
