"""The arm teacher's postures: the arm's limits and comfort, the null space of the
positional Jacobian (the redundancy), solving for postures that put the hand (and its
orientation) on targets, the reachable workspace and the teacher's preferred postures."""

from __future__ import annotations

from typing import Any

import numpy as np

from gpdmp.core.rotation import (
    geodesic_distance,
)
from gpdmp.core.rotation import log as so3_log
from gpdmp.errors import RobotError
from gpdmp.teach.arm.config import ArmTeachingConfig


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
