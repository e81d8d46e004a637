"""The arm teacher's guided movements (:func:`demonstrate_arm`): the draws of each
movement, its hand path and timing, differential inverse kinematics along it with the
redundancy following the teacher's law, habit and variation, and the recording."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.core.dmp import minimum_jerk
from gpdmp.core.rotation import (
    canonical,
    to_quaternion,
    top_grasp,
    top_grasp_yaw,
)
from gpdmp.errors import RobotError
from gpdmp.learning.database import Demonstration
from gpdmp.teach.arm.config import NO_TOP_GRASP, NOT_REACHABLE, ArmTeachingConfig
from gpdmp.teach.arm.layout import _front
from gpdmp.teach.arm.postures import (
    _comfort,
    _fk_jac,
    _limits,
    _oriented,
    preferred_postures,
    solve_pose_postures,
    solve_postures,
)
from gpdmp.teach.hoap3 import (
    hand_path,
    movement_duration,
)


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
    targets = _checked_targets(targets_m, rngs, metadata)
    n_t = len(targets)
    if n_t == 0:
        return [], []
    n = int(arm.n_joints)
    lim = _limits(arm)
    if len(tuple(arm.joint_names)) != n:
        raise RobotError(f"arm has {n} joints but {len(tuple(arm.joint_names))} joint names")
    q0 = np.clip(np.asarray(arm.initial_posture_rad, dtype=float), lim[:, 0], lim[:, 1])
    p0 = np.asarray(arm.forward_kinematics(q0), dtype=float)
    habit = np.zeros((n_t, n)) if habit_rad is None else np.asarray(habit_rad, float)
    habit = np.broadcast_to(habit, (n_t, n))
    draws = _draw(rngs, p0, targets, n, config)
    ends = targets + draws.placement_error_m
    q_end, ok, reasons, yaws, rot_goal = _final_postures(arm, ends, rngs, draws, habit, config)
    plan = _Plan(lim, q0, p0, targets, ends, q_end, draws, habit, rot_goal, yaws)
    duration, vlim = _durations(arm, plan, config)
    out: list[Demonstration | None] = [None] * n_t
    idx = np.flatnonzero(ok)
    for _attempt in range(4):
        if not len(idx):
            break
        q_true, n_samples = _joint_paths(arm, plan, idx, duration, config)
        redo = []
        for j, i in enumerate(idx):
            q = q_true[j, : int(n_samples[j])]
            if vlim is not None:
                speed = np.max(np.abs(np.diff(q, axis=0)) * config.rate_hz / vlim)
                if speed > 1.0:
                    duration[i] *= 1.1 * speed
                    redo.append(i)
                    continue
            extra = None if metadata is None else metadata[i]
            out[i] = _demonstration(arm, plan, int(i), q, duration[i], config, rngs[i], extra)
        idx = np.array(redo, dtype=int)
    for i in idx:
        reasons[int(i)] = "too fast for the joint velocity limits"
    return out, reasons


def _durations(
    arm: Any, plan: _Plan, config: ArmTeachingConfig
) -> tuple[np.ndarray, np.ndarray | None]:
    """Each movement's duration (N,) s: Fitts-like, stretched by its draw, slowed where a
    joint would exceed ``speed_fraction`` of its velocity limit; and those limits (rad/s)."""
    travel = np.linalg.norm(plan.ends - plan.p0, axis=-1)
    duration = movement_duration(travel, config) * plan.draws.duration_factor  # type: ignore[arg-type]
    vmax = getattr(arm, "velocity_limits_rad_s", None)
    vlim = None if vmax is None else config.speed_fraction * np.asarray(vmax, dtype=float)
    if vlim is not None:
        # minimum jerk peaks at 1.875 x the mean speed (a little more with the warp)
        need = 1.875 * 1.15 * np.max(np.abs(plan.q_end - plan.q0) / vlim, axis=-1)
        duration = np.maximum(duration, need)
    return duration, vlim


def _checked_targets(
    targets_m: Any,
    rngs: Sequence[np.random.Generator],
    metadata: Sequence[dict[str, Any]] | None,
) -> np.ndarray:
    """The targets (N, 3) m, checked: finite, one generator and one metadata dict each."""
    targets = np.asarray(targets_m, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(targets)):
        raise RobotError("targets contain NaN or inf")
    n_t = len(targets)
    if len(rngs) != n_t:
        raise RobotError(f"need one random generator per target: {len(rngs)} for {n_t} targets")
    if metadata is not None and len(metadata) != n_t:
        raise RobotError(f"metadata must have one dict per target: {len(metadata)} for {n_t}")
    return targets


@dataclass(frozen=True, eq=False)
class _Plan:
    """What the movements of one call share: the limits, the start posture and hand, the
    targets and where each movement ends, its final posture, its draws and habit, and for
    a top grasp its yaw and hand orientation."""

    lim: np.ndarray
    q0: np.ndarray
    p0: np.ndarray
    targets: np.ndarray
    ends: np.ndarray
    q_end: np.ndarray
    draws: _Draws
    habit: np.ndarray
    rot_goal: np.ndarray | None
    yaws: np.ndarray | None


def _final_postures(
    arm: Any,
    ends: np.ndarray,
    rngs: Sequence[np.random.Generator],
    draws: _Draws,
    habit: np.ndarray,
    config: ArmTeachingConfig,
) -> tuple[np.ndarray, np.ndarray, list[str | None], np.ndarray | None, np.ndarray | None]:
    """Each movement's final posture: the law's, moved along the self-motion towards
    ``law + jitter + habit`` (for a top grasp with the hand's orientation held).

    Returns (final postures (N, n) rad, which are demonstrable, the reasons of the
    others, the grasp yaws (N,) rad and orientations (N, 3, 3); both None for a point
    grasp).
    """
    tol = 10 * config.reach_tolerance_m
    if config.grasp != "top":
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
        return q_end, ok, [None if o else NOT_REACHABLE for o in ok], None, None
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
    law, miss_law, ang_law = solve_pose_postures(arm, ends, rot_goal, comfort, comfort, **pose_opts)
    q_end, miss, ang = solve_pose_postures(
        arm, ends, rot_goal, law, law + draws.null_jitter_rad + habit, **pose_opts
    )
    tol_a = config.orientation_tolerance_rad
    ok = (miss < tol) & (miss_law < tol) & (ang < tol_a) & (ang_law < tol_a)
    return q_end, ok, [None if o else NO_TOP_GRASP for o in ok], yaws, rot_goal


def _joint_paths(
    arm: Any, plan: _Plan, idx: np.ndarray, duration: np.ndarray, config: ArmTeachingConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The joint paths (K, T, n) rad of the movements ``idx`` and their sample counts (K,).

    The hand follows :func:`gpdmp.teach.hoap3.hand_path`; differential inverse
    kinematics maps it to joints towards the joint-space interpolation of the start
    and the final posture; the last sample is settled onto the end point.
    """
    n_samples = np.maximum(np.rint(duration[idx] * config.rate_hz).astype(int) + 1, 3)
    t_len = int(n_samples.max())
    u = np.arange(t_len)[None, :] / (n_samples[:, None] - 1.0)
    warp = plan.draws.warp[idx]
    path = hand_path(plan.p0[None, :], plan.ends[idx], plan.draws.bulge_m[idx], u, warp)
    s = minimum_jerk(np.clip(u, 0.0, 1.0) ** warp[:, None])[..., None]
    q_ref = plan.q0[None, None, :] + (plan.q_end[idx] - plan.q0)[:, None, :] * s
    q_true = _track(arm, path, q_ref, plan.lim, config)
    if plan.rot_goal is not None:
        settled, _, _ = solve_pose_postures(
            arm,
            plan.ends[idx],
            plan.rot_goal[idx],
            q_true[:, -1],
            plan.q_end[idx],
            iterations=20,
            damping_m=config.ik_damping,
            orientation_weight_m=config.orientation_weight_m,
        )
    else:
        settled, _ = solve_postures(
            arm,
            plan.ends[idx],
            q_true[:, -1],
            plan.q_end[idx],
            iterations=20,
            damping_m=config.ik_damping,
        )
    q_true[:, -1] = settled
    return q_true, n_samples


def _demonstration(
    arm: Any,
    plan: _Plan,
    i: int,
    q: np.ndarray,
    duration_s: float,
    config: ArmTeachingConfig,
    rng: np.random.Generator,
    extra: dict[str, Any] | None,
) -> Demonstration:
    """Movement ``i``'s recorded demonstration: its joint path ``q`` (T, n) with encoder
    noise, its draws, habit and grasp in the metadata, then ``extra``."""
    demo = _record(arm, q, plan, i, duration_s, config, rng)
    meta = demo.metadata
    meta["null_space_jitter_rad"] = [float(c) for c in plan.draws.null_jitter_rad[i]]
    meta["habit_rad"] = [float(c) for c in plan.habit[i]]
    if plan.yaws is not None:
        meta.update(_grasp_metadata(arm, demo, float(plan.yaws[i])))
    if extra is not None:
        meta.update(extra)
    return Demonstration(
        demo.positions,
        rate_hz=config.rate_hz,
        joint_names=tuple(arm.joint_names),
        endpoint=demo.endpoint,
        metadata=meta,
    )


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
    plan: _Plan,
    i: int,
    duration: float,
    config: ArmTeachingConfig,
    rng: np.random.Generator,
) -> Demonstration:
    """What the encoders record of the joint path ``q`` (noise, quantization) and the draws."""
    lim, target, draws = plan.lim, plan.targets[i], plan.draws
    noisy = q + rng.normal(0.0, config.encoder_noise_rad, q.shape)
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
