"""A synthetic kinesthetic teacher for any arm (the paper's demonstration set, generalized).

:mod:`gpdmp.teach.hoap3` rebuilds the paper's set on the HOAP-3. This module does the
same for any arm that follows the arm protocol of :mod:`gpdmp.robot.arm` (duck typed:
``name``, ``joint_names``, ``n_joints``, ``joint_limits_rad`` (n, 2),
``velocity_limits_rad_s`` (n,) or None, ``initial_posture_rad`` (n,), batched
``forward_kinematics(q)`` (..., n) -> (..., 3) metres and ``jacobian(q)``
(..., 3, n)); nothing here knows the HOAP-3.

* :func:`arm_target_layout` -- the targets: an upright plate carrying a grid
  (5 cm) at four distances in front of the arm, placed and sized to that arm's
  reachable workspace (sampled from random postures within the limits), plus a
  few points at its side; targets the arm cannot reach with margin are dropped
  with a reason;
* :func:`preferred_postures` -- the teacher's comfortable posture for each
  target: the posture nearest a comfortable posture with the hand on the target
  (smooth in the target: "a smooth comfortable law");
* :func:`demonstrate_arm` -- the guided movements: a minimum-jerk hand path with
  a via-point bulge (:func:`gpdmp.teach.hoap3.hand_path`), a Fitts-like duration
  (:func:`gpdmp.teach.hoap3.movement_duration`) with variation, mapped to joints by
  differential inverse kinematics; the redundancy (the null space of the
  positional Jacobian: for a 7-joint arm the elbow swivel and the hand's
  orientation) follows the law *plus* a per-demonstration variation and a habit
  that drifts per plate placement; a placement error; encoder noise;
* :func:`teach_arm_set` -- all of it, seeded.

Units are SI (metres, radians, seconds). Every number is a field of the frozen
:class:`ArmTeachingConfig`, documented with its reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from gpdmp.core.dmp import minimum_jerk
from gpdmp.core.rotation import (
    canonical,
    geodesic_distance,
    to_quaternion,
    top_grasp,
    top_grasp_yaw,
)
from gpdmp.core.rotation import log as so3_log
from gpdmp.errors import RobotError
from gpdmp.learning.database import Demonstration
from gpdmp.teach.hoap3 import (
    SIDE_LABEL,
    TargetLayout,
    TargetSelection,
    TeachingResult,
    hand_path,
    movement_duration,
)

__all__ = [
    "GRASPS",
    "NO_TOP_GRASP",
    "ArmTeachingConfig",
    "ArmTeachingResult",
    "PlateFrame",
    "arm_target_layout",
    "demonstrate_arm",
    "heldout_arm_demonstrations",
    "heldout_teacher",
    "null_space_basis",
    "null_space_coordinates",
    "preferred_postures",
    "reach_with_margin",
    "sample_workspace",
    "solve_pose_postures",
    "solve_postures",
    "teach_arm_set",
]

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
        object.__setattr__(self, "yaw_range_rad", (lo_yaw, hi_yaw))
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


# ----------------------------------------------------------------------------- arm access
def _limits(arm: Any) -> np.ndarray:
    lim = np.asarray(arm.joint_limits_rad, dtype=float)
    n = int(arm.n_joints)
    if lim.shape != (n, 2) or not np.all(np.isfinite(lim)) or np.any(lim[:, 0] >= lim[:, 1]):
        raise RobotError(
            f"arm {getattr(arm, 'name', '?')!r}: joint_limits_rad must be finite (n, 2) "
            f"with lower < upper, got shape {lim.shape}"
        )
    return lim


def _comfort(arm: Any, config: ArmTeachingConfig) -> np.ndarray:
    n = int(arm.n_joints)
    c = np.asarray(
        arm.initial_posture_rad
        if config.comfort_posture_rad is None
        else config.comfort_posture_rad,
        dtype=float,
    )
    if c.shape != (n,):
        raise RobotError(f"the comfortable posture must have {n} angles, got shape {c.shape}")
    lim = _limits(arm)
    return np.clip(c, lim[:, 0], lim[:, 1])


def _fk_jac(arm: Any, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand positions (..., 3) and Jacobians (..., 3, n); one call when the arm offers it."""
    both = getattr(arm, "forward_kinematics_and_jacobian", None)
    if both is not None:
        hand, jac = both(q)
        return np.asarray(hand, dtype=float), np.asarray(jac, dtype=float)
    return (
        np.asarray(arm.forward_kinematics(q), dtype=float),
        np.asarray(arm.jacobian(q), dtype=float),
    )


def null_space_basis(jacobian: np.ndarray) -> np.ndarray:
    """Orthonormal bases (..., n, n - 3) of the null spaces of positional Jacobians (..., 3, n).

    From the SVD; the sign of each basis vector is fixed (its largest-magnitude
    component positive) so that the coordinates are comparable between postures.
    """
    jac = np.asarray(jacobian, dtype=float)
    n = jac.shape[-1]
    if n <= 3:
        return np.zeros((*jac.shape[:-2], n, 0))
    _, _, vt = np.linalg.svd(jac, full_matrices=True)
    basis = np.swapaxes(vt[..., 3:, :], -1, -2)  # (..., n, n - 3)
    return basis


def null_space_coordinates(arm: Any, q: Any, q_law: Any) -> np.ndarray:
    """How far postures ``q`` (..., n) are from ``q_law`` along the self-motion, (..., n - 3) rad.

    ``N(q_law)^T (q - q_law)`` with ``N`` the null-space basis at the law posture:
    the per-demonstration redundancy the teacher added (its components are
    rotation-invariant in distribution: their spread is what
    :attr:`ArmTeachingConfig.null_space_jitter_rad` sets). Use the norm or the
    spread over a set; the individual axes of the basis are not physical.
    """
    law = np.asarray(q_law, dtype=float)
    basis = null_space_basis(np.asarray(arm.jacobian(law), dtype=float))
    d = np.asarray(q, dtype=float) - law
    return np.einsum("...nk,...n->...k", basis, d)


