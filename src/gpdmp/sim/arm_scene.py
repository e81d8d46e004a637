"""The simulated scene for any arm: its own description plus servos, hand, ball, board and cameras.

:func:`build_arm_scene` reads the arm's MJCF or URDF file into a ``mujoco.MjSpec``
(through the same adaptation as :func:`gpdmp.robot.arm.load_arm`: meshes stripped unless
``mesh_dirs`` are given, URDF visuals and ``<mujoco>`` extensions dropped, static
bodies kept), so that the simulated joints are exactly the arm model's, and adds:

* position servos (``<position>`` actuators, kp/kv, force range) on the arm's joints
  (replacing actuators the description has on them) and holding servos on every
  other hinge or slide joint (fingers, other branches), at the ``"home"`` keyframe;
  gains from each joint's inertia at the initial posture (a bandwidth in Hz);
  gravity compensation through the actuators;
* a small two-jaw hand on the tip (site ``gpdmp_hand`` at the tip point), which the
  simulator uses to attach the ball when the jaws close near it;
* a ball, a plate with marked points on a post and a chessboard (mocap bodies),
  placed in front of the arm's reachable workspace, found by sampling random
  postures with forward kinematics (:func:`arm_workspace`);
* a fixed stereo pair (cameras ``gpdmp_left``, ``gpdmp_right``, a baseline of
  0.12 m by default, parallel optical axes, the pair's midpoint looking at the
  workspace's centre) in front of and above that workspace, on a mast,
  and a third-person camera ``gpdmp_view`` for GIFs.

Contacts are disabled: the ball is scripted and grasped by attachment, as in the
HOAP-3 simulator. The world frame is the arm's base frame (a URDF's root link),
metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from gpdmp.errors import ArmDescriptionError, SimulationError
from gpdmp.perception.camera import CameraIntrinsics
from gpdmp.robot.description import (
    _drop_image_textures,
    _kinematic_urdf,
    _prepare_meshes,
    _read_xml,
)
from gpdmp.sim.hoap3_scene import CHESSBOARD_GROUP, CV_TO_MJ_CAMERA, HIDDEN_GROUP, ChessboardSpec
from gpdmp.sim.hoap3_scene import look_at_rotation as _look_at

#: Prefix of every element the scene builder adds to the arm's description.
PREFIX = "gpdmp_"
HAND_SITE = PREFIX + "hand"
LEFT_CAMERA = PREFIX + "left"
RIGHT_CAMERA = PREFIX + "right"
VIEW_CAMERA = PREFIX + "view"
BALL_BODY = PREFIX + "ball"
BOARD_BODY = PREFIX + "chessboard"
JAW_JOINTS = (PREFIX + "jaw_a", PREFIX + "jaw_b")

_MOVABLE = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)


def _vec(value: object, n: int, what: str, *, positive: bool = False) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float).ravel()
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise SimulationError(f"{what} must be {n} finite numbers, got {value!r}")
    if positive and np.any(arr <= 0):
        raise SimulationError(f"{what} must be positive, got {value!r}")
    return tuple(float(v) for v in arr)


def _positive(value: float, what: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise SimulationError(f"{what} must be positive, got {value!r}")
    return v


def _size(value: object, what: str) -> tuple[int, int]:
    try:
        w, h = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise SimulationError(f"{what} must be (width, height) in pixels, got {value!r}") from None
    if int(w) != w or int(h) != h or w < 16 or h < 16 or w > 4096 or h > 4096:
        raise SimulationError(f"{what} must be two integers in [16, 4096], got {value!r}")
    return int(w), int(h)


@dataclass(frozen=True)
class ArmSceneConfig:
    """The scene around any arm: fixed stereo pair, ball, plate, chessboard, view camera.

    Every position left at ``None`` is placed automatically from the arm's
    workspace (:func:`arm_workspace`): the "task region" is the part of the
    reachable workspace in front of the arm (within 40 degrees of the direction
    of its tip in the initial posture, within 80 % of the reach, above the floor
    and not higher than the tip in the initial posture), its centre the median
    of the sampled tip positions there.

    Attributes
    ----------
    camera_size_px
        Width and height of the stereo images, pixels (320 x 240, the HOAP-3's).
    camera_fovy_deg
        Vertical field of view of both stereo cameras, degrees (square pixels).
    baseline_m
        Distance between the two stereo cameras' centres, metres.
    camera_elevation_deg, camera_azimuth_deg
        Direction from the task centre to the pair's midpoint: elevation above
        the horizontal, and azimuth from the arm's front direction (0: straight
        in front, facing the arm; positive: towards the arm's left, +z turn).
    camera_distance_m
        Distance from the task centre to the pair's midpoint; ``None`` fits the
        task region (the largest side of its 20-80 % box) into the view.
    camera_position_m, camera_target_m
        Overrides: the pair's midpoint and the point both cameras look at
        (base frame, metres); ``camera_target_m`` defaults to the task centre.
    ball_radius_m, ball_rgba
        The ball (saturated red: the only red in the scene; the description's
        sites are hidden).
    ball_position_m
        The ball's start; ``None``: resting on the plate centre (at the task
        centre's height).
    plate
        Draw the plate (on a post) under the task centre.
    plate_size_m
        Plate size (x, y); ``None``: 40 % of the task region, at least 0.2 m, or
        the marked points' extent plus ``plate_margin_m``.
    plate_top_z_m
        Height of the plate's top face; ``None``: the task centre's height minus
        the ball radius (the ball at rest on it is at the task centre).
    marked_points_m
        Points drawn on the plate as small dark discs, (N, 3) metres (e.g. the
        teacher's target layout); the plate covers their x-y extent.
    plate_margin_m
        Plate border around the marked points.
    chessboard
        The calibration board (:class:`gpdmp.sim.ChessboardSpec`).
    view_position_m, view_target_m
        The third-person camera; ``None``: beside and in front of the arm,
        looking at the middle between the base and the task centre.
    view_size_px
        Size of third-person renders.
    floor_z_m
        Height of the floor (the arm's base is assumed to stand on it).
    workspace_samples, seed
        Random postures sampled (seeded) to find the workspace.
    antialias_samples
        MuJoCo ``offsamples`` (0, 1, 2, 4, 8); 0 is the fastest with Mesa.
    """

    camera_size_px: tuple[int, int] = (320, 240)
    camera_fovy_deg: float = 50.0
    baseline_m: float = 0.12
    camera_elevation_deg: float = 40.0
    camera_azimuth_deg: float = 0.0
    camera_distance_m: float | None = None
    camera_position_m: tuple[float, float, float] | None = None
    camera_target_m: tuple[float, float, float] | None = None
    ball_radius_m: float = 0.025
    ball_rgba: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 1.0)
    ball_position_m: tuple[float, float, float] | None = None
    plate: bool = True
    plate_size_m: tuple[float, float] | None = None
    plate_top_z_m: float | None = None
    marked_points_m: tuple[tuple[float, float, float], ...] | None = None
    plate_margin_m: float = 0.04
    chessboard: ChessboardSpec = field(
        default_factory=lambda: ChessboardSpec((9, 6), square_m=0.03, margin_m=0.03)
    )
    view_position_m: tuple[float, float, float] | None = None
    view_target_m: tuple[float, float, float] | None = None
    view_size_px: tuple[int, int] = (480, 360)
    floor_z_m: float = 0.0
    workspace_samples: int = 2000
    seed: int = 0
    antialias_samples: int = 0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "camera_size_px", _size(self.camera_size_px, "camera_size_px"))
        set_(self, "view_size_px", _size(self.view_size_px, "view_size_px"))
        if not (math.isfinite(self.camera_fovy_deg) and 5.0 <= self.camera_fovy_deg <= 120.0):
            raise SimulationError(
                f"camera_fovy_deg must be in [5, 120] degrees, got {self.camera_fovy_deg}"
            )
        if not (math.isfinite(self.baseline_m) and 0.005 <= self.baseline_m <= 2.0):
            raise SimulationError(f"baseline_m must be in [0.005, 2] m, got {self.baseline_m}")
        if not (math.isfinite(self.camera_elevation_deg) and -10 <= self.camera_elevation_deg < 89):
            raise SimulationError(
                f"camera_elevation_deg must be in [-10, 89) degrees, got {self.camera_elevation_deg}"
            )
        if not math.isfinite(self.camera_azimuth_deg):
            raise SimulationError("camera_azimuth_deg must be finite")
        if self.camera_distance_m is not None:
            _positive(self.camera_distance_m, "camera_distance_m")
        for name in (
            "camera_position_m",
            "camera_target_m",
            "ball_position_m",
            "view_position_m",
            "view_target_m",
        ):
            if getattr(self, name) is not None:
                set_(self, name, _vec(getattr(self, name), 3, name))
        if not (math.isfinite(self.ball_radius_m) and 0.005 <= self.ball_radius_m <= 0.1):
            raise SimulationError(
                f"ball_radius_m must be in [0.005, 0.1] m, got {self.ball_radius_m}"
            )
        rgba = _vec(self.ball_rgba, 4, "ball_rgba")
        if any(not 0 <= c <= 1 for c in rgba):
            raise SimulationError(f"ball_rgba must lie in [0, 1], got {self.ball_rgba}")
        set_(self, "ball_rgba", rgba)
        if self.plate_size_m is not None:
            set_(self, "plate_size_m", _vec(self.plate_size_m, 2, "plate_size_m", positive=True))
        if self.plate_top_z_m is not None and not math.isfinite(self.plate_top_z_m):
            raise SimulationError("plate_top_z_m must be finite")
        if self.marked_points_m is not None:
            pts = np.asarray(self.marked_points_m, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.all(np.isfinite(pts)):
                raise SimulationError(
                    f"marked_points_m must be finite with shape (N, 3), got {pts.shape}"
                )
            set_(self, "marked_points_m", tuple(tuple(map(float, p)) for p in pts))
        if not (math.isfinite(self.plate_margin_m) and self.plate_margin_m >= 0):
            raise SimulationError(f"plate_margin_m must be >= 0, got {self.plate_margin_m}")
        if not isinstance(self.chessboard, ChessboardSpec):
            raise SimulationError("chessboard must be a ChessboardSpec")
        if not math.isfinite(self.floor_z_m):
            raise SimulationError("floor_z_m must be finite")
        if int(self.workspace_samples) != self.workspace_samples or self.workspace_samples < 100:
            raise SimulationError(
                f"workspace_samples must be an integer >= 100, got {self.workspace_samples}"
            )
        if self.antialias_samples not in (0, 1, 2, 4, 8):
            raise SimulationError(
                f"antialias_samples must be 0, 1, 2, 4 or 8, got {self.antialias_samples}"
            )

    def intrinsics(self) -> CameraIntrinsics:
        """The true intrinsics of each stereo camera (ideal pinhole, square pixels)."""
        w, h = self.camera_size_px
        f = (h / 2.0) / math.tan(math.radians(self.camera_fovy_deg) / 2.0)
        return CameraIntrinsics(f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h)


@dataclass(frozen=True)
class ArmServoConfig:
    """Servos, hand and physics options of the simulated arm.

    Each arm joint is a PD position servo, ``tau = kp (q_ref - q) + kv (dq_ref -
    dq)`` plus gravity compensation (MuJoCo ``gravcomp`` routed through the
    actuators, so it counts against the force range). By default the gains come
    from the joint's inertia ``m`` (mass matrix diagonal plus armature) at the
    initial posture: ``kp = m (2 pi bandwidth_hz)^2``, ``kv = 2 damping_ratio
    sqrt(kp m)``.

    Attributes
    ----------
    bandwidth_hz
        Natural frequency of each arm servo at the initial posture, Hz.
    damping_ratio
        Damping ratio of each arm servo.
    kp_nm_per_rad, kv_nms_per_rad
        Overrides: one value for every arm joint or one per joint (N m/rad and
        N m s/rad; N/m and N s/m for slides).
    torque_limit_nm
        Force range of the arm servos (symmetric): one value or one per joint;
        ``None``: the largest gravity torque over the sampled postures plus
        ``kp`` times 0.35 rad.
    armature_kgm2
        Rotor inertia given to arm joints whose description has none.
    joint_damping_nms_per_rad
        Passive viscous damping given to arm joints whose description has none.
    gravity_compensation
        Cancel gravity through the servos (see above).
    hold_kp
        Stiffness of the servos holding the description's other joints (fingers,
        other branches) at the ``"home"`` keyframe; their damping is critical.
    hand
        ``"jaws"``: two small jaws at the tip, closing along the tip frame's y
        axis; ``"none"``: no geometry (the ball still attaches).
    finger_open_gap_m
        Gap between the open jaws; they close on a ball of the scene's radius.
    grasp_radius_m
        A closing hand picks up the ball if its centre is this close to the tip.
    """

    bandwidth_hz: float = 8.0
    damping_ratio: float = 1.0
    kp_nm_per_rad: float | tuple[float, ...] | None = None
    kv_nms_per_rad: float | tuple[float, ...] | None = None
    torque_limit_nm: float | tuple[float, ...] | None = None
    armature_kgm2: float = 0.02
    joint_damping_nms_per_rad: float = 0.05
    gravity_compensation: bool = True
    hold_kp: float = 50.0
    hand: str = "jaws"
    finger_open_gap_m: float = 0.08
    grasp_radius_m: float = 0.03

    def __post_init__(self) -> None:
        _positive(self.bandwidth_hz, "bandwidth_hz")
        _positive(self.damping_ratio, "damping_ratio")
        _positive(self.hold_kp, "hold_kp")
        _positive(self.finger_open_gap_m, "finger_open_gap_m")
        _positive(self.grasp_radius_m, "grasp_radius_m")
        for name in ("kp_nm_per_rad", "kv_nms_per_rad", "torque_limit_nm"):
            v = getattr(self, name)
            if v is None:
                continue
            arr = np.atleast_1d(np.asarray(v, dtype=float))
            if arr.ndim != 1 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise SimulationError(f"{name} must be positive (one value or one per joint)")
            object.__setattr__(self, name, float(arr[0]) if np.ndim(v) == 0 else tuple(arr))
        for name in ("armature_kgm2", "joint_damping_nms_per_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise SimulationError(f"{name} must be >= 0, got {v}")
        if self.hand not in ("jaws", "none"):
            raise SimulationError(f"hand must be 'jaws' or 'none', got {self.hand!r}")


@dataclass(frozen=True, eq=False)
class ArmWorkspace:
    """Where an arm reaches, from forward kinematics of random postures (base frame, metres).

    Attributes
    ----------
    points_m
        The sampled tip positions, (N, 3).
    postures_rad
        The sampled postures, (N, n).
    front
        Unit horizontal direction of the tip in the initial posture (+x if none).
    reach_m
        Largest distance of a sample from the base origin.
    task_index
        Indices of the samples in the task region (see :class:`ArmSceneConfig`).
    centre_m
        Median of the task region.
    box_lo_m, box_hi_m
        20 % and 80 % quantiles of the task region per axis.
    """

    points_m: np.ndarray
    postures_rad: np.ndarray
    front: np.ndarray
    reach_m: float
    task_index: np.ndarray
    centre_m: np.ndarray
    box_lo_m: np.ndarray
    box_hi_m: np.ndarray

    @property
    def task_points_m(self) -> np.ndarray:
        """The samples of the task region, (K, 3)."""
        return self.points_m[self.task_index]

    @property
    def task_postures_rad(self) -> np.ndarray:
        """The postures of the task region's samples, (K, n)."""
        return self.postures_rad[self.task_index]


def arm_workspace(
    arm: object,
    n: int = 2000,
    *,
    seed: int = 0,
    floor_z_m: float = 0.0,
    wedge_deg: float = 40.0,
) -> ArmWorkspace:
    """Sample an arm's reachable workspace and find its task region in front.

    Parameters
    ----------
    arm
        An :class:`gpdmp.robot.arm.ArmModel`.
    n
        Random postures, uniform within the joint limits (seeded).
    floor_z_m
        Samples less than 5 % of the reach above this height are left out of
        the task region.
    wedge_deg
        Half-angle of the task region around the front direction, degrees.
    """
    limits = np.asarray(arm.joint_limits_rad, dtype=float)  # type: ignore[attr-defined]
    rng = np.random.default_rng(seed)
    q = rng.uniform(limits[:, 0], limits[:, 1], size=(int(n), len(limits)))
    pts = np.asarray(arm.forward_kinematics(q), dtype=float)  # type: ignore[attr-defined]
    home = np.asarray(
        arm.forward_kinematics(arm.initial_posture_rad),  # type: ignore[attr-defined]
        dtype=float,
    )
    front = np.array([home[0], home[1], 0.0])
    if np.linalg.norm(front) < 1e-6:
        front = np.array([1.0, 0.0, 0.0])
    front /= np.linalg.norm(front)
    reach = float(np.max(np.linalg.norm(pts, axis=1)))
    horiz = pts[:, :2]
    dist_h = np.linalg.norm(horiz, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_az = (horiz @ front[:2]) / dist_h
    dist = np.linalg.norm(pts, axis=1)
    ok = (
        (cos_az >= math.cos(math.radians(wedge_deg)))
        & (dist_h >= 0.15 * reach)
        & (dist <= 0.8 * reach)
        & (pts[:, 2] >= floor_z_m + 0.05 * reach)
        & (pts[:, 2] <= max(home[2], floor_z_m + 0.2 * reach))
    )
    idx = np.flatnonzero(ok)
    if len(idx) < 20:
        raise SimulationError(
            f"the arm reaches too little in front of it ({len(idx)} of {n} sampled postures "
            "in the task region); place the scene by hand (camera_position_m, ball_position_m)"
        )
    task = pts[idx]
    return ArmWorkspace(
        pts,
        q,
        front,
        reach,
        idx,
        np.median(task, axis=0),
        np.quantile(task, 0.2, axis=0),
        np.quantile(task, 0.8, axis=0),
    )


@dataclass(frozen=True, eq=False)
class ArmScene:
    """A compiled scene for an arm and what the simulator needs to know about it.

    Attributes
    ----------
    model
        The compiled MuJoCo model.
    spec
        The ``MjSpec`` it was compiled from (``spec.to_xml()`` gives the MJCF).
    config, servo
        The settings used.
    workspace
        The sampled workspace and its task region.
    arm_joints
        The arm's joint names (its joint order).
    hold_joints
        Other hinge/slide joints of the description, held by servos, and their
        targets (name -> value).
    kp, kv, force_limit
        The arm servos' gains and force range, (n,) each.
    camera_poses
        Base <- camera poses (4, 4), OpenCV axes, of ``"left"`` and ``"right"``.
    intrinsics
        The stereo cameras' true intrinsics.
    ball_start_m
        The ball's start position.
    plate_centre_m, plate_size_m
        Plate centre (x, y, top z) and size (x, y); ``None`` without a plate.
    jaw_travel_m
        How far each jaw moves to close on the ball (0 without jaws).
    """

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    config: ArmSceneConfig
    servo: ArmServoConfig
    workspace: ArmWorkspace
    arm_joints: tuple[str, ...]
    hold_joints: dict[str, float]
    kp: np.ndarray
    kv: np.ndarray
    force_limit: np.ndarray
    camera_poses: dict[str, np.ndarray]
    intrinsics: CameraIntrinsics
    ball_start_m: np.ndarray
    plate_centre_m: np.ndarray | None
    plate_size_m: np.ndarray | None
    jaw_travel_m: float


# ---------------------------------------------------------------------- description
def description_spec(path: str | Path, mesh_dirs: Sequence[str | Path] = ()) -> mujoco.MjSpec:
    """An arm description (MJCF or URDF) as an editable ``MjSpec``, adapted as :func:`load_arm` does.

    Raises
    ------
    SimulationError
        The file cannot be read or parsed (the message names it).
    """
    file = Path(path)
    try:
        root = _read_xml(file)
        dirs = tuple(Path(d) for d in mesh_dirs)
        for d in dirs:
            if not d.is_dir():
                raise ArmDescriptionError(f"mesh directory {d}: no such directory")
        if root.tag == "robot":
            kind = "urdf"
            spec = mujoco.MjSpec.from_string(_kinematic_urdf(root))
        elif root.tag == "mujoco":
            kind = "mjcf"
            spec = mujoco.MjSpec.from_file(str(file))
        else:
            raise ArmDescriptionError(
                f"arm description {file}: root element <{root.tag}> is neither <robot> (URDF) "
                "nor <mujoco> (MJCF)"
            )
        _prepare_meshes(file, spec, dirs, kind)
    except ArmDescriptionError as err:
        raise SimulationError(str(err)) from None
    except ValueError as err:
        raise SimulationError(f"arm description {file}: MuJoCo cannot parse it: {err}") from None
    _drop_image_textures(spec)
    # MuJoCo's URDF reader discards geoms that do not collide ("visual" geoms) unless
    # told otherwise: every geom the scene adds is one
    spec.compiler.discardvisual = False
    spec.compiler.fusestatic = False
    spec.compiler.boundmass = max(spec.compiler.boundmass, 1e-6)
    spec.compiler.boundinertia = max(spec.compiler.boundinertia, 1e-9)
    spec.compiler.balanceinertia = True
    return spec


def _compile(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as err:
        raise SimulationError(f"{what} does not compile: {' '.join(str(err).split())}") from None


def _quat(rot: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).ravel())
    return q


def _per_joint(value: float | tuple[float, ...] | None, n: int, what: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size == 1:
        return np.full(n, float(arr[0]))
    if arr.shape != (n,):
        raise SimulationError(
            f"{what} must be one value or {n} (one per arm joint), got {arr.size}"
        )
    return arr


def _geom(body: mujoco.MjsBody, **kw: object) -> mujoco.MjsGeom:
    """A geom with every attribute the description's default class could set given."""
    kw.setdefault("rgba", [0.5, 0.5, 0.5, 1.0])
    kw.setdefault("contype", 0)
    kw.setdefault("conaffinity", 0)
    kw.setdefault("group", 0)
    return body.add_geom(**kw)


# ---------------------------------------------------------------------- builder
def build_arm_scene(
    arm: object,
    scene: ArmSceneConfig | None = None,
    servo: ArmServoConfig | None = None,
    *,
    physics_dt_s: float = 1.0 / 1200.0,
    mesh_dirs: Sequence[str | Path] = (),
) -> ArmScene:
    """Build and compile the simulated scene for an arm loaded from its description.

    Parameters
    ----------
    arm
        A :class:`gpdmp.robot.arm.MujocoArm` loaded from a file (``load_arm(path)`` or
        ``load_arm("panda")``); its source file is read again, so the scene's
        joints, limits and tip are the arm model's.
    scene
        Cameras, ball, plate, chessboard, view (:class:`ArmSceneConfig`).
    servo
        Servos and hand (:class:`ArmServoConfig`).
    physics_dt_s
        MuJoCo's time step, seconds.
    mesh_dirs
        Where to find the description's meshes (as in :func:`gpdmp.robot.arm.load_arm`);
        empty: meshes are dropped, and bodies of the arm's chain left without
        any geom get a grey capsule to their child so that the arm is visible.

    Raises
    ------
    SimulationError
        Not a file-based arm (e.g. the HOAP-3: use :class:`gpdmp.sim.MujocoRobot`),
        a description that no longer matches the arm, a free joint in the chain,
        an arm without a workspace in front, or bad settings.
    """
    scene = scene or ArmSceneConfig()
    servo = servo or ArmServoConfig()
    if not isinstance(scene, ArmSceneConfig):
        raise SimulationError(f"scene must be an ArmSceneConfig, got {type(scene).__name__}")
    if not isinstance(servo, ArmServoConfig):
        raise SimulationError(f"servo must be an ArmServoConfig, got {type(servo).__name__}")
    if not (math.isfinite(physics_dt_s) and 0 < physics_dt_s <= 0.01):
        raise SimulationError(f"physics_dt_s must be in (0, 0.01] s, got {physics_dt_s}")
    source = getattr(arm, "source", None)
    tip = getattr(arm, "tip", None)
    joints = getattr(arm, "joint_names", None)
    if source is None or tip is None or joints is None or not Path(str(source)).is_file():
        raise SimulationError(
            f"the arm {getattr(arm, 'name', arm)!r} has no description file to simulate "
            "(build_arm_scene takes a MujocoArm from gpdmp.robot.arm.load_arm; the HOAP-3 has its "
            "own simulator, gpdmp.sim.MujocoRobot)"
        )
    spec = description_spec(Path(str(source)), mesh_dirs)
    base = _compile(spec, f"arm description {source}")
    arm_joints = tuple(str(j) for j in joints)
    n = len(arm_joints)
    for j in arm_joints:
        if mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_JOINT, j) < 0:
            raise SimulationError(f"arm description {source} has no joint {j!r} (the arm has)")
    if np.any(base.jnt_type == mujoco.mjtJoint.mjJNT_FREE):
        raise SimulationError(
            f"arm description {source} has a free joint (a floating base): fix the base first"
        )
    key = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_KEY, "home")
    ref_qpos = (base.key_qpos[key] if key >= 0 else base.qpos0).copy()
    hold: dict[str, float] = {}
    for j in range(base.njnt):
        name = mujoco.mj_id2name(base, mujoco.mjtObj.mjOBJ_JOINT, j)
        if base.jnt_type[j] in _MOVABLE and name not in arm_joints and name:
            hold[name] = float(ref_qpos[base.jnt_qposadr[j]])
    # where the tip is in its body
    tip_kind = getattr(arm, "tip_kind", "site")
    if tip_kind == "site":
        sid = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_SITE, tip)
        if sid < 0:
            raise SimulationError(f"arm description {source} has no site {tip!r} (the arm's tip)")
        tip_body = mujoco.mj_id2name(base, mujoco.mjtObj.mjOBJ_BODY, int(base.site_bodyid[sid]))
        tip_pos, tip_quat = base.site_pos[sid].copy(), base.site_quat[sid].copy()
    else:
        if mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, tip) < 0:
            raise SimulationError(f"arm description {source} has no body {tip!r} (the arm's tip)")
        tip_body, tip_pos, tip_quat = tip, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])

    ws = arm_workspace(arm, scene.workspace_samples, seed=scene.seed, floor_z_m=scene.floor_z_m)
    reach = ws.reach_m

    # --- clean the description: keys (sizes change), sites hidden, contacts off
    for k in list(spec.keys):
        spec.delete(k)
    for s in spec.sites:
        s.group = HIDDEN_GROUP
    for a in list(spec.actuators):
        if a.target in arm_joints or a.target in hold:
            spec.delete(a)
    spec.option.timestep = float(physics_dt_s)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    spec.option.gravity = [0.0, 0.0, -9.81]
    cfg_w = max(scene.camera_size_px[0], scene.view_size_px[0], 640)
    cfg_h = max(scene.camera_size_px[1], scene.view_size_px[1], 480)
    spec.visual.global_.offwidth = cfg_w
    spec.visual.global_.offheight = cfg_h
    spec.visual.quality.offsamples = scene.antialias_samples
    spec.visual.quality.shadowsize = 0
    spec.visual.map.znear = 0.002
    spec.visual.map.zfar = 50.0
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    spec.visual.headlight.specular = [0.05, 0.05, 0.05]
    spec.stat.extent = 2.0 * reach
    spec.stat.center = ws.centre_m / 2.0

    # --- arm joints: armature, damping, gravity compensation; visible stand-ins
    chain_bodies = _chain(spec, tip_body)
    for body in chain_bodies:
        if servo.gravity_compensation:
            body.gravcomp = 1.0
    for j in spec.joints:
        if j.name in arm_joints:
            if j.armature == 0:
                j.armature = servo.armature_kgm2
            damping = np.atleast_1d(np.asarray(j.damping, dtype=float)).copy()
            if damping[0] == 0:
                damping[0] = servo.joint_damping_nms_per_rad
                j.damping = damping if damping.size > 1 else float(damping[0])
            j.actgravcomp = bool(servo.gravity_compensation)
    _add_stand_ins(spec, chain_bodies, reach)

    # --- the hand at the tip
    travel = 0.0
    hand_parent = spec.body(tip_body)
    hand = hand_parent.add_body(name=PREFIX + "hand_frame", pos=tip_pos, quat=tip_quat)
    hand.gravcomp = 1.0 if servo.gravity_compensation else 0.0
    hand.add_site(name=HAND_SITE, size=[0.004, 0, 0], group=HIDDEN_GROUP)
    r = scene.ball_radius_m
    if servo.hand == "jaws":
        half_open = servo.finger_open_gap_m / 2.0
        travel = half_open - r
        if travel <= 0.002:
            raise SimulationError(
                "finger_open_gap_m must exceed the ball's diameter by more than 4 mm"
            )
        jaw = 0.004
        length = max(0.02, 1.2 * r)
        for name, side in zip(JAW_JOINTS, (1.0, -1.0), strict=True):
            b = hand.add_body(name=name, pos=[0.0, side * (half_open + jaw), 0.0])
            b.gravcomp = hand.gravcomp
            b.add_joint(
                name=name,
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=[0.0, -side, 0.0],
                range=[0.0, travel],
                armature=0.01,
                damping=0.2,
            )
            b.mass = 0.02
            b.inertia = [4e-6, 4e-6, 4e-6]
            b.explicitinertial = True
            _geom(
                b,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.7 * r, jaw, length],
                pos=[0.0, 0.0, -0.3 * length],
                rgba=[0.2, 0.2, 0.24, 1.0],
            )

    # --- world: lights, floor, plate, ball, chessboard, cameras
    world = spec.worldbody
    spec.add_texture(
        name=PREFIX + "sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.78, 0.84, 0.92],
        rgb2=[0.95, 0.96, 0.98],
        width=64,
        height=64,
    )
    world.add_light(
        name=PREFIX + "key",
        pos=[0.6, -0.4, 2.0],
        dir=[-0.3, 0.2, -1.0],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.5, 0.5, 0.5],
        castshadow=False,
    )
    world.add_light(
        name=PREFIX + "fill",
        pos=[-0.5, 0.6, 1.5],
        dir=[0.4, -0.5, -1.0],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.2, 0.2, 0.2],
        castshadow=False,
    )
    fz = scene.floor_z_m
    _geom(
        world,
        name=PREFIX + "floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        pos=[0.0, 0.0, fz],
        size=[4.0 * reach + 2.0, 4.0 * reach + 2.0, 0.1],
        rgba=[0.62, 0.64, 0.66, 1.0],
    )
    spec.add_material(name=PREFIX + "ball", rgba=list(scene.ball_rgba), specular=0.0,
                      shininess=0.0, emission=0.25)  # fmt: skip
    spec.add_material(name=PREFIX + "white", rgba=[1, 1, 1, 1], specular=0.0, emission=0.35)
    spec.add_material(name=PREFIX + "black", rgba=[0.02, 0.02, 0.02, 1], specular=0.0)

    centre = ws.centre_m.copy()
    plate_centre = plate_size = None
    if scene.plate:
        top = centre[2] - r if scene.plate_top_z_m is None else scene.plate_top_z_m
        if scene.marked_points_m is not None:
            pts = np.asarray(scene.marked_points_m)[:, :2]
            lo, hi = pts.min(axis=0) - scene.plate_margin_m, pts.max(axis=0) + scene.plate_margin_m
            pc, ps = (lo + hi) / 2, hi - lo
        elif scene.plate_size_m is not None:
            pc, ps = centre[:2], np.asarray(scene.plate_size_m)
        else:
            extent = np.maximum(ws.box_hi_m[:2] - ws.box_lo_m[:2], 0.0)
            pc, ps = centre[:2], np.maximum(0.4 * extent, 0.2)
        if top <= fz + 0.02:
            raise SimulationError(
                f"the plate's top ({top:.3f} m) must be above the floor ({fz:.3f} m)"
            )
        plate_centre = np.array([pc[0], pc[1], top])
        plate_size = np.asarray(ps, dtype=float)
        _geom(
            world,
            name=PREFIX + "plate",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[pc[0], pc[1], top - 0.005],
            size=[ps[0] / 2, ps[1] / 2, 0.005],
            rgba=[0.78, 0.79, 0.76, 1.0],
        )
        post = (top - 0.01 - fz) / 2
        _geom(
            world,
            name=PREFIX + "plate_post",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            pos=[pc[0], pc[1], fz + post],
            size=[0.02, post, 0],
            rgba=[0.5, 0.5, 0.52, 1.0],
        )
        for k, p in enumerate(scene.marked_points_m or ()):
            _geom(
                world,
                name=f"{PREFIX}mark{k}",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                pos=[p[0], p[1], p[2] - 0.0004],
                size=[0.006, 0.0005, 0],
                rgba=[0.08, 0.08, 0.12, 1.0],
            )
    if scene.ball_position_m is not None:
        ball0 = np.asarray(scene.ball_position_m, dtype=float)
    elif plate_centre is not None:
        ball0 = plate_centre + np.array([0.0, 0.0, r])
    else:
        ball0 = centre
    ball = world.add_body(name=BALL_BODY, mocap=True, pos=ball0)
    _geom(ball, name=BALL_BODY, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0],
          material=PREFIX + "ball", rgba=list(scene.ball_rgba))  # fmt: skip
    _add_chessboard(world, scene.chessboard, fz - 1.0)

    # --- cameras
    target = centre if scene.camera_target_m is None else np.asarray(scene.camera_target_m)
    if scene.camera_position_m is not None:
        mid = np.asarray(scene.camera_position_m, dtype=float)
    else:
        el, az = math.radians(scene.camera_elevation_deg), math.radians(scene.camera_azimuth_deg)
        f = ws.front
        side = np.array([-f[1], f[0], 0.0])  # the arm's left
        horiz = math.cos(az) * f + math.sin(az) * side
        direction = math.cos(el) * horiz + np.array([0.0, 0.0, math.sin(el)])
        if scene.camera_distance_m is not None:
            dist = float(scene.camera_distance_m)
        else:
            half = 0.5 * float(np.max(ws.box_hi_m - ws.box_lo_m))
            fov = math.radians(scene.camera_fovy_deg)
            dist = max(0.35, 1.2 * half / math.tan(0.5 * fov))
        mid = target + dist * direction
    if np.linalg.norm(target - mid) < 0.05:
        raise SimulationError("the stereo pair must be at least 5 cm from its target")
    rot = _look_at(mid, target)
    right_vec = rot[:, 0]
    poses: dict[str, np.ndarray] = {}
    for name, cam_name, sign in (("left", LEFT_CAMERA, -1.0), ("right", RIGHT_CAMERA, 1.0)):
        pos = mid + sign * 0.5 * scene.baseline_m * right_vec
        world.add_camera(name=cam_name, pos=pos, quat=_quat(rot), fovy=scene.camera_fovy_deg)
        pose = np.eye(4)
        pose[:3, :3] = rot @ CV_TO_MJ_CAMERA
        pose[:3, 3] = pos
        poses[name] = pose
        # a small housing behind each lens (outside the camera's view)
        _geom(
            world,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=pos + 0.03 * rot[:, 2],  # MuJoCo cameras look along -z
            quat=_quat(rot),
            size=[0.02, 0.015, 0.02],
            rgba=[0.15, 0.15, 0.18, 1.0],
        )
    # a bar joining the housings and a mast to the floor: the pair stands on something
    back = mid + 0.05 * rot[:, 2]
    _geom(
        world,
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[
            *(back - 0.5 * scene.baseline_m * right_vec),
            *(back + 0.5 * scene.baseline_m * right_vec),
        ],
        size=[0.01, 0, 0],
        rgba=[0.3, 0.3, 0.33, 1.0],
    )
    if back[2] > fz + 0.05:
        _geom(
            world,
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            fromto=[back[0], back[1], fz, back[0], back[1], back[2]],
            size=[0.012, 0, 0],
            rgba=[0.3, 0.3, 0.33, 1.0],
        )
    if scene.view_position_m is not None:
        vp = np.asarray(scene.view_position_m, dtype=float)
    else:
        f = ws.front
        side = np.array([-f[1], f[0], 0.0])
        a = math.radians(-55.0)
        horiz = math.cos(a) * f + math.sin(a) * side
        vp = np.array([0.0, 0.0, fz]) + 1.45 * reach * horiz
        vp[2] = fz + 0.75 * reach
    vt = (
        np.array([centre[0] / 2, centre[1] / 2, fz + 0.35 * reach])
        if scene.view_target_m is None
        else np.asarray(scene.view_target_m)
    )
    world.add_camera(name=VIEW_CAMERA, pos=vp, quat=_quat(_look_at(vp, vt)), fovy=45.0)

    # --- actuators (gains set from the compiled model's inertia below)
    for name in arm_joints:
        a = spec.add_actuator(name=PREFIX + name, target=name)
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=1.0, kv=0.1)
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-1e6, 1e6]
    for name in hold:
        a = spec.add_actuator(name=PREFIX + name, target=name)
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=servo.hold_kp, dampratio=1.0)
    for name in JAW_JOINTS if servo.hand == "jaws" else ():
        a = spec.add_actuator(name=PREFIX + name, target=name)
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=40.0, kv=1.5)
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-5.0, 5.0]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [0.0, travel]
    model = _compile(spec, f"the scene for arm description {source}")

    # --- gains from the inertia at the initial posture; force range from gravity
    data = mujoco.MjData(model)
    qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in arm_joints])
    dadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in arm_joints])
    for name, value in hold.items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    data.qpos[qadr] = arm.initial_posture_rad  # type: ignore[attr-defined]
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    inertia = np.diag(full)[dadr]
    w = 2.0 * math.pi * servo.bandwidth_hz
    kp = _per_joint(servo.kp_nm_per_rad, n, "kp_nm_per_rad")
    kp = inertia * w * w if kp is None else kp
    kv = _per_joint(servo.kv_nms_per_rad, n, "kv_nms_per_rad")
    kv = 2.0 * servo.damping_ratio * np.sqrt(kp * inertia) if kv is None else kv
    limit = _per_joint(servo.torque_limit_nm, n, "torque_limit_nm")
    if limit is None:
        grav = np.zeros(n)
        for q in ws.postures_rad[:200]:
            data.qpos[qadr] = q
            data.qvel[:] = 0.0
            mujoco.mj_forward(model, data)
            grav = np.maximum(grav, np.abs(data.qfrc_bias[dadr]))
        limit = grav + 0.35 * kp
    for k, name in enumerate(arm_joints):
        act = spec.actuator(PREFIX + name)
        act.set_to_position(kp=float(kp[k]), kv=float(kv[k]))
        act.forcerange = [-float(limit[k]), float(limit[k])]
    model = _compile(spec, f"the scene for arm description {source}")
    return ArmScene(
        model=model,
        spec=spec,
        config=scene,
        servo=servo,
        workspace=ws,
        arm_joints=arm_joints,
        hold_joints=hold,
        kp=np.asarray(kp, dtype=float),
        kv=np.asarray(kv, dtype=float),
        force_limit=np.asarray(limit, dtype=float),
        camera_poses=poses,
        intrinsics=scene.intrinsics(),
        ball_start_m=ball0,
        plate_centre_m=plate_centre,
        plate_size_m=plate_size,
        jaw_travel_m=travel,
    )


