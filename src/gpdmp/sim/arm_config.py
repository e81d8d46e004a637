"""The settings of an arm's simulated scene: cameras, ball, plate, chessboard, servos, hand."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gpdmp.errors import SimulationError
from gpdmp.perception.camera import CameraIntrinsics
from gpdmp.sim.hoap3_config import ChessboardSpec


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
