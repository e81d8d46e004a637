"""The HOAP-3 teacher's arm postures: reaching a point within the joint ranges
(:func:`reach_postures`), and the elbow swivel (:func:`swivel_angle`, the teacher's
smooth law :func:`preferred_swivel`, :func:`swivel_postures`)."""

from __future__ import annotations

import numpy as np

from gpdmp.robot.hoap3 import HOAP3
from gpdmp.teach.hoap3.config import TeachingConfig

_IK_STARTS = (
    (0.35, -0.35, 0.0, -1.2),
    (1.3, -0.15, 0.0, -0.5),
    (0.0, -0.5, 0.5, -1.0),
    (0.8, -1.0, 0.8, -0.8),
    (0.5, -0.2, -0.8, -1.5),
    (0.2, -0.8, -0.5, -1.8),
    (-0.5, -0.3, 0.0, -1.5),
    (1.0, -1.4, 0.0, -0.6),
    (1.2, -0.6, -1.0, -1.0),
    (-0.2, -0.1, -1.2, -1.9),
    (0.6, -0.05, 1.2, -1.6),
    (1.5, -0.9, 1.0, -0.3),
)


def reach_postures(
    robot: HOAP3,
    points_m: np.ndarray,
    posture_rad: np.ndarray | None = None,
    tol_m: float = 5e-4,
    *,
    best_effort: bool = False,
) -> np.ndarray:
    """Joint angles within the ranges that put the hand at each point.

    Damped least squares (:meth:`HOAP3.inverse_kinematics`) from the preferred
    posture and from 12 fixed starting postures at once (batched), the
    redundancy pulled towards ``posture_rad`` (default the robot's natural
    posture). Of the starts that reach a point within ``tol_m``, the solution
    nearest the preferred posture wins. Deterministic.

    Parameters
    ----------
    robot
        The kinematic model.
    points_m
        (P, 3) hand positions, metres.
    posture_rad
        (4,) or (P, 4) preferred postures, radians.
    tol_m
        Position tolerance, metres.
    best_effort
        For a point no start reaches, return the posture that gets the hand
        nearest to it (what a teacher pushing the arm against its joint stops
        gets) instead of NaN.

    Returns
    -------
    numpy.ndarray
        (P, 4) joint angles in radians; NaN rows for unreachable points
        (unless ``best_effort``).
    """
    pts = np.atleast_2d(np.asarray(points_m, dtype=float))
    n = len(pts)
    pref = np.broadcast_to(
        np.asarray(robot.natural_posture_rad if posture_rad is None else posture_rad, dtype=float),
        (n, 4),
    )
    starts = np.concatenate(
        [pref[None], np.broadcast_to(np.asarray(_IK_STARTS)[:, None, :], (len(_IK_STARTS), n, 4))]
    )
    s = len(starts)
    q = robot.inverse_kinematics(
        np.broadcast_to(pts, (s, n, 3)),
        q_start=starts,
        posture_rad=np.broadcast_to(pref, (s, n, 4)),
        strict=False,
        max_iterations=120,
    )
    miss = np.linalg.norm(robot.forward_kinematics(q) - pts, axis=-1)  # (S, P)
    cost = np.where(miss < tol_m, np.sum((q - pref) ** 2, axis=-1), np.inf)
    best = np.argmin(cost, axis=0)
    cols = np.arange(n)
    out = q[best, cols].copy()
    unreached = ~np.isfinite(cost[best, cols])
    if best_effort:
        nearest = np.argmin(miss, axis=0)
        out[unreached] = q[nearest, cols][unreached]
    else:
        out[unreached] = np.nan
    return out