def _chain(spec: mujoco.MjSpec, tip_body: str) -> list[mujoco.MjsBody]:
    body = spec.body(tip_body)
    chain = []
    while body is not None and body.name != "world" and body != spec.worldbody:
        chain.append(body)
        body = body.parent
    return chain[::-1]


def _add_stand_ins(spec: mujoco.MjSpec, chain: list[mujoco.MjsBody], reach: float) -> None:
    """A capsule from each bare chain body to its child, so that a mesh-less arm is visible."""
    radius = max(0.01, 0.035 * reach)
    for k, body in enumerate(chain):
        if any(g.group <= 2 and g.rgba[3] > 0 for g in body.geoms):
            continue
        child = chain[k + 1] if k + 1 < len(chain) else None
        end = np.asarray(child.pos, dtype=float) if child is not None else np.zeros(3)
        if np.linalg.norm(end) < 1e-4:
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[radius, 0, 0],
                rgba=[0.85, 0.86, 0.88, 1.0],
                contype=0,
                conaffinity=0,
                group=1,
            )
        else:
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=[0.0, 0.0, 0.0, *end],
                size=[radius, 0, 0],
                rgba=[0.85, 0.86, 0.88, 1.0],
                contype=0,
                conaffinity=0,
                group=1,
            )


def _add_chessboard(world: mujoco.MjsBody, cb: ChessboardSpec, park_z: float) -> None:
    bw, bh = cb.size_m
    body = world.add_body(name=BOARD_BODY, mocap=True, pos=[0.0, 0.0, park_z])
    _geom(
        body,
        name=PREFIX + "board",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[0.0, 0.0, -0.0017],
        size=[bw / 2, bh / 2, 0.0015],
        material=PREFIX + "white",
        rgba=[1.0, 1.0, 1.0, 1.0],
        group=CHESSBOARD_GROUP,
    )
    nx, ny = cb.inner_corners
    s = cb.square_m
    for i in range(nx + 1):
        for j in range(ny + 1):
            if (i + j) % 2 == 0:
                _geom(
                    body,
                    type=mujoco.mjtGeom.mjGEOM_BOX,
                    pos=[(i - nx / 2) * s, (j - ny / 2) * s, -0.0001],
                    size=[s / 2, s / 2, 0.0001],
                    material=PREFIX + "black",
                    rgba=[0.02, 0.02, 0.02, 1.0],
                    group=CHESSBOARD_GROUP,
                )
