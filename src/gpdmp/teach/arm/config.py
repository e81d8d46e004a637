"""The arm teacher's parameters (:class:`ArmTeachingConfig`) and the reasons a target
is not demonstrated."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from gpdmp.errors import RobotError

_DEG = np.pi / 180.0


#: Reasons a layout target is not demonstrated.
NOT_REACHABLE = "not reachable"


NEAR_EDGE = "near the edge of the reach"


#: Reason a target is not demonstrated as a top grasp.
NO_TOP_GRASP = "no top grasp at this yaw"


#: The grasps :class:`ArmTeachingConfig` knows.
GRASPS = ("point", "top")


@dataclass(frozen=True)
class ArmTeachingConfig:
    """Every number of the layout and of the teacher for any arm (SI units).

    Layout (the paper's Sec. IV set, placed and sized for the arm)
    ----------------------------------------------------------------
    grid_spacing_m : float
        Distance between neighbouring plate points (paper: 5 cm).
    plate_rows, plate_columns : int
        Grid points per plate (height x sideways). 6 x 6 on four plates is
        144 points, about the paper's 148 targets (140 demonstrations).
    n_plates : int
        Number of plate placements (paper: 4).
    plate_step_m : float
        Distance between successive plate placements, away from the arm. The
        paper's four placements spanned about 10 cm on a 28 cm arm; 5 cm steps
        (15 cm in all) give a comparable depth on a large arm.
    side_rows, side_columns, side_depths : int
        The points "at the side of the robot": a side_depths x side_columns x
        side_rows grid (default 2 x 2 x 2 = 8) beside the plate, on the arm's
        right (negative lateral) side.
    side_gap_m : float
        Sideways gap between the plate's edge and the nearest side points.
    workspace_samples : int
        Random postures (uniform within the joint limits) whose hand positions
        sample the reachable workspace; the plate is placed from them.
    workspace_seed : int
        Seed of that sampling (the layout does not depend on the teaching seed).
    front_sector_rad : float
        Half-angle of the sector in front of the arm (about the direction of
        the hand in the initial posture, seen from above) in which the plate
        is placed.
    reach_margin_m : float
        A target counts as reachable "with margin" when the six points this far
        from it along the axes are reachable too: the teacher does not guide
        the arm to the very edge of its reach (the paper's teacher kept
        to a comfortable band; HOAP-3 layout: ``reach_band_m``).
    limit_margin_rad : float
        Postures used to test reachability stay this far inside the joint limits.
    reach_tolerance_m : float
        A point is reached when inverse kinematics gets the hand this close.
    placement_candidates : int
        Candidate plate distances and heights per axis in the placement search
        (``n x n`` candidates).

    Movement
    --------
    rate_hz : float
        Recording rate (paper: 120 Hz).
    duration_intercept_s, duration_slope_s, fitts_width_m : float
        Fitts-like duration ``T = a + b log2(1 + D / W)`` of a guided movement
        of hand travel D (about 1.4-1.8 s for a 30-60 cm reach: guided
        movements are slow).
    duration_jitter : float
        Relative (log-normal) standard deviation of the duration: 0.15, i.e. a
        person repeats a reach within +-15-20 %.
    timing_warp_std : float
        Standard deviation of the exponent of the time warp ``u**e`` (moves the
        speed peak a little off the middle).
    curvature : float
        Mean via-point bulge of the hand path, fraction of the travel, upwards
        perpendicular to the straight line (hands arc over).
    curvature_jitter : float
        Standard deviation of the bulge (fraction of the travel) in a random
        direction perpendicular to the line.
    speed_fraction : float
        The teacher never moves a joint faster than this fraction of its
        velocity limit (``velocity_limits_rad_s``): a movement that would is
        slowed down. 0.8: a person guiding an arm feels its resistance long
        before its limits.

    Redundancy (the null space of the hand position)
    ------------------------------------------------
    comfort_posture_rad : tuple of float or None
        The teacher's comfortable posture; default the arm's initial posture.
        The law of the target (:func:`preferred_postures`) is the posture
        nearest it with the hand on the target: smooth in the target.
    null_space_jitter_rad : float
        Standard deviation of the per-demonstration redundancy, radians: the
        final posture moves off the law along the self-motion (hand fixed) by
        a random displacement with this standard deviation along every null-
        space direction (for a 7-joint arm at a point target: the elbow swivel
        and the three angles of the hand's orientation). 7 degrees: a person
        does not hold a redundant joint to a smooth law: between neighbouring
        demonstrations expect several degrees, 5-10 deg, of elbow variation.
    plate_habit_rad : float
        Standard deviation of a habit that drifts per plate placement (one draw
        per plate, shared by its demonstrations): 3 degrees. The teacher
        re-grips the arm between placements.
    placement_error_m : float
        Standard deviation, per axis, of where the hand ends relative to the
        intended target (1.5 mm: a person placing a fingertip on a mark).
    encoder_noise_rad : float
        Standard deviation of the noise on each recorded joint angle (0.5 mrad:
        the arm shakes a little in the teacher's hand).
    encoder_resolution_rad : float
        Quantization step of the recorded angles; 0 for none (a modern arm's
        encoders resolve far below 0.1 mrad).

    Grasp (what the hand's orientation must be at the end)
    ------------------------------------------------------
    grasp : str
        ``"point"`` (default: the paper's reaching; only the hand position is
        taught, the orientation is part of the redundancy) or ``"top"``: every
        demonstration ends in a top grasp, the tool z axis pointing straight down
        at the target and the tool x axis at a yaw about the vertical
        (:func:`gpdmp.core.rotation.top_grasp`). Needs an arm with ``tip_pose`` and
        ``jacobian_6d`` (:class:`gpdmp.robot.arm.OrientedArmModel`). The redundancy left
        (for the Panda: the elbow) gets the jitter and habit as before.
    yaw_range_rad : tuple of float
        Top grasps: the yaw of each demonstration is drawn uniformly in this
        range (radians), relative to the arm's front (the plate's normal; the
        Panda's front is the base's +x, so there it is the absolute yaw). Default
        +-60 deg: about what a parallel gripper needs for boxes and handles.
    orientation_tolerance_rad : float
        Top grasps: a final posture counts when its tool frame is this close
        (geodesic angle) to the intended one.
    orientation_weight_m : float
        Top grasps: metres per radian weighing the orientation error against the
        position error in the pose solves (0.1: 1 deg like 1.7 mm).

    Inverse kinematics
    ------------------
    ik_iterations : int
        Damped-least-squares iterations per sample along the hand path.
    ik_damping : float
        Damping of those steps, metres.
    posture_iterations : int
        Iterations of the final-posture and law solves (:func:`solve_postures`).
    """

    # layout
    grid_spacing_m: float = 0.05
    plate_rows: int = 6
    plate_columns: int = 6
    n_plates: int = 4
    plate_step_m: float = 0.05
    side_rows: int = 2
    side_columns: int = 2
    side_depths: int = 2
    side_gap_m: float = 0.10
    workspace_samples: int = 3000
    workspace_seed: int = 0
    front_sector_rad: float = 30.0 * _DEG
    reach_margin_m: float = 0.04
    limit_margin_rad: float = 5.0 * _DEG
    reach_tolerance_m: float = 5e-4
    placement_candidates: int = 5
    # movement
    rate_hz: float = 120.0
    duration_intercept_s: float = 0.45
    duration_slope_s: float = 0.28
    fitts_width_m: float = 0.02
    duration_jitter: float = 0.15
    timing_warp_std: float = 0.05
    curvature: float = 0.08
    curvature_jitter: float = 0.04
    speed_fraction: float = 0.8
    # redundancy
    comfort_posture_rad: tuple[float, ...] | None = None
    null_space_jitter_rad: float = 7.0 * _DEG
    plate_habit_rad: float = 3.0 * _DEG
    placement_error_m: float = 0.0015
    encoder_noise_rad: float = 0.0005
    encoder_resolution_rad: float = 0.0
    # grasp
    grasp: str = "point"
    yaw_range_rad: tuple[float, float] = (-60.0 * _DEG, 60.0 * _DEG)
    orientation_tolerance_rad: float = 1e-3
    orientation_weight_m: float = 0.1
    # inverse kinematics
    ik_iterations: int = 3
    ik_damping: float = 1e-3
    posture_iterations: int = 80

    def __post_init__(self) -> None:
        self._check_numbers()
        self._check_counts()
        object.__setattr__(self, "yaw_range_rad", self._checked_yaw_range())
        self._check_orientation()

    def _check_numbers(self) -> None:
        positive = (
            "grid_spacing_m",
            "plate_step_m",
            "front_sector_rad",
            "reach_tolerance_m",
            "rate_hz",
            "duration_slope_s",
            "fitts_width_m",
            "speed_fraction",
            "ik_damping",
        )
        non_negative = (
            "side_gap_m",
            "reach_margin_m",
            "limit_margin_rad",
            "duration_intercept_s",
            "duration_jitter",
            "timing_warp_std",
            "curvature_jitter",
            "null_space_jitter_rad",
            "plate_habit_rad",
            "placement_error_m",
            "encoder_noise_rad",
            "encoder_resolution_rad",
        )
        for name in positive:
            v = getattr(self, name)
            if isinstance(v, bool) or not (np.isfinite(v) and v > 0):
                raise RobotError(f"ArmTeachingConfig.{name} must be positive, got {v!r}")
        for name in non_negative:
            v = getattr(self, name)
            if isinstance(v, bool) or not (np.isfinite(v) and v >= 0):
                raise RobotError(f"ArmTeachingConfig.{name} must be >= 0, got {v!r}")
        if not np.isfinite(self.curvature):
            raise RobotError(f"ArmTeachingConfig.curvature must be finite, got {self.curvature}")

    def _check_counts(self) -> None:
        for name in ("plate_rows", "plate_columns", "n_plates", "workspace_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise RobotError(f"ArmTeachingConfig.{name} must be an integer >= 1, got {v!r}")
        for name in ("side_rows", "side_columns", "side_depths"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise RobotError(f"ArmTeachingConfig.{name} must be an integer >= 0, got {v!r}")
        for name in ("placement_candidates", "ik_iterations", "posture_iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise RobotError(f"ArmTeachingConfig.{name} must be an integer >= 1, got {v!r}")
        if self.front_sector_rad > np.pi:
            raise RobotError(
                f"ArmTeachingConfig.front_sector_rad must be at most pi, got {self.front_sector_rad}"
            )
        if self.speed_fraction > 1:
            raise RobotError(
                f"ArmTeachingConfig.speed_fraction must be in (0, 1], got {self.speed_fraction}"
            )
        if self.grasp not in GRASPS:
            raise RobotError(
                f"ArmTeachingConfig.grasp must be one of {', '.join(GRASPS)}, got {self.grasp!r}"
            )

    def _checked_yaw_range(self) -> tuple[float, float]:
        yr = self.yaw_range_rad
        try:
            lo_yaw, hi_yaw = (float(v) for v in yr)
        except (TypeError, ValueError):
            raise RobotError(
                f"ArmTeachingConfig.yaw_range_rad must be two angles (rad), got {yr!r}"
            ) from None
        if not (
            np.isfinite(lo_yaw) and np.isfinite(hi_yaw) and -np.pi <= lo_yaw <= hi_yaw <= np.pi
        ):
            raise RobotError(
                "ArmTeachingConfig.yaw_range_rad must be (low, high) with -pi <= low <= high <= pi, "
                f"got {yr!r}"
            )
        return (lo_yaw, hi_yaw)

    def _check_orientation(self) -> None:
        for name in ("orientation_tolerance_rad", "orientation_weight_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (np.isfinite(v) and v > 0):
                raise RobotError(f"ArmTeachingConfig.{name} must be positive, got {v!r}")
        if self.comfort_posture_rad is not None:
            c = np.asarray(self.comfort_posture_rad, dtype=float)
            if c.ndim != 1 or not np.all(np.isfinite(c)):
                raise RobotError("ArmTeachingConfig.comfort_posture_rad must be finite angles")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings (what the demonstrations' metadata records)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out
