"""One guided movement each, as kinesthetic guiding records it: the draws of its
variability, the hand path, differential inverse kinematics along it, the recorded
joints with encoder noise and quantization (:func:`demonstrate_many`, :func:`demonstrate`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.core.dmp import minimum_jerk
from gpdmp.errors import RobotError
from gpdmp.learning.database import Demonstration
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.teach.hoap3.config import _MAX_SHORTFALL_M, TeachingConfig
from gpdmp.teach.hoap3.layout import _right_shoulder
from gpdmp.teach.hoap3.paths import (
    hand_path,
    minimum_jerk_via,
    movement_duration,
    plate_via_points,
    via_times,
)
from gpdmp.teach.hoap3.postures import preferred_swivel, swivel_postures


@dataclass(frozen=True)
class _Variation:
    """The random draws of one demonstration."""

    placement_error_m: np.ndarray  # (3,)
    bulge_m: np.ndarray  # (3,)
    duration_factor: float
    warp: float
    swivel_rad: float
    via_m: np.ndarray  # (m, 3): via points of a plate target's path; (0, 3) otherwise


def _draw(
    rng: np.random.Generator,
    start: np.ndarray,
    target: np.ndarray,
    config: TeachingConfig,
    shoulder: np.ndarray,
    plate_x: float = float("nan"),
) -> _Variation:
    err = rng.normal(0.0, config.placement_error_m, 3)
    end = target + err
    line = end - start
    travel = float(np.linalg.norm(line))
    direction = line / travel if travel > 0 else np.array([1.0, 0.0, 0.0])
    up = np.array([0.0, 0.0, 1.0]) - direction[2] * direction
    if np.linalg.norm(up) < 1e-6:  # a vertical movement bulges forwards
        up = np.array([1.0, 0.0, 0.0]) - direction[0] * direction
    up /= np.linalg.norm(up)
    side = np.cross(direction, up)
    jitter = rng.normal(0.0, config.curvature_jitter, 2)
    bulge = travel * (config.curvature * up + jitter[0] * up + jitter[1] * side)
    # the hand keeps clear of the shoulder: a path that would pass nearer than
    # path_clearance_m (where the elbow cannot fold enough) arcs outwards
    mid = 0.5 * (start + end) + bulge
    away = mid - shoulder
    away -= (away @ direction) * direction
    gap = config.path_clearance_m - float(np.linalg.norm(mid - shoulder))
    if gap > 0 and np.linalg.norm(away) > 1e-9:
        bulge = bulge + gap * away / np.linalg.norm(away)
    factor = float(np.exp(rng.normal(0.0, config.duration_jitter)))
    warp = float(np.exp(rng.normal(0.0, config.timing_warp_std)))
    swivel = float(rng.normal(0.0, config.swivel_jitter_rad))
    if np.isfinite(plate_x):
        vias = plate_via_points(start, end, plate_x, config, shoulder, jitter)
        bulge = np.zeros(3)
    else:
        vias = np.zeros((0, 3))
    return _Variation(err, bulge, factor, warp, swivel, vias)


def _track(
    robot: HOAP3,
    path: np.ndarray,
    q_ref: np.ndarray,
    config: TeachingConfig,
    progress: Callable[[float], None] | None = None,
) -> np.ndarray:
    """Differential IK: joint angles (N, T, 4) following ``path`` (N, T, 3).

    At every sample the hand error is corrected with damped least-squares steps
    from the previous sample's posture, and the redundant degree of freedom is
    set towards the reference posture ``q_ref`` (N, T, 4) in the null space.
    """
    lim = robot.joint_limits
    n, t_len, _ = path.shape
    q = np.empty((n, t_len, 4))
    cur = q_ref[:, 0].copy()
    eye3, eye4 = np.eye(3), np.eye(4)
    damp2 = config.ik_damping**2
    for k in range(t_len):
        for _ in range(config.ik_iterations):
            frames = robot.link_frames(cur)
            hand = frames[:, -1, :3, 3] + frames[:, -1, :3, :3] @ robot.hand_offset_m
            jac = np.stack(
                [np.cross(frames[:, j, :3, 2], hand - frames[:, j, :3, 3]) for j in range(2, 6)],
                axis=-1,
            )
            err = path[:, k] - hand
            jt = np.swapaxes(jac, -1, -2)
            pinv = jt @ np.linalg.inv(jac @ jt + damp2 * eye3)
            step = (pinv @ err[..., None])[..., 0]
            step += ((eye4 - pinv @ jac) @ (q_ref[:, k] - cur)[..., None])[..., 0]
            cur = np.clip(cur + step, lim[:, 0], lim[:, 1])
        q[:, k] = cur
        if progress is not None and (k % 10 == 9 or k == t_len - 1):
            progress((k + 1) / t_len)
    return q


def demonstrate_many(
    robot: HOAP3,
    targets_m: np.ndarray,
    rngs: list[np.random.Generator],
    config: TeachingConfig | None = None,
    *,
    metadata: list[dict[str, Any]] | None = None,
    progress: Callable[[float], None] | None = None,
    swivel_offset_rad: Any | None = None,
    plate_x_m: Any | None = None,
) -> list[Demonstration]:
    """Kinesthetic demonstrations to several targets at once (vectorized).

    Parameters
    ----------
    robot
        The kinematic model; every movement starts at ``robot.initial_posture_rad``.
    targets_m
        (N, 3) intended targets, metres, base frame.
    rngs
        One generator per target (its variability; see :func:`demonstrate`).
    config
        The teaching parameters.
    metadata
        Extra metadata per demonstration (merged into each one's metadata).
    progress
        Called with the fraction of the joint paths computed so far.
    swivel_offset_rad
        (N,) or scalar offset added to each demonstration's elbow swivel, radians:
        the teacher's drifting habit (:func:`teach_paper_set` draws one per plate
        placement, ``config.swivel_placement_drift_rad``). Default 0.
    plate_x_m
        (N,) or scalar: x of the upright plate's targets (the target's plane) for
        each target, NaN for a target with no plate (default: none). A plate
        target is approached from the robot's side through the via points of
        :func:`plate_via_points` (:func:`minimum_jerk_via`), so the hand never
        passes behind the plate's face; the others follow :func:`hand_path`.

    Returns
    -------
    list of Demonstration
        Recorded joint angles (T_i, 4) at ``config.rate_hz``, the endpoint from
        forward kinematics of the recorded final angles, metadata describing
        the draws (intended target, placement error, duration, ...).

    Raises
    ------
    RobotError
        If a target (with its placement error) cannot be reached within the
        joint ranges.
    """
    config = config or TeachingConfig()
    targets = _checked_targets(targets_m, rngs, metadata)
    n = len(targets)
    if n == 0:
        return []
    q0 = robot.clip_to_limits(np.asarray(robot.initial_posture_rad, dtype=float))
    p0 = robot.forward_kinematics(q0)
    shoulder = _right_shoulder(robot)
    plate_x = _per_target(plate_x_m, n, np.nan)
    if np.any(np.isinf(plate_x)):
        raise RobotError("plate_x_m contains inf (NaN means no plate)")
    draws = [
        _draw(g, p0, t, config, shoulder, float(x))
        for g, t, x in zip(rngs, targets, plate_x, strict=True)
    ]
    drift = _per_target(swivel_offset_rad, n, 0.0)
    if not np.all(np.isfinite(drift)):
        raise RobotError("swivel_offset_rad contains NaN or inf")
    ends, swivel, q_end = _end_postures(robot, targets, draws, drift, config)
    travel = np.linalg.norm(ends - p0, axis=-1)
    duration = movement_duration(travel, config) * np.array([d.duration_factor for d in draws])
    n_samples = np.maximum(np.rint(duration * config.rate_hz).astype(int) + 1, 3)
    u, path, times = _hand_paths(p0, ends, draws, n_samples)
    warp = np.array([d.warp for d in draws])
    s = minimum_jerk(np.clip(u, 0.0, 1.0) ** warp[:, None])[..., None]
    q_ref = q0[None, None, :] + (q_end - q0)[:, None, :] * s
    q_true = _track(robot, path, q_ref, config, progress)
    if config.smoothing_s > 0:
        q_true = _smoothed(robot, q_true, q_ref, n_samples, config)
    # the last samples: make sure the hand is settled on the end point
    q_true[:, -1] = robot.inverse_kinematics(
        ends, q_start=q_true[:, -1], posture_rad=q_end, strict=False, max_iterations=50
    )
    out: list[Demonstration] = []
    for i in range(n):
        q = q_true[i, : int(n_samples[i])].copy()
        q[-1] = q_true[i, -1]
        miss = float(np.linalg.norm(robot.forward_kinematics(q[-1]) - ends[i]))
        if miss > 10 * config.reach_tolerance_m:
            raise RobotError(
                f"guiding to {targets[i].round(4).tolist()} m failed: the hand ends "
                f"{miss * 1000:.1f} mm off"
            )
        recorded = _recorded(robot, q, rngs[i], config)
        meta = _draw_metadata(targets[i], draws[i], float(duration[i]), times[i], config)
        meta.update(swivel_rad=float(swivel[i]), swivel_jitter_rad=draws[i].swivel_rad)
        meta.update(swivel_drift_rad=float(drift[i]))
        meta["encoder_resolution_rad"] = config.encoder_resolution_rad
        if metadata is not None:
            meta.update(metadata[i])
        endpoint = robot.forward_kinematics(recorded[-1])
        out.append(Demonstration(recorded, rate_hz=config.rate_hz, joint_names=robot.joint_names,
                                 endpoint=endpoint, metadata=meta))  # fmt: skip
    return out


def _per_target(value: Any | None, n: int, default: float) -> np.ndarray:
    """A scalar or (n,) value as (n,) floats; ``default`` everywhere when None."""
    if value is None:
        return np.full(n, default)
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()


def _draw_metadata(
    target: np.ndarray,
    draw: _Variation,
    duration_s: float,
    via_times: tuple[float, ...],
    config: TeachingConfig,
) -> dict[str, Any]:
    """What a demonstration records about its draws: target, placement error, duration, path."""
    return {
        "source": "teach",
        "target_m": [float(c) for c in target],
        "placement_error_m": [float(c) for c in draw.placement_error_m],
        "planned_duration_s": duration_s,
        "path_bulge_m": [float(c) for c in draw.bulge_m],
        "path_via_m": [[float(c) for c in v] for v in draw.via_m],
        "path_via_times": list(via_times),
        "time_warp": draw.warp,
    }


def _checked_targets(
    targets_m: np.ndarray, rngs: list[np.random.Generator], metadata: list[dict[str, Any]] | None
) -> np.ndarray:
    """The targets (N, 3) m, checked: finite, one generator and one metadata dict each."""
    targets = np.atleast_2d(np.asarray(targets_m, dtype=float))
    if targets.ndim != 2 or targets.shape[1] != 3:
        raise RobotError(f"targets must have shape (N, 3) in metres, got {targets.shape}")
    if not np.all(np.isfinite(targets)):
        raise RobotError("targets contain NaN or inf")
    n = len(targets)
    if len(rngs) != n:
        raise RobotError(f"need one random generator per target: {len(rngs)} for {n} targets")
    if metadata is not None and len(metadata) != n:
        raise RobotError(f"metadata must have one dict per target: {len(metadata)} for {n}")
    return targets


def _end_postures(
    robot: HOAP3,
    targets: np.ndarray,
    draws: list[_Variation],
    drift_rad: np.ndarray,
    config: TeachingConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each movement ends (N, 3) m, its elbow swivel (N,) rad and final posture (N, 4) rad.

    The teacher holds the elbow at a swivel that varies smoothly with the target,
    plus a little from one movement to the next, plus the placement's drift. At the
    edge of the reach the teacher pushes the arm against its stops: the hand ends
    where the joint ranges let it, as near the aimed point as it gets.
    """
    ends = targets + np.array([d.placement_error_m for d in draws])
    swivel = preferred_swivel(ends, config) + np.array([d.swivel_rad for d in draws]) + drift_rad
    q_end = swivel_postures(robot, ends, swivel, tol_m=config.reach_tolerance_m)
    reached = robot.forward_kinematics(q_end)
    short = np.linalg.norm(reached - ends, axis=-1)
    if np.any(short > _MAX_SHORTFALL_M):
        i = int(np.argmax(short))
        raise RobotError(
            f"target {targets[i].round(4).tolist()} m cannot be reached within the joint "
            f"ranges (the hand stays {short[i] * 1000:.1f} mm short)"
        )
    ends = np.where((short > config.reach_tolerance_m)[:, None], reached, ends)
    return ends, swivel, q_end