def swivel_angle(robot: HOAP3, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The elbow swivel angle of postures ``q`` (..., 4) and their hand positions.

    The elbow lies on a circle about the shoulder-hand axis ``a``; the swivel is
    its angle on that circle, measured about ``a`` (right-handed) from the
    downward direction projected on the circle's plane: 0 with the elbow
    straight below the axis. Undefined (arbitrary) for a hand straight above or
    below the shoulder, which the layout never asks for.

    Returns
    -------
    (swivel (...,) radians in (-pi, pi], hand (..., 3) metres)
    """
    f = robot.link_frames(q)
    shoulder = f[..., 2, :3, 3]
    elbow = f[..., 5, :3, 3]
    hand = f[..., -1, :3, 3] + f[..., -1, :3, :3] @ robot.hand_offset_m
    a = hand - shoulder
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    e = elbow - shoulder
    e = e - np.sum(e * a, axis=-1, keepdims=True) * a
    down = np.array([0.0, 0.0, -1.0])
    ref = down - (a @ down)[..., None] * a
    phi = np.arctan2(np.sum(np.cross(ref, e) * a, axis=-1), np.sum(ref * e, axis=-1))
    return phi, hand


def preferred_swivel(points_m: np.ndarray, config: TeachingConfig | None = None) -> np.ndarray:
    """The teacher's elbow swivel for each target (P, 3): a smooth (affine) law, radians.

    ``phi(p) = config.swivel_rad + config.swivel_gradient_rad_per_m . (p - config.swivel_reference_m)``.
    """
    config = config or TeachingConfig()
    pts = np.asarray(points_m, dtype=float)
    grad = np.asarray(config.swivel_gradient_rad_per_m, dtype=float)
    return config.swivel_rad + (pts - np.asarray(config.swivel_reference_m, dtype=float)) @ grad


def swivel_postures(
    robot: HOAP3,
    points_m: np.ndarray,
    swivel_rad: np.ndarray,
    *,
    iterations: int = 20,
    tol_m: float = 5e-4,
) -> np.ndarray:
    """Joint angles putting the hand at each point with the elbow at the given swivel.

    Four equations (hand position, swivel angle :func:`swivel_angle`) in the
    four joints, solved by Gauss-Newton with steps limited to 0.3 rad and
    clipped into the ranges, from the natural posture (batched, deterministic).
    The solution is a smooth function of the point and the swivel. Where the
    ranges do not allow that swivel (the edge of the reach), the hand position
    wins: damped least squares from there, the posture pulled towards it
    (:meth:`HOAP3.inverse_kinematics`), as a teacher pushing the arm against its
    stops gets it.

    Parameters
    ----------
    robot
        The kinematic model.
    points_m
        (P, 3) hand positions, metres.
    swivel_rad
        (P,) or scalar elbow swivel angles, radians.
    iterations
        Gauss-Newton iterations (15 converge to 1e-9 on the layout).
    tol_m
        Position tolerance after which the fallback is used, metres.

    Returns
    -------
    numpy.ndarray
        (P, 4) joint angles in radians.
    """
    pts = np.atleast_2d(np.asarray(points_m, dtype=float))
    n = len(pts)
    phi = np.broadcast_to(np.asarray(swivel_rad, dtype=float), (n,))
    lim = robot.joint_limits
    q = np.broadcast_to(np.asarray(robot.natural_posture_rad, dtype=float), (n, 4)).copy()
    eye4 = np.eye(4)
    eps = 1e-6
    for _ in range(iterations):
        ph, hand = swivel_angle(robot, q)
        dphi = (phi - ph + np.pi) % (2.0 * np.pi) - np.pi
        res = np.concatenate([pts - hand, dphi[:, None]], axis=-1)
        jac = robot.jacobian(q)
        dsw = np.stack(
            [
                ((swivel_angle(robot, q + eps * eye4[k])[0] - ph + np.pi) % (2 * np.pi) - np.pi)
                / eps
                for k in range(4)
            ],
            axis=-1,
        )
        a = np.concatenate([jac, dsw[:, None, :]], axis=-2)
        at = np.swapaxes(a, -1, -2)
        step = np.linalg.solve(at @ a + 1e-8 * eye4, at @ res[..., None])[..., 0]
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        step = step * np.minimum(1.0, 0.3 / np.maximum(size, 1e-12))
        q = np.clip(q + step, lim[:, 0], lim[:, 1])
    miss = np.linalg.norm(robot.forward_kinematics(q) - pts, axis=-1)
    bad = miss > tol_m
    if np.any(bad):
        q[bad] = robot.inverse_kinematics(
            pts[bad], q_start=q[bad], posture_rad=q[bad], strict=False, max_iterations=200
        )
    return q
