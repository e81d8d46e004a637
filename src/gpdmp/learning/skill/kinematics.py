"""What a skill asks of a kinematic model: goal refinement and the hand's answer.

The opt-in refinement (beyond the paper) moves the GP's goal so that its forward
kinematics hits the target: minimal-norm Gauss-Newton steps for a position
(:func:`refine_goals`), or the model's own pose IK for a skill with an orientation
context (:func:`pose_refine`). :func:`hand_answer` gives the tool's yaw, rotation
and the hand covariance at a predicted goal.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from gpdmp.core import rotation as rot
from gpdmp.core.uncertainty import hand_covariance
from gpdmp.errors import GpdmpError, RobotError, SkillError

#: Gauss-Newton steps of the kinematic refinement (:meth:`Skill.query` with
#: ``refine=True``).
DEFAULT_REFINE_STEPS = 2
_REFINE_DAMPING2 = 1e-6  # (1 mm)^2: damping of the refinement's least-squares step
#: Largest refinement step (norm over the joints), rad: a GP goal is hundredths of a
#: radian off; a larger step means an unreachable target.
_REFINE_MAX_STEP_RAD = 0.25


class Kinematics(Protocol):
    """What :func:`reach_error` needs of a robot model (e.g. :class:`gpdmp.robot.hoap3.HOAP3`)."""

    def forward_kinematics(self, q: Any) -> np.ndarray:
        """Hand positions (..., 3) in metres for joint angles (..., D) in radians."""
        ...


class RefiningKinematics(Kinematics, Protocol):
    """What the kinematic refinement needs (e.g. :class:`gpdmp.robot.hoap3.HOAP3`).

    ``clip_to_limits(q)``, if the object has it, keeps refined goals in the joint ranges;
    ``forward_kinematics_and_jacobian(q)``, if it has it, is used for single queries
    (one call instead of two: the refinement runs in the control loop).
    """

    def jacobian(self, q: Any) -> np.ndarray:
        """Positional Jacobians (..., 3, D), metres per radian, for joint angles (..., D)."""
        ...


def refine_goals(
    kinematics: RefiningKinematics,
    goals: Any,
    targets: Any,
    steps: int = DEFAULT_REFINE_STEPS,
) -> np.ndarray:
    """Move goal angles so that their forward kinematics hits the targets (minimal change).

    ``steps`` Gauss-Newton steps ``g <- g + J^T (J J^T + lambda^2 I)^-1 (t - FK(g))``
    (``lambda`` = 1 mm): the minimal-norm correction, so the redundant degree of
    freedom the GP predicted (the elbow swivel) is kept. The result is clipped
    into the joint ranges when the kinematics has ``clip_to_limits``.

    Parameters
    ----------
    kinematics
        Anything with ``forward_kinematics(q)`` and ``jacobian(q)``.
    goals
        Joint angles (..., D), rad.
    targets
        Hand positions (..., 3), metres.
    steps
        Number of Gauss-Newton steps.

    Returns
    -------
    Refined joint angles (..., D), rad.
    """
    g = np.array(goals, dtype=float)
    t = np.asarray(targets, dtype=float)
    clip = getattr(kinematics, "clip_to_limits", None)
    both = getattr(kinematics, "forward_kinematics_and_jacobian", None)
    if g.ndim == 1 and both is not None:
        return _refine_one(both, clip, g, t, int(steps))
    eye3 = np.eye(3)
    best_g, best_err = g, np.full(g.shape[:-1], np.inf)
    active = np.ones(g.shape[:-1], dtype=bool)
    for _ in range(int(steps)):
        hand = np.asarray(kinematics.forward_kinematics(g), dtype=float)
        err = np.linalg.norm(t - hand, axis=-1)
        worse = err > best_err  # that step did not help (an unreachable target): undo it
        g = np.where(worse[..., None], best_g, g)
        active = active & ~worse
        if not np.any(active):
            break
        best_g = np.where(active[..., None], g, best_g)
        best_err = np.where(active, err, best_err)
        jac = np.asarray(kinematics.jacobian(g), dtype=float)
        jt = np.swapaxes(jac, -1, -2)
        a = jac @ jt + _REFINE_DAMPING2 * eye3
        step = (jt @ np.linalg.solve(a, (t - hand)[..., None]))[..., 0]
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        step = step * np.minimum(1.0, _REFINE_MAX_STEP_RAD / np.maximum(size, 1e-300))
        g = g + np.where(active[..., None], step, 0.0)
        if clip is not None:
            g = np.asarray(clip(g), dtype=float)
    if np.any(active):  # the last step, checked
        err = np.linalg.norm(t - np.asarray(kinematics.forward_kinematics(g), dtype=float), axis=-1)
        g = np.where((err > best_err)[..., None], best_g, g)
    return g


def _refine_one(both: Any, clip: Any, g: np.ndarray, t: np.ndarray, steps: int) -> np.ndarray:
    """:func:`refine_goals` for one posture: the 3 x 3 solve by hand (the control-loop path)."""
    prev_g, prev_err = g, math.inf
    doubt = False  # a limited or clipped step: check that it helped
    for _ in range(steps):
        hand, jac = both(g)
        e0, e1, e2 = (t - hand).tolist()
        err = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if err > prev_err:  # that step did not help (an unreachable target): undo it
            return prev_g
        prev_g, prev_err = g, err
        (a, b, c), (_, d, e), (_, _, f) = (jac @ jac.T).tolist()
        a += _REFINE_DAMPING2
        d += _REFINE_DAMPING2
        f += _REFINE_DAMPING2
        # symmetric 3 x 3 system A y = e by the adjugate
        c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
        det = a * c00 + b * c01 + c * c02
        c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
        y = (
            np.array(
                [
                    c00 * e0 + c01 * e1 + c02 * e2,
                    c01 * e0 + c11 * e1 + c12 * e2,
                    c02 * e0 + c12 * e1 + c22 * e2,
                ]
            )
            / det
        )
        step = y @ jac
        size = math.sqrt(float(step @ step))
        doubt = size > _REFINE_MAX_STEP_RAD
        if doubt:
            step = step * (_REFINE_MAX_STEP_RAD / size)
        g = g + step
        if clip is not None:
            clipped = np.asarray(clip(g), dtype=float)
            doubt = doubt or not np.array_equal(clipped, g)
            g = clipped
    if doubt and np.linalg.norm(t - both(g)[0]) > prev_err:
        return prev_g
    return g


def pose_refine(
    kinematics: Any,
    context: str,
    goals: np.ndarray,
    aims: np.ndarray,
    yaws: np.ndarray | None,
    rots: np.ndarray | None,
) -> np.ndarray:
    """Pose IK from each GP goal (n, D) to the wanted positions (n, 3) and orientations.

    ``context`` ``"pose"``: the wanted rotations ``rots`` (n, 3, 3); ``"position_yaw"``:
    the predicted tool frame turned about the vertical to the wanted yaws (n,). The
    kinematics brings its own solver, ``pose_inverse_kinematics(target_m, rotation,
    q0=...)`` (the arms of :mod:`gpdmp.robot.arm` have it).
    """
    solve = getattr(kinematics, "pose_inverse_kinematics", None)
    if solve is None:
        raise SkillError(
            "the pose refinement needs kinematics with pose_inverse_kinematics(target_m, "
            "rotation, q0=...) (an arm of gpdmp.robot.arm)"
        )
    out = np.empty_like(goals)
    for i, (g, p) in enumerate(zip(goals, aims, strict=True)):
        if context == "pose":
            want = rots[i]  # type: ignore[index]
        else:  # the predicted tool frame, turned about the vertical to the wanted yaw
            have = np.asarray(kinematics.tip_pose(g), dtype=float)[:3, :3]
            turn = float(rot.yaw_difference(yaws[i], rot.yaw_of(have)))  # type: ignore[index]
            want = rot.from_yaw(turn) @ have
        try:
            out[i] = solve(p, want, q0=g)
        except RobotError as exc:
            raise SkillError(f"the pose refinement failed: {exc}") from exc
    return out


def hand_answer(
    kinematics: Any, goal: np.ndarray, gstd: np.ndarray, scales: np.ndarray | None
) -> tuple[float | None, np.ndarray | None, np.ndarray | None, float | None]:
    """(tool yaw, quaternion, hand covariance, hand deviation) at a goal, by the kinematics.

    ``scales``: the per-direction calibration of the covariance (:meth:`Skill.calibrate_hand`).
    """
    if kinematics is None:
        return None, None, None, None
    yaw = quat = None
    if hasattr(kinematics, "tip_pose"):
        r = np.asarray(kinematics.tip_pose(goal), dtype=float)[:3, :3]
        yaw = float(rot.yaw_of(r))
        quat = np.asarray(rot.to_quaternion(r), dtype=float)
    try:
        cov = np.asarray(hand_covariance(kinematics, goal, gstd), dtype=float)
    except GpdmpError:
        return yaw, quat, None, None
    if scales is not None:
        cov = _scale_eigen(cov, scales)
    hstd = float(np.sqrt(max(float(np.linalg.eigvalsh(cov)[-1]), 0.0)))
    return yaw, quat, cov, hstd


def _scale_eigen(cov: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """``cov`` (..., 3, 3) with its eigenvalues (ascending) multiplied by ``scales`` (3,)."""
    w, v = np.linalg.eigh(cov)
    return np.einsum("...ij,...j,...kj->...ik", v, np.maximum(w, 0.0) * scales, v)
