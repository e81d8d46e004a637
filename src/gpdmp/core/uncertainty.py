"""Uncertainty in the hand's space: propagate, check calibration, recalibrate.

The skill predicts each goal joint angle with a deviation (``goal_std_rad``,
:class:`gpdmp.learning.skill.SkillQuery`). What matters to a robot is where the *hand*
may end up: to first order the hand's error is ``J dq`` with ``J`` the
positional Jacobian at the predicted goal, so its covariance is
``J Sigma_q J^T`` (:func:`hand_covariance`; metres squared). Its 1-sigma size
along the worst direction is :func:`hand_std_m`.

Whether the numbers mean what they say is measured by :func:`coverage`: the
fraction of actual errors inside the ``level`` ellipsoids
``e^T Sigma^-1 e <= chi2_3(level)``. A calibrated predictor puts 68 % of the
errors inside the 68 % ellipsoid. :func:`calibrate_scale` fits one factor ``s``
(``Sigma -> s^2 Sigma``, i.e. every deviation times ``s``) on leave-one-out
residuals so that the coverage matches nominal.

Units: metres, radians; covariances in m^2 (hand) and rad^2 (joints).

Examples
--------
>>> import numpy as np
>>> from gpdmp.robot.arm import load_arm
>>> arm = load_arm("hoap3")
>>> q = arm.initial_posture_rad
>>> cov = hand_covariance(arm, q, np.full(4, 0.01))
>>> cov.shape, bool(hand_std_m(arm, q, np.full(4, 0.01)) > 0)
((3, 3), True)
>>> rng = np.random.default_rng(0)
>>> errs = rng.multivariate_normal(np.zeros(3), cov, 4000)
>>> cover = coverage(errs, np.broadcast_to(cov, (4000, 3, 3)))
>>> [round(c, 2) for c in cover.values()]
[0.68, 0.95]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from gpdmp.errors import GpdmpError

__all__ = [
    "DEFAULT_LEVELS",
    "UncertaintyError",
    "calibrate_levels",
    "calibrate_scale",
    "chi2_radius_sq",
    "coverage",
    "hand_covariance",
    "hand_std_m",
    "mahalanobis_sq",
]

#: The nominal levels :func:`coverage` reports by default.
DEFAULT_LEVELS = (0.68, 0.95)
#: Added to the hand covariance's diagonal before inverting it, m^2 (1 micrometre
#: squared): a singular arm posture gives a flat ellipsoid, not a division by zero.
COVARIANCE_FLOOR_M2 = 1e-12


class UncertaintyError(GpdmpError):
    """Bad input to the uncertainty tools (shapes, NaN, negative deviations, levels)."""


def _array(a: object, what: str) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise UncertaintyError(f"{what} must be numbers: {exc}") from None
    if not np.all(np.isfinite(arr)):
        raise UncertaintyError(f"{what} contains NaN or inf")
    return arr


def _joint_cov(goal_std_rad: object | None, goal_cov_rad2: object | None, n: int) -> np.ndarray:
    if (goal_std_rad is None) == (goal_cov_rad2 is None):
        raise UncertaintyError("give exactly one of goal_std_rad or goal_cov_rad2")
    if goal_std_rad is not None:
        std = _array(goal_std_rad, "goal_std_rad")
        if std.ndim == 0 or std.shape[-1] != n:
            raise UncertaintyError(f"goal_std_rad must have shape (..., {n}), got {std.shape}")
        if np.any(std < 0):
            raise UncertaintyError("goal_std_rad must be >= 0")
        return std[..., :, None] * np.eye(n) * std[..., None, :]
    cov = _array(goal_cov_rad2, "goal_cov_rad2")
    if cov.ndim < 2 or cov.shape[-2:] != (n, n):
        raise UncertaintyError(f"goal_cov_rad2 must have shape (..., {n}, {n}), got {cov.shape}")
    if not np.allclose(cov, np.swapaxes(cov, -1, -2), atol=1e-12, rtol=1e-9):
        raise UncertaintyError("goal_cov_rad2 must be symmetric")
    if np.any(np.linalg.eigvalsh(cov) < -1e-12):
        raise UncertaintyError("goal_cov_rad2 must be positive semi-definite")
    return cov


def hand_covariance(
    arm: Any,
    goal_rad: object,
    goal_std_rad: object | None = None,
    *,
    goal_cov_rad2: object | None = None,
) -> np.ndarray:
    """Covariance of the hand position (..., 3, 3), m^2, from the goal's deviation.

    ``J(goal) Sigma_q J(goal)^T`` with ``J`` the positional Jacobian of ``arm``
    (``arm.jacobian(q)`` (..., 3, n), m/rad) and ``Sigma_q = diag(goal_std_rad^2)``
    (the skill's per-joint deviations), or ``goal_cov_rad2`` (..., n, n). First order:
    exact for small deviations (a few degrees on a 30 cm arm).

    Parameters
    ----------
    arm
        Any arm with ``n_joints`` and ``jacobian`` (:class:`gpdmp.robot.arm.ArmModel`,
        :class:`gpdmp.robot.hoap3.HOAP3`).
    goal_rad
        Predicted goal joint angles (..., n), rad.
    goal_std_rad
        Their deviations (..., n), rad (``SkillQuery.goal_std_rad``).
    goal_cov_rad2
        Instead of ``goal_std_rad``: a full covariance (..., n, n), rad^2.

    Raises
    ------
    UncertaintyError
        Not exactly one of the deviations, wrong shapes, NaN, negative deviations,
        a covariance not symmetric positive semi-definite.
    """
    n = int(getattr(arm, "n_joints", np.asarray(goal_rad).shape[-1]))
    goal = _array(goal_rad, "goal_rad")
    if goal.ndim == 0 or goal.shape[-1] != n:
        raise UncertaintyError(f"goal_rad must have shape (..., {n}), got {goal.shape}")
    cov_q = _joint_cov(goal_std_rad, goal_cov_rad2, n)
    jac = np.asarray(arm.jacobian(goal), dtype=float)
    return jac @ cov_q @ np.swapaxes(jac, -1, -2)


def hand_std_m(
    arm: Any,
    goal_rad: object,
    goal_std_rad: object | None = None,
    *,
    goal_cov_rad2: object | None = None,
) -> np.ndarray:
    """The hand's 1-sigma deviation along its most uncertain direction, metres, (...).

    ``sqrt(largest eigenvalue of hand_covariance(...))``: the longest semi-axis of
    the 68 %-per-axis ellipsoid. What :class:`gpdmp.reach.controller.ReachConfig`'s
    ``slow_std_m`` and ``refuse_std_m`` compare against.
    """
    cov = hand_covariance(arm, goal_rad, goal_std_rad, goal_cov_rad2=goal_cov_rad2)
    return np.sqrt(np.maximum(np.linalg.eigvalsh(cov)[..., -1], 0.0))


def chi2_radius_sq(level: float, dof: int = 3) -> float:
    """The squared radius of the ``level`` region of a ``dof``-D standard normal (chi-square quantile)."""
    from scipy.stats import chi2

    if not (isinstance(level, int | float) and 0 < level < 1):
        raise UncertaintyError(f"a coverage level must be in (0, 1), got {level!r}")
    return float(chi2.ppf(level, dof))


def mahalanobis_sq(errors_m: object, covariances: object) -> np.ndarray:
    """``e^T Sigma^-1 e`` per error (N,), with ``COVARIANCE_FLOOR_M2`` added to the diagonal.

    Parameters
    ----------
    errors_m
        (N, 3) actual errors (actual - predicted), metres.
    covariances
        (N, 3, 3) predicted covariances, m^2.
    """
    e = _array(errors_m, "errors_m")
    c = _array(covariances, "covariances")
    if e.ndim != 2 or e.shape[1] < 1:
        raise UncertaintyError(f"errors_m must have shape (N, d), got {e.shape}")
    d = e.shape[1]
    if c.shape != (len(e), d, d):
        raise UncertaintyError(f"covariances must have shape ({len(e)}, {d}, {d}), got {c.shape}")
    c = c + COVARIANCE_FLOOR_M2 * np.eye(d)
    try:
        sol = np.linalg.solve(c, e[..., None])[..., 0]
    except np.linalg.LinAlgError as exc:
        raise UncertaintyError(f"a covariance cannot be inverted: {exc}") from None
    return np.einsum("ni,ni->n", e, sol)


def _levels(levels: Sequence[float]) -> tuple[float, ...]:
    out = tuple(float(v) for v in levels)
    if not out:
        raise UncertaintyError("give at least one coverage level")
    for v in out:
        chi2_radius_sq(v)
    return out


def coverage(
    errors_m: object,
    covariances: object,
    levels: Sequence[float] = DEFAULT_LEVELS,
    *,
    scale: float = 1.0,
) -> dict[float, float]:
    """The fraction of errors inside each ``level`` ellipsoid of their covariance.

    Error ``i`` is inside when ``e_i^T (scale^2 Sigma_i)^-1 e_i <= chi2_d(level)``
    (d = 3 for hand positions).

    Parameters
    ----------
    errors_m
        (N, 3) errors, metres (e.g. held-out hand errors of the skill).
    covariances
        (N, 3, 3) their predicted covariances (:func:`hand_covariance`), m^2.
    levels
        Nominal levels in (0, 1).
    scale
        Multiplies every deviation (:func:`calibrate_scale`'s result); 1: as predicted.

    Returns
    -------
    dict
        level -> fraction in [0, 1].
    """
    if not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
        raise UncertaintyError(f"scale must be positive and finite, got {scale!r}")
    m2 = mahalanobis_sq(errors_m, covariances) / float(scale) ** 2
    if not len(m2):
        raise UncertaintyError("coverage of no error is undefined")
    d = np.asarray(errors_m).shape[1]
    return {lv: float(np.mean(m2 <= chi2_radius_sq(lv, d))) for lv in _levels(levels)}


def calibrate_scale(
    errors_m: object,
    covariances: object,
    levels: Sequence[float] = DEFAULT_LEVELS,
) -> float:
    """One factor ``s`` on every deviation so that the coverage matches the nominal levels.

    For each level ``l`` the factor that makes the coverage exactly ``l`` is
    ``s_l = sqrt(quantile_l(m2) / chi2_d(l))`` with ``m2`` the squared Mahalanobis
    distances of the errors; ``s`` is their geometric mean (one number for all
    levels: a single scale cannot fix a wrong *shape* of the error distribution,
    and the report shows what remains). Fit it on leave-one-out residuals of the
    training set (:meth:`gpdmp.learning.skill.Skill.loo`), check it on held-out targets.

    Returns
    -------
    float
        ``s`` > 0; the calibrated covariance is ``s**2 * Sigma``.

    Raises
    ------
    UncertaintyError
        Fewer than 5 errors, bad shapes or NaN, levels outside (0, 1).
    """
    m2 = mahalanobis_sq(errors_m, covariances)
    if len(m2) < 5:
        raise UncertaintyError(f"calibrating needs at least 5 errors, got {len(m2)}")
    d = np.asarray(errors_m).shape[1]
    logs = [
        0.5 * math.log(max(float(np.quantile(m2, lv)), 1e-300) / chi2_radius_sq(lv, d))
        for lv in _levels(levels)
    ]
    return float(math.exp(sum(logs) / len(logs)))


def calibrate_levels(
    errors_m: object,
    covariances: object,
    levels: Sequence[float] = DEFAULT_LEVELS,
) -> dict[float, float]:
    """One factor per level: the ellipsoid of level ``l`` becomes ``s_l`` times larger.

    ``s_l = sqrt(quantile_l(m2) / chi2_d(l))`` (a recalibration map from the nominal
    level to the region's size, Kuleshov et al. 2018): it matches every level on
    the errors it was fitted on, also when their distribution has another shape
    than the Gaussian's (heavier tails: ``s_0.95 > s_0.68``). Use ``s_l`` with
    ``coverage(..., levels=[l], scale=s_l)``; fit it on leave-one-out residuals.

    Returns
    -------
    dict
        level -> factor > 0.
    """
    m2 = mahalanobis_sq(errors_m, covariances)
    if len(m2) < 5:
        raise UncertaintyError(f"calibrating needs at least 5 errors, got {len(m2)}")
    d = np.asarray(errors_m).shape[1]
    return {
        lv: float(math.sqrt(max(float(np.quantile(m2, lv)), 1e-300) / chi2_radius_sq(lv, d)))
        for lv in _levels(levels)
    }
