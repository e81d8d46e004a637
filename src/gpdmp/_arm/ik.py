"""Position inverse kinematics by damped least squares (Levenberg-Marquardt) with joint limits."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gpdmp._arm.common import as_targets
from gpdmp.errors import RobotError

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