def _hand_paths(
    p0: np.ndarray, ends: np.ndarray, draws: list[_Variation], n_samples: np.ndarray
) -> tuple[np.ndarray, np.ndarray, list[tuple[float, ...]]]:
    """The normalized time (N, T), the hand paths (N, T, 3) m and each path's via times.

    A plate target's path is the minimum-jerk path through its via points; the
    others follow :func:`hand_path` with their bulge. Past its own end a path rests.
    """
    t_len = int(n_samples.max())
    u = np.arange(t_len)[None, :] / (n_samples[:, None] - 1.0)  # clipped to 1 past each end
    warp = np.array([d.warp for d in draws])
    path = hand_path(p0[None, :], ends, np.array([d.bulge_m for d in draws]), u, warp)
    times: list[tuple[float, ...]] = []
    for i, d in enumerate(draws):
        pts = np.concatenate([p0[None], d.via_m, ends[i][None]])
        times.append(via_times(pts))
        if len(d.via_m):
            path[i] = minimum_jerk_via(pts, times[i], np.clip(u[i], 0.0, 1.0) ** warp[i])
    return u, path, times


def _smoothed(
    robot: HOAP3,
    q_true: np.ndarray,
    q_ref: np.ndarray,
    n_samples: np.ndarray,
    config: TeachingConfig,
) -> np.ndarray:
    """The joint paths with their deviation from the reference smoothed (a person's arm is
    not a servo), the start and the end kept exact."""
    from scipy.ndimage import gaussian_filter1d

    n, t_len = q_true.shape[:2]
    resid = q_true - q_ref
    smooth = gaussian_filter1d(resid, config.smoothing_s * config.rate_hz, axis=1, mode="nearest")
    # keep the start and the end exact: remove the filter's end offsets linearly in time
    last = n_samples - 1
    cols = np.arange(t_len)[None, :]
    w = np.clip(cols / last[:, None], 0.0, 1.0)[..., None]
    first_off = smooth[:, :1] - resid[:, :1]
    end_off = smooth[np.arange(n), last][:, None] - resid[np.arange(n), last][:, None]
    smooth = smooth - (1.0 - w) * first_off - w * end_off
    return np.clip(q_ref + smooth, robot.joint_limits[:, 0], robot.joint_limits[:, 1])


