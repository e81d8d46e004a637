"""The scene's geometry for the viewer: the arm's links, the goal's deviation ellipsoid, the goals."""

from __future__ import annotations

from typing import Any

import numpy as np

from gpdmp.errors import VizError


def arm_points(kinematics: Any, q_rad: Any) -> np.ndarray:
    """Joint/link positions of the arm from its base to the hand, metres, (..., P, 3).

    Parameters
    ----------
    kinematics
        :class:`gpdmp.robot.hoap3.HOAP3` or :class:`gpdmp.robot.arm.HOAP3Arm` (the base
        origin, the origins of the DH frames of :meth:`~gpdmp.robot.hoap3.HOAP3.link_frames`
        and the hand: P = 8), a :class:`gpdmp.robot.arm.MujocoArm` (the bodies on the
        chain and the tip), or any :class:`gpdmp.robot.arm.ArmModel` (base origin and
        tip: P = 2).
    q_rad
        Arm joints (..., n), radians.

    Raises
    ------
    RobotError
        ``q_rad`` of the wrong shape or not finite (the kinematics' check).
    """
    robot = getattr(kinematics, "robot", kinematics)
    if hasattr(robot, "link_frames") and hasattr(robot, "forward_kinematics"):
        q = robot.check_joints(q_rad)
        frames = robot.link_frames(q)
        origin = np.zeros((*q.shape[:-1], 1, 3))
        hand = robot.forward_kinematics(q)[..., None, :]
        return np.concatenate([origin, frames[..., :3, 3], hand], axis=-2)
    chain = _mujoco_chain(kinematics, q_rad)
    if chain is not None:
        return chain
    q = kinematics.check_joints(q_rad)
    tip = np.asarray(kinematics.forward_kinematics(q), dtype=float)[..., None, :]
    return np.concatenate([np.zeros_like(tip), tip], axis=-2)


def _mujoco_chain(kinematics: Any, q_rad: Any) -> np.ndarray | None:
    """Body origins along a :class:`MujocoArm`'s chain and its tip, or None for other arms."""
    try:
        from gpdmp.robot.mujoco_arm import MujocoArm
    except ImportError:  # pragma: no cover - mujoco is a core dependency
        return None
    if not isinstance(kinematics, MujocoArm):
        return None
    import mujoco

    q = kinematics.check_joints(q_rad)
    flat = q.reshape(-1, kinematics.n_joints)
    model = kinematics.model
    data = mujoco.MjData(model)
    data.qpos[:] = kinematics._reference_qpos()
    chain = list(kinematics._chain)
    out = np.empty((len(flat), len(chain) + 1, 3))
    for i, row in enumerate(flat):
        data.qpos[kinematics._qadr] = row
        mujoco.mj_kinematics(model, data)
        out[i, :-1] = data.xpos[chain]
        out[i, -1] = (
            data.site_xpos[kinematics._tip_id]
            if kinematics.tip_kind == "site"
            else data.xpos[kinematics._tip_id]
        )
    return out.reshape(*q.shape[:-1], len(chain) + 1, 3)


def goal_ellipsoid(
    kinematics: Any, goal_rad: Any, goal_std_rad: Any, *, n_sigma: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hand's deviation at a predicted goal: centre, half-axes and axes.

    The goal angles' deviations (independent, as the GP predicts each joint
    alone) are propagated through the positional Jacobian ``J`` at the goal:
    the hand covariance is ``C = J diag(std^2) J^T`` (m^2).

    Parameters
    ----------
    kinematics
        The arm (``forward_kinematics_and_jacobian``, or ``forward_kinematics``
        and ``jacobian``).
    goal_rad
        The predicted goal (n,), radians.
    goal_std_rad
        Its standard deviations (n,), radians (:attr:`gpdmp.learning.skill.SkillQuery.goal_std_rad`).
    n_sigma
        Scale of the half-axes (1: one standard deviation).

    Returns
    -------
    centre_m
        The hand at the goal (3,), metres.
    half_axes_m
        ``n_sigma`` times the square roots of C's eigenvalues (3,), metres, largest first.
    axes
        (3, 3) rotation whose columns are the matching eigenvectors (det +1).

    Raises
    ------
    VizError
        Shapes that do not match the arm, non-finite or negative deviations,
        a bad ``n_sigma``.
    """
    goal = np.asarray(goal_rad, dtype=float)
    std = np.asarray(goal_std_rad, dtype=float)
    if goal.ndim != 1 or std.shape != goal.shape:
        raise VizError(
            f"goal_rad and goal_std_rad must be two (n,) arrays, got {goal.shape} and {std.shape}"
        )
    if not (np.all(np.isfinite(goal)) and np.all(np.isfinite(std)) and np.all(std >= 0)):
        raise VizError("goal_rad must be finite and goal_std_rad finite and >= 0")
    if not (np.isfinite(n_sigma) and n_sigma > 0):
        raise VizError(f"n_sigma must be positive, got {n_sigma}")
    if hasattr(kinematics, "forward_kinematics_and_jacobian"):
        centre, jac = kinematics.forward_kinematics_and_jacobian(goal)
    else:
        centre, jac = kinematics.forward_kinematics(goal), kinematics.jacobian(goal)
    jac = np.asarray(jac, dtype=float)
    if jac.shape != (3, goal.shape[0]):
        raise VizError(f"the goal has {goal.shape[0]} joints but the arm's Jacobian is {jac.shape}")
    cov = (jac * std**2) @ jac.T
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    order = np.argsort(w)[::-1]
    w, v = np.clip(w[order], 0.0, None), v[:, order]
    if np.linalg.det(v) < 0:
        v[:, 2] = -v[:, 2]
    return np.asarray(centre, dtype=float), n_sigma * np.sqrt(w), v


def _quaternion_xyzw(rotation: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rotation).as_quat()


def goal_answers(log: Any, skill: Any, **query_options: Any) -> list[tuple[float, Any]]:
    """The skill's answers for the log's goals: ``[(time_s, SkillQuery), ...]``.

    One per goal change: each tick where the log's ``goal_target_m`` (the target
    whose query gave the current goal) takes a new finite value. The skill is
    queried again: ``skill.query(target, extrapolate=True, **query_options)`` (the
    controller already accepted these targets; a skill whose ``query`` takes no
    ``extrapolate`` is called without it). Pass the result as ``skill_answer`` to
    :func:`log_reach`.
    """
    options = {"extrapolate": True, **query_options}

    def ask(target: np.ndarray) -> Any:
        try:
            return skill.query(target, **options)
        except TypeError:
            if query_options:
                raise
            return skill.query(target)

    targets = np.asarray(log.goal_target_m, dtype=float)
    times = np.asarray(log.time_s, dtype=float)
    out: list[tuple[float, Any]] = []
    last: np.ndarray | None = None
    for k in range(len(targets)):
        t = targets[k]
        if not np.all(np.isfinite(t)) or (last is not None and np.array_equal(t, last)):
            continue
        last = t
        out.append((float(times[k]), ask(t)))
    return out