def solve_postures(
    arm: Any,
    targets_m: Any,
    q_start: Any,
    q_pref: Any,
    *,
    iterations: int = 80,
    damping_m: float = 1e-3,
    margin_rad: float = 0.0,
    gain: float = 0.5,
    stop_tol_m: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Batched damped least squares: the hand on the targets, the redundancy towards ``q_pref``.

    ``q <- clip(q + J+ (t - FK(q)) + gain (I - J+ J)(q_pref - q))`` with steps
    limited to 0.3 rad and the joint limits shrunk by ``margin_rad``. Converges
    to the posture nearest ``q_pref`` (locally) with the hand on the target.
    With ``stop_tol_m`` a row stops as soon as its hand is that close (a reach
    test: the redundancy is then not settled).

    Returns
    -------
    (postures (N, n) rad, misses (N,) metres)
    """
    lim = _limits(arm)
    mid = 0.5 * (lim[:, 0] + lim[:, 1])
    lo = np.minimum(lim[:, 0] + margin_rad, mid)
    hi = np.maximum(lim[:, 1] - margin_rad, mid)
    t = np.asarray(targets_m, dtype=float).reshape(-1, 3)
    n = int(arm.n_joints)
    q = np.clip(np.broadcast_to(np.asarray(q_start, dtype=float), (len(t), n)).copy(), lo, hi)
    pref = np.broadcast_to(np.asarray(q_pref, dtype=float), (len(t), n))
    eye_n, eye3, d2 = np.eye(n), np.eye(3), damping_m**2
    active = np.arange(len(t))
    miss = np.full(len(t), np.inf)
    for _ in range(int(iterations)):
        if not len(active):
            break
        qa = q[active]
        hand, jac = _fk_jac(arm, qa)
        err = t[active] - hand
        if stop_tol_m is not None:
            m = np.linalg.norm(err, axis=-1)
            miss[active] = m
            busy = m >= stop_tol_m
            active, qa, err, jac = active[busy], qa[busy], err[busy], jac[busy]
            if not len(active):
                break
        jt = np.swapaxes(jac, -1, -2)
        pinv = jt @ np.linalg.inv(jac @ jt + d2 * eye3)
        step = (pinv @ err[..., None])[..., 0]
        if gain:
            step += gain * ((eye_n - pinv @ jac) @ (pref[active] - qa)[..., None])[..., 0]
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        step *= np.minimum(1.0, 0.3 / np.maximum(size, 1e-12))
        q[active] = np.clip(qa + step, lo, hi)
        if stop_tol_m is None and float(size.max()) < 1e-9:
            break  # converged: the hand on the target, the redundancy settled
    miss = np.linalg.norm(t - np.asarray(arm.forward_kinematics(q), dtype=float), axis=-1)
    return q, miss


def _oriented(arm: Any) -> None:
    if not (hasattr(arm, "tip_pose") and hasattr(arm, "jacobian_6d")):
        raise RobotError(
            f"arm {getattr(arm, 'name', '?')!r} gives no tip orientation (tip_pose, "
            "jacobian_6d): top grasps need an OrientedArmModel, e.g. load_arm('panda')"
        )


def solve_pose_postures(
    arm: Any,
    targets_m: Any,
    rotations: Any,
    q_start: Any,
    q_pref: Any,
    *,
    iterations: int = 80,
    damping_m: float = 1e-3,
    orientation_weight_m: float = 0.1,
    gain: float = 0.5,
    margin_rad: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`solve_postures` with the tool frame too: position and rotation, the rest towards ``q_pref``.

    The residual is ``(t - p, w log(R_goal R^T))`` (``w = orientation_weight_m``
    metres per radian), the Jacobian the arm's geometric one (``jacobian_6d``)
    with its angular rows times ``w``; the redundancy left (n - 6 directions)
    is pulled towards ``q_pref``. Batched over the targets.

    Returns
    -------
    (postures (N, n) rad, position misses (N,) m, orientation misses (N,) rad)
    """
    _oriented(arm)
    lim = _limits(arm)
    mid = 0.5 * (lim[:, 0] + lim[:, 1])
    lo = np.minimum(lim[:, 0] + margin_rad, mid)
    hi = np.maximum(lim[:, 1] - margin_rad, mid)
    t = np.asarray(targets_m, dtype=float).reshape(-1, 3)
    goal = np.broadcast_to(np.asarray(rotations, dtype=float), (len(t), 3, 3))
    n = int(arm.n_joints)
    q = np.clip(np.broadcast_to(np.asarray(q_start, dtype=float), (len(t), n)).copy(), lo, hi)
    pref = np.broadcast_to(np.asarray(q_pref, dtype=float), (len(t), n))
    w = float(orientation_weight_m)
    eye_n, eye6, d2 = np.eye(n), np.eye(6), damping_m**2
    for _ in range(int(iterations)):
        pose = np.asarray(arm.tip_pose(q), dtype=float).reshape(-1, 4, 4)
        jac6 = np.asarray(arm.jacobian_6d(q), dtype=float).reshape(-1, 6, n)
        e_rot = so3_log(goal @ np.swapaxes(pose[:, :3, :3], -1, -2))
        res = np.concatenate([t - pose[:, :3, 3], w * e_rot], axis=-1)
        jac = np.concatenate([jac6[:, :3], w * jac6[:, 3:]], axis=-2)
        jt = np.swapaxes(jac, -1, -2)
        pinv = jt @ np.linalg.inv(jac @ jt + d2 * eye6)
        step = (pinv @ res[..., None])[..., 0]
        if gain:
            step += gain * ((eye_n - pinv @ jac) @ (pref - q)[..., None])[..., 0]
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        step *= np.minimum(1.0, 0.3 / np.maximum(size, 1e-12))
        q = np.clip(q + step, lo, hi)
        if float(size.max()) < 1e-9:
            break
    pose = np.asarray(arm.tip_pose(q), dtype=float).reshape(-1, 4, 4)
    miss = np.linalg.norm(t - pose[:, :3, 3], axis=-1)
    miss_rad = geodesic_distance(goal, pose[:, :3, :3])
    return q, miss, np.asarray(miss_rad, dtype=float).reshape(len(t))


def sample_workspace(arm: Any, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` postures uniform within the limits and their hand positions: ((n, J) rad, (n, 3) m)."""
    lim = _limits(arm)
    rng = np.random.default_rng(seed)
    q = rng.uniform(lim[:, 0], lim[:, 1], (int(n), int(arm.n_joints)))
    return q, np.asarray(arm.forward_kinematics(q), dtype=float)


def preferred_postures(
    arm: Any, points_m: Any, config: ArmTeachingConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The teacher's law: for each point, the posture nearest the comfortable posture.

    Solved by :func:`solve_postures` from the comfortable posture (the same start
    for every point, so the result is a smooth function of the point).

    Returns
    -------
    (postures (P, n) rad, misses (P,) metres)
    """
    config = config or ArmTeachingConfig()
    comfort = _comfort(arm, config)
    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    return solve_postures(
        arm,
        pts,
        comfort,
        comfort,
        iterations=config.posture_iterations,
        damping_m=config.ik_damping,
    )


def reach_with_margin(
    arm: Any,
    points_m: Any,
    config: ArmTeachingConfig | None = None,
    *,
    cloud: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Which points the arm reaches within its limits, and which with margin.

    A point is *reachable* when :func:`solve_postures` (limits shrunk by
    ``config.limit_margin_rad``; starts: the law posture and the sampled
    posture whose hand is nearest) gets the hand within
    ``config.reach_tolerance_m``; *with margin* when the six points
    ``config.reach_margin_m`` from it along the axes are reachable too.

    Returns
    -------
    (reachable (P,) bool, with_margin (P,) bool)
    """
    config = config or ArmTeachingConfig()
    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    if not len(pts):
        return np.zeros(0, bool), np.zeros(0, bool)
    m = config.reach_margin_m
    offs = np.concatenate([np.zeros((1, 3)), m * np.eye(3), -m * np.eye(3)])
    probe = (pts[None, :, :] + offs[:, None, :]).reshape(-1, 3)
    comfort = _comfort(arm, config)
    cq, cp = (
        cloud
        if cloud is not None
        else sample_workspace(arm, config.workspace_samples, config.workspace_seed)
    )
    ok = np.zeros(len(probe), dtype=bool)
    from scipy.spatial import cKDTree

    nearest = cKDTree(cp).query(probe)[1]
    for start in (cq[nearest], comfort[None, :]):
        todo = ~ok
        if not np.any(todo):
            break
        _, miss = solve_postures(
            arm,
            probe[todo],
            np.broadcast_to(start, (len(probe), start.shape[-1]))[todo],
            comfort,
            iterations=config.posture_iterations,
            damping_m=config.ik_damping,
            margin_rad=config.limit_margin_rad,
            gain=0.0,
            stop_tol_m=config.reach_tolerance_m,
        )
        ok[np.flatnonzero(todo)] = miss < config.reach_tolerance_m
    ok = ok.reshape(len(offs), len(pts))
    return ok[0], np.all(ok, axis=0)


# ----------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class PlateFrame:
    """Where the plate stands: its frame in the arm's base frame.

    Attributes
    ----------
    center_m
        (3,) centre of the grid on the nearest placement, metres.
    normal
        (3,) horizontal unit vector from the arm towards the plate (the plate
        faces the arm; placements step along it).
    lateral
        (3,) horizontal unit vector along the plate's rows (``up x normal``:
        the arm's left).
    distances_m
        Distance along ``normal`` of each placement from the base axis, metres.
    score
        Fraction of the plate grid reachable with margin at this placement.
    """

    center_m: np.ndarray
    normal: np.ndarray
    lateral: np.ndarray
    distances_m: tuple[float, ...]
    score: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "center_m": [float(c) for c in self.center_m],
            "normal": [float(c) for c in self.normal],
            "lateral": [float(c) for c in self.lateral],
            "distances_m": list(self.distances_m),
            "reachable_fraction": self.score,
        }


def _front(arm: Any) -> np.ndarray:
    hand = np.asarray(arm.forward_kinematics(np.asarray(arm.initial_posture_rad, float)), float)
    f = np.array([hand[0], hand[1], 0.0])
    norm = np.linalg.norm(f)
    return f / norm if norm > 1e-6 else np.array([1.0, 0.0, 0.0])


def _plate_points(
    center_h: float, height: float, front: np.ndarray, config: ArmTeachingConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Grid points (P, 3) of every placement and their plate index (P,)."""
    lateral = np.cross([0.0, 0.0, 1.0], front)
    s = config.grid_spacing_m
    rows = (np.arange(config.plate_rows) - (config.plate_rows - 1) / 2.0) * s
    cols = (np.arange(config.plate_columns) - (config.plate_columns - 1) / 2.0) * s
    pts, idx = [], []
    for k in range(config.n_plates):
        dist = center_h + k * config.plate_step_m
        zz, yy = np.meshgrid(rows, cols[::-1], indexing="ij")  # rows bottom-up, right to left
        p = (
            dist * front
            + yy.ravel()[:, None] * lateral
            + (height + zz.ravel())[:, None] * np.array([0.0, 0.0, 1.0])
        )
        pts.append(p)
        idx += [k] * len(p)
    return np.concatenate(pts), np.array(idx)


def arm_target_layout(
    arm: Any, config: ArmTeachingConfig | None = None
) -> tuple[TargetSelection, PlateFrame]:
    """The targets for ``arm``: plate grids at four distances plus side points, and which to keep.

    Placement rule: hand positions of ``config.workspace_samples`` random
    postures within the limits sample the reachable workspace. The plate faces
    the arm along its *front* (the horizontal direction of the hand in the
    initial posture). Among ``placement_candidates x placement_candidates``
    candidates -- nearest-plate distances between the 15th and 60th percentile
    of the front sector's horizontal reach, heights between the 25th and 75th
    percentile of its heights -- the one whose grid (all placements) has the
    most points reachable with margin (:func:`reach_with_margin`, tested on
    every other row and column) wins; ties go to the candidate nearest the
    initial hand position. At the winner every grid point and the side points
    are tested; those not reachable (``"not reachable"``) or not with margin
    (``"near the edge of the reach"``) are dropped.

    Returns
    -------
    (TargetSelection, PlateFrame)
        The selection's ``layout`` has labels ``"plate 1"`` (nearest) ...
        ``"plate N"`` and ``"side"``, ``plate_distance_m`` the placement's
        distance along the front (NaN for side points); ``posture_rad`` the
        law posture of each kept target; ``head_rad`` is (N, 0) (no head).
    """
    config = config or ArmTeachingConfig()
    front = _front(arm)
    lateral = np.cross([0.0, 0.0, 1.0], front)
    cloud = sample_workspace(arm, config.workspace_samples, config.workspace_seed)
    cp = cloud[1]
    horiz = cp[:, 0] * front[0] + cp[:, 1] * front[1]
    side = cp[:, 0] * lateral[0] + cp[:, 1] * lateral[1]
    angle = np.abs(np.arctan2(side, horiz))
    sector = (angle <= config.front_sector_rad) & (horiz > 0)
    if np.sum(sector) < 20:
        raise RobotError(
            f"arm {getattr(arm, 'name', '?')!r}: too few sampled hand positions in front of "
            "the arm to place the plate"
        )
    n_c = config.placement_candidates
    dists = (
        np.quantile(horiz[sector], np.linspace(0.15, 0.6, n_c))
        if n_c > 1
        else [float(np.median(horiz[sector]))]
    )
    heights = (
        np.quantile(cp[sector, 2], np.linspace(0.25, 0.75, n_c))
        if n_c > 1
        else [float(np.median(cp[sector, 2]))]
    )
    hand0 = np.asarray(arm.forward_kinematics(np.asarray(arm.initial_posture_rad, float)), float)
    sub = np.zeros((config.plate_rows, config.plate_columns), bool)
    sub[::2, ::2] = True
    sub_mask = np.tile(sub.ravel(), config.n_plates)
    cands, probes = [], []
    for d in dists:
        for h in heights:
            pts, _ = _plate_points(float(d), float(h), front, config)
            cands.append((float(d), float(h)))
            probes.append(pts[sub_mask])
    _, margin_ok = reach_with_margin(arm, np.concatenate(probes), config, cloud=cloud)
    scores = margin_ok.reshape(len(cands), -1).mean(axis=1)
    centre_pts = np.array([d * front + np.array([0, 0, h]) for d, h in cands])
    tie = np.linalg.norm(centre_pts - hand0, axis=1)
    best = int(np.lexsort((tie, -np.round(scores, 6)))[0])
    d_best, h_best = cands[best]
    plate, plate_idx = _plate_points(d_best, h_best, front, config)
    # side points: beside the plate on the arm's right, at the nearest placements' depths
    half_w = 0.5 * (config.plate_columns - 1) * config.grid_spacing_m
    s = config.grid_spacing_m
    side_pts = []
    for kd in range(config.side_depths):
        for kc in range(config.side_columns):
            for kr in range(config.side_rows):
                dist = d_best - (kd + 1) * config.plate_step_m
                lat = -(half_w + config.side_gap_m + kc * s)
                z = h_best + (kr - (config.side_rows - 1) / 2.0) * s
                side_pts.append(dist * front + lat * lateral + np.array([0.0, 0.0, z]))
    side_arr = np.array(side_pts).reshape(-1, 3)
    positions = np.concatenate([plate, side_arr])
    labels = tuple(f"plate {k + 1}" for k in plate_idx) + (SIDE_LABEL,) * len(side_arr)
    pdist = np.concatenate(
        [d_best + plate_idx * config.plate_step_m, np.full(len(side_arr), np.nan)]
    )
    reach, margin = reach_with_margin(arm, positions, config, cloud=cloud)
    law, miss = preferred_postures(arm, positions, config)
    law_ok = miss < config.reach_tolerance_m
    kept = reach & margin & law_ok
    reasons = tuple(
        None if k else (NOT_REACHABLE if not r else NEAR_EDGE)
        for k, r in zip(kept, reach, strict=True)
    )
    positions.setflags(write=False)
    pdist.setflags(write=False)
    layout = TargetLayout(positions, labels, pdist)
    posture = np.where(kept[:, None], law, np.nan)
    frame = PlateFrame(
        d_best * front + np.array([0.0, 0.0, h_best]),
        front,
        lateral,
        tuple(float(d_best + k * config.plate_step_m) for k in range(config.n_plates)),
        float(scores[best]),
    )
    selection = TargetSelection(layout, kept, reasons, np.zeros((len(positions), 0)), posture)
    return selection, frame


# ----------------------------------------------------------------------------- movements
@dataclass(frozen=True)
class _Draws:
    placement_error_m: np.ndarray  # (N, 3)
    bulge_m: np.ndarray  # (N, 3)
    duration_factor: np.ndarray  # (N,)
    warp: np.ndarray  # (N,)
    null_jitter_rad: np.ndarray  # (N, n)


def _draw(
    rngs: Sequence[np.random.Generator],
    start: np.ndarray,
    targets: np.ndarray,
    n_joints: int,
    config: ArmTeachingConfig,
) -> _Draws:
    errs, bulges, factors, warps, jit = [], [], [], [], []
    for rng, target in zip(rngs, targets, strict=True):
        err = rng.normal(0.0, config.placement_error_m, 3)
        line = target + err - start
        travel = float(np.linalg.norm(line))
        direction = line / travel if travel > 0 else np.array([1.0, 0.0, 0.0])
        up = np.array([0.0, 0.0, 1.0]) - direction[2] * direction
        if np.linalg.norm(up) < 1e-6:
            up = np.array([1.0, 0.0, 0.0]) - direction[0] * direction
        up /= np.linalg.norm(up)
        side = np.cross(direction, up)
        j = rng.normal(0.0, config.curvature_jitter, 2)
        errs.append(err)
        bulges.append(travel * ((config.curvature + j[0]) * up + j[1] * side))
        factors.append(float(np.exp(rng.normal(0.0, config.duration_jitter))))
        warps.append(float(np.exp(rng.normal(0.0, config.timing_warp_std))))
        jit.append(rng.normal(0.0, config.null_space_jitter_rad, n_joints))
    return _Draws(
        np.array(errs).reshape(-1, 3),
        np.array(bulges).reshape(-1, 3),
        np.array(factors),
        np.array(warps),
        np.array(jit).reshape(-1, n_joints),
    )


def _track(
    arm: Any, path: np.ndarray, q_ref: np.ndarray, lim: np.ndarray, config: ArmTeachingConfig
) -> np.ndarray:
    """Differential IK along ``path`` (N, T, 3), the redundancy towards ``q_ref`` (N, T, n)."""
    n_demo, t_len, _ = path.shape
    n = q_ref.shape[-1]
    out = np.empty((n_demo, t_len, n))
    cur = q_ref[:, 0].copy()
    eye_n, eye3, d2 = np.eye(n), np.eye(3), config.ik_damping**2
    for k in range(t_len):
        for _ in range(config.ik_iterations):
            hand, jac = _fk_jac(arm, cur)
            err = path[:, k] - hand
            jt = np.swapaxes(jac, -1, -2)
            pinv = jt @ np.linalg.inv(jac @ jt + d2 * eye3)
            step = (pinv @ err[..., None])[..., 0]
            step += ((eye_n - pinv @ jac) @ (q_ref[:, k] - cur)[..., None])[..., 0]
            cur = np.clip(cur + step, lim[:, 0], lim[:, 1])
        out[:, k] = cur
    return out


def demonstrate_arm(
    arm: Any,
    targets_m: Any,
    rngs: Sequence[np.random.Generator],
    config: ArmTeachingConfig | None = None,
    *,
    habit_rad: Any | None = None,
    metadata: Sequence[dict[str, Any]] | None = None,
) -> tuple[list[Demonstration | None], list[str | None]]:
    """Kinesthetic demonstrations of ``arm`` to several targets (vectorized).

    For each target: the hand ends at the target plus a placement error; the
    final posture is the law posture (:func:`preferred_postures`) moved along
    the self-motion towards ``law + jitter + habit`` (jitter
    ``N(0, null_space_jitter_rad^2)`` per joint, of which only the null-space
    part shows; ``habit_rad`` (N, n) the per-plate habit); the hand follows
    :func:`gpdmp.teach.hoap3.hand_path` from the initial posture's hand for a
    Fitts-like duration (stretched by the draw, and slowed where a joint would
    exceed ``speed_fraction`` of its velocity limit), mapped to joints by
    differential inverse kinematics towards the joint-space interpolation of
    start and final posture; recorded at ``rate_hz`` with encoder noise.

    Parameters
    ----------
    arm
        Any arm of the protocol (see the module docstring).
    targets_m
        (N, 3) intended targets, metres.
    rngs
        One generator per target.
    config
        The teacher.
    habit_rad
        (N, n) the habit offset of each demonstration (default zero).
    metadata
        Extra metadata per demonstration.

    Returns
    -------
    (demonstrations, reasons)
        One entry per target: the :class:`~gpdmp.learning.database.Demonstration`, or
        ``None`` with the reason it could not be demonstrated.
    """
    config = config or ArmTeachingConfig()
    targets = np.asarray(targets_m, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(targets)):
        raise RobotError("targets contain NaN or inf")
    n_t = len(targets)
    if len(rngs) != n_t:
        raise RobotError(f"need one random generator per target: {len(rngs)} for {n_t} targets")
    if metadata is not None and len(metadata) != n_t:
        raise RobotError(f"metadata must have one dict per target: {len(metadata)} for {n_t}")
    if n_t == 0:
        return [], []
    n = int(arm.n_joints)
    lim = _limits(arm)
    names = tuple(arm.joint_names)
    if len(names) != n:
        raise RobotError(f"arm has {n} joints but {len(names)} joint names")
    q0 = np.clip(np.asarray(arm.initial_posture_rad, dtype=float), lim[:, 0], lim[:, 1])
    p0 = np.asarray(arm.forward_kinematics(q0), dtype=float)
    habit = np.zeros((n_t, n)) if habit_rad is None else np.asarray(habit_rad, float)
    habit = np.broadcast_to(habit, (n_t, n))
    draws = _draw(rngs, p0, targets, n, config)
    ends = targets + draws.placement_error_m
    tol = 10 * config.reach_tolerance_m
    top = config.grasp == "top"
    yaws = rot_goal = None
    if top:
        _oriented(arm)
        # drawn after every other draw: the point teacher's streams stay as they were
        heading = float(np.arctan2(*_front(arm)[1::-1]))
        lo_y, hi_y = config.yaw_range_rad
        yaws = np.array([heading + rng.uniform(lo_y, hi_y) for rng in rngs])
        rot_goal = top_grasp(yaws)
        comfort = _comfort(arm, config)
        pose_opts = {
            "iterations": config.posture_iterations,
            "damping_m": config.ik_damping,
            "orientation_weight_m": config.orientation_weight_m,
        }
        law, miss_law, ang_law = solve_pose_postures(
            arm, ends, rot_goal, comfort, comfort, **pose_opts
        )
        q_end, miss, ang = solve_pose_postures(
            arm, ends, rot_goal, law, law + draws.null_jitter_rad + habit, **pose_opts
        )
        tol_a = config.orientation_tolerance_rad
        ok = (miss < tol) & (miss_law < tol) & (ang < tol_a) & (ang_law < tol_a)
        reasons: list[str | None] = [None if o else NO_TOP_GRASP for o in ok]
    else:
        law, miss_law = preferred_postures(arm, ends, config)
        q_end, miss = solve_postures(
            arm,
            ends,
            law,
            law + draws.null_jitter_rad + habit,
            iterations=config.posture_iterations,
            damping_m=config.ik_damping,
        )
        ok = (miss < tol) & (miss_law < tol)
        reasons = [None if o else NOT_REACHABLE for o in ok]
    travel = np.linalg.norm(ends - p0, axis=-1)
    duration = movement_duration(travel, config) * draws.duration_factor  # type: ignore[arg-type]
    vmax = getattr(arm, "velocity_limits_rad_s", None)
    vlim = None if vmax is None else config.speed_fraction * np.asarray(vmax, dtype=float)
    if vlim is not None:
        # minimum jerk peaks at 1.875 x the mean speed (a little more with the warp)
        need = 1.875 * 1.15 * np.max(np.abs(q_end - q0) / vlim, axis=-1)
        duration = np.maximum(duration, need)
    out: list[Demonstration | None] = [None] * n_t
    idx = np.flatnonzero(ok)
    for _attempt in range(4):
        if not len(idx):
            break
        n_samples = np.maximum(np.rint(duration[idx] * config.rate_hz).astype(int) + 1, 3)
        t_len = int(n_samples.max())
        u = np.arange(t_len)[None, :] / (n_samples[:, None] - 1.0)
        warp = draws.warp[idx]
        path = hand_path(p0[None, :], ends[idx], draws.bulge_m[idx], u, warp)
        s = minimum_jerk(np.clip(u, 0.0, 1.0) ** warp[:, None])[..., None]
        q_ref = q0[None, None, :] + (q_end[idx] - q0)[:, None, :] * s
        q_true = _track(arm, path, q_ref, lim, config)
        if top:
            settled, _, _ = solve_pose_postures(
                arm,
                ends[idx],
                rot_goal[idx],  # type: ignore[index]
                q_true[:, -1],
                q_end[idx],
                iterations=20,
                damping_m=config.ik_damping,
                orientation_weight_m=config.orientation_weight_m,
            )
        else:
            settled, _ = solve_postures(
                arm,
                ends[idx],
                q_true[:, -1],
                q_end[idx],
                iterations=20,
                damping_m=config.ik_damping,
            )
        q_true[:, -1] = settled
        redo = []
        for j, i in enumerate(idx):
            m = int(n_samples[j])
            q = q_true[j, :m]
            if vlim is not None:
                speed = np.max(np.abs(np.diff(q, axis=0)) * config.rate_hz / vlim)
                if speed > 1.0:
                    duration[i] *= 1.1 * speed
                    redo.append(i)
                    continue
            out[i] = _record(arm, q, ends[i], targets[i], i, draws, duration[i], config, rngs, lim)
            out_meta = out[i].metadata  # type: ignore[union-attr]
            out_meta["null_space_jitter_rad"] = [float(c) for c in draws.null_jitter_rad[i]]
            out_meta["habit_rad"] = [float(c) for c in habit[i]]
            if top:
                out_meta.update(_grasp_metadata(arm, out[i], float(yaws[i])))  # type: ignore[index,arg-type]
            if metadata is not None:
                out_meta.update(metadata[i])
            out[i] = Demonstration(
                out[i].positions,  # type: ignore[union-attr]
                rate_hz=config.rate_hz,
                joint_names=names,
                endpoint=out[i].endpoint,  # type: ignore[union-attr]
                metadata=out_meta,
            )
        idx = np.array(redo, dtype=int)
    for i in idx:
        reasons[int(i)] = "too fast for the joint velocity limits"
    return out, reasons


def _grasp_metadata(arm: Any, demo: Demonstration, yaw_rad: float) -> dict[str, Any]:
    """What a top-grasp demonstration records: the intended yaw and the final hand pose.

    The final pose is the forward kinematics of the *recorded* final posture (as
    the endpoint is): ``final_quat_wxyz`` (sign-canonical, base frame),
    ``final_yaw_rad`` (:func:`gpdmp.core.rotation.yaw_of`) and ``final_tilt_rad`` (the
    tool z axis from straight down).
    """
    pose = np.asarray(arm.tip_pose(demo.positions[-1]), dtype=float)
    yaw, tilt = top_grasp_yaw(pose[:3, :3])
    wrapped = float(np.arctan2(np.sin(yaw_rad), np.cos(yaw_rad)))
    return {
        "grasp": "top",
        "grasp_yaw_rad": wrapped,
        "final_quat_wxyz": [float(c) for c in canonical(to_quaternion(pose[:3, :3]))],
        "final_yaw_rad": float(yaw),
        "final_tilt_rad": float(tilt),
    }


def _record(
    arm: Any,
    q: np.ndarray,
    end: np.ndarray,
    target: np.ndarray,
    i: int,
    draws: _Draws,
    duration: float,
    config: ArmTeachingConfig,
    rngs: Sequence[np.random.Generator],
    lim: np.ndarray,
) -> Demonstration:
    noisy = q + rngs[i].normal(0.0, config.encoder_noise_rad, q.shape)
    if config.encoder_resolution_rad > 0:
        res = config.encoder_resolution_rad
        noisy = np.rint(noisy / res) * res
        lo = np.ceil(lim[:, 0] / res - 1e-9) * res
        hi = np.floor(lim[:, 1] / res + 1e-9) * res
        recorded = np.clip(noisy, lo, hi)
    else:
        recorded = np.clip(noisy, lim[:, 0], lim[:, 1])
    endpoint = np.asarray(arm.forward_kinematics(recorded[-1]), dtype=float)
    meta: dict[str, Any] = {
        "source": "arm_teacher",
        "robot": str(getattr(arm, "name", "")),
        "target_m": [float(c) for c in target],
        "placement_error_m": [float(c) for c in draws.placement_error_m[i]],
        "planned_duration_s": float(duration),
        "path_bulge_m": [float(c) for c in draws.bulge_m[i]],
        "time_warp": float(draws.warp[i]),
    }
    return Demonstration(
        recorded,
        rate_hz=config.rate_hz,
        joint_names=tuple(arm.joint_names),
        endpoint=endpoint,
        metadata=meta,
    )


# ----------------------------------------------------------------------------- the set
@dataclass(frozen=True)
class ArmTeachingResult(TeachingResult):
    """The demonstration set of :func:`teach_arm_set` (a :class:`gpdmp.teach.hoap3.TeachingResult`).

    Attributes (beyond those of :class:`~gpdmp.teach.hoap3.TeachingResult`)
    ------------------------------------------------------------------
    plate
        Where the plate was placed (:class:`PlateFrame`).
    arm_name
        The arm's name.
    failed
        Kept layout targets whose movement could not be demonstrated: (index, reason).
    """

    plate: PlateFrame | None = None
    arm_name: str = ""
    failed: tuple[tuple[int, str], ...] = field(default_factory=tuple)

    @property
    def final_quat_wxyz(self) -> np.ndarray:
        """(K, 4) the final hand orientation of each demonstration (w, x, y, z), base frame.

        Recorded by top-grasp teaching (``grasp="top"``); NaN rows for
        demonstrations without it.
        """
        return np.array(
            [d.metadata.get("final_quat_wxyz", [np.nan] * 4) for d in self.demonstrations],
            dtype=float,
        ).reshape(-1, 4)

    @property
    def grasp_yaw_rad(self) -> np.ndarray:
        """(K,) the final yaw of each demonstration's top grasp (rad, [-pi, pi)), NaN without."""
        return np.array(
            [d.metadata.get("final_yaw_rad", np.nan) for d in self.demonstrations], dtype=float
        )

    def summary(self) -> str:
        base = super().summary()
        extra = f"; {len(self.failed)} failed while guiding" if self.failed else ""
        return f"{self.arm_name}: {base}{extra}"


def _habits(seed: int, labels: Sequence[str], n: int, std: float) -> dict[str, np.ndarray]:
    """One habit offset (n,) per plate placement (and one for the side points), seeded."""
    names = sorted(set(labels))
    streams = np.random.SeedSequence([int(seed), 31337]).spawn(len(names))
    return {
        name: np.random.default_rng(s).normal(0.0, std, n)
        for name, s in zip(names, streams, strict=True)
    }


def teach_arm_set(
    arm: Any,
    config: ArmTeachingConfig | None = None,
    seed: int = 0,
    *,
    layout: tuple[TargetSelection, PlateFrame] | None = None,
) -> ArmTeachingResult:
    """The paper's kind of demonstration set for ``arm``: the layout, then one movement per target.

    Parameters
    ----------
    arm
        Any arm of the protocol (see the module docstring).
    config
        The layout and the teacher (default :class:`ArmTeachingConfig`).
    seed
        Seeds every draw; target ``i`` of the layout has its own stream.
    layout
        A layout from :func:`arm_target_layout` for this arm and ``config``
        to reuse (it does not depend on the seed; computing it takes most of
        the time).

    Returns
    -------
    ArmTeachingResult
        The demonstrations (joint names = the arm's, ``config.rate_hz``,
        endpoint = forward kinematics of the final recorded posture; metadata:
        ``target_m``, ``label``, ``plate_distance_m``, ``target_index``,
        ``seed``, the draws and ``teacher`` = the settings), the selection
        (dropped targets with their reasons) and the plate's placement.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise RobotError(f"seed must be an integer, got {seed!r}")
    config = config or ArmTeachingConfig()
    selection, frame = arm_target_layout(arm, config) if layout is None else layout
    targets = selection.layout
    kept = selection.kept_index
    streams = np.random.SeedSequence(int(seed)).spawn(len(targets))
    n = int(arm.n_joints)
    habits = _habits(int(seed), targets.labels, n, config.plate_habit_rad)
    settings = config.to_dict()
    meta = [
        {
            "label": targets.labels[i],
            "plate_distance_m": None
            if np.isnan(targets.plate_distance_m[i])
            else float(targets.plate_distance_m[i]),
            "target_index": int(i),
            "seed": int(seed),
            "teacher": settings,
        }
        for i in kept
    ]
    demos, reasons = demonstrate_arm(
        arm,
        targets.positions_m[kept],
        [np.random.default_rng(streams[i]) for i in kept],
        config,
        habit_rad=np.array([habits[targets.labels[i]] for i in kept]).reshape(-1, n),
        metadata=meta,
    )
    failed = tuple((int(kept[j]), r) for j, r in enumerate(reasons) if r is not None)
    good = tuple(d for d in demos if d is not None)
    if failed:
        keep = selection.kept.copy()
        rs = list(selection.reasons)
        for i, r in failed:
            keep[i] = False
            rs[i] = r
        selection = TargetSelection(
            targets, keep, tuple(rs), selection.head_rad, selection.posture_rad
        )
    return ArmTeachingResult(
        good,
        selection,
        int(seed),
        config,
        frame,
        str(getattr(arm, "name", "")),
        failed,  # type: ignore[arg-type]
    )


def heldout_arm_demonstrations(
    arm: Any,
    result: ArmTeachingResult,
    n: int,
    *,
    seed: int = 1,
    exclude_m: Any | None = None,
    min_distance_m: float = 0.01,
) -> tuple[list[Demonstration], dict[str, Any]]:
    """New demonstrations at ``n`` random points of the layout's region, by the same teacher.

    Candidates are drawn uniformly in the box the plate placements span (the
    grid's extent sideways and in height, the placements' depth), in the
    plate's frame; those within ``min_distance_m`` of ``exclude_m`` (the
    training queries) or not reachable with margin are rejected and counted.
    The kept targets are demonstrated by :func:`demonstrate_arm` with
    ``result.config`` and streams of ``seed`` (use a seed different from the
    teaching seed), with one fresh habit draw for the whole held-out session.

    Returns
    -------
    (demonstrations, counts) -- counts: ``candidates``, ``near_training``,
    ``unreachable``, ``kept``, ``demonstrated``, ``source``.

    Raises
    ------
    RobotError
        Fewer than ``n`` acceptable targets after 20 rounds.
    """
    config = result.config
    if not isinstance(config, ArmTeachingConfig) or result.plate is None:
        raise RobotError("held-out targets need a teach_arm_set result (its plate and config)")
    frame = result.plate
    half_w = 0.5 * (config.plate_columns - 1) * config.grid_spacing_m
    half_h = 0.5 * (config.plate_rows - 1) * config.grid_spacing_m
    d_lo, d_hi = min(frame.distances_m), max(frame.distances_m)
    height = float(frame.center_m[2])
    rng = np.random.default_rng([int(seed), 4242])
    ex = None if exclude_m is None else np.asarray(exclude_m, dtype=float).reshape(-1, 3)
    counts = {"candidates": 0, "near_training": 0, "unreachable": 0}
    pool: list[np.ndarray] = []
    have = 0
    cloud = sample_workspace(arm, config.workspace_samples, config.workspace_seed)
    for _ in range(20):
        if have >= n:
            break
        m = max(2 * (n - have), 16)
        u = rng.uniform(0.0, 1.0, (m, 3))
        cand = (
            (d_lo + (d_hi - d_lo) * u[:, :1]) * frame.normal
            + ((2 * u[:, 1:2] - 1) * half_w) * frame.lateral
            + (height + (2 * u[:, 2:3] - 1) * half_h) * np.array([0.0, 0.0, 1.0])
        )
        counts["candidates"] += m
        if ex is not None and len(ex):
            d = np.min(np.linalg.norm(cand[:, None, :] - ex[None, :, :], axis=-1), axis=1)
            counts["near_training"] += int(np.sum(d < min_distance_m))
            cand = cand[d >= min_distance_m]
        _, margin = reach_with_margin(arm, cand, config, cloud=cloud)
        counts["unreachable"] += int(np.sum(~margin))
        pool.append(cand[margin])
        have += int(np.sum(margin))
    targets = np.concatenate(pool)[:n] if pool else np.zeros((0, 3))
    if len(targets) < n:
        raise RobotError(
            f"found only {len(targets)} of {n} reachable held-out targets in the layout region"
        )
    streams = np.random.SeedSequence([int(seed), 7919]).spawn(len(targets))
    habit = np.random.default_rng([int(seed), 31337]).normal(
        0.0, config.plate_habit_rad, int(arm.n_joints)
    )
    demos, _ = demonstrate_arm(
        arm,
        targets,
        [np.random.default_rng(s) for s in streams],
        config,
        habit_rad=habit[None, :],
        metadata=[{"source": "evaluation held-out", "heldout_index": i} for i in range(n)],
    )
    good = [d for d in demos if d is not None]
    info = {
        **counts,
        "kept": len(targets),
        "demonstrated": len(good),
        "source": "gpdmp.teach.arm demonstrations at random points of the layout region "
        "reachable with margin, >= 1 cm from every training query",
    }
    return good, info


def heldout_teacher(
    arm: Any,
    config: ArmTeachingConfig | None = None,
    *,
    result: ArmTeachingResult | None = None,
) -> Any:
    """A held-out teacher for :func:`gpdmp.apps.evaluation.evaluate_skill` (``heldout_teacher=``).

    Returns a callable ``(n, seed, exclude_m) -> (demonstrations, counts)``
    that demonstrates ``n`` random targets of ``arm``'s layout region
    (:func:`heldout_arm_demonstrations`). ``result`` (a :func:`teach_arm_set`
    result) gives the layout and the teacher; without it the layout is
    computed once from ``config`` (default :class:`ArmTeachingConfig`) on the
    first call.
    """
    cache: dict[str, ArmTeachingResult] = {}
    if result is not None:
        cache["result"] = result

    def teach(n: int, seed: int, exclude_m: Any) -> tuple[list[Demonstration], dict[str, Any]]:
        if "result" not in cache:
            cfg = config or ArmTeachingConfig()
            selection, frame = arm_target_layout(arm, cfg)
            cache["result"] = ArmTeachingResult(
                (),
                selection,
                0,
                cfg,
                frame,
                str(getattr(arm, "name", "")),  # type: ignore[arg-type]
            )
        return heldout_arm_demonstrations(
            arm, cache["result"], int(n), seed=int(seed), exclude_m=exclude_m
        )

    return teach