def _recorded(
    robot: HOAP3, q: np.ndarray, rng: np.random.Generator, config: TeachingConfig
) -> np.ndarray:
    """What the encoders record of the joint path ``q`` (T, 4): noise, then quantization."""
    lim = robot.joint_limits
    noisy = q + rng.normal(0.0, config.encoder_noise_rad, q.shape)
    if config.encoder_resolution_rad > 0:
        res = config.encoder_resolution_rad
        noisy = np.rint(noisy / res) * res
        # a reading never leaves the range (rounded inwards onto the grid)
        lo = np.ceil(lim[:, 0] / res - 1e-9) * res
        hi = np.floor(lim[:, 1] / res + 1e-9) * res
        return np.clip(noisy, lo, hi)
    return np.clip(noisy, lim[:, 0], lim[:, 1])


def demonstrate(
    robot: HOAP3,
    target_m: object,
    rng: np.random.Generator | int | None = None,
    config: TeachingConfig | None = None,
    *,
    plate_x_m: float | None = None,
) -> Demonstration:
    """One kinesthetic demonstration from the initial posture to ``target_m``.

    The hand follows :func:`hand_path` (minimum-jerk speed, a bulge of
    ``config.curvature`` of the travel plus random jitter) or, for a plate
    target (``plate_x_m`` of :func:`demonstrate_many`), the minimum-jerk path
    through the approach point of :func:`plate_via_points`, for a Fitts-like
    :func:`movement_duration` (randomly stretched); it ends at the target plus
    a placement error; the redundant degree of freedom (elbow swivel) varies
    per demonstration. Joint angles come from differential inverse kinematics
    along the path (smooth, within the ranges) and are recorded with encoder
    noise and quantization at ``config.rate_hz``. The stored endpoint is the
    forward kinematics of the recorded final angles (as in the paper).

    Parameters
    ----------
    robot
        The kinematic model.
    target_m
        (3,) intended target, metres, base frame.
    rng
        A numpy Generator or a seed.
    config
        The teaching parameters.
    plate_x_m
        x of the upright plate's targets if the target is on it (approached
        from the robot's side); ``None``: no plate.
    """
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    target = np.asarray(target_m, dtype=float)
    if target.shape != (3,):
        raise RobotError(f"target must have shape (3,) in metres, got {target.shape}")
    plate = np.nan if plate_x_m is None else float(plate_x_m)
    return demonstrate_many(robot, target[None, :], [gen], config, plate_x_m=plate)[0]
