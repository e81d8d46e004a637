"""Inverse kinematics by damped least squares (Levenberg-Marquardt) with joint limits.

Position only (:func:`solve_position_ik`, :func:`solve_ik`) and position with
orientation (:func:`solve_pose_ik`: a full rotation, a top grasp's yaw, or an
approach direction).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gpdmp.core.rotation import RotationError, check_rotation, top_grasp
from gpdmp.core.rotation import log as so3_log
from gpdmp.errors import RobotError
from gpdmp.robot.common import as_targets

# a descent that gains less than this over this many iterations has stalled
_STALL_WINDOW = 20
_STALL_PROGRESS_M = 1e-7

FkJac = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class IKSettings:
    """Settings of :func:`solve_position_ik`.

    Attributes
    ----------
    tol_m
        A solution puts the tip within this distance of the target, metres.
    max_iterations
        Iterations per start.
    restarts
        Random starts (uniform inside the limits) tried after ``q0`` fails.
    solutions
        Stop the random restarts once this many have converged.
    damping_m
        Initial damping of the least-squares step, metres (adapted per step).
    max_step_rad
        Largest change of one joint in one step (radians, metres for slides).
    seed
        Seed of the random starts (the solver is deterministic).
    """

    tol_m: float = 1e-5
    max_iterations: int = 200
    restarts: int = 20
    solutions: int = 3
    damping_m: float = 1e-2
    max_step_rad: float = 0.5
    seed: int = 0


def _descend(
    fk_jac: FkJac, target: np.ndarray, q: np.ndarray, limits: np.ndarray, s: IKSettings
) -> tuple[np.ndarray, float]:
    """One Levenberg-Marquardt descent from ``q``; return the last posture and its miss (m).

    The step is ``dq = Jf^T (Jf Jf^T + lambda^2 I)^-1 e`` over the joints not pressed
    against a limit (a joint at a limit whose unconstrained step points outwards is
    frozen for that step), clipped to ``max_step_rad`` and into the limits. A step that
    does not reduce the miss is rejected and the damping quadrupled; an accepted one
    halves it. The descent ends at the tolerance, after ``max_iterations``, or when
    20 iterations gain less than 0.1 micrometre.
    """
    lo, hi = limits[:, 0], limits[:, 1]
    pos, jac = fk_jac(q)
    err = target - pos
    miss = float(np.linalg.norm(err))
    lam = s.damping_m
    eye3 = np.eye(3)
    checkpoint = miss
    for it in range(1, s.max_iterations + 1):
        if miss < s.tol_m:
            break
        if it % _STALL_WINDOW == 0:
            if checkpoint - miss < _STALL_PROGRESS_M:
                break  # a local minimum of the miss (e.g. an unreachable target)
            checkpoint = miss
        grad = jac.T @ err
        free = ~(((q <= lo + 1e-12) & (grad < 0)) | ((q >= hi - 1e-12) & (grad > 0)))
        if not free.any():
            break
        jf = jac * free  # frozen joints get zero columns
        try:
            dq = jf.T @ np.linalg.solve(jf @ jf.T + lam**2 * eye3, err)
        except np.linalg.LinAlgError:  # rank-deficient and hardly damped: damp more
            lam *= 4.0
            continue
        biggest = float(np.max(np.abs(dq)))
        if biggest > s.max_step_rad:
            dq *= s.max_step_rad / biggest
        q_new = np.clip(q + dq, lo, hi)
        pos_new, jac_new = fk_jac(q_new)
        err_new = target - pos_new
        miss_new = float(np.linalg.norm(err_new))
        if miss_new < miss:
            q, jac, err, miss = q_new, jac_new, err_new, miss_new
            lam = max(lam * 0.5, 1e-7)
        else:
            lam *= 4.0
            if lam > 1e3:
                break
    return q, miss


def solve_position_ik(
    fk_jac: FkJac,
    target: np.ndarray,
    q0: np.ndarray,
    limits: np.ndarray,
    settings: IKSettings,
) -> tuple[np.ndarray | None, float]:
    """Joint values within ``limits`` that put the tip at ``target``, nearest ``q0``.

    ``q0`` (clipped into the limits) is tried first; its solution, when it converges,
    is returned (it is the one reached continuously from ``q0``). Otherwise up to
    ``settings.restarts`` random starts are tried, stopping after
    ``settings.solutions`` converged ones, and the converged posture nearest ``q0``
    (Euclidean distance in joint space) is returned.

    Returns
    -------
    q : numpy.ndarray or None
        The solution (n,), or None when no start converged.
    miss_m : float
        The solution's miss, or the smallest miss of all starts when none converged.
    """
    lo, hi = limits[:, 0], limits[:, 1]
    q, miss = _descend(fk_jac, target, np.clip(q0, lo, hi), limits, settings)
    if miss < settings.tol_m:
        return q, miss
    best_miss = miss
    found: list[np.ndarray] = []
    rng = np.random.default_rng(settings.seed)
    for _ in range(settings.restarts):
        q, miss = _descend(fk_jac, target, rng.uniform(lo, hi), limits, settings)
        best_miss = min(best_miss, miss)
        if miss < settings.tol_m:
            found.append(q)
            if len(found) >= settings.solutions:
                break
    if not found:
        return None, best_miss
    distances = [float(np.linalg.norm(f - q0)) for f in found]
    q = found[int(np.argmin(distances))]
    return q, float(np.linalg.norm(target - fk_jac(q)[0]))


def solve_ik(
    arm: Any,
    fk_jac: FkJac,
    target_m: object,
    q0: object,
    tol_m: float,
    settings: IKSettings | None,
) -> np.ndarray:
    """The ``inverse_kinematics`` of an arm: validation, batching, the error.

    ``arm`` gives ``name``, ``n_joints``, ``joint_limits_rad`` and ``check_joints``;
    ``fk_jac(q)`` the tip position (3,) and Jacobian (3, n) of one posture (n,).
    Targets (..., 3) are solved one after the other; ``q0`` (n,) or (..., n).
    """
    target = as_targets(target_m)
    if not (math.isfinite(tol_m) and tol_m > 0):
        raise RobotError(f"tol_m must be positive, got {tol_m}")
    s = replace(settings or IKSettings(), tol_m=float(tol_m))
    n = arm.n_joints
    lead = target.shape[:-1]
    starts = np.broadcast_to(arm.check_joints(q0), (*lead, n)).reshape(-1, n)
    out = np.empty((len(starts), n))
    for i, (t, start) in enumerate(zip(target.reshape(-1, 3), starts, strict=True)):
        q, miss = solve_position_ik(fk_jac, t, np.array(start), arm.joint_limits_rad, s)
        if q is None:
            raise RobotError(
                f"target {np.round(t, 4).tolist()} m out of reach of {arm.name}: inverse "
                f"kinematics misses by {miss * 1000:.2f} mm at best within the joint limits "
                f"({s.restarts + 1} starts)"
            )
        out[i] = q
    return out.reshape(*lead, n)


# ----------------------------------------------------------------------------- pose IK
#: Orientation modes of :func:`solve_pose_ik`.
POSE_MODES = ("full", "axis")


@dataclass(frozen=True)
class PoseIKSettings:
    """Settings of :func:`solve_pose_ik` (position and orientation).

    Attributes
    ----------
    tol_m
        A solution puts the tip within this distance of the target, metres.
    tol_rad
        ... and its orientation within this angle of the target's, radians.
    orientation_weight_m
        Metres per radian: the orientation error is weighed as ``weight x angle``
        against the position error in the least-squares step (0.1: 1 deg counts
        like 1.7 mm, about a hand's length times the angle).
    max_iterations, restarts, solutions, damping, max_step_rad, seed
        As in :class:`IKSettings` (damping in metres of the weighted residual).
    """

    tol_m: float = 1e-6
    tol_rad: float = 1e-5
    orientation_weight_m: float = 0.1
    max_iterations: int = 300
    restarts: int = 30
    solutions: int = 3
    damping: float = 1e-2
    max_step_rad: float = 0.4
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("tol_m", "tol_rad", "orientation_weight_m", "damping", "max_step_rad"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (
                isinstance(v, int | float) and math.isfinite(v) and v > 0
            ):
                raise RobotError(f"PoseIKSettings.{name} must be positive and finite, got {v!r}")
        for name in ("max_iterations", "solutions"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise RobotError(f"PoseIKSettings.{name} must be an integer >= 1, got {v!r}")
        v = self.restarts
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise RobotError(f"PoseIKSettings.restarts must be an integer >= 0, got {v!r}")


def _pose_residual(
    pose: np.ndarray, jac6: np.ndarray, target: np.ndarray, goal: np.ndarray, mode: str, w: float
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Weighted residual (6,) and Jacobian (6, n), position miss (m) and angle miss (rad).

    ``full``: the rotation error is ``log(R_goal R^T)`` (world frame, like the
    Jacobian's angular rows). ``axis``: only the tool z axis must point along
    ``goal`` (3,); the error is the rotation taking z onto it, and the angular
    rows lose their component about z (the free spin).
    """
    pos, R = pose[:3, 3], pose[:3, :3]
    e_pos = target - pos
    if mode == "full":
        e_rot = so3_log(goal @ R.T)
        ang = jac6[3:]
    else:
        z = R[:, 2]
        c = np.cross(z, goal)
        s = float(np.linalg.norm(c))
        angle = math.atan2(s, float(z @ goal))
        if s > 1e-12:
            e_rot = c / s * angle
        elif angle > 1.0:  # opposite: any axis perpendicular to z
            perp = np.cross(z, [1.0, 0.0, 0.0])
            if np.linalg.norm(perp) < 1e-6:
                perp = np.cross(z, [0.0, 1.0, 0.0])
            e_rot = perp / np.linalg.norm(perp) * angle
        else:
            e_rot = np.zeros(3)
        ang = jac6[3:] - np.outer(z, z @ jac6[3:])
    res = np.concatenate([e_pos, w * e_rot])
    jac = np.concatenate([jac6[:3], w * ang])
    return res, jac, float(np.linalg.norm(e_pos)), float(np.linalg.norm(e_rot))


def _descend_pose(
    arm: Any,
    target: np.ndarray,
    goal: np.ndarray,
    mode: str,
    q: np.ndarray,
    limits: np.ndarray,
    s: PoseIKSettings,
) -> tuple[np.ndarray, float, float]:
    """One Levenberg-Marquardt descent on the weighted 6-D residual; (posture, miss m, miss rad)."""
    lo, hi = limits[:, 0], limits[:, 1]
    w = s.orientation_weight_m

    def evaluate(qq: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        pose = np.asarray(arm.tip_pose(qq), dtype=float)
        jac6 = np.asarray(arm.jacobian_6d(qq), dtype=float)
        return _pose_residual(pose, jac6, target, goal, mode, w)

    res, jac, m_pos, m_rot = evaluate(q)
    cost = float(res @ res)
    lam = s.damping
    eye6 = np.eye(6)
    checkpoint = cost
    for it in range(1, s.max_iterations + 1):
        if m_pos < s.tol_m and m_rot < s.tol_rad:
            break
        if it % _STALL_WINDOW == 0:
            if checkpoint - cost < 1e-16:
                break
            checkpoint = cost
        grad = jac.T @ res
        free = ~(((q <= lo + 1e-12) & (grad < 0)) | ((q >= hi - 1e-12) & (grad > 0)))
        if not free.any():
            break
        jf = jac * free
        try:
            dq = jf.T @ np.linalg.solve(jf @ jf.T + lam**2 * eye6, res)
        except np.linalg.LinAlgError:
            lam *= 4.0
            continue
        biggest = float(np.max(np.abs(dq)))
        if biggest > s.max_step_rad:
            dq *= s.max_step_rad / biggest
        q_new = np.clip(q + dq, lo, hi)
        r_new, j_new, p_new, a_new = evaluate(q_new)
        c_new = float(r_new @ r_new)
        if c_new < cost:
            q, res, jac, m_pos, m_rot, cost = q_new, r_new, j_new, p_new, a_new, c_new
            lam = max(lam * 0.5, 1e-9)
        else:
            lam *= 4.0
            if lam > 1e3:
                break
    return q, m_pos, m_rot


def solve_pose_ik(
    arm: Any,
    target_m: object,
    rotation: object | None = None,
    *,
    yaw_rad: object | None = None,
    approach: object | None = None,
    q0: object | None = None,
    settings: PoseIKSettings | None = None,
) -> np.ndarray:
    """Joint values within the limits putting the tip at a position *and* orientation.

    Give exactly one orientation:

    * ``rotation`` (3, 3) (or (..., 3, 3)): the full tip frame (mode ``"full"``);
    * ``yaw_rad`` (or (...,)): a top grasp, the tool z axis straight down and the
      tool x axis at this yaw about the vertical (:func:`gpdmp.core.rotation.top_grasp`;
      a full rotation);
    * ``approach`` (3,) (or (..., 3)): only the direction of the tool z axis, the
      spin about it free (mode ``"axis"``).

    Damped least squares (Levenberg-Marquardt) on the 6-D residual
    ``(target - p, w log(R_goal R^T))`` with the geometric Jacobian
    (``arm.jacobian_6d``, angular rows weighed by ``w =
    settings.orientation_weight_m``), joints pressed against a limit frozen, from
    ``q0`` and then from seeded random starts; the converged solution nearest
    ``q0`` is returned. ``arm`` must give ``tip_pose(q)`` (4, 4) and
    ``jacobian_6d(q)`` (6, n) (:class:`gpdmp.robot.arm.OrientedArmModel`).

    Returns
    -------
    numpy.ndarray
        Joint values (..., n) within the limits.

    Raises
    ------
    RobotError
        An arm without orientation, bad input (not one orientation, a matrix that
        is not a rotation, NaN), or a pose no start reaches within
        ``settings.tol_m`` and ``settings.tol_rad``.
    """
    if not (hasattr(arm, "tip_pose") and hasattr(arm, "jacobian_6d")):
        raise RobotError(
            f"arm {getattr(arm, 'name', '?')!r} gives no tip orientation "
            "(tip_pose and jacobian_6d): orientation IK needs an OrientedArmModel"
        )
    given = [x is not None for x in (rotation, yaw_rad, approach)]
    if sum(given) != 1:
        raise RobotError("give exactly one of rotation, yaw_rad or approach")
    s = settings or PoseIKSettings()
    target = as_targets(target_m)
    lead = target.shape[:-1]
    mode, goals = _orientation_goals(lead, rotation, yaw_rad, approach)
    n = int(arm.n_joints)
    limits = np.asarray(arm.joint_limits_rad, dtype=float)
    start = arm.initial_posture_rad if q0 is None else q0
    starts = np.broadcast_to(arm.check_joints(start), (*lead, n)).reshape(-1, n)
    out = np.empty((len(starts), n))
    rng = np.random.default_rng(s.seed)
    for i, (t, g, q_start) in enumerate(zip(target.reshape(-1, 3), goals, starts, strict=True)):
        out[i] = _solve_one_pose(arm, t, g, mode, q_start, limits, s, rng)
    return out.reshape(*lead, n)


def _orientation_goals(
    lead: tuple[int, ...], rotation: object | None, yaw_rad: object | None, approach: object | None
) -> tuple[str, np.ndarray]:
    """The IK mode (``"full"`` or ``"axis"``) and one goal per target: (m, 3, 3) or (m, 3)."""
    try:
        if approach is not None:
            a = np.asarray(approach, dtype=float)
            if a.ndim == 0 or a.shape[-1] != 3 or not np.all(np.isfinite(a)):
                raise RobotError("approach must be finite direction(s) of shape (..., 3)")
            n_a = np.linalg.norm(a, axis=-1, keepdims=True)
            if np.any(n_a < 1e-9):
                raise RobotError("approach direction of zero length")
            return "axis", np.broadcast_to(a / n_a, (*lead, 3)).reshape(-1, 3)
        R = top_grasp(yaw_rad) if yaw_rad is not None else check_rotation(rotation)
        return "full", np.broadcast_to(R, (*lead, 3, 3)).reshape(-1, 3, 3)
    except RotationError as exc:
        raise RobotError(f"target orientation: {exc}") from None
    except ValueError as exc:  # broadcasting
        raise RobotError(f"target orientation does not match the targets: {exc}") from None


def _solve_one_pose(
    arm: Any,
    target: np.ndarray,
    goal: np.ndarray,
    mode: str,
    q_start: np.ndarray,
    limits: np.ndarray,
    s: PoseIKSettings,
    rng: np.random.Generator,
) -> np.ndarray:
    """One target's pose IK: from ``q_start``, then random starts; the solution nearest it."""
    lo, hi = limits[:, 0], limits[:, 1]
    q_start = np.clip(np.array(q_start), lo, hi)
    q, mp, mr = _descend_pose(arm, target, goal, mode, q_start, limits, s)
    best = (mp, mr)
    if mp < s.tol_m and mr < s.tol_rad:
        return q
    found: list[np.ndarray] = []
    for _ in range(s.restarts):
        q, mp, mr = _descend_pose(arm, target, goal, mode, rng.uniform(lo, hi), limits, s)
        if mp + s.orientation_weight_m * mr < best[0] + s.orientation_weight_m * best[1]:
            best = (mp, mr)
        if mp < s.tol_m and mr < s.tol_rad:
            found.append(q)
            if len(found) >= s.solutions:
                break
    if not found:
        raise RobotError(
            f"pose at {np.round(target, 4).tolist()} m out of reach of "
            f"{getattr(arm, 'name', 'the arm')}: inverse kinematics misses by "
            f"{best[0] * 1000:.2f} mm and {math.degrees(best[1]):.3f} deg at best "
            f"within the joint limits ({s.restarts + 1} starts)"
        )
    d = [float(np.linalg.norm(f - q_start)) for f in found]
    return found[int(np.argmin(d))]
